//! `graspgraph run` and `graspgraph chat`: a request executed on the simulator by the
//! interaction layer, with the report, scene graph, journal, transcript and annotated images
//! written to the out folder.

use crate::models::{ModelArgs, Recording};
use crate::progress::Status;
use anyhow::Context;
use graspgraph_harness::episode::{Driver, EpisodeReport, EpisodeSpec, GoalSource, run_episode};
use graspgraph_interaction::{AlwaysConfirm, Budgets, Confirmer, Obstacles, User};
use graspgraph_perception::ObstacleConfig;
use graspgraph_sim::scenario::{InitialGraph, Scenario};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Where the motion planner's obstacles come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ObstacleChoice {
    /// What the camera saw: the table plane, each scanned body's shape from its cluster, and
    /// the depth no body explains as occupied voxels, with a safety margin (a real robot's way).
    Perceived,
    /// The simulator's ground truth: every body, fixed and manipulable.
    GroundTruth,
    /// The simulator's fixed bodies only, as the paper's planner did.
    Static,
}

/// The obstacle flags shared by `run`, `chat` and `bench paper`.
#[derive(Debug, Clone, clap::Args)]
pub struct ObstacleArgs {
    /// Where the motion planner's obstacles come from.
    #[arg(long, value_enum, default_value_t = ObstacleChoice::Perceived)]
    obstacles: ObstacleChoice,
    /// Clearance kept from every perceived body and occupied voxel, metres (perceived
    /// obstacles only).
    #[arg(long, value_name = "METRES", default_value_t = ObstacleConfig::default().margin_m, value_parser = parse_margin)]
    obstacle_margin_m: f64,
}

impl ObstacleArgs {
    /// The interaction layer's obstacle source.
    pub fn obstacles(&self) -> Obstacles {
        match self.obstacles {
            ObstacleChoice::Perceived => Obstacles::Perceived(ObstacleConfig {
                margin_m: self.obstacle_margin_m,
                ..ObstacleConfig::default()
            }),
            ObstacleChoice::GroundTruth => Obstacles::GroundTruth,
            ObstacleChoice::Static => Obstacles::Static,
        }
    }
}

/// A safety margin: finite, at least 0 and at most 0.2 m.
fn parse_margin(text: &str) -> Result<f64, String> {
    let m: f64 = text
        .parse()
        .map_err(|_| format!("'{text}' is not a number of metres"))?;
    if m.is_finite() && (0.0..=0.2).contains(&m) {
        Ok(m)
    } else {
        Err(format!(
            "the obstacle margin must be between 0 and 0.2 m, not {text}"
        ))
    }
}

/// Where the initial scene graph comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum InitialGraphChoice {
    /// As the scenario says (the models write it for exp1a, exp1b1, exp1b2 and exp2a, as in the
    /// paper).
    Scenario,
    /// The scenario's own graph is given (to judge the other layers without generation).
    Given,
    /// The models write it from the camera's view.
    Generated,
}

impl InitialGraphChoice {
    /// The override of the scenario's choice, if any.
    pub fn override_of_scenario(self) -> Option<InitialGraph> {
        match self {
            InitialGraphChoice::Scenario => None,
            InitialGraphChoice::Given => Some(InitialGraph::Given),
            InitialGraphChoice::Generated => Some(InitialGraph::Generated),
        }
    }
}

/// Who works out the steps of the request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RunPlanner {
    /// The paper's route: the planner model writes the tool sequence and the interaction model
    /// executes it tool call by tool call.
    Llm,
    /// The goal route: the request is read as a goal over the scene graph (the model answers
    /// only small questions with listed answers), the symbolic planner works out a proved plan,
    /// and code runs it through the same rules.
    Symbolic,
}

/// Settings shared by `run` and `chat`.
#[derive(Debug, clap::Args)]
pub struct EpisodeArgs {
    /// Scenario id (see `graspgraph scenario list`) or path to a scenario file.
    #[arg(long)]
    scenario: String,
    /// Seed of the layout, the sensor noise and the planner.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Index of the scenario's start/end configuration.
    #[arg(long, default_value_t = 0)]
    configuration: usize,
    /// Output folder.
    #[arg(long, default_value = "out/run")]
    out: PathBuf,
    #[command(flatten)]
    obstacles: ObstacleArgs,
    /// Where the initial scene graph comes from.
    #[arg(long, value_enum, default_value_t = InitialGraphChoice::Scenario)]
    initial_graph: InitialGraphChoice,
    /// Wall-clock budget of the run in seconds, held during model calls too: a call still
    /// running then is stopped and the run ends `budget_spent` (default: 900).
    #[arg(long, value_name = "SECONDS", value_parser = parse_wall_secs)]
    max_wall_s: Option<f64>,
    /// Clear an out folder left by an earlier run instead of refusing it.
    #[arg(long)]
    force: bool,
    /// Who works out the steps (default: symbolic with the embedded local model, which cannot
    /// write long tool plans; llm with an endpoint model).
    #[arg(long, value_enum)]
    planner: Option<RunPlanner>,
    #[command(flatten)]
    models: ModelArgs,
}

