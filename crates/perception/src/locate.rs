//! Matching the fused cloud's clusters to the VLM's boxes, and the centroid of each match.
//!
//! Every voxel is projected into every view that has boxes. Where the voxel is visible (not
//! behind the surface the depth image saw at that pixel), each box of that view votes: +1 when the
//! voxel falls inside the box, −1 when it falls outside. A target's cluster is the one with the
//! most positive votes. When several targets claim one cluster (objects touching each other),
//! each voxel goes to the target whose boxes it fell in most often.
//!
//! The position of a matched object is the centre of its voxels' bounding box in the base frame,
//! with the bottom taken down to the table plane when the object stands on it. A camera never sees
//! an object's underside, so the plain mean of the visible points lies above the true centroid by
//! up to half the object's height; the box centre does not have that bias for the upright
//! primitive shapes of a tabletop (spheres, cylinders, boxes, containers).

use crate::cloud::FusedCloud;
use crate::geometry::project;
use graspgraph_types::{Frame, Point3};
use serde::{Deserialize, Serialize};

/// Boxes of one view: which target each box is for, and the box in original-image pixels.
pub type ViewBoxes = Vec<(usize, [f64; 4])>;

/// Where a target was found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Located {
    /// Estimated centroid in the base frame, metres.
    pub position: [f64; 3],
    /// Voxels of the cloud assigned to the target.
    pub voxels: usize,
    /// Indices of the views whose boxes voted for it.
    pub views: Vec<usize>,
}

/// An object whose lowest voxel is within this of the table plane stands on the table, metres.
/// Side views at 45° elevation see a sphere down to 0.3 radii above its contact point.
const SUPPORT_GAP_M: f64 = 0.03;

/// Matches clusters to the boxes of each view and estimates each target's centroid.
/// `boxes[i]` are the boxes of `frames[i]`; targets are numbered `0..targets`. A target without
/// boxes, or whose boxes hold no visible voxel, gets `None`.
pub fn locate(
    fused: &FusedCloud,
    frames: &[Frame],
    boxes: &[ViewBoxes],
    targets: usize,
    voxel_m: f64,
) -> Vec<Option<Located>> {
    let n = fused.voxels.len();
    let mut score = vec![vec![0i32; n]; targets];
    let mut voted_views = vec![Vec::new(); targets];
    let tolerance_m = 1.5 * voxel_m;
    for (view, (frame, view_boxes)) in frames.iter().zip(boxes).enumerate() {
        if view_boxes.is_empty() {
            continue;
        }
        for (target, _) in view_boxes {
            if *target < targets && !voted_views[*target].contains(&view) {
                voted_views[*target].push(view);
            }
        }
        let camera_from_base = frame.base_from_camera.inverse();
        for (j, voxel) in fused.voxels.iter().enumerate() {
            let p_c = camera_from_base * Point3::from(voxel.centroid);
            let Some((u, v)) = project(&frame.intrinsics, &p_c) else {
                continue;
            };
            if u < 0.0 || v < 0.0 {
                continue;
            }
            // Non-negative and finite: the casts round down to the pixel.
            let (pu, pv) = (u as u32, v as u32);
            let Some(seen_m) = frame.depth.get(pu, pv) else {
                continue;
            };
            if f64::from(seen_m) < p_c.z - tolerance_m {
                continue; // occluded in this view
            }
            for (target, bbox) in view_boxes {
                if *target >= targets {
                    continue;
                }
                let inside = u >= bbox[0] && u <= bbox[2] && v >= bbox[1] && v <= bbox[3];
                score[*target][j] += if inside { 1 } else { -1 };
            }
        }
    }

    // Each target claims the cluster with the most positive votes.
    let mut claims: Vec<Vec<usize>> = vec![Vec::new(); fused.clusters.len()];
    for (target, target_score) in score.iter().enumerate() {
        let best = fused
            .clusters
            .iter()
            .enumerate()
            .map(|(c, members)| {
                let votes: i64 = members
                    .iter()
                    .map(|&j| i64::from(target_score[j].max(0)))
                    .sum();
                (c, votes)
            })
            .filter(|(_, votes)| *votes > 0)
            .max_by_key(|(_, votes)| *votes);
        if let Some((c, _)) = best {
            claims[c].push(target);
        }
    }

    let mut located = vec![None; targets];
    for (c, claimants) in claims.iter().enumerate() {
        for &target in claimants {
            let members: Vec<usize> = fused.clusters[c]
                .iter()
                .copied()
                .filter(|&j| {
                    let own = score[target][j];
                    if claimants.len() == 1 {
                        own >= 0
                    } else {
                        own > 0 && claimants.iter().all(|&o| o == target || score[o][j] < own)
                    }
                })
                .collect();
            if members.is_empty() {
                continue;
            }
            located[target] = Some(Located {
                position: box_centre(fused, &members),
                voxels: members.len(),
                views: voted_views[target].clone(),
            });
        }
    }
    located
}

