//! Integration tests of the scene graph: the paper's Exp. III-A graphs, validation errors, edits
//! with the tools' semantics.

use graspgraph_scene_graph::{SceneGraph, SceneGraphError, ValidationError};
use serde_json::json;

const INITIAL: &str = include_str!("fixtures/exp_3a_initial.json");
const FINAL: &str = include_str!("fixtures/exp_3a_final.json");

fn initial() -> SceneGraph {
    SceneGraph::from_json_str(INITIAL).expect("the paper's initial III-A graph is valid")
}

fn final_graph() -> SceneGraph {
    SceneGraph::from_json_str(FINAL).expect("the paper's final III-A graph is valid")
}

/// The validation errors of a document that must be invalid.
fn errors_of(text: &str) -> Vec<ValidationError> {
    match SceneGraph::from_json_str(text) {
        Err(SceneGraphError::Invalid(errors)) => errors.0,
        other => panic!("expected validation errors, got {other:?}"),
    }
}

/// A minimal valid node with the given `contains`.
fn node(contains: &[&str]) -> serde_json::Value {
    json!({"affordance": [], "contains": contains, "position_in_cartesian_space": "",
           "things_to_know": "", "coordinates": []})
}

mod paper_graphs {
    use super::*;

    #[test]
    fn initial_graph_loads_with_its_structure() {
        let graph = initial();
        assert_eq!(
            graph.names().collect::<Vec<_>>(),
            vec![
                "workspace",
                "table",
                "orange",
                "apple",
                "lemon",
                "garlic",
                "red_onion",
                "small_box",
                "large_box"
            ]
        );
        assert_eq!(
            graph.object_names().collect::<Vec<_>>(),
            graph.names().skip(2).collect::<Vec<_>>(),
            "every node but the workspace and the table"
        );
        assert_eq!(graph.root().name, "workspace");
        assert_eq!(graph.parent("orange"), Some("table"));
        assert_eq!(
            graph.children("table"),
            vec![
                "small_box",
                "large_box",
                "orange",
                "apple",
                "lemon",
                "garlic",
                "red_onion"
            ]
        );
        assert_eq!(graph.root().affordance, vec!["None"]);
        let small_box = graph.node("small_box").expect("small_box exists");
        assert_eq!(
            small_box.coordinates,
            Some([
                0.19957663118839264,
                -0.6754058599472046,
                // The paper prints 0.14970232427120209 here: the same f64.
                0.1497023242712021
            ])
        );
        assert_eq!(graph.node("apple").and_then(|n| n.coordinates), None);
    }

    #[test]
    fn final_graph_has_the_fruit_in_the_boxes() {
        let graph = final_graph();
        for fruit in ["orange", "apple", "lemon"] {
            assert_eq!(graph.parent(fruit), Some("large_box"));
            assert!(graph.is_inside(fruit, "table"));
        }
        for vegetable in ["garlic", "red_onion"] {
            assert_eq!(graph.parent(vegetable), Some("small_box"));
        }
        assert_eq!(graph.children("table"), vec!["small_box", "large_box"]);
    }

    #[test]
    fn both_round_trip_with_key_order_kept() {
        for graph in [initial(), final_graph()] {
            let written = graph.to_json_pretty();
            let again = SceneGraph::from_json_str(&written).expect("written graph loads");
            assert_eq!(graph, again);
            assert_eq!(
                graph.names().collect::<Vec<_>>(),
                again.names().collect::<Vec<_>>()
            );
            assert_eq!(again.to_json_pretty(), written, "writing is stable");
        }
    }

    #[test]
    fn the_final_graph_is_written_as_the_paper_prints_it() {
        // The paper's final listing is serde_json's pretty format, number for number.
        assert_eq!(final_graph().to_json_pretty(), FINAL.trim_end());
    }

    #[test]
    fn save_and_load_through_a_file() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("scene.json");
        initial().save(&path).expect("saves");
        assert_eq!(SceneGraph::load(&path).expect("loads"), initial());
        let missing = SceneGraph::load(dir.path().join("missing.json"));
        assert!(matches!(missing, Err(SceneGraphError::Io { .. })));
    }

    #[test]
    fn extra_attributes_survive_a_round_trip_in_order() {
        let mut value: serde_json::Value = serde_json::from_str(INITIAL).expect("JSON");
        value["apple"]["weight_kg"] = json!(0.18);
        value["apple"]["colour"] = json!({"skin": "red", "stripes": ["yellow"]});
        let graph = SceneGraph::from_json_str(&value.to_string()).expect("valid");
        let apple = graph.node("apple").expect("apple");
        assert_eq!(
            apple.extra.keys().collect::<Vec<_>>(),
            vec!["weight_kg", "colour"]
        );
        let again = SceneGraph::from_json_str(&graph.to_json_pretty()).expect("valid");
        assert_eq!(again.to_json_value()["apple"], value["apple"]);
    }
}

mod validation {
    use super::*;

    /// Regression: names with NUL, a line break or a right-to-left mark were accepted.
    #[test]
    fn node_names_that_do_not_print_as_themselves_are_refused() {
        for bad in [
            "app\u{0}le",
            "apple\nbanana",
            "\u{202E}elppa",
            "a\u{200B}pple",
            "\u{1b}[31mred",
        ] {
            let text =
                json!({"workspace": node(&["table"]), "table": node(&[bad]), bad: node(&[])});
            let errors = errors_of(&text.to_string());
            assert!(
                errors
                    .iter()
                    .any(|e| matches!(e, ValidationError::InvalidName { .. })),
                "{bad:?}: {errors:?}"
            );
            let message = errors.iter().map(ToString::to_string).collect::<String>();
            assert!(
                !message.chars().any(|c| c.is_control()),
                "the error prints the name escaped: {message:?}"
            );
        }
        let long = "a".repeat(graspgraph_scene_graph::MAX_NAME_CHARS + 1);
        let text = json!({"workspace": node(&["table"]), "table": node(&[&long]), long.clone(): node(&[])});
        assert!(
            errors_of(&text.to_string())
                .iter()
                .any(|e| matches!(e, ValidationError::InvalidName { .. }))
        );
    }

