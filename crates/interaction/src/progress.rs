//! What a run reports while it goes on, as the paper's interaction layer shows its status: each
//! model call with its role and time, each tool call and its result as it completes, re-plans.
//!
//! The loop ([`crate::run_session`], [`crate::run_plan`]) reports tool calls; [`ReportedModel`]
//! wraps a model to report its calls. A front end implements [`Progress`] to show them.

use crate::toolbox::{ToolOutcome, Toolbox};
use graspgraph_cognitive::ToolName;
use graspgraph_providers::{ChatModel, ChatRequest, ChatResponse, ProviderError};
use std::sync::Arc;
use std::time::Instant;

/// One thing that happened during a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event<'a> {
    /// A model was asked.
    ModelStarted {
        /// The layer it serves: `interaction`, `planner`, `vlm`.
        role: &'a str,
        /// The model and where it runs.
        model: &'a str,
    },
    /// A model answered (or failed).
    ModelFinished {
        /// The layer it serves.
        role: &'a str,
        /// Seconds since [`Event::ModelStarted`].
        elapsed_s: f64,
        /// Tokens generated, when it answered.
        completion_tokens: Option<u64>,
        /// What failed, when it failed.
        error: Option<&'a str>,
    },
    /// The plan is asked for again after the first one (a failure, or a changed scene).
    Replanning,
    /// A tool is called.
    ToolStarted {
        /// The tool's name as the caller wrote it.
        name: &'a str,
        /// Its raw argument text.
        arguments: &'a str,
    },
    /// A tool call completed.
    ToolFinished {
        /// The tool's name as the caller wrote it.
        name: &'a str,
        /// Whether it did what was asked.
        ok: bool,
        /// What the caller is told (for the planner: the plan).
        text: &'a str,
        /// Seconds since [`Event::ToolStarted`].
        elapsed_s: f64,
    },
}

/// Receives a run's [`Event`]s as they happen; shared by the loop and the models it calls.
pub trait Progress: Send + Sync {
    /// Shows or records `event`.
    fn report(&self, event: &Event<'_>);
}

/// Reports nothing (benchmarks, tests).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn report(&self, _event: &Event<'_>) {}
}

/// A model whose calls are reported as [`Event::ModelStarted`] and [`Event::ModelFinished`].
pub struct ReportedModel<M> {
    inner: M,
    role: String,
    progress: Arc<dyn Progress>,
}

impl<M> ReportedModel<M> {
    /// Reports the calls of `inner`, which serves the layer `role`, to `progress`.
    pub fn new(inner: M, role: impl Into<String>, progress: Arc<dyn Progress>) -> Self {
        Self {
            inner,
            role: role.into(),
            progress,
        }
    }
}

impl<M: ChatModel> ChatModel for ReportedModel<M> {
    fn complete(&mut self, request: &ChatRequest) -> Result<ChatResponse, ProviderError> {
        let model = self.inner.name();
        self.progress.report(&Event::ModelStarted {
            role: &self.role,
            model: &model,
        });
        let started = Instant::now();
        let result = self.inner.complete(request);
        let error = result.as_ref().err().map(ToString::to_string);
        self.progress.report(&Event::ModelFinished {
            role: &self.role,
            elapsed_s: started.elapsed().as_secs_f64(),
            completion_tokens: result.as_ref().ok().map(|r| r.usage.completion_tokens),
            error: error.as_deref(),
        });
        result
    }

    fn name(&self) -> String {
        self.inner.name()
    }
}

/// [`Toolbox::call`] with the call and its outcome reported (and a re-plan announced).
pub(crate) fn call_tool(
    toolbox: &mut Toolbox,
    progress: &dyn Progress,
    name: &str,
    arguments: &str,
) -> ToolOutcome {
    let planner = ToolName::PlanUsingAdvancedLlm.as_str();
    if name == planner && toolbox.records().iter().any(|r| r.name == planner) {
        progress.report(&Event::Replanning);
    }
    progress.report(&Event::ToolStarted { name, arguments });
    let started = Instant::now();
    let outcome = toolbox.call(name, arguments);
    progress.report(&Event::ToolFinished {
        name,
        ok: outcome.ok,
        text: &outcome.text,
        elapsed_s: started.elapsed().as_secs_f64(),
    });
    outcome
}
