//! `graspgraph run` and `graspgraph chat`: a request executed on the simulator (or a robot over
//! ROS 2, `--robot ros2`) by the interaction layer, with the report, scene graph, journal,
//! transcript and annotated images written to the out folder.
//!
//! A run first writes `run.json` (what it was asked: request, scenario, seed, models; never a
//! key). Ctrl-C or SIGTERM stops it cleanly: no tool call or motion starts after the signal, the
//! run ends `interrupted`, writes its report and final scene graph and exits with status 130
//! (Ctrl-C) or 143 (SIGTERM); a second signal ends it at once. `graspgraph run --resume DIR`
//! continues an interrupted (or killed) run from its out folder. Every file is written whole
//! (`graspgraph_files`), so an interruption at any instant leaves each one valid or absent.

use crate::interrupt::Interruption;
use crate::models::{ModelArgs, Recording};
use crate::progress::Status;
use crate::robot::RobotChoice;
use crate::route::{ExecutorChoice, PlannerChoice, Route};
use anyhow::{Context, bail};
use graspgraph_harness::episode::{EpisodeReport, EpisodeSpec, run_episode};
use graspgraph_interaction::{AlwaysConfirm, Budgets, Confirmer, Obstacles, User};
use graspgraph_perception::ObstacleConfig;
use graspgraph_providers::{STOP_POLL, Stop};
use graspgraph_sim::scenario::{InitialGraph, Scenario};
use serde::{Deserialize, Serialize};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Where the motion planner's obstacles come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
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
#[derive(Debug, Clone, Copy, clap::Args, Serialize, Deserialize)]
pub struct ObstacleArgs {
    /// Where the motion planner's obstacles come from: perceived by default, as on a real robot,
    /// which has no world model; ground truth and static only where a simulator answers for its
    /// bodies.
    #[arg(long, value_enum, default_value = "perceived")]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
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

/// Settings shared by `run` and `chat`.
#[derive(Debug, clap::Args)]
pub struct EpisodeArgs {
    /// Seed of the layout, the sensor noise and the planner.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Index of the scenario's start/end configuration.
    #[arg(long, default_value_t = 0)]
    configuration: usize,
    /// Output folder.
    #[arg(long, default_value = "out/run")]
    out: PathBuf,
    /// Which robot to drive (default: the config's `[robot] kind`, else the simulator).
    #[arg(long, value_enum)]
    robot: Option<RobotChoice>,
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
    /// write long tool plans; llm with an endpoint model; or the config's `[route]`).
    #[arg(long, value_enum)]
    planner: Option<PlannerChoice>,
    /// Who runs the steps (default: code for the symbolic and oracle planners, the interaction
    /// model for llm; or the config's `[route]`).
    #[arg(long, value_enum)]
    executor: Option<ExecutorChoice>,
    #[command(flatten)]
    models: ModelArgs,
}

/// What a run records of itself at its start, for `--resume`.
const RUN_RECORD: &str = "run.json";

/// Files only a run writes: a folder holding one of them is an earlier run's out folder.
const RUN_FILES: [&str; 5] = [
    RUN_RECORD,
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

/// Writes `bytes` as the whole of `path` (see [`graspgraph_files::write_atomically`]).
fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    graspgraph_files::write_atomically(path, bytes)
        .with_context(|| format!("cannot write {}", path.display()))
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

/// `graspgraph run` (its exit statuses are in its help, `main.rs`).
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The request, e.g. "Organize the table".
    #[arg(required_unless_present = "resume")]
    request: Option<String>,
    /// Scenario id (see `graspgraph scenario list`) or path to a scenario file.
    #[arg(long, required_unless_present = "resume")]
    scenario: Option<String>,
    /// Confirm the plan without asking.
    #[arg(long)]
    yes: bool,
    /// Continue the interrupted run whose out folder is DIR: its request, scenario, seed and
    /// models come from DIR/run.json, the scene graph from the initial graph and its journal;
    /// the robot looks again and the rest of the task is planned from where it stands.
    #[arg(
        long,
        value_name = "DIR",
        conflicts_with_all = [
            "request", "scenario", "seed", "configuration", "out", "robot", "obstacles", "obstacle_margin_m",
            "initial_graph",
            "force", "planner", "executor", "llm_url", "llm_model", "interaction_url", "interaction_model",
            "planner_url", "planner_model", "vlm_url", "vlm_model", "vlm_profile", "local", "config",
        ]
    )]
    resume: Option<PathBuf>,
    #[command(flatten)]
    episode: EpisodeArgs,
}

