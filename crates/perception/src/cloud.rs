//! Multi-view point clouds: table-plane fit (RANSAC), per-view plane removal and voxel-grid
//! fusion, outlier removal and clustering.
//!
//! The order differs from the textbook voxel → RANSAC → outliers → DBSCAN chain on purpose. A
//! view of a Zivid 2 holds 2.3 million points, most of them on the table, so:
//! - the table plane is fitted by RANSAC on a sparse grid sample of all views (the organised pixel
//!   grid gives a spatially even sample for free);
//! - each view is then streamed on its pixel grid: the plane distance is evaluated in the camera
//!   frame (two multiply-adds per pixel), table points and flying pixels (depth jumps to a pixel
//!   grid neighbour) are dropped, and only the remaining points are transformed into the base frame
//!   and summed into 5 mm voxels. A 5 mm voxel spans 8–10 Zivid pixels at working distance, so the
//!   grid is walked with a pixel stride that still puts a few samples along every voxel edge (the
//!   organised cloud's voxel downsampling: a quarter of the pixels at stride 2, with the same
//!   voxels). A scan walks only the pixels in and around the VLM's boxes of each view
//!   ([`fuse_views_in_boxes`]): nothing outside every box can match a target;
//! - outliers (sparse voxels, voxels with too few occupied neighbours) and clusters (connected
//!   components) come from the voxel grid's 26-neighbourhood, a hash lookup per neighbouring pair
//!   instead of a k-d tree over the raw cloud (a 21-nearest-neighbour query for every one of a
//!   frame's 2.3 M points takes about 22 s with kiddo on 2 cores).

use crate::geometry::Rays;
use graspgraph_types::Frame;
use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::time::Instant;

/// Tunables of the cloud pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CloudConfig {
    /// Voxel edge, metres.
    pub voxel_m: f64,
    /// Samples along a voxel edge the pixel stride must keep, at the depth where the view's
    /// optical axis meets the table: the views are walked every `stride` pixels, the largest
    /// stride that keeps this many (1, every pixel, where even that leaves fewer; 0 or less
    /// walks every pixel too).
    pub samples_per_voxel_edge: f64,
    /// When only the pixels in a VLM's boxes are lifted, each box is widened on every side by
    /// this fraction of its larger side (and at least 10 pixels): a model's boxes are loose.
    pub box_margin: f64,
    /// Points closer than this to the table plane belong to the table, metres.
    pub plane_threshold_m: f64,
    /// The table plane's normal may lean this far from the base z axis, radians.
    pub plane_max_tilt_rad: f64,
    /// RANSAC hypotheses for the table plane.
    pub ransac_iterations: usize,
    /// Points higher than this above the table are ignored (the arm, the ceiling), metres.
    pub max_height_m: f64,
    /// A pixel whose depth differs from a grid neighbour's by more than this is a flying pixel
    /// (mixed foreground/background at a depth edge) and is dropped, metres.
    pub max_depth_jump_m: f32,
    /// Voxels with fewer points are outliers.
    pub min_points_per_voxel: u32,
    /// Voxels with fewer occupied voxels among their 26 neighbours are outliers.
    pub min_neighbour_voxels: usize,
    /// Clusters with fewer voxels are dropped.
    pub min_cluster_voxels: usize,
    /// Seed of the RANSAC sampler (same seed, same plane).
    pub seed: u64,
}

impl Default for CloudConfig {
    fn default() -> Self {
        Self {
            voxel_m: 0.005,
            samples_per_voxel_edge: 3.5,
            box_margin: 0.2,
            plane_threshold_m: 0.005,
            plane_max_tilt_rad: 0.35,
            ransac_iterations: 200,
            max_height_m: 0.6,
            max_depth_jump_m: 0.01,
            min_points_per_voxel: 2,
            min_neighbour_voxels: 2,
            min_cluster_voxels: 6,
            seed: 7,
        }
    }
}

/// Why the clouds could not be processed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CloudError {
    /// No frames were given.
    #[error("no camera frames to build a point cloud from")]
    NoFrames,
    /// A frame's depth image does not match its intrinsics.
    #[error(
        "frame {index}: depth image is {depth_w}x{depth_h} but the intrinsics say {width}x{height}"
    )]
    SizeMismatch {
        /// Frame index.
        index: usize,
        /// Depth width.
        depth_w: u32,
        /// Depth height.
        depth_h: u32,
        /// Intrinsics width.
        width: u32,
        /// Intrinsics height.
        height: u32,
    },
    /// RANSAC found no horizontal plane holding enough points.
    #[error(
        "no table plane found: only {inliers} of {sampled} sampled points lie on the best horizontal plane; the camera must see the table"
    )]
    NoTablePlane {
        /// Inliers of the best hypothesis.
        inliers: usize,
        /// Points evaluated.
        sampled: usize,
    },
}

