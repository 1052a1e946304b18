//! `graspgraph graph ...`: scene-graph files in the paper's JSON format, and `generate`, where
//! the models write a scenario's initial scene graph.
//!
//! Exit status: 0 on success, 1 when `validate` finds the graph invalid (one error per line on
//! stderr, each starting with the node it is about) or `generate` gets no valid graph from the
//! model, 2 when a file cannot be read or is not a valid graph for the other commands.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use clap::{Args, Subcommand};
use graspgraph_execution::{Executor, RobotModel};
use graspgraph_harness::episode::simulator_vlm;
use graspgraph_harness::score::score_generated;
use graspgraph_interaction::{
    GenerateError, GenerateOptions, GeneratedGraph, Obstacles, RobotCell, generate_scene_graph,
};
use graspgraph_perception::ObstacleConfig;
use graspgraph_scene_graph::{EdgesKey, SceneGraph, SceneGraphError, diff};
use graspgraph_sim::scenario::{Scenario, Trial};

use crate::models::{ModelArgs, Recording};
use crate::progress::Status;

/// Arguments of `graspgraph graph`.
#[derive(Debug, Args)]
pub struct GraphArgs {
    #[command(subcommand)]
    command: GraphCommand,
}

#[derive(Debug, Subcommand)]
enum GraphCommand {
    /// Check a scene graph file; prints every problem, one per line, naming the node.
    #[command(
        after_help = "Example:\n  graspgraph graph validate crates/scene_graph/tests/fixtures/exp_3a_initial.json"
    )]
    Validate {
        /// Scene graph in the paper's JSON format.
        file: PathBuf,
    },
    /// Print the containment tree with coordinates (metres, robot base frame).
    #[command(
        after_help = "Example:\n  graspgraph graph show --compact crates/scene_graph/tests/fixtures/exp_3a_final.json"
    )]
    Show {
        /// Scene graph in the paper's JSON format.
        file: PathBuf,
        /// Print the compact text form that models read instead of the tree.
        #[arg(long)]
        compact: bool,
    },
    /// Print the changes from graph A to graph B, one per line (`orange: table -> large_box`).
    #[command(
        after_help = "Example:\n  graspgraph graph diff crates/scene_graph/tests/fixtures/exp_3a_initial.json crates/scene_graph/tests/fixtures/exp_3a_final.json"
    )]
    Diff {
        /// The graph before.
        a: PathBuf,
        /// The graph after.
        b: PathBuf,
        /// Coordinate changes up to this distance are ignored, in metres.
        #[arg(long, default_value_t = 0.001)]
        tolerance_m: f64,
    },
    /// Print the graph as Graphviz DOT (`| dot -Tsvg > graph.svg`).
    #[command(
        after_help = "Example:\n  graspgraph graph dot crates/scene_graph/tests/fixtures/exp_3a_initial.json | dot -Tsvg > graph.svg"
    )]
    Dot {
        /// Scene graph in the paper's JSON format.
        file: PathBuf,
    },
    /// Let the models write a scenario's initial scene graph: the VLM lists what the camera sees
    /// from the top view, the LLM writes the nodes, a scan measures the coordinates.
    #[command(
        after_help = "Example:\n  graspgraph graph generate --scenario exp1a --out out/generated.json --run-dir out/generate"
    )]
    Generate(Box<GenerateArgs>),
    /// Print NetworkX node-link JSON (`networkx.node_link_graph(json.load(f))`).
    #[command(
        after_help = "Example:\n  graspgraph graph networkx --links crates/scene_graph/tests/fixtures/exp_3a_initial.json > graph.json"
    )]
    Networkx {
        /// Scene graph in the paper's JSON format.
        file: PathBuf,
        /// List edges under "links", as NetworkX up to 3.5 expects, instead of "edges" (3.6+).
        #[arg(long)]
        links: bool,
    },
}

/// Arguments of `graspgraph graph generate`.
#[derive(Debug, Args)]
struct GenerateArgs {
    /// Scenario id (see `graspgraph scenario list`) or path to a scenario file.
    #[arg(long)]
    scenario: String,
    /// Seed of the layout and the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the generated graph (the paper's JSON format).
    #[arg(long)]
    out: PathBuf,
    /// A folder for the record of the run: `transcript.jsonl` (every model exchange) and the
    /// annotated camera images.
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// The models: the interaction model writes the graph, the VLM looks.
    #[command(flatten)]
    models: ModelArgs,
}

