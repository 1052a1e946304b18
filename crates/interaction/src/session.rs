//! The interaction loop: the model gets the request, calls tools, reads every result, and ends
//! with a report to the user, within the run's budgets.

use crate::progress::{Progress, call_tool};
use crate::prompt::system_prompt;
use crate::toolbox::{INTERRUPTED, ToolOutcome, Toolbox};
use graspgraph_cognitive::ToolName;
use graspgraph_providers::{ChatModel, ChatRequest, Message, ToolCallRequest, ToolChoice};
use serde::Serialize;
use std::time::Instant;

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// The model finished and reported to the user.
    Finished,
    /// The user declined the plan.
    Declined,
    /// A budget (turns, tool calls, wall time) ran out.
    BudgetSpent,
    /// The model could not be reached, after the provider's retries.
    ModelFailed,
    /// The model repeated the same failing call [`REPEATED_FAILURES`] times in a row.
    Stuck,
    /// The run was interrupted (Ctrl-C or SIGTERM): no tool call or motion started after it.
    Interrupted,
}

/// Identical failing calls in a row that end a run: the model is not acting on the answers.
pub const REPEATED_FAILURES: usize = 3;

/// The end of a run of the interaction loop.
#[derive(Debug, Clone, Serialize)]
pub struct SessionOutcome {
    /// How it ended.
    pub ending: Ending,
    /// The model's last message to the user, or what stopped the run.
    pub final_message: String,
    /// Model turns taken.
    pub turns: usize,
    /// Wall-clock seconds.
    pub wall_s: f64,
}

/// Answers the model when it stops calling tools and speaks to the user.
pub trait User: Send {
    /// The user's reply to `assistant_text`, or `None` to end the conversation.
    fn reply(&mut self, assistant_text: &str) -> Option<String>;
}

/// The non-interactive user of `graspgraph run`: when the model asks before anything moved
/// (typically to confirm the plan), it answers once with a go-ahead — the code's own
/// confirmation gate still decides whether the robot may move — and otherwise ends the run.
#[derive(Debug, Default)]
pub struct GoAheadUser {
    replies: usize,
}

impl User for GoAheadUser {
    fn reply(&mut self, _assistant_text: &str) -> Option<String> {
        // Two go-aheads cover "shall I proceed?" after the plan and after a re-plan.
        (self.replies < 2).then(|| {
            self.replies += 1;
            "Yes, go ahead and carry out the plan.".to_string()
        })
    }
}

/// Runs the interaction loop for `request` until the model finishes or a budget runs out,
/// reporting each tool call to `progress` as it happens.
pub fn run_session(
    model: &mut dyn ChatModel,
    toolbox: &mut Toolbox,
    user: &mut dyn User,
    request: &str,
    perception_note: &str,
    progress: &dyn Progress,
) -> SessionOutcome {
    let started = Instant::now();
    let budgets = toolbox.budgets();
    let mut messages = vec![
        Message::system(system_prompt(perception_note)),
        Message::user(request),
    ];
    // The loop's first act: the cognitive layer plans the request, and the plan opens the
    // conversation as the result of the model's own planner call would (it may call again).
    if toolbox.tools().contains(ToolName::PlanUsingAdvancedLlm) {
        let call = ToolCallRequest {
            id: "call_plan_0".to_string(),
            name: ToolName::PlanUsingAdvancedLlm.as_str().to_string(),
            arguments: serde_json::json!({ "request_from_user": request }).to_string(),
        };
        toolbox.begin_turn();
        let outcome = call_tool(toolbox, progress, &call.name, &call.arguments);
        messages.push(Message::assistant_tool_calls(vec![call.clone()]));
        messages.push(Message::tool_result(call.id, result_text(outcome)));
    }
    let mut turns = 0;
    // The last failing call (name and raw arguments) and how often it came in a row.
    let mut repeated: (Option<(String, String)>, usize) = (None, 0);
    let end = |ending, final_message: String, turns| SessionOutcome {
        ending,
        final_message,
        turns,
        wall_s: started.elapsed().as_secs_f64(),
    };
    loop {
        if toolbox.interrupted() {
            return end(Ending::Interrupted, INTERRUPTED.to_string(), turns);
        }
        if turns >= budgets.max_turns {
            return end(
                Ending::BudgetSpent,
                format!("stopped after {turns} model turns"),
                turns,
            );
        }
        if started.elapsed().as_secs_f64() > budgets.max_wall_s {
            return end(
                Ending::BudgetSpent,
                format!("stopped after {:.0} s of wall time", budgets.max_wall_s),
                turns,
            );
        }
        if toolbox.records().len() >= budgets.max_tool_calls {
            return end(
                Ending::BudgetSpent,
                format!("stopped after {} tool calls", budgets.max_tool_calls),
                turns,
            );
        }
        turns += 1;
        toolbox.begin_turn();
        let names: Vec<String> = toolbox.graph().names().map(str::to_string).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let request = ChatRequest {
            tools: graspgraph_cognitive::tools::tool_specs(toolbox.tools(), &names),
            tool_choice: ToolChoice::Auto,
            ..ChatRequest::new(messages.clone())
        };
        let response = match model.complete(&request) {
            Ok(r) => r,
            // The stop request gave the call up: the run was interrupted, the model did not fail.
            Err(e) if e.is_interrupted() || toolbox.interrupted() => {
                return end(Ending::Interrupted, e.to_string(), turns);
            }
            // The run's deadline stopped the call: the budget is spent, the model did not fail.
            Err(e) if e.is_run_deadline() => return end(Ending::BudgetSpent, e.to_string(), turns),
            Err(e) => return end(Ending::ModelFailed, e.to_string(), turns),
        };
        let message = response.message;
        messages.push(message.clone());
        if message.tool_calls.is_empty() {
            let text = message.text_content();
            if toolbox.declined() {
                return end(Ending::Declined, text, turns);
            }
            match user.reply(&text) {
                Some(reply) => messages.push(Message::user(reply)),
                None => return end(Ending::Finished, text, turns),
            }
            continue;
        }
        for call in &message.tool_calls {
            if toolbox.interrupted() {
                return end(Ending::Interrupted, INTERRUPTED.to_string(), turns);
            }
            let outcome = call_tool(toolbox, progress, &call.name, &call.arguments);
            let key = Some((call.name.clone(), call.arguments.clone()));
            if outcome.ok {
                repeated = (None, 0);
            } else if repeated.0 == key {
                repeated.1 += 1;
            } else {
                repeated = (key, 1);
            }
            if repeated.1 >= REPEATED_FAILURES {
                return end(
                    Ending::Stuck,
                    format!(
                        "stopped: the model called {} with the same arguments {REPEATED_FAILURES} times and it failed each time: {}",
                        call.name, outcome.text
                    ),
                    turns,
                );
            }
            messages.push(Message::tool_result(call.id.clone(), result_text(outcome)));
        }
    }
}

/// What the model reads of a tool's outcome.
fn result_text(outcome: ToolOutcome) -> String {
    if outcome.ok {
        outcome.text
    } else {
        format!("FAILED: {}", outcome.text)
    }
}
