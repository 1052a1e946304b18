//! `graspgraph graph ...`: scene-graph files in the paper's JSON format.
//!
//! Exit status: 0 on success, 1 when `validate` finds the graph invalid (one error per line on
//! stderr, each starting with the node it is about), 2 when a file cannot be read or is not a
//! valid graph for the other commands.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, Subcommand};
use graspgraph_scene_graph::{EdgesKey, SceneGraph, SceneGraphError, diff};

/// Arguments of `graspgraph graph`.
#[derive(Debug, Args)]
pub struct GraphArgs {
    #[command(subcommand)]
    command: GraphCommand,
}

#[derive(Debug, Subcommand)]
enum GraphCommand {
    /// Check a scene graph file; prints every problem, one per line, naming the node.
    Validate {
        /// Scene graph in the paper's JSON format.
        file: PathBuf,
    },
    /// Print the containment tree with coordinates (metres, robot base frame).
    Show {
        /// Scene graph in the paper's JSON format.
        file: PathBuf,
        /// Print the compact text form that models read instead of the tree.
        #[arg(long)]
        compact: bool,
    },
    /// Print the changes from graph A to graph B, one per line (`orange: table -> large_box`).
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
    Dot {
        /// Scene graph in the paper's JSON format.
        file: PathBuf,
    },
    /// Print NetworkX node-link JSON (`networkx.node_link_graph(json.load(f))`).
    Networkx {
        /// Scene graph in the paper's JSON format.
        file: PathBuf,
        /// List edges under "links", as NetworkX up to 3.5 expects, instead of "edges" (3.6+).
        #[arg(long)]
        links: bool,
    },
}

/// Runs `graspgraph graph ...`.
pub fn run(args: GraphArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        GraphCommand::Validate { file } => validate(&file),
        GraphCommand::Show { file, compact } => {
            let graph = load(&file)?;
            if compact {
                print!("{}", graph.to_compact_text());
            } else {
                print!("{}", graph.to_tree_text());
            }
            Ok(ExitCode::SUCCESS)
        }
        GraphCommand::Diff { a, b, tolerance_m } => {
            anyhow::ensure!(
                tolerance_m.is_finite() && tolerance_m >= 0.0,
                "--tolerance-m must be a non-negative number of metres"
            );
            for change in diff(&load(&a)?, &load(&b)?, tolerance_m) {
                println!("{change}");
            }
            Ok(ExitCode::SUCCESS)
        }
        GraphCommand::Dot { file } => {
            print!("{}", load(&file)?.to_dot());
            Ok(ExitCode::SUCCESS)
        }
        GraphCommand::Networkx { file, links } => {
            let key = if links {
                EdgesKey::Links
            } else {
                EdgesKey::Edges
            };
            let data = load(&file)?.to_networkx_json(key);
            println!("{}", serde_json::to_string_pretty(&data)?);
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn validate(file: &Path) -> anyhow::Result<ExitCode> {
    match SceneGraph::load(file) {
        Ok(graph) => {
            println!("{}: valid, {} nodes", file.display(), graph.node_count());
            Ok(ExitCode::SUCCESS)
        }
        Err(SceneGraphError::Io { path, source }) => {
            Err(source).with_context(|| format!("cannot read {}", path.display()))
        }
        Err(SceneGraphError::Invalid(errors)) => {
            for error in &errors.0 {
                eprintln!("{error}");
            }
            Ok(ExitCode::from(1))
        }
        Err(other) => {
            eprintln!("{other}");
            Ok(ExitCode::from(1))
        }
    }
}

fn load(file: &Path) -> anyhow::Result<SceneGraph> {
    SceneGraph::load(file)
        .with_context(|| format!("{} is not a usable scene graph", file.display()))
}
