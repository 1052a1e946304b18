//! `graspgraph run` and `graspgraph chat`: a request executed on the simulator by the
//! interaction layer, with the report, scene graph, journal, transcript and annotated images
//! written to the out folder.

use crate::models::{ModelArgs, Recording};
use anyhow::Context;
use graspgraph_bench::episode::{Driver, EpisodeReport, EpisodeSpec, run_episode};
use graspgraph_execution::ObstacleMode;
use graspgraph_interaction::{AlwaysConfirm, Budgets, Confirmer, User};
use graspgraph_sim::scenario::{InitialGraph, Scenario};
use serde_json::json;
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Which bodies the motion planner avoids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Obstacles {
    /// The table, container walls and every manipulable body but the one grasped.
    Dynamic,
    /// Fixed bodies only, as the paper's planner did.
    Static,
}

impl From<Obstacles> for ObstacleMode {
    fn from(o: Obstacles) -> Self {
        match o {
            Obstacles::Dynamic => ObstacleMode::AllBodies,
            Obstacles::Static => ObstacleMode::StaticOnly,
        }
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
    /// Which bodies the motion planner avoids.
    #[arg(long, value_enum, default_value_t = Obstacles::Dynamic)]
    obstacles: Obstacles,
    /// Where the initial scene graph comes from.
    #[arg(long, value_enum, default_value_t = InitialGraphChoice::Scenario)]
    initial_graph: InitialGraphChoice,
    /// Wall-clock budget of the run in seconds, held during model calls too: a call still
    /// running then is stopped and the run ends `budget_spent` (default: 900).
    #[arg(long, value_name = "SECONDS", value_parser = parse_wall_secs)]
    max_wall_s: Option<f64>,
    #[command(flatten)]
    models: ModelArgs,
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
    let confirmer: Box<dyn Confirmer> = if args.yes {
        Box::new(AlwaysConfirm)
    } else {
        Box::new(TerminalConfirmer)
    };
    let report = episode(
        &args.episode,
        Some(args.request),
        confirmer,
        Box::new(graspgraph_interaction::GoAheadUser::default()),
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
    let report = episode(
        &args.episode,
        Some(request),
        Box::new(TerminalConfirmer),
        Box::new(TerminalUser),
    )?;
    Ok(summarise(&report)?)
}

fn episode(
    args: &EpisodeArgs,
    request: Option<String>,
    confirmer: Box<dyn Confirmer>,
    user: Box<dyn User>,
) -> anyhow::Result<EpisodeReport> {
    let mut scenario = Scenario::resolve(&args.scenario)?;
    if let Some(initial_graph) = args.initial_graph.override_of_scenario() {
        scenario.initial_graph = initial_graph;
    }
    let setup = args.models.resolve()?;
    let budgets = Budgets {
        max_wall_s: args.max_wall_s.unwrap_or(Budgets::default().max_wall_s),
        ..Budgets::default()
    };
    // The run's deadline reaches into every model call, so that one that never answers cannot
    // hold the run past its budget.
    let deadline = Instant::now() + Duration::from_secs_f64(budgets.max_wall_s);
    let recording = Recording::new(Some(&args.out))?.with_deadline(deadline);
    let driver = Driver::Model {
        interaction: setup.interaction(&recording)?,
        planner: setup.planner(&recording)?,
    };
    let mut spec = EpisodeSpec::new(scenario, args.seed);
    spec.configuration = args.configuration;
    spec.request = request;
    spec.obstacles = args.obstacles.into();
    spec.vlm = setup.vlm(&recording)?;
    spec.confirmer = confirmer;
    spec.user = user;
    spec.out_dir = Some(args.out.clone());
    spec.budgets = budgets;
    let report = run_episode(spec, driver)?;
    let usage = recording.usage.snapshot();
    let json = json!({
        "scenario": report.scenario,
        "configuration": report.configuration,
        "seed": report.seed,
        "request": report.request,
        "completed": report.completed,
        "goal_met": report.goal_met,
        "unmet": report.unmet,
        "initial_graph": report.initial_graph,
        "graph_generation": report.graph_generation,
        "scene_graph_correct": report.scene_graph_correct,
        "scene_graph_errors": report.scene_graph_errors,
        "ending": report.ending,
        "final_message": report.final_message,
        "tool_calls": report.tool_calls,
        "usage": usage,
        "wall_s": report.wall_s,
    });
    let path = args.out.join("report.json");
    let text = serde_json::to_string_pretty(&json)? + "\n";
    std::fs::write(&path, graspgraph_providers::scrub_secrets(&text).as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!("wrote {}", path.display());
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
    print!("{prompt}");
    std::io::stdout().flush()?;
    let mut line = String::new();
    let n = std::io::stdin().lock().read_line(&mut line)?;
    Ok((n > 0)
        .then(|| line.trim().to_string())
        .filter(|l| !l.is_empty()))
}

/// Shows the plan and asks y/N on the terminal; no answer (end of input) declines.
struct TerminalConfirmer;

impl Confirmer for TerminalConfirmer {
    fn confirm(&mut self, plan: &str) -> bool {
        // A closed terminal declines, as end of input does.
        if out!("robot: this is the plan:\n{plan}").is_err() {
            return false;
        }
        matches!(read_line("execute it? [y/N] "), Ok(Some(a)) if a.eq_ignore_ascii_case("y") || a.eq_ignore_ascii_case("yes"))
    }
}

/// A person at the terminal.
struct TerminalUser;

impl User for TerminalUser {
    fn reply(&mut self, assistant_text: &str) -> Option<String> {
        out!("robot: {assistant_text}").ok()?;
        read_line("you: ").ok().flatten()
    }
}
