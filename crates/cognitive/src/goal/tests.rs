//! The literal reading and the families on hand-written graphs and phrasings of our own.

use graspgraph_scene_graph::{Node, SceneGraph};
use graspgraph_types::Predicate;

use super::*;

/// A node of a test graph: name, parent, affordances, notes, coordinates.
type Spec<'a> = (&'a str, &'a str, &'a [&'a str], &'a str, Option<[f64; 3]>);

/// A graph of these nodes under `table`.
fn graph(nodes: &[Spec<'_>]) -> SceneGraph {
    let mut workspace = Node::new("workspace");
    workspace.contains = vec!["table".into()];
    let mut table = Node::new("table");
    table.affordance = vec!["fixed in space".into()];
    let mut out = vec![];
    for (name, parent, affordance, notes, coordinates) in nodes {
        let mut node = Node::new(*name);
        node.affordance = affordance.iter().map(|a| (*a).to_owned()).collect();
        node.things_to_know = (*notes).to_owned();
        node.coordinates = *coordinates;
        node.contains = nodes
            .iter()
            .filter(|n| n.1 == *name)
            .map(|n| n.0.to_owned())
            .collect();
        out.push(node);
        if *parent == "table" {
            table.contains.push((*name).to_owned());
        }
    }
    SceneGraph::from_nodes([workspace, table].into_iter().chain(out)).expect("a valid test graph")
}

const P: &[&str] = &["pickable"];
const PE: &[&str] = &["pickable", "edible"];
const FIXED: &[&str] = &["fixed in space", "placeable"];

/// Answers from a table of (subject or question words, answer); records every question.
struct Scripted {
    answers: Vec<(&'static str, &'static str)>,
    asked: Vec<Question>,
}

impl Scripted {
    fn new(answers: &[(&'static str, &'static str)]) -> Self {
        Self {
            answers: answers.to_vec(),
            asked: Vec::new(),
        }
    }
}

impl QuestionAnswerer for Scripted {
    fn answer(&mut self, question: &Question) -> Result<String, AnswerError> {
        self.asked.push(question.clone());
        self.answers
            .iter()
            .find(|(key, _)| question.subject == *key || question.text.contains(key))
            .map(|(_, answer)| (*answer).to_owned())
            .ok_or_else(|| AnswerError::CannotSee {
                answerer: "script".into(),
                question: question.text.clone(),
            })
    }

    fn name(&self) -> String {
        "the script".into()
    }
}

fn kitchen() -> SceneGraph {
    graph(&[
        ("mug", "table", P, "A blue mug.", None),
        ("teapot", "table", P, "A ceramic teapot.", None),
        ("ball_of_wool", "table", P, "Knitting wool.", None),
        ("green_pear", "table", PE, "A ripe pear.", None),
        (
            "cutlery_tray",
            "table",
            P,
            "A tray for cutlery, fixed.",
            None,
        ),
        ("spoon", "table", P, "A steel spoon.", None),
    ])
}

#[test]
fn between_takes_the_mentions_in_order_and_words_of_names() {
    let graph = kitchen();
    let mut none = Scripted::new(&[]);
    let t = translate(
        "could you set the pear down in between the mug and the wool",
        &graph,
        &mut none,
    )
    .expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::Between {
            object: "green_pear".into(),
            a: "mug".into(),
            b: "ball_of_wool".into()
        }
    );
    assert!(none.asked.is_empty(), "the request says it all");
    assert_eq!(t.plain, "green pear between mug and ball of wool");
}

#[test]
fn compound_names_plurals_and_clauses_are_read() {
    let graph = graph(&[
        ("toolbox", "table", P, "A box.", None),
        ("hammer", "table", P, "A hammer.", None),
        ("chisel", "table", P, "A chisel.", None),
        ("red_mug", "table", P, "A mug.", None),
        ("saucer", "table", P, "A saucer.", None),
    ]);
    let mut none = Scripted::new(&[]);
    let t = translate(
        "Drop the hammer and the chisel into the tool box, then put the mug next to the saucer",
        &graph,
        &mut none,
    )
    .expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::All {
            predicates: vec![
                Predicate::Inside {
                    object: "hammer".into(),
                    container: "toolbox".into()
                },
                Predicate::Inside {
                    object: "chisel".into(),
                    container: "toolbox".into()
                },
                Predicate::Near {
                    object: "red_mug".into(),
                    target: "saucer".into(),
                    within_m: None
                },
            ]
        }
    );
}

