//! `graspgraph bench ...`: the benchmarks, single-threaded, on fixed seeded problem sets.

use std::process::ExitCode;

use clap::{Args, Subcommand};
use graspgraph_bench::{motion, perception, render};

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
    /// Perception: the scan pipeline on a seeded Exp. III-A scene at Zivid 2 resolution (time
    /// per view and per stage, centroid error against ground truth).
    Perception {
        /// Print one JSON object: points_per_view, views, ms_per_view {median}, stages_ms,
        /// centroid_error_mm {mean, max}.
        #[arg(long)]
        json: bool,
        /// Also write each view's cloud and the fused cloud as PLY files into this folder.
        #[arg(long, value_name = "DIR")]
        export_ply: Option<std::path::PathBuf>,
    },
    /// Rendering: RGB + depth + segmentation frames at Zivid 2 resolution (1944×1200) of a
    /// 20-body tabletop scene (ms per frame; the bar is 30 ms in a release build).
    Render {
        /// Print one JSON object: bodies, width, height, frames, threads, ms_per_frame
        /// {median, min, max}.
        #[arg(long)]
        json: bool,
        /// Frames to render.
        #[arg(long, default_value_t = render::FRAMES)]
        frames: usize,
    },
    /// The paper's Table I: every experiment over seeded trials, scored with PF, TCR and SGH;
    /// writes results.json, results.csv, table.md and table.png into --out.
    Paper(Box<PaperArgs>),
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
        BenchCommand::Perception { json, export_ply } => {
            let figures = perception::measure(perception::REPEATS, export_ply.as_deref())?;
            if json {
                println!("{}", serde_json::to_string(&figures)?);
            } else {
                for line in perception::summary(&figures) {
                    println!("{line}");
                }
            }
        }
        BenchCommand::Render { json, frames } => {
            let figures = render::measure(frames)?;
            if json {
                println!("{}", serde_json::to_string(&figures)?);
            } else {
                for line in render::summary(&figures) {
                    println!("{line}");
                }
    }
    Ok(ExitCode::SUCCESS)
}
