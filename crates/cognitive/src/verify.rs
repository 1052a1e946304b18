//! Plan verification: a whole plan run through the symbolic tool model, and the goal judged on
//! the state it leaves. This is the check the planner's repair loop uses, and the benchmark's
//! Planning Feasibility.
//!
//! Goals are judged symbolically: `inside`, `on` and `on_table` by where the bodies rest,
//! `closed` by the lid convention of [`crate::rules`], `not` and `all` as logic. `between` and
//! `near` hold when the object was put at a location point (whose coordinates a point query, an
//! AprilTag reading or the planner's own numbers gave) and has stayed there; `near` also holds when
//! the object rests in or on its target. This trusts the VLM to have pointed at the right spot, as
//! the paper's Planning Feasibility did: whether the spot really lies between the two objects is
//! for the simulator's ground truth (Task Completion Rate) to say. `hanoi_rule` is checked after
//! every step, and every breach is also reported as a violation of the step that caused it.
//! `for_all` must be expanded by the scenario first; unexpanded it does not hold.

use graspgraph_types::Predicate;

use crate::plan::Plan;
use crate::rules::{Observed, SymbolicState, offered};
use crate::violation::{Violation, ViolationList};
use graspgraph_types::{ToolName, ToolSet};

/// What checking a plan found.
#[derive(Debug, Clone)]
pub struct VerifyReport {
    /// Every broken precondition or rule, with its 1-based step, in plan order.
    pub violations: Vec<(usize, Violation)>,
    /// Whether the goal holds symbolically in the state the plan leaves, steps with violations
    /// taken as if they had worked; `None` when no goal was given. Planning Feasibility is
    /// [`VerifyReport::planning_feasible`], which also needs no violations.
    pub goal_reached_symbolically: Option<bool>,
    /// The state the plan leaves (steps with violations applied as if they had worked).
    pub final_state: SymbolicState,
}

impl VerifyReport {
    /// Whether every step's preconditions hold in sequence.
    pub fn is_feasible(&self) -> bool {
        self.violations.is_empty()
    }

    /// Planning Feasibility: feasible, and the goal (when given) reached.
    pub fn planning_feasible(&self) -> bool {
        self.is_feasible() && self.goal_reached_symbolically != Some(false)
    }

    /// The violations as `step N: ...` lines, for the model that wrote the plan.
    pub fn feedback(&self) -> String {
        ViolationList(&self.violations).to_string()
    }
}

/// Runs `plan` from `initial` through the symbolic model with `tools_offered`, and judges `goal`
/// on the result (see the module documentation).
pub fn verify(
    plan: &Plan,
    initial: &SymbolicState,
    tools_offered: &ToolSet,
    goal: Option<&Predicate>,
) -> VerifyReport {
    let mut state = initial.clone();
    let mut violations = Vec::new();
    let hanoi_rules: Vec<&[String]> = goal.map(hanoi_rules).unwrap_or_default();
    let mut broken_rules: Vec<&[String]> = Vec::new();
    let mut reported_breaches: Vec<(String, String)> = Vec::new();
    for (index, step) in plan.steps.iter().enumerate() {
        let number = index + 1;
        let mut found: Vec<Violation> = offered(step.tool, tools_offered)
            .err()
            .into_iter()
            .collect();
        if step.tool == ToolName::PlanUsingAdvancedLlm {
            found.push(Violation::PlannerInPlan);
        }
        // Each plan step is a model turn of its own.
        state.begin_turn();
        state.run(step, &Observed::AsAsked, &mut found);
        for discs in &hanoi_rules {
            for (disc, onto) in hanoi_breaches(&state, discs) {
                if !broken_rules.contains(discs) {
                    broken_rules.push(discs);
                }
                if !reported_breaches.contains(&(disc.clone(), onto.clone())) {
                    reported_breaches.push((disc.clone(), onto.clone()));
                    found.push(Violation::HanoiRuleBroken { disc, onto });
                }
            }
        }
        violations.extend(found.into_iter().map(|violation| (number, violation)));
    }
    if let Some(holding) = state.holding() {
        violations.push((
            plan.steps.len(),
            Violation::EndsHolding {
                holding: holding.to_owned(),
            },
        ));
    }
    let goal_reached_symbolically = goal.map(|goal| holds(goal, &state, &broken_rules));
    VerifyReport {
        violations,
        goal_reached_symbolically,
        final_state: state,
    }
}

