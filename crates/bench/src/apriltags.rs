//! AprilTag benchmark: tag36h11 detection on the simulator's frames at Zivid 2 resolution
//! (1944×1200), the paper's Exp. II-B (discs and blocks carrying tags) seen from the top view in
//! [`LAYOUTS`] seeded layouts.
//!
//! Two stages are timed apart, on one thread: the grey conversion of the colour image and the
//! detection on the grey image (quads, decoding, and each centre lifted through depth). The
//! detector is built before the clock starts, as it is once per thread in a run. With
//! `--export`, the grey images are written as PNG files, so that another detector can be timed on
//! exactly the same pixels (`scripts/compare-peers.sh` times pupil-apriltags on them).

use crate::median;
use graspgraph_perception::apriltags::{detect_in, grey_image};
use graspgraph_sim::render::{RenderOptions, look_at, render};
use graspgraph_sim::scenario::Scenario;
use graspgraph_types::{Frame, Intrinsics, Support};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The scenario benchmarked.
pub const SCENARIO: &str = "exp2b";
/// Layouts (trial seeds 0, 1, ...) rendered.
pub const LAYOUTS: u64 = 5;
/// Timed detections per layout.
pub const REPEATS: usize = 10;

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AprilTagBenchError {
    /// The scenario could not be loaded or laid out, or has no top view.
    #[error("scenario {SCENARIO}: {0}")]
    Scenario(String),
    /// The detector failed.
    #[error("AprilTag detection: {0}")]
    Detector(#[from] graspgraph_perception::error::AprilTagError),
    /// Writing an exported image failed.
    #[error("could not write {path}: {source}")]
    Export {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: image::ImageError,
    },
}

/// What the benchmark measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AprilTagFigures {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Layouts rendered.
    pub layouts: usize,
    /// Timed detections in all.
    pub detections: usize,
    /// Median grey conversion, milliseconds.
    pub grey_ms: f64,
    /// Median detection on the grey image, milliseconds.
    pub detect_ms: f64,
    /// Median of both together per frame, milliseconds.
    pub total_ms: f64,
    /// Tags in view over the layouts: on bodies that nothing rests on, outside closed containers.
    pub tags_in_view: usize,
    /// Tags found, over the layouts.
    pub tags_found: usize,
}

/// The top view of each layout, with the number of tags its world carries.
fn frames(layouts: u64) -> Result<Vec<(Frame, usize)>, AprilTagBenchError> {
    let scenario =
        Scenario::embedded(SCENARIO).map_err(|e| AprilTagBenchError::Scenario(e.to_string()))?;
    (0..layouts)
        .map(|seed| {
            let trial = scenario
                .trial(0, seed)
                .map_err(|e| AprilTagBenchError::Scenario(e.to_string()))?;
            let top = trial
                .vantage_points
                .iter()
                .find(|v| v.name == "top")
                .ok_or_else(|| AprilTagBenchError::Scenario("no top vantage point".into()))?;
            let options = RenderOptions {
                seed,
                ..RenderOptions::default()
            };
            let frame = render(
                &trial.world,
                &look_at(top.camera_position, top.look_at),
                &Intrinsics::zivid2(),
                &options,
            );
            // A tag is in view unless a body rests on the one carrying it (a disc under the
            // disc stacked on it) or a closed container holds it.
            let world = &trial.world;
            let covered = |name: &str| {
                world.shut_in_by(name).is_some()
                    || world.bodies().iter().any(
                        |b| matches!(world.support(&b.name), Some(Support::Body(on)) if on == name),
                    )
            };
            let tags = world
                .bodies()
                .iter()
                .filter(|b| b.apriltag.is_some() && !covered(&b.name))
                .count();
            Ok((frame, tags))
        })
        .collect()
}

/// Runs the benchmark; with `export`, writes each layout's grey image as `grey_<seed>.png`
/// into that folder (created when missing).
///
/// # Errors
/// [`AprilTagBenchError`] when the scenario, the detector or the export fails.
pub fn measure(export: Option<&Path>) -> Result<AprilTagFigures, AprilTagBenchError> {
    let frames = frames(LAYOUTS)?;
    let (mut grey_ms, mut detect_ms, mut total_ms) = (Vec::new(), Vec::new(), Vec::new());
    let mut tags_found = 0;
    for (k, (frame, _)) in frames.iter().enumerate() {
        // Builds this thread's detector, untimed.
        let grey = grey_image(frame)?;
        tags_found += detect_in(&grey, frame)?.len();
        if let Some(dir) = export {
            let path = dir.join(format!("grey_{k}.png"));
            let pixels: Vec<u8> = grey
                .as_slice()
                .chunks_exact(grey.stride())
                .flat_map(|row| &row[..grey.width()])
                .copied()
                .collect();
            std::fs::create_dir_all(dir)
                .map_err(image::ImageError::IoError)
                .and_then(|()| {
                    image::GrayImage::from_raw(frame.rgb.width(), frame.rgb.height(), pixels)
                        .expect("one byte per pixel")
                        .save(&path)
                })
                .map_err(|source| AprilTagBenchError::Export { path, source })?;
        }
        for _ in 0..REPEATS {
            let clock = Instant::now();
            let grey = grey_image(frame)?;
            let converted = clock.elapsed();
            std::hint::black_box(detect_in(&grey, frame)?);
            let done = clock.elapsed();
            grey_ms.push(converted.as_secs_f64() * 1e3);
            detect_ms.push((done - converted).as_secs_f64() * 1e3);
            total_ms.push(done.as_secs_f64() * 1e3);
        }
    }
    let (width, height) = frames
        .first()
        .map_or((0, 0), |(f, _)| (f.rgb.width(), f.rgb.height()));
    Ok(AprilTagFigures {
        width,
        height,
        layouts: frames.len(),
        detections: total_ms.len(),
        grey_ms: median(grey_ms),
        detect_ms: median(detect_ms),
        total_ms: median(total_ms),
        tags_in_view: frames.iter().map(|(_, tags)| tags).sum(),
        tags_found,
    })
}

/// Human-readable lines.
pub fn summary(figures: &AprilTagFigures) -> Vec<String> {
    vec![
        format!(
            "apriltags: tag36h11 on {}x{} top views of {} {SCENARIO} layouts, {} detections on one thread",
            figures.width, figures.height, figures.layouts, figures.detections
        ),
        format!(
            "ms per frame (median): grey {:.2} + detect {:.2} = {:.2}",
            figures.grey_ms, figures.detect_ms, figures.total_ms
        ),
        format!(
            "tags found: {} of the {} in view",
            figures.tags_found, figures.tags_in_view
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_tag_in_view_is_found_and_the_exported_frames_are_the_grey_images() {
        let dir = tempfile::tempdir().expect("temp dir");
        let figures = measure(Some(dir.path())).expect("measured");
        assert_eq!(figures.layouts, LAYOUTS as usize);
        assert!(figures.tags_in_view >= figures.layouts, "{figures:?}");
        assert_eq!(figures.tags_found, figures.tags_in_view);
        assert!(figures.grey_ms > 0.0 && figures.total_ms >= figures.detect_ms);
        for k in 0..figures.layouts {
            let grey = image::open(dir.path().join(format!("grey_{k}.png")))
                .expect("written")
                .into_luma8();
            assert_eq!(grey.dimensions(), (figures.width, figures.height));
        }
    }
}
