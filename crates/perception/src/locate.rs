//! Matching the fused cloud's clusters to the VLM's boxes, and the centroid of each match.
//!
//! Every voxel is projected into every view that has boxes. Where the view saw it (the depth
//! image's surface at that pixel lies within 1.5 voxels of it), each box of that view votes: +1 when the
//! voxel falls inside the box, −1 when it falls outside. A target's cluster is the one with the
//! most positive votes. When several targets claim one cluster (objects touching each other),
//! each voxel goes to the target whose boxes it fell in most often. Where their boxes nest (a
//! disc's box inside the box of the disc it is stacked on, in the views that box both), the outer
//! box holds every voxel the inner one does, so a voxel goes to the innermost target whose boxes
//! it fell outside of no more often than the leaders'. Where one target stands on another (its
//! boxes nest in the other's and its height layers lie above the other's; not an object inside a
//! container, whose walls rise beside it), each height layer then stays with the one holding most
//! of it (what boxes cannot tell apart: a square base's corners inside a round disc's box), and
//! the upper one is not extended down to the table. The boxes are all this needs, so a real VLM's
//! boxes work the same way.
//!
//! A camera never sees an object's underside, and a few vantage points rarely see all of its sides,
//! so the plain mean of the visible points is biased towards the cameras (by up to half the
//! object's size). The position of a matched object is therefore fitted to its shape: a sphere
//! (fruit, balls) or an upright cylinder (cans, discs, round boxes) fitted by linear least squares
//! to the visible surface when either explains it to within a few percent of its radius, is no
//! wider than the points are, and (a sphere) does not reach through the table; otherwise the centre
//! of the voxels' bounding box, with the bottom taken down to the table plane when the object
//! stands on it. (A flat lid seen in part once passed the residual test alone as a shallow cap of
//! a 0.3 m sphere centred under the table.)