    /// Regression: a graph built from nodes (as a scenario's is) took NaN coordinates and was
    /// written with `null`s that its own reader refuses.
    #[test]
    fn non_finite_coordinates_are_refused_by_every_constructor() {
        let mut nodes: Vec<_> = initial().nodes().cloned().collect();
        nodes[2].coordinates = Some([f64::NAN, 0.0, 0.1]);
        let name = nodes[2].name.clone();
        match SceneGraph::from_nodes(nodes) {
            Err(SceneGraphError::Invalid(errors)) => assert!(
                errors.0.iter().any(
                    |e| matches!(e, ValidationError::InvalidCoordinates { node, .. } if *node == name)
                ),
                "{errors:?}"
            ),
            other => panic!("NaN coordinates accepted: {other:?}"),
        }
    }

    /// Regression: cycle detection recursed once per level (petgraph's Tarjan) and overflowed
    /// the stack on a chain 100,000 nodes deep.
    #[test]
    fn a_chain_a_hundred_thousand_deep_validates_without_overflowing_the_stack() {
        let depth = 100_000;
        let mut nodes = vec![graspgraph_scene_graph::Node::new("workspace")];
        for k in 0..depth {
            nodes[k].contains = vec![format!("n{k}")];
            nodes.push(graspgraph_scene_graph::Node::new(format!("n{k}")));
        }
        let mut cyclic = nodes.clone();
        let graph = SceneGraph::from_nodes(nodes).expect("a chain is valid");
        assert_eq!(graph.depth("n99999"), Some(depth));
        cyclic[depth].contains = vec!["n0".into()];
        match SceneGraph::from_nodes(cyclic) {
            Err(SceneGraphError::Invalid(errors)) => assert!(errors.0.iter().any(|e| {
                matches!(e, ValidationError::ContainmentCycle { cycle } if cycle.len() == depth)
            })),
            other => panic!("a cycle through the whole chain was accepted: {other:?}"),
        }
    }

    /// Regression: `graph show` of a 20,000-deep chain wrote 400 MB (indentation grows with depth).
    #[test]
    fn renderings_of_a_deep_chain_grow_linearly() {
        let depth = 2000;
        let mut nodes = vec![graspgraph_scene_graph::Node::new("workspace")];
        for k in 0..depth {
            nodes[k].contains = vec![format!("n{k}")];
            nodes.push(graspgraph_scene_graph::Node::new(format!("n{k}")));
        }
        let graph = SceneGraph::from_nodes(nodes).expect("a chain is valid");
        let tree = graph.to_tree_text();
        let compact = graph.to_compact_text();
        assert!(tree.lines().all(|l| l.len() < 120), "tree lines stay short");
        assert!(
            compact.lines().all(|l| l.len() < 400),
            "compact lines stay short"
        );
        assert!(
            tree.contains("[depth 2000] n1999"),
            "the depth is written out"
        );
    }

    #[test]
    fn contains_entry_naming_no_node() {
        let text =
            json!({"workspace": node(&["table"]), "table": node(&["aple"]), "apple": node(&[])});
        let errors = errors_of(&text.to_string());
        assert!(errors.contains(&ValidationError::UnknownContained {
            container: "table".into(),
            missing: "aple".into(),
            suggestions: vec!["apple".into()],
        }));
        assert!(
            errors[0].to_string().starts_with("table: "),
            "{}",
            errors[0]
        );
        assert!(errors[0].to_string().contains("did you mean `apple`"));
    }

    #[test]
    fn node_inside_two_containers() {
        let text = json!({"workspace": node(&["a", "b"]), "a": node(&["x"]), "b": node(&["x"]), "x": node(&[])});
        assert_eq!(
            errors_of(&text.to_string()),
            vec![ValidationError::MultipleContainers {
                node: "x".into(),
                containers: vec!["a".into(), "b".into()]
            }]
        );
    }

    #[test]
    fn containment_cycle() {
        let text = json!({"workspace": node(&[]), "a": node(&["b"]), "b": node(&["c"]), "c": node(&["a"])});
        let errors = errors_of(&text.to_string());
        assert_eq!(
            errors,
            vec![ValidationError::ContainmentCycle {
                cycle: vec!["a".into(), "b".into(), "c".into()]
            }]
        );
        assert_eq!(
            errors[0].to_string(),
            "a: containment cycle a contains b contains c contains a"
        );
    }

    #[test]
    fn node_containing_itself_is_a_cycle() {
        let text = json!({"workspace": node(&["a"]), "a": node(&["a"])});
        assert!(
            errors_of(&text.to_string()).contains(&ValidationError::ContainmentCycle {
                cycle: vec!["a".into()]
            })
        );
    }

    #[test]
    fn no_root() {
        let text = json!({"table": node(&["apple"]), "apple": node(&[])});
        let errors = errors_of(&text.to_string());
        assert!(errors.contains(&ValidationError::MissingRoot));
        assert!(errors.contains(&ValidationError::Uncontained {
            node: "table".into()
        }));
    }

    #[test]
    fn root_inside_a_container() {
        let text = json!({"workspace": node(&["table"]), "table": node(&["workspace"])});
        assert!(
            errors_of(&text.to_string()).contains(&ValidationError::RootContained {
                container: "table".into()
            })
        );
    }

    #[test]
    fn second_root() {
        let text = json!({"workspace": node(&[]), "shelf": node(&[])});
        assert_eq!(
            errors_of(&text.to_string()),
            vec![ValidationError::Uncontained {
                node: "shelf".into()
            }]
        );
    }

    #[test]
    fn coordinates_not_three_finite_numbers() {
        for bad in [
            json!([0.1, 0.2]),
            json!(["0.1", 0.2, 0.3]),
            json!("0.1, 0.2, 0.3"),
        ] {
            let mut apple = node(&[]);
            apple["coordinates"] = bad.clone();
            let text = json!({"workspace": node(&["apple"]), "apple": apple});
            let errors = errors_of(&text.to_string());
            assert!(
                matches!(errors.as_slice(), [ValidationError::InvalidCoordinates { node, .. }] if node == "apple"),
                "{bad}: {errors:?}"
            );
        }
        // JSON has no NaN or infinity; an out-of-range literal is rejected by the parser.
        let text = r#"{"workspace": {"contains": [], "coordinates": [1e999, 0, 0]}}"#;
        assert!(matches!(
            SceneGraph::from_json_str(text),
            Err(SceneGraphError::Json { .. })
        ));
    }

