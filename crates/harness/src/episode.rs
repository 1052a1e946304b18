//! One episode: a scenario trial on the simulator, run by the interaction layer (a model, the
//! scenario's reference plan, or the symbolic planner's plans for a goal), then scored on the
//! simulator's ground truth.
//!
//! `graspgraph run` runs one episode; `graspgraph bench paper` runs many.
//!
//! An episode stops cleanly on the run's stop request ([`EpisodeSpec::stop`]: Ctrl-C, SIGTERM):
//! no tool call or motion starts after it, and it ends `interrupted` with its final scene graph
//! written. It can then be continued ([`EpisodeSpec::resume`]): the scene graph is the initial
//! graph with its journal replayed; the simulated world, which died with the interrupted
//! process, is laid out again and the arm does the journal's completed picks and places once
//! more (the journal records each motion in the same line as what it changed, so the rebuilt
//! world is the one the journal describes, checked against its containment); then an object
//! left in the gripper is put back where it was picked, the robot looks again (a scan; each of
//! these confirmed like any motion) and the remaining steps are planned from the current state.

use crate::backend::{self, RobotLink, Truth, simulated_world, with_simulator};
use crate::score::{GraphScore, scene_graph_errors, score_generated};
use crate::seeing::SeeingAnswerer;
use graspgraph_cognitive::Step;
use graspgraph_cognitive::goal::{self, QuestionAnswerer};
use graspgraph_cognitive::{Plan, SymbolicState, ToolName, ToolSet, verify};
use graspgraph_execution::{Executor, RobotModel};
use graspgraph_interaction::{
    AlwaysConfirm, Budgets, CompletedMotion, Confirmer, Ending, GenerateOptions, GoAheadUser,
    GoalPlanner, Localiser, NoProgress, Obstacles, PerceptionScan, PlanRun, Progress, RobotCell,
    TaskPlanner, ToolCallRecord, Toolbox, ToolboxParts, User, generate_scene_graph, known_bodies,
    run_plan, run_session,
};
use graspgraph_perception::PerceptionError;
use graspgraph_perception::Vlm;
use graspgraph_perception::scan::{LocatedObject, PerceptionOptions, ScanReport};
use graspgraph_perception::simulator_vlm::SimulatorVlm;
use graspgraph_providers::{ChatModel, Stop};
use graspgraph_scene_graph::{JournaledGraph, SceneGraph, SceneGraphError};
use graspgraph_sim::robot::SimRobot;
use graspgraph_sim::scenario::{InitialGraph, Scenario, ScenarioError, Trial};
use graspgraph_sim::world::World;
use graspgraph_types::Predicate;
use serde::Serialize;
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

/// Who drives the episode: who plans (behind `plan_using_advanced_llm`) and who runs the plan.
pub struct Driver {
    /// Who works out the steps.
    pub planner: PlanSource,
    /// Who runs them.
    pub executor: Execution,
    /// The interaction model: it calls the tools under [`Execution::Model`], and writes the
    /// initial scene graph where the scenario has the models write it (without one, the
    /// scenario's graph is given).
    pub interaction: Option<Box<dyn ChatModel>>,
}

impl Driver {
    /// The paper's route: `planner` behind `plan_using_advanced_llm`, the interaction model
    /// calling the tools.
    pub fn model(interaction: Box<dyn ChatModel>, planner: Box<dyn TaskPlanner>) -> Self {
        Self {
            planner: PlanSource::Model(planner),
            executor: Execution::Model,
            interaction: Some(interaction),
        }
    }

    /// The scenario's reference plan, run by code once through the same toolbox and rules.
    pub fn reference_plan() -> Self {
        Self {
            planner: PlanSource::Reference,
            executor: Execution::Code,
            interaction: None,
        }
    }

    /// The symbolic planner's plans for a goal from `goal`, run by code.
    pub fn symbolic(goal: GoalSource) -> Self {
        Self {
            planner: PlanSource::Goal(goal),
            executor: Execution::Code,
            interaction: None,
        }
    }

    /// The same driver with `interaction` as its interaction model.
    #[must_use]
    pub fn with_interaction(self, interaction: Box<dyn ChatModel>) -> Self {
        Self {
            interaction: Some(interaction),
            ..self
        }
    }

    /// The same driver with `executor` running the plans.
    #[must_use]
    pub fn run_by(self, executor: Execution) -> Self {
        Self { executor, ..self }
    }
}

/// Who works out the steps of the request.
pub enum PlanSource {
    /// A planner over a model (the cognitive layer: the reasoning model, checked and repaired
    /// symbolically).
    Model(Box<dyn TaskPlanner>),
    /// The scenario's reference plan (the benchmark's oracle).
    Reference,
    /// The symbolic planner's fewest-motion plan, proved by the rules, for a goal.
    Goal(GoalSource),
}

impl PlanSource {
    /// Whether its plans or goal name the scenario's own nodes (a reference plan, a given goal):
    /// such a planner is always given the scenario's graph, never a generated one.
    pub fn names_scenario_nodes(&self) -> bool {
        !matches!(
            self,
            PlanSource::Model(_) | PlanSource::Goal(GoalSource::Request(_))
        )
    }
}