/// `graspgraph chat`.
#[derive(Debug, clap::Args)]
pub struct ChatArgs {
    /// Scenario id (see `graspgraph scenario list`) or path to a scenario file.
    #[arg(long)]
    scenario: String,
    #[command(flatten)]
    episode: EpisodeArgs,
}

/// What `run.json` records of a run: enough to continue it (`--resume`), never a key.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct RunRecord {
    /// The command: `run` or `chat`.
    command: String,
    /// The request.
    request: String,
    /// The scenario: an embedded id, or the scenario file's absolute path.
    scenario: String,
    seed: u64,
    configuration: usize,
    #[serde(default)]
    robot: Option<RobotChoice>,
    obstacles: ObstacleArgs,
    initial_graph: InitialGraphChoice,
    planner: Option<PlannerChoice>,
    executor: Option<ExecutorChoice>,
    max_wall_s: Option<f64>,
    /// The model flags (files' paths absolute).
    models: ModelArgs,
}

impl RunRecord {
    fn new(command: &str, request: &str, scenario: &str, args: &EpisodeArgs) -> Self {
        let absolute = |path: &Path| std::path::absolute(path).unwrap_or_else(|_| path.to_owned());
        let embedded = graspgraph_sim::scenario::EMBEDDED_IDS.contains(&scenario);
        let scenario = if !embedded && Path::new(scenario).exists() {
            absolute(Path::new(scenario)).display().to_string()
        } else {
            scenario.to_owned()
        };
        Self {
            command: command.to_owned(),
            request: request.to_owned(),
            scenario,
            seed: args.seed,
            configuration: args.configuration,
            robot: args.robot,
            obstacles: args.obstacles,
            initial_graph: args.initial_graph,
            planner: args.planner,
            executor: args.executor,
            max_wall_s: args.max_wall_s,
            models: args.models.with_absolute_paths(),
        }
    }

    /// The episode settings it records, into `out`, with `max_wall_s` when given anew.
    fn episode_args(&self, out: &Path, max_wall_s: Option<f64>) -> EpisodeArgs {
        EpisodeArgs {
            seed: self.seed,
            configuration: self.configuration,
            out: out.to_owned(),
            robot: self.robot,
            obstacles: self.obstacles,
            initial_graph: self.initial_graph,
            max_wall_s: max_wall_s.or(self.max_wall_s),
            force: false,
            planner: self.planner,
            executor: self.executor,
            models: self.models.clone(),
        }
    }
}

/// Runs one request; exit code 0 when the scenario's goal holds at the end (see [`RunArgs`]'s
/// help for the others).
///
/// # Errors
/// Bad flags, an unknown scenario, a model that cannot be started, an unwritable out folder, a
/// folder `--resume` cannot continue.
pub fn run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let interruption = Interruption::install()?;
    let status = Status::new();
    let confirmer: Box<dyn Confirmer> = if args.yes {
        Box::new(AlwaysConfirm)
    } else {
        Box::new(TerminalConfirmer(
            Arc::clone(&status),
            interruption.stop().clone(),
        ))
    };
    let (episode_args, job) = match (args.resume, args.request, args.scenario) {
        (Some(dir), _, _) => {
            let record = resumable(&dir)?;
            note!(
                "resuming the run in {}: {:?}",
                dir.display(),
                record.request
            );
            let episode_args = record.episode_args(&dir, args.episode.max_wall_s);
            let job = Job {
                record,
                resume: true,
            };
            (episode_args, job)
        }
        (None, Some(request), Some(scenario)) => {
            let record = RunRecord::new("run", &request, &scenario, &args.episode);
            let job = Job {
                record,
                resume: false,
            };
            (args.episode, job)
        }
        // clap requires both without --resume.
        _ => bail!("give a request and --scenario, or --resume DIR"),
    };
    let user = Box::new(graspgraph_interaction::GoAheadUser::default());
    let report = episode(&episode_args, job, confirmer, user, status, &interruption)?;
    Ok(summarise(&report, &interruption)?)
}