    #[test]
    fn duplicate_json_keys() {
        let text = r#"{
            "workspace": {"contains": ["apple"]},
            "apple": {"contains": [], "things_to_know": "red", "things_to_know": "green"},
            "apple": {"contains": []}
        }"#;
        assert_eq!(
            errors_of(text),
            vec![
                ValidationError::DuplicateKey {
                    node: Some("apple".into()),
                    path: "apple".into(),
                    key: "things_to_know".into()
                },
                ValidationError::DuplicateKey {
                    node: Some("apple".into()),
                    path: String::new(),
                    key: "apple".into()
                },
            ]
        );
    }

    #[test]
    fn duplicate_contains_entry() {
        let text = json!({"workspace": node(&["apple", "apple"]), "apple": node(&[])});
        assert_eq!(
            errors_of(&text.to_string()),
            vec![ValidationError::DuplicateContainsEntry {
                container: "workspace".into(),
                entry: "apple".into()
            }]
        );
    }

    #[test]
    fn wrong_json_types() {
        let text = r#"{"workspace": {"contains": "apple", "affordance": [1], "position_in_cartesian_space": null},
                       "apple": 3}"#;
        let errors = errors_of(text);
        let wrong = |node: &str, field: &str| {
            errors.iter().any(|e| matches!(e, ValidationError::WrongType { node: n, field: f, .. } if n == node && f == field))
        };
        assert!(wrong("workspace", "contains"));
        assert!(wrong("workspace", "affordance"));
        assert!(wrong("workspace", "position_in_cartesian_space"));
        assert!(errors.contains(&ValidationError::NodeNotAnObject {
            node: "apple".into(),
            found: "a number"
        }));
        assert_eq!(
            errors_of("[1, 2]"),
            vec![ValidationError::NotAnObject { found: "a list" }]
        );
    }

    #[test]
    fn empty_node_name() {
        let text = json!({"workspace": node(&[""]), "": node(&[])});
        assert!(errors_of(&text.to_string()).contains(&ValidationError::EmptyName));
    }

    #[test]
    fn not_json_reports_line_and_column() {
        match SceneGraph::from_json_str("{\n  \"workspace\": {,\n}") {
            Err(SceneGraphError::Json { line, .. }) => assert_eq!(line, 2),
            other => panic!("expected a JSON error, got {other:?}"),
        }
    }

    #[test]
    fn every_error_line_starts_with_the_node() {
        let text = json!({"workspace": node(&["a", "b", "ghost"]), "a": node(&["x"]), "b": node(&["x"]), "x": node(&[]), "lost": node(&[])});
        for error in errors_of(&text.to_string()) {
            let line = error.to_string();
            let node = line.split(':').next().unwrap_or_default();
            assert!(
                ["workspace", "x", "lost"].contains(&node),
                "error line does not start with its node: {line}"
            );
        }
    }
}

mod edits {
    use super::*;

    #[test]
    fn the_paper_run_reproduced_with_tool_edits() {
        let mut graph = initial();
        graph
            .edit(
                "large_box",
                "contains",
                &json!(["orange", "apple", "lemon"]),
            )
            .expect("edit");
        graph
            .edit("small_box", "contains", &json!("garlic, red_onion"))
            .expect("edit");
        for (name, place) in [
            ("orange", "large_box"),
            ("apple", "large_box"),
            ("lemon", "large_box"),
            ("garlic", "small_box"),
            ("red_onion", "small_box"),
        ] {
            graph
                .edit(
                    name,
                    "position_in_cartesian_space",
                    &json!(format!("inside {place}")),
                )
                .expect("edit");
        }
        assert_eq!(graph, final_graph());
    }

    #[test]
    fn emptying_a_box_puts_its_contents_where_the_box_is() {
        let mut graph = final_graph();
        // The paper's example: edit_scene_graph("box", "contains", None).
        graph
            .edit("small_box", "contains", &json!(null))
            .expect("edit");
        assert_eq!(graph.parent("garlic"), Some("table"));
        assert_eq!(graph.parent("red_onion"), Some("table"));
        assert!(graph.children("small_box").is_empty());
    }

    #[test]
    fn add_object_goes_on_the_table_by_default() {
        let mut graph = initial();
        let patch = graph
            .add_object(&json!({
                "object_name": "temporary_point",
                "affordance": "placeable",
                "position_in_cartesian_space": "Position is explicitly defined",
                "things_to_know": "A free spot between the apple and the lemon.",
                "coordinates": ["0.1", "-0.5", "0.02"],
                "contains": "None"
            }))
            .expect("add");
        assert_eq!(graph.parent("temporary_point"), Some("table"));
        let point = graph.node("temporary_point").expect("added");
        assert_eq!(point.coordinates, Some([0.1, -0.5, 0.02]));
        assert_eq!(point.affordance, vec!["placeable"]);
        assert_eq!(graph.names().last(), Some("temporary_point"));
        let changed: Vec<&str> = patch.changes.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(changed, vec!["table", "temporary_point"]);
    }

    #[test]
    fn add_object_with_contents_and_container() {
        let mut graph = initial();
        graph
            .add_object(&json!({"object_name": "tray", "contains": ["apple", "lemon"], "container": "large_box"}))
            .expect("add");
        assert_eq!(
            graph.path_to_root("apple"),
            vec!["apple", "tray", "large_box", "table", "workspace"]
        );
        assert!(!graph.children("table").contains(&"apple"));
    }