/// A plane `normal · p + offset = 0` in the base frame, `normal` of unit length pointing up.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// Unit normal, pointing away from the table (up).
    pub normal: [f64; 3],
    /// Offset: `-normal · p` for any point `p` on the plane.
    pub offset: f64,
}

impl Plane {
    /// Signed distance of a base-frame point above the plane, metres.
    pub fn distance(&self, p: &[f64; 3]) -> f64 {
        self.normal[0] * p[0] + self.normal[1] * p[1] + self.normal[2] * p[2] + self.offset
    }

    /// Height of the plane at (x, y), metres.
    pub fn z_at(&self, x: f64, y: f64) -> f64 {
        -(self.offset + self.normal[0] * x + self.normal[1] * y) / self.normal[2]
    }
}

/// One occupied voxel of the fused cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Voxel {
    /// Mean of the points that fell into it, base frame, metres.
    pub centroid: [f64; 3],
    /// How many points (over all views) fell into it.
    pub points: u32,
}

/// Wall-clock time of each stage, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// RANSAC table-plane fit on the grid sample.
    pub plane_ms: f64,
    /// Walking the pixel grids (strided, within the boxes): plane and flying-pixel filter,
    /// transform, voxel sums.
    pub voxelize_ms: f64,
    /// Merging the views' voxel sums.
    pub merge_ms: f64,
    /// Voxel neighbourhoods and outlier removal.
    pub outliers_ms: f64,
    /// Connected components.
    pub cluster_ms: f64,
    /// Matching clusters to the VLM's boxes (filled in by the locator).
    pub match_ms: f64,
}

impl StageTimings {
    /// Sum of all stages.
    pub fn total_ms(&self) -> f64 {
        self.plane_ms
            + self.voxelize_ms
            + self.merge_ms
            + self.outliers_ms
            + self.cluster_ms
            + self.match_ms
    }
}

/// The views fused into one cloud above the table, cut into clusters.
#[derive(Debug, Clone)]
pub struct FusedCloud {
    /// The table plane.
    pub plane: Plane,
    /// Voxels above the table that survived outlier removal.
    pub voxels: Vec<Voxel>,
    /// Clusters as indices into `voxels`, largest first.
    pub clusters: Vec<Vec<usize>>,
    /// Depth pixels streamed, over all views.
    pub points_in: usize,
    /// Stage timings.
    pub timings: StageTimings,
}

/// Hash for voxel keys: one multiply and a fold of the high half into the low half (the
/// std SipHash costs more than the rest of a voxel update, and the keys are not
/// attacker-controlled). The fold matters: the table indexes buckets by the low bits, which a
/// bare multiply leaves depending on the key's low bits (the z coordinate) only.
#[derive(Default, Clone, Copy)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        let x = self.0.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        x ^ (x >> 29) ^ (x >> 47)
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 << 8) ^ u64::from(*b) ^ (self.0 >> 56);
        }
    }
    fn write_u64(&mut self, key: u64) {
        self.0 ^= key;
    }
}

type KeyMap<V> = HashMap<u64, V, BuildHasherDefault<KeyHasher>>;

const KEY_BIAS: i64 = 1 << 20;
const KEY_MASK: u64 = (1 << 21) - 1;
const BIAS_F: f64 = KEY_BIAS as f64;

/// Packs integer voxel coordinates (±2^20 voxels per axis) into one key.
fn pack(ix: i64, iy: i64, iz: i64) -> u64 {
    // Biased into 0..2^21 for any workspace within ±5 km at 5 mm voxels.
    (((ix + KEY_BIAS) as u64 & KEY_MASK) << 42)
        | (((iy + KEY_BIAS) as u64 & KEY_MASK) << 21)
        | ((iz + KEY_BIAS) as u64 & KEY_MASK)
}

