//! The cognitive layer of graspgraph: what the reasoning model is told, what it answers, and a
//! symbolic model of the tools that checks its plans before anything moves.
//!
//! - [`tools`]: what the models read of the paper's nine tools ([`ToolName`], [`ToolSet`], the
//!   shared types' one table): our descriptions carrying its rules, and argument schemas with
//!   node-name enums;
//! - [`plan`]: the plan format ([`Plan`], [`Step`]) with `{{step_N}}` placeholders for results of
//!   earlier steps ([`resolve_placeholders`]); [`parse`] reads a plan from what models send
//!   ([`parse_plan`]);
//! - [`prompt`]: the planner prompt of our own with the paper's rules ([`PlannerPrompt`], default
//!   and AprilTag variants);
//! - [`rules`]: the rules of the tools, in one place ([`SymbolicState`]): each tool's
//!   preconditions and effects over the scene graph, refused with a [`Violation`] written for
//!   the model; the verifier, the planner and the interaction layer's toolbox all read them;
//! - [`verify`](mod@verify): a whole plan through the model, and the goal judged symbolically
//!   ([`verify()`], [`VerifyReport`]) — the repair loop's check and the benchmark's Planning
//!   Feasibility;
//! - [`planner`]: the reasoning model asked for a plan and for repairs ([`Planner`]);
//! - [`search`]: the symbolic planner: from a state and a goal, the fewest moves found by search
//!   and written out as tool calls, proved by [`verify()`] ([`plan_to_goal`], [`GoalPlan`]).
//!
//! ```
//! use graspgraph_cognitive::{SymbolicState, ToolSet, Violation, parse_plan, verify};
//! use graspgraph_scene_graph::SceneGraph;
//!
//! let graph = SceneGraph::from_json_str(r#"{
//!   "workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
//!   "table": {"affordance": ["fixed in space"], "contains": ["box", "apple"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
//!   "box": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "Position is explicitly defined", "things_to_know": "None", "coordinates": [0.2, -0.6, 0.15]},
//!   "apple": {"affordance": ["pickable", "edible"], "contains": [], "position_in_cartesian_space": "centroid_can_be_obtained", "things_to_know": "A red apple.", "coordinates": []}
//! }"#).expect("a valid graph");
//! let state = SymbolicState::new(graph);
//!
//! // The apple has no coordinates yet: picking it first is refused.
//! let hasty = parse_plan("1. pick_object(object_name=\"apple\")\n2. place_object(\"box\")")?;
//! let report = verify(&hasty, &state, &ToolSet::vlm(), None);
//! assert!(matches!(report.violations[0], (1, Violation::NotLocalised { .. })));
//!
//! let careful = parse_plan(r#"{"steps": [
//!   {"tool": "scan_and_update_coordinates_in_scene_graph", "arguments": {"targets_to_scan": ["apple"]}},
//!   {"tool": "pick_object", "arguments": {"object_name": "apple"}},
//!   {"tool": "place_object", "arguments": {"place_position_name": "box"}}]}"#)?;
//! let report = verify(&careful, &state, &ToolSet::vlm(), None);
//! assert!(report.is_feasible());
//! assert_eq!(report.final_state.resting_on("apple"), Some("box"));
//! # Ok::<(), graspgraph_cognitive::PlanParseError>(())
//! ```

pub mod parse;
pub mod plan;
pub mod planner;
pub mod prompt;
pub mod rules;
pub mod search;
#[cfg(test)]
mod test_support;
pub mod tools;
pub mod verify;
pub mod violation;

pub use graspgraph_types::{ToolCall, ToolName, ToolSet, UnknownTool};
pub use parse::{PlanParseError, parse_plan};
pub use plan::{PlaceholderError, Plan, Step, resolve_placeholders, step_references};
pub use planner::{
    Attempt, AttemptOutcome, PlanOutcome, PlanRequest, Planner, PlannerConfig, PlannerError,
};
pub use prompt::{GraphRendering, PlannerPrompt, PromptVariant};
pub use rules::{CoordinateSource, Effects, Localisation, Observed, StepValue, SymbolicState};
pub use search::{
    Destination, GoalPlan, Move, SearchError, SearchOptions, apriltag_id, plan_to_goal,
    plan_to_goal_with,
};
pub use verify::{VerifyReport, verify};
pub use violation::{Violation, ViolationList};