    #[test]
    fn rejected_edits_leave_the_graph_unchanged() {
        let mut graph = final_graph();
        let before = graph.clone();
        let attempts: Vec<Result<_, SceneGraphError>> = vec![
            graph.edit("large_box", "contains", &json!(["table"])),
            graph.edit("orange", "contains", &json!(["large_box"])),
            graph.edit("orange", "coordinates", &json!([1, 2])),
            graph.edit("orange", "coordinates", &json!("somewhere")),
            graph.edit("orange", "colour", &json!("orange")),
            graph.edit("ornage", "coordinates", &json!([1, 2, 3])),
            graph.edit("workspace", "contains", &json!([])),
            graph.edit("orange", "name", &json!("tangerine")),
            graph.edit("table", "contains", &json!(["workspace"])),
            graph.add_object(&json!({"object_name": "apple"})),
            graph.add_object(&json!({"object_name": "pear", "container": "fridge"})),
            graph.add_object(&json!({"object_name": "pear", "colour": "green"})),
            graph.add_object(&json!({"object_name": ""})),
            graph.add_object(&json!({"object_name": "pear", "affordance": 3})),
            graph.add_object(
                &json!({"object_name": "lid", "contains": ["large_box"], "container": "large_box"}),
            ),
            graph.move_node("table", "orange"),
            graph.move_node("workspace", "table"),
            graph.set_coordinates("apple", Some([f64::NAN, 0.0, 0.0])),
        ];
        for attempt in attempts {
            assert!(attempt.is_err(), "{attempt:?}");
        }
        assert_eq!(graph, before);
    }

    #[test]
    fn errors_for_models_say_what_to_do() {
        let mut graph = initial();
        let unknown = graph
            .edit("red onion", "contains", &json!([]))
            .expect_err("must be rejected");
        assert!(
            unknown.to_string().contains("did you mean `red_onion`"),
            "{unknown}"
        );
        let attribute = graph
            .edit("apple", "coordinate", &json!([0, 0, 0]))
            .expect_err("must be rejected");
        assert!(
            attribute.to_string().contains("did you mean `coordinates`"),
            "{attribute}"
        );
        let value = graph
            .edit("apple", "coordinates", &json!("left of the lemon"))
            .expect_err("must be rejected");
        assert!(value.to_string().contains("[x, y, z]"), "{value}");
        let unnamed = graph
            .add_object(&json!({"affordance": ["pickable"]}))
            .expect_err("must be rejected");
        assert!(
            unnamed
                .to_string()
                .starts_with("value for `object_name` is not usable"),
            "{unnamed}"
        );
        let exists = graph
            .add_object(&json!({"object_name": "apple"}))
            .expect_err("must be rejected");
        assert!(exists.to_string().contains("edit_scenegraph"), "{exists}");
    }

    #[test]
    fn standard_attribute_names_tolerate_case_and_spaces() {
        let mut graph = initial();
        graph
            .edit("apple", "Things to know", &json!("Bruised on one side."))
            .expect("edit");
        assert_eq!(
            graph.node("apple").map(|n| n.things_to_know.as_str()),
            Some("Bruised on one side.")
        );
        graph
            .edit("large_box", " CONTAINS ", &json!(["apple"]))
            .expect("edit");
        assert_eq!(graph.parent("apple"), Some("large_box"));
    }

    #[test]
    fn typed_moves_and_coordinates() {
        let mut graph = initial();
        graph.move_node("orange", "large_box").expect("move");
        assert_eq!(graph.parent("orange"), Some("large_box"));
        assert!(!graph.children("table").contains(&"orange"));
        assert!(
            graph
                .move_node("orange", "large_box")
                .expect("no-op")
                .is_empty()
        );
        graph
            .set_coordinates("orange", Some([0.1, -0.6, 0.05]))
            .expect("set");
        assert_eq!(
            graph.node("orange").and_then(|n| n.coordinates),
            Some([0.1, -0.6, 0.05])
        );
        graph.set_coordinates("orange", None).expect("forget");
        assert_eq!(graph.node("orange").and_then(|n| n.coordinates), None);
    }

    #[test]
    fn edit_from_tool_arguments() {
        let mut graph = initial();
        graph
            .edit_from_arguments(&json!({"node_name": "apple", "attribute_name": "coordinates", "value": "[0.1, 0.2, 0.3]"}))
            .expect("edit");
        assert_eq!(
            graph.node("apple").and_then(|n| n.coordinates),
            Some([0.1, 0.2, 0.3])
        );
        assert!(graph.edit_from_arguments(&json!({"node_name": 3})).is_err());
    }

    #[test]
    fn patches_undo_and_redo_exactly() {
        let mut graph = initial();
        let before = graph.clone();
        let patch = graph
            .add_object(&json!({"object_name": "tray", "contains": ["apple"]}))
            .expect("add");
        let after = graph.clone();
        graph.apply_patch(&patch.inverse()).expect("undo");
        assert_eq!(graph, before);
        graph.apply_patch(&patch).expect("redo");
        assert_eq!(graph, after);
        assert!(
            graph.apply_patch(&patch).is_err(),
            "a patch applies only to its 'before' state"
        );
    }
}

mod diffs {
    use super::*;
    use graspgraph_scene_graph::{Change, diff};

    #[test]
    fn initial_to_final_is_the_papers_five_moves() {
        let changes = diff(&initial(), &final_graph(), 0.001);
        let moves: Vec<String> = changes
            .iter()
            .filter(|c| matches!(c, Change::Moved { .. }))
            .map(ToString::to_string)
            .collect();
        assert_eq!(
            moves,
            vec![
                "orange: table -> large_box",
                "apple: table -> large_box",
                "lemon: table -> large_box",
                "garlic: table -> small_box",
                "red_onion: table -> small_box",
            ]
        );
        let others: Vec<&Change> = changes
            .iter()
            .filter(|c| !matches!(c, Change::Moved { .. }))
            .collect();
        assert_eq!(others.len(), 5, "{others:?}");
        for change in others {
            assert!(
                matches!(change, Change::AttributeChanged { attribute, before: Some(b), .. }
                    if attribute == "position_in_cartesian_space" && b == "centroid_can_be_obtained"),
                "{change}"
            );
        }
        assert!(diff(&final_graph(), &final_graph(), 0.0).is_empty());
    }
}

mod journal {
    use super::*;
    use graspgraph_scene_graph::journal::{journal_path_for, replay};
    use graspgraph_scene_graph::{Edit, JournaledGraph, Origin};

