//! The perception tools: scanning targets into 3D positions, point queries and visual questions.
//!
//! Moving the camera is the caller's job, through [`Viewpoints`]; every function here refuses while
//! the gripper holds an object (it hangs in front of the lens), before moving anything.

use crate::annotate::{Annotator, Mark};
use crate::cloud::{CloudConfig, Plane, StageTimings, fuse_views_in_boxes, ms};
use crate::error::{CaptureError, PerceptionError};
use crate::geometry::lift_pixel;
use crate::locate::{Located, ViewBoxes, locate};
use crate::obstacles::{Observation, observe};
use crate::parse::{parse_boxes, parse_point, parse_presence};
use crate::viewpoints::{Viewpoints, capture, ensure_camera_free, top_view};
use crate::vlm::{Vlm, VlmQuery};

use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

/// Options shared by the perception tools.
#[derive(Debug, Clone, Default)]
pub struct PerceptionOptions {
    /// The cloud pipeline's tunables.
    pub cloud: CloudConfig,
    /// Folder for the annotated images of every VLM call; `None` saves nothing.
    pub annotations: Option<PathBuf>,
}

impl PerceptionOptions {
    fn annotator(&self) -> Result<Option<Annotator>, PerceptionError> {
        self.annotations
            .as_ref()
            .map(|dir| {
                Annotator::new(dir).map_err(|source| PerceptionError::AnnotationDir {
                    path: dir.clone(),
                    source,
                })
            })
            .transpose()
    }
}

/// One target found by a scan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocatedObject {
    /// The target's name, as asked.
    pub name: String,
    /// Its centroid in the robot's base frame, metres.
    pub position: [f64; 3],
    /// Names of the vantage points whose boxes found it.
    pub seen_from: Vec<String>,
    /// Voxels of the fused cloud assigned to it.
    pub voxels: usize,
}

/// The result of a scan, as data: the caller writes the scene graph.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ScanReport {
    /// Targets found, with positions.
    pub located: Vec<LocatedObject>,
    /// Targets the VLM did not see in any view.
    pub not_seen: Vec<String>,
    /// Targets the VLM saw but that matched no 3D cluster (e.g. lying flat in the table plane),
    /// or whose estimated centre came out below the table plane (see `notes`).
    pub unlocated: Vec<String>,
    /// What went wrong on the way without failing the scan (unreadable VLM answers).
    pub notes: Vec<String>,
    /// Names of the vantage points a frame was captured at.
    pub views: Vec<String>,
    /// Cloud pipeline timings.
    pub timings: StageTimings,
    /// Time spent waiting for the VLM, milliseconds.
    pub vlm_ms: f64,
    /// Time spent moving and capturing, milliseconds.
    pub capture_ms: f64,
    /// Time spent fusing the whole views for the obstacles ([`crate::obstacles::observe`]),
    /// milliseconds.
    pub obstacles_ms: f64,
    /// What the views showed, for the planning scene: the table, the located bodies' voxels
    /// and the depth no located body explains.
    #[serde(skip)]
    pub observation: Option<Observation>,
}

impl ScanReport {
    /// A one-paragraph summary for the model that asked: positions found, targets not seen.
    pub fn summary(&self) -> String {
        let mut parts: Vec<String> = self
            .located
            .iter()
            .map(|o| {
                format!(
                    "{} at [{:.3}, {:.3}, {:.3}]",
                    o.name, o.position[0], o.position[1], o.position[2]
                )
            })
            .collect();
        if !self.not_seen.is_empty() {
            parts.push(format!(
                "not seen (hidden or absent, coordinates unchanged): {}",
                self.not_seen.join(", ")
            ));
        }
        if !self.unlocated.is_empty() {
            parts.push(format!(
                "seen but not localised in 3D: {}",
                self.unlocated.join(", ")
            ));
        }
        parts.join("; ")
    }
}