#[test]
fn a_lid_onto_its_box_closes_it_and_out_of_negates_inside() {
    let graph = graph(&[
        (
            "bread_bin",
            "table",
            P,
            "A bin for bread. Its lid is bread_bin_lid.",
            None,
        ),
        (
            "bread_bin_lid",
            "table",
            P,
            "The lid of the bread bin.",
            None,
        ),
        ("roll", "bread_bin", PE, "A bread roll.", None),
    ]);
    let mut none = Scripted::new(&[]);
    let t = translate("take the roll out of the bread bin", &graph, &mut none).expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::Not {
            predicate: Box::new(Predicate::Inside {
                object: "roll".into(),
                container: "bread_bin".into()
            })
        }
    );
    let t = translate("put the lid onto the bread bin", &graph, &mut none).expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::Closed {
            container: "bread_bin".into()
        }
    );
}

#[test]
fn a_description_selects_objects_by_asking_per_object() {
    let graph = graph(&[
        ("salad_bowl", "table", &["pickable"], "A wide bowl.", None),
        ("cucumber", "table", PE, "A cucumber.", None),
        ("tomato", "table", PE, "A tomato.", None),
        (
            "stapler",
            "table",
            P,
            "An office stapler; not edible.",
            None,
        ),
        ("biscuit", "table", PE, "A biscuit.", None),
    ]);
    let mut model = Scripted::new(&[("cucumber", "yes"), ("tomato", "yes"), ("biscuit", "no")]);
    let t = translate(
        "Put the ingredients for a salad into the salad bowl",
        &graph,
        &mut model,
    )
    .expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::All {
            predicates: vec![
                Predicate::Inside {
                    object: "cucumber".into(),
                    container: "salad_bowl".into()
                },
                Predicate::Inside {
                    object: "tomato".into(),
                    container: "salad_bowl".into()
                },
                Predicate::Not {
                    predicate: Box::new(Predicate::Inside {
                        object: "stapler".into(),
                        container: "salad_bowl".into()
                    })
                },
                Predicate::Not {
                    predicate: Box::new(Predicate::Inside {
                        object: "biscuit".into(),
                        container: "salad_bowl".into()
                    })
                },
            ]
        }
    );
    // The stapler is said to be inedible: the graph answers, the model is not asked.
    let asked: Vec<&str> = model.asked.iter().map(|q| q.subject.as_str()).collect();
    assert_eq!(asked, ["cucumber", "tomato", "biscuit"]);
    assert!(
        t.plain
            .contains("(asked the script): cucumber yes, tomato yes, biscuit no"),
        "{}",
        t.plain
    );
    assert!(
        t.plain.contains("(from the scene graph): stapler no"),
        "{}",
        t.plain
    );
}

#[test]
fn sorting_uses_what_the_containers_are_for_and_closes_lidded_ones() {
    let graph = graph(&[
        (
            "sewing_box",
            "table",
            P,
            "A box for sewing things. Its lid is sewing_box_lid.",
            None,
        ),
        ("sewing_box_lid", "table", P, "The sewing box's lid.", None),
        ("fruit_basket", "table", P, "A wicker basket.", None),
        ("thimble", "table", P, "A metal thimble.", None),
        ("plum", "fruit_basket", PE, "A purple plum.", None),
        ("kiwi", "sewing_box", PE, "A kiwi.", None),
    ]);
    let mut model = Scripted::new(&[("thimble", "sewing box")]);
    let t = translate("Please tidy up the desk", &graph, &mut model).expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::All {
            predicates: vec![
                Predicate::Inside {
                    object: "thimble".into(),
                    container: "sewing_box".into()
                },
                Predicate::Inside {
                    object: "plum".into(),
                    container: "fruit_basket".into()
                },
                Predicate::Inside {
                    object: "kiwi".into(),
                    container: "fruit_basket".into()
                },
                Predicate::Closed {
                    container: "sewing_box".into()
                },
            ]
        }
    );
    // The thimble is not edible (no affordance) and only the sewing box is not for food.
    assert!(model.asked.is_empty(), "{:?}", model.asked);
}

