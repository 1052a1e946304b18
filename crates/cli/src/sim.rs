//! `graspgraph sim ...`: the simulator. `render` writes what the wrist camera sees from one of a
//! scenario's vantage points: `rgb.png`, `depth.png` (colour-mapped for people), `depth.pfm`
//! (metres, for programs; 0 where depth is missing) and `seg.png` (one colour per body), with
//! `seg.json` naming the body of each instance id.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Subcommand};
use graspgraph_sim::render::{RenderOptions, look_at, render};
use graspgraph_types::{DepthImage, Intrinsics};

use crate::scenario::load_trial;

/// Arguments of `graspgraph sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    #[command(subcommand)]
    command: SimCommand,
}

/// The simulator subcommands.
#[derive(Debug, Subcommand)]
enum SimCommand {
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
        }
    }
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