/// Normalised label for matching a box label to a target name.
fn label_key(text: &str) -> String {
    text.to_lowercase()
        .replace(['_', '-'], " ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// The most distinct targets one scan takes: each costs a VLM query per vantage point.
pub const MAX_SCAN_TARGETS: usize = 16;

/// The names without repeats (by label: case, spaces and dashes ignored) or blank ones, in the
/// order given.
fn distinct<'a>(names: impl IntoIterator<Item = &'a String>) -> Vec<String> {
    let mut seen = std::collections::HashSet::new();
    names
        .into_iter()
        .filter(|t| !t.trim().is_empty() && seen.insert(label_key(t)))
        .cloned()
        .collect()
}

/// The targets without repeats or blank names ([`distinct`]), in the order asked, at most
/// [`MAX_SCAN_TARGETS`] of them.
fn distinct_targets(targets: &[String]) -> Result<Vec<String>, PerceptionError> {
    let distinct = distinct(targets);
    match distinct.len() {
        0 => Err(PerceptionError::NoTargets),
        count if count > MAX_SCAN_TARGETS => Err(PerceptionError::TooManyTargets {
            count,
            max: MAX_SCAN_TARGETS,
        }),
        _ => Ok(distinct),
    }
}

/// Assigns parsed boxes to the asked targets by label; with a single target asked, an unlabelled
/// or differently labelled single box is taken as that target's.
fn assign_boxes(
    boxes: &[crate::parse::BoxDetection],
    asked: &[usize],
    targets: &[String],
) -> ViewBoxes {
    let mut assigned: ViewBoxes = Vec::new();
    for &t in asked {
        let key = label_key(&targets[t]);
        let found = boxes
            .iter()
            .find(|b| label_key(&b.label) == key)
            .or_else(|| {
                boxes.iter().find(|b| {
                    let label = label_key(&b.label);
                    !label.is_empty() && (label.contains(&key) || key.contains(&label))
                })
            })
            .or_else(|| (asked.len() == 1 && boxes.len() == 1).then(|| &boxes[0]));
        if let Some(b) = found {
            assigned.push((t, b.bbox_px));
        }
    }
    assigned
}

/// A located centre lower than this below the table plane is not reported, metres: every target
/// rests on or above the table, so its centre lies above the plane.
const BELOW_TABLE_TOLERANCE_M: f64 = 0.01;

/// Takes back every location whose centre lies below the table plane (beyond
/// [`BELOW_TABLE_TOLERANCE_M`]), noting why: the target is then reported seen but unlocated.
fn drop_below_table(
    located: &mut [Option<Located>],
    plane: &Plane,
    targets: &[String],
    notes: &mut Vec<String>,
) {
    for (found, target) in located.iter_mut().zip(targets) {
        if let Some(f) = found {
            let below_m = -plane.distance(&f.position);
            if below_m > BELOW_TABLE_TOLERANCE_M {
                notes.push(format!(
                    "{target}: the point cloud put its centre {below_m:.3} m below the table plane, which cannot be; not reported (scan again, from other vantage points if possible)"
                ));
                *found = None;
            }
        }
    }
}

/// Scans `targets`: visits every vantage point, captures RGB-D, asks the VLM whether each target
/// is present and for the boxes of those that are, fuses the views' clouds, and returns the
/// centroid of the cluster matched to each target's boxes. Targets no view saw are reported as
/// not seen, never guessed; a centre found below the table plane is reported unlocated, with a note.
/// The whole views are fused once more for the planning scene ([`ScanReport::observation`]).
///
/// `neighbours` are objects known to lie near the targets. Each is looked for and boxed like a
/// target but not reported: a target touching one of them shares a cluster with it, and the
/// boxes of both split that cluster, where the target's box alone would take in the part of the
/// neighbour it covers (a long tool lying diagonally in the image covers the fruit at its end).
/// A neighbour located joins the observation as a body of its own, so it is looked for in every
/// view, not only in those that show a target: asked only there, its body was seen from fewer
/// sides, and exp1c at seed 3 fell from 1.00 to 0.85. The targets come first in
/// the [`MAX_SCAN_TARGETS`] a scan takes; the neighbours past it are left out.
///
/// # Errors
/// [`PerceptionError::CameraBlocked`] while holding an object; capture, VLM transport and cloud
/// errors. An unreadable VLM answer does not fail the scan: it is noted and that view skipped.
pub fn scan(
    viewpoints: &mut (impl Viewpoints + ?Sized),
    vlm: &mut (impl Vlm + ?Sized),
    targets: &[String],
    neighbours: &[String],
    options: &PerceptionOptions,
) -> Result<ScanReport, PerceptionError> {
    ensure_camera_free(viewpoints)?;
    let asked = distinct_targets(targets)?.len();
    // The targets first, then the neighbours that are not among them.
    let mut targets = distinct(targets.iter().chain(neighbours));
    targets.truncate(MAX_SCAN_TARGETS);
    let targets = &targets;
    let views = viewpoints.vantage_points();
    if views.is_empty() {
        return Err(PerceptionError::NoVantagePoints);
    }
    let mut annotator = options.annotator()?;
    let mut report = ScanReport::default();
    let mut frames = Vec::with_capacity(views.len());
    let mut boxes: Vec<ViewBoxes> = Vec::with_capacity(views.len());
    let mut presence_seen = vec![false; targets.len()];
    let mut visited = Vec::with_capacity(views.len());
    for view in &views {
        let clock = Instant::now();
        // A vantage point the arm cannot reach is skipped (the others still see the scene);
        // a failing camera fails the scan.
        let frame = match viewpoints.capture_at(view) {
            Ok(frame) => frame,
            Err(e @ CaptureError::Unreachable { .. }) => {
                report.notes.push(format!("{e}; scanned without that view"));
                continue;
            }
            Err(source) => {
                return Err(PerceptionError::Capture {
                    view: view.name.clone(),
                    source,
                });
            }
        };
        report.capture_ms += ms(clock);
        visited.push(view);
        let (w, h) = (frame.depth.width, frame.depth.height);
        let clock = Instant::now();
        let mut present = Vec::new();
        for (t, target) in targets.iter().enumerate() {
            let query = VlmQuery::Presence {
                object: target.clone(),
            };
            let answer = vlm.ask(&query, &frame)?;
            if let Some(a) = annotator.as_mut() {
                a.save(&frame, &view.name, &query, &[])?;
            }
            match parse_presence(&answer) {
                Ok(true) => present.push(t),
                Ok(false) => {}
                Err(e) => report
                    .notes
                    .push(format!("view '{}', {target}: {e}", view.name)),
            }
        }
        let mut view_boxes = Vec::new();
        if !present.is_empty() {
            let query = VlmQuery::Boxes {
                objects: present.iter().map(|&t| targets[t].clone()).collect(),
            };
            let answer = vlm.ask(&query, &frame)?;
            match parse_boxes(&answer, vlm.profile(), w, h) {
                Ok(parsed) => {
                    view_boxes = assign_boxes(&parsed, &present, targets);
                    if let Some(a) = annotator.as_mut() {
                        let marks: Vec<Mark> =
                            parsed.iter().map(|b| Mark::Box(b.bbox_px)).collect();
                        a.save(&frame, &view.name, &query, &marks)?;
                    }
                }
                Err(e) => report.notes.push(format!("view '{}': {e}", view.name)),
            }
            for &t in &present {
                presence_seen[t] = true;
            }
        }
        report.vlm_ms += ms(clock);
        frames.push(frame);
        boxes.push(view_boxes);
    }

    report.views = visited.iter().map(|v| v.name.clone()).collect();
    // Only pixels in (or near) a box can match a target.
    let regions: Vec<Vec<[f64; 4]>> = boxes
        .iter()
        .map(|view_boxes| view_boxes.iter().map(|(_, bbox)| *bbox).collect())
        .collect();
    let fused = fuse_views_in_boxes(&frames, &regions, &options.cloud)?;
    report.timings = fused.timings;
    let clock = Instant::now();
    let mut located = locate(
        &fused,
        &frames,
        &boxes,
        targets.len(),
        options.cloud.voxel_m,
    );
    let (asked_found, neighbours_found) = located.split_at_mut(asked);
    drop_below_table(asked_found, &fused.plane, targets, &mut report.notes);
    drop_below_table(
        neighbours_found,
        &fused.plane,
        &targets[asked..],
        &mut Vec::new(),
    );
    report.timings.match_ms = ms(clock);
    let clock = Instant::now();
    let bodies = targets
        .iter()
        .zip(&located)
        .filter_map(|(target, found)| found.as_ref().map(|f| (target.clone(), f.members.clone())))
        .collect();
    report.observation = Some(observe(&frames, bodies, &options.cloud)?);
    report.obstacles_ms = ms(clock);
    for (t, target) in targets.iter().enumerate().take(asked) {
        match &located[t] {
            Some(found) => report.located.push(LocatedObject {
                name: target.clone(),
                position: found.position,
                seen_from: found
                    .views
                    .iter()
                    .map(|&i| visited[i].name.clone())
                    .collect(),
                voxels: found.voxels,
            }),
            None if presence_seen[t] => report.unlocated.push(target.clone()),
            None => report.not_seen.push(target.clone()),
        }
    }
    Ok(report)
}

/// The answer to a point query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointAnswer {
    /// The point in the robot's base frame, metres.
    pub position: [f64; 3],
    /// The pixel the VLM pointed at, in the original image.
    pub pixel: [f64; 2],
    /// The VLM's raw answer.
    pub answer: String,
}