/// Runs `graspgraph graph ...`.
pub fn run(args: GraphArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        GraphCommand::Validate { file } => validate(&file),
        GraphCommand::Show { file, compact } => {
            let graph = load(&file)?;
            if compact {
                out_text!(graph.to_compact_text())?;
            } else {
                out_text!(graph.to_tree_text())?;
            }
            Ok(ExitCode::SUCCESS)
        }
        GraphCommand::Diff { a, b, tolerance_m } => {
            anyhow::ensure!(
                tolerance_m.is_finite() && tolerance_m >= 0.0,
                "--tolerance-m must be a non-negative number of metres"
            );
            for change in diff(&load(&a)?, &load(&b)?, tolerance_m) {
                out!("{change}")?;
            }
            Ok(ExitCode::SUCCESS)
        }
        GraphCommand::Generate(args) => generate(&args),
        GraphCommand::Dot { file } => {
            out_text!(load(&file)?.to_dot())?;
            Ok(ExitCode::SUCCESS)
        }
        GraphCommand::Networkx { file, links } => {
            let key = if links {
                EdgesKey::Links
            } else {
                EdgesKey::Edges
            };
            let data = load(&file)?.to_networkx_json(key);
            out!("{}", serde_json::to_string_pretty(&data)?)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn validate(file: &Path) -> anyhow::Result<ExitCode> {
    match SceneGraph::load(file) {
        Ok(graph) => {
            out!("{}: valid, {} nodes", file.display(), graph.node_count())?;
            Ok(ExitCode::SUCCESS)
        }
        Err(SceneGraphError::Io { path, source }) => {
            Err(source).with_context(|| format!("cannot read {}", path.display()))
        }
        Err(SceneGraphError::Invalid(errors)) => {
            for error in &errors.0 {
                note!("{error}");
            }
            Ok(ExitCode::from(1))
        }
        Err(other) => {
            note!("{other}");
            Ok(ExitCode::from(1))
        }
    }
}

fn generate(args: &GenerateArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let scenario = Scenario::resolve(&args.scenario)?;
    let trial = scenario.trial(0, args.seed)?;
    let setup = args.models.resolve()?;
    let recording = Recording::new(args.run_dir.as_deref())?.reporting_to(Status::new());
    let mut model = setup.interaction(&recording)?;
    let mut vlm = setup
        .vlm(&recording)?
        .unwrap_or_else(|| Box::new(simulator_vlm(&trial.world)));
    let mut executor = Executor::new(RobotModel::ur10e());
    executor.config.planner.seed = args.seed;
    let mut cell = RobotCell::new(
        Box::new(trial.robot(args.seed)),
        executor,
        trial.vantage_points.clone(),
        // As a real robot: the moves between vantage points avoid what the camera has seen.
        Obstacles::Perceived(ObstacleConfig::default()),
    );
    let mut options = GenerateOptions::default();
    options.perception.annotations = args.run_dir.as_ref().map(|d| d.join("images"));
    let generated = match generate_scene_graph(&mut cell, &mut vlm, &mut model, &options) {
        Ok(generated) => generated,
        Err(GenerateError::Invalid {
            attempts,
            defects,
            answer,
        }) => {
            note!(
                "the model ({}) gave no valid scene graph in {attempts} answer(s); its last answer:\n{answer}\nits problems:",
                model.name()
            );
            for defect in &defects {
                note!("  {defect}");
            }
            note!("{:.1} s", started.elapsed().as_secs_f64());
            return Ok(ExitCode::from(1));
        }
        Err(other) => return Err(other.into()),
    };
    generated
        .graph
        .save(&args.out)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    print_generated(&trial, &generated, &model.name())?;
    for (layer, usage) in recording.usage.snapshot() {
        out!(
            "{layer} model: {} call(s), {} prompt + {} completion tokens, {:.1} s",
            usage.calls,
            usage.prompt_tokens,
            usage.completion_tokens,
            usage.seconds
        )?;
    }
    out!(
        "wrote {} ({} nodes) in {:.1} s",
        args.out.display(),
        generated.graph.node_count(),
        started.elapsed().as_secs_f64()
    )?;
    Ok(ExitCode::SUCCESS)
}

/// What was seen, localised (with the error against the simulator's ground truth), and how the
/// graph scores against the world (nodes matched to bodies by name or alias).
fn print_generated(trial: &Trial, generated: &GeneratedGraph, model: &str) -> std::io::Result<()> {
    out!(
        "{} (seed {}): the camera saw {} object(s): {}",
        trial.scenario,
        trial.seed,
        generated.seen.len(),
        generated.seen.join(", ")
    )?;
    for (object, other) in &generated.within {
        out!("  seen from above within the outline of {other}: {object}")?;
    }
    out!(
        "scene graph written by {model} in {} answer(s)",
        generated.attempts
    )?;
    for (node, container) in &generated.placed_by_default {
        out!("left in no container by the model, placed in {container}: {node}")?;
    }
    if !generated.left_out.is_empty() {
        out!(
            "seen but left out by the model: {}",
            generated.left_out.join(", ")
        )?;
    }
    let score = score_generated(&generated.graph, &trial.world, &trial.scene_graph);
    out!("localised (base frame, metres; distance to the simulator's ground truth):")?;
    for located in &generated.scan.located {
        let [x, y, z] = located.position;
        let truth = score
            .matched
            .iter()
            .find(|(node, _)| *node == located.name)
            .and_then(|(_, body)| trial.world.centroid(body))
            .map(|c| {
                let error = (graspgraph_types::Point3::from(located.position) - c).norm();
                format!("{:.1} mm", error * 1e3)
            })
            .unwrap_or_else(|| "no such body".into());
        out!("  {:<20} [{x:.3}, {y:.3}, {z:.3}]  {truth}", located.name)?;
    }
    let not_localised = generated.not_localised();
    if !not_localised.is_empty() {
        out!(
            "not localised (coordinates left []): {}",
            not_localised.join(", ")
        )?;
    }
    let listed = |names: &[String]| {
        if names.is_empty() {
            "none".to_string()
        } else {
            names.join(", ")
        }
    };
    out!(
        "against the simulator's ground truth: {} (node recall {:.2}, precision {:.2})",
        if score.correct() { "right" } else { "wrong" },
        score.recall(),
        score.precision()
    )?;
    for (node, body) in score.matched.iter().filter(|(n, b)| n != b) {
        out!("  node {node} stands for body {body}")?;
    }
    out!("  visible bodies with no node: {}", listed(&score.missed))?;
    out!("  nodes for no body: {}", listed(&score.invented))?;
    for error in &score.errors {
        out!("  {error}")?;
    }
    Ok(())
}

fn load(file: &Path) -> anyhow::Result<SceneGraph> {
    SceneGraph::load(file)
        .with_context(|| format!("{} is not a usable scene graph", file.display()))
}
