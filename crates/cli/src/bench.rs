//! `graspgraph bench ...`: the benchmarks, single-threaded, on fixed seeded problem sets.

use std::process::ExitCode;

use crate::robot::RobotChoice;
use crate::route::{ExecutorChoice, PlannerChoice, Route};
use clap::{Args, Subcommand};
use graspgraph_bench::paper::{self, GoalMode, Planning, RouteName, SuiteSettings, TrialModels};
use graspgraph_bench::{apriltags, motion, perception, planner, render};
use graspgraph_harness::backend::RobotLink;
use graspgraph_harness::episode::GoalSource;
use graspgraph_harness::episode::PerceptionMode;
use graspgraph_interaction::Budgets;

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
    #[command(after_help = "Example:\n  graspgraph bench motion --json")]
    Motion {
        /// Print one JSON object: problems, success_rate, plan_ms {median, p95, max}, threads.
        #[arg(long)]
        json: bool,
    },
    /// Perception: the scan pipeline on a seeded Exp. III-A scene at Zivid 2 resolution (time
    /// per view and per stage, centroid error against ground truth).
    #[command(after_help = "Example:\n  graspgraph bench perception --export-ply out/clouds")]
    Perception {
        /// Print one JSON object: points_per_view, views, ms_per_view {median}, stages_ms,
        /// whole_views_ms_per_view {median}, whole_views_voxels, whole_views_clusters,
        /// centroid_error_mm {mean, max}.
        #[arg(long)]
        json: bool,
        /// Also write each view's cloud and the fused cloud as PLY files into this folder.
        #[arg(long, value_name = "DIR")]
        export_ply: Option<std::path::PathBuf>,
    },
    /// AprilTags: tag36h11 detection on top views of seeded Exp. II-B layouts at Zivid 2
    /// resolution, on one thread (grey conversion and detection timed apart, tags found).
    #[command(after_help = "Example:\n  graspgraph bench apriltags --export out/tags")]
    Apriltags {
        /// Print one JSON object: width, height, layouts, detections, grey_ms, detect_ms,
        /// total_ms (medians), tags_in_view, tags_found.
        #[arg(long)]
        json: bool,
        /// Also write each layout's grey image as a PNG file into this folder.
        #[arg(long, value_name = "DIR")]
        export: Option<std::path::PathBuf>,
    },
    /// Rendering: RGB + depth + segmentation frames at Zivid 2 resolution (1944×1200) of a
    /// 20-body tabletop scene (ms per frame; the bar is 30 ms in a release build).
    #[command(after_help = "Example:\n  graspgraph bench render --frames 20 --json")]
    Render {
        /// Print one JSON object: bodies, width, height, frames, threads, ms_per_frame
        /// {median, min, max}.
        #[arg(long)]
        json: bool,
        /// Frames to render.
        #[arg(long, default_value_t = render::FRAMES)]
        frames: usize,
    },
    /// Symbolic planner: every paper scene and a generated 15-object sort-into-boxes scene,
    /// planned from the scenario's goal on one thread (plan length, motions, time per scene;
    /// budgets: 100 ms per paper scene, 1 s for the sort).
    #[command(after_help = "Example:\n  graspgraph bench planner --json")]
    Planner {
        /// Print one JSON object: scenes [{scene, planned, steps, motions, expansions, ms,
        /// error}], paper_max_ms, sort_ms.
        #[arg(long)]
        json: bool,
    },
    /// The paper's Table I: every experiment over seeded trials, scored with PF, TCR and SGH;
    /// writes results.json, results.csv, table.md and table.png into --out.
    #[command(
        after_help = "Example:\n  graspgraph bench paper --planner oracle --trials 2 --out out/paper"
    )]
    Paper(Box<PaperArgs>),
    /// Kill trials: runs on the simulator killed at seeded random moments (SIGKILL and SIGTERM
    /// alternately); every file left must be valid, a SIGTERM must end the run `interrupted`,
    /// and `run --resume` must complete the task.
    #[command(after_help = "Example:
  graspgraph bench kill --trials 100 --out out/kill")]
    Kill(Box<crate::kill::KillArgs>),
}