#[test]
fn sorting_into_unlabelled_boxes_puts_the_bigger_group_in_the_bigger_box() {
    let graph = graph(&[
        ("bin_a", "table", P, "The bigger bin.", None),
        ("bin_b", "table", P, "The small bin.", None),
        ("hammer", "table", P, "A hammer.", None),
        ("pliers", "table", P, "Pliers.", None),
        ("file", "table", P, "A metal file.", None),
        ("yoyo", "table", P, "A yo-yo.", None),
    ]);
    let mut model = Scripted::new(&[
        ("hammer", "tool"),
        ("pliers", "tool"),
        ("file", "tool"),
        ("yoyo", "toy"),
    ]);
    let t = translate("Sort these things into the bins", &graph, &mut model).expect("a goal");
    let inside = |o: &str, c: &str| Predicate::Inside {
        object: o.into(),
        container: c.into(),
    };
    assert_eq!(
        t.goal,
        Predicate::All {
            predicates: vec![
                inside("hammer", "bin_a"),
                inside("pliers", "bin_a"),
                inside("file", "bin_a"),
                inside("yoyo", "bin_b"),
            ]
        }
    );
}

#[test]
fn putting_things_away_into_bins_is_a_sort_not_a_lone_member() {
    let graph = graph(&[
        ("bin_a", "table", P, "The bigger bin.", None),
        ("bin_b", "table", P, "The small bin.", None),
        ("hammer", "table", P, "A hammer.", None),
        ("pliers", "table", P, "Pliers.", None),
        ("yoyo", "table", P, "A yo-yo.", None),
    ]);
    let mut model = Scripted::new(&[("hammer", "tool"), ("pliers", "tool"), ("yoyo", "toy")]);
    let t = translate(
        "Tidy these things away into the bins, like with like",
        &graph,
        &mut model,
    )
    .expect("a goal");
    let Predicate::All { predicates } = &t.goal else {
        panic!("{:?}", t.goal)
    };
    assert_eq!(predicates.len(), 3, "{predicates:?}");
    assert!(
        predicates
            .iter()
            .all(|p| matches!(p, Predicate::Inside { .. })),
        "{predicates:?}"
    );
}

#[test]
fn a_stack_on_a_named_base_and_a_tower_in_any_order() {
    let graph = graph(&[
        (
            "pink_cube",
            "table",
            &["pickable", "stackable"],
            "A cube.",
            None,
        ),
        (
            "black_cube",
            "table",
            &["pickable", "stackable"],
            "A cube.",
            None,
        ),
        (
            "grey_cube",
            "table",
            &["pickable", "stackable"],
            "A cube.",
            None,
        ),
    ]);
    let mut none = Scripted::new(&[]);
    let t = translate("pile the cubes up on the black one", &graph, &mut none).expect("a goal");
    let off = |o: &str| Predicate::Not {
        predicate: Box::new(Predicate::OnTable { object: o.into() }),
    };
    assert_eq!(
        t.goal,
        Predicate::All {
            predicates: vec![
                Predicate::OnTable {
                    object: "black_cube".into()
                },
                off("pink_cube"),
                off("grey_cube")
            ]
        }
    );
    let t = translate("make a tower as tall as you can", &graph, &mut none).expect("a goal");
    let Predicate::All { predicates } = &t.goal else {
        panic!("{:?}", t.goal)
    };
    assert_eq!(predicates.len(), 3, "one conjunct per pair of cubes");
    assert!(
        t.plain
            .starts_with("one stack of pink cube, black cube, grey cube"),
        "{}",
        t.plain
    );
}