    #[test]
    fn every_edit_is_on_disk_and_reopening_rebuilds_the_graph() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("scene.json");
        let mut journaled = JournaledGraph::create(&path, initial()).expect("create");
        assert_eq!(
            journal_path_for(&path),
            dir.path().join("scene.journal.jsonl")
        );
        journaled
            .edit(Origin::Tool, "large_box", "contains", &json!(["orange"]))
            .expect("edit");
        journaled
            .set_coordinates(Origin::Perception, "apple", Some([0.1, -0.7, 0.05]))
            .expect("scan");
        assert!(
            journaled
                .edit(Origin::Tool, "nothing", "contains", &json!([]))
                .is_err()
        );
        let lines =
            std::fs::read_to_string(journaled.journal_path().expect("on disk")).expect("journal");
        assert_eq!(lines.lines().count(), 2, "rejected edits are not journaled");
        let first: serde_json::Value =
            serde_json::from_str(lines.lines().next().unwrap_or_default()).expect("JSON line");
        assert_eq!(first["origin"], "tool");
        assert_eq!(first["edit"]["op"], "edit");
        assert_eq!(first["patch"][0]["node"], "table");
        assert_eq!(first["patch"][1]["before"]["contains"], json!([]));
        assert_eq!(first["patch"][1]["after"]["contains"], json!(["orange"]));

        let current = journaled.graph().clone();
        drop(journaled);
        let reopened = JournaledGraph::open(&path).expect("open");
        assert_eq!(reopened.graph(), &current);
        assert_eq!(reopened.initial(), &initial());
        assert_eq!(reopened.entries().len(), 2);
        assert_eq!(
            replay(&initial(), reopened.entries()).expect("replay"),
            current
        );
    }

    #[test]
    fn undo_reverts_the_last_edits_and_is_journaled() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("scene.json");
        let mut journaled = JournaledGraph::create(&path, initial()).expect("create");
        journaled
            .add_object(
                Origin::Tool,
                &json!({"object_name": "tray", "contains": ["apple"]}),
            )
            .expect("add");
        let after_add = journaled.graph().clone();
        journaled
            .move_node(Origin::Execution, "lemon", "tray")
            .expect("move");
        journaled
            .move_node(Origin::Execution, "orange", "tray")
            .expect("move");
        journaled.undo(Origin::User, 2).expect("undo");
        assert_eq!(journaled.graph(), &after_add);
        assert_eq!(journaled.undoable(), 1);
        assert!(matches!(
            journaled.undo(Origin::User, 2),
            Err(SceneGraphError::NothingToUndo {
                requested: 2,
                available: 1
            })
        ));
        journaled.undo(Origin::User, 1).expect("undo");
        assert_eq!(journaled.graph(), &initial());
        assert!(matches!(
            journaled.entries().last().map(|e| &e.edit),
            Some(Edit::Undo { count: 1 })
        ));
        drop(journaled);
        let reopened = JournaledGraph::open(&path).expect("open");
        assert_eq!(reopened.graph(), &initial());
        assert_eq!(reopened.undoable(), 0);
    }

    #[test]
    fn an_in_memory_journal_replays_and_undoes() {
        let mut journaled = JournaledGraph::in_memory(initial());
        assert!(journaled.journal_path().is_none());
        journaled
            .edit(Origin::Tool, "small_box", "contains", &json!(["garlic"]))
            .expect("edit");
        journaled
            .set_coordinates(Origin::Perception, "garlic", Some([0.2, -0.67, 0.16]))
            .expect("scan");
        assert_eq!(
            replay(journaled.initial(), journaled.entries()).expect("replay"),
            *journaled.graph()
        );
        journaled.undo(Origin::User, 2).expect("undo");
        assert_eq!(journaled.graph(), &initial());
    }

    /// Regression: a journal whose last line a kill or a full disk cut off could not be opened,
    /// so an interrupted run could not be continued from it.
    #[test]
    fn a_torn_last_journal_line_is_dropped_and_reported_and_appends_go_on() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("scene.json");
        let mut journaled = JournaledGraph::create(&path, initial()).expect("create");
        journaled
            .move_node(Origin::User, "apple", "large_box")
            .expect("move");
        let after_move = journaled.graph().clone();
        let journal = journaled.journal_path().expect("on disk").to_owned();
        drop(journaled);
        let mut text = std::fs::read_to_string(&journal).expect("journal");
        text.push_str("{\"seq\": 1, \"time_unix");
        std::fs::write(&journal, text).expect("write");
        let mut reopened = JournaledGraph::open(&path).expect("a torn tail is not fatal");
        assert_eq!(reopened.graph(), &after_move);
        let torn = reopened.torn_tail().expect("reported");
        assert_eq!(torn.line, 2);
        reopened
            .move_node(Origin::User, "orange", "large_box")
            .expect("move");
        let current = reopened.graph().clone();
        drop(reopened);
        let again = JournaledGraph::open(&path).expect("open");
        assert_eq!(again.graph(), &current);
        assert_eq!(again.torn_tail(), None);
        assert_eq!(again.entries().len(), 2);
    }

    #[test]
    fn a_batch_is_one_journal_line_and_all_or_nothing() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("scene.json");
        let mut journaled = JournaledGraph::create(&path, initial()).expect("create");
        let cause = json!({"motion": "place_object", "target": "large_box"});
        journaled
            .batch(Origin::Execution, cause.clone(), |batch| {
                batch.move_node("apple", "large_box")?;
                batch.edit(
                    "apple",
                    "position_in_cartesian_space",
                    &json!("inside large_box"),
                )?;
                batch.set_coordinates("apple", None)
            })
            .expect("batch");
        let failed = journaled.batch(Origin::Execution, cause.clone(), |batch| {
            batch.move_node("orange", "large_box")?;
            batch.move_node("ghost", "large_box")
        });
        assert!(failed.is_err());
        assert_eq!(
            journaled.graph().parent("orange"),
            initial().parent("orange")
        );
        assert_eq!(journaled.entries().len(), 1);
        let current = journaled.graph().clone();
        drop(journaled);
        let lines = std::fs::read_to_string(journal_path_for(&path)).expect("journal");
        assert_eq!(lines.lines().count(), 1);
        let reopened = JournaledGraph::open(&path).expect("open");
        assert_eq!(reopened.graph(), &current);
        assert_eq!(reopened.graph().parent("apple"), Some("large_box"));
        match &reopened.entries()[0].edit {
            Edit::Batch { cause: c, edits } => {
                assert_eq!(c, &cause);
                assert_eq!(edits.len(), 3);
            }
            other => panic!("not a batch: {other:?}"),
        }
    }

    #[test]
    fn a_corrupt_journal_line_is_reported_with_its_number() {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("scene.json");
        let mut journaled = JournaledGraph::create(&path, initial()).expect("create");
        journaled
            .move_node(Origin::User, "apple", "large_box")
            .expect("move");
        let journal = journaled.journal_path().expect("on disk").to_owned();
        drop(journaled);
        let mut text = std::fs::read_to_string(&journal).expect("journal");
        text.push_str("{\"seq\": 1, \"truncated\n");
        std::fs::write(&journal, text).expect("write");
        assert!(matches!(
            JournaledGraph::open(&path),
            Err(SceneGraphError::Journal { line: 2, .. })
        ));
    }
}

