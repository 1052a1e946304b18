//! The rules, one test per rule: a call that breaks it is refused with its violation and
//! changes nothing; a call that keeps it has its effects.

use serde_json::json;

use super::*;
use crate::plan::Step;
use crate::test_support::*;
use crate::violation::Violation;
use graspgraph_types::ToolName;

/// Applies every step, panicking with the step and violation when one is refused.
fn run_all(state: &mut SymbolicState, steps: &[Step]) {
    for (index, step) in steps.iter().enumerate() {
        if let Err(violation) = state.apply(step) {
            panic!("step {} ({}) refused: {violation}", index + 1, step.tool);
        }
    }
}

#[test]
fn pick_needs_a_known_name_and_suggests_the_closest() {
    let mut state = exp3a();
    let violation = state.apply(&pick("oragne")).expect_err("no such node");
    match violation {
        Violation::UnknownNode { name, closest } => {
            assert_eq!(name, "oragne");
            assert_eq!(closest.first().map(String::as_str), Some("orange"));
        }
        other => panic!("expected UnknownNode, got {other:?}"),
    }
    assert!(
        state
            .apply(&pick("oragne"))
            .expect_err("still refused")
            .to_string()
            .contains("did you mean `orange`")
    );
}

#[test]
fn pick_needs_coordinates_then_holds_and_a_refused_call_changes_nothing() {
    let mut state = exp3a();
    assert!(matches!(
        state.apply(&pick("orange")),
        Err(Violation::NotLocalised { ref node, tool: ToolName::PickObject }) if node == "orange"
    ));
    assert_eq!(state.steps_applied(), 0);
    assert_eq!(state.resting_on("orange"), Some("table"));
    run_all(&mut state, &[scan(&["orange", "apple"]), pick("orange")]);
    assert_eq!(state.holding(), Some("orange"));
    assert_eq!(state.resting_on("orange"), None);
    assert_eq!(
        state.localisation("apple"),
        Some(Localisation::Fresh(CoordinateSource::Scan { step: 1 }))
    );
    assert_eq!(
        state.apply(&pick("apple")),
        Err(Violation::HandFull {
            holding: "orange".into()
        })
    );
}

#[test]
fn pick_refuses_what_is_not_pickable() {
    let mut state = hanoi();
    let violation = state.apply(&pick("base_2")).expect_err("bases are fixed");
    assert_eq!(
        violation,
        Violation::NotPickable {
            node: "base_2".into(),
            affordance: vec!["fixed in space".into(), "placeable".into()],
        }
    );
}

#[test]
fn pick_refuses_an_object_with_something_on_it() {
    let mut state = hanoi();
    assert_eq!(
        state.apply(&pick("disc_2")),
        Err(Violation::Covered {
            node: "disc_2".into(),
            on_top: vec!["disc_1".into()],
        })
    );
    run_all(
        &mut state,
        &[pick("disc_1"), place("base_3"), pick("disc_2")],
    );
    assert_eq!(state.holding(), Some("disc_2"));
}

#[test]
fn a_lid_closes_its_box_and_hides_what_is_inside() {
    let mut state = closed_toolbox();
    assert_eq!(state.closing_lid("toolbox"), Some("toolbox_lid"));
    assert_eq!(state.closing_lid("food_items_box"), None);
    let hidden = Violation::InsideClosedContainer {
        node: "lemon".into(),
        container: "toolbox".into(),
        lid: "toolbox_lid".into(),
    };
    assert_eq!(state.apply(&pick("lemon")), Err(hidden));
    assert_eq!(
        state.apply(&scan(&["lemon", "wrench"])),
        Err(Violation::HiddenFromCamera {
            node: "lemon".into(),
            container: "toolbox".into(),
            lid: "toolbox_lid".into(),
        })
    );
    // Open it: localise the lid by a point query, put the lid at a free spot.
    run_all(
        &mut state,
        &[
            point("the knob of the grey lid"),
            edit("toolbox_lid", "coordinates", json!("{{step_1}}")),
            point("a free spot on the table for a lid"),
            add_point("lid_spot", json!("{{step_3}}")),
            scan(&["wrench"]),
            pick("wrench"),
        ],
    );
    // Nothing goes into a closed box.
    assert_eq!(
        state.apply(&place("toolbox")),
        Err(Violation::ContainerClosed {
            container: "toolbox".into(),
            lid: "toolbox_lid".into(),
        })
    );
    run_all(
        &mut state,
        &[
            place("food_items_box"),
            pick("toolbox_lid"),
            place("lid_spot"),
        ],
    );
    assert_eq!(state.closing_lid("toolbox"), None);
    assert_eq!(state.resting_on("toolbox_lid"), Some("table"));
    assert_eq!(state.graph().parent("toolbox_lid"), Some("table"));
    assert_eq!(state.placed_at("toolbox_lid"), Some("lid_spot"));
    run_all(
        &mut state,
        &[scan(&["lemon"]), pick("lemon"), place("food_items_box")],
    );
    assert!(state.is_physically_inside("lemon", "food_items_box"));
}