fn unpack(key: u64) -> (i64, i64, i64) {
    (
        ((key >> 42) & KEY_MASK) as i64 - KEY_BIAS,
        ((key >> 21) & KEY_MASK) as i64 - KEY_BIAS,
        (key & KEY_MASK) as i64 - KEY_BIAS,
    )
}

/// SplitMix64: a seeded generator for RANSAC sampling (a few lines; the library needs no more).
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        // n is a sample count, far below 2^32: the modulo bias is negligible.
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Target number of grid-sampled points per view for the plane fit.
const PLANE_SAMPLE_PER_VIEW: usize = 12_000;
/// Points each RANSAC hypothesis is scored on.
const PLANE_SCORE_POINTS: usize = 3_000;

/// Grid-sampled base-frame points of all views.
fn plane_sample(frames: &[Frame]) -> Vec<Vector3<f64>> {
    frames
        .iter()
        .flat_map(|frame| {
            let (w, h) = (frame.depth.width, frame.depth.height);
            let pixels = (w as usize * h as usize).max(1);
            let stride =
                ((pixels as f64 / PLANE_SAMPLE_PER_VIEW as f64).sqrt().ceil() as u32).max(1);
            (0..h).step_by(stride as usize).flat_map(move |v| {
                (0..w).step_by(stride as usize).filter_map(move |u| {
                    let d = f64::from(frame.depth.get(u, v)?);
                    let (x, y) = crate::geometry::pixel_to_ray(
                        &frame.intrinsics,
                        f64::from(u),
                        f64::from(v),
                    );
                    Some((frame.base_from_camera * Point3::new(x * d, y * d, d)).coords)
                })
            })
        })
        .collect()
}

/// Least-squares plane through points (centroid and smallest principal axis), normal up.
fn fit_plane(points: &[Vector3<f64>]) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let centroid = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let covariance = points.iter().fold(Matrix3::zeros(), |acc, p| {
        let d = p - centroid;
        acc + d * d.transpose()
    });
    let eigen = covariance.symmetric_eigen();
    let (smallest, _) = eigen
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let mut normal: Vector3<f64> = eigen.eigenvectors.column(smallest).into_owned();
    if normal.z < 0.0 {
        normal = -normal;
    }
    Some(Plane {
        normal: normal.into(),
        offset: -normal.dot(&centroid),
    })
}

/// RANSAC for the dominant near-horizontal plane, refined by least squares on its inliers.
///
/// # Errors
/// [`CloudError::NoTablePlane`] when no horizontal plane holds a fifth of the sample.
pub fn fit_table_plane(frames: &[Frame], config: &CloudConfig) -> Result<Plane, CloudError> {
    let sample = plane_sample(frames);
    let mut rng = SplitMix(config.seed);
    let score_set: Vec<&Vector3<f64>> = if sample.len() <= PLANE_SCORE_POINTS {
        sample.iter().collect()
    } else {
        (0..PLANE_SCORE_POINTS)
            .map(|_| &sample[rng.below(sample.len())])
            .collect()
    };
    let min_cos = config.plane_max_tilt_rad.cos();
    let mut best: Option<(usize, Vector3<f64>, f64)> = None;
    for _ in 0..config.ransac_iterations {
        if sample.len() < 3 {
            break;
        }
        let (a, b, c) = (
            sample[rng.below(sample.len())],
            sample[rng.below(sample.len())],
            sample[rng.below(sample.len())],
        );
        let Some(mut normal) = (b - a).cross(&(c - a)).try_normalize(1e-12) else {
            continue;
        };
        if normal.z < 0.0 {
            normal = -normal;
        }
        if normal.z < min_cos {
            continue;
        }
        let offset = -normal.dot(&a);
        let inliers = score_set
            .iter()
            .filter(|p| (normal.dot(p) + offset).abs() < config.plane_threshold_m)
            .count();
        if best.is_none_or(|(n, _, _)| inliers > n) {
            best = Some((inliers, normal, offset));
        }
    }
    let (inliers, normal, offset) = best.unwrap_or((0, Vector3::z(), 0.0));
    if inliers * 5 < score_set.len() || score_set.is_empty() {
        return Err(CloudError::NoTablePlane {
            inliers,
            sampled: score_set.len(),
        });
    }
    let on_plane: Vec<Vector3<f64>> = sample
        .iter()
        .filter(|p| (normal.dot(p) + offset).abs() < config.plane_threshold_m)
        .copied()
        .collect();
    Ok(fit_plane(&on_plane).unwrap_or(Plane {
        normal: normal.into(),
        offset,
    }))
}