mod properties {
    use super::*;
    use graspgraph_scene_graph::journal::replay;
    use graspgraph_scene_graph::{JournaledGraph, Origin};
    use proptest::prelude::*;

    /// Values of the forms models send, good and bad.
    fn model_value() -> impl Strategy<Value = serde_json::Value> {
        prop_oneof![
            Just(json!(null)),
            Just(json!([])),
            Just(json!("None")),
            Just(json!(["pickable", "edible"])),
            Just(json!("inside large_box")),
            Just(json!([0.1, -0.6, 0.15])),
            Just(json!("[0.2, -0.5, 0.1]")),
            Just(json!(["0.1", "0.2"])),
            Just(json!({"x": 1})),
            Just(json!(7)),
            (0usize..12).prop_map(|i| json!([NAMES[i]])),
            (0usize..12, 0usize..12).prop_map(|(i, j)| json!([NAMES[i], NAMES[j]])),
            (0usize..12).prop_map(|i| json!(NAMES[i])),
        ]
    }

    /// The fixture's names, new names, a misspelling and the root.
    const NAMES: [&str; 12] = [
        "workspace",
        "table",
        "orange",
        "apple",
        "lemon",
        "garlic",
        "red_onion",
        "small_box",
        "large_box",
        "tray",
        "bowl",
        "appel",
    ];
    const ATTRIBUTES: [&str; 7] = [
        "affordance",
        "contains",
        "position_in_cartesian_space",
        "things_to_know",
        "coordinates",
        "colour",
        "name",
    ];

    #[derive(Debug, Clone)]
    enum Op {
        Add(usize, serde_json::Value, Option<usize>),
        Edit(usize, usize, serde_json::Value),
        Move(usize, usize),
        Coordinates(usize, Option<[f64; 3]>),
        Undo(usize),
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            1 => (0usize..12, model_value(), proptest::option::of(0usize..12))
                .prop_map(|(n, contains, container)| Op::Add(n, contains, container)),
            3 => (0usize..12, 0usize..7, model_value()).prop_map(|(n, a, v)| Op::Edit(n, a, v)),
            2 => (0usize..12, 0usize..12).prop_map(|(n, c)| Op::Move(n, c)),
            1 => (0usize..12, proptest::option::of(proptest::array::uniform3(-1.0f64..1.0)))
                .prop_map(|(n, c)| Op::Coordinates(n, c)),
            1 => (1usize..3).prop_map(Op::Undo),
        ]
    }

    fn apply(graph: &mut JournaledGraph, op: &Op) -> Result<(), SceneGraphError> {
        match op {
            Op::Add(name, contains, container) => {
                let mut arguments = json!({"object_name": NAMES[*name], "contains": contains});
                if let Some(container) = container {
                    arguments["container"] = json!(NAMES[*container]);
                }
                graph.add_object(Origin::Tool, &arguments)
            }
            Op::Edit(name, attribute, value) => {
                graph.edit(Origin::Tool, NAMES[*name], ATTRIBUTES[*attribute], value)
            }
            Op::Move(name, container) => {
                graph.move_node(Origin::Execution, NAMES[*name], NAMES[*container])
            }
            Op::Coordinates(name, xyz) => {
                graph.set_coordinates(Origin::Perception, NAMES[*name], *xyz)
            }
            Op::Undo(count) => graph.undo(Origin::User, *count),
        }
        .map(|_| ())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

        #[test]
        fn random_edits_keep_the_graph_valid_and_replay_rebuilds_it(ops in proptest::collection::vec(op(), 1..24)) {
            let dir = tempfile::tempdir().expect("temporary directory");
            let path = dir.path().join("scene.json");
            let mut graph = JournaledGraph::create(&path, initial()).expect("create");
            for op in &ops {
                let before = graph.graph().clone();
                if apply(&mut graph, op).is_err() {
                    prop_assert_eq!(graph.graph(), &before, "a rejected edit changed the graph: {:?}", op);
                }
                // Validity: what the graph writes loads again (loading validates) as the same graph.
                let written = graph.graph().to_json_pretty();
                let reloaded = SceneGraph::from_json_str(&written);
                prop_assert!(reloaded.is_ok(), "invalid after {:?}: {:?}", op, reloaded);
                prop_assert_eq!(&reloaded.expect("checked"), graph.graph());
            }
            let current = graph.graph().clone();
            prop_assert_eq!(replay(&initial(), graph.entries()).expect("replay"), current.clone());
            drop(graph);
            let reopened = JournaledGraph::open(&path).expect("reopen");
            prop_assert_eq!(reopened.graph(), &current);
        }

        #[test]
        fn arbitrary_json_values_never_panic(value in arbitrary_json()) {
            let _ = SceneGraph::from_json_value(&value);
            let _ = SceneGraph::from_json_str(&value.to_string());
            let mut graph = initial();
            let _ = graph.add_object(&value);
            let _ = graph.edit_from_arguments(&value);
            let _ = graph.edit("apple", "coordinates", &value);
            let _ = graph.edit("table", "contains", &value);
        }
    }

    fn arbitrary_json() -> impl Strategy<Value = serde_json::Value> {
        let leaf = prop_oneof![
            Just(serde_json::Value::Null),
            any::<bool>().prop_map(serde_json::Value::from),
            any::<f64>().prop_map(serde_json::Value::from),
            (0usize..12).prop_map(|i| serde_json::Value::from(NAMES[i])),
            "\\PC{0,12}".prop_map(serde_json::Value::from),
        ];
        leaf.prop_recursive(4, 48, 6, |inner| {
            prop_oneof![
                proptest::collection::vec(inner.clone(), 0..6).prop_map(serde_json::Value::from),
                proptest::collection::vec(
                    ((0usize..12).prop_map(|i| NAMES[i].to_owned()), inner),
                    0..6
                )
                .prop_map(|entries| serde_json::Value::Object(entries.into_iter().collect())),
            ]
        })
    }
}

