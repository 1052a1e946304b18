//! The interaction layer of graspgraph (the paper's execution-oriented LLM in a feedback loop).
//!
//! It takes the user's request, gets a plan from the cognitive layer (`plan_using_advanced_llm`),
//! asks the user to confirm, then executes the paper's tools one movement at a time, reads every
//! result, updates the scene graph from what the robot and the camera report, and re-plans on
//! failure within budgets. The rules — the cognitive layer's, the same code that verifies plans —
//! are enforced in [`Toolbox::call`], whoever calls: a model ([`run_session`]) or a given plan
//! ([`run_plan`]); no motion runs before the user confirmed the plan, and then only its steps.
//!
//! A run's stop request (Ctrl-C, SIGTERM: a [`graspgraph_providers::Stop`] given to
//! [`Toolbox::with_stop`]) is checked before every tool call, every motion and every model turn;
//! the loops then end [`Ending::Interrupted`]. Completed motions are journaled with the scene
//! graph's changes ([`CompletedMotion`]), so an interrupted run can be continued.
//!
//! The interaction layer knows no simulator: the robot comes in as a [`RobotBackend`] (the
//! execution layer's `Robot` plus a `WristCamera`), the VLM as a perception-layer `Vlm`.

mod cell;
mod consent;
pub mod generate;
mod motions;
mod plan_runner;
mod planner;
mod progress;
mod prompt;
mod session;
mod toolbox;

pub use cell::{CellError, Obstacles, RobotBackend, RobotCell};
pub use generate::{GenerateError, GenerateOptions, GeneratedGraph, generate_scene_graph};
pub use motions::CompletedMotion;
pub use plan_runner::{PlanRun, run_plan};
pub use planner::GoalPlanner;
pub use progress::{Event, NoProgress, Progress, ReportedModel};
pub use prompt::system_prompt;
pub use session::{Ending, GoAheadUser, REPEATED_FAILURES, SessionOutcome, User, run_session};
pub use toolbox::{
    AlwaysConfirm, Budgets, Confirmer, INTERRUPTED, Localiser, PerceptionScan, PlannedTask,
    TaskPlanner, ToolCallRecord, ToolOutcome, Toolbox, ToolboxParts, known_bodies,
};