/// Per-voxel sums of one chunk of rows of one view.
#[derive(Default)]
struct VoxelSums {
    index: KeyMap<u32>,
    keys: Vec<u64>,
    sums: Vec<[f64; 3]>,
    counts: Vec<u32>,
}

impl VoxelSums {
    fn slot(&mut self, key: u64) -> usize {
        let next = self.keys.len() as u32;
        let slot = *self.index.entry(key).or_insert(next);
        if slot == next {
            self.keys.push(key);
            self.sums.push([0.0; 3]);
            self.counts.push(0);
        }
        slot as usize
    }
}

/// The 13 of a voxel's 26 neighbours that come after it in (x, y, z) order: every neighbouring
/// pair holds one of these offsets from its first voxel to its second.
const FORWARD_NEIGHBOURS: [(i64, i64, i64); 13] = [
    (0, 0, 1),
    (0, 1, -1),
    (0, 1, 0),
    (0, 1, 1),
    (1, -1, -1),
    (1, -1, 0),
    (1, -1, 1),
    (1, 0, -1),
    (1, 0, 0),
    (1, 0, 1),
    (1, 1, -1),
    (1, 1, 0),
    (1, 1, 1),
];

/// Rows per parallel work item when streaming a view.
const ROWS_PER_CHUNK: usize = 100;
/// Smallest widening of a box on each side, pixels.
const BOX_MARGIN_PX: f64 = 10.0;
/// Largest pixel stride, whatever the voxel size.
const MAX_PIXEL_STRIDE: usize = 8;

/// The pixel stride for one view: the largest that keeps `samples_per_voxel_edge` samples along
/// a voxel edge on a surface at the depth where the optical axis meets the table plane. The
/// spacing of samples on a surface facing the camera is `stride · depth / f`.
fn pixel_stride(frame: &Frame, plane: &Plane, config: &CloudConfig) -> usize {
    let normal = Vector3::from(plane.normal);
    let axis = frame.base_from_camera.rotation * Vector3::z();
    let origin = frame.base_from_camera.translation.vector;
    // origin + t · axis on the plane: normal · (origin + t · axis) + offset = 0.
    let along = normal.dot(&axis);
    let depth_m = -(normal.dot(&origin) + plane.offset) / along;
    let focal_px = frame.intrinsics.fx.min(frame.intrinsics.fy);
    let stride = config.voxel_m * focal_px / (config.samples_per_voxel_edge * depth_m);
    if stride.is_finite() && depth_m > 0.0 {
        // Finite and positive: the cast truncates to the whole stride below.
        (stride as usize).clamp(1, MAX_PIXEL_STRIDE)
    } else {
        1
    }
}

/// How one view's pixel grid is walked.
struct Walk {
    rays: Rays,
    /// Every `stride`-th pixel of every `stride`-th row.
    stride: usize,
    /// Pixel rectangles `[u0, v0, u1, v1)` whose pixels are lifted, within the image's border.
    regions: Vec<[usize; 4]>,
}

impl Walk {
    fn new(frame: &Frame, boxes: &[[f64; 4]], plane: &Plane, config: &CloudConfig) -> Self {
        let (w, h) = (f64::from(frame.depth.width), f64::from(frame.depth.height));
        let regions = boxes
            .iter()
            .filter_map(|b| {
                let margin =
                    (config.box_margin * (b[2] - b[0]).max(b[3] - b[1])).max(BOX_MARGIN_PX);
                // Clamped to the image first: the casts keep the (non-negative) pixel.
                let clamp = |x: f64, hi: f64| x.max(0.0).min(hi) as usize;
                let r = [
                    clamp((b[0] - margin).floor(), w),
                    clamp((b[1] - margin).floor(), h),
                    clamp((b[2] + margin).ceil(), w),
                    clamp((b[3] + margin).ceil(), h),
                ];
                (r[0] < r[2] && r[1] < r[3]).then_some(r)
            })
            .collect();
        Self {
            rays: Rays::new(&frame.intrinsics),
            stride: pixel_stride(frame, plane, config),
            regions,
        }
    }
}

