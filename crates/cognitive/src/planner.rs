//! The cognitive layer proper: ask the reasoning model for a plan, read it, check it with the
//! symbolic tool model, and send the violations back for repair a bounded number of times (as
//! SayPlan does with its scene-graph simulator).
//!
//! The planner never sees the scenario's goal: a plan is checked only for what the tools need
//! (names, pickability, the hand, the camera rule, fresh coordinates, lids, stacks), so the repair
//! loop cannot leak the answer. The benchmark judges the goal separately with [`crate::verify()`].

use graspgraph_providers::{ChatModel, ChatRequest, Message, ProviderError, ResponseFormat};

use crate::parse::{PlanParseError, parse_plan};
use crate::plan::Plan;
use crate::prompt::{GraphRendering, PlannerPrompt, PromptVariant};
use crate::rules::SymbolicState;
use crate::verify::{VerifyReport, verify};
use crate::violation::ViolationList;
use graspgraph_types::ToolSet;

/// How the planner asks.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// Repair rounds after the first answer (so at most `max_repairs + 1` model calls).
    pub max_repairs: usize,
    /// How the scene graph is shown.
    pub rendering: GraphRendering,
    /// Whether to ask for the plan's JSON schema as the response format.
    pub structured_output: bool,
    /// Sampling temperature (None: the provider's default).
    pub temperature: Option<f32>,
    /// Upper bound on generated tokens per answer (None: the provider's default).
    pub max_tokens: Option<u32>,
    /// At most this many violations are sent back in one repair message.
    pub max_violations_shown: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            max_repairs: 2,
            rendering: GraphRendering::Json,
            structured_output: true,
            temperature: None,
            max_tokens: None,
            max_violations_shown: 12,
        }
    }
}

/// What to plan.
#[derive(Debug, Clone, Copy)]
pub struct PlanRequest<'a> {
    /// The user's request, as the user said it.
    pub request: &'a str,
    /// The state to plan from; its graph is what the model is shown.
    pub state: &'a SymbolicState,
    /// The tools the executor may call.
    pub tools: &'a ToolSet,
    /// What happened so far, for a re-plan after a failure (shown to the model).
    pub context: Option<&'a str>,
}

/// One answer of the model.
#[derive(Debug, Clone)]
pub struct Attempt {
    /// The model's text.
    pub answer: String,
    /// What became of it.
    pub outcome: AttemptOutcome,
}

/// What became of one answer.
#[derive(Debug, Clone, PartialEq)]
pub enum AttemptOutcome {
    /// The answer could not be read as a plan.
    Unreadable(PlanParseError),
    /// The plan was read and checked; this many violations were found.
    Checked {
        /// Number of violations.
        violations: usize,
    },
}

/// The plan the planner settled on.
#[derive(Debug, Clone)]
pub struct PlanOutcome {
    /// The first plan without violations, or else the one with the fewest.
    pub plan: Plan,
    /// Its verification (without a goal).
    pub report: VerifyReport,
    /// Every answer, in order.
    pub attempts: Vec<Attempt>,
}

/// Why no plan came back.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlannerError {
    /// The model could not be reached or refused.
    #[error("the planning model failed: {0}")]
    Model(#[from] ProviderError),
    /// No answer could be read as a plan.
    #[error(
        "the planning model sent no readable plan in {attempts} answer(s); the last problem: {last_error}"
    )]
    NoPlan {
        /// Answers received.
        attempts: usize,
        /// Why the last one could not be read.
        last_error: PlanParseError,
    },
}

/// The cognitive layer: a reasoning model that writes plans, and the symbolic check that repairs
/// them.
pub struct Planner<M> {
    model: M,
    config: PlannerConfig,
}

impl<M: ChatModel> Planner<M> {
    /// A planner asking `model` with `config`.
    pub fn new(model: M, config: PlannerConfig) -> Self {
        Self { model, config }
    }