/// Files only a run writes: a folder holding one of them is an earlier run's out folder.
const RUN_FILES: [&str; 4] = [
    "report.json",
    "transcript.jsonl",
    "scene_graph.json",
    "initial_scene_graph.json",
];

/// Makes sure `out` is empty: a new run never mixes its files with an earlier one's. With
/// `force`, an earlier run's folder is cleared; a non-empty folder that holds no run's file is
/// refused even then (it is not ours to delete).
fn prepare_out_dir(out: &Path, force: bool) -> anyhow::Result<()> {
    let Ok(mut entries) = std::fs::read_dir(out) else {
        return Ok(());
    };
    if entries.next().is_none() {
        return Ok(());
    }
    let is_run_folder = RUN_FILES.iter().any(|f| out.join(f).exists());
    if !force {
        anyhow::bail!(
            "the out folder {} is not empty: give another --out, or --force to clear an earlier run's folder",
            out.display()
        );
    }
    if !is_run_folder {
        anyhow::bail!(
            "the out folder {} is not empty and holds no earlier run's files (report.json, transcript.jsonl, scene_graph.json): --force clears only a run's folder; give another --out",
            out.display()
        );
    }
    std::fs::remove_dir_all(out).with_context(|| format!("cannot clear {}", out.display()))?;
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file renamed over it, so that a crash or a full
/// disk leaves the old file or the new one, never half of one; the temporary is removed on failure.
fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let mut temporary = path.as_os_str().to_owned();
    temporary.push(".tmp");
    let temporary = PathBuf::from(temporary);
    let result = std::fs::write(&temporary, bytes).and_then(|()| std::fs::rename(&temporary, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    result.with_context(|| format!("cannot write {}", path.display()))
}

/// The longest `--max-wall-s`: a day.
const MAX_WALL_SECS: f64 = 86_400.0;

fn parse_wall_secs(text: &str) -> Result<f64, String> {
    let secs: f64 = text
        .parse()
        .map_err(|_| format!("'{text}' is not a number of seconds"))?;
    if secs.is_finite() && secs > 0.0 && secs <= MAX_WALL_SECS {
        Ok(secs)
    } else {
        Err(format!(
            "{secs} is out of range: give seconds above 0 and at most {MAX_WALL_SECS}"
        ))
    }
}

/// `graspgraph run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The request, e.g. "Organize the table".
    request: String,
    /// Confirm the plan without asking.
    #[arg(long)]
    yes: bool,
    #[command(flatten)]
    episode: EpisodeArgs,
}

/// `graspgraph chat`.
#[derive(Debug, clap::Args)]
pub struct ChatArgs {
    #[command(flatten)]
    episode: EpisodeArgs,
}

/// Runs one request; exit code 0 when the scenario's goal holds at the end.
///
/// # Errors
/// Bad flags, an unknown scenario, a model that cannot be started, an unwritable out folder.
pub fn run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let status = Status::new();
    let confirmer: Box<dyn Confirmer> = if args.yes {
        Box::new(AlwaysConfirm)
    } else {
        Box::new(TerminalConfirmer(Arc::clone(&status)))
    };
    let report = episode(
        &args.episode,
        Some(args.request),
        confirmer,
        Box::new(graspgraph_interaction::GoAheadUser::default()),
        status,
    )?;
    Ok(summarise(&report)?)
}

/// A dialogue on stdin/stdout: the first line is the request.
///
/// # Errors
/// As [`run`].
pub fn chat(args: ChatArgs) -> anyhow::Result<ExitCode> {
    out!("robot: Hello! What would you like me to do on the table?")?;
    let Some(request) = read_line("you: ")? else {
        return Ok(ExitCode::SUCCESS);
    };
    let status = Status::new();
    let report = episode(
        &args.episode,
        Some(request),
        Box::new(TerminalConfirmer(Arc::clone(&status))),
        Box::new(TerminalUser(Arc::clone(&status))),
        status,
    )?;
    Ok(summarise(&report)?)
}

/// `report.json`: the episode's report and the models' token usage.
#[derive(serde::Serialize)]
struct RunReport<'a> {
    #[serde(flatten)]
    episode: &'a EpisodeReport,
    usage: std::collections::BTreeMap<String, graspgraph_providers::LayerUsage>,
}

