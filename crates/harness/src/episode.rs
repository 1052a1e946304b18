//! One episode: a scenario trial on the simulator, run by the interaction layer (a model, the
//! scenario's reference plan, or the symbolic planner's plans for a goal), then scored on the
//! simulator's ground truth.
//!
//! `graspgraph run` runs one episode; `graspgraph bench paper` runs many.

use crate::score::{GraphScore, scene_graph_errors, score_generated};
use graspgraph_cognitive::goal::{self, QuestionAnswerer};
use graspgraph_cognitive::{Plan, SymbolicState, ToolName, ToolSet, verify};
use graspgraph_execution::{Executor, RobotModel};
use graspgraph_interaction::{
    AlwaysConfirm, Budgets, Confirmer, Ending, GenerateOptions, GoAheadUser, GoalPlanner,
    Localiser, NoProgress, Obstacles, PerceptionScan, PlanRun, Progress, RobotCell, TaskPlanner,
    ToolCallRecord, Toolbox, ToolboxParts, User, generate_scene_graph, run_plan, run_session,
};
use graspgraph_perception::PerceptionError;
use graspgraph_perception::Vlm;
use graspgraph_perception::scan::{LocatedObject, PerceptionOptions, ScanReport};
use graspgraph_perception::simulator_vlm::SimulatorVlm;
use graspgraph_providers::ChatModel;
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