/// A dialogue on stdin/stdout: the first line is the request.
///
/// # Errors
/// As [`run`].
pub fn chat(args: ChatArgs) -> anyhow::Result<ExitCode> {
    let interruption = Interruption::install()?;
    out!("robot: Hello! What would you like me to do on the table?")?;
    let Some(request) = read_line("you: ", interruption.stop())? else {
        return Ok(ExitCode::SUCCESS);
    };
    let status = Status::new();
    let record = RunRecord::new("chat", &request, &args.scenario, &args.episode);
    let report = episode(
        &args.episode,
        Job {
            record,
            resume: false,
        },
        Box::new(TerminalConfirmer(
            Arc::clone(&status),
            interruption.stop().clone(),
        )),
        Box::new(TerminalUser(
            Arc::clone(&status),
            interruption.stop().clone(),
        )),
        status,
        &interruption,
    )?;
    Ok(summarise(&report, &interruption)?)
}

/// What to run: a new run, or the continuation of the one `record` describes.
struct Job {
    record: RunRecord,
    resume: bool,
}

/// The record of the run in `dir`, if `--resume` can continue it.
fn resumable(dir: &Path) -> anyhow::Result<RunRecord> {
    if !dir.is_dir() {
        bail!(
            "{} is not a folder: give a run's out folder to --resume",
            dir.display()
        );
    }
    let path = dir.join(RUN_RECORD);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if RUN_FILES.iter().any(|f| dir.join(f).exists()) {
                bail!(
                    "{} holds a run's files but no {RUN_RECORD} (a run of an older graspgraph): it cannot be resumed; start it again with --force",
                    dir.display()
                );
            }
            bail!(
                "{} is not a run's out folder (there is no {RUN_RECORD} in it): give the --out folder of an interrupted graspgraph run",
                dir.display()
            );
        }
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let record: RunRecord = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a run record", path.display()))?;
    if record.command != "run" {
        bail!(
            "{} holds a `graspgraph {}` session: --resume continues `graspgraph run` folders",
            dir.display(),
            record.command
        );
    }
    let report = dir.join("report.json");
    if let Ok(text) = std::fs::read_to_string(&report) {
        let ending = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|r| {
                let ending = r["ending"].as_str()?.to_owned();
                Some((ending, r["goal_met"].as_bool().unwrap_or(false)))
            });
        match ending {
            Some((ending, _)) if ending == "interrupted" => {}
            Some((ending, goal_met)) => bail!(
                "the run in {} already ended ({ending}; the goal {}): there is nothing to resume. Start a new run with another --out, or --force to replace it",
                dir.display(),
                if goal_met { "was met" } else { "was not met" }
            ),
            None => bail!("{} is not a run's report", report.display()),
        }
    }
    remove_temporaries(dir)?;
    Ok(record)
}

/// Removes what writes cut short by an interruption may have left (`*.tmp`; each is whole, see
/// [`graspgraph_files`]).
fn remove_temporaries(dir: &Path) -> anyhow::Result<()> {
    for folder in [dir.to_owned(), dir.join("images")] {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_file()
                && path
                    .to_str()
                    .is_some_and(|p| p.ends_with(graspgraph_files::TEMPORARY_SUFFIX))
            {
                std::fs::remove_file(&path)
                    .with_context(|| format!("cannot remove {}", path.display()))?;
                note!("removed {} (left by the interrupted run)", path.display());
            }
        }
    }
    Ok(())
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
    job: Job,
    confirmer: Box<dyn Confirmer>,
    user: Box<dyn User>,
    status: Arc<Status>,
    interruption: &Interruption,
) -> anyhow::Result<EpisodeReport> {
    let Job { record, resume } = job;
    let mut scenario = Scenario::resolve(&record.scenario)?;
    if let Some(initial_graph) = args.initial_graph.override_of_scenario() {
        scenario.initial_graph = initial_graph;
    }
    let setup = args.models.resolve()?;
    if !resume {
        prepare_out_dir(&args.out, args.force)?;
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("cannot create {}", args.out.display()))?;
        let text = serde_json::to_string_pretty(&record)? + "\n";
        write_atomically(
            &args.out.join(RUN_RECORD),
            graspgraph_providers::scrub_secrets(&text).as_bytes(),
        )?;
    }
    let budgets = Budgets {
        max_wall_s: args.max_wall_s.unwrap_or(Budgets::default().max_wall_s),
        ..Budgets::default()
    };
    // The run's deadline reaches into every model call, so that one that never answers cannot
    // hold the run past its budget; so does its stop request.
    let deadline = Instant::now() + Duration::from_secs_f64(budgets.max_wall_s);
    let recording = Recording::new(Some(&args.out))?
        .with_deadline(deadline)
        .with_stop(interruption.stop().clone())
        .reporting_to(status.clone());
    if let Some(torn) = recording.transcript.as_ref().and_then(|t| t.torn_tail()) {
        note!("transcript.jsonl: {torn}; that line was dropped");
    }
    let driver =
        Route::resolve(args.planner, args.executor, &setup).driver(None, &setup, &recording)?;
    let mut spec = EpisodeSpec::new(scenario, args.seed);
    spec.configuration = args.configuration;
    spec.request = Some(record.request.clone());
    spec.robot = setup.robot.link(args.robot)?;
    spec.obstacles = args.obstacles.obstacles();
    spec.vlm = setup.vlm(&recording)?;
    spec.confirmer = confirmer;
    spec.user = user;
    spec.out_dir = Some(args.out.clone());
    spec.budgets = budgets;
    spec.progress = status;
    spec.stop = interruption.stop().clone();
    spec.resume = resume;
    let report = run_episode(spec, driver)?;
    if let Some(resumed) = &report.resumed {
        if let Some(line) = resumed.torn_journal_line {
            note!("the journal's line {line} was cut off by the interruption; it was dropped");
        }
        note!(
            "resumed: {} journal entries replayed; motions done again on the simulator: {}",
            resumed.journal_entries,
            if resumed.motions_redone.is_empty() {
                "none".to_string()
            } else {
                resumed.motions_redone.join(", ")
            }
        );
    }
    let json = RunReport {
        episode: &report,
        usage: recording.usage.snapshot(),
    };
    let path = args.out.join("report.json");
    let text = serde_json::to_string_pretty(&json)? + "\n";
    write_atomically(&path, graspgraph_providers::scrub_secrets(&text).as_bytes())?;
    note!("wrote {}", path.display());
    if report.ending == "interrupted" {
        note!(
            "interrupted: continue with `graspgraph run --resume {}`",
            args.out.display()
        );
    }
    Ok(report)
}

