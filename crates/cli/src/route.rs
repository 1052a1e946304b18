//! Who plans and who runs the plan: `--planner` and `--executor` on `run`, `chat` and
//! `bench paper`, and the config file's `[route]` table. Flags override the file; with neither,
//! the embedded local model takes the goal route run by code (it cannot write or walk long tool
//! plans) and an endpoint model the paper's route.

use crate::models::{ModelSetup, Recording};
use graspgraph_harness::episode::{Driver, Execution, GoalSource, PlanSource};
use serde::{Deserialize, Serialize};

/// Who works out the steps of the request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlannerChoice {
    /// The paper's route: the planner model writes the tool sequence, checked and repaired
    /// against the rules.
    Llm,
    /// The goal route: the request is read as a goal over the scene graph (the model answers
    /// only small questions with listed answers) and the symbolic planner works out a plan
    /// proved by the rules.
    Symbolic,
    /// The scenario's reference plan, whatever the request says: measures the execution and
    /// perception layers alone.
    Oracle,
}

/// Who runs the plan's steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutorChoice {
    /// The interaction model calls the tools one by one, reading every result (the paper's).
    Model,
    /// Code runs the steps through the same gate, scans again after a failed step and asks the
    /// planner again (a reference plan runs once).
    Code,
}

/// The config file's `[route]` table.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouteConfig {
    /// As `--planner`.
    pub planner: Option<PlannerChoice>,
    /// As `--executor`.
    pub executor: Option<ExecutorChoice>,
}

/// A resolved route.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Route {
    /// Who plans.
    pub planner: PlannerChoice,
    /// Who runs the plan.
    pub executor: ExecutorChoice,
}

impl Route {
    /// The flags over the config file over the defaults: the planner is symbolic when the
    /// planner model is the embedded local one (else llm); the executor is code for the
    /// symbolic and oracle planners and the model for the llm planner.
    pub fn resolve(
        planner: Option<PlannerChoice>,
        executor: Option<ExecutorChoice>,
        setup: &ModelSetup,
    ) -> Self {
        let planner = planner
            .or(setup.route.planner)
            .unwrap_or(if setup.planner_is_local() {
                PlannerChoice::Symbolic
            } else {
                PlannerChoice::Llm
            });
        let executor = executor.or(setup.route.executor).unwrap_or(match planner {
            PlannerChoice::Llm => ExecutorChoice::Model,
            PlannerChoice::Symbolic | PlannerChoice::Oracle => ExecutorChoice::Code,
        });
        Self { planner, executor }
    }

    /// The episode's driver, its models recorded in `recording`. `goal` overrides where the
    /// symbolic planner's goal comes from (default: the request). The interaction model is made
    /// wherever it talks, runs tools, or writes a generated initial graph.
    ///
    /// # Errors
    /// When a model cannot be started.
    pub fn driver(
        &self,
        goal: Option<GoalSource>,
        setup: &ModelSetup,
        recording: &Recording,
    ) -> anyhow::Result<Driver> {
        let planner = match (self.planner, goal) {
            (PlannerChoice::Llm, _) => PlanSource::Model(setup.planner(recording)?),
            (PlannerChoice::Oracle, _) => PlanSource::Reference,
            (PlannerChoice::Symbolic, Some(goal)) => PlanSource::Goal(goal),
            (PlannerChoice::Symbolic, None) => {
                PlanSource::Goal(GoalSource::Request(setup.answerer(recording)?))
            }
        };
        // A planner naming the scenario's nodes is given the scenario's graph: then the
        // interaction model only runs tools, and code needs none.
        let interaction = match self.executor {
            ExecutorChoice::Code if planner.names_scenario_nodes() => None,
            _ => Some(setup.interaction(recording)?),
        };
        Ok(Driver {
            planner,
            executor: self.execution(),
            interaction,
        })
    }

    /// The harness's executor.
    pub fn execution(&self) -> Execution {
        match self.executor {
            ExecutorChoice::Model => Execution::Model,
            ExecutorChoice::Code => Execution::Code,
        }
    }
}