use crate::cloud::{FusedCloud, Plane};
use crate::geometry::{box_area, box_overlap, project};
use graspgraph_types::{Frame, Point3};
use rayon::prelude::*;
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
    /// Centroids of the voxels assigned to it, base frame, metres (its shape, as seen).
    #[serde(skip)]
    pub members: Vec<[f64; 3]>,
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
    let mut voted_views = vec![Vec::new(); targets];
    for (view, view_boxes) in boxes.iter().enumerate() {
        for (target, _) in view_boxes {
            if *target < targets && !voted_views[*target].contains(&view) {
                voted_views[*target].push(view);
            }
        }
    }
    let tolerance_m = 1.5 * voxel_m;
    // The views vote independently (in parallel); their votes are summed.
    let votes: Vec<Vec<Vec<Votes>>> = frames
        .par_iter()
        .zip(boxes)
        .filter(|(_, view_boxes)| !view_boxes.is_empty())
        .map(|(frame, view_boxes)| {
            let mut tallies = vec![vec![Votes::default(); n]; targets];
            let camera_from_base = frame.base_from_camera.inverse();
            let (w, h) = (frame.depth.width, frame.depth.height);
            // Where each voxel projects: the pixel's index, the image point and the voxel's depth.
            let projected: Vec<Option<(usize, f64, f64, f64)>> = fused
                .voxels
                .iter()
                .map(|voxel| {
                    let p_c = camera_from_base * Point3::from(voxel.centroid);
                    let (u, v) = project(&frame.intrinsics, &p_c)?;
                    // Non-negative and below the size: the casts round down to the pixel.
                    (u >= 0.0 && v >= 0.0 && u < f64::from(w) && v < f64::from(h))
                        .then(|| (v as usize * w as usize + u as usize, u, v, p_c.z))
                })
                .collect();
            // The depth seen at those pixels, read in a pass of its own: the pixels are scattered
            // over the image, and a loop of independent loads lets the processor wait for many
            // cache misses at once, where the voting loop would wait for each in turn.
            let seen_m: Vec<f32> = projected
                .iter()
                .map(|p| {
                    p.and_then(|(i, ..)| frame.depth.data.get(i).copied())
                        .unwrap_or(f32::NAN)
                })
                .collect();
            for (j, (p, &seen_m)) in projected.iter().zip(&seen_m).enumerate() {
                let Some((_, u, v, z)) = *p else {
                    continue;
                };
                // A missing depth (0 or not finite) sees nothing: no vote.
                if !(seen_m.is_finite() && seen_m > 0.0) {
                    continue;
                }
                // Only a view that saw the voxel's surface votes: not where something nearer hides
                // it, nor where the view sees past it. The latter happens at a silhouette: a voxel
                // of an object's side seen from above projects up to half a pixel outside the
                // object's tight box (whose edge pixels are those whose centres hit it), and its
                // vote against its own box handed a cube's sides to the cube below (exp2a).
                if (f64::from(seen_m) - z).abs() > tolerance_m {
                    continue;
                }
                for (target, bbox) in view_boxes.iter().filter(|(t, _)| *t < targets) {
                    let tally = &mut tallies[*target][j];
                    if u >= bbox[0] && u <= bbox[2] && v >= bbox[1] && v <= bbox[3] {
                        tally.inside += 1;
                    } else {
                        tally.outside += 1;
                    }
                }
            }
            tallies
        })
        .collect();
    let mut tallies = vec![vec![Votes::default(); n]; targets];
    for view_tallies in &votes {
        for (total, part) in tallies.iter_mut().zip(view_tallies) {
            for (t, p) in total.iter_mut().zip(part) {
                t.inside += p.inside;
                t.outside += p.outside;
            }
        }
    }
    let score: Vec<Vec<i32>> = tallies
        .iter()
        .map(|target| target.iter().map(|t| t.score()).collect())
        .collect();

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

    let nested = nesting(boxes, targets);
    let mut located = vec![None; targets];
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); targets];
    for (c, claimants) in claims.iter().enumerate() {
        for part in &mut members {
            part.clear();
        }
        for &j in &fused.clusters[c] {
            let owner = match claimants.as_slice() {
                [] => None,
                [only] => (score[*only][j] >= 0).then_some(*only),
                _ => owner(claimants, &tallies, &nested, j),
            };
            if let Some(t) = owner {
                members[t].push(j);
            }
        }
        let standing = keep_own_layers(fused, claimants, &nested, &mut members, voxel_m);
        for &target in claimants {
            if members[target].is_empty() {
                continue;
            }
            located[target] = Some(Located {
                // Standing on another target, not on the table.
                position: centroid_estimate(fused, &members[target], standing[target]),
                voxels: members[target].len(),
                views: voted_views[target].clone(),
                members: members[target]
                    .iter()
                    .map(|&j| fused.voxels[j].centroid)
                    .collect(),
            });
        }
    }
    located
}

/// One voxel's votes for one target: the views whose box held it, the views whose box did not.
#[derive(Debug, Clone, Copy, Default)]
struct Votes {
    inside: i32,
    outside: i32,
}

impl Votes {
    fn score(self) -> i32 {
        self.inside - self.outside
    }
}

/// A target's boxes lie within another's when at least this fraction of their area, summed over
/// the views boxing both, falls inside the other's boxes (and theirs are the smaller). Not all:
/// a side view sees the top of a stacked object stick out above the box of what it stands on.
const NESTED_AREA_FRACTION: f64 = 0.75;

/// `nested[a][b]`: target `a`'s boxes lie within target `b`'s (`a` stands on `b`, or in it, as the
/// cameras see it). Costs one pass over every pair of boxes of each view.
fn nesting(boxes: &[ViewBoxes], targets: usize) -> Vec<Vec<bool>> {
    // own[a][b]: a's box area, shared[a][b]: the overlap, over the views boxing both a and b.
    let mut own = vec![vec![0.0; targets]; targets];
    let mut shared = vec![vec![0.0; targets]; targets];
    for view in boxes {
        for &(a, box_a) in view.iter().filter(|(t, _)| *t < targets) {
            for &(b, box_b) in view.iter().filter(|(t, _)| *t < targets && *t != a) {
                own[a][b] += box_area(&box_a);
                shared[a][b] += box_overlap(&box_a, &box_b);
            }
        }
    }
    (0..targets)
        .map(|a| {
            (0..targets)
                .map(|b| {
                    own[a][b] > 0.0
                        && own[a][b] < own[b][a]
                        && shared[a][b] >= NESTED_AREA_FRACTION * own[a][b]
                })
                .collect()
        })
        .collect()
}