/// Streams the rows `rows` of one view as `walk` says: drops table points, points too high and
/// flying pixels, transforms the rest to the base frame and sums them into voxels.
fn voxelize_rows(
    frame: &Frame,
    walk: &Walk,
    plane: &Plane,
    config: &CloudConfig,
    rows: std::ops::Range<usize>,
) -> VoxelSums {
    let (rays, stride) = (&walk.rays, walk.stride);
    let (w, h) = (frame.depth.width as usize, frame.depth.height as usize);
    let depth = &frame.depth.data;
    let camera_from_base = frame.base_from_camera.inverse();
    // The plane in the camera frame: n_c · p_c + d_c = 0.
    let normal = Vector3::from(plane.normal);
    let n_c = (camera_from_base.rotation * normal).cast::<f32>();
    let d_c = (normal.dot(&frame.base_from_camera.translation.vector) + plane.offset) as f32;
    // The rotation as a matrix: 9 multiply-adds per point instead of a quaternion product.
    let rotation = frame
        .base_from_camera
        .rotation
        .to_rotation_matrix()
        .into_inner()
        .cast::<f32>();
    let translation = frame.base_from_camera.translation.vector.cast::<f32>();
    let inv_voxel = 1.0 / config.voxel_m;
    let (low, high) = (config.plane_threshold_m as f32, config.max_height_m as f32);
    let jump = config.max_depth_jump_m;
    let valid = |d: f32| d.is_finite() && d > 0.0;
    let mut sums = VoxelSums::default();
    // The two voxels last summed into: a row crosses from one voxel into the next, and depth
    // noise on a surface near a voxel face flips points between the two, so most points land in
    // one of them and skip the hash lookup.
    let mut recent = [(u64::MAX, 0usize); 2];
    // Heights above the plane of one row, computed in a branch-free (vectorisable) pass: most
    // pixels are table and are rejected on this number alone. A missing depth (0 or NaN) gives
    // `d_c` or NaN here and is caught by the validity test of the second pass.
    let mut heights = vec![0.0f32; w];
    let mut spans: Vec<(usize, usize)> = Vec::with_capacity(walk.regions.len());
    for v in rows.filter(|&v| v > 0 && v + 1 < h && v % stride == 0) {
        let row = &depth[v * w..(v + 1) * w];
        // The row's columns inside the regions, as disjoint spans, each starting on the stride
        // and within the image's one-pixel border.
        spans.clear();
        spans.extend(
            walk.regions
                .iter()
                .filter(|r| r[1] <= v && v < r[3])
                .map(|r| (r[0].max(1).next_multiple_of(stride), r[2].min(w - 1))),
        );
        spans.sort_unstable();
        let mut merged_end = 0usize;
        for &(start, end) in &spans {
            let start = start.max(merged_end.next_multiple_of(stride));
            if start >= end {
                continue;
            }
            merged_end = end;
            let span = start..end;
            match rays {
                Rays::Pinhole { xs, ys } => {
                    let a = n_c.y * ys[v] + n_c.z;
                    for ((height, &d), &x) in heights[span.clone()]
                        .iter_mut()
                        .zip(&row[span.clone()])
                        .zip(&xs[span.clone()])
                    {
                        *height = d * (n_c.x * x + a) + d_c;
                    }
                }
                Rays::Table(table) => {
                    let table_row = &table[v * w + start..v * w + end];
                    for ((height, &d), &[x, y]) in heights[span.clone()]
                        .iter_mut()
                        .zip(&row[span.clone()])
                        .zip(table_row)
                    {
                        *height = d * (n_c.x * x + n_c.y * y + n_c.z) + d_c;
                    }
                }
            }
            for u in span.step_by(stride) {
                let height = heights[u];
                if !(height > low && height < high) {
                    continue;
                }
                let d = row[u];
                // Flying pixels: the pixel and its four grid neighbours must be valid and close in
                // depth.
                let close = |n: f32| valid(n) && (n - d).abs() <= jump;
                if !valid(d)
                    || !close(row[u - 1])
                    || !close(row[u + 1])
                    || !close(depth[(v - 1) * w + u])
                    || !close(depth[(v + 1) * w + u])
                {
                    continue;
                }
                let (x, y) = rays.at(u, v, w);
                let p = rotation * Vector3::new(x * d, y * d, d) + translation;
                // Biased to positive before the cast, so truncation is floor (`floor` itself is a
                // libm call on baseline x86-64); cast to i64, one instruction, where a cast to u64 is
                // a compare, two conversions and a select.
                let cell = |c: f32| (f64::from(c) * inv_voxel + BIAS_F) as i64 as u64 & KEY_MASK;
                let key = (cell(p.x) << 42) | (cell(p.y) << 21) | cell(p.z);
                if key != recent[0].0 {
                    if key == recent[1].0 {
                        recent.swap(0, 1);
                    } else {
                        recent = [(key, sums.slot(key)), recent[0]];
                    }
                }
                let slot = recent[0].1;
                let s = &mut sums.sums[slot];
                s[0] += f64::from(p.x);
                s[1] += f64::from(p.y);
                s[2] += f64::from(p.z);
                sums.counts[slot] += 1;
            }
        }
    }
    sums
}