/// Prints the outcome; the exit code says whether the goal holds at the end, or that the run was
/// interrupted.
fn summarise(report: &EpisodeReport, interruption: &Interruption) -> std::io::Result<ExitCode> {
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
        match (report.ground_truth, report.goal_met) {
            (true, true) => "met",
            (true, false) => "not met",
            (false, _) => "not judged (no ground truth)",
        },
        match (report.scene_graph_checked, report.scene_graph_correct) {
            (false, _) => "not checked",
            (true, true) => "correct",
            (true, false) => "wrong",
        },
    )?;
    Ok(if report.ending == "interrupted" {
        interruption.exit_code()
    } else if report.goal_met {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Reads a line after `prompt`; `None` at the end of input, or once `stop` is raised (a reader
/// left waiting on the terminal then ends with the process).
fn read_line(prompt: &str, stop: &Stop) -> anyhow::Result<Option<String>> {
    out_text!(prompt)?;
    let (sender, lines) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("stdin".into())
        .spawn(move || {
            let mut line = String::new();
            let read = std::io::stdin()
                .lock()
                .read_line(&mut line)
                .map(|n| (n, line));
            let _ = sender.send(read);
        })
        .context("cannot read the terminal")?;
    let (n, line) = loop {
        match lines.recv_timeout(STOP_POLL) {
            Ok(read) => break read?,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) if stop.is_raised() => {
                return Ok(None);
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return Ok(None),
        }
    };
    Ok((n > 0)
        .then(|| line.trim().to_string())
        .filter(|l| !l.is_empty()))
}

/// Shows the plan and asks y/N on the terminal; no answer (end of input, or an interruption)
/// declines.
struct TerminalConfirmer(Arc<Status>, Stop);

impl Confirmer for TerminalConfirmer {
    fn confirm(&mut self, plan: &str) -> bool {
        self.0.suspend(|| {
            // A closed terminal declines, as end of input does.
            if out!("robot: this is the plan:\n{plan}").is_err() {
                return false;
            }
            matches!(read_line("execute it? [y/N] ", &self.1), Ok(Some(a)) if a.eq_ignore_ascii_case("y") || a.eq_ignore_ascii_case("yes"))
        })
    }
}

/// A person at the terminal.
struct TerminalUser(Arc<Status>, Stop);

impl User for TerminalUser {
    fn reply(&mut self, assistant_text: &str) -> Option<String> {
        self.0.suspend(|| {
            out!("robot: {assistant_text}").ok()?;
            read_line("you: ", &self.1).ok().flatten()
        })
    }
}