/// Height layers of a cluster: slabs one voxel thick, counted up from the table plane.
fn layer(fused: &FusedCloud, j: usize, voxel_m: f64) -> i64 {
    // Heights within the 0.6 m above the table: the cast rounds down to the slab.
    (fused.plane.distance(&fused.voxels[j].centroid) / voxel_m).floor() as i64
}

/// Where one claimant of a cluster stands on another, each height layer belongs to the one
/// holding more of its voxels, and the other's voxels in it are dropped: the voxels a box cannot
/// tell apart (the corners of a square base inside a round disc's box, a disc's wall inside the
/// base's box in a side view) are a few in a layer that is the other's. `a` stands on `b` when
/// `a`'s boxes nest in `b`'s and every layer `b` holds more of lies below every layer `a` holds
/// more of; an object inside a container does not (the walls rise beside it, and it would lose
/// every layer), nor do targets that do not nest (two fruits side by side share every layer).
/// Returns, by target, whether it stands on another claimant. Costs one pass over the cluster and
/// O(k² × layers) for k claimants.
fn keep_own_layers(
    fused: &FusedCloud,
    claimants: &[usize],
    nested: &[Vec<bool>],
    members: &mut [Vec<usize>],
    voxel_m: f64,
) -> Vec<bool> {
    let mut counts: std::collections::BTreeMap<(usize, i64), usize> = Default::default();
    for &t in claimants {
        for &j in &members[t] {
            *counts.entry((t, layer(fused, j, voxel_m))).or_default() += 1;
        }
    }
    let count = |t: usize, l: i64| counts.get(&(t, l)).copied().unwrap_or(0);
    let layers: std::collections::BTreeSet<i64> = counts.keys().map(|&(_, l)| l).collect();
    let stands_on = |a: usize, b: usize| {
        let top_of_b = layers.iter().filter(|&&l| count(b, l) > count(a, l)).max();
        let bottom_of_a = layers.iter().filter(|&&l| count(a, l) > count(b, l)).min();
        nested[a][b] && matches!((top_of_b, bottom_of_a), (Some(t), Some(b)) if t < b)
    };
    let stacks: Vec<(usize, usize)> = claimants
        .iter()
        .flat_map(|&a| claimants.iter().map(move |&b| (a, b)))
        .filter(|&(a, b)| a != b && stands_on(a, b))
        .collect();
    for &t in claimants {
        members[t].retain(|&j| {
            let l = layer(fused, j, voxel_m);
            stacks
                .iter()
                .filter_map(|&(a, b)| (a == t).then_some(b).or((b == t).then_some(a)))
                .all(|o| count(o, l) <= count(t, l))
        });
    }
    let mut standing = vec![false; members.len()];
    for (a, _) in stacks {
        standing[a] = true;
    }
    standing
}

/// Which of several targets claiming one cluster voxel `j` belongs to. The leaders are the
/// targets with the best positive score (box held it minus box did not). A box nested in the
/// leaders' boxes holds every voxel of its own object and a part of the leaders' voxels too, so
/// it can never score more than they: the voxel goes to the innermost target nested in every
/// leader (or a leader itself) that no view contradicts more than it does the leaders (no more
/// votes outside its box). A tie between targets that do not nest (two objects side by side) gives
/// the voxel to nobody. Costs O(k²) for k claimants.
fn owner(
    claimants: &[usize],
    tallies: &[Vec<Votes>],
    nested: &[Vec<bool>],
    j: usize,
) -> Option<usize> {
    let votes = |t: usize| tallies[t][j];
    let best = claimants.iter().map(|&t| votes(t).score()).max()?;
    if best <= 0 {
        return None;
    }
    let leaders = || {
        claimants
            .iter()
            .copied()
            .filter(move |&t| votes(t).score() == best)
    };
    let fewest_outside = leaders().map(|t| votes(t).outside).min()?;
    let consistent = || {
        claimants.iter().copied().filter(move |&t| {
            votes(t).score() > 0
                && votes(t).outside <= fewest_outside
                && leaders().all(|l| l == t || nested[t][l])
        })
    };
    consistent().find(|&t| consistent().all(|o| o == t || nested[t][o]))
}

