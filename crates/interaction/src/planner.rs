//! The cognitive layer behind `plan_using_advanced_llm`: the reasoning model's plan, checked by
//! the symbolic tool model, shown to the interaction model with what the check still found; or
//! the symbolic planner's proved plan for a goal ([`GoalPlanner`]).

use crate::toolbox::{PlannedTask, TaskPlanner};
use graspgraph_cognitive::{
    PlanRequest, Planner, SearchOptions, SymbolicState, ToolSet, plan_to_goal_with,
};
use graspgraph_providers::ChatModel;
use graspgraph_types::Predicate;

impl<M: ChatModel> TaskPlanner for Planner<M> {
    fn plan(
        &mut self,
        request: &str,
        state: &SymbolicState,
        tools: &ToolSet,
    ) -> Result<PlannedTask, String> {
        let outcome = Planner::plan(
            self,
            &PlanRequest {
                request,
                state,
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

/// The symbolic planner behind `plan_using_advanced_llm`: plans a fixed goal from the run's
/// state as it is now (the request's words are not read: the goal stands for them) and shows
/// the moves and the proved plan.
#[derive(Debug, Clone)]
pub struct GoalPlanner {
    goal: Predicate,
    /// The goal in words, shown above the plan.
    words: Option<String>,
    options: SearchOptions,
}

impl GoalPlanner {
    /// A planner for `goal` (names as the scene graph's nodes, `for_all` expanded).
    pub fn new(goal: Predicate) -> Self {
        Self {
            goal,
            words: None,
            options: SearchOptions::default(),
        }
    }

    /// The same planner showing `words` (the goal as the user should read it, with what it
    /// rests on) above every plan, for the user to confirm.
    pub fn described(self, words: impl Into<String>) -> Self {
        Self {
            words: Some(words.into()),
            ..self
        }
    }

    /// The goal it plans for.
    pub fn goal(&self) -> &Predicate {
        &self.goal
    }
}

impl TaskPlanner for GoalPlanner {
    fn plan(
        &mut self,
        _request: &str,
        state: &SymbolicState,
        tools: &ToolSet,
    ) -> Result<PlannedTask, String> {
        let found = plan_to_goal_with(state, &self.goal, tools, &self.options)
            .map_err(|e| format!("no plan: {e}. Nothing was moved"))?;
        let text = if found.already_reached() {
            found.summary()
        } else {
            format!(
                "Moves ({}):\n{}\n\nPlan ({} steps, checked symbolically):\n{}",
                found.motions(),
                found.summary(),
                found.plan.steps.len(),
                found.plan.to_lines()
            )
        };
        let text = match &self.words {
            Some(words) => format!("Goal: {words}\n\n{text}"),
            None => text,
        };
        Ok(PlannedTask {
            plan: found.plan,
            text,
        })
    }
}