/// Runs the chosen benchmark and prints its figures.
pub fn run(args: BenchArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        BenchCommand::Motion { json } => {
            let problems = motion::standard_problems();
            if json {
                out!("{}", serde_json::to_string(&motion::measure(&problems))?)?;
            } else {
                for line in motion::summary(&problems) {
                    out!("{line}")?;
                }
            }
        }
        BenchCommand::Perception { json, export_ply } => {
            let figures = perception::measure(perception::REPEATS, export_ply.as_deref())?;
            if json {
                out!("{}", serde_json::to_string(&figures)?)?;
            } else {
                for line in perception::summary(&figures) {
                    out!("{line}")?;
                }
            }
        }
        BenchCommand::Apriltags { json, export } => {
            let figures = apriltags::measure(export.as_deref())?;
            if json {
                out!("{}", serde_json::to_string(&figures)?)?;
            } else {
                for line in apriltags::summary(&figures) {
                    out!("{line}")?;
                }
            }
        }
        BenchCommand::Render { json, frames } => {
            let figures = render::measure(frames)?;
            if json {
                out!("{}", serde_json::to_string(&figures)?)?;
            } else {
                for line in render::summary(&figures) {
                    out!("{line}")?;
                }
            }
        }
        BenchCommand::Planner { json } => {
            let figures = planner::measure()?;
            if json {
                out!("{}", serde_json::to_string(&figures)?)?;
            } else {
                for line in planner::summary(&figures) {
                    out!("{line}")?;
                }
            }
        }
        BenchCommand::Paper(args) => run_paper(&args)?,
        BenchCommand::Kill(args) => return crate::kill::run(&args),
    }
    Ok(ExitCode::SUCCESS)
}

/// Who plans in `graspgraph bench paper`.
/// Where the symbolic planner's goal comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GoalChoice {
    /// The scenario's own goal: judges planning apart from translating the request.
    Oracle,
}

/// What the scan tool localises with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum PerceptionChoice {
    /// The perception layer: the VLM's boxes lifted through depth into fused point clouds.
    Vlm,
    /// Ground-truth centroids from the simulator under the camera's rules: measures the other
    /// layers alone.
    Oracle,
}

/// Arguments of `graspgraph bench paper`.
#[derive(Debug, clap::Args)]
pub struct PaperArgs {
    /// Experiments, comma-separated (default: all ten), e.g. exp1a,exp3b.
    #[arg(long, value_delimiter = ',')]
    experiments: Vec<String>,
    /// Trials per experiment (default: the paper's: 10 for exp1a, 20 for exp3b, 5 for the rest).
    #[arg(long)]
    trials: Option<usize>,
    /// Seed of the suite; trial i of experiment e is seeded from (seed, e, i).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Trials run at once (default: the number of CPUs); results do not depend on it.
    #[arg(long)]
    jobs: Option<usize>,
    /// Who plans (default: symbolic with the embedded local model, llm with endpoint models;
    /// or the config's `[route]`).
    #[arg(long, value_enum)]
    planner: Option<PlannerChoice>,
    /// Who runs the plans (default: code for the symbolic and oracle planners, the interaction
    /// model for llm; or the config's `[route]`).
    #[arg(long, value_enum)]
    executor: Option<ExecutorChoice>,
    /// Where the symbolic planner's goal comes from (default: each trial's request, read as a
    /// goal with the planner model's help).
    #[arg(long, value_enum)]
    goal: Option<GoalChoice>,
    /// Which robot each trial drives: its simulator in process, or the same simulator served
    /// over ROS 2 in process (under the config's `[robot.ros2]` names, one DDS domain per trial
    /// at once) and driven through the ROS 2 backend.
    #[arg(long, value_enum, default_value_t = RobotChoice::Sim)]
    robot: RobotChoice,
    #[command(flatten)]
    obstacles: crate::run::ObstacleArgs,
    /// What the scan tool localises with.
    #[arg(long, value_enum, default_value_t = PerceptionChoice::Vlm)]
    perception: PerceptionChoice,
    /// Where each trial's initial scene graph comes from (the oracle planner is always given
    /// the scenario's graph: its plan names the scenario's nodes).
    #[arg(long, value_enum, default_value_t = crate::run::InitialGraphChoice::Scenario)]
    initial_graph: crate::run::InitialGraphChoice,
    /// Wall-clock budget of each trial's run in seconds; a run that spends it ends as
    /// `budget_spent` (default: 900).
    #[arg(long, value_name = "SECONDS")]
    max_wall_s: Option<f64>,
    /// Print one JSON object: {"experiments": {id: {trials, pf, tcr, sgh, collisions,
    /// generated_graphs}}, "wall_s"} (generated_graphs: the share of right generated initial
    /// graphs, or null).
    #[arg(long)]
    json: bool,
    /// Output folder (per-trial transcripts go to DIR/trials/).
    #[arg(long, value_name = "DIR")]
    out: std::path::PathBuf,
    #[command(flatten)]
    models: crate::models::ModelArgs,
}

