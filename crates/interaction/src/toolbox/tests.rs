//! The gate on a small fake robot (no simulator): for every rule, a call that breaks it is
//! refused with a message naming the rule and the fix, and nothing moved; confirmation binds to
//! the plan.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use graspgraph_cognitive::{Plan, Step, SymbolicState, ToolName, ToolSet, Violation};
use graspgraph_execution::{Executor, RobotModel};
use graspgraph_perception::scan::{LocatedObject, PerceptionOptions, ScanReport};
use graspgraph_perception::{ModelProfile, PerceptionError, Vlm, VlmError, VlmQuery};
use graspgraph_scene_graph::{JournaledGraph, SceneGraph};
use graspgraph_types::{
    CameraMount, ExpectedGrasp, Frame, GraspReport, Intrinsics, Isometry3, NamedObstacle,
    PlacedShape, PlanningScene, ReleaseReport, Robot, RobotError, SensorError, Shape, Support,
    Trajectory, WristCamera,
};
use serde_json::json;

use super::*;
use crate::cell::{Obstacles, RobotCell};

/// An arm that executes every trajectory it is given (counting them), grasps the objects it is
/// scripted to grasp and releases onto the table.
struct FakeArm {
    joints: Vec<f64>,
    moves: usize,
    held: Option<String>,
    grasps: VecDeque<String>,
    /// Every object with where it is: 4 cm cubes for the planner to reach.
    objects: Vec<(String, [f64; 3])>,
    /// Whether its release reports say what a body came to rest on (a real arm's do not).
    sees_releases: bool,
}

impl Robot for FakeArm {
    fn joint_positions(&self) -> Vec<f64> {
        self.joints.clone()
    }

    fn execute(&mut self, trajectory: &Trajectory) -> Result<(), RobotError> {
        self.moves += 1;
        if let Some(last) = trajectory.points.last() {
            self.joints = last.positions.clone();
        }
        Ok(())
    }

    fn close_gripper(&mut self, _expected: &ExpectedGrasp) -> Result<GraspReport, RobotError> {
        let object = self
            .grasps
            .pop_front()
            .ok_or(RobotError::Fault("nothing scripted".into()))?;
        self.held = Some(object.clone());
        Ok(GraspReport {
            object,
            tool_from_object: Isometry3::identity(),
            width_m: 0.05,
        })
    }

    fn open_gripper(&mut self, _width_m: f64) -> Result<Option<ReleaseReport>, RobotError> {
        Ok(self.held.take().map(|object| ReleaseReport {
            object,
            support: Support::Table,
            inside: None,
            toppled: false,
            position: [0.4, -0.5, 0.05],
        }))
    }

    fn held_object(&self) -> Option<String> {
        self.held.clone()
    }

    fn observes_release(&self) -> bool {
        self.sees_releases
    }

    fn planning_scene(&self) -> Option<PlanningScene> {
        let cube = Shape::Box {
            half_extents: [0.02; 3].into(),
        };
        Some(PlanningScene {
            obstacles: self
                .objects
                .iter()
                .filter(|(name, _)| self.held.as_ref() != Some(name))
                .map(|(name, [x, y, z])| NamedObstacle {
                    name: name.clone(),
                    shapes: vec![PlacedShape::new(cube, Isometry3::translation(*x, *y, *z))],
                    manipulable: true,
                    margin_m: 0.0,
                })
                .collect(),
            attached: self.held.as_ref().map(|name| NamedObstacle {
                name: name.clone(),
                shapes: vec![PlacedShape::new(cube, Isometry3::identity())],
                manipulable: true,
                margin_m: 0.0,
            }),
        })
    }
}

impl WristCamera for FakeArm {
    fn mount(&self) -> CameraMount {
        CameraMount {
            flange_from_camera: Isometry3::identity(),
            intrinsics: Intrinsics::small(),
        }
    }

    fn capture(&mut self) -> Result<Frame, SensorError> {
        Err(SensorError::Device("the fake arm has no camera".into()))
    }
}

