//! `graspgraph scenario ...`: list the embedded scenarios (the paper's ten experiments), show one,
//! validate a scenario file.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};
use graspgraph_harness::episode::check_reference_plans;
use graspgraph_sim::scenario::{InitialGraph, Scenario};

/// Arguments of `graspgraph scenario`.
#[derive(Debug, Args)]
pub struct ScenarioArgs {
    #[command(subcommand)]
    command: ScenarioCommand,
}

/// The scenario subcommands.
#[derive(Debug, Subcommand)]
enum ScenarioCommand {
    /// One line per embedded scenario: its id and title.
    #[command(after_help = "Example:\n  graspgraph scenario list | head -3")]
    List,
    /// Everything a scenario holds: tools, requests, goal, bodies, vantage points, reference plan
    /// and the initial scene graph of one trial.
    #[command(after_help = "Example:\n  graspgraph scenario show exp3b --seed 1")]
    Show {
        /// An embedded id (exp1a ... exp3c) or a path to a scenario file.
        scenario: String,
        /// Configuration name (Tower of Hanoi start/end variants); the first when left out.
        #[arg(long)]
        configuration: Option<String>,
        /// Seed of the trial's layout; the file's nominal layout when left out.
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Checks a scenario file (or an embedded id) completely; exit status 1 when it is invalid.
    #[command(
        after_help = "Example:\n  graspgraph scenario validate crates/sim/scenarios/exp1a.toml"
    )]
    Validate {
        /// Path to a scenario file, or an embedded id.
        file: PathBuf,
    },
}

/// Runs the chosen subcommand.
pub fn run(args: ScenarioArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        ScenarioCommand::List => {
            for scenario in Scenario::all_embedded()? {
                out!("{}\t{}", scenario.id, scenario.title)?;
            }
        }
        ScenarioCommand::Show {
            scenario,
            configuration,
            seed,
        } => {
            let (scenario, trial) = load_trial(&scenario, configuration.as_deref(), seed)?;
            out!("{}: {}", scenario.id, scenario.title)?;
            if !scenario.description.is_empty() {
                out!("{}", scenario.description)?;
            }
            let names: Vec<&str> = scenario
                .configurations
                .iter()
                .map(|c| c.name.as_str())
                .collect();
            out!(
                "configurations: {} (showing {})",
                names.join(", "),
                trial.configuration
            )?;
            out!("tools: {}", trial.tools.names())?;
            out!("requests:")?;
            for r in &trial.requests {
                out!("  - {r}")?;
            }
            out!("goal: {}", serde_json::to_string(&trial.goal)?)?;
            out!("bodies:")?;
            for body in trial.world.bodies() {
                let c = trial
                    .world
                    .centroid(&body.name)
                    .map_or([f64::NAN; 3], |c| [c.x, c.y, c.z]);
                let rest = match trial.world.support(&body.name) {
                    Some(s) => serde_json::to_string(s)?,
                    None => "held".to_string(),
                };
                out!(
                    "  {:<20} {:<10} at [{:.3}, {:.3}, {:.3}] on {rest}",
                    body.name,
                    body.category,
                    c[0],
                    c[1],
                    c[2]
                )?;
            }
            out!("vantage points:")?;
            for v in &trial.vantage_points {
                out!(
                    "  {:<8} camera {:?} looking at {:?}",
                    v.name,
                    v.camera_position,
                    v.look_at
                )?;
            }
            out!("reference plan:")?;
            for (k, call) in trial.reference_plan.iter().enumerate() {
                out!(
                    "  {:>2}. {}({})",
                    k + 1,
                    call.tool,
                    serde_json::Value::Object(call.arguments.clone())
                )?;
            }
            out!(
                "initial scene graph ({}):",
                match trial.initial_graph {
                    InitialGraph::Given => "given to the agent",
                    InitialGraph::Generated =>
                        "the models write it from the camera; this is the reference it is scored against",
                }
            )?;
            out!("{}", trial.scene_graph.to_json_pretty())?;
        }
        ScenarioCommand::Validate { file } => {
            let text = file.to_string_lossy();
            let checked = Scenario::resolve(&text)
                .and_then(|s| s.validate().map(|()| s))
                .map_err(|e| e.to_string())
                .and_then(|s| check_reference_plans(&s).map(|()| s));
            match checked {
                Ok(s) => out!(
                    "ok: {} ({} configuration{})",
                    s.id,
                    s.configurations.len(),
                    if s.configurations.len() == 1 { "" } else { "s" }
                )?,
                Err(error) => {
                    note!("invalid: {error}");
                    return Ok(ExitCode::from(1));
                }
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The scenario named by an id or a path, laid out in its configuration `configuration` (the
/// first when `None`) with `seed`, or at its nominal positions without one.
pub fn load_trial(
    id_or_path: &str,
    configuration: Option<&str>,
    seed: Option<u64>,
) -> anyhow::Result<(Scenario, graspgraph_sim::scenario::Trial)> {
    let scenario = Scenario::resolve(id_or_path)?;
    let index = configuration_index(&scenario, configuration)?;
    let trial = match seed {
        Some(seed) => scenario.trial(index, seed)?,
        None => scenario.nominal(index)?,
    };
    Ok((scenario, trial))
}

/// Index of the configuration named `name`, or 0 when none is named.
fn configuration_index(scenario: &Scenario, name: Option<&str>) -> anyhow::Result<usize> {
    let Some(name) = name else { return Ok(0) };
    scenario
        .configurations
        .iter()
        .position(|c| c.name == name)
        .ok_or_else(|| {
            let known: Vec<&str> = scenario
                .configurations
                .iter()
                .map(|c| c.name.as_str())
                .collect();
            anyhow::anyhow!(
                "scenario {} has no configuration '{name}'; it has {}",
                scenario.id,
                known.join(", ")
            )
        })
}
