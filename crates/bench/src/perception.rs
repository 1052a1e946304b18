//! The perception benchmark: the scan pipeline on a seeded simulator scene at Zivid 2 resolution.
//!
//! The scene is the paper's Exp. III-A (fruits, vegetables and two boxes on the table) laid out
//! with a fixed seed, seen from the scenario's vantage points at 1944×1200 (2,332,800 points per
//! view) with 0.3 mm depth noise. Every repeat runs the whole `scan` tool: presence and box
//! questions to the simulator's stand-in VLM, its text answers through the parsers, then the
//! geometry (table plane, per-pixel filtering and voxel fusion, outliers, clusters, box matching,
//! shape-fitted centroids). The figures time the geometry, per view, stage by stage; the stand-in
//! VLM's time is reported apart (a real model's is network latency). Centroid errors are against
//! the simulator's ground-truth centroids.

use crate::median;
use graspgraph_perception::cloud::{CloudConfig, fuse_views, write_ply};
use graspgraph_perception::geometry::organised_cloud;
use graspgraph_perception::{CaptureError, PerceptionOptions, SimulatorVlm, Viewpoints, scan};
use graspgraph_sim::render::{RenderOptions, look_at, render};
use graspgraph_sim::scenario::Scenario;
use graspgraph_types::{Frame, Intrinsics, Point3, VantagePoint};
use serde::Serialize;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// The scenario benchmarked.
pub const SCENARIO: &str = "exp3a";
/// Seed of the layout and of the depth noise.
pub const SEED: u64 = 3;
/// Depth noise, metres (standard deviation).
pub const DEPTH_NOISE_M: f64 = 0.0003;
/// Scans timed.
pub const REPEATS: usize = 9;

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PerceptionBenchError {
    /// The scenario could not be loaded or laid out.
    #[error("scenario {SCENARIO}: {0}")]
    Scenario(String),
    /// The scan failed.
    #[error("scan failed: {0}")]
    Scan(#[from] graspgraph_perception::PerceptionError),
    /// The cloud pipeline failed (PLY export).
    #[error("point cloud: {0}")]
    Cloud(#[from] graspgraph_perception::cloud::CloudError),
    /// Writing a PLY file failed.
    #[error("could not write {path}: {source}")]
    Export {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// A median.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Median {
    /// The median.
    pub median: f64,
}

/// Median per-view time of each geometry stage, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StagesMs {
    /// Table-plane RANSAC on a grid sample of all views.
    pub plane: f64,
    /// Per-pixel plane and flying-pixel filter, transform, voxel sums.
    pub voxelize: f64,
    /// Merging the views' voxels.
    pub merge: f64,
    /// Voxel-neighbourhood outlier removal.
    pub outliers: f64,
    /// Connected components.
    pub cluster: f64,
    /// Matching clusters to boxes and fitting centroids.
    pub matching: f64,
}

/// Mean and maximum centroid error, millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorMm {
    /// Mean over located objects.
    pub mean: f64,
    /// Maximum over located objects.
    pub max: f64,
}

/// The benchmark's figures (the `--json` output).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PerceptionFigures {
    /// Depth pixels per view.
    pub points_per_view: usize,
    /// Views per scan.
    pub views: usize,
    /// Geometry time per view (whole pipeline / views), median over repeats.
    pub ms_per_view: Median,
    /// Stage times per view, medians over repeats.
    pub stages_ms: StagesMs,
    /// Centroid error against ground truth.
    pub centroid_error_mm: ErrorMm,
    /// Objects scanned.
    pub objects: usize,
    /// Objects the scan did not locate (should be none).
    pub not_located: Vec<String>,
    /// The whole of every view fused (no boxes: what the planning scene is built from, and what
    /// the exported view clouds hold), time per view, median over repeats, milliseconds.
    pub whole_views_ms_per_view: Median,
    /// Voxels above the table in the whole views' fused cloud.
    pub whole_views_voxels: usize,
    /// Clusters in the whole views' fused cloud.
    pub whole_views_clusters: usize,
    /// Stand-in VLM time per scan, median, milliseconds (not part of `ms_per_view`).
    pub vlm_ms_per_scan: f64,
    /// Worker threads of the pipeline.
    pub threads: usize,
    /// Scans timed.
    pub repeats: usize,
}

