//! `graspgraph sim ...`: the simulator. `render` writes what the wrist camera sees from one of a
//! scenario's vantage points: `rgb.png`, `depth.png` (colour-mapped for people), `depth.pfm`
//! (metres, for programs; 0 where depth is missing) and `seg.png` (one colour per body), with
//! `seg.json` naming the body of each instance id. `serve --ros2` serves a scenario trial's
//! simulated arm, gripper and camera as a ROS 2 peer until Ctrl-C or SIGTERM, so that
//! `graspgraph run --robot ros2` drives it over the wire as it would a real UR arm.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Subcommand};
use graspgraph_sim::render::{RenderOptions, look_at, render};
use graspgraph_types::{DepthImage, Intrinsics};

use crate::scenario::load_trial;
use graspgraph_ros2::{GroundTruthReport, serve_with_ground_truth};
use graspgraph_sim::robot::SimRobot;
use std::sync::{Arc, Mutex, PoisonError};

/// Arguments of `graspgraph sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    #[command(subcommand)]
    command: SimCommand,
}

/// The simulator subcommands.
#[derive(Debug, Subcommand)]
enum SimCommand {
    /// Serves a scenario trial's simulated arm, gripper and camera over ROS 2 (the UR driver's
    /// FollowJointTrajectory action, /joint_states at 200 Hz, a GripperCommand action, colour,
    /// depth, camera info and the simulator's segmentation on each capture, and a ground-truth
    /// service saying whether the scenario's goal holds) until Ctrl-C or SIGTERM.
    #[command(
        after_help = "Example:\n  graspgraph sim serve --scenario exp1a --ros2\n\nOn one machine, with DDS discovery kept on loopback in a network namespace:\n  sudo unshare -n sh -c 'ip link set lo up multicast on; ip route add 224.0.0.0/4 dev lo;\n    graspgraph sim serve --scenario exp1a --ros2 & server=$!; sleep 2;\n    graspgraph run \"Move the orange between the apple and yarn\" --scenario exp1a --robot ros2 --yes;\n    kill -INT $server; wait'"
    )]
    Serve {
        /// An embedded id (exp1a ... exp3c) or a path to a scenario file.
        #[arg(long)]
        scenario: String,
        /// Serve over ROS 2 (the one transport; required, so that the command says it talks
        /// on the network).
        #[arg(long, required = true)]
        ros2: bool,
        /// Index of the scenario's start/end configuration (as `run --configuration`).
        #[arg(long, default_value_t = 0)]
        configuration: usize,
        /// Seed of the layout and the sensor noise (as `run --seed`: the same seed lays out
        /// the world the run's scene graph describes).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// A TOML file whose `[robot.ros2]` table names the topics, actions, domain and limits
        /// (the run's `--config` with the same table finds them).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
    },
    /// Renders a scenario's initial scene from a vantage point.
    #[command(
        after_help = "Example:\n  graspgraph sim render --scenario exp3a --view top --zivid --out out/render"
    )]
    Render {
        /// An embedded id (exp1a ... exp3c) or a path to a scenario file.
        #[arg(long)]
        scenario: String,
        /// Vantage point name (see `graspgraph scenario show`).
        #[arg(long, default_value = "top")]
        view: String,
        /// Zivid 2 resolution (1944×1200) instead of the small default (486×300).
        #[arg(long)]
        zivid: bool,
        /// Output folder (created when missing).
        #[arg(long)]
        out: PathBuf,
        /// Configuration name; the first when left out.
        #[arg(long)]
        configuration: Option<String>,
        /// Seed of the layout and the depth noise; the nominal layout when left out.
        #[arg(long)]
        seed: Option<u64>,
    },
}