/// Fuses the views into one voxel cloud above the table, removes outliers and clusters it.
///
/// # Errors
/// [`CloudError`] when there are no frames, a frame is malformed, or no table plane is seen.
pub fn fuse_views(frames: &[Frame], config: &CloudConfig) -> Result<FusedCloud, CloudError> {
    fuse(frames, None, config)
}

/// [`fuse_views`] lifting only the pixels inside the boxes of each view (`boxes[i]` are pixel
/// boxes `[x0, y0, x1, y1]` of `frames[i]`, widened by [`CloudConfig::box_margin`]): what lies
/// outside every box can match no target. A view without boxes adds no points; the table plane
/// is still fitted on whole views.
///
/// # Errors
/// As [`fuse_views`].
pub fn fuse_views_in_boxes(
    frames: &[Frame],
    boxes: &[Vec<[f64; 4]>],
    config: &CloudConfig,
) -> Result<FusedCloud, CloudError> {
    fuse(frames, Some(boxes), config)
}

fn fuse(
    frames: &[Frame],
    regions: Option<&[Vec<[f64; 4]>]>,
    config: &CloudConfig,
) -> Result<FusedCloud, CloudError> {
    if frames.is_empty() {
        return Err(CloudError::NoFrames);
    }
    for (index, frame) in frames.iter().enumerate() {
        let (dw, dh) = (frame.depth.width, frame.depth.height);
        let (iw, ih) = (frame.intrinsics.width, frame.intrinsics.height);
        if dw != iw || dh != ih || frame.depth.data.len() != dw as usize * dh as usize {
            return Err(CloudError::SizeMismatch {
                index,
                depth_w: dw,
                depth_h: dh,
                width: iw,
                height: ih,
            });
        }
    }
    let mut timings = StageTimings::default();
    let clock = Instant::now();
    let plane = fit_table_plane(frames, config)?;
    timings.plane_ms = ms(clock);

    let clock = Instant::now();
    let walks: Vec<Walk> = frames
        .iter()
        .enumerate()
        .map(|(i, f)| match regions {
            Some(regions) => {
                Walk::new(f, regions.get(i).map_or(&[], Vec::as_slice), &plane, config)
            }
            None => Walk::new(
                f,
                &[[
                    0.0,
                    0.0,
                    f64::from(f.depth.width),
                    f64::from(f.depth.height),
                ]],
                &plane,
                config,
            ),
        })
        .collect();
    let work: Vec<(usize, usize)> = frames
        .iter()
        .enumerate()
        .flat_map(|(i, f)| {
            (0..f.depth.height as usize)
                .step_by(ROWS_PER_CHUNK)
                .map(move |start| (i, start))
        })
        .collect();
    let partial: Vec<VoxelSums> = work
        .par_iter()
        .map(|&(i, start)| {
            let end = (start + ROWS_PER_CHUNK).min(frames[i].depth.height as usize);
            voxelize_rows(&frames[i], &walks[i], &plane, config, start..end)
        })
        .collect();
    timings.voxelize_ms = ms(clock);

    let clock = Instant::now();
    let mut merged = VoxelSums::default();
    for part in &partial {
        for ((key, sum), count) in part.keys.iter().zip(&part.sums).zip(&part.counts) {
            let slot = merged.slot(*key);
            for (m, s) in merged.sums[slot].iter_mut().zip(sum) {
                *m += s;
            }
            merged.counts[slot] += count;
        }
    }
    drop(partial);
    timings.merge_ms = ms(clock);

    let clock = Instant::now();
    // The occupied 26-neighbourhood of every voxel, found once and used by both outlier removal
    // and clustering. Adjacency is symmetric, so each pair is looked up once, from the voxel it
    // lies on the positive side of (13 hash lookups per voxel instead of 26), and the pairs are
    // then laid out per voxel (compressed rows).
    let n_voxels = merged.keys.len();
    let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(n_voxels * 6);
    for (slot, &key) in merged.keys.iter().enumerate() {
        let (x, y, z) = unpack(key);
        for (dx, dy, dz) in FORWARD_NEIGHBOURS {
            if let Some(&n) = merged.index.get(&pack(x + dx, y + dy, z + dz)) {
                // Slots are u32 by construction (VoxelSums::slot).
                pairs.push((slot as u32, n));
            }
        }
    }
    let mut offsets = vec![0usize; n_voxels + 1];
    for &(a, b) in &pairs {
        offsets[a as usize + 1] += 1;
        offsets[b as usize + 1] += 1;
    }
    for i in 0..n_voxels {
        offsets[i + 1] += offsets[i];
    }
    let mut adjacency = vec![0u32; offsets[n_voxels]];
    let mut cursor = offsets.clone();
    for &(a, b) in &pairs {
        adjacency[cursor[a as usize]] = b;
        cursor[a as usize] += 1;
        adjacency[cursor[b as usize]] = a;
        cursor[b as usize] += 1;
    }
    drop(pairs);
    let neighbours = |slot: usize| {
        adjacency[offsets[slot]..offsets[slot + 1]]
            .iter()
            .map(|&n| n as usize)
    };
    let keep: Vec<bool> = (0..merged.keys.len())
        .map(|slot| {
            merged.counts[slot] >= config.min_points_per_voxel
                && offsets[slot + 1] - offsets[slot] >= config.min_neighbour_voxels
        })
        .collect();
    // Renumber the kept voxels densely.
    let mut kept_index = vec![usize::MAX; keep.len()];
    let mut voxels = Vec::new();
    for slot in (0..keep.len()).filter(|s| keep[*s]) {
        kept_index[slot] = voxels.len();
        let n = f64::from(merged.counts[slot]);
        let s = merged.sums[slot];
        voxels.push(Voxel {
            centroid: [s[0] / n, s[1] / n, s[2] / n],
            points: merged.counts[slot],
        });
    }
    timings.outliers_ms = ms(clock);

    let clock = Instant::now();
    let mut label = vec![usize::MAX; keep.len()];
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    let mut stack = Vec::new();
    for seed in (0..keep.len()).filter(|s| keep[*s]) {
        if label[seed] != usize::MAX {
            continue;
        }
        let id = clusters.len();
        let mut members = Vec::new();
        label[seed] = id;
        stack.push(seed);
        while let Some(slot) = stack.pop() {
            members.push(kept_index[slot]);
            for n in neighbours(slot) {
                if keep[n] && label[n] == usize::MAX {
                    label[n] = id;
                    stack.push(n);
                }
            }
        }
        clusters.push(members);
    }
    clusters.retain(|c| c.len() >= config.min_cluster_voxels);
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    timings.cluster_ms = ms(clock);

    Ok(FusedCloud {
        plane,
        voxels,
        clusters,
        points_in: frames.iter().map(|f| f.depth.data.len()).sum(),
        timings,
    })
}