#[test]
fn the_central_base_comes_from_coordinates_or_a_visual_question() {
    let with = |c: Option<[f64; 3]>, d: Option<[f64; 3]>, e: Option<[f64; 3]>| {
        graph(&[
            ("cube_a", "table", &["pickable", "stackable"], "A cube.", c),
            ("cube_b", "table", &["pickable", "stackable"], "A cube.", d),
            ("cube_c", "table", &["pickable", "stackable"], "A cube.", e),
        ])
    };
    let known = with(
        Some([-0.3, -0.6, 0.0]),
        Some([0.02, -0.62, 0.0]),
        Some([0.3, -0.6, 0.0]),
    );
    let mut none = Scripted::new(&[]);
    let t = translate(
        "stack the cubes using the middle one as the base",
        &known,
        &mut none,
    )
    .expect("a goal");
    let Predicate::All { predicates } = &t.goal else {
        panic!()
    };
    assert_eq!(
        predicates[0],
        Predicate::OnTable {
            object: "cube_b".into()
        }
    );
    assert!(
        t.plain
            .contains("in the centre (from the coordinates): cube_b"),
        "{}",
        t.plain
    );

    let unknown = with(None, None, None);
    let error = translate(
        "stack the cubes using the middle one as the base",
        &unknown,
        &mut none,
    )
    .expect_err("nobody can see");
    assert!(matches!(error, GoalError::Unanswered { .. }), "{error}");
    assert!(error.to_string().contains("in the centre"), "{error}");
    let mut vlm = Scripted::new(&[("centre", "cube_c")]);
    let t = translate(
        "stack the cubes using the middle one as the base",
        &unknown,
        &mut vlm,
    )
    .expect("a goal");
    let Predicate::All { predicates } = &t.goal else {
        panic!()
    };
    assert_eq!(
        predicates[0],
        Predicate::OnTable {
            object: "cube_c".into()
        }
    );
    assert!(vlm.asked[0].visual);
}

#[test]
fn tower_of_hanoi_orders_discs_by_size_and_targets_the_named_peg() {
    let graph = graph(&[
        ("peg_a", "table", FIXED, "A peg.", None),
        ("peg_b", "table", FIXED, "A peg.", None),
        (
            "ring_big",
            "peg_a",
            &["pickable"],
            "A ring 9 cm across.",
            None,
        ),
        (
            "ring_small",
            "ring_big",
            &["pickable"],
            "A ring 5 cm across.",
            None,
        ),
    ]);
    // ring_small is inside ring_big in the graph (stacked), so build it by hand.
    let mut none = Scripted::new(&[]);
    let t = translate(
        "Play towers of Hanoi and move the rings over to peg b",
        &graph,
        &mut none,
    )
    .expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::All {
            predicates: vec![
                Predicate::On {
                    object: "ring_big".into(),
                    support: "peg_b".into()
                },
                Predicate::On {
                    object: "ring_small".into(),
                    support: "ring_big".into()
                },
                Predicate::HanoiRule {
                    discs: vec!["ring_small".into(), "ring_big".into()]
                },
            ]
        }
    );
}

#[test]
fn a_tower_moved_without_naming_the_puzzle_keeps_its_order_and_the_rule_when_stated() {
    let graph = graph(&[
        ("stand_left", "table", FIXED, "A stand.", None),
        ("stand_right", "table", FIXED, "A stand.", None),
        (
            "disk_wide",
            "stand_left",
            &["pickable"],
            "A disk 12 cm across.",
            None,
        ),
        (
            "disk_narrow",
            "disk_wide",
            &["pickable"],
            "A disk 6 cm across.",
            None,
        ),
    ]);
    let on = |object: &str, support: &str| Predicate::On {
        object: object.into(),
        support: support.into(),
    };
    let mut none = Scripted::new(&[]);
    let t = translate(
        "Carry the pile of disks from stand left over to stand right, a bigger disk never resting on a smaller one",
        &graph,
        &mut none,
    )
    .expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::All {
            predicates: vec![
                on("disk_wide", "stand_right"),
                on("disk_narrow", "disk_wide"),
                Predicate::HanoiRule {
                    discs: vec!["disk_narrow".into(), "disk_wide".into()]
                },
            ]
        }
    );
    // Without the rule in words, only the tower's order is asked for.
    let t = translate(
        "Move the disks from stand left to stand right",
        &graph,
        &mut none,
    )
    .expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::All {
            predicates: vec![
                on("disk_wide", "stand_right"),
                on("disk_narrow", "disk_wide")
            ]
        }
    );
    // One disk of the tower is one relation, not the tower.
    let t = translate(
        "Put the narrow disk from stand left on stand right",
        &graph,
        &mut none,
    )
    .expect("a goal");
    assert_eq!(t.goal, on("disk_narrow", "stand_right"));
}

#[test]
fn a_sentence_without_a_verb_of_moving_is_context_not_an_instruction() {
    let graph = graph(&[
        ("basket", "table", FIXED, "A basket.", None),
        ("noodles", "table", PE, "A pack of noodles.", None),
        ("garlic", "table", PE, "A bulb of garlic.", None),
    ]);
    let mut none = Scripted::new(&[]);
    let t = translate(
        "I want to cook fried noodles tonight. Put the garlic into the basket.",
        &graph,
        &mut none,
    )
    .expect("a goal");
    assert_eq!(
        t.goal,
        Predicate::Inside {
            object: "garlic".into(),
            container: "basket".into()
        }
    );
    // A decimal point ends no sentence.
    assert_eq!(
        super::families::sentence_starts("Move it 0.5 m. Then stop"),
        vec![5]
    );
}