mod exports {
    use super::*;
    use graspgraph_scene_graph::EdgesKey;
    use std::io::Write as _;
    use std::process::{Command, Stdio};

    /// Reads the export with the installed NetworkX's default `node_link_graph`, when Python has
    /// NetworkX (the paper's stack); prints why and passes when it does not.
    #[test]
    fn networkx_reads_the_export_with_its_defaults() {
        let probe = Command::new("python3")
            .args(["-c", "import networkx; print(networkx.__version__)"])
            .output();
        let Some(version) = probe
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
        else {
            eprintln!("python3 with networkx not found: NetworkX read-back not checked");
            return;
        };
        let mut parts = version.split('.').map(|p| p.parse::<u32>().unwrap_or(0));
        let (major, minor) = (parts.next().unwrap_or(0), parts.next().unwrap_or(0));
        let key = if (major, minor) >= (3, 6) {
            EdgesKey::Edges
        } else {
            EdgesKey::Links
        };
        let data = final_graph().to_networkx_json(key).to_string();
        let script = "import json, sys, networkx as nx\n\
            g = nx.node_link_graph(json.load(sys.stdin))\n\
            print(type(g).__name__, g.number_of_nodes(), g.number_of_edges(), \
            sorted(g.successors('large_box')), g.nodes['small_box']['coordinates'][0])";
        let mut child = Command::new("python3")
            .args(["-c", script])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("python3 runs");
        child
            .stdin
            .take()
            .expect("stdin is piped")
            .write_all(data.as_bytes())
            .expect("write to python");
        let output = child.wait_with_output().expect("python3 finishes");
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        assert_eq!(
            String::from_utf8_lossy(&output.stdout).trim(),
            "DiGraph 9 8 ['apple', 'lemon', 'orange'] 0.19957663118839264"
        );
    }
}

/// The parsers of outside text, fuzzed (`graspgraph_fuzz`): a graph file, a journal beside it,
/// the scene-graph tools' arguments. `./dev fuzz` runs the same targets a million times each.
mod fuzz {
    use super::*;
    use graspgraph_fuzz::{Target, join, split, text};
    use graspgraph_scene_graph::journal::{journal_path_for, replay};
    use graspgraph_scene_graph::{EdgesKey, JournaledGraph, Origin, check_name};
    use proptest::prelude::*;

    /// Names and keys of the format, for mutations to insert.
    const WORDS: [&str; 12] = [
        "\"workspace\"",
        "\"table\"",
        "\"affordance\"",
        "\"contains\"",
        "\"position_in_cartesian_space\"",
        "\"things_to_know\"",
        "\"coordinates\"",
        "\"orange\": {}, ",
        "[0.1, -0.6, 0.15]",
        "[\"apple\", \"apple\"]",
        "\"id\"",
        "\"large_box\"",
    ];

    /// What must hold of any text loaded as a graph: a graph loads valid (printable names, and
    /// it writes out and loads back as itself, every rendering works) or is refused with at
    /// least one problem named.
    fn check_graph_text(text: &str) {
        match SceneGraph::from_json_str(text) {
            Ok(graph) => check_graph(&graph),
            Err(SceneGraphError::Invalid(errors)) => {
                assert!(!errors.0.is_empty(), "refused without a reason");
                assert!(errors.0.iter().all(|e| !e.to_string().is_empty()));
            }
            Err(SceneGraphError::Json { message, .. }) => assert!(!message.is_empty()),
            Err(other) => panic!("loading text failed otherwise: {other}"),
        }
    }

    fn check_graph(graph: &SceneGraph) {
        for name in graph.names() {
            assert!(check_name(name).is_ok(), "name {name:?} got through");
        }
        let again = SceneGraph::from_json_str(&graph.to_json_pretty());
        assert_eq!(again.as_ref().ok(), Some(graph), "{again:?}");
        let _ = (
            graph.to_compact_text(),
            graph.to_tree_text(),
            graph.to_dot(),
        );
        let networkx = graph.to_networkx_json(EdgesKey::Edges);
        let ids: Vec<&str> = networkx["nodes"]
            .as_array()
            .map(|nodes| nodes.iter().filter_map(|n| n["id"].as_str()).collect())
            .unwrap_or_default();
        assert_eq!(ids, graph.names().collect::<Vec<_>>(), "NetworkX ids");
    }

    /// A valid graph of up to 16 nodes: each node inside an earlier one, random attributes.
    fn valid_graph() -> impl Strategy<Value = String> {
        let node = (
            any::<prop::sample::Index>(),
            "[a-z][a-z0-9_ ]{0,10}",
            proptest::collection::vec(
                prop::sample::select(vec!["pickable", "edible", "container", "fixed in space"]),
                0..3,
            ),
            "\\PC{0,24}",
            proptest::option::of(proptest::array::uniform3(-2.0f64..2.0)),
        );
        proptest::collection::vec(node, 0..16).prop_map(|nodes| {
            let mut names = vec![ROOT_NAME.to_owned()];
            let mut contains: Vec<Vec<String>> = vec![Vec::new()];
            for (index, (parent, name, ..)) in nodes.iter().enumerate() {
                let name = format!("{name}_{index}");
                contains[parent.index(names.len())].push(name.clone());
                names.push(name);
                contains.push(Vec::new());
            }
            let mut document = serde_json::Map::new();
            document.insert(ROOT_NAME.into(), node_json(&contains[0], &[], "", None));
            for (index, (_, _, affordance, note, xyz)) in nodes.iter().enumerate() {
                document.insert(
                    names[index + 1].clone(),
                    node_json(&contains[index + 1], affordance, note, *xyz),
                );
            }
            serde_json::to_string_pretty(&document).unwrap_or_default()
        })
    }