/// Pre-rendered frames served as vantage points (rendering is not what is measured).
struct Rendered {
    views: Vec<VantagePoint>,
    frames: Vec<Frame>,
}

impl Viewpoints for Rendered {
    fn held_object(&self) -> Option<String> {
        None
    }
    fn vantage_points(&self) -> Vec<VantagePoint> {
        self.views.clone()
    }
    fn capture_at(&mut self, view: &VantagePoint) -> Result<Frame, CaptureError> {
        self.views
            .iter()
            .position(|v| v.name == view.name)
            .map(|i| self.frames[i].clone())
            .ok_or_else(|| CaptureError::Unreachable {
                view: view.name.clone(),
                reason: "not a vantage point of this benchmark".into(),
            })
    }
}

/// Runs the benchmark: `repeats` timed scans; with `export_ply`, also writes each view's full
/// cloud (`view_<name>.ply`, base frame) and the fused voxel cloud above the table (`fused.ply`)
/// into that folder.
///
/// # Errors
/// [`PerceptionBenchError`] when the scenario, the scan or the export fails.
pub fn measure(
    repeats: usize,
    export_ply: Option<&Path>,
) -> Result<PerceptionFigures, PerceptionBenchError> {
    let trial = Scenario::embedded(SCENARIO)
        .and_then(|s| s.trial(0, SEED))
        .map_err(|e| PerceptionBenchError::Scenario(e.to_string()))?;
    let intrinsics = Intrinsics::zivid2();
    let frames: Vec<Frame> = trial
        .vantage_points
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let options = RenderOptions {
                depth_noise_std_m: DEPTH_NOISE_M,
                seed: SEED + i as u64,
                ..RenderOptions::default()
            };
            render(
                &trial.world,
                &look_at(v.camera_position, v.look_at),
                &intrinsics,
                &options,
            )
        })
        .collect();
    let targets = trial.world.body_names();
    if let Some(dir) = export_ply {
        export(dir, &trial.vantage_points, &frames)?;
    }
    let views = frames.len();
    let mut rig = Rendered {
        views: trial.vantage_points.clone(),
        frames,
    };
    let mut vlm = SimulatorVlm::new(trial.world.aliases());
    let options = PerceptionOptions::default();
    let mut reports = Vec::with_capacity(repeats.max(1));
    for _ in 0..repeats.max(1) {
        reports.push(scan(&mut rig, &mut vlm, &targets, &[], &options)?);
    }
    let per_view = |f: &dyn Fn(&graspgraph_perception::cloud::StageTimings) -> f64| {
        median(
            reports
                .iter()
                .map(|r| f(&r.timings) / views as f64)
                .collect(),
        )
    };
    let config = CloudConfig::default();
    let mut whole_ms = Vec::with_capacity(reports.len());
    let mut whole = None;
    for _ in 0..reports.len() {
        let clock = std::time::Instant::now();
        let fused = fuse_views(&rig.frames, &config)?;
        whole_ms.push(clock.elapsed().as_secs_f64() * 1e3 / views as f64);
        whole = Some(fused);
    }
    let (whole_voxels, whole_clusters) =
        whole.map_or((0, 0), |f| (f.voxels.len(), f.clusters.len()));
    let first = &reports[0];
    let errors_mm: Vec<f64> = first
        .located
        .iter()
        .filter_map(|found| {
            let truth = trial.world.centroid(&found.name)?;
            Some((Point3::from(found.position) - truth).norm() * 1e3)
        })
        .collect();
    let mut not_located = first.not_seen.clone();
    not_located.extend(first.unlocated.iter().cloned());
    Ok(PerceptionFigures {
        points_per_view: (intrinsics.width * intrinsics.height) as usize,
        views,
        ms_per_view: Median {
            median: per_view(&|t| t.total_ms()),
        },
        stages_ms: StagesMs {
            plane: per_view(&|t| t.plane_ms),
            voxelize: per_view(&|t| t.voxelize_ms),
            merge: per_view(&|t| t.merge_ms),
            outliers: per_view(&|t| t.outliers_ms),
            cluster: per_view(&|t| t.cluster_ms),
            matching: per_view(&|t| t.match_ms),
        },
        centroid_error_mm: ErrorMm {
            mean: errors_mm.iter().sum::<f64>() / errors_mm.len().max(1) as f64,
            max: errors_mm.iter().copied().fold(0.0, f64::max),
        },
        objects: targets.len(),
        not_located,
        whole_views_ms_per_view: Median {
            median: median(whole_ms),
        },
        whole_views_voxels: whole_voxels,
        whole_views_clusters: whole_clusters,
        vlm_ms_per_scan: median(reports.iter().map(|r| r.vlm_ms).collect()),
        threads: rayon::current_num_threads(),
        repeats: reports.len(),
    })
}

