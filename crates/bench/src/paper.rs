//! The paper's benchmark (Table I): every experiment run over seeded trials and scored
//! automatically with the paper's three metrics.
//!
//! - **Planning Feasibility** (PF): the first plan of the episode, run through the symbolic tool
//!   model from the trial's initial scene graph, breaks no precondition and reaches the goal
//!   ([`graspgraph_cognitive::verify`]).
//! - **Task Completion Rate** (TCR): the goal holds on the simulator's ground truth at the end
//!   (the Hanoi rule of Exp. II-B is part of its goal, judged over the whole episode).
//! - **Scene Graph Handling** (SGH): the final scene graph agrees with ground truth
//!   ([`graspgraph_harness::episode::scene_graph_errors`]).
//!
//! Trial `i` of experiment `e` is seeded from `(seed, e, i)` alone and results are put back in
//! trial order, so a suite gives the same results whatever the number of jobs.
//! [`write_outputs`] writes `results.json`, `results.csv`, `table.md` (laid out like the paper's
//! Table I, the paper's numbers beside ours) and `table.png` (ours against the paper's).

use graspgraph_cognitive::{SymbolicState, verify};
use graspgraph_harness::backend::RobotLink;
use graspgraph_harness::episode::GenerationReport;
use graspgraph_harness::episode::{
    Driver, EpisodeReport, EpisodeSpec, GoalSource, PerceptionMode, offered_tools, run_episode,
};
use graspgraph_harness::score::{GraphScore, NodeMatch};
use graspgraph_interaction::{Budgets, Obstacles};
use graspgraph_perception::Vlm;
use graspgraph_providers::{LayerUsage, UsageTotals};
use graspgraph_sim::scenario::{InitialGraph, Scenario, ScenarioError};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use plotters::prelude::*;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One experiment's row of the paper's Table I (percentages) and its trial count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PaperRow {
    /// Scenario id, e.g. `exp3b`.
    pub id: &'static str,
    /// The paper's label, e.g. `III-B`.
    pub label: &'static str,
    /// Trials the paper ran.
    pub trials: usize,
    /// Planning Feasibility, percent.
    pub pf: f64,
    /// Task Completion Rate, percent.
    pub tcr: f64,
    /// Scene Graph Handling, percent.
    pub sgh: f64,
}

/// The paper's Table I, in the paper's order (left half I-A..I-D, right half II-A..III-C).
pub const PAPER_TABLE: [PaperRow; 10] = [
    row("exp1a", "I-A", 10, 100.0, 100.0),
    row("exp1b1", "I-B1", 5, 100.0, 20.0),
    row("exp1b2", "I-B2", 5, 100.0, 100.0),
    row("exp1c", "I-C", 5, 100.0, 100.0),
    row("exp1d", "I-D", 5, 100.0, 80.0),
    row("exp2a", "II-A", 5, 100.0, 100.0),
    row("exp2b", "II-B", 5, 100.0, 100.0),
    row("exp3a", "III-A", 5, 100.0, 100.0),
    row("exp3b", "III-B", 20, 95.0, 75.0),
    row("exp3c", "III-C", 5, 80.0, 60.0),
];

/// A Table I row; SGH was 100 % in every experiment of the paper.
const fn row(id: &'static str, label: &'static str, trials: usize, pf: f64, tcr: f64) -> PaperRow {
    PaperRow {
        id,
        label,
        trials,
        pf,
        tcr,
        sgh: 100.0,
    }
}

/// The paper's row of an experiment.
pub fn paper_row(id: &str) -> Option<&'static PaperRow> {
    PAPER_TABLE.iter().find(|r| r.id == id)
}

/// How a suite is run.
#[derive(Debug, Clone)]
pub struct SuiteSettings {
    /// Experiment ids, in the order to report them.
    pub experiments: Vec<String>,
    /// Trials per experiment; `None`: the paper's counts.
    pub trials: Option<usize>,
    /// Seed of the whole suite.
    pub seed: u64,
    /// Trials run at once (at least 1).
    pub jobs: usize,
    /// Which robot each trial drives: its simulator in process, or served over ROS 2 in
    /// process and driven through the ROS 2 backend.
    pub robot: RobotLink,
    /// Where the motion planner's obstacles come from.
    pub obstacles: Obstacles,
    /// What the scan tool localises with.
    pub perception: PerceptionMode,
    /// Where every trial's initial graph comes from; `None`: as each scenario says.
    pub initial_graph: Option<InitialGraph>,
    /// Budgets of each trial's run (a slow local model is stopped by `max_wall_s`).
    pub budgets: Budgets,
    /// Show a progress bar per experiment (on stderr).
    pub progress: bool,
}