/// Who runs a plan's steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Execution {
    /// The interaction model calls the tools, one movement per turn, reading every result
    /// (the paper's route).
    Model,
    /// Code runs the plan's steps through the toolbox's gate (no model chooses calls); after a
    /// failed step the request is planned again from the run's rules state (the scene graph,
    /// the held object, and what the failure left to be localised again, such as the object
    /// of a slipped grasp, which the new plan scans first), within the budget of plans. A
    /// reference plan runs once.
    #[default]
    Code,
}

/// Where the symbolic planner's goal comes from.
pub enum GoalSource {
    /// The scenario's own goal (`--goal oracle`): planning judged apart from translating the
    /// request.
    Oracle,
    /// A goal in the scene graph's node names, `for_all` expanded.
    Given(Predicate),
    /// The request, translated into a goal on the episode's start graph
    /// ([`graspgraph_cognitive::goal::translate`]); what the graph does not state is asked of
    /// the answerer.
    Request(Box<dyn QuestionAnswerer>),
}

/// What the scan tool localises with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PerceptionMode {
    /// The perception layer: the VLM's boxes lifted through depth into fused point clouds.
    #[default]
    Vlm,
    /// Ground-truth centroids from the simulator (what the camera could see: not inside a
    /// closed container, and never while holding), to measure the other layers alone.
    Oracle,
}

/// The scan of [`PerceptionMode::Oracle`]: the simulator's ground truth under the camera's rules.
struct GroundTruthScan;

impl Localiser for GroundTruthScan {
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
        if names.is_empty() {
            return Err(PerceptionError::NoTargets);
        }
        let world = simulated_world(cell.robot());
        let mut report = ScanReport::default();
        for name in names {
            let seen = world
                .as_ref()
                .filter(|w| w.shut_in_by(name).is_none())
                .and_then(|w| w.centroid(name));
            match seen {
                Some(c) => report.located.push(LocatedObject {
                    name: name.clone(),
                    position: [c.x, c.y, c.z],
                    seen_from: vec!["ground truth".to_string()],
                    voxels: 0,
                }),
                None => report.not_seen.push(name.clone()),
            }
        }
        Ok(report)
    }
}

/// How one episode is set up.
pub struct EpisodeSpec {
    /// The scenario.
    pub scenario: Scenario,
    /// Which start/end configuration (index).
    pub configuration: usize,
    /// Seed of the trial's layout and the simulator's noise.
    pub seed: u64,
    /// The request; `None` takes the scenario's request variant `seed % variants`.
    pub request: Option<String>,
    /// Which robot the episode drives: the simulator in process (the default), served over
    /// ROS 2, or a robot on the ROS 2 network.
    pub robot: RobotLink,
    /// Where the motion planner's obstacles come from: the simulator's ground truth (the
    /// default), what the camera saw, or the simulator's fixed bodies only (as the paper's
    /// planner).
    pub obstacles: Obstacles,
    /// What the scan tool localises with.
    pub perception: PerceptionMode,
    /// The chance that a grasp which took hold slips out while lifting (seeded by the trial's
    /// seed): a fault to watch the run recover from.
    pub slip_probability: f64,
    /// The VLM; `None` uses the simulator's stand-in VLM.
    pub vlm: Option<Box<dyn Vlm + Send>>,
    /// Who confirms the plan (`--yes`: [`AlwaysConfirm`]).
    pub confirmer: Box<dyn Confirmer>,
    /// Who answers the model when it speaks to the user (`run`: [`GoAheadUser`]; `chat`: a person).
    pub user: Box<dyn User>,
    /// Where to write annotated images and the scene graph with its journal; `None` keeps all in memory.
    pub out_dir: Option<PathBuf>,
    /// Budgets of the run.
    pub budgets: Budgets,
    /// Where the run reports its tool calls as they happen.
    pub progress: Arc<dyn Progress>,
    /// The run's stop request (Ctrl-C, SIGTERM): the episode ends `interrupted` before its next
    /// step once it is raised.
    pub stop: Stop,
    /// Continue the interrupted run whose files are in `out_dir` (see the module docs) instead
    /// of starting one; an out folder holding no initial scene graph yet starts the task anew.
    pub resume: bool,
}

impl EpisodeSpec {
    /// A spec with defaults: first configuration, simulator VLM, ground-truth obstacles, `--yes`.
    pub fn new(scenario: Scenario, seed: u64) -> Self {
        Self {
            scenario,
            configuration: 0,
            seed,
            request: None,
            robot: RobotLink::Simulator,
            obstacles: Obstacles::GroundTruth,
            perception: PerceptionMode::Vlm,
            slip_probability: 0.0,
            vlm: None,
            confirmer: Box::new(AlwaysConfirm),
            user: Box::new(GoAheadUser::default()),
            out_dir: None,
            budgets: Budgets::default(),
            progress: Arc::new(NoProgress),
            stop: Stop::new(),
            resume: false,
        }
    }
}