/// Milliseconds since `start`.
pub(crate) fn ms(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

/// Writes points as a binary little-endian PLY file (`x y z` floats), readable by Open3D,
/// CloudCompare and MeshLab.
///
/// # Errors
/// The writer's I/O error.
pub fn write_ply(
    mut out: impl std::io::Write,
    points: impl ExactSizeIterator<Item = [f32; 3]>,
) -> std::io::Result<()> {
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    )?;
    for p in points {
        for c in p {
            out.write_all(&c.to_le_bytes())?;
        }
    }
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{SynthObject, SynthScene};

    #[test]
    fn keys_round_trip() {
        for (x, y, z) in [(0, 0, 0), (-1, 5, -300), (100_000, -100_000, 7)] {
            assert_eq!(unpack(pack(x, y, z)), (x, y, z));
        }
    }

    #[test]
    fn forward_neighbours_and_their_opposites_are_the_26_neighbourhood() {
        let mut all: Vec<(i64, i64, i64)> = FORWARD_NEIGHBOURS
            .iter()
            .flat_map(|&(x, y, z)| [(x, y, z), (-x, -y, -z)])
            .collect();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), 26);
        assert!(!all.contains(&(0, 0, 0)));
        assert!(
            all.iter()
                .all(|&(x, y, z)| x.abs() <= 1 && y.abs() <= 1 && z.abs() <= 1)
        );
    }

    #[test]
    fn the_table_plane_is_found_at_its_height() {
        let scene =
            SynthScene::table_with(0.02, vec![SynthObject::sphere("apple", [0.5, 0.0], 0.04)]);
        let frames = scene.frames(0.0003, 3);
        let plane = fit_table_plane(&frames, &CloudConfig::default()).expect("table in view");
        assert!(plane.normal[2] > 0.999);
        assert!((plane.z_at(0.5, 0.1) - 0.02).abs() < 0.0015, "{plane:?}");
    }

    #[test]
    fn the_pixel_stride_keeps_samples_on_every_voxel_edge() {
        let scene = SynthScene::table_with(0.0, vec![]);
        // The top view, 0.75 m above the table.
        let mut frame = scene.frames(0.0, 1).remove(0);
        let plane = fit_table_plane(std::slice::from_ref(&frame), &CloudConfig::default())
            .expect("table in view");
        let config = CloudConfig::default();
        // 486 px wide: a 5 mm voxel spans 2.3 px at 0.75 m, fewer than 3.5 samples.
        assert_eq!(pixel_stride(&frame, &plane, &config), 1);
        // 1944 px wide: 9.3 px per voxel edge, stride 2 keeps 4.6 samples.
        frame.intrinsics = graspgraph_types::Intrinsics::zivid2();
        assert_eq!(pixel_stride(&frame, &plane, &config), 2);
        let coarse = CloudConfig {
            samples_per_voxel_edge: 1.0,
            ..CloudConfig::default()
        };
        assert_eq!(pixel_stride(&frame, &plane, &coarse), MAX_PIXEL_STRIDE);
        // A camera looking away from the table walks every pixel.
        frame.base_from_camera = graspgraph_types::Isometry3::translation(0.0, 0.0, 0.75);
        assert_eq!(pixel_stride(&frame, &plane, &config), 1);
    }

    #[test]
    fn separate_objects_become_separate_clusters() {
        let scene = SynthScene::table_with(
            0.0,
            vec![
                SynthObject::sphere("apple", [0.45, -0.12], 0.04),
                SynthObject::cuboid("block", [0.55, 0.12], [0.03, 0.03, 0.03]),
                SynthObject::cylinder("can", [0.65, -0.05], 0.035, 0.06),
            ],
        );
        let fused = fuse_views(&scene.frames(0.0003, 4), &CloudConfig::default()).expect("fused");
        assert_eq!(
            fused.clusters.len(),
            3,
            "{:?}",
            fused.clusters.iter().map(Vec::len).collect::<Vec<_>>()
        );
        // Every cluster lies above the table and near one object.
        for cluster in &fused.clusters {
            let n = cluster.len() as f64;
            let mean = cluster.iter().fold([0.0; 3], |acc, &i| {
                let c = fused.voxels[i].centroid;
                [acc[0] + c[0] / n, acc[1] + c[1] / n, acc[2] + c[2] / n]
            });
            assert!(mean[2] > 0.01);
            assert!(
                scene
                    .objects
                    .iter()
                    .any(|o| (o.xy[0] - mean[0]).hypot(o.xy[1] - mean[1]) < 0.03)
            );
        }
    }

    #[test]
    fn no_table_is_an_error() {
        let mut frames = SynthScene::table_with(0.0, vec![]).frames(0.0, 1);
        frames[0].depth.data.iter_mut().for_each(|d| *d = 0.0);
        assert!(matches!(
            fuse_views(&frames, &CloudConfig::default()),
            Err(CloudError::NoTablePlane { .. })
        ));
        assert!(matches!(
            fuse_views(&[], &CloudConfig::default()),
            Err(CloudError::NoFrames)
        ));
    }

    #[test]
    fn ply_has_a_header_and_twelve_bytes_per_point() {
        let mut out = Vec::new();
        write_ply(&mut out, [[0.0f32, 1.0, 2.0], [3.0, 4.0, 5.0]].into_iter()).expect("in memory");
        let header_end = out
            .windows(11)
            .position(|w| w == b"end_header\n")
            .expect("header")
            + 11;
        assert_eq!(out.len() - header_end, 24);
        assert!(String::from_utf8_lossy(&out[..header_end]).contains("element vertex 2"));
    }
}