/// Centre of the members' bounding box, bottom extended to the table when standing on it.
fn box_centre(fused: &FusedCloud, members: &[usize]) -> [f64; 3] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &j in members {
        let c = fused.voxels[j].centroid;
        for axis in 0..3 {
            lo[axis] = lo[axis].min(c[axis]);
            hi[axis] = hi[axis].max(c[axis]);
        }
    }
    let (x, y) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let table_z = fused.plane.z_at(x, y);
    let bottom = if lo[2] - table_z < SUPPORT_GAP_M {
        table_z
    } else {
        lo[2]
    };
    [x, y, (bottom + hi[2]) / 2.0]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{CloudConfig, fuse_views};
    use crate::synth::{SynthObject, SynthScene};

    /// Ground-truth boxes of each target in each view, from the synthetic segmentation.
    fn gt_boxes(frames: &[Frame], names: &[&str]) -> Vec<ViewBoxes> {
        frames
            .iter()
            .map(|f| {
                let gt = f
                    .ground_truth
                    .as_ref()
                    .expect("synthetic frames carry ground truth");
                names
                    .iter()
                    .enumerate()
                    .filter_map(|(t, name)| {
                        let id = gt.labels.iter().find(|l| l.body == *name)?.id;
                        let w = f.depth.width as usize;
                        let mut b = [f64::INFINITY, f64::INFINITY, 0.0f64, 0.0f64];
                        for (i, _) in gt.ids.iter().enumerate().filter(|(_, x)| **x == id) {
                            let (u, v) = ((i % w) as f64, (i / w) as f64);
                            b = [
                                b[0].min(u),
                                b[1].min(v),
                                b[2].max(u + 1.0),
                                b[3].max(v + 1.0),
                            ];
                        }
                        b[0].is_finite().then_some((t, b))
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn each_object_is_located_within_five_millimetres() {
        let objects = vec![
            SynthObject::sphere("orange", [0.45, -0.15], 0.04),
            SynthObject::cuboid("block", [0.62, 0.15], [0.025, 0.03, 0.025]),
            SynthObject::cylinder("small_box", [0.7, -0.1], 0.06, 0.05),
            SynthObject::sphere("lemon", [0.5, 0.1], 0.03),
        ];
        let scene = SynthScene::table_with(0.01, objects);
        let frames = scene.frames(0.0003, 5);
        let config = CloudConfig::default();
        let fused = fuse_views(&frames, &config).expect("fused");
        let names: Vec<&str> = scene.objects.iter().map(|o| o.name.as_str()).collect();
        let boxes = gt_boxes(&frames, &names);
        let located = locate(&fused, &frames, &boxes, names.len(), config.voxel_m);
        for (object, found) in scene.objects.iter().zip(&located) {
            let found = found
                .as_ref()
                .unwrap_or_else(|| panic!("{} not located", object.name));
            let error = (Point3::from(found.position) - object.centre(scene.table_z)).norm();
            assert!(error < 0.005, "{}: {:.1} mm off", object.name, error * 1e3);
        }
    }

    #[test]
    fn touching_objects_are_split_by_their_boxes() {
        let objects = vec![
            SynthObject::sphere("apple", [0.5, -0.04], 0.04),
            SynthObject::sphere("orange", [0.5, 0.0399], 0.04),
        ];
        let scene = SynthScene::table_with(0.0, objects);
        let frames = scene.frames(0.0003, 5);
        let config = CloudConfig::default();
        let fused = fuse_views(&frames, &config).expect("fused");
        let boxes = gt_boxes(&frames, &["apple", "orange"]);
        let located = locate(&fused, &frames, &boxes, 2, config.voxel_m);
        for (object, found) in scene.objects.iter().zip(&located) {
            let found = found.as_ref().expect("located");
            let error = (Point3::from(found.position) - object.centre(scene.table_z)).norm();
            assert!(error < 0.012, "{}: {:.1} mm off", object.name, error * 1e3);
        }
    }

    #[test]
    fn a_target_without_boxes_is_not_located() {
        let scene =
            SynthScene::table_with(0.0, vec![SynthObject::sphere("apple", [0.5, 0.0], 0.04)]);
        let frames = scene.frames(0.0003, 2);
        let fused = fuse_views(&frames, &CloudConfig::default()).expect("fused");
        let boxes = vec![Vec::new(); frames.len()];
        assert_eq!(locate(&fused, &frames, &boxes, 1, 0.005), vec![None]);
    }
}