/// Locates every target it is asked for where the fake world has it, counting the scans that
/// ran.
struct FakeScan(Arc<AtomicUsize>);

impl Localiser for FakeScan {
    fn localise(
        &mut self,
        cell: &mut RobotCell,
        _vlm: &mut (dyn Vlm + Send),
        names: &[String],
        _neighbours: &[String],
        _options: &PerceptionOptions,
    ) -> Result<ScanReport, PerceptionError> {
        if let Some(held) = cell.robot().held_object() {
            return Err(PerceptionError::CameraBlocked { held });
        }
        self.0.fetch_add(1, Ordering::SeqCst);
        Ok(ScanReport {
            located: names
                .iter()
                .filter_map(|name| Some((name, position_of(name)?)))
                .map(|(name, position)| LocatedObject {
                    name: name.clone(),
                    position,
                    seen_from: vec!["fake".into()],
                    voxels: 0,
                })
                .collect(),
            ..ScanReport::default()
        })
    }
}

struct NoVlm(ModelProfile);

impl Vlm for NoVlm {
    fn profile(&self) -> &ModelProfile {
        &self.0
    }

    fn ask(&mut self, _: &VlmQuery, _: &Frame) -> Result<String, VlmError> {
        Ok(String::new())
    }
}

/// Answers the plan it was given; the texts it was shown are kept.
struct FixedPlan(Plan);

impl TaskPlanner for FixedPlan {
    fn plan(
        &mut self,
        _request: &str,
        _state: &SymbolicState,
        _tools: &ToolSet,
    ) -> Result<PlannedTask, String> {
        Ok(PlannedTask {
            plan: self.0.clone(),
            text: self.0.to_lines(),
        })
    }
}

/// Answers yes or no as scripted (no when the script is spent), keeping what it was shown.
struct Scripted {
    answers: VecDeque<bool>,
    shown: Arc<Mutex<Vec<String>>>,
}

impl Confirmer for Scripted {
    fn confirm(&mut self, plan: &str) -> bool {
        self.shown
            .lock()
            .map(|mut shown| shown.push(plan.to_owned()))
            .ok();
        self.answers.pop_front().unwrap_or(false)
    }
}

/// A closed toolbox (a wrench and its lid inside), an apple and a red block with a blue block on
/// it (all localised), a lemon not localised yet.
const GRAPH: &str = r#"{
  "workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
  "table": {"affordance": ["fixed in space"], "contains": ["toolbox", "apple", "lemon", "red_block"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
  "toolbox": {"affordance": ["fixed in space"], "contains": ["wrench", "toolbox_lid"], "position_in_cartesian_space": "Position is explicitly defined", "things_to_know": "A grey box for tools.", "coordinates": [-0.3, -0.7, 0.08]},
  "toolbox_lid": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "on the toolbox", "things_to_know": "The toolbox's lid.", "coordinates": [-0.3, -0.7, 0.16]},
  "wrench": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "inside toolbox", "things_to_know": "A wrench.", "coordinates": [-0.3, -0.7, 0.05]},
  "apple": {"affordance": ["pickable", "edible"], "contains": [], "position_in_cartesian_space": "on the table", "things_to_know": "A red apple.", "coordinates": [0.3, -0.6, 0.04]},
  "lemon": {"affordance": ["pickable", "edible"], "contains": [], "position_in_cartesian_space": "on the table", "things_to_know": "A lemon.", "coordinates": []},
  "red_block": {"affordance": ["pickable"], "contains": ["blue_block"], "position_in_cartesian_space": "on the table", "things_to_know": "A red cube.", "coordinates": [0.1, -0.8, 0.025]},
  "blue_block": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "on top of red_block", "things_to_know": "A blue cube.", "coordinates": [0.1, -0.8, 0.075]}
}"#;