/// What an episode did and how it scored.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeReport {
    /// Scenario id.
    pub scenario: String,
    /// Configuration name.
    pub configuration: String,
    /// Seed.
    pub seed: u64,
    /// The request.
    pub request: String,
    /// Whether the scenario's goal holds at the end on the simulator's ground truth (in
    /// process, or asked of a simulator served over ROS 2); false when there is none to judge
    /// by ([`EpisodeReport::ground_truth`]).
    pub goal_met: bool,
    /// Whether the episode was scored on a simulator's ground truth; false for a robot whose
    /// world nothing here knows (a real arm over ROS 2): `unmet` then says so.
    pub ground_truth: bool,
    /// [`EpisodeReport::goal_met`] when the request is one of the scenario's variants (the goal
    /// is the goal of those requests); `None` for a request of the user's own.
    pub completed: Option<bool>,
    /// Goal conjuncts that do not hold at the end.
    pub unmet: Vec<String>,
    /// Whether the agent was given the initial scene graph or the models wrote it. A reference
    /// plan is always given the scenario's graph: it names the scenario's nodes.
    pub initial_graph: InitialGraph,
    /// How the models' initial graph scored against ground truth, when they wrote one.
    pub graph_generation: Option<GenerationReport>,
    /// Whether the final scene graph agrees with ground truth (containment exactly,
    /// claimed coordinates as [`crate::score::SGH_TOLERANCE_M`] says).
    pub scene_graph_correct: bool,
    /// Whether the final scene graph was checked against the simulated world at all (not for
    /// a simulator served in another process, which reports its goal only, nor for a real arm).
    pub scene_graph_checked: bool,
    /// Where the final scene graph disagrees with ground truth, one line each.
    pub scene_graph_errors: Vec<String>,
    /// Every tool call.
    pub tool_calls: Vec<ToolCallRecord>,
    /// The bodies (and `table`) the arm, the gripper or the held body touched during executed
    /// motions, one entry per body per motion, as the simulator counted them.
    pub collisions: Vec<String>,
    /// The goal the request was read as, in plain words with the answers it rests on (the
    /// symbolic route from a request only).
    pub goal: Option<String>,
    /// How the run ended (`finished`, `declined`, `budget_spent`, `model_failed`, `stuck`,
    /// `graph_generation_failed`; `plan_failed` / `plan_done` for a reference plan or the
    /// symbolic planner's plans, which also end `no_plan` when the planner finds none and
    /// `goal_already_met` when nothing needed to move; `interrupted` after Ctrl-C or SIGTERM,
    /// which a later run can continue).
    pub ending: String,
    /// The model's last words, or the failed step's message.
    pub final_message: String,
    /// Wall-clock seconds.
    pub wall_s: f64,
    /// Trajectories the simulated arm executed in this run (vantage moves and each segment of
    /// a pick or place; a resumed run's redone motions not counted): 0 means it never moved.
    pub robot_trajectories: u64,
    /// What this run took over from the interrupted run it continues, when it is one.
    pub resumed: Option<ResumeReport>,
    /// The plans the planner made: the first plan and the re-plans.
    #[serde(skip)]
    pub plans: Vec<Plan>,
    /// The initial scene graph the agent started from (given or generated).
    #[serde(skip)]
    pub start_graph: SceneGraph,
    /// The final scene graph.
    #[serde(skip)]
    pub final_graph: SceneGraph,
}

/// The models' initial scene graph: how it came about and how it scored.
#[derive(Debug, Clone, Serialize)]
pub struct GenerationReport {
    /// Whether a valid graph was written; `false` ends the episode before any plan.
    pub ok: bool,
    /// The error when it was not.
    pub error: Option<String>,
    /// Node names of what the camera saw.
    pub seen: Vec<String>,
    /// The scene-graph model's answers (1 when the first was valid).
    pub attempts: usize,
    /// The graph against the world (`None` when no graph was written).
    pub score: Option<GraphScore>,
}

/// What a resumed episode took over from the run it continues.
#[derive(Debug, Clone, Serialize)]
pub struct ResumeReport {
    /// Journal entries replayed onto the initial scene graph.
    pub journal_entries: usize,
    /// Completed picks and places the arm did again on the fresh simulated world.
    pub motions_redone: Vec<String>,
    /// The journal's last line, when the interruption had cut it off (dropped: that edit never
    /// took effect).
    pub torn_journal_line: Option<usize>,
}