/// Runs the chosen subcommand.
pub fn run(args: SimArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        SimCommand::Serve {
            scenario,
            ros2: _,
            configuration,
            seed,
            config,
        } => serve(&scenario, configuration, seed, config.as_deref()),
        SimCommand::Render {
            scenario,
            view,
            zivid,
            out,
            configuration,
            seed,
        } => {
            let (scenario, trial) = load_trial(&scenario, configuration.as_deref(), seed)?;
            let vantage = trial
                .vantage_points
                .iter()
                .find(|v| v.name == view)
                .with_context(|| {
                    let names: Vec<&str> = trial
                        .vantage_points
                        .iter()
                        .map(|v| v.name.as_str())
                        .collect();
                    format!(
                        "no vantage point '{view}'; this scenario has {}",
                        names.join(", ")
                    )
                })?;
            let intrinsics = if zivid {
                Intrinsics::zivid2()
            } else {
                Intrinsics::small()
            };
            let options = RenderOptions {
                seed: seed.unwrap_or(0),
                ..RenderOptions::default()
            };
            let camera = look_at(vantage.camera_position, vantage.look_at);
            let frame = render(&trial.world, &camera, &intrinsics, &options);
            std::fs::create_dir_all(&out)
                .with_context(|| format!("cannot create {}", out.display()))?;
            frame.rgb.save(out.join("rgb.png"))?;
            depth_colour_map(&frame.depth).save(out.join("depth.png"))?;
            write_pfm(&frame.depth, &out.join("depth.pfm"))?;
            if let Some(seg) = &frame.ground_truth {
                let mut image = image::RgbImage::new(intrinsics.width, intrinsics.height);
                for (pixel, &id) in image.pixels_mut().zip(&seg.ids) {
                    *pixel = image::Rgb(instance_colour(id));
                }
                image.save(out.join("seg.png"))?;
                std::fs::write(
                    out.join("seg.json"),
                    serde_json::to_string_pretty(&seg.labels)?,
                )?;
            }
            out!(
                "{} / {} / {}: wrote rgb.png, depth.png, depth.pfm, seg.png, seg.json to {}",
                scenario.id,
                trial.configuration,
                vantage.name,
                out.display()
            )?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// `sim serve --ros2`: serves until Ctrl-C or SIGTERM, then says whether the goal holds.
fn serve(
    scenario: &str,
    configuration: usize,
    seed: u64,
    config: Option<&Path>,
) -> anyhow::Result<ExitCode> {
    let interruption = crate::interrupt::Interruption::install()?;
    let ros2 = crate::models::robot_config(config)?.ros2;
    let scenario = graspgraph_sim::scenario::Scenario::resolve(scenario)?;
    let trial = scenario.trial(configuration, seed)?;
    let goal = trial.goal.clone();
    let judge = move |sim: &SimRobot| {
        let world = sim.world();
        let unmet: Vec<String> = graspgraph_sim::goal::unmet(world, &goal)
            .map(|u| u.iter().map(|p| format!("{p:?}")).collect())
            .unwrap_or_else(|e| vec![e.to_string()]);
        GroundTruthReport {
            goal_met: unmet.is_empty(),
            unmet,
            collisions: world.collisions().into_iter().map(str::to_string).collect(),
        }
    };
    let sim = Arc::new(Mutex::new(trial.robot(seed)));
    let served = serve_with_ground_truth(Arc::clone(&sim), &ros2, Some(Box::new(judge.clone())))?;
    note!(
        "serving {} / {} (seed {seed}) over ROS 2 on domain {}: {}, {}, {}, camera {} (capture {}); Ctrl-C stops",
        scenario.id,
        trial.configuration,
        ros2.domain_id,
        ros2.arm_action,
        ros2.gripper_action,
        ros2.joint_state_topic,
        ros2.colour_topic,
        ros2.capture_service,
    );
    while !interruption.stop().is_raised() {
        std::thread::sleep(graspgraph_providers::STOP_POLL);
    }
    served.stop();
    let report = judge(&sim.lock().unwrap_or_else(PoisonError::into_inner));
    out!(
        "stopped; on the simulator's ground truth the goal {}{}",
        if report.goal_met {
            "holds"
        } else {
            "does not hold"
        },
        if report.unmet.is_empty() {
            String::new()
        } else {
            format!(" (unmet: {})", report.unmet.join("; "))
        }
    )?;
    // A signal is how a server is stopped: that is success.
    Ok(ExitCode::SUCCESS)
}

/// Depth as colours, near red to far blue over the valid range; missing pixels black.
fn depth_colour_map(depth: &DepthImage) -> image::RgbImage {
    let valid = depth
        .data
        .iter()
        .copied()
        .filter(|d| d.is_finite() && *d > 0.0);
    let (lo, hi) = valid.fold((f32::INFINITY, 0f32), |(lo, hi), d| (lo.min(d), hi.max(d)));
    let span = (hi - lo).max(1e-6);
    let mut image = image::RgbImage::new(depth.width, depth.height);
    for (pixel, &d) in image.pixels_mut().zip(&depth.data) {
        *pixel = if d.is_finite() && d > 0.0 {
            image::Rgb(ramp((d - lo) / span))
        } else {
            image::Rgb([0, 0, 0])
        };
    }
    image
}

/// A red–yellow–green–cyan–blue ramp over [0, 1].
fn ramp(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0) * 4.0;
    let f = t.fract();
    let up = (f * 255.0) as u8;
    let down = 255 - up;
    match t as u32 {
        0 => [255, up, 0],
        1 => [down, 255, 0],
        2 => [0, 255, up],
        3 => [0, down, 255],
        _ => [0, 0, 255],
    }
}

/// A distinct colour per instance id (0, the background, is black).
fn instance_colour(id: u16) -> [u8; 3] {
    if id == 0 {
        return [0, 0, 0];
    }
    let h = u32::from(id).wrapping_mul(2_654_435_761);
    [
        (h >> 24) as u8 | 0x40,
        (h >> 16) as u8 | 0x40,
        (h >> 8) as u8 | 0x40,
    ]
}

/// Writes depth in metres as a greyscale PFM (little-endian, rows bottom to top).
fn write_pfm(depth: &DepthImage, path: &Path) -> anyhow::Result<()> {
    let mut file = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?,
    );
    write!(file, "Pf\n{} {}\n-1.0\n", depth.width, depth.height)?;
    for row in depth.data.chunks(depth.width as usize).rev() {
        for &d in row {
            let metres = if d.is_finite() && d > 0.0 { d } else { 0.0 };
            file.write_all(&metres.to_le_bytes())?;
        }
    }
    file.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_runs_from_red_to_blue_and_instances_differ() {
        assert_eq!(ramp(0.0), [255, 0, 0]);
        assert_eq!(ramp(1.0), [0, 0, 255]);
        assert_eq!(instance_colour(0), [0, 0, 0]);
        assert_ne!(instance_colour(1), instance_colour(2));
    }

    #[test]
    fn pfm_has_the_header_and_four_bytes_per_pixel() {
        let depth = DepthImage {
            width: 3,
            height: 2,
            data: vec![0.5, 0.0, f32::NAN, 1.0, 1.5, 2.0],
        };
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("d.pfm");
        write_pfm(&depth, &path).expect("writes");
        let bytes = std::fs::read(&path).expect("reads");
        let header = b"Pf\n3 2\n-1.0\n";
        assert_eq!(&bytes[..header.len()], header);
        assert_eq!(bytes.len(), header.len() + 6 * 4);
        // The first row written is the image's bottom row.
        let first = f32::from_le_bytes(
            bytes[header.len()..header.len() + 4]
                .try_into()
                .expect("4 bytes"),
        );
        assert_eq!(first, 1.0);
    }
}