/// Where the fake world has each object (the lemon too, which the graph has not localised).
fn position_of(name: &str) -> Option<[f64; 3]> {
    // Parsed once: the fuzz target builds a rig per input.
    static PARSED: std::sync::LazyLock<Option<SceneGraph>> =
        std::sync::LazyLock::new(|| SceneGraph::from_json_str(GRAPH).ok());
    let graph = PARSED.as_ref()?;
    match name {
        "lemon" => Some([0.45, -0.5, 0.03]),
        _ => graph.node(name)?.coordinates,
    }
}

/// A toolbox over the fake arm; what the planner answers, and the confirmer's script.
struct Rig {
    toolbox: Toolbox,
    scans: Arc<AtomicUsize>,
    shown: Arc<Mutex<Vec<String>>>,
}

impl Rig {
    fn new(plan: Plan, answers: &[bool], grasps: &[&str], tools: ToolSet) -> Self {
        Self::with_arm(plan, answers, grasps, tools, true)
    }

    /// [`Rig::new`] over an arm whose release reports do or do not say where a body rests.
    fn with_arm(
        plan: Plan,
        answers: &[bool],
        grasps: &[&str],
        tools: ToolSet,
        sees_releases: bool,
    ) -> Self {
        let graph = SceneGraph::from_json_str(GRAPH).expect("the fixture is a valid graph");
        let arm = FakeArm {
            joints: vec![0.0, -1.2, 1.6, -1.97, -1.57, 0.0],
            moves: 0,
            held: None,
            grasps: grasps.iter().map(|g| g.to_string()).collect(),
            objects: [
                "apple",
                "lemon",
                "red_block",
                "blue_block",
                "wrench",
                "toolbox_lid",
            ]
            .iter()
            .filter_map(|name| Some((name.to_string(), position_of(name)?)))
            .collect(),
            sees_releases,
        };
        let scans = Arc::new(AtomicUsize::new(0));
        let shown = Arc::new(Mutex::new(Vec::new()));
        let toolbox = Toolbox::new(ToolboxParts {
            graph: JournaledGraph::in_memory(graph),
            // The fake arm knows its world; it has no camera to look with.
            cell: RobotCell::new(
                Box::new(arm),
                Executor::new(RobotModel::ur10e()),
                Vec::new(),
                Obstacles::GroundTruth,
            ),
            vlm: Box::new(NoVlm(ModelProfile::qwen2_5_vl())),
            localiser: Box::new(FakeScan(scans.clone())),
            planner: Box::new(FixedPlan(plan)),
            confirmer: Box::new(Scripted {
                answers: answers.iter().copied().collect(),
                shown: shown.clone(),
            }),
            tools,
            perception: PerceptionOptions::default(),
            budgets: Budgets::default(),
        });
        Self {
            toolbox,
            scans,
            shown,
        }
    }

    /// A rig whose user confirms everything, with `plan` to run.
    fn running(plan: Plan, grasps: &[&str]) -> Self {
        let mut rig = Self::new(Plan::default(), &[true; 8], grasps, ToolSet::vlm());
        rig.toolbox.propose(plan);
        rig
    }

    /// One call in a turn of its own.
    fn call(&mut self, tool: ToolName, arguments: serde_json::Value) -> ToolOutcome {
        self.toolbox.begin_turn();
        self.toolbox.call(tool.as_str(), &arguments.to_string())
    }

    fn moves(&self) -> usize {
        self.toolbox
            .cell()
            .robot()
            .as_any()
            .downcast_ref::<FakeArm>()
            .map_or(0, |arm| arm.moves)
    }