impl SuiteSettings {
    /// All ten experiments with the paper's trial counts, seed 0, one job, ground-truth obstacles,
    /// no progress bars.
    pub fn paper() -> Self {
        Self {
            experiments: PAPER_TABLE.iter().map(|r| r.id.to_string()).collect(),
            trials: None,
            seed: 0,
            jobs: 1,
            robot: RobotLink::Simulator,
            obstacles: Obstacles::GroundTruth,
            perception: PerceptionMode::Vlm,
            initial_graph: None,
            budgets: Budgets::default(),
            progress: false,
        }
    }

    /// Trials of experiment `id` under these settings.
    pub fn trials_of(&self, id: &str) -> usize {
        self.trials
            .unwrap_or_else(|| paper_row(id).map_or(5, |r| r.trials))
    }
}

/// Which trial a model is wanted for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrialKey {
    /// Experiment id.
    pub experiment: String,
    /// Trial index within the experiment (0-based).
    pub index: usize,
    /// The trial's seed.
    pub seed: u64,
}

/// The models of one trial.
pub struct TrialModels {
    /// Who drives the episode.
    pub driver: Driver,
    /// The VLM; `None`: the simulator's stand-in.
    pub vlm: Option<Box<dyn Vlm + Send>>,
    /// Where the models' usage is totalled, if anywhere.
    pub usage: Option<UsageTotals>,
}

/// Who plans and who runs the plans: the model-free modes (the reference plan, the symbolic
/// planner for each trial's own goal, both run by code), or drivers made per trial with their
/// models.
pub enum Planning<'a> {
    /// The reference plan run by code through the interaction layer's toolbox and rules.
    Oracle,
    /// The symbolic planner's plans for each trial's goal, run by code (see
    /// [`graspgraph_harness::episode::Execution::Code`]).
    Symbolic {
        /// Where each trial's goal comes from.
        goal: GoalMode,
    },
    /// Drivers made for each trial (an error is recorded as that trial's failure), under the
    /// route named.
    Made {
        /// The route's names for the table's header.
        route: RouteName,
        /// Makes one trial's driver and models.
        make: &'a (dyn Fn(&TrialKey) -> Result<TrialModels, String> + Sync),
    },
}

/// A route as Table I's header names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RouteName {
    /// `oracle`, `llm` or `symbolic`.
    pub planner: &'static str,
    /// Where the symbolic planner's goals come from (`oracle`, `request`); `None` for the others.
    pub goal: Option<&'static str>,
    /// `model` or `code`.
    pub executor: &'static str,
}

/// Where the symbolic planner's goals come from in a suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum GoalMode {
    /// Each trial's own goal from its scenario: planning judged apart from translation.
    Oracle,
}

impl Planning<'_> {
    /// The route's names.
    pub fn route(&self) -> RouteName {
        match self {
            Planning::Oracle => RouteName {
                planner: "oracle",
                goal: None,
                executor: "code",
            },
            Planning::Symbolic {
                goal: GoalMode::Oracle,
            } => RouteName {
                planner: "symbolic",
                goal: Some("oracle"),
                executor: "code",
            },
            Planning::Made { route, .. } => *route,
        }
    }
}