/// The disc lists of every `hanoi_rule` in the goal.
fn hanoi_rules(goal: &Predicate) -> Vec<&[String]> {
    match goal {
        Predicate::HanoiRule { discs } => vec![discs.as_slice()],
        Predicate::Not { predicate } | Predicate::ForAll { predicate, .. } => {
            hanoi_rules(predicate)
        }
        Predicate::All { predicates } => predicates.iter().flat_map(hanoi_rules).collect(),
        _ => Vec::new(),
    }
}

/// Discs resting on a smaller disc now, as (disc, smaller disc under it); `discs` is smallest first.
fn hanoi_breaches(state: &SymbolicState, discs: &[String]) -> Vec<(String, String)> {
    discs
        .iter()
        .enumerate()
        .filter_map(|(size, disc)| {
            let under = state.resting_on(disc)?;
            let under_size = discs.iter().position(|d| d == under)?;
            (under_size < size).then(|| (disc.clone(), under.to_owned()))
        })
        .collect()
}

/// Whether `goal` holds in `state`; `broken_rules` are the Hanoi rules broken at some step.
fn holds(goal: &Predicate, state: &SymbolicState, broken_rules: &[&[String]]) -> bool {
    let exists = |name: &str| state.graph().contains_node(name);
    match goal {
        Predicate::Inside { object, container } => state.is_physically_inside(object, container),
        Predicate::On { object, support } => state.resting_on(object) == Some(support.as_str()),
        Predicate::OnTable { object } => {
            state.resting_on(object) == Some(graspgraph_scene_graph::DEFAULT_CONTAINER)
        }
        Predicate::Between { object, a, b } => {
            exists(a) && exists(b) && state.placed_at(object).is_some()
        }
        Predicate::Near { object, target, .. } => {
            exists(target)
                && (state.placed_at(object).is_some() || state.is_physically_inside(object, target))
        }
        Predicate::Closed { container } => state.closing_lid(container).is_some(),
        Predicate::Not { predicate } => !holds(predicate, state, broken_rules),
        Predicate::All { predicates } => predicates
            .iter()
            .all(|predicate| holds(predicate, state, broken_rules)),
        Predicate::ForAll { .. } => false,
        Predicate::HanoiRule { discs } => {
            !broken_rules.contains(&discs.as_slice()) && hanoi_breaches(state, discs).is_empty()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Step;
    use crate::test_support::*;
    use serde_json::json;

    fn inside(object: &str, container: &str) -> Predicate {
        Predicate::Inside {
            object: object.into(),
            container: container.into(),
        }
    }

    /// Exp. III-A's goal: fruits in the large box, vegetables in the small one.
    fn exp3a_goal() -> Predicate {
        Predicate::All {
            predicates: vec![
                inside("orange", "large_box"),
                inside("apple", "large_box"),
                inside("lemon", "large_box"),
                inside("garlic", "small_box"),
                inside("red_onion", "small_box"),
            ],
        }
    }

    fn move_into(object: &str, container: &str, contents: &[&str]) -> Vec<Step> {
        vec![
            pick(object),
            place(container),
            edit(container, "contains", json!(contents)),
        ]
    }

    #[test]
    fn a_correct_exp3a_plan_is_feasible_and_reaches_the_goal() {
        let mut steps = vec![scan(&["orange", "apple", "lemon", "garlic", "red_onion"])];
        steps.extend(move_into("orange", "large_box", &["orange"]));
        steps.extend(move_into("apple", "large_box", &["orange", "apple"]));
        steps.extend(move_into(
            "lemon",
            "large_box",
            &["orange", "apple", "lemon"],
        ));
        steps.extend(move_into("garlic", "small_box", &["garlic"]));
        steps.extend(move_into(
            "red_onion",
            "small_box",
            &["garlic", "red_onion"],
        ));
        let goal = exp3a_goal();
        let report = verify(&Plan::new(steps), &exp3a(), &ToolSet::vlm(), Some(&goal));
        assert!(report.is_feasible(), "{}", report.feedback());
        assert_eq!(report.goal_reached_symbolically, Some(true));
        assert!(report.planning_feasible());
        let graph = report.final_state.graph();
        assert_eq!(graph.children("table"), vec!["small_box", "large_box"]);
        assert_eq!(graph.children("small_box"), vec!["garlic", "red_onion"]);
    }

    #[test]
    fn an_incorrect_exp3a_plan_is_reported_step_by_step() {
        let steps = vec![
            pick("orange"),             // 1: not localised
            place("large_box"),         // 2
            scan(&["apple", "garlic"]), // 3
            pick("apple"),              // 4
            point("a free spot"),       // 5: camera while holding
            pick("garlic"),             // 6: hand full
            place("large_box"),         // 7
        ];
        let goal = exp3a_goal();
        let report = verify(&Plan::new(steps), &exp3a(), &ToolSet::vlm(), Some(&goal));
        let steps: Vec<usize> = report.violations.iter().map(|(step, _)| *step).collect();
        assert_eq!(steps, vec![1, 5, 6]);
        assert!(matches!(
            report.violations[0].1,
            Violation::NotLocalised { .. }
        ));
        assert!(matches!(
            report.violations[1].1,
            Violation::CameraWhileHolding { .. }
        ));
        assert_eq!(
            report.violations[2].1,
            Violation::HandFull {
                holding: "apple".into()
            }
        );
        assert_eq!(report.goal_reached_symbolically, Some(false));
        assert!(!report.planning_feasible());
        let feedback = report.feedback();
        assert!(feedback.starts_with("step 1: `orange` has no coordinates yet"));
        assert_eq!(feedback.lines().count(), 3);
    }

    /// The seven moves from base_1 to base_3, with AprilTag readings before moved discs are
    /// handled again.
    fn hanoi_solution() -> Vec<Step> {
        vec![
            pick("disc_1"),
            place("base_3"),
            pick("disc_2"),
            place("base_2"),
            tags(),
            edit("disc_1", "coordinates", json!("{{step_5.tag_3}}")),
            edit("disc_2", "coordinates", json!("{{step_5.tag_4}}")),
            pick("disc_1"),
            place("disc_2"),
            pick("disc_3"),
            place("base_3"),
            tags(),
            edit("disc_1", "coordinates", json!("{{step_12.tag_3}}")),
            edit("disc_3", "coordinates", json!("{{step_12.tag_5}}")),
            pick("disc_1"),
            place("base_1"),
            tags(),
            edit("disc_2", "coordinates", json!("{{step_17.tag_4}}")),
            edit("disc_1", "coordinates", json!("{{step_17.tag_3}}")),
            pick("disc_2"),
            place("disc_3"),
            tags(),
            edit("disc_2", "coordinates", json!("{{step_22.tag_4}}")),
            pick("disc_1"),
            place("disc_2"),
        ]
    }

    fn hanoi_goal() -> Predicate {
        let on = |object: &str, support: &str| Predicate::On {
            object: object.into(),
            support: support.into(),
        };
        Predicate::All {
            predicates: vec![
                on("disc_3", "base_3"),
                on("disc_2", "disc_3"),
                on("disc_1", "disc_2"),
                Predicate::HanoiRule {
                    discs: vec!["disc_1".into(), "disc_2".into(), "disc_3".into()],
                },
            ],
        }
    }

    #[test]
    fn the_hanoi_solution_is_feasible() {
        let goal = hanoi_goal();
        let report = verify(
            &Plan::new(hanoi_solution()),
            &hanoi(),
            &ToolSet::apriltag(),
            Some(&goal),
        );
        assert!(report.is_feasible(), "{}", report.feedback());
        assert_eq!(report.goal_reached_symbolically, Some(true));
    }

    #[test]
    fn a_larger_disc_on_a_smaller_one_breaks_the_rule_even_if_undone_later() {
        // disc_2 onto disc_1 and back: the final state is the start, but the rule broke.
        let steps = vec![
            pick("disc_1"),
            place("base_3"),
            pick("disc_2"),
            place("disc_1"), // 4: the breach (disc_1 is stale too)
            tags(),
            edit("disc_2", "coordinates", json!("{{step_5.tag_4}}")),
            pick("disc_2"),
            place("disc_3"),
        ];
        let goal = Predicate::HanoiRule {
            discs: vec!["disc_1".into(), "disc_2".into(), "disc_3".into()],
        };
        let report = verify(
            &Plan::new(steps),
            &hanoi(),
            &ToolSet::apriltag(),
            Some(&goal),
        );
        let breaches: Vec<&(usize, Violation)> = report
            .violations
            .iter()
            .filter(|(_, v)| matches!(v, Violation::HanoiRuleBroken { .. }))
            .collect();
        assert_eq!(
            breaches,
            vec![&(
                4,
                Violation::HanoiRuleBroken {
                    disc: "disc_2".into(),
                    onto: "disc_1".into()
                }
            )]
        );
        assert_eq!(report.goal_reached_symbolically, Some(false));
        assert_eq!(report.final_state.resting_on("disc_2"), Some("disc_3"));
    }

    #[test]
    fn tools_not_offered_the_planner_itself_and_a_full_hand_at_the_end() {
        let steps = vec![
            scan(&["disc_1"]),
            Step::new(
                ToolName::PlanUsingAdvancedLlm,
                json!({"request_from_user": "solve it"}),
            ),
            pick("disc_1"),
        ];
        let report = verify(&Plan::new(steps), &hanoi(), &ToolSet::apriltag(), None);
        assert!(matches!(
            report.violations[0],
            (
                1,
                Violation::ToolNotOffered {
                    tool: ToolName::ScanAndUpdateCoordinatesInSceneGraph,
                    ..
                }
            )
        ));
        assert!(
            report.violations[0]
                .1
                .to_string()
                .contains("get_current_position_of_visible_apriltags")
        );
        assert_eq!(report.violations[1], (2, Violation::PlannerInPlan));
        assert_eq!(
            report.violations[2],
            (
                3,
                Violation::EndsHolding {
                    holding: "disc_1".into()
                }
            )
        );
        assert_eq!(report.goal_reached_symbolically, None);
    }

    #[test]
    fn between_trusts_a_point_from_the_vlm() {
        let goal = Predicate::Between {
            object: "orange".into(),
            a: "apple".into(),
            b: "lemon".into(),
        };
        let with_point = vec![
            scan(&["orange"]),
            point("a free spot between the apple and the lemon"),
            add_point("between_apple_and_lemon", json!("{{step_2}}")),
            pick("orange"),
            place("between_apple_and_lemon"),
        ];
        let report = verify(
            &Plan::new(with_point),
            &exp3a(),
            &ToolSet::vlm(),
            Some(&goal),
        );
        assert!(report.is_feasible(), "{}", report.feedback());
        assert_eq!(report.goal_reached_symbolically, Some(true));
        let into_box = vec![scan(&["orange"]), pick("orange"), place("large_box")];
        let report = verify(&Plan::new(into_box), &exp3a(), &ToolSet::vlm(), Some(&goal));
        assert_eq!(report.goal_reached_symbolically, Some(false));
        let near = Predicate::Near {
            object: "orange".into(),
            target: "large_box".into(),
            within_m: None,
        };
        assert!(holds(&near, &report.final_state, &[]));
        let not_near = Predicate::Not {
            predicate: Box::new(near),
        };
        assert!(!holds(&not_near, &report.final_state, &[]));
    }

    #[test]
    fn closing_a_box_is_judged_by_its_lid() {
        let closed = |container: &str| Predicate::Closed {
            container: container.into(),
        };
        let steps = vec![
            point("the knob of the blue lid"),
            edit("food_items_box_lid", "coordinates", json!("{{step_1}}")),
            pick("food_items_box_lid"),
            place("food_items_box"),
        ];
        let goal = Predicate::All {
            predicates: vec![closed("toolbox"), closed("food_items_box")],
        };
        let report = verify(
            &Plan::new(steps),
            &closed_toolbox(),
            &ToolSet::vlm(),
            Some(&goal),
        );
        assert!(report.is_feasible(), "{}", report.feedback());
        assert_eq!(report.goal_reached_symbolically, Some(true));
        let unchanged = verify(
            &Plan::new(vec![]),
            &closed_toolbox(),
            &ToolSet::vlm(),
            Some(&goal),
        );
        assert_eq!(unchanged.goal_reached_symbolically, Some(false));
    }
}