#[test]
fn place_needs_an_object_in_hand_and_a_point_on_the_table() {
    let mut state = exp3a();
    assert_eq!(state.apply(&place("large_box")), Err(Violation::HandEmpty));
    run_all(&mut state, &[scan(&["orange"]), pick("orange")]);
    assert_eq!(
        state.apply(&place("table")),
        Err(Violation::NeedsPoint {
            node: "table".into()
        })
    );
    assert_eq!(
        state.apply(&place("orange")),
        Err(Violation::PlaceOntoHeld {
            node: "orange".into()
        })
    );
    run_all(&mut state, &[place("large_box")]);
    assert_eq!(state.resting_on("orange"), Some("large_box"));
    assert_eq!(state.graph().parent("orange"), Some("large_box"));
    assert_eq!(state.holding(), None);
}

#[test]
fn place_onto_a_support_that_carries_something_names_the_top() {
    let mut state = hanoi();
    run_all(
        &mut state,
        &[pick("disc_1"), place("base_3"), pick("disc_2")],
    );
    // base_1 still carries disc_3: the disc must go onto disc_3, not base_1.
    assert_eq!(
        state.apply(&place("base_1")),
        Err(Violation::SupportOccupied {
            support: "base_1".into(),
            top: "disc_3".into(),
        })
    );
    run_all(&mut state, &[place("disc_3")]);
    assert_eq!(state.resting_on("disc_2"), Some("disc_3"));
}

#[test]
fn a_moved_object_is_stale_as_a_pick_and_as_a_place_target() {
    let mut state = hanoi();
    run_all(&mut state, &[pick("disc_1"), place("base_3")]);
    assert_eq!(
        state.localisation("disc_1"),
        Some(Localisation::Stale { moved_at_step: 2 })
    );
    assert_eq!(
        state.apply(&pick("disc_1")),
        Err(Violation::StaleCoordinates {
            node: "disc_1".into(),
            moved_at_step: 2,
            tool: ToolName::PickObject,
        })
    );
    run_all(
        &mut state,
        &[pick("disc_2"), place("base_2"), pick("disc_3")],
    );
    // base_3 did not move, but disc_2 did: placing onto it needs it localised again.
    assert_eq!(
        state.apply(&place("disc_2")),
        Err(Violation::StaleCoordinates {
            node: "disc_2".into(),
            moved_at_step: 4,
            tool: ToolName::PlaceObject,
        })
    );
}

#[test]
fn apriltag_readings_refresh_only_visible_nodes() {
    let mut state = hanoi();
    run_all(&mut state, &[pick("disc_1"), place("base_3"), tags()]);
    match state.result(3) {
        Some((_, StepValue::TagPositions { visible })) => {
            assert!(visible.contains("disc_1") && visible.contains("disc_2"));
            assert!(visible.contains("base_2"));
            assert!(!visible.contains("disc_3") && !visible.contains("base_1"));
        }
        other => panic!("expected tag positions, got {other:?}"),
    }
    run_all(
        &mut state,
        &[edit("disc_1", "coordinates", json!("{{step_3.tag_3}}"))],
    );
    assert_eq!(
        state.localisation("disc_1"),
        Some(Localisation::Fresh(CoordinateSource::AprilTags { step: 3 }))
    );
    assert_eq!(
        state.apply(&edit("base_3", "coordinates", json!("{{step_3}}"))),
        Err(Violation::NotVisibleToTags {
            node: "base_3".into(),
            referenced: 3
        })
    );
}

#[test]
fn no_camera_between_pick_and_place() {
    let mut state = hanoi();
    run_all(&mut state, &[pick("disc_1")]);
    for camera in [tags(), point("a free spot"), vqa("what is there?")] {
        let tool = camera.tool;
        assert_eq!(
            state.apply(&camera),
            Err(Violation::CameraWhileHolding {
                tool,
                holding: "disc_1".into()
            })
        );
    }
    // Scene-graph edits are not camera tools.
    run_all(
        &mut state,
        &[edit("disc_1", "things_to_know", json!("held"))],
    );
}