fn episode(
    args: &EpisodeArgs,
    request: Option<String>,
    confirmer: Box<dyn Confirmer>,
    user: Box<dyn User>,
    status: Arc<Status>,
) -> anyhow::Result<EpisodeReport> {
    let mut scenario = Scenario::resolve(&args.scenario)?;
    if let Some(initial_graph) = args.initial_graph.override_of_scenario() {
        scenario.initial_graph = initial_graph;
    }
    let setup = args.models.resolve()?;
    prepare_out_dir(&args.out, args.force)?;
    let budgets = Budgets {
        max_wall_s: args.max_wall_s.unwrap_or(Budgets::default().max_wall_s),
        ..Budgets::default()
    };
    // The run's deadline reaches into every model call, so that one that never answers cannot
    // hold the run past its budget.
    let deadline = Instant::now() + Duration::from_secs_f64(budgets.max_wall_s);
    let recording = Recording::new(Some(&args.out))?
        .with_deadline(deadline)
        .reporting_to(status.clone());
    let symbolic = match args.planner {
        Some(planner) => planner == RunPlanner::Symbolic,
        None => setup.planner_is_local(),
    };
    let driver = if symbolic {
        Driver::Symbolic {
            goal: GoalSource::Request {
                answerer: setup.answerer(&recording)?,
                writer: Some(setup.interaction(&recording)?),
            },
        }
    } else {
        Driver::Model {
            interaction: setup.interaction(&recording)?,
            planner: setup.planner(&recording)?,
        }
    };
    let mut spec = EpisodeSpec::new(scenario, args.seed);
    spec.configuration = args.configuration;
    spec.request = request;
    spec.obstacles = args.obstacles.obstacles();
    spec.vlm = setup.vlm(&recording)?;
    spec.confirmer = confirmer;
    spec.user = user;
    spec.out_dir = Some(args.out.clone());
    spec.budgets = budgets;
    spec.progress = status;
    let report = run_episode(spec, driver)?;
    let json = RunReport {
        episode: &report,
        usage: recording.usage.snapshot(),
    };
    let path = args.out.join("report.json");
    let text = serde_json::to_string_pretty(&json)? + "\n";
    write_atomically(&path, graspgraph_providers::scrub_secrets(&text).as_bytes())?;
    note!("wrote {}", path.display());
    Ok(report)
}

/// Prints the outcome; the exit code says whether the goal holds at the end.
fn summarise(report: &EpisodeReport) -> std::io::Result<ExitCode> {
    if let Some(score) = report
        .graph_generation
        .as_ref()
        .and_then(|g| g.score.as_ref())
    {
        out!(
            "initial scene graph written by the models: {} (node recall {:.2}, precision {:.2})",
            if score.correct() { "right" } else { "wrong" },
            score.recall(),
            score.precision()
        )?;
    }
    out!("robot: {}", report.final_message)?;
    let ok = report.tool_calls.iter().filter(|c| c.ok).count();
    out!(
        "{} tool calls ({ok} ok); ending: {}; goal {}; scene graph {}",
        report.tool_calls.len(),
        report.ending,
        if report.goal_met { "met" } else { "not met" },
        if report.scene_graph_correct {
            "correct"
        } else {
            "wrong"
        },
    )?;
    Ok(if report.goal_met {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn read_line(prompt: &str) -> anyhow::Result<Option<String>> {
    out_text!(prompt)?;
    let mut line = String::new();
    let n = std::io::stdin().lock().read_line(&mut line)?;
    Ok((n > 0)
        .then(|| line.trim().to_string())
        .filter(|l| !l.is_empty()))
}

/// Shows the plan and asks y/N on the terminal; no answer (end of input) declines.
struct TerminalConfirmer(Arc<Status>);

impl Confirmer for TerminalConfirmer {
    fn confirm(&mut self, plan: &str) -> bool {
        self.0.suspend(|| {
            // A closed terminal declines, as end of input does.
            if out!("robot: this is the plan:\n{plan}").is_err() {
                return false;
            }
            matches!(read_line("execute it? [y/N] "), Ok(Some(a)) if a.eq_ignore_ascii_case("y") || a.eq_ignore_ascii_case("yes"))
        })
    }
}

/// A person at the terminal.
struct TerminalUser(Arc<Status>);

impl User for TerminalUser {
    fn reply(&mut self, assistant_text: &str) -> Option<String> {
        self.0.suspend(|| {
            out!("robot: {assistant_text}").ok()?;
            read_line("you: ").ok().flatten()
        })
    }
}