/// A fit accepts a shape whose RMS residual is below this fraction of its radius (or the floor).
const FIT_TOLERANCE: f64 = 0.04;
/// Smallest RMS residual accepted whatever the radius, metres.
const FIT_FLOOR_M: f64 = 0.0005;
/// A fitted radius may exceed half the points' horizontal extent by this much (the outermost
/// voxels' centroids lie inside the silhouette), metres.
const FIT_WIDTH_SLACK_M: f64 = 0.01;
/// A fitted sphere may reach this far below the table plane (fit noise), metres.
const FIT_BELOW_TABLE_M: f64 = 0.01;

/// The sphere the points lie on, when one explains them ([`fits`]), spans their heights and
/// does not reach through the table: its centre and radius.
pub(crate) fn seen_sphere(points: &[[f64; 3]], plane: &Plane) -> Option<([f64; 3], f64)> {
    let (lo, hi) = bounds(points);
    let (centre, radius, rms) = fit_sphere(points)?;
    (fits(rms, radius, lo, hi)
        && centre[2] - radius < lo[2] + 0.01
        && centre[2] + radius > hi[2] - 0.01
        && centre[2] - radius > plane.z_at(centre[0], centre[1]) - FIT_BELOW_TABLE_M)
        .then_some((centre, radius))
}

/// Whether a fitted round shape explains points within `lo`–`hi`: its RMS residual within
/// [`FIT_TOLERANCE`] of its radius, the radius at most half their horizontal extent (plus
/// [`FIT_WIDTH_SLACK_M`]): a round shape seen from above shows its whole width, where a
/// shallow cap fitted to a flat lid would not (its radius set by the plate's slight curvature).
fn fits(rms: f64, radius: f64, lo: [f64; 3], hi: [f64; 3]) -> bool {
    let half_width = ((hi[0] - lo[0]).max(hi[1] - lo[1])) / 2.0;
    rms < (FIT_TOLERANCE * radius).max(FIT_FLOOR_M) && radius < half_width + FIT_WIDTH_SLACK_M
}

/// The object's centroid from its voxels: sphere fit, upright-cylinder fit, else bounding box.
fn centroid_estimate(fused: &FusedCloud, members: &[usize], stacked: bool) -> [f64; 3] {
    let points: Vec<[f64; 3]> = members.iter().map(|&j| fused.voxels[j].centroid).collect();
    if let Some((centre, _)) = seen_sphere(&points, &fused.plane) {
        return centre;
    }
    let (bbox_lo, bbox_hi) = bounds(&points);
    let bbox = box_centre(fused, bbox_lo, bbox_hi, stacked);
    let hi_z = bbox_hi[2];
    // The side wall of an upright cylinder: voxels below the top cap.
    let side: Vec<[f64; 3]> = points
        .iter()
        .copied()
        .filter(|p| p[2] < hi_z - 0.006)
        .collect();
    if let Some(([x, y], radius, rms)) = fit_circle(&side)
        && fits(rms, radius, bbox_lo, bbox_hi)
    {
        return [x, y, bbox[2]];
    }
    bbox
}

