//! The `graspgraph` command line.
//!
//! One subcommand group per concern, each in its own module `src/<group>.rs` with an `Args`
//! struct (clap derive) and `pub fn run(args) -> anyhow::Result<ExitCode>`. To add a group:
//! write the module, add `mod <group>;`, one variant to [`Command`] and one arm to `main`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// `println!` that hands back the write error instead of panicking: output piped into a reader
/// that stops early (`| head`) ends the command quietly (see `main`). The line passes the
/// secrets scrubber.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let line = format!($($arg)*);
        writeln!(std::io::stdout().lock(), "{}", graspgraph_providers::scrub_secrets(&line))
    }};
}

mod bench;
mod graph;
mod models;
mod run;
mod scenario;
mod sim;

/// graspgraph: language-to-action robotic manipulation through scene graphs.
#[derive(Debug, Parser)]
#[command(name = "graspgraph", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommand groups.
#[derive(Debug, Subcommand)]
enum Command {
    /// Scene-graph files: validate, show, diff, export.
    Graph(graph::GraphArgs),
    /// Benchmarks: motion planning, rendering, perception, the paper's Table I.
    Bench(bench::BenchArgs),
    /// Scenarios (the paper's ten experiments): list, show, validate.
    Scenario(scenario::ScenarioArgs),
    /// The simulator: render a scenario's scene.
    Sim(sim::SimArgs),
    /// Execute a request on the simulator: plan, confirm, act, report.
    Run(run::RunArgs),
    /// A dialogue with the robot on stdin/stdout.
    Chat(run::ChatArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Graph(args) => graph::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Scenario(args) => scenario::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Run(args) => run::run(args),
        Command::Chat(args) => run::chat(args),
    };
    result.unwrap_or_else(|error| {
        // The reader of our output went away: nothing is wrong with the command.
        let broken_pipe = error
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe);
        if broken_pipe {
            return ExitCode::SUCCESS;
        }
        let message = format!("{error:#}");
        eprintln!("error: {}", graspgraph_providers::scrub_secrets(&message));
        ExitCode::from(2)
    })
}