/// One trial's scores.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialResult {
    /// Experiment id.
    pub experiment: String,
    /// Trial index (0-based).
    pub index: usize,
    /// Seed of the trial.
    pub seed: u64,
    /// Configuration name.
    pub configuration: String,
    /// The request.
    pub request: String,
    /// Planning Feasibility of the first plan.
    pub pf: bool,
    /// Task completion on ground truth.
    pub tcr: bool,
    /// Scene graph agreement with ground truth.
    pub sgh: bool,
    /// Whether the models' initial scene graph was right (every visible body a node in the right
    /// container with correct coordinates, nothing invented); `None` when the graph was given.
    pub generated_graph: Option<bool>,
    /// How the run ended (see [`EpisodeReport::ending`]; `error` when it could not run).
    pub ending: String,
    /// Why a metric failed, one clause per failed metric; `None` when all three hold.
    pub failure: Option<String>,
    /// Tool calls made.
    pub tool_calls: usize,
    /// Tool calls that failed.
    pub tool_calls_failed: usize,
    /// Bodies the arm, the gripper or the held body touched during executed motions (one per
    /// body per motion, as the simulator counted them).
    pub collisions: usize,
    /// Model usage per layer (empty for the oracle planner).
    pub usage: BTreeMap<String, LayerUsage>,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// One experiment's trials and rates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExperimentResult {
    /// Experiment id.
    pub id: String,
    /// The paper's label (`I-A`), or the id for experiments not in the paper.
    pub label: String,
    /// Trials run.
    pub trials: usize,
    /// Planning Feasibility, fraction 0..1.
    pub pf: f64,
    /// Task Completion Rate, fraction 0..1.
    pub tcr: f64,
    /// Scene Graph Handling, fraction 0..1.
    pub sgh: f64,
    /// Collisions over all its trials (see [`TrialResult::collisions`]).
    pub collisions: usize,
    /// The fraction of the trials with a generated initial graph whose graph was right; `None`
    /// when every trial was given its graph.
    pub generated_graphs: Option<f64>,
    /// The paper's row.
    pub paper: Option<PaperRow>,
    /// Every trial, in order.
    pub results: Vec<TrialResult>,
}

/// A whole suite's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SuiteResults {
    /// `oracle`, `llm` or `symbolic`.
    pub planner: String,
    /// Where the symbolic planner's goals came from (`oracle`, `request`); `None` for the other
    /// planners.
    pub goal: Option<String>,
    /// Who ran the plans: `model` or `code`.
    pub executor: String,
    /// `sim` (in process) or `ros2` (each trial's simulator served over ROS 2).
    pub robot: String,
    /// `perceived`, `ground-truth` or `static`.
    pub obstacles: String,
    /// `vlm` or `oracle`.
    pub perception: String,
    /// `scenario` (each as its scenario says), `given` or `generated`.
    pub initial_graph: String,
    /// Seed of the suite.
    pub seed: u64,
    /// Jobs used.
    pub jobs: usize,
    /// Experiments in the order asked for.
    pub experiments: Vec<ExperimentResult>,
    /// Wall-clock seconds of the whole suite.
    pub wall_s: f64,
}

/// Why a suite could not run or be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PaperError {
    /// An experiment id that is no embedded scenario.
    #[error("unknown experiment '{id}': choose from {known}")]
    UnknownExperiment {
        /// The id asked for.
        id: String,
        /// The ids there are.
        known: String,
    },
    /// The same experiment asked for twice.
    #[error("experiment '{0}' is listed twice; list each once")]
    Duplicate(String),
    /// The thread pool could not be built.
    #[error("cannot start {jobs} worker threads: {detail}")]
    Threads {
        /// Jobs asked for.
        jobs: usize,
        /// The pool's error.
        detail: String,
    },
    /// An output file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The chart could not be drawn.
    #[error("cannot draw {path}: {detail}")]
    Chart {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        detail: String,
    },
}

/// The seed of trial `index` of `experiment`: a mix of the suite seed, the experiment id and the
/// index, so each trial's seed depends on nothing else (not on jobs or on the experiment list).
pub fn trial_seed(seed: u64, experiment: &str, index: usize) -> u64 {
    // FNV-1a over the id: std's hashers are not guaranteed stable across Rust releases.
    let id_hash = experiment.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    splitmix64(splitmix64(seed ^ id_hash) ^ index as u64)
}

/// SplitMix64's finaliser: a bijective 64-bit mix.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The fraction of `flags` that are true; 0 for none.
pub fn rate(flags: impl IntoIterator<Item = bool>) -> f64 {
    let (hits, n) = flags
        .into_iter()
        .fold((0usize, 0usize), |(h, n), f| (h + usize::from(f), n + 1));
    if n == 0 { 0.0 } else { hits as f64 / n as f64 }
}