/// Least-squares sphere through points: centre, radius, RMS radial residual.
fn fit_sphere(points: &[[f64; 3]]) -> Option<([f64; 3], f64, f64)> {
    if points.len() < 10 {
        return None;
    }
    // |p|² = 2a·p + d, linear in (a, d); solved on coordinates relative to the mean.
    let n = points.len() as f64;
    let mean = points.iter().fold([0.0; 3], |m, p| {
        [m[0] + p[0] / n, m[1] + p[1] / n, m[2] + p[2] / n]
    });
    let mut ata = nalgebra::Matrix4::<f64>::zeros();
    let mut atb = nalgebra::Vector4::<f64>::zeros();
    for p in points {
        let q = [p[0] - mean[0], p[1] - mean[1], p[2] - mean[2]];
        let row = nalgebra::Vector4::new(2.0 * q[0], 2.0 * q[1], 2.0 * q[2], 1.0);
        ata += row * row.transpose();
        atb += row * (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
    }
    let x = ata.lu().solve(&atb)?;
    let radius = (x[3] + x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
    let centre = [x[0] + mean[0], x[1] + mean[1], x[2] + mean[2]];
    let rms = (points
        .iter()
        .map(|p| {
            let d = ((p[0] - centre[0]).powi(2)
                + (p[1] - centre[1]).powi(2)
                + (p[2] - centre[2]).powi(2))
            .sqrt();
            (d - radius).powi(2)
        })
        .sum::<f64>()
        / n)
        .sqrt();
    radius.is_finite().then_some((centre, radius, rms))
}

/// Least-squares circle through the points' (x, y): centre, radius, RMS radial residual.
fn fit_circle(points: &[[f64; 3]]) -> Option<([f64; 2], f64, f64)> {
    if points.len() < 10 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points
        .iter()
        .fold([0.0; 2], |m, p| [m[0] + p[0] / n, m[1] + p[1] / n]);
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for p in points {
        let q = [p[0] - mean[0], p[1] - mean[1]];
        let row = nalgebra::Vector3::new(2.0 * q[0], 2.0 * q[1], 1.0);
        ata += row * row.transpose();
        atb += row * (q[0] * q[0] + q[1] * q[1]);
    }
    let x = ata.lu().solve(&atb)?;
    let radius = (x[2] + x[0] * x[0] + x[1] * x[1]).sqrt();
    let centre = [x[0] + mean[0], x[1] + mean[1]];
    let rms = (points
        .iter()
        .map(|p| ((p[0] - centre[0]).hypot(p[1] - centre[1]) - radius).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    radius.is_finite().then_some((centre, radius, rms))
}

/// Corners of the points' axis-aligned bounding box.
pub(crate) fn bounds(points: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    points.iter().fold(
        ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1]), lo[2].min(p[2])],
                [hi[0].max(p[0]), hi[1].max(p[1]), hi[2].max(p[2])],
            )
        },
    )
}