    const ROOT_NAME: &str = "workspace";

    fn node_json(
        contains: &[String],
        affordance: &[&str],
        note: &str,
        xyz: Option<[f64; 3]>,
    ) -> serde_json::Value {
        json!({"affordance": affordance, "contains": contains,
               "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": note,
               "coordinates": xyz.map_or_else(Vec::new, |c| c.to_vec())})
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// The generator's graphs are valid: what `graph_json` feeds the parser includes
        /// documents that must load, and they round-trip.
        #[test]
        fn generated_graphs_load_and_write_back_as_themselves(text in valid_graph()) {
            let graph = SceneGraph::from_json_str(&text);
            prop_assert!(graph.is_ok(), "{text}: {graph:?}");
            check_graph(&graph.expect("checked"));
        }
    }

    #[test]
    fn graph_json() {
        Target::new("graph_json", env!("CARGO_MANIFEST_DIR"))
            .seeds([INITIAL, FINAL])
            .words(WORDS)
            .generate(valid_graph().prop_map(String::into_bytes))
            .cases(1000)
            .run(|input| check_graph_text(&text(input)));
    }

    /// A journal as `JournaledGraph` writes it: the paper's initial graph and a few edits.
    fn journal_seed() -> String {
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("scene.json");
        let mut graph = JournaledGraph::create(&path, initial()).expect("create");
        graph
            .edit(Origin::Tool, "large_box", "contains", &json!(["orange"]))
            .expect("edit");
        graph
            .set_coordinates(Origin::Perception, "apple", Some([0.1, -0.7, 0.05]))
            .expect("scan");
        graph
            .add_object(
                Origin::Tool,
                &json!({"object_name": "tray", "contains": ["lemon"]}),
            )
            .expect("add");
        graph
            .move_node(Origin::Execution, "garlic", "tray")
            .expect("move");
        graph.undo(Origin::User, 1).expect("undo");
        std::fs::read_to_string(journal_path_for(&path)).expect("journal")
    }

    /// A graph file and its journal (joined by the separator): opening them ends in a graph
    /// that is the initial one with the journal replayed, and valid, or in an error.
    #[test]
    fn journal_jsonl() {
        // In memory where the system has a tmpfs: the target writes two files per input.
        let dir = tempfile::tempdir_in("/dev/shm")
            .or_else(|_| tempfile::tempdir())
            .expect("temporary directory");
        let path = dir.path().join("scene.json");
        let journal = journal_path_for(&path);
        Target::new("journal_jsonl", env!("CARGO_MANIFEST_DIR"))
            .seeds([join([INITIAL, &journal_seed()]), join([FINAL, ""])])
            .words(WORDS.iter().copied().chain([
                "{\"op\": \"undo\", \"count\": 18446744073709551615}",
                "\"patch\"",
                "\"before\"",
                "\"after\"",
            ]))
            .cases(400)
            .run(|input| {
                let [graph_text, journal_text] = split(input, 2)[..] else {
                    unreachable!("split gives two parts")
                };
                std::fs::write(&path, graph_text).expect("write the graph");
                std::fs::write(&journal, journal_text).expect("write the journal");
                if let Ok(opened) = JournaledGraph::open(&path) {
                    check_graph(opened.graph());
                    let rebuilt = replay(opened.initial(), opened.entries()).expect("it opened");
                    assert_eq!(&rebuilt, opened.graph());
                    assert!(opened.undoable() <= opened.entries().len());
                }
            });
    }

    /// The arguments of `add_object_to_scenegraph` and `edit_scenegraph` as a model writes
    /// them: an edit is applied whole (the graph stays valid, the patch's inverse restores it)
    /// or refused with the graph unchanged.
    #[test]
    fn tool_arguments() {
        let initial = initial();
        Target::new("tool_arguments", env!("CARGO_MANIFEST_DIR"))
            .seeds([
                r#"{"object_name": "tray", "affordance": ["container"], "contains": ["apple", "lemon"], "container": "table", "coordinates": [0.3, -0.6, 0.01]}"#,
                r#"{"object_name": "knife", "affordance": "pickable, sharp", "coordinates": "[0.1, -0.5, 0.02]", "things_to_know": "A knife."}"#,
                r#"{"node_name": "large_box", "attribute_name": "contains", "value": ["orange", "apple"]}"#,
                r#"{"node_name": "apple", "attribute_name": "coordinates", "value": "0.1, -0.6, 0.05"}"#,
                r#"{"node_name": "table", "attribute_name": "things_to_know", "value": "Wooden."}"#,
                r#"{"node_name": "orange", "attribute_name": "colour", "value": "orange"}"#,
            ])
            .words(WORDS.iter().copied().chain([
                "\"object_name\"",
                "\"container\"",
                "\"node_name\"",
                "\"attribute_name\"",
                "\"value\"",
            ]))
            .cases(1500)
            .run(|input| {
                let Ok(arguments) = serde_json::from_str::<serde_json::Value>(&text(input)) else {
                    return;
                };
                for add in [true, false] {
                    let mut graph = initial.clone();
                    let result = if add {
                        graph.add_object(&arguments)
                    } else {
                        graph.edit_from_arguments(&arguments)
                    };
                    match result {
                        Ok(patch) => {
                            check_graph(&graph);
                            let mut undone = graph.clone();
                            undone.apply_patch(&patch.inverse()).expect("an inverse applies");
                            assert_eq!(undone, initial, "the inverse restores the graph");
                        }
                        Err(error) => {
                            assert_eq!(graph, initial, "a refused edit changed the graph");
                            assert!(!error.to_string().is_empty());
                        }
                    }
                }
            });
    }
}