/// Runs the suite.
///
/// # Errors
/// [`PaperError`] for an unknown or repeated experiment or a thread pool that cannot start;
/// a trial that fails in any way is scored as failed, with its reason.
pub fn run_suite(
    settings: &SuiteSettings,
    planning: &Planning<'_>,
) -> Result<SuiteResults, PaperError> {
    let started = Instant::now();
    let scenarios = resolve_experiments(&settings.experiments)?;
    let bars = if settings.progress {
        MultiProgress::new()
    } else {
        MultiProgress::with_draw_target(ProgressDrawTarget::hidden())
    };
    let style = ProgressStyle::with_template("{prefix:>7} [{bar:30}] {pos}/{len} {elapsed}")
        .map(|s| s.progress_chars("=> "))
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    let work: Vec<(usize, usize, ProgressBar)> = scenarios
        .iter()
        .enumerate()
        .flat_map(|(e, scenario)| {
            let n = settings.trials_of(&scenario.id);
            let bar = bars.add(ProgressBar::new(n as u64));
            bar.set_style(style.clone());
            bar.set_prefix(scenario.id.clone());
            (0..n).map(move |i| (e, i, bar.clone()))
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(settings.jobs.max(1))
        .build()
        .map_err(|e| PaperError::Threads {
            jobs: settings.jobs,
            detail: e.to_string(),
        })?;
    let results: Vec<(usize, TrialResult)> = pool.install(|| {
        work.par_iter()
            .map(|(e, i, bar)| {
                let result = run_trial(&scenarios[*e], *i, settings, planning);
                bar.inc(1);
                (*e, result)
            })
            .collect()
    });
    let experiments = scenarios
        .iter()
        .enumerate()
        .map(|(e, scenario)| {
            let trials: Vec<TrialResult> = results
                .iter()
                .filter(|(x, _)| *x == e)
                .map(|(_, r)| r.clone())
                .collect();
            summarise(&scenario.id, trials)
        })
        .collect();
    Ok(SuiteResults {
        planner: planning.route().planner.to_string(),
        goal: planning.route().goal.map(str::to_string),
        executor: planning.route().executor.to_string(),
        robot: match settings.robot {
            RobotLink::Simulator => "sim".to_string(),
            RobotLink::SimulatorOverRos2(_) | RobotLink::Ros2(_) => "ros2".to_string(),
        },
        obstacles: match settings.obstacles {
            Obstacles::Perceived(_) => "perceived".to_string(),
            Obstacles::GroundTruth => "ground-truth".to_string(),
            Obstacles::Static => "static".to_string(),
        },
        perception: match settings.perception {
            PerceptionMode::Vlm => "vlm".to_string(),
            PerceptionMode::Oracle => "oracle".to_string(),
        },
        initial_graph: match settings.initial_graph {
            None => "scenario".to_string(),
            Some(InitialGraph::Given) => "given".to_string(),
            Some(InitialGraph::Generated) => "generated".to_string(),
        },
        seed: settings.seed,
        jobs: settings.jobs.max(1),
        experiments,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// An experiment's rates from its trials, with the paper's row.
pub fn summarise(id: &str, results: Vec<TrialResult>) -> ExperimentResult {
    let paper = paper_row(id).copied();
    ExperimentResult {
        id: id.to_string(),
        label: paper.map_or_else(|| id.to_string(), |p| p.label.to_string()),
        trials: results.len(),
        pf: rate(results.iter().map(|r| r.pf)),
        tcr: rate(results.iter().map(|r| r.tcr)),
        sgh: rate(results.iter().map(|r| r.sgh)),
        collisions: results.iter().map(|r| r.collisions).sum(),
        generated_graphs: results
            .iter()
            .any(|r| r.generated_graph.is_some())
            .then(|| rate(results.iter().filter_map(|r| r.generated_graph))),
        paper,
        results,
    }
}

fn resolve_experiments(ids: &[String]) -> Result<Vec<Scenario>, PaperError> {
    let mut scenarios: Vec<Scenario> = Vec::new();
    for id in ids {
        if scenarios.iter().any(|s| &s.id == id) {
            return Err(PaperError::Duplicate(id.clone()));
        }
        let scenario = Scenario::embedded(id).map_err(|_| PaperError::UnknownExperiment {
            id: id.clone(),
            known: PAPER_TABLE.map(|r| r.id).join(", "),
        })?;
        scenarios.push(scenario);
    }
    Ok(scenarios)
}

/// Runs and scores trial `index` of `scenario`; every failure becomes part of the result.
fn run_trial(
    scenario: &Scenario,
    index: usize,
    settings: &SuiteSettings,
    planning: &Planning<'_>,
) -> TrialResult {
    let started = Instant::now();
    let seed = trial_seed(settings.seed, &scenario.id, index);
    let configuration = index % scenario.configurations.len().max(1);
    let failed = |configuration: String, request: String, why: String| TrialResult {
        experiment: scenario.id.clone(),
        index,
        seed,
        configuration,
        request,
        pf: false,
        tcr: false,
        sgh: false,
        generated_graph: None,
        ending: "error".to_string(),
        failure: Some(why),
        tool_calls: 0,
        tool_calls_failed: 0,
        collisions: 0,
        usage: BTreeMap::new(),
        seconds: started.elapsed().as_secs_f64(),
    };
    let trial = match scenario.trial(configuration, seed) {
        Ok(t) => t,
        Err(e) => return failed(String::new(), String::new(), layout_failure(&e)),
    };
    let request = trial
        .requests
        .get(index % trial.requests.len().max(1))
        .cloned()
        .unwrap_or_default();
    let key = TrialKey {
        experiment: scenario.id.clone(),
        index,
        seed,
    };
    let models = match planning {
        Planning::Oracle => TrialModels {
            driver: Driver::reference_plan(),
            vlm: None,
            usage: None,
        },
        Planning::Symbolic {
            goal: GoalMode::Oracle,
        } => TrialModels {
            driver: Driver::symbolic(GoalSource::Oracle),
            vlm: None,
            usage: None,
        },
        Planning::Made { make, .. } => match make(&key) {
            Ok(m) => m,
            Err(e) => {
                return failed(
                    trial.configuration,
                    request,
                    format!("models could not start: {e}"),
                );
            }
        },
    };
    let mut laid_out = scenario.clone();
    if let Some(initial_graph) = settings.initial_graph {
        laid_out.initial_graph = initial_graph;
    }
    let mut spec = EpisodeSpec::new(laid_out, seed);
    spec.configuration = configuration;
    spec.request = Some(request.clone());
    spec.robot = settings.robot.clone();
    spec.obstacles = settings.obstacles.clone();
    spec.perception = settings.perception;
    spec.budgets = settings.budgets;
    spec.vlm = models.vlm;
    let report = match run_episode(spec, models.driver) {
        Ok(r) => r,
        Err(e) => {
            return failed(
                trial.configuration,
                request,
                format!("episode could not run: {e}"),
            );
        }
    };
    let pf = planning_feasibility(&report, &trial);
    let tcr = report.completed.unwrap_or(report.goal_met);
    let sgh = report.scene_graph_correct;
    let mut why = Vec::new();
    if let Err(reason) = &pf {
        why.push(format!("pf: {reason}"));
    }
    if !tcr {
        why.push(format!(
            "tcr: ended {} ({}); unmet: {}",
            report.ending,
            report.final_message.trim(),
            report.unmet.join("; ")
        ));
    }
    if !sgh {
        why.push(format!("sgh: {}", report.scene_graph_errors.join("; ")));
    }
    let generation = report.graph_generation.as_ref();
    let generated_graph = generation.map(|g| g.score.as_ref().is_some_and(GraphScore::correct));
    if let Some(g) = generation.filter(|_| generated_graph == Some(false)) {
        why.push(format!("generated graph: {}", generation_faults(g)));
    }
    TrialResult {
        experiment: scenario.id.clone(),
        index,
        seed,
        configuration: report.configuration.clone(),
        request,
        pf: pf.is_ok(),
        tcr,
        sgh,
        generated_graph,
        ending: report.ending.clone(),
        failure: (!why.is_empty()).then(|| why.join(" | ")),
        tool_calls: report.tool_calls.len(),
        tool_calls_failed: report.tool_calls.iter().filter(|c| !c.ok).count(),
        collisions: report.collisions.len(),
        usage: models.usage.map(|u| u.snapshot()).unwrap_or_default(),
        seconds: started.elapsed().as_secs_f64(),
    }
}

/// What was wrong with a generated graph, in one line.
fn generation_faults(g: &GenerationReport) -> String {
    let Some(score) = &g.score else {
        return g.error.clone().unwrap_or_default();
    };
    let mut faults = Vec::new();
    let list = |label: &str, names: &[String]| format!("{label} {}", names.join(", "));
    if !score.missed.is_empty() {
        faults.push(list("missed", &score.missed));
    }
    if !score.invented.is_empty() {
        faults.push(list("invented", &score.invented));
    }
    if !score.unlocated.is_empty() {
        faults.push(list("not localised", &score.unlocated));
    }
    faults.extend(score.errors.iter().cloned());
    faults.join("; ")
}

fn layout_failure(e: &ScenarioError) -> String {
    format!("the scenario could not be laid out: {e}")
}

/// Planning Feasibility of the episode's first plan from the trial's initial scene graph;
/// `Err` says why it is not feasible.
fn planning_feasibility(
    report: &EpisodeReport,
    trial: &graspgraph_sim::scenario::Trial,
) -> Result<(), String> {
    let plan = report
        .plans
        .first()
        .ok_or("no plan was made (the planner was never called or failed)")?;
    let tools = offered_tools(trial);
    // The goal names bodies; a generated graph may call them otherwise.
    let matched = NodeMatch::new(&report.start_graph, &trial.world);
    let goal = trial
        .goal
        .renamed(&|body: &str| matched.node_of(body).unwrap_or(body).to_string());
    let state = SymbolicState::new(report.start_graph.clone());
    let verdict = verify(plan, &state, &tools, Some(&goal));
    if verdict.planning_feasible() {
        Ok(())
    } else if !verdict.is_feasible() {
        Err(verdict.feedback().replace('\n', "; "))
    } else {
        Err("the plan does not reach the goal symbolically".to_string())
    }
}

/// The `--json` summary: `{"experiments": {id: {trials, pf, tcr, sgh, collisions, generated_graphs}},
/// "wall_s": w}` (`generated_graphs` null where the graphs were given).
pub fn summary_json(results: &SuiteResults) -> serde_json::Value {
    let experiments: serde_json::Map<String, serde_json::Value> = results
        .experiments
        .iter()
        .map(|e| {
            (
                e.id.clone(),
                serde_json::json!({"trials": e.trials, "pf": e.pf, "tcr": e.tcr, "sgh": e.sgh, "collisions": e.collisions, "generated_graphs": e.generated_graphs}),
            )
        })
        .collect();
    serde_json::json!({"experiments": experiments, "wall_s": results.wall_s})
}

/// Writes `results.json`, `results.csv`, `table.md` and `table.png` into `dir`.
///
/// # Errors
/// [`PaperError::Io`] or [`PaperError::Chart`] naming the file.
pub fn write_outputs(results: &SuiteResults, dir: &Path) -> Result<(), PaperError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| PaperError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let json =
        serde_json::to_string_pretty(results).map_err(|e| io(dir)(std::io::Error::other(e)))?;
    let path = dir.join("results.json");
    std::fs::write(&path, json + "\n").map_err(io(&path))?;
    let path = dir.join("results.csv");
    std::fs::write(&path, csv(results)).map_err(io(&path))?;
    let path = dir.join("table.md");
    std::fs::write(&path, table_markdown(results)).map_err(io(&path))?;
    draw_chart(results, &dir.join("table.png"))
}

/// The columns of `results.csv`.
pub const CSV_HEADER: &str = "experiment,trial,seed,configuration,pf,tcr,sgh,generated_graph,ending,tool_calls,tool_calls_failed,collisions,prompt_tokens,completion_tokens,seconds,failure";

/// One line per trial under [`CSV_HEADER`].
pub fn csv(results: &SuiteResults) -> String {
    // RFC 4180 quoting is three lines; a CSV crate would add a dependency for one writer.
    let quote = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    let mut out = format!("{CSV_HEADER}\n");
    for r in results.experiments.iter().flat_map(|e| &e.results) {
        let prompt: u64 = r.usage.values().map(|u| u.prompt_tokens).sum();
        let completion: u64 = r.usage.values().map(|u| u.completion_tokens).sum();
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{prompt},{completion},{:.3},{}\n",
            r.experiment,
            r.index,
            r.seed,
            quote(&r.configuration),
            u8::from(r.pf),
            u8::from(r.tcr),
            u8::from(r.sgh),
            r.generated_graph
                .map_or(String::new(), |g| u8::from(g).to_string()),
            r.ending,
            r.tool_calls,
            r.tool_calls_failed,
            r.collisions,
            r.seconds,
            quote(r.failure.as_deref().unwrap_or(""))
        ));
    }
    out
}

/// Table I's layout (two halves side by side), each cell `ours (paper)` in percent, then the
/// failed trials with their reasons.
pub fn table_markdown(results: &SuiteResults) -> String {
    let cells = |label: &str| -> [String; 4] {
        let row = PAPER_TABLE.iter().find(|r| r.label == label);
        let ours = results.experiments.iter().find(|e| e.label == label);
        let cell = |ours: Option<f64>, paper: Option<f64>| {
            let paper = paper.map_or_else(|| "–".to_string(), |p| format!("{p:.0}"));
            match ours {
                Some(o) => format!("{:.0} ({paper})", o * 100.0),
                None => format!("– ({paper})"),
            }
        };
        [
            label.to_string(),
            cell(ours.map(|e| e.pf), row.map(|r| r.pf)),
            cell(ours.map(|e| e.tcr), row.map(|r| r.tcr)),
            cell(ours.map(|e| e.sgh), row.map(|r| r.sgh)),
        ]
    };
    let mut out = format!(
        "# Table I: ours (paper)\n\nPlanner {}, robot {}, perception {}, obstacles {}, initial graphs {}, seed {}; \
         PF, TCR, SGH in percent, each cell ours (paper). Trials: {}.\n\n",
        planner_label(results),
        results.robot,
        results.perception,
        results.obstacles,
        results.initial_graph,
        results.seed,
        results
            .experiments
            .iter()
            .map(|e| format!("{} {}", e.label, e.trials))
            .collect::<Vec<_>>()
            .join(", ")
    );
    out.push_str("| Exp. | PF (%) | TCR (%) | SGH (%) | Exp. | PF (%) | TCR (%) | SGH (%) |\n");
    out.push_str("|---|---|---|---|---|---|---|---|\n");
    let (left, right) = PAPER_TABLE.split_at(5);
    for (l, r) in left.iter().zip(right) {
        let (l, r) = (cells(l.label), cells(r.label));
        out.push_str(&format!("| {} | {} |\n", l.join(" | "), r.join(" | ")));
    }
    for extra in results.experiments.iter().filter(|e| e.paper.is_none()) {
        out.push_str(&format!(
            "| {} | {:.0} (–) | {:.0} (–) | {:.0} (–) | | | | |\n",
            extra.label,
            extra.pf * 100.0,
            extra.tcr * 100.0,
            extra.sgh * 100.0
        ));
    }
    let generated: Vec<String> = results
        .experiments
        .iter()
        .filter_map(|e| {
            let n = e
                .results
                .iter()
                .filter(|r| r.generated_graph.is_some())
                .count();
            e.generated_graphs
                .map(|rate| format!("{} {:.0} % of {n}", e.label, rate * 100.0))
        })
        .collect();
    if !generated.is_empty() {
        out.push_str(&format!(
            "\nInitial scene graphs written by the models and right against ground truth: {}.\n",
            generated.join(", ")
        ));
    }
    let collisions: Vec<String> = results
        .experiments
        .iter()
        .map(|e| format!("{} {}", e.label, e.collisions))
        .collect();
    out.push_str(&format!(
        "\nCollisions of the arm, the gripper or the held body with any body during executed motions: {}.\n",
        collisions.join(", ")
    ));
    out.push_str(&format!("\nWall time {:.1} s.\n", results.wall_s));
    let failures: Vec<&TrialResult> = results
        .experiments
        .iter()
        .flat_map(|e| &e.results)
        .filter(|r| r.failure.is_some())
        .collect();
    if !failures.is_empty() {
        out.push_str("\n## Failed trials\n\n");
        for r in failures {
            out.push_str(&format!(
                "- {} trial {} (seed {}, {}): {}\n",
                r.experiment,
                r.index,
                r.seed,
                r.configuration,
                r.failure.as_deref().unwrap_or("").replace('\n', " ")
            ));
        }
    }
    out
}

/// The route as Table I's header names it: `symbolic (goal oracle), executor code`.
fn planner_label(results: &SuiteResults) -> String {
    let planner = match &results.goal {
        Some(goal) => format!("{} (goal {goal})", results.planner),
        None => results.planner.clone(),
    };
    format!("{planner}, executor {}", results.executor)
}

/// Chart size in pixels.
const CHART_W: u32 = 1200;
const CHART_H: u32 = 960;

/// Three panels (PF, TCR, SGH), each a pair of bars per experiment: ours and the paper's.
fn draw_chart(results: &SuiteResults, path: &Path) -> Result<(), PaperError> {
    let chart_error = |detail: String| PaperError::Chart {
        path: path.to_path_buf(),
        detail,
    };
    // The font is compiled in (DejaVu Sans), so no system font library is needed.
    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| chart_error("the embedded font is not a valid font".into()))?;
    let mut buffer = vec![0u8; (CHART_W * CHART_H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (CHART_W, CHART_H)).into_drawing_area();
        draw_panels(&root, results).map_err(|e| chart_error(e.to_string()))?;
        root.present().map_err(|e| chart_error(e.to_string()))?;
    }
    let image = image::RgbImage::from_raw(CHART_W, CHART_H, buffer)
        .ok_or_else(|| chart_error("the pixel buffer has the wrong size".into()))?;
    image.save(path).map_err(|e| chart_error(e.to_string()))
}

type ChartResult = Result<(), Box<dyn std::error::Error>>;

fn draw_panels(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    results: &SuiteResults,
) -> ChartResult {
    root.fill(&WHITE)?;
    let title = format!(
        "Table I: ours (planner {}, perception {}, obstacles {}) vs. the paper",
        planner_label(results),
        results.perception,
        results.obstacles
    );
    let root = root.titled(&title, ("sans-serif", 26))?;
    let labels: Vec<String> = results
        .experiments
        .iter()
        .map(|e| e.label.clone())
        .collect();
    let n = labels.len().max(1);
    type Metric = fn(&ExperimentResult) -> (f64, Option<f64>);
    let metrics: [(&str, Metric); 3] = [
        ("Planning Feasibility (%)", |e| {
            (e.pf, e.paper.map(|p| p.pf))
        }),
        ("Task Completion Rate (%)", |e| {
            (e.tcr, e.paper.map(|p| p.tcr))
        }),
        ("Scene Graph Handling (%)", |e| {
            (e.sgh, e.paper.map(|p| p.sgh))
        }),
    ];
    for (panel, (name, metric)) in root.split_evenly((3, 1)).iter().zip(metrics) {
        let mut chart = ChartBuilder::on(panel)
            .caption(name, ("sans-serif", 20))
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(44)
            .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..140.0)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            // One label per experiment: asked for n labels over a range n wide, the axis puts
            // them at the integers, where each pair of bars is centred.
            .x_labels(n)
            .x_label_formatter(&|x| {
                let i = x.round();
                match labels.get(i as usize) {
                    Some(label) if (x - i).abs() < 1e-6 && i >= 0.0 => label.clone(),
                    _ => String::new(),
                }
            })
            .y_labels(8)
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style(("sans-serif", 15))
            .draw()?;
        let ours = RGBColor(31, 119, 180);
        let paper = RGBColor(255, 127, 14);
        chart
            .draw_series(results.experiments.iter().enumerate().map(|(i, e)| {
                let x = i as f64;
                Rectangle::new(
                    [(x - 0.38, 0.0), (x - 0.02, metric(e).0 * 100.0)],
                    ours.filled(),
                )
            }))?
            .label("ours")
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], ours.filled()));
        chart
            .draw_series(results.experiments.iter().enumerate().filter_map(|(i, e)| {
                let x = i as f64;
                metric(e)
                    .1
                    .map(|p| Rectangle::new([(x + 0.02, 0.0), (x + 0.38, p)], paper.filled()))
            }))?
            .label("paper")
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], paper.filled()));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()?;
    }
    Ok(())
}