#[test]
fn placeholders_must_name_an_earlier_step_with_a_point() {
    let mut state = exp3a();
    run_all(&mut state, &[vqa("is there a lemon?")]);
    assert_eq!(
        state.apply(&add_point("spot", json!("{{step_1}}"))),
        Err(Violation::PlaceholderNotAPoint {
            referenced: 1,
            tool: ToolName::AskVqaVlm
        })
    );
    assert_eq!(
        state.apply(&add_point("spot", json!("{{step_2}}"))),
        Err(Violation::PlaceholderNotEarlier {
            referenced: 2,
            at_step: 2
        })
    );
    assert!(matches!(
        state.apply(&pick("{{step_1}}")),
        Err(Violation::PlaceholderAsName {
            argument: "object_name",
            ..
        })
    ));
    // Text may mention any earlier result.
    run_all(
        &mut state,
        &[edit(
            "lemon",
            "things_to_know",
            json!("VLM said: {{step_1}}"),
        )],
    );
    let lemon = state.graph().node("lemon").expect("lemon is a node");
    assert_eq!(
        lemon.things_to_know,
        "VLM said: <result of step 1 (ask_vqa_vlm)>"
    );
    // Literal coordinates written by the planner count as localised.
    run_all(
        &mut state,
        &[edit("lemon", "coordinates", json!([0.1, -0.6, 0.03]))],
    );
    assert_eq!(
        state.localisation("lemon"),
        Some(Localisation::Fresh(CoordinateSource::Written { step: 3 }))
    );
}

#[test]
fn points_hold_one_object_each_on_the_table() {
    let mut state = exp3a();
    run_all(
        &mut state,
        &[
            scan(&["orange", "apple"]),
            point("a free spot left of the small box"),
            add_point("spot", json!("{{step_2}}")),
            pick("orange"),
            place("spot"),
            pick("apple"),
        ],
    );
    assert!(state.is_location("spot"));
    assert_eq!(state.resting_on("orange"), Some("table"));
    assert_eq!(state.placed_at("orange"), Some("spot"));
    assert_eq!(
        state.apply(&place("spot")),
        Err(Violation::PointOccupied {
            point: "spot".into(),
            by: "orange".into()
        })
    );
}

#[test]
fn arguments_are_checked() {
    let mut state = exp3a();
    assert_eq!(
        state.apply(&Step::new(ToolName::PickObject, json!({}))),
        Err(Violation::MissingArgument {
            tool: ToolName::PickObject,
            argument: "object_name"
        })
    );
    assert_eq!(
        state.apply(&Step::new(
            ToolName::AskVqaVlm,
            json!({"query_to_vlm": "what?", "image": 1})
        )),
        Err(Violation::UnexpectedArgument {
            tool: ToolName::AskVqaVlm,
            argument: "image".into()
        })
    );
    assert!(matches!(
        state.apply(&Step::new(
            ToolName::PlaceObject,
            json!({"place_position_name": 3})
        )),
        Err(Violation::BadArgument {
            argument: "place_position_name",
            ..
        })
    ));
    assert!(matches!(
        state.apply(&Step::new(
            ToolName::ScanAndUpdateCoordinatesInSceneGraph,
            json!({"targets_to_scan": []})
        )),
        Err(Violation::BadArgument {
            argument: "targets_to_scan",
            ..
        })
    ));
    assert!(matches!(
        state.apply(&edit("lemon", "coordinates", json!("somewhere"))),
        Err(Violation::BadArgument {
            argument: "value",
            ..
        })
    ));
}

#[test]
fn scene_graph_edits_use_its_semantics_and_its_refusals() {
    let mut state = exp3a();
    assert!(matches!(
        state.apply(&edit("lemon", "colour", json!("yellow"))),
        Err(Violation::EditRejected { tool: ToolName::EditScenegraph, ref message }) if message.contains("colour")
    ));
    assert!(matches!(
        state.apply(&add_point("apple", json!([]))),
        Err(Violation::EditRejected {
            tool: ToolName::AddObjectToScenegraph,
            ..
        })
    ));
    // Knowledge edits do not move bodies.
    run_all(
        &mut state,
        &[edit("large_box", "contains", json!(["lemon"]))],
    );
    assert_eq!(state.graph().parent("lemon"), Some("large_box"));
    assert_eq!(state.resting_on("lemon"), Some("table"));
}

