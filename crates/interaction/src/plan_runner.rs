//! Runs a given plan (a scenario's reference plan: the benchmark's `--planner oracle`) through
//! the same toolbox and rules as a model's calls, one step per turn, resolving `{{step_N}}`
//! placeholders from earlier results.

use crate::progress::{Progress, call_tool};
use crate::toolbox::{INTERRUPTED, Toolbox};
use graspgraph_cognitive::{Plan, resolve_placeholders};
use serde::Serialize;
use serde_json::Value;

/// How far a plan got.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanRun {
    /// Steps that succeeded.
    pub steps_done: usize,
    /// Steps in the plan.
    pub steps_total: usize,
    /// The first failure: step number (1-based) and what the tool said.
    pub failure: Option<(usize, String)>,
    /// Whether the run was interrupted (Ctrl-C or SIGTERM): the failed step was not called, or
    /// the interruption stopped it (a scan before its next vantage point).
    pub interrupted: bool,
}

/// Proposes `plan` for confirmation (asked before its first motion) and executes it step by
/// step, reporting each call to `progress`; stops at the first failed step, and before the next
/// step once the run is interrupted.
pub fn run_plan(toolbox: &mut Toolbox, plan: &Plan, progress: &dyn Progress) -> PlanRun {
    toolbox.propose(plan.clone());
    let mut results: Vec<Value> = Vec::with_capacity(plan.steps.len());
    let steps_total = plan.steps.len();
    for (i, step) in plan.steps.iter().enumerate() {
        let fail = |text: String| PlanRun {
            steps_done: i,
            steps_total,
            failure: Some((i + 1, text)),
            interrupted: false,
        };
        if toolbox.interrupted() {
            return PlanRun {
                interrupted: true,
                ..fail(INTERRUPTED.to_string())
            };
        }
        let arguments = match resolve_placeholders(
            &serde_json::Value::Object(step.arguments.clone()),
            &results,
        ) {
            Ok(a) => a,
            Err(e) => return fail(e.to_string()),
        };
        toolbox.begin_turn();
        let outcome = call_tool(
            toolbox,
            progress,
            step.tool.as_str(),
            &arguments.to_string(),
        );
        if !outcome.ok {
            return PlanRun {
                interrupted: toolbox.interrupted(),
                ..fail(outcome.text)
            };
        }
        results.push(outcome.value);
    }
    PlanRun {
        steps_done: steps_total,
        steps_total,
        failure: None,
        interrupted: false,
    }
}