/// Asks the VLM to point at `request` in the top view and lifts the pixel to 3D with the robust
/// depth around it.
///
/// # Errors
/// [`PerceptionError::CameraBlocked`] while holding; a parse error when the VLM gave no point; a
/// geometry error when the depth camera saw nothing there.
pub fn point(
    viewpoints: &mut (impl Viewpoints + ?Sized),
    vlm: &mut (impl Vlm + ?Sized),
    request: &str,
    options: &PerceptionOptions,
) -> Result<PointAnswer, PerceptionError> {
    ensure_camera_free(viewpoints)?;
    let view = top_view(viewpoints)?;
    let frame = capture(viewpoints, &view)?;
    let query = VlmQuery::Point {
        request: request.to_string(),
    };
    let answer = vlm.ask(&query, &frame)?;
    let parsed = parse_point(
        &answer,
        vlm.profile(),
        frame.depth.width,
        frame.depth.height,
    );
    if let Some(mut a) = options.annotator()? {
        let marks: Vec<Mark> = parsed.iter().map(|p| Mark::Point(*p)).collect();
        a.save(&frame, &view.name, &query, &marks)?;
    }
    let pixel = parsed.map_err(|source| PerceptionError::Parse {
        view: view.name.clone(),
        source,
    })?;
    let p = lift_pixel(&frame, pixel[0], pixel[1])?;
    Ok(PointAnswer {
        position: [p.x, p.y, p.z],
        pixel,
        answer,
    })
}