#[test]
fn scans_refuse_what_is_no_object() {
    let mut state = exp3a();
    run_all(
        &mut state,
        &[point("a free spot"), add_point("spot", json!("{{step_1}}"))],
    );
    assert!(matches!(
        state.apply(&scan(&["table"])),
        Err(Violation::NotScannable { ref node, .. }) if node == "table"
    ));
    assert!(matches!(
        state.apply(&scan(&["spot"])),
        Err(Violation::NotScannable { ref node, .. }) if node == "spot"
    ));
}

#[test]
fn names_are_matched_once_for_every_caller() {
    let state = exp3a();
    let step = state.resolve_names(&pick(" Red Onion"));
    assert_eq!(step.arguments["object_name"], "red_onion");
    let scan_step = state.resolve_names(&scan(&["ORANGE", "small-box", "nothing"]));
    assert_eq!(
        scan_step.arguments["targets_to_scan"],
        json!(["orange", "small_box", "nothing"])
    );
    let mut state = state;
    run_all(&mut state, &[scan(&["Orange"]), pick("ORANGE")]);
    assert_eq!(state.holding(), Some("orange"));
}

#[test]
fn a_failed_pick_leaves_its_object_to_be_scanned_again_and_a_new_plan_starts_from_now() {
    let mut state = SymbolicState::live(exp3a().graph().clone());
    state.observe(
        &scan(&["orange"]),
        &Observed::Located {
            targets: vec!["orange".into()],
        },
    );
    state.begin_turn();
    // The grasp slipped: the orange is where it was, but may have moved.
    state.failed(&pick("orange"));
    assert!(matches!(
        state.localisation("orange"),
        Some(Localisation::Stale { .. })
    ));
    state.begin_turn();
    assert!(matches!(
        state.check(&pick("orange")),
        Err(Violation::StaleCoordinates { ref node, .. }) if node == "orange"
    ));
    // A plan made now knows that: it must scan the orange first, and its placeholders count
    // its own steps.
    let mut plan = state.plan_start();
    assert_eq!(plan.steps_applied(), 0);
    assert!(plan.apply(&pick("orange")).is_err());
    assert!(plan.apply(&scan(&["orange"])).is_ok());
    assert!(plan.apply(&pick("orange")).is_ok());
    assert_eq!(plan.steps_applied(), 2);
}

#[test]
fn check_changes_nothing_and_observe_records_what_the_robot_reported() {
    let mut state = SymbolicState::live(exp3a().graph().clone());
    let scan_step = scan(&["orange", "apple"]);
    assert_eq!(state.check(&scan_step), Ok(()));
    assert_eq!(state.steps_applied(), 0);
    // The camera saw only the orange.
    state.observe(
        &scan_step,
        &Observed::Located {
            targets: vec!["orange".into()],
        },
    );
    assert!(matches!(
        state.localisation("orange"),
        Some(Localisation::Fresh(_))
    ));
    assert_eq!(
        state.check(&pick("apple")),
        Err(Violation::NotLocalised {
            node: "apple".into(),
            tool: ToolName::PickObject
        })
    );
    state.begin_turn();
    state.observe(&pick("orange"), &Observed::AsAsked);
    state.begin_turn();
    // Asked into the large box, it rolled onto the table.
    state.observe(
        &place("large_box"),
        &Observed::CameToRest { on: "table".into() },
    );
    assert_eq!(state.resting_on("orange"), Some("table"));
    assert_eq!(state.holding(), None);
}

#[test]
fn one_movement_per_turn_and_no_placeholders_in_live_calls() {
    let mut state = SymbolicState::live(hanoi().graph().clone());
    state.observe(&pick("disc_1"), &Observed::AsAsked);
    assert_eq!(
        state.check(&place("base_3")),
        Err(Violation::SecondMovementInTurn {
            tool: ToolName::PlaceObject
        })
    );
    state.begin_turn();
    assert_eq!(state.check(&place("base_3")), Ok(()));
    assert!(matches!(
        state.check(&edit("disc_2", "coordinates", json!("{{step_1}}"))),
        Err(Violation::PlaceholderInCall { .. })
    ));
    // A failed movement still counts as the turn's movement.
    state.begin_turn();
    state.failed(&place("base_3"));
    assert!(matches!(
        state.check(&place("base_3")),
        Err(Violation::SecondMovementInTurn { .. })
    ));
}