fn run_paper(args: &PaperArgs) -> anyhow::Result<()> {
    use std::io::IsTerminal;
    let setup = args.models.resolve()?;
    let robot = match args.robot {
        RobotChoice::Sim => RobotLink::Simulator,
        RobotChoice::Ros2 => {
            setup.robot.ros2.validate()?;
            RobotLink::SimulatorOverRos2(setup.robot.ros2.clone())
        }
    };
    let settings = SuiteSettings {
        experiments: if args.experiments.is_empty() {
            SuiteSettings::paper().experiments
        } else {
            args.experiments.clone()
        },
        trials: args.trials,
        seed: args.seed,
        jobs: args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        obstacles: args.obstacles.obstacles(),
        robot,
        perception: match args.perception {
            PerceptionChoice::Vlm => PerceptionMode::Vlm,
            PerceptionChoice::Oracle => PerceptionMode::Oracle,
        },
        initial_graph: args.initial_graph.override_of_scenario(),
        budgets: Budgets {
            max_wall_s: args.max_wall_s.unwrap_or(Budgets::default().max_wall_s),
            ..Budgets::default()
        },
        progress: std::io::stderr().is_terminal(),
    };
    let route = Route::resolve(args.planner, args.executor, &setup);
    let goal = match (route.planner, args.goal) {
        (PlannerChoice::Symbolic, goal) => goal,
        (_, Some(_)) => anyhow::bail!("--goal applies to --planner symbolic only"),
        (_, None) => None,
    };
    // One trial's models, recorded into its own folder, driving the episode by `route`.
    let make = |key: &paper::TrialKey| -> Result<TrialModels, String> {
        let dir = args
            .out
            .join("trials")
            .join(format!("{}-{:02}", key.experiment, key.index));
        let models = || -> anyhow::Result<TrialModels> {
            let recording = crate::models::Recording::new(Some(&dir))?;
            let goal = goal.map(|GoalChoice::Oracle| GoalSource::Oracle);
            Ok(TrialModels {
                driver: route.driver(goal, &setup, &recording)?,
                vlm: setup.vlm(&recording)?,
                usage: Some(recording.usage.clone()),
            })
        };
        models().map_err(|e| format!("{e:#}"))
    };
    let planning = match (route.planner, goal, route.executor) {
        // Model-free: nothing to load per trial.
        (PlannerChoice::Oracle, _, ExecutorChoice::Code) if setup.vlm.is_none() => Planning::Oracle,
        (PlannerChoice::Symbolic, Some(GoalChoice::Oracle), ExecutorChoice::Code)
            if setup.vlm.is_none() =>
        {
            Planning::Symbolic {
                goal: GoalMode::Oracle,
            }
        }
        (planner, goal, executor) => Planning::Made {
            route: RouteName {
                planner: match planner {
                    PlannerChoice::Llm => "llm",
                    PlannerChoice::Symbolic => "symbolic",
                    PlannerChoice::Oracle => "oracle",
                },
                goal: match (planner, goal) {
                    (PlannerChoice::Symbolic, Some(GoalChoice::Oracle)) => Some("oracle"),
                    (PlannerChoice::Symbolic, None) => Some("request"),
                    _ => None,
                },
                executor: match executor {
                    ExecutorChoice::Model => "model",
                    ExecutorChoice::Code => "code",
                },
            },
            make: &make,
        },
    };
    let results = paper::run_suite(&settings, &planning)?;
    paper::write_outputs(&results, &args.out)?;
    if args.json {
        out!("{}", paper::summary_json(&results))?;
    } else {
        out_text!(paper::table_markdown(&results))?;
    }
    note!("wrote {}", args.out.display());
    Ok(())
}