/// Asks the VLM one question about the top view (single turn, no chat history) and returns its
/// answer.
///
/// # Errors
/// [`PerceptionError::CameraBlocked`] while holding; capture and VLM errors.
pub fn vqa(
    viewpoints: &mut (impl Viewpoints + ?Sized),
    vlm: &mut (impl Vlm + ?Sized),
    question: &str,
    options: &PerceptionOptions,
) -> Result<String, PerceptionError> {
    ensure_camera_free(viewpoints)?;
    let view = top_view(viewpoints)?;
    let frame = capture(viewpoints, &view)?;
    let query = VlmQuery::Vqa {
        question: question.to_string(),
    };
    let answer = vlm.ask(&query, &frame)?;
    if let Some(mut a) = options.annotator()? {
        a.save(&frame, &view.name, &query, &[])?;
    }
    Ok(answer.trim().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulator_vlm::SimulatorVlm;
    use crate::synth::{SynthObject, SynthScene};
    use crate::viewpoints::capture_top;
    use graspgraph_types::{Frame, VantagePoint};
    use std::collections::HashMap;

    /// Vantage points over a synthetic scene; `held` blocks the camera.
    struct SynthRig {
        scene: SynthScene,
        views: Vec<VantagePoint>,
        held: Option<String>,
        captures: usize,
    }

    impl SynthRig {
        fn new(scene: SynthScene, n: usize) -> Self {
            let views = scene
                .vantage_points(n)
                .into_iter()
                .enumerate()
                .map(|(i, (camera_position, look_at))| VantagePoint {
                    name: if i == 0 {
                        "top".into()
                    } else {
                        format!("side_{i}")
                    },
                    camera_position,
                    look_at,
                })
                .collect();
            Self {
                scene,
                views,
                held: None,
                captures: 0,
            }
        }
    }

    impl Viewpoints for SynthRig {
        fn held_object(&self) -> Option<String> {
            self.held.clone()
        }
        fn vantage_points(&self) -> Vec<VantagePoint> {
            self.views.clone()
        }
        fn capture_at(&mut self, view: &VantagePoint) -> Result<Frame, CaptureError> {
            if view.camera_position[2] > 10.0 {
                return Err(CaptureError::Unreachable {
                    view: view.name.clone(),
                    reason: "out of reach".into(),
                });
            }
            self.captures += 1;
            Ok(self.scene.render(
                view.camera_position,
                view.look_at,
                0.0003,
                self.captures as u64,
            ))
        }
    }

    fn rig() -> SynthRig {
        SynthRig::new(
            SynthScene::table_with(
                0.0,
                vec![
                    SynthObject::sphere("orange", [0.45, -0.12], 0.04),
                    SynthObject::cylinder("small_box", [0.65, 0.1], 0.06, 0.05),
                ],
            ),
            5,
        )
    }

    /// Regression: a scan of `["orange"] x 200` made 800 VLM queries and 803 images.
    #[test]
    fn repeated_targets_are_scanned_once_and_too_many_are_refused() {
        let repeated = vec!["orange".to_string(); 200];
        assert_eq!(distinct_targets(&repeated).expect("one target"), ["orange"]);
        let mixed = [
            "Red Onion".to_string(),
            "red_onion".into(),
            " ".into(),
            "lemon".into(),
        ];
        assert_eq!(
            distinct_targets(&mixed).expect("two targets"),
            ["Red Onion", "lemon"]
        );
        let many: Vec<String> = (0..=MAX_SCAN_TARGETS)
            .map(|k| format!("thing_{k}"))
            .collect();
        assert!(matches!(
            distinct_targets(&many),
            Err(PerceptionError::TooManyTargets { count, .. }) if count == MAX_SCAN_TARGETS + 1
        ));
        assert!(matches!(
            distinct_targets(&[" ".to_string()]),
            Err(PerceptionError::NoTargets)
        ));
    }

    #[test]
    fn scan_locates_visible_targets_and_reports_absent_ones() {
        let mut rig = rig();
        let mut vlm = SimulatorVlm::new(HashMap::new());
        let dir = tempfile::tempdir().expect("temp dir");
        let options = PerceptionOptions {
            annotations: Some(dir.path().to_path_buf()),
            ..PerceptionOptions::default()
        };
        let targets = ["orange".to_string(), "small_box".into(), "yarn".into()];
        let report = scan(&mut rig, &mut vlm, &targets, &[], &options).expect("scan");
        assert_eq!(report.not_seen, vec!["yarn".to_string()]);
        assert_eq!(report.located.len(), 2);
        for found in &report.located {
            let object = rig
                .scene
                .objects
                .iter()
                .find(|o| o.name == found.name)
                .expect("known");
            let truth = object.centre(0.0);
            let error = (graspgraph_types::Point3::from(found.position) - truth).norm();
            assert!(error < 0.005, "{}: {:.1} mm", found.name, error * 1e3);
            assert_eq!(found.seen_from.len(), 5);
        }
        assert!(report.summary().contains("not seen (hidden or absent"));
        // 5 views × (3 presence + 1 boxes) annotated images.
        assert_eq!(std::fs::read_dir(dir.path()).expect("dir").count(), 20);
    }

    #[test]
    fn a_neighbour_looked_for_too_is_split_from_the_target_it_touches() {
        // A 0.2 m bar lying diagonally, with an orange against its end: the bar's boxes cover
        // much of the orange in every view.
        let (yaw, half_length) = (std::f64::consts::FRAC_PI_4, 0.1);
        let bar_xy = [0.5, 0.0];
        let end = [
            bar_xy[0] + half_length * yaw.cos(),
            bar_xy[1] + half_length * yaw.sin(),
        ];
        let orange_xy = [end[0] + 0.045 * yaw.cos(), end[1] + 0.045 * yaw.sin()];
        let scene = SynthScene::table_with(
            0.0,
            vec![
                SynthObject::cuboid("screwdriver", bar_xy, [half_length, 0.015, 0.015]).turned(yaw),
                SynthObject::sphere("orange", orange_xy, 0.04),
            ],
        );
        let truth = scene.objects[0].centre(0.0);
        let mut rig = SynthRig::new(scene, 5);
        let mut vlm = SimulatorVlm::new(HashMap::new());
        let options = PerceptionOptions::default();
        let bar = ["screwdriver".to_string()];
        let error_m = |report: &ScanReport| {
            assert_eq!(report.located.len(), 1, "{report:?}");
            assert_eq!(report.located[0].name, "screwdriver");
            (graspgraph_types::Point3::from(report.located[0].position) - truth).norm()
        };
        let alone = scan(&mut rig, &mut vlm, &bar, &[], &options).expect("scan");
        let beside = scan(&mut rig, &mut vlm, &bar, &["orange".into()], &options).expect("scan");
        // Measured: 18.2 mm off alone (the orange's near half taken in), 0.3 mm beside it.
        assert!(error_m(&alone) > 0.01, "{:.1} mm", 1e3 * error_m(&alone));
        assert!(error_m(&beside) < 0.003, "{:.1} mm", 1e3 * error_m(&beside));
        // The neighbour is a body of the observation, not unexplained depth.
        let observed = beside.observation.expect("observed");
        assert!(observed.located.iter().any(|(name, _)| name == "orange"));
    }

    #[test]
    fn an_unreachable_vantage_point_is_skipped_with_a_note() {
        let mut rig = rig();
        rig.views[2].camera_position[2] = 20.0;
        let mut vlm = SimulatorVlm::new(HashMap::new());
        let report = scan(
            &mut rig,
            &mut vlm,
            &["orange".into()],
            &[],
            &PerceptionOptions::default(),
        )
        .expect("scan with four views");
        assert_eq!(report.views.len(), 4);
        assert!(report.notes[0].contains("could not be moved to vantage point 'side_2'"));
        assert_eq!(report.located.len(), 1);
        assert!(!report.located[0].seen_from.contains(&"side_2".to_string()));
    }

    #[test]
    fn every_camera_tool_refuses_while_holding() {
        let mut rig = rig();
        rig.held = Some("lemon".into());
        let mut vlm = SimulatorVlm::new(HashMap::new());
        let options = PerceptionOptions::default();
        let errors = [
            scan(&mut rig, &mut vlm, &["orange".into()], &[], &options).err(),
            point(&mut rig, &mut vlm, "free spot on the table", &options).err(),
            vqa(&mut rig, &mut vlm, "Is there an orange?", &options).err(),
            capture_top(&mut rig).err(),
        ];
        for error in errors {
            let error = error.expect("refused");
            assert!(matches!(error, PerceptionError::CameraBlocked { .. }));
            assert!(error.to_string().contains("holding 'lemon'"));
        }
        assert_eq!(rig.captures, 0, "the camera never moved");
    }

    #[test]
    fn point_and_vqa_use_the_top_view() {
        let mut rig = rig();
        let mut vlm = SimulatorVlm::new(HashMap::new());
        let options = PerceptionOptions::default();
        let answer = point(&mut rig, &mut vlm, "on top of the orange", &options).expect("point");
        let [x, y, z] = answer.position;
        assert!(
            (x - 0.45).hypot(y + 0.12) < 0.015 && (z - 0.08).abs() < 0.01,
            "{answer:?}"
        );
        assert_eq!(
            vqa(&mut rig, &mut vlm, "How many oranges are there?", &options).expect("vqa"),
            "1"
        );
        let garbled = point(&mut rig, &mut vlm, "the meaning of life", &options);
        assert!(matches!(garbled, Err(PerceptionError::Parse { .. })));
    }

    #[test]
    fn a_centre_below_the_table_is_taken_back_with_a_note() {
        // A table tilted 1° about y, 0.1 m up at x = 0.
        let tilt: f64 = 1f64.to_radians();
        let plane = Plane {
            normal: [-tilt.sin(), 0.0, tilt.cos()],
            offset: -0.1 * tilt.cos(),
        };
        let at = |position: [f64; 3]| {
            Some(Located {
                position,
                voxels: 50,
                views: vec![0],
                members: Vec::new(),
            })
        };
        let table_z = plane.z_at(0.5, 0.0);
        let mut located = vec![
            at([0.5, 0.0, table_z - 0.3]),
            at([0.5, 0.0, table_z + 0.005]),
            None,
            // Within the tolerance: fit noise of an object lying flat.
            at([0.5, 0.0, table_z - 0.008]),
        ];
        let targets = [
            "lid".to_string(),
            "coin".into(),
            "yarn".into(),
            "card".into(),
        ];
        let mut notes = Vec::new();
        drop_below_table(&mut located, &plane, &targets, &mut notes);
        assert!(located[0].is_none() && located[2].is_none());
        assert!(located[1].is_some() && located[3].is_some());
        assert_eq!(notes.len(), 1);
        assert!(notes[0].starts_with("lid: ") && notes[0].contains("0.300 m below the table"));
    }

    #[test]
    fn box_labels_are_matched_loosely() {
        use crate::parse::BoxDetection;
        let targets = ["red_onion".to_string(), "lemon".into()];
        let boxes = [
            BoxDetection {
                label: "Red onion".into(),
                bbox_px: [0.0, 0.0, 1.0, 1.0],
            },
            BoxDetection {
                label: "a lemon".into(),
                bbox_px: [2.0, 2.0, 3.0, 3.0],
            },
        ];
        assert_eq!(
            assign_boxes(&boxes, &[0, 1], &targets),
            vec![(0, [0.0, 0.0, 1.0, 1.0]), (1, [2.0, 2.0, 3.0, 3.0])]
        );
        let unlabelled = [BoxDetection {
            label: String::new(),
            bbox_px: [4.0, 4.0, 5.0, 5.0],
        }];
        assert_eq!(
            assign_boxes(&unlabelled, &[1], &targets),
            vec![(1, [4.0, 4.0, 5.0, 5.0])]
        );
    }
}