/// Centre of the bounding box `lo`–`hi`, bottom extended to the table when standing on it (not
/// `stacked` on another target).
fn box_centre(fused: &FusedCloud, lo: [f64; 3], hi: [f64; 3], stacked: bool) -> [f64; 3] {
    let (x, y) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let table_z = fused.plane.z_at(x, y);
    let bottom = if !stacked && lo[2] - table_z < SUPPORT_GAP_M {
        table_z
    } else {
        lo[2]
    };
    [x, y, (bottom + hi[2]) / 2.0]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::{CloudConfig, Plane, Voxel, fuse_views, fuse_views_in_boxes};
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
        let names: Vec<&str> = scene.objects.iter().map(|o| o.name.as_str()).collect();
        let boxes = gt_boxes(&frames, &names);
        // Every pixel, and every second pixel of every second row (1.2 samples per voxel edge).
        for samples_per_voxel_edge in [3.5, 1.0] {
            let config = CloudConfig {
                samples_per_voxel_edge,
                ..CloudConfig::default()
            };
            let fused = fuse_views(&frames, &config).expect("fused");
            let located = locate(&fused, &frames, &boxes, names.len(), config.voxel_m);
            for (object, found) in scene.objects.iter().zip(&located) {
                let found = found
                    .as_ref()
                    .unwrap_or_else(|| panic!("{} not located", object.name));
                let error = (Point3::from(found.position) - object.centre(scene.table_z)).norm();
                assert!(
                    error < 0.005,
                    "{}: {:.1} mm off at {samples_per_voxel_edge} samples per voxel edge",
                    object.name,
                    error * 1e3
                );
            }
        }
    }

    #[test]
    fn lifting_only_the_boxes_pixels_keeps_the_boxed_object_and_drops_the_rest() {
        let objects = vec![
            SynthObject::sphere("orange", [0.45, -0.15], 0.04),
            SynthObject::cuboid("block", [0.62, 0.15], [0.025, 0.03, 0.025]),
            SynthObject::cylinder("small_box", [0.7, -0.1], 0.06, 0.05),
        ];
        let scene = SynthScene::table_with(0.0, objects);
        let frames = scene.frames(0.0003, 4);
        let config = CloudConfig::default();
        let boxes = gt_boxes(&frames, &["block"]);
        let regions: Vec<Vec<[f64; 4]>> = boxes
            .iter()
            .map(|view| view.iter().map(|(_, b)| *b).collect())
            .collect();
        let cropped = fuse_views_in_boxes(&frames, &regions, &config).expect("fused");
        assert_eq!(cropped.clusters.len(), 1);
        let whole = fuse_views(&frames, &config).expect("fused");
        assert_eq!(whole.clusters.len(), 3);
        let truth = scene.objects[1].centre(scene.table_z);
        for fused in [&cropped, &whole] {
            let found = locate(fused, &frames, &boxes, 1, config.voxel_m)[0]
                .clone()
                .expect("located");
            let error = (Point3::from(found.position) - truth).norm();
            assert!(error < 0.005, "{:.1} mm off", error * 1e3);
        }
        // No boxes in any view: nothing is lifted.
        let empty = fuse_views_in_boxes(&frames, &vec![Vec::new(); frames.len()], &config)
            .expect("the table is still fitted");
        assert!(empty.voxels.is_empty() && empty.clusters.is_empty());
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
    fn a_shallow_cap_is_not_taken_for_a_sphere_reaching_under_the_table() {
        // What a flat lid seen in part looked like to the sphere fit (exp3c trial 19): the visible
        // surface, 6 to 30 mm above the table, lies on a sphere of radius 0.314 m centred 0.284 m
        // below the table. It is too wide for what is seen and reaches through the table.
        let (radius, centre_z) = (0.314, -0.284);
        let voxels: Vec<Voxel> = (-24..=24)
            .flat_map(|i| (-24..=24).map(move |j| [f64::from(i) * 0.005, f64::from(j) * 0.005]))
            .filter(|[x, y]| x.hypot(*y) <= 0.12)
            .map(|[x, y]| Voxel {
                centroid: [
                    0.5 + x,
                    -0.25 + y,
                    centre_z + (radius * radius - x * x - y * y).sqrt(),
                ],
                points: 4,
            })
            .collect();
        let fused = FusedCloud {
            plane: Plane {
                normal: [0.0, 0.0, 1.0],
                offset: 0.0,
            },
            clusters: vec![(0..voxels.len()).collect()],
            voxels,
            points_in: 0,
            timings: Default::default(),
        };
        let members: Vec<usize> = (0..fused.voxels.len()).collect();
        let [x, y, z] = centroid_estimate(&fused, &members, false);
        // The bounding box standing on the table: from the table up to the cap's top.
        assert!((x - 0.5).abs() < 1e-6 && (y + 0.25).abs() < 1e-6, "{x} {y}");
        assert!((z - (radius + centre_z) / 2.0).abs() < 1e-6, "{z}");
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

    #[test]
    fn a_voxel_of_nested_boxes_goes_to_the_innermost_box_no_view_contradicts() {
        // Two views of a disc (0) on a larger disc (1), and an apple (2) beside them. The small
        // disc's top sticks out of the large one's box in the side view.
        let boxes = vec![
            vec![
                (0, [40.0, 40.0, 60.0, 60.0]),
                (1, [30.0, 30.0, 70.0, 70.0]),
                (2, [80.0, 40.0, 100.0, 60.0]),
            ],
            vec![(0, [40.0, 20.0, 60.0, 50.0]), (1, [30.0, 26.0, 70.0, 80.0])],
        ];
        let nested = nesting(&boxes, 3);
        assert!(
            nested[0][1],
            "the small disc's boxes lie within the large one's"
        );
        assert!(!nested[1][0] && !nested[0][2] && !nested[2][0] && !nested[1][2]);
        let votes = |v: &[(i32, i32)]| -> Vec<Vec<Votes>> {
            v.iter()
                .map(|&(inside, outside)| vec![Votes { inside, outside }])
                .collect()
        };
        let claimants = [0, 1, 2];
        // Inside both discs' boxes in both views: the small disc's.
        let top = votes(&[(2, 0), (2, 0), (0, 1)]);
        assert_eq!(owner(&claimants, &top, &nested, 0), Some(0));
        // The small disc was not boxed in one view: still its own.
        let unboxed = votes(&[(1, 0), (2, 0), (0, 1)]);
        assert_eq!(owner(&claimants, &unboxed, &nested, 0), Some(0));
        // The large disc's ring, in a corner of the small disc's box in one view only.
        let ring = votes(&[(1, 1), (2, 0), (0, 1)]);
        assert_eq!(owner(&claimants, &ring, &nested, 0), Some(1));
        // A tie between boxes that do not nest: nobody's.
        let tie = votes(&[(0, 2), (1, 0), (1, 0)]);
        assert_eq!(owner(&claimants, &tie, &nested, 0), None);
    }
}