/// Who drives the episode.
pub enum Driver {
    /// A tool-calling model (the interaction layer) with a planner behind
    /// `plan_using_advanced_llm`.
    Model {
        /// The interaction model.
        interaction: Box<dyn ChatModel>,
        /// The cognitive layer.
        planner: Box<dyn TaskPlanner>,
    },
    /// The scenario's reference plan, run through the same toolbox and rules.
    ReferencePlan,
    /// The symbolic planner's plan for a goal, run by code through the same toolbox and rules
    /// (no model chooses calls); after a failed step the objects involved are scanned again
    /// (when the scan tool is offered and the gripper is empty) and the goal is planned again
    /// from the toolbox's scene graph and held object, within the budget of plans.
    Symbolic {
        /// Where the goal comes from.
        goal: GoalSource,
    },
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
    /// `answerer`. Where the scenario has the models write the initial graph, `writer` writes it
    /// (without one, the scenario's graph is given).
    Request {
        /// Answers the translation's questions.
        answerer: Box<dyn QuestionAnswerer>,
        /// Writes the initial scene graph from the camera, where the scenario asks for that.
        writer: Option<Box<dyn ChatModel>>,
    },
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
        _options: &PerceptionOptions,
    ) -> Result<ScanReport, PerceptionError> {
        if let Some(held) = cell.robot().held_object() {
            return Err(PerceptionError::CameraBlocked { held });
        }
        if names.is_empty() {
            return Err(PerceptionError::NoTargets);
        }
        let world = sim_world(cell);
        let mut report = ScanReport::default();
        for name in names {
            let seen = world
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
    /// Where the motion planner's obstacles come from: what the camera saw (the default), the
    /// simulator's ground truth, or its fixed bodies only (as the paper's planner).
    pub obstacles: Obstacles,
    /// What the scan tool localises with.
    pub perception: PerceptionMode,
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
}

impl EpisodeSpec {
    /// A spec with defaults: first configuration, simulator VLM, perceived obstacles, `--yes`.
    pub fn new(scenario: Scenario, seed: u64) -> Self {
        Self {
            scenario,
            configuration: 0,
            seed,
            request: None,
            obstacles: Obstacles::default(),
            perception: PerceptionMode::Vlm,
            vlm: None,
            confirmer: Box::new(AlwaysConfirm),
            user: Box::new(GoAheadUser::default()),
            out_dir: None,
            budgets: Budgets::default(),
            progress: Arc::new(NoProgress),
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
    /// Whether the scenario's goal holds on the simulator's ground truth at the end.
    pub goal_met: bool,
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
    /// `goal_already_met` when nothing needed to move).
    pub ending: String,
    /// The model's last words, or the failed step's message.
    pub final_message: String,
    /// Wall-clock seconds.
    pub wall_s: f64,
    /// The plans the planner made (the reference plan for [`Driver::ReferencePlan`], the first
    /// plan and the re-plans for [`Driver::Symbolic`]).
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

/// A driver taken apart: the planner (unless it waits for the request's goal), the model that
/// talks or writes the initial graph, and who answers the goal translation's questions.
type DriverParts = (
    Option<Box<dyn TaskPlanner>>,
    Option<Box<dyn ChatModel>>,
    Option<Box<dyn QuestionAnswerer>>,
);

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
    let robot = trial.robot(spec.seed);
    let mut executor = Executor::new(RobotModel::ur10e());
    executor.config.planner.seed = spec.seed;
    let mut cell = RobotCell::new(
        Box::new(robot),
        executor,
        trial.vantage_points.clone(),
        spec.obstacles.clone(),
    );
    let mut vlm = spec
        .vlm
        .unwrap_or_else(|| Box::new(simulator_vlm(&trial.world)));
    let perception = PerceptionOptions {
        annotations: spec.out_dir.as_ref().map(|d| d.join("images")),
        ..PerceptionOptions::default()
    };
    let by_goal = matches!(driver, Driver::Symbolic { .. });
    // The planner, unless it waits for the request's goal on the start graph (`answerer`).
    let (planner, mut interaction, answerer): DriverParts = match driver {
        Driver::Model {
            interaction,
            planner,
        } => (Some(planner), Some(interaction), None),
        Driver::ReferencePlan => (
            Some(Box::new(FixedPlanner(reference_plan(&trial)))),
            None,
            None,
        ),
        Driver::Symbolic { goal } => match goal {
            GoalSource::Oracle => (
                Some(Box::new(GoalPlanner::new(trial.goal.clone()))),
                None,
                None,
            ),
            GoalSource::Given(goal) => (Some(Box::new(GoalPlanner::new(goal))), None, None),
            GoalSource::Request { answerer, writer } => (None, writer, Some(answerer)),
        },
    };
    let mut confirmer = spec.confirmer;
    // A reference plan and the scenario's goal name the scenario's nodes: they are always given
    // the scenario's graph.
    let start = match (trial.initial_graph, interaction.as_mut()) {
        (InitialGraph::Generated, Some(model)) => generate_start(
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
            let translated: Result<Box<dyn TaskPlanner>, _> =
                goal::translate(&request, &start_graph, answerer.as_mut()).map(|translation| {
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
    let graph = match &spec.out_dir {
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(|source| SceneGraphError::Io {
                path: dir.clone(),
                source,
            })?;
            JournaledGraph::create(dir.join("initial_scene_graph.json"), start_graph.clone())?
        }
        None => JournaledGraph::in_memory(start_graph.clone()),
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
    });
    let mut user = spec.user;
    let (ending, final_message, plans) = match (stop, interaction) {
        (Some((ending, why)), _) => (ending.to_string(), why, Vec::new()),
        (None, _) if by_goal => {
            let (ending, message) = run_goal_plans(&mut toolbox, &request, spec.progress.as_ref());
            (ending.to_string(), message, toolbox.plans().to_vec())
        }
        (None, Some(mut model)) => {
            let note = perception_note(&tools);
            let outcome = run_session(
                model.as_mut(),
                &mut toolbox,
                user.as_mut(),
                &request,
                note,
                spec.progress.as_ref(),
            );
            (
                ending_name(&outcome.ending),
                outcome.final_message,
                toolbox.plans().to_vec(),
            )
        }
        (None, None) => {
            let plan = reference_plan(&trial);
            let run: PlanRun = run_plan(&mut toolbox, &plan, spec.progress.as_ref());
            match run.failure {
                Some((step, text)) => (
                    "plan_failed".to_string(),
                    format!("step {step}: {text}"),
                    vec![plan],
                ),
                None => (
                    "plan_done".to_string(),
                    "the reference plan ran to its end".to_string(),
                    vec![plan],
                ),
            }
        }
    };
    let world = cell_world(toolbox.cell(), &trial)?.clone();
    let unmet: Vec<String> = graspgraph_sim::goal::unmet(&world, &trial.goal)
        .map(|u| u.iter().map(|p| format!("{p:?}")).collect())
        .unwrap_or_else(|e| vec![e.to_string()]);
    let final_graph = toolbox.graph().clone();
    if let Some(dir) = &spec.out_dir {
        final_graph.save(dir.join("scene_graph.json"))?;
    }
    let mut scene_graph_errors = scene_graph_errors(&final_graph, &world);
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
        completed,
        unmet,
        initial_graph,
        graph_generation,
        scene_graph_correct: scene_graph_errors.is_empty(),
        scene_graph_errors,
        tool_calls: toolbox.records().to_vec(),
        collisions: world.collisions().into_iter().map(str::to_string).collect(),
        ending,
        final_message,
        wall_s: started.elapsed().as_secs_f64(),
        plans,
        start_graph,
        final_graph,
    })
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
            let score = score_generated(
                &generated.graph,
                cell_world(cell, trial)?,
                &trial.scene_graph,
            );
            Start {
                generation: Some(GenerationReport {
                    ok: true,
                    error: None,
                    seen: generated.seen,
                    attempts: generated.attempts,
                    score: Some(score),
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

/// The simulated world behind a robot cell, if its robot is the simulator.
fn sim_world(cell: &RobotCell) -> Option<&World> {
    cell.robot()
        .as_any()
        .downcast_ref::<SimRobot>()
        .map(SimRobot::world)
}

/// The simulated world behind a trial's robot cell.
fn cell_world<'c>(cell: &'c RobotCell, trial: &Trial) -> Result<&'c World, EpisodeError> {
    sim_world(cell).ok_or_else(|| EpisodeError::BadScenario {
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

/// Runs the symbolic planner's plans through the toolbox (see [`Driver::Symbolic`]); returns
/// the ending and the message for the report.
fn run_goal_plans(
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
        if toolbox.declined() {
            return ("declined", format!("step {step}: {text}"));
        }
        failures.push(format!(
            "step {step} ({}): {text}",
            tool.map_or("?", ToolName::as_str)
        ));
        reobserve(toolbox, &plan, step);
    }
}

/// After step `failed` (1-based) of `plan` failed, scans the objects it named again, and for a
/// place the object being placed (when the scan tool is offered and the gripper is empty), so
/// that the re-plan starts from where they are now.
fn reobserve(toolbox: &mut Toolbox, plan: &Plan, failed: usize) {
    let scan = ToolName::ScanAndUpdateCoordinatesInSceneGraph;
    if !toolbox.tools().contains(scan) || toolbox.cell().robot().held_object().is_some() {
        return;
    }
    let Some(step) = failed.checked_sub(1).and_then(|i| plan.steps.get(i)) else {
        return;
    };
    let mut involved = vec![step];
    if step.tool == ToolName::PlaceObject
        && let Some(pick) = plan.steps[..failed - 1]
            .iter()
            .rev()
            .find(|s| s.tool == ToolName::PickObject)
    {
        involved.push(pick);
    }
    // The toolbox's live rules state knows the points the run added.
    let state = toolbox.rules();
    let mut names: Vec<String> = Vec::new();
    let node_arguments = ["object_name", "place_position_name", "targets_to_scan"];
    for value in involved
        .iter()
        .flat_map(|s| node_arguments.iter().filter_map(|a| s.arguments.get(*a)))
    {
        let mentioned = graspgraph_scene_graph::coerce::string_list(value).unwrap_or_default();
        for name in mentioned {
            let object = toolbox.graph().object_names().any(|n| n == name);
            if object && !state.is_location(&name) && !names.contains(&name) {
                names.push(name);
            }
        }
    }
    if names.is_empty() {
        return;
    }
    toolbox.begin_turn();
    // What the scan found (or not) is in the toolbox's graph and records; the re-plan reads it.
    toolbox.call(
        scan.as_str(),
        &json!({ "targets_to_scan": names }).to_string(),
    );
}

/// A planner that always returns the same plan (the reference plan).
struct FixedPlanner(Plan);

impl TaskPlanner for FixedPlanner {
    fn plan(
        &mut self,
        _request: &str,
        _graph: &SceneGraph,
        _tools: &ToolSet,
        _holding: Option<&str>,
    ) -> Result<graspgraph_interaction::PlannedTask, String> {
        Ok(graspgraph_interaction::PlannedTask {
            plan: self.0.clone(),
            text: self.0.to_lines(),
        })
    }
}