    fn shown(&self) -> Vec<String> {
        self.shown.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

fn pick(object: &str) -> Step {
    Step::new(ToolName::PickObject, json!({ "object_name": object }))
}

fn place(target: &str) -> Step {
    Step::new(
        ToolName::PlaceObject,
        json!({ "place_position_name": target }),
    )
}

fn scan(targets: &[&str]) -> Step {
    Step::new(
        ToolName::ScanAndUpdateCoordinatesInSceneGraph,
        json!({ "targets_to_scan": targets }),
    )
}

/// Asserts `outcome` is a refusal by the rules with the violation `matches` accepts, naming
/// every one of `words`.
fn refused_by(outcome: &ToolOutcome, matches: impl Fn(&Violation) -> bool, words: &[&str]) {
    assert!(!outcome.ok, "refused: {}", outcome.text);
    let violation = outcome.violation.as_ref().expect("a rule refused it");
    assert!(matches(violation), "{violation:?}");
    for word in words {
        assert!(outcome.text.contains(word), "`{word}` in: {}", outcome.text);
    }
}

#[test]
fn a_pick_inside_a_closed_container_is_refused_before_any_motion() {
    let mut rig = Rig::running(Plan::new(vec![pick("wrench")]), &["wrench"]);
    let outcome = rig.call(ToolName::PickObject, json!({"object_name": "wrench"}));
    refused_by(
        &outcome,
        |v| matches!(v, Violation::InsideClosedContainer { .. }),
        &["toolbox_lid", "toolbox"],
    );
    assert_eq!(rig.moves(), 0, "nothing moved");
    assert!(rig.shown().is_empty(), "the user was not even asked");
}

#[test]
fn a_pick_under_another_object_is_refused_naming_it() {
    let mut rig = Rig::running(Plan::new(vec![pick("red_block")]), &["red_block"]);
    let outcome = rig.call(ToolName::PickObject, json!({"object_name": "red_block"}));
    refused_by(
        &outcome,
        |v| matches!(v, Violation::Covered { .. }),
        &["blue_block"],
    );
    assert_eq!(rig.moves(), 0);
}

#[test]
fn unknown_tools_unoffered_tools_and_unknown_names_are_refused() {
    let mut rig = Rig::new(Plan::default(), &[true], &[], ToolSet::vlm());
    let unknown = rig.call(ToolName::PickObject, json!({"object_name": "aple"}));
    refused_by(
        &unknown,
        |v| matches!(v, Violation::UnknownNode { .. }),
        &["aple", "apple"],
    );
    let tool = rig
        .toolbox
        .call("pick_objects", r#"{"object_name": "apple"}"#);
    assert!(
        !tool.ok && tool.text.contains("did you mean `pick_object`"),
        "{}",
        tool.text
    );
    let tags = rig.call(
        ToolName::GetCurrentPositionOfVisibleApriltags,
        json!({"trigger": true}),
    );
    refused_by(
        &tags,
        |v| matches!(v, Violation::ToolNotOffered { .. }),
        &["not available"],
    );
    let bad = rig.call(ToolName::PickObject, json!({"object_name": 7}));
    refused_by(
        &bad,
        |v| matches!(v, Violation::BadArgument { .. }),
        &["object_name"],
    );
    let missing = rig.call(ToolName::PlaceObject, json!({}));
    refused_by(
        &missing,
        |v| matches!(v, Violation::MissingArgument { .. }),
        &["place_position_name"],
    );
    assert_eq!(rig.moves(), 0);
    assert!(rig.shown().is_empty());
}

#[test]
fn pick_needs_a_pickable_localised_object_and_an_empty_hand() {
    let mut rig = Rig::running(Plan::new(vec![pick("apple")]), &["apple"]);
    let fixed = rig.call(ToolName::PickObject, json!({"object_name": "toolbox"}));
    refused_by(
        &fixed,
        |v| matches!(v, Violation::NotPickable { .. }),
        &["toolbox"],
    );
    let unseen = rig.call(ToolName::PickObject, json!({"object_name": "lemon"}));
    refused_by(
        &unseen,
        |v| matches!(v, Violation::NotLocalised { .. }),
        &["lemon"],
    );
    assert_eq!(rig.moves(), 0);
    // Names are matched as the rules say: case and separators evened out.
    let apple = rig.call(ToolName::PickObject, json!({"object_name": " Apple"}));
    assert!(apple.ok, "{}", apple.text);
    let moved = rig.moves();
    assert!(moved > 0);
    let full = rig.call(ToolName::PickObject, json!({"object_name": "blue_block"}));
    refused_by(
        &full,
        |v| matches!(v, Violation::HandFull { .. }),
        &["apple"],
    );
    assert_eq!(rig.moves(), moved, "nothing more moved");
}

#[test]
fn while_holding_no_camera_no_table_no_closed_box_and_one_movement_a_turn() {
    let mut rig = Rig::running(Plan::new(vec![pick("apple")]), &["apple"]);
    assert!(
        rig.call(
            ToolName::PlaceObject,
            json!({"place_position_name": "toolbox"})
        )
        .violation
            == Some(Violation::HandEmpty)
    );
    rig.toolbox.begin_turn();
    let apple = rig
        .toolbox
        .call("pick_object", r#"{"object_name": "apple"}"#);
    assert!(apple.ok, "{}", apple.text);
    let moved = rig.moves();
    // A second movement in the same turn.
    let second = rig
        .toolbox
        .call("place_object", r#"{"place_position_name": "toolbox"}"#);
    refused_by(
        &second,
        |v| matches!(v, Violation::SecondMovementInTurn { .. }),
        &["one movement"],
    );
    let camera = rig.call(
        ToolName::ScanAndUpdateCoordinatesInSceneGraph,
        json!({"targets_to_scan": ["lemon"]}),
    );
    refused_by(
        &camera,
        |v| matches!(v, Violation::CameraWhileHolding { .. }),
        &["apple"],
    );
    assert_eq!(
        rig.scans.load(Ordering::SeqCst),
        0,
        "the camera never moved"
    );
    let table = rig.call(
        ToolName::PlaceObject,
        json!({"place_position_name": "table"}),
    );
    refused_by(
        &table,
        |v| matches!(v, Violation::NeedsPoint { .. }),
        &["point"],
    );
    let closed = rig.call(
        ToolName::PlaceObject,
        json!({"place_position_name": "toolbox"}),
    );
    refused_by(
        &closed,
        |v| matches!(v, Violation::ContainerClosed { .. }),
        &["toolbox_lid"],
    );
    let placeholder = rig.call(
        ToolName::EditScenegraph,
        json!({"node_name": "apple", "attribute_name": "coordinates", "value": "{{step_1}}"}),
    );
    refused_by(
        &placeholder,
        |v| matches!(v, Violation::PlaceholderInCall { .. }),
        &["value"],
    );
    assert_eq!(rig.moves(), moved, "no refused call moved the arm");
}

#[test]
fn a_placed_object_is_stale_until_localised_again_and_rests_where_the_robot_said() {
    let plan = Plan::new(vec![
        pick("blue_block"),
        place("apple"),
        pick("blue_block"),
        scan(&["blue_block"]),
        pick("blue_block"),
    ]);
    let mut rig = Rig::running(plan, &["blue_block", "blue_block"]);
    let picked = rig.call(ToolName::PickObject, json!({"object_name": "blue_block"}));
    assert!(picked.ok, "{}", picked.text);
    let placed = rig.call(
        ToolName::PlaceObject,
        json!({"place_position_name": "apple"}),
    );
    // The fake arm reports every release on the table: the place did not do what was asked,
    // and the rules and the graph believe the robot.
    assert!(
        !placed.ok
            && placed.violation.is_none()
            && placed.text.contains("came to rest elsewhere")
            && placed.text.contains("on the table"),
        "{}",
        placed.text
    );
    assert_eq!(rig.toolbox.rules().resting_on("blue_block"), Some("table"));
    assert_eq!(rig.toolbox.graph().parent("blue_block"), Some("table"));
    let moved = rig.moves();
    let stale = rig.call(ToolName::PickObject, json!({"object_name": "blue_block"}));
    refused_by(
        &stale,
        |v| matches!(v, Violation::StaleCoordinates { .. }),
        &["blue_block", "out of date", "scan it"],
    );
    assert_eq!(rig.moves(), moved);
    // The refused pick is no step done: the plan's next motion is still that pick, so the scan
    // is refused as out of order until a new plan... the plan lists the scan after it.
    let scan_call = rig.call(
        ToolName::ScanAndUpdateCoordinatesInSceneGraph,
        json!({"targets_to_scan": ["blue_block"]}),
    );
    assert!(
        !scan_call.ok && scan_call.text.contains("step 3"),
        "{}",
        scan_call.text
    );
}

#[test]
fn a_place_that_came_to_rest_away_from_its_point_says_how_far() {
    let spot = json!({"object_name": "spot", "affordance": ["placeable"], "contains": [],
        "position_in_cartesian_space": "Position is explicitly defined",
        "things_to_know": "A spot on the apple's top.", "coordinates": [0.3, -0.6, 0.06]});
    let plan = Plan::new(vec![
        Step::new(ToolName::AddObjectToScenegraph, spot.clone()),
        pick("blue_block"),
        place("spot"),
    ]);
    let mut rig = Rig::running(plan, &["blue_block"]);
    let added = rig.call(ToolName::AddObjectToScenegraph, spot);
    assert!(added.ok, "{}", added.text);
    let picked = rig.call(ToolName::PickObject, json!({"object_name": "blue_block"}));
    assert!(picked.ok, "{}", picked.text);
    // The fake arm has no table; it lets go at (0.4, -0.5), 14 cm from the spot.
    let placed = rig.call(
        ToolName::PlaceObject,
        json!({"place_position_name": "spot"}),
    );
    assert!(placed.ok, "{}", placed.text);
    assert!(
        placed.text.contains("It rests 14 cm from the point"),
        "{}",
        placed.text
    );
}

#[test]
fn a_robot_that_cannot_see_where_a_body_rests_records_the_place_it_meant() {
    let plan = Plan::new(vec![pick("blue_block"), place("apple")]);
    let mut rig = Rig::with_arm(
        Plan::default(),
        &[true; 8],
        &["blue_block"],
        ToolSet::vlm(),
        false,
    );
    rig.toolbox.propose(plan);
    let picked = rig.call(ToolName::PickObject, json!({"object_name": "blue_block"}));
    assert!(picked.ok, "{}", picked.text);
    let placed = rig.call(
        ToolName::PlaceObject,
        json!({"place_position_name": "apple"}),
    );
    assert!(placed.ok, "{}", placed.text);
    // The arm reported the table, as a real gripper does; the place meant the apple.
    assert_eq!(rig.toolbox.graph().parent("blue_block"), Some("apple"));
    assert_eq!(rig.toolbox.rules().resting_on("blue_block"), Some("apple"));
    assert!(placed.text.contains("on top of apple"), "{}", placed.text);
}

#[test]
fn confirmation_binds_to_the_plan() {
    // Declined: nothing moves, not even the camera.
    let plan = Plan::new(vec![scan(&["lemon"]), pick("lemon")]);
    let mut rig = Rig::new(plan.clone(), &[false], &["lemon"], ToolSet::vlm());
    assert!(
        rig.call(
            ToolName::PlanUsingAdvancedLlm,
            json!({"request_from_user": "the lemon"})
        )
        .ok
    );
    let scan_call = rig.call(
        ToolName::ScanAndUpdateCoordinatesInSceneGraph,
        json!({"targets_to_scan": ["lemon"]}),
    );
    assert!(
        !scan_call.ok && scan_call.text.contains("did not confirm"),
        "{}",
        scan_call.text
    );
    assert!(rig.toolbox.declined());
    assert_eq!(rig.scans.load(Ordering::SeqCst), 0);
    assert_eq!(rig.shown(), vec![plan.to_lines()], "the user saw the plan");

    // Confirmed: only the plan's motions, in order; a deviation is refused, the plan goes on.
    let mut rig = Rig::new(plan, &[true], &["lemon"], ToolSet::vlm());
    assert!(
        rig.call(
            ToolName::PlanUsingAdvancedLlm,
            json!({"request_from_user": "the lemon"})
        )
        .ok
    );
    let apple = rig.call(ToolName::PickObject, json!({"object_name": "apple"}));
    assert!(
        !apple.ok && apple.text.contains("not what the user confirmed"),
        "{}",
        apple.text
    );
    assert!(
        apple.text.contains("lemon"),
        "names the confirmed step: {}",
        apple.text
    );
    assert_eq!(rig.moves(), 0);
    let scan_ok = rig.call(
        ToolName::ScanAndUpdateCoordinatesInSceneGraph,
        json!({"targets_to_scan": ["lemon"]}),
    );
    assert!(scan_ok.ok, "{}", scan_ok.text);
    let lemon = rig.call(ToolName::PickObject, json!({"object_name": "lemon"}));
    assert!(lemon.ok, "{}", lemon.text);
    assert_eq!(rig.shown().len(), 1, "asked once for the whole plan");
    // The plan is done: another motion is a new plan the user is asked about (and declines).
    let more = rig.call(
        ToolName::PlaceObject,
        json!({"place_position_name": "apple"}),
    );
    assert!(!more.ok, "{}", more.text);
    assert_eq!(rig.shown().len(), 2);
    // Scene-graph edits are no motion: they need no confirmation.
    let edit = rig.call(
        ToolName::EditScenegraph,
        json!({"node_name": "lemon", "attribute_name": "things_to_know", "value": "held"}),
    );
    assert!(edit.ok, "{}", edit.text);
}

#[test]
fn once_the_run_is_interrupted_no_call_runs_and_nothing_moves() {
    let plan = Plan::new(vec![pick("blue_block"), place("apple")]);
    let mut rig = Rig::running(plan, &["blue_block"]);
    let stop = graspgraph_providers::Stop::new();
    rig.toolbox = rig.toolbox.with_stop(stop.clone());
    let picked = rig.call(ToolName::PickObject, json!({"object_name": "blue_block"}));
    assert!(picked.ok, "{}", picked.text);
    let moved = rig.moves();
    stop.raise();
    assert!(rig.toolbox.interrupted());
    let placed = rig.call(
        ToolName::PlaceObject,
        json!({"place_position_name": "apple"}),
    );
    assert!(!placed.ok);
    assert_eq!(placed.text, INTERRUPTED);
    let planned = rig.call(
        ToolName::PlanUsingAdvancedLlm,
        json!({"request_from_user": "x"}),
    );
    assert!(!planned.ok, "not even the planner runs");
    assert_eq!(rig.moves(), moved, "nothing moved after the stop");
    let last = rig.toolbox.records().last().expect("recorded");
    assert_eq!(last.motions, 0);
}

#[test]
fn a_completed_pick_and_place_are_journaled_each_in_one_entry_naming_the_motion() {
    let plan = Plan::new(vec![pick("blue_block"), place("apple")]);
    let mut rig = Rig::running(plan, &["blue_block"]);
    let picked = rig.call(ToolName::PickObject, json!({"object_name": "blue_block"}));
    assert!(picked.ok, "{}", picked.text);
    let placed = rig.call(
        ToolName::PlaceObject,
        json!({"place_position_name": "apple"}),
    );
    // It ran (the fake arm lets the block go onto the table, not the apple).
    assert!(placed.violation.is_none(), "{}", placed.text);
    let entries = rig.toolbox.journaled_graph().entries();
    assert_eq!(entries.len(), 2, "one entry each: {entries:?}");
    let motions = CompletedMotion::in_journal(entries);
    assert_eq!(
        motions,
        vec![
            CompletedMotion::PickObject {
                object: "blue_block".into(),
                point_m: position_of("blue_block").expect("in the fixture"),
            },
            CompletedMotion::PlaceObject {
                target: "apple".into(),
                point_m: position_of("apple").expect("in the fixture"),
                onto: Some("apple".into()),
            },
        ]
    );
    let records = rig.toolbox.records();
    assert!(records.iter().all(|r| r.motions == 1), "{records:?}");
}

mod fuzz {
    use super::*;
    use graspgraph_fuzz::{Target, join, split, text};

    /// The toolbox's reading of a model's tool calls, fuzzed (`graspgraph_fuzz`): up to four calls
    /// (name and argument text, joined by the separator) on a toolbox whose user declines every
    /// plan. Whatever the model sends, nothing moves (not even the camera), a refused call leaves
    /// the graph as it was, and the graph stays valid. `./dev fuzz` runs it a million times.
    #[test]
    fn tool_calls() {
        let call =
            |name: &str, arguments: serde_json::Value| [name.to_owned(), arguments.to_string()];
        let seeds = [
            [
                call(
                    "plan_using_advanced_llm",
                    json!({"request_from_user": "the lemon"}),
                ),
                call(
                    "scan_and_update_coordinates_in_scene_graph",
                    json!({"targets_to_scan": ["lemon", "Lemon ", "{{step_1}}"]}),
                ),
            ],
            [
                call("pick_object", json!({"object_name": "apple"})),
                call("place_object", json!({"place_position_name": "toolbox"})),
            ],
            [
                call(
                    "add_object_to_scenegraph",
                    json!({"object_name": "spot", "coordinates": [0.2, -0.6, 0.0], "contains": []}),
                ),
                call(
                    "edit_scenegraph",
                    json!({"node_name": "red block", "attribute_name": "contains", "value": []}),
                ),
            ],
            [
                call("ask_vqa_vlm", json!({"question": "Is there a lemon?"})),
                call(
                    "get_a_specific_coordinate_point_using_vlm",
                    json!({"prompt_to_vlm": "a free spot"}),
                ),
            ],
            [
                call("get_current_position_of_visible_apriltags", json!({})),
                ["pick".to_owned(), "not json".to_owned()],
            ],
        ]
        .map(|calls| join(calls.iter().flatten()));
        let plan = Plan::new(vec![scan(&["lemon"]), pick("lemon")]);
        Target::new("tool_calls", env!("CARGO_MANIFEST_DIR"))
            .seeds(seeds)
            .words(ToolName::ALL.iter().map(|tool| tool.as_str()))
            .max_len(16 * 1024)
            .cases(300)
            .run(|input| {
                let mut rig = Rig::new(plan.clone(), &[], &["lemon"], ToolSet::vlm());
                let parts = split(input, 8);
                for pair in parts.chunks(2) {
                    let before = rig.toolbox.graph().clone();
                    rig.toolbox.begin_turn();
                    let outcome = rig.toolbox.call(&text(pair[0]), &text(pair[1]));
                    assert!(!outcome.text.is_empty());
                    if !outcome.ok {
                        assert_eq!(rig.toolbox.graph(), &before, "{}", outcome.text);
                    }
                    let graph = rig.toolbox.graph();
                    assert_eq!(
                        SceneGraph::from_json_str(&graph.to_json_pretty())
                            .ok()
                            .as_ref(),
                        Some(graph)
                    );
                    assert_eq!(rig.moves(), 0, "moved without confirmation");
                    assert_eq!(
                        rig.scans.load(Ordering::SeqCst),
                        0,
                        "scanned without confirmation"
                    );
                }
            });
    }
}

#[test]
fn a_scan_looks_for_the_bodies_near_its_targets_and_those_not_localised() {
    let graph = SceneGraph::from_json_str(GRAPH).expect("the fixture is a valid graph");
    let rules = SymbolicState::live(graph.clone());
    let neighbours = |targets: &[&str]| {
        let targets: Vec<String> = targets.iter().map(|t| t.to_string()).collect();
        scan_neighbours(&graph, &rules, &targets)
    };
    // The apple's nearest localised body (the red block) lies 0.28 m away; the lemon's
    // whereabouts are unknown.
    assert_eq!(neighbours(&["apple"]), ["lemon"]);
    // The block on the red block first, the lemon after it.
    assert_eq!(neighbours(&["red_block"]), ["blue_block", "lemon"]);
    // Where no target has coordinates, any body may lie against them.
    assert_eq!(
        neighbours(&["lemon"]),
        [
            "toolbox",
            "toolbox_lid",
            "wrench",
            "apple",
            "red_block",
            "blue_block"
        ]
    );
}