    /// The model, e.g. to read its usage totals.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// Asks for a plan, checks it, and asks for repairs until a plan has no violations or the
    /// repair rounds are used up; returns the first plan without violations, else the one with
    /// the fewest (earliest on ties).
    ///
    /// # Errors
    /// [`PlannerError::Model`] when a model call fails, [`PlannerError::NoPlan`] when no answer
    /// could be read as a plan.
    pub fn plan(&mut self, request: &PlanRequest<'_>) -> Result<PlanOutcome, PlannerError> {
        let prompt = PlannerPrompt {
            request: request.request,
            tools: request.tools,
            graph: request.state.graph(),
            variant: PromptVariant::for_tools(request.tools),
            rendering: self.config.rendering,
        };
        let mut messages = prompt.messages();
        let mut situation = Vec::new();
        if let Some(context) = request.context {
            situation.push(format!("What happened so far:\n{}", context.trim()));
        }
        if let Some(held) = request.state.holding() {
            situation.push(format!("The gripper holds `{held}` now."));
        }
        let stale = request.state.stale_nodes();
        if !stale.is_empty() {
            situation.push(format!(
                "These objects were moved and their coordinates are out of date: {}.",
                stale.join(", ")
            ));
        }
        if !situation.is_empty() {
            messages.push(Message::user(format!(
                "{}\nPlan from the current state.",
                situation.join("\n")
            )));
        }
        let objects: Vec<&str> = request.state.graph().object_names().collect();
        let response_format: Option<ResponseFormat> = self
            .config
            .structured_output
            .then(|| Plan::response_format(request.tools, &objects));
        let mut attempts = Vec::new();
        let mut best: Option<(Plan, VerifyReport)> = None;
        let mut last_error = None;
        for round in 0..=self.config.max_repairs {
            let chat = ChatRequest {
                messages: messages.clone(),
                response_format: response_format.clone(),
                temperature: self.config.temperature,
                max_tokens: self.config.max_tokens,
                ..ChatRequest::default()
            };
            let answer = self.model.complete(&chat)?.message.text_content();
            messages.push(Message::assistant(answer.clone()));
            let feedback = match parse_plan(&answer) {
                Err(error) => {
                    let feedback = format!(
                        "Your answer could not be read as a plan: {error}\nSend the whole plan again as JSON in the format asked for."
                    );
                    attempts.push(Attempt {
                        answer,
                        outcome: AttemptOutcome::Unreadable(error.clone()),
                    });
                    last_error = Some(error);
                    feedback
                }
                Ok(plan) => {
                    let report = verify(&plan, request.state, request.tools, None);
                    attempts.push(Attempt {
                        answer,
                        outcome: AttemptOutcome::Checked {
                            violations: report.violations.len(),
                        },
                    });
                    if report.is_feasible() {
                        return Ok(PlanOutcome {
                            plan,
                            report,
                            attempts,
                        });
                    }
                    let feedback = self.repair_message(&report);
                    if best
                        .as_ref()
                        .is_none_or(|(_, b)| report.violations.len() < b.violations.len())
                    {
                        best = Some((plan, report));
                    }
                    feedback
                }
            };
            if round < self.config.max_repairs {
                messages.push(Message::user(feedback));
            }
        }
        match (best, last_error) {
            (Some((plan, report)), _) => Ok(PlanOutcome {
                plan,
                report,
                attempts,
            }),
            (None, Some(last_error)) => Err(PlannerError::NoPlan {
                attempts: attempts.len(),
                last_error,
            }),
            // Every round either parses (setting `best`) or fails (setting `last_error`).
            (None, None) => Err(PlannerError::NoPlan {
                attempts: attempts.len(),
                last_error: PlanParseError::Empty,
            }),
        }
    }

    fn repair_message(&self, report: &VerifyReport) -> String {
        let shown = report
            .violations
            .len()
            .min(self.config.max_violations_shown);
        let mut text = format!(
            "Checked against the scene graph and the tools' rules, the plan cannot be executed:\n{}",
            ViolationList(&report.violations[..shown])
        );
        if shown < report.violations.len() {
            text.push_str(&format!(
                "... and {} more.\n",
                report.violations.len() - shown
            ));
        }
        text.push_str(
            "Fix every problem and send the whole corrected plan again, from the first step, in the same JSON format.",
        );
        text
    }
}
