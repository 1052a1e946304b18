//! `graspgraph bench ...`: the benchmarks, single-threaded, on fixed seeded problem sets.

use std::process::ExitCode;

use clap::{Args, Subcommand};
use graspgraph_bench::motion;

/// Arguments of `graspgraph bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: BenchCommand,
}

/// The benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Motion planning: 500 seeded tabletop pick-and-place problems in clutter (success rate and
    /// plan time including time parameterisation; also the paper's static mode without --json).
    Motion {
        /// Print one JSON object: problems, success_rate, plan_ms {median, p95, max}, threads.
        #[arg(long)]
        json: bool,
    },
}

/// Runs the chosen benchmark and prints its figures.
pub fn run(args: BenchArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        BenchCommand::Motion { json } => {
            let problems = motion::standard_problems();
            if json {
                println!("{}", serde_json::to_string(&motion::measure(&problems))?);
            } else {
                for line in motion::summary(&problems) {
                    println!("{line}");
                }
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