fn write(path: PathBuf, points: Vec<[f32; 3]>) -> Result<(), PerceptionBenchError> {
    File::create(&path)
        .and_then(|f| write_ply(BufWriter::new(f), points.into_iter()))
        .map_err(|source| PerceptionBenchError::Export { path, source })
}

fn export(
    dir: &Path,
    views: &[VantagePoint],
    frames: &[Frame],
) -> Result<(), PerceptionBenchError> {
    std::fs::create_dir_all(dir).map_err(|source| PerceptionBenchError::Export {
        path: dir.to_path_buf(),
        source,
    })?;
    for (view, frame) in views.iter().zip(frames) {
        let points = organised_cloud(frame)
            .points
            .into_iter()
            .flatten()
            .collect();
        write(dir.join(format!("view_{}.ply", view.name)), points)?;
    }
    let fused = fuse_views(frames, &CloudConfig::default())?;
    let points = fused
        .voxels
        .iter()
        .map(|v| v.centroid.map(|c| c as f32))
        .collect();
    write(dir.join("fused.ply"), points)
}

/// Human-readable lines of the figures.
pub fn summary(figures: &PerceptionFigures) -> Vec<String> {
    let s = &figures.stages_ms;
    vec![
        format!(
            "perception: {} views of {} points ({SCENARIO}, seed {SEED}, {:.1} mm depth noise), {} scans, {} threads",
            figures.views,
            figures.points_per_view,
            DEPTH_NOISE_M * 1e3,
            figures.repeats,
            figures.threads
        ),
        format!(
            "  geometry per view: median {:.1} ms (plane {:.1}, voxelize {:.1}, merge {:.1}, outliers {:.1}, cluster {:.1}, matching {:.1})",
            figures.ms_per_view.median,
            s.plane,
            s.voxelize,
            s.merge,
            s.outliers,
            s.cluster,
            s.matching
        ),
        format!(
            "  whole views fused (no boxes): median {:.1} ms per view, {} voxels in {} clusters",
            figures.whole_views_ms_per_view.median,
            figures.whole_views_voxels,
            figures.whole_views_clusters
        ),
        format!(
            "  centroid error over {} objects: mean {:.2} mm, max {:.2} mm; not located: {}",
            figures.objects,
            figures.centroid_error_mm.mean,
            figures.centroid_error_mm.max,
            if figures.not_located.is_empty() {
                "none".to_string()
            } else {
                figures.not_located.join(", ")
            }
        ),
        format!(
            "  stand-in VLM per scan: {:.0} ms (not part of the geometry figure)",
            figures.vlm_ms_per_scan
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scan_locates_every_object_within_a_millimetre_and_the_whole_views_hold_them() {
        let dir = tempfile::tempdir().expect("temp dir");
        let figures = measure(1, Some(dir.path())).expect("measured");
        assert!(figures.not_located.is_empty(), "{:?}", figures.not_located);
        assert!(
            figures.centroid_error_mm.max <= 1.0,
            "{:?}",
            figures.centroid_error_mm
        );
        // The whole views hold every object apart (and nothing else on this table).
        assert_eq!(figures.whole_views_clusters, figures.objects);
        assert!(figures.whole_views_voxels > 1000);
        assert!(dir.path().join("fused.ply").is_file());
        assert!(dir.path().join("view_top.ply").is_file());
    }
}