/// Why an episode could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EpisodeError {
    /// The scenario could not be laid out.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The scene graph or its journal could not be written.
    #[error(transparent)]
    SceneGraph(#[from] SceneGraphError),
    /// [`Execution::Model`] was asked for with no interaction model.
    #[error("the model executor needs an interaction model: give one, or let code run the plan")]
    NoInteractionModel,
    /// An interrupted run could not be continued.
    #[error("cannot resume the run in {dir}: {detail}")]
    Resume {
        /// The out folder.
        dir: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// The robot could not be reached over ROS 2.
    #[error("the robot over ROS 2: {0}")]
    Robot(#[from] graspgraph_ros2::Ros2Error),
    /// The scenario's reference plan or tool list names an unknown tool.
    #[error("scenario '{scenario}': {detail}")]
    BadScenario {
        /// Scenario id.
        scenario: String,
        /// What is wrong.
        detail: String,
    },
}

/// The tools a trial offers: the scenario's, and always the planner, the interaction layer's way
/// to the cognitive layer (the planner's own prompt leaves it out).
pub fn offered_tools(trial: &Trial) -> ToolSet {
    trial.tools.clone().with(ToolName::PlanUsingAdvancedLlm)
}

/// The trial's reference plan as a [`Plan`].
pub fn reference_plan(trial: &Trial) -> Plan {
    Plan::from_tool_calls(&trial.reference_plan)
}

/// Checks every configuration's reference plan with the cognitive layer's verifier, from the
/// scenario's initial graph with its tools: each step obeys the rules and the goal is reached
/// symbolically.
///
/// # Errors
/// The first plan that does not, naming the configuration, the step and the rule.
pub fn check_reference_plans(scenario: &Scenario) -> Result<(), String> {
    for k in 0..scenario.configurations.len() {
        let trial = scenario.nominal(k).map_err(|e| e.to_string())?;
        let plan = reference_plan(&trial);
        if plan.steps.is_empty() {
            continue;
        }
        let field = if scenario.configurations.len() > 1 {
            format!("configurations[{k}].reference_plan")
        } else {
            "reference_plan".to_string()
        };
        let state = SymbolicState::new(trial.scene_graph.clone());
        let report = verify(&plan, &state, &offered_tools(&trial), Some(&trial.goal));
        if let Some((step, violation)) = report.violations.first() {
            return Err(format!(
                "scenario '{}': {field}[{}]: {violation}",
                scenario.id,
                step - 1
            ));
        }
        if !report.planning_feasible() {
            return Err(format!(
                "scenario '{}': {field} does not reach the goal",
                scenario.id
            ));
        }
    }
    Ok(())
}

/// The simulator VLM for a world: every body answers to its name and aliases.
pub fn simulator_vlm(world: &World) -> SimulatorVlm {
    SimulatorVlm::new(world.aliases())
}

/// Runs one episode and scores it.
///
/// # Errors
/// [`EpisodeError`] when the scenario cannot be laid out or the out folder cannot be written;
/// everything that goes wrong during the run is part of the report instead.
pub fn run_episode(spec: EpisodeSpec, driver: Driver) -> Result<EpisodeReport, EpisodeError> {
    let started = Instant::now();
    let trial = spec.scenario.trial(spec.configuration, spec.seed)?;
    let tools = offered_tools(&trial);
    let request = spec.request.clone().unwrap_or_else(|| {
        let n = trial.requests.len().max(1);
        trial
            .requests
            .get(spec.seed as usize % n)
            .cloned()
            .unwrap_or_default()
    });
    let sim = trial
        .robot(spec.seed)
        .with_slip_probability(spec.slip_probability);
    let robot = backend::connect(&spec.robot, sim)?;
    let mut executor = Executor::new(RobotModel::ur10e());
    executor.config.planner.seed = spec.seed;
    let mut cell = RobotCell::new(
        robot,
        executor,
        trial.vantage_points.clone(),
        spec.obstacles.clone(),
    );
    // An interrupted run's journal, its completed motions done again on the fresh world.
    let resumed = match &spec.out_dir {
        Some(dir) if spec.resume && dir.join(INITIAL_GRAPH_FILE).exists() => {
            if matches!(spec.robot, RobotLink::Ros2(_)) {
                return Err(EpisodeError::Resume {
                    dir: dir.clone(),
                    detail: "a run on a robot over ROS 2 cannot be continued: the journal's motions would be done again on the arm itself".into(),
                });
            }
            if matches!(driver.planner, PlanSource::Reference) {
                return Err(EpisodeError::Resume {
                    dir: dir.clone(),
                    detail: "a reference plan runs from its first step; it cannot be continued"
                        .into(),
                });
            }
            Some(reopen(dir, &mut cell, &trial)?)
        }
        _ => None,
    };
    let trajectories_before =
        with_simulator(cell.robot(), SimRobot::trajectories_executed).unwrap_or(0);
    let mut vlm = spec
        .vlm
        .unwrap_or_else(|| Box::new(simulator_vlm(&trial.world)));
    let perception = PerceptionOptions {
        annotations: spec.out_dir.as_ref().map(|d| d.join("images")),
        ..PerceptionOptions::default()
    };
    let Driver {
        planner,
        executor,
        mut interaction,
    } = driver;
    let reference = matches!(planner, PlanSource::Reference);
    let names_given = planner.names_scenario_nodes();
    // The planner, unless it waits for the request's goal on the start graph (`answerer`).
    let (planner, answerer): (Option<Box<dyn TaskPlanner>>, _) = match planner {
        PlanSource::Model(planner) => (Some(planner), None),
        PlanSource::Reference => (Some(Box::new(FixedPlanner(reference_plan(&trial)))), None),
        PlanSource::Goal(GoalSource::Oracle) => {
            (Some(Box::new(GoalPlanner::new(trial.goal.clone()))), None)
        }
        PlanSource::Goal(GoalSource::Given(goal)) => (Some(Box::new(GoalPlanner::new(goal))), None),
        PlanSource::Goal(GoalSource::Request(answerer)) => (None, Some(answerer)),
    };
    let mut confirmer = spec.confirmer;
    let start = match (trial.initial_graph, interaction.as_mut(), &resumed) {
        // Resumed: the interrupted run's initial graph, whoever wrote it.
        (_, _, Some((journal, _))) => Start {
            graph: journal.initial().clone(),
            initial_graph: trial.initial_graph,
            generation: None,
            stop: None,
        },
        _ if spec.stop.is_raised() => Start {
            stop: Some(interrupted()),
            ..Start::given(&trial)
        },
        (InitialGraph::Generated, Some(model), None) if !names_given => generate_start(
            &trial,
            &mut cell,
            vlm.as_mut(),
            model.as_mut(),
            confirmer.as_mut(),
            &perception,
        )?,
        _ => Start::given(&trial),
    };
    let Start {
        graph: start_graph,
        initial_graph,
        generation: graph_generation,
        mut stop,
    } = start;
    let mut goal_words = None;
    let planner: Box<dyn TaskPlanner> = match (planner, answerer) {
        (Some(planner), _) => planner,
        (None, Some(mut answerer)) if stop.is_none() => {
            let mut seeing = SeeingAnswerer::new(
                answerer.as_mut(),
                &mut cell,
                vlm.as_mut(),
                confirmer.as_mut(),
            );
            let translated: Result<Box<dyn TaskPlanner>, _> =
                goal::translate(&request, &start_graph, &mut seeing).map(|translation| {
                    goal_words = Some(translation.plain.clone());
                    Box::new(GoalPlanner::new(translation.goal).described(translation.plain))
                        as Box<dyn TaskPlanner>
                });
            match translated {
                Ok(planner) => planner,
                Err(e) => {
                    stop = Some((
                        "goal_failed",
                        format!("no goal could be read from the request: {e}. Nothing was moved"),
                    ));
                    Box::new(FixedPlanner(Plan::default()))
                }
            }
        }
        // Stopped before planning: the planner is never asked.
        (None, _) => Box::new(FixedPlanner(Plan::default())),
    };
    if stop.is_none() && spec.stop.is_raised() {
        stop = Some(interrupted());
    }
    let (graph, resumed) = match (resumed, &spec.out_dir) {
        (Some((journal, report)), _) => (journal, Some(report)),
        (None, Some(dir)) => {
            std::fs::create_dir_all(dir).map_err(|source| SceneGraphError::Io {
                path: dir.clone(),
                source,
            })?;
            let path = dir.join(INITIAL_GRAPH_FILE);
            (JournaledGraph::create(path, start_graph.clone())?, None)
        }
        (None, None) => (JournaledGraph::in_memory(start_graph.clone()), None),
    };
    let mut toolbox = Toolbox::new(ToolboxParts {
        graph,
        cell,
        vlm,
        localiser: match spec.perception {
            PerceptionMode::Vlm => Box::new(PerceptionScan),
            PerceptionMode::Oracle => Box::new(GroundTruthScan),
        },
        planner,
        confirmer,
        tools: tools.clone(),
        perception,
        budgets: spec.budgets,
    })
    .with_stop(spec.stop.clone());
    // A resumed run looks again before it plans: the world may not be where the journal last
    // saw it.
    if stop.is_none() && resumed.is_some() {
        stop = look_again(&mut toolbox, spec.progress.as_ref());
    }
    // The planner of the paper's route is told that part of the task may be done.
    let session_request = if resumed.is_some() {
        format!("{request}\n({RESUMED_NOTE})")
    } else {
        request.clone()
    };
    let mut user = spec.user;
    let (mut ending, final_message) = match (stop, executor) {
        (Some((ending, why)), _) => (ending.to_string(), why),
        (None, Execution::Code) if reference => {
            let plan = reference_plan(&trial);
            let run: PlanRun = run_plan(&mut toolbox, &plan, spec.progress.as_ref());
            match run.failure {
                Some((_, text)) if run.interrupted => ("interrupted".to_string(), text),
                Some((step, text)) => ("plan_failed".to_string(), format!("step {step}: {text}")),
                None => (
                    "plan_done".to_string(),
                    "the reference plan ran to its end".to_string(),
                ),
            }
        }
        (None, Execution::Code) => {
            let (ending, message) =
                run_by_code(&mut toolbox, &session_request, spec.progress.as_ref());
            (ending.to_string(), message)
        }
        (None, Execution::Model) => {
            // Nothing has moved yet: without a model there was no generation either.
            let Some(model) = interaction.as_mut() else {
                return Err(EpisodeError::NoInteractionModel);
            };
            let note = perception_note(&tools);
            let outcome = run_session(
                model.as_mut(),
                &mut toolbox,
                user.as_mut(),
                &session_request,
                note,
                spec.progress.as_ref(),
            );
            (ending_name(&outcome.ending), outcome.final_message)
        }
    };
    let plans = toolbox.plans().to_vec();
    // Whatever stopped the run once it was interrupted, a later run can continue it.
    if toolbox.interrupted() && !COMPLETE_ENDINGS.contains(&ending.as_str()) {
        ending = "interrupted".to_string();
    }
    let robot_trajectories =
        with_simulator(toolbox.cell().robot(), SimRobot::trajectories_executed)
            .unwrap_or(0)
            .saturating_sub(trajectories_before);
    let final_graph = toolbox.graph().clone();
    if let Some(dir) = &spec.out_dir {
        final_graph.save(dir.join("scene_graph.json"))?;
    }
    let truth = backend::ground_truth(toolbox.cell().robot());
    let scene_graph_checked = matches!(truth, Truth::World(_));
    let (unmet, mut scene_graph_errors, collisions) = match &truth {
        Truth::World(world) => (
            graspgraph_sim::goal::unmet(world, &trial.goal)
                .map(|u| u.iter().map(|p| format!("{p:?}")).collect())
                .unwrap_or_else(|e| vec![e.to_string()]),
            scene_graph_errors(&final_graph, world),
            world.collisions().into_iter().map(str::to_string).collect(),
        ),
        Truth::Served(report) => (
            report.unmet.clone(),
            vec!["not checked: the served simulator reports its goal, not its world".to_string()],
            report.collisions.clone(),
        ),
        Truth::Unknown(why) => (
            vec![format!("the goal was not judged: {why}")],
            vec![format!("not checked: {why}")],
            Vec::new(),
        ),
    };
    if let Some(GenerationReport {
        ok: false, error, ..
    }) = &graph_generation
    {
        scene_graph_errors.insert(
            0,
            format!(
                "the models wrote no initial scene graph: {}",
                error.as_deref().unwrap_or("")
            ),
        );
    }
    let completed = trial
        .requests
        .contains(&request)
        .then_some(unmet.is_empty());
    Ok(EpisodeReport {
        scenario: trial.scenario.clone(),
        configuration: trial.configuration.clone(),
        seed: spec.seed,
        request,
        goal: goal_words,
        goal_met: unmet.is_empty(),
        ground_truth: !matches!(truth, Truth::Unknown(_)),
        completed,
        unmet,
        initial_graph,
        graph_generation,
        scene_graph_correct: scene_graph_checked && scene_graph_errors.is_empty(),
        scene_graph_checked,
        scene_graph_errors,
        tool_calls: toolbox.records().to_vec(),
        collisions,
        ending,
        final_message,
        wall_s: started.elapsed().as_secs_f64(),
        robot_trajectories,
        resumed,
        plans,
        start_graph,
        final_graph,
    })
}

/// The initial scene graph's file in an out folder; its journal lies beside it.
pub const INITIAL_GRAPH_FILE: &str = "initial_scene_graph.json";

/// Endings of a run that did what it could: an interruption after them changes nothing.
const COMPLETE_ENDINGS: [&str; 3] = ["plan_done", "goal_already_met", "finished"];

/// What a resumed run's planner is told besides the request.
const RESUMED_NOTE: &str = "This task was interrupted and is being continued: the scene graph shows what is done already; plan and do only what remains.";

/// The ending and message of a run stopped by its stop request.
fn interrupted() -> (&'static str, String) {
    (
        "interrupted",
        graspgraph_interaction::INTERRUPTED.to_string(),
    )
}

/// Opens the interrupted run's journal in `dir` and brings the fresh simulated world of `cell` to
/// the state it records: its completed motions done again in order, then the graph's containment
/// checked against the world.
fn reopen(
    dir: &std::path::Path,
    cell: &mut RobotCell,
    trial: &Trial,
) -> Result<(JournaledGraph, ResumeReport), EpisodeError> {
    let fail = |detail: String| EpisodeError::Resume {
        dir: dir.to_owned(),
        detail,
    };
    let journal = JournaledGraph::open(dir.join(INITIAL_GRAPH_FILE))?;
    let motions = CompletedMotion::in_journal(journal.entries());
    // The bodies where the journal leaves them, except that one it moves starts where its first
    // pick went for it.
    let graph = journal.graph();
    let mut known = known_bodies(graph, &SymbolicState::live(graph.clone()));
    for body in &mut known {
        if let Some(point_m) = motions.iter().find_map(|m| match m {
            CompletedMotion::PickObject { object, point_m } if *object == body.name => {
                Some(point_m)
            }
            _ => None,
        }) {
            body.centroid_m = *point_m;
        }
    }
    cell.know(known);
    for (index, motion) in motions.iter().enumerate() {
        cell.redo(motion).map_err(|e| {
            fail(format!(
                "the simulator could not do the journal's motion {} of {} ({motion}) again: {e}",
                index + 1,
                motions.len()
            ))
        })?;
    }
    let world = cell_world(cell, trial)?;
    let disagreements = crate::score::containment_errors(journal.graph(), &world);
    if !disagreements.is_empty() {
        return Err(fail(format!(
            "the simulated world, rebuilt from the journal's {} motion(s), disagrees with its scene graph: {}",
            motions.len(),
            disagreements.join("; ")
        )));
    }
    let report = ResumeReport {
        journal_entries: journal.entries().len(),
        motions_redone: motions.iter().map(ToString::to_string).collect(),
        torn_journal_line: journal.torn_tail().map(|t| t.line),
    };
    Ok((journal, report))
}

/// A resumed run's first acts, each proposed as a plan of its own (confirmed like any motion):
/// an object the gripper holds is put back where it was picked (the interrupted run's intent
/// for it is not known, and the camera is blocked while it is held); then every object of the
/// graph is scanned again, where the scenario offers a scan. Returns why the run stops, if it
/// does.
fn look_again(toolbox: &mut Toolbox, progress: &dyn Progress) -> Option<(&'static str, String)> {
    if let Some(held) = toolbox.cell().robot().held_object()
        && let Some(stop) = put_back(toolbox, &held, progress)
    {
        return Some(stop);
    }
    let scan = ToolName::ScanAndUpdateCoordinatesInSceneGraph;
    if !toolbox.tools().contains(scan) || toolbox.cell().robot().held_object().is_some() {
        return None;
    }
    let names: Vec<String> = toolbox
        .graph()
        .object_names()
        .filter(|name| !toolbox.rules().is_location(name))
        .map(str::to_owned)
        .collect();
    if names.is_empty() {
        return None;
    }
    let plan = Plan::new(vec![Step::new(scan, json!({ "targets_to_scan": names }))]);
    let run = run_plan(toolbox, &plan, progress);
    match run.failure {
        _ if run.interrupted => Some(interrupted()),
        Some((_, text)) if toolbox.declined() => Some(("declined", text)),
        // A scan that found nothing still lets the planner try (it scans again where needed).
        _ => None,
    }
}

/// Puts the held object `held` down where the journal says it was picked: a location node there
/// (`where_<held>_was`), then a place on it. Returns why the run stops, if it does; a put-back
/// that cannot be made leaves the object held for the planner.
fn put_back(
    toolbox: &mut Toolbox,
    held: &str,
    progress: &dyn Progress,
) -> Option<(&'static str, String)> {
    let picked_at = CompletedMotion::in_journal(toolbox.journaled_graph().entries())
        .into_iter()
        .rev()
        .find_map(|motion| match motion {
            CompletedMotion::PickObject { object, point_m } if object == held => Some(point_m),
            _ => None,
        })?;
    let graph = toolbox.graph();
    let stem = format!("where_{held}_was");
    let node = (1..)
        .map(|n| {
            if n == 1 {
                stem.clone()
            } else {
                format!("{stem}_{n}")
            }
        })
        .find(|name| !graph.contains_node(name))?;
    let plan = Plan::new(vec![
        Step::new(
            ToolName::AddObjectToScenegraph,
            json!({
                "object_name": node,
                "affordance": ["location"],
                "position_in_cartesian_space": "Position is explicitly defined",
                "things_to_know": format!("Where the {held} was picked before the run was interrupted."),
                "coordinates": picked_at,
                "contains": [],
            }),
        ),
        Step::new(
            ToolName::PlaceObject,
            json!({ "place_position_name": node }),
        ),
    ]);
    let run = run_plan(toolbox, &plan, progress);
    match run.failure {
        _ if run.interrupted => Some(interrupted()),
        Some((_, text)) if toolbox.declined() => Some(("declined", text)),
        _ => None,
    }
}

/// The graph an episode starts from, and why it ends before planning when it does.
struct Start {
    graph: SceneGraph,
    initial_graph: InitialGraph,
    generation: Option<GenerationReport>,
    /// `(ending, message)`.
    stop: Option<(&'static str, String)>,
}

impl Start {
    /// The scenario's own graph.
    fn given(trial: &Trial) -> Self {
        Self {
            graph: trial.scene_graph.clone(),
            initial_graph: InitialGraph::Given,
            generation: None,
            stop: None,
        }
    }
}

/// The initial graph written by `model` from the camera (the paper's GPT-4.1 with Qwen2.5-VL),
/// after the user confirms the look, and scored against the world. A decline or a failed
/// generation stops the episode (the scenario's graph stands in, unused).
fn generate_start(
    trial: &Trial,
    cell: &mut RobotCell,
    vlm: &mut (dyn Vlm + Send),
    model: &mut dyn ChatModel,
    confirmer: &mut dyn Confirmer,
    perception: &PerceptionOptions,
) -> Result<Start, EpisodeError> {
    let stopped = |stop: (&'static str, String), generation| Start {
        graph: trial.scene_graph.clone(),
        initial_graph: InitialGraph::Generated,
        generation,
        stop: Some(stop),
    };
    if !confirmer.confirm(GENERATION_NOTICE) {
        let why = "the user declined the look around the table".to_string();
        return Ok(stopped(("declined", why), None));
    }
    let options = GenerateOptions {
        perception: perception.clone(),
        ..GenerateOptions::default()
    };
    Ok(match generate_scene_graph(cell, vlm, model, &options) {
        Ok(generated) => {
            cell.observe(&generated.scan);
            let score = simulated_world(cell.robot())
                .map(|world| score_generated(&generated.graph, &world, &trial.scene_graph));
            Start {
                generation: Some(GenerationReport {
                    ok: true,
                    error: None,
                    seen: generated.seen,
                    attempts: generated.attempts,
                    score,
                }),
                graph: generated.graph,
                initial_graph: InitialGraph::Generated,
                stop: None,
            }
        }
        Err(e) => {
            let report = GenerationReport {
                ok: false,
                error: Some(e.to_string()),
                seen: Vec::new(),
                attempts: 0,
                score: None,
            };
            stopped(("graph_generation_failed", e.to_string()), Some(report))
        }
    })
}

/// What the user is asked to confirm before the models write the initial scene graph (shown as
/// a plan: the arm moves, so it needs a yes like any plan).
const GENERATION_NOTICE: &str = "1. Move the camera over the table and look (the arm moves; nothing is picked).\n2. Have the models write the initial scene graph from what the camera sees and localise every object in it.\nThen the request is planned and shown for confirmation.";

/// The simulated world behind a trial's robot cell.
fn cell_world(cell: &RobotCell, trial: &Trial) -> Result<World, EpisodeError> {
    simulated_world(cell.robot()).ok_or_else(|| EpisodeError::BadScenario {
        scenario: trial.scenario.clone(),
        detail: "the robot backend is not the simulator".into(),
    })
}

/// The ending as the session's report spells it (its serde name, `budget_spent`).
fn ending_name(ending: &Ending) -> String {
    serde_json::to_value(ending)
        .ok()
        .and_then(|name| name.as_str().map(str::to_owned))
        .unwrap_or_default()
}

/// The line that ends the interaction model's system prompt, from the scenario's tools.
fn perception_note(tools: &ToolSet) -> &'static str {
    if tools.contains(ToolName::GetCurrentPositionOfVisibleApriltags) {
        "In this task the camera localises objects by their AprilTags; there is no VLM."
    } else {
        "The camera's images are read by a VLM: it answers presence, boxes, points and simple questions."
    }
}

/// Runs the planner's plans by code through the toolbox (see [`Execution::Code`]); returns the
/// ending and the message for the report.
fn run_by_code(
    toolbox: &mut Toolbox,
    request: &str,
    progress: &dyn Progress,
) -> (&'static str, String) {
    let arguments = json!({ "request_from_user": request }).to_string();
    let mut failures: Vec<String> = Vec::new();
    let retried = |failures: &[String]| {
        if failures.is_empty() {
            String::new()
        } else {
            format!(
                " after {} re-plan(s) (failed: {})",
                failures.len(),
                failures.join("; ")
            )
        }
    };
    loop {
        if toolbox.interrupted() {
            return interrupted();
        }
        toolbox.begin_turn();
        let planned = toolbox.call(ToolName::PlanUsingAdvancedLlm.as_str(), &arguments);
        let plan = match toolbox.plans().last() {
            Some(plan) if planned.ok => plan.clone(),
            _ if failures.is_empty() => return ("no_plan", planned.text),
            _ => {
                return (
                    "plan_failed",
                    format!("{}{}", planned.text, retried(&failures)),
                );
            }
        };
        if plan.steps.is_empty() {
            return if failures.is_empty() {
                ("goal_already_met", planned.text)
            } else {
                ("plan_done", format!("the goal holds{}", retried(&failures)))
            };
        }
        let run = run_plan(toolbox, &plan, progress);
        let Some((step, text)) = run.failure else {
            return (
                "plan_done",
                format!(
                    "the plan ran to its end ({} steps){}",
                    run.steps_total,
                    retried(&failures)
                ),
            );
        };
        let tool = plan.steps.get(step - 1).map(|s| s.tool);
        if run.interrupted {
            return ("interrupted", format!("step {step}: {text}"));
        }
        if toolbox.declined() {
            return ("declined", format!("step {step}: {text}"));
        }
        // The re-plan starts from the run's rules state: what the failed step left out of date
        // (a slipped grasp's object) is scanned again in the new plan.
        failures.push(format!(
            "step {step} ({}): {text}",
            tool.map_or("?", ToolName::as_str)
        ));
    }
}

/// A planner that always returns the same plan (the reference plan).
struct FixedPlanner(Plan);

impl TaskPlanner for FixedPlanner {
    fn plan(
        &mut self,
        _request: &str,
        _state: &SymbolicState,
        _tools: &ToolSet,
    ) -> Result<graspgraph_interaction::PlannedTask, String> {
        Ok(graspgraph_interaction::PlannedTask {
            plan: self.0.clone(),
            text: self.0.to_lines(),
        })
    }
}