#[test]
fn the_odd_one_out_by_edibility_from_the_graph() {
    let graph = graph(&[
        ("crate", "table", FIXED, "A wooden crate.", None),
        ("plum", "table", PE, "A plum.", None),
        ("leek", "table", PE, "A leek.", None),
        ("fig", "table", PE, "A fig.", None),
        ("sock", "table", P, "A wool sock.", None),
    ]);
    let mut none = Scripted::new(&[]);
    let t = translate(
        "one of these is not like the others and doesn't belong; drop it in the crate",
        &graph,
        &mut none,
    )
    .expect("a goal");
    let Predicate::All { predicates } = &t.goal else {
        panic!()
    };
    assert_eq!(
        predicates[0],
        Predicate::Inside {
            object: "sock".into(),
            container: "crate".into()
        }
    );
    assert_eq!(predicates.len(), 4);
}

#[test]
fn the_lone_member_goes_near_the_rest_of_its_group() {
    let graph = graph(&[
        (
            "plum",
            "table",
            PE,
            "A plum, a fruit.",
            Some([-0.3, -0.6, 0.0]),
        ),
        ("fig", "table", PE, "A fig.", Some([-0.25, -0.65, 0.0])),
        ("cherry", "table", PE, "A cherry.", Some([0.3, -0.5, 0.0])),
        (
            "leek",
            "table",
            PE,
            "A leek, a vegetable.",
            Some([0.25, -0.8, 0.0]),
        ),
    ]);
    let mut model = Scripted::new(&[("fig", "fruit"), ("cherry", "fruit")]);
    let t = translate(
        "a single fruit sits away from the others: bring it back to them",
        &graph,
        &mut model,
    )
    .expect("a goal");
    let Predicate::All { predicates } = &t.goal else {
        panic!()
    };
    let targets: Vec<&str> = predicates
        .iter()
        .map(|p| match p {
            Predicate::Near { object, target, .. } => {
                assert_eq!(object, "cherry");
                target.as_str()
            }
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(targets, ["plum", "fig"]);
}

#[test]
fn a_missing_node_is_named_and_nothing_is_guessed() {
    let graph = kitchen();
    let mut none = Scripted::new(&[]);
    let error = translate(
        "put the banana between the mug and the spoon",
        &graph,
        &mut none,
    )
    .expect_err("no banana");
    assert!(matches!(error, GoalError::UnknownObject { .. }), "{error}");
    assert!(error.to_string().contains("banana"), "{error}");
    let error =
        translate("put the spoon into the drawer", &graph, &mut none).expect_err("no drawer");
    assert!(error.to_string().contains("where to put it"), "{error}");
}

#[test]
fn an_ill_typed_goal_is_refused() {
    let graph = kitchen();
    let mut none = Scripted::new(&[]);
    // The teapot is no container.
    let error =
        translate("put the spoon into the teapot", &graph, &mut none).expect_err("no container");
    assert!(
        matches!(error, GoalError::Invalid(GoalInvalid::WrongKind { .. })),
        "{error}"
    );
    assert!(error.to_string().contains("teapot"), "{error}");
}

#[test]
fn an_answer_outside_the_options_is_an_error() {
    let graph = graph(&[
        ("laundry_basket", "table", P, "A laundry basket.", None),
        ("towel", "table", P, "A towel.", None),
        ("shirt", "table", P, "A shirt.", None),
    ]);
    let mut model = Scripted::new(&[("towel", "maybe"), ("shirt", "yes")]);
    let error = translate(
        "put the clothes into the laundry basket",
        &graph,
        &mut model,
    )
    .expect_err("maybe is no option");
    assert!(matches!(error, GoalError::OutsideOptions { .. }), "{error}");
    assert!(error.to_string().contains("maybe"), "{error}");
}

#[test]
fn unsatisfiable_goals_are_named() {
    let graph = graph(&[
        ("bowl", "table", P, "A bowl.", None),
        ("box", "table", P, "A box.", None),
        ("egg", "table", PE, "An egg.", None),
        ("cube_a", "table", P, "A cube.", None),
        ("cube_b", "table", P, "A cube.", None),
    ]);
    let two_places = Predicate::All {
        predicates: vec![
            Predicate::Inside {
                object: "egg".into(),
                container: "bowl".into(),
            },
            Predicate::Inside {
                object: "egg".into(),
                container: "box".into(),
            },
        ],
    };
    let error = validate(&two_places, &graph).expect_err("one place at a time");
    assert!(
        matches!(error, GoalInvalid::Contradiction { .. }),
        "{error}"
    );
    let cycle = Predicate::All {
        predicates: vec![
            Predicate::On {
                object: "cube_a".into(),
                support: "cube_b".into(),
            },
            Predicate::On {
                object: "cube_b".into(),
                support: "cube_a".into(),
            },
        ],
    };
    assert!(matches!(
        validate(&cycle, &graph),
        Err(GoalInvalid::Cycle { .. })
    ));
    let both = Predicate::All {
        predicates: vec![
            Predicate::OnTable {
                object: "egg".into(),
            },
            Predicate::Not {
                predicate: Box::new(Predicate::OnTable {
                    object: "egg".into(),
                }),
            },
        ],
    };
    assert!(matches!(
        validate(&both, &graph),
        Err(GoalInvalid::Contradiction { .. })
    ));
    let unknown = Predicate::OnTable {
        object: "eg".into(),
    };
    let error = validate(&unknown, &graph).expect_err("no such node");
    assert!(error.to_string().contains("did you mean egg"), "{error}");
    // Closing a box without a lid cannot hold.
    let error = validate(
        &Predicate::Closed {
            container: "box".into(),
        },
        &graph,
    )
    .expect_err("no lid");
    assert!(error.to_string().contains("no lid"), "{error}");
}

#[test]
fn a_request_with_no_relation_says_what_is_missing() {
    let graph = kitchen();
    let mut none = Scripted::new(&[]);
    let error = translate("the mug please", &graph, &mut none).expect_err("no relation");
    assert!(matches!(error, GoalError::Missing { .. }), "{error}");
}

/// Regression (fuzzing): the check for a cycle of `on` walked the whole chain from every object
/// and looked each step up in the chain so far (cubic in its length), and each literal was
/// compared with every earlier one: some 10^12 steps for a goal stacking 20,000 blocks. Both
/// are linear now, and the cycle is still reported from its first object.
#[test]
fn a_goal_of_a_long_chain_of_on_validates_in_one_pass() {
    let n = 20_000;
    let name = |i: usize| format!("block_{i}");
    let mut workspace = Node::new("workspace");
    workspace.contains = vec!["table".into()];
    let mut table = Node::new("table");
    table.affordance = vec!["fixed in space".into()];
    table.contains = (0..n).map(name).collect();
    let blocks = (0..n).map(|i| {
        let mut block = Node::new(name(i));
        block.affordance = vec!["pickable".into()];
        block
    });
    let graph = SceneGraph::from_nodes([workspace, table].into_iter().chain(blocks))
        .expect("a valid graph");
    let on = |i: usize, j: usize| Predicate::On {
        object: name(i),
        support: name(j),
    };
    let mut predicates: Vec<Predicate> = (0..n - 1).map(|i| on(i, i + 1)).collect();
    let chain = Predicate::All {
        predicates: predicates.clone(),
    };
    assert_eq!(validate(&chain, &graph), Ok(()));
    predicates.push(on(n - 1, 0));
    let error = validate(&Predicate::All { predicates }, &graph).expect_err("a cycle");
    assert!(
        matches!(&error, GoalInvalid::Cycle { cycle } if cycle.starts_with("block 0, block 1, block 2,")),
        "{}",
        &error.to_string()[..200]
    );
}

/// Regression (fuzzing): each clause looked at every mention for every word, and at every word
/// for each `from`: quadratic (a request of 512 kB took 7.2 s, four times as long as one of
/// 256 kB; this one is 1 MB). It is read in one pass now, and still refused for want of a
/// relation.
#[test]
fn a_request_of_many_words_is_read_in_one_pass() {
    let request = "the mug and the teapot then the spoon from ".repeat(25_000);
    let error = translate(&request, &kitchen(), &mut Scripted::new(&[])).expect_err("no relation");
    assert!(matches!(error, GoalError::Missing { .. }), "{error}");
}
