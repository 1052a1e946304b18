//! The cognitive layer behind `plan_using_advanced_llm`: the reasoning model's plan, checked by
//! the symbolic tool model, shown to the interaction model with what the check still found.

use crate::toolbox::{PlannedTask, TaskPlanner};
use graspgraph_cognitive::{PlanRequest, Planner, SymbolicState, ToolSet};
use graspgraph_providers::ChatModel;
use graspgraph_scene_graph::SceneGraph;

impl<M: ChatModel> TaskPlanner for Planner<M> {
    fn plan(
        &mut self,
        request: &str,
        graph: &SceneGraph,
        tools: &ToolSet,
        holding: Option<&str>,
    ) -> Result<PlannedTask, String> {
        let mut state = SymbolicState::new(graph.clone());
        if let Some(held) = holding {
            state = state.with_holding(held);
        }
        let outcome = Planner::plan(
            self,
            &PlanRequest {
                request,
                state: &state,
                tools,
                context: None,
            },
        )
        .map_err(|e| format!("{e}. Tell the user that no plan could be made"))?;
        let mut text = format!(
            "Plan ({} steps):\n{}",
            outcome.plan.steps.len(),
            outcome.plan.to_lines()
        );
        if !outcome.report.violations.is_empty() {
            text.push_str("\nThe symbolic check still finds problems in this plan; mind them while executing:\n");
            for (step, violation) in &outcome.report.violations {
                text.push_str(&format!("- step {step}: {violation}\n"));
            }
        }
        Ok(PlannedTask {
            plan: outcome.plan,
            text,
        })
    }
}
