//! The wrist camera's renderer: RGB with Lambert shading and shadows, depth in metres with noise
//! and missing pixels, and ground-truth instance segmentation, by analytic ray casting.
//!
//! Each body part is intersected exactly in its own frame, and only for the pixels inside its
//! projected screen rectangle; the table is a plane. Shadows come from one fixed directional light:
//! a hit point is shadowed when the ray towards the light meets a part, and only parts whose shadow
//! on the table plane covers the point's own shadow position are tested (a coarse grid of those).

use crate::body::Solid;
use crate::tag36h11;
use crate::world::World;
use graspgraph_types::{
    DepthImage, Frame, GroundTruthSegmentation, Intrinsics, Isometry3, Point3, SegmentLabel,
    Vector3,
};
use nalgebra::Matrix3;
use rayon::prelude::*;

/// Direction towards the light, base frame (from above, a little to the front left).
const LIGHT_DIRECTION: [f64; 3] = [0.35, 0.25, 1.0];
/// Nearest depth the camera measures, metres.
const NEAR_M: f64 = 0.05;
/// Height of the floor below the table top, metres (seen past the table's edges).
const FLOOR_DROP_M: f64 = 0.75;

/// Sensor imperfections of the depth image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Standard deviation of depth noise, metres (Zivid 2: well under a millimetre).
    pub depth_noise_std_m: f64,
    /// Fraction of pixels, chosen at random, with no depth.
    pub missing_fraction: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            depth_noise_std_m: 0.0005,
            missing_fraction: 0.002,
            seed: 0,
        }
    }
}

/// A body part ready for ray casting.
struct Target {
    /// Instance id (body index + 1).
    id: u16,
    /// Index of this target in the list.
    index: usize,
    /// Centre of the part in the base frame, and the radius of a sphere around it holding it.
    centre_in_base: Vector3,
    radius: f64,
    solid: Solid,
    /// Rotation from the camera frame into the part frame.
    part_from_camera: Matrix3<f64>,
    /// Camera origin in the part frame.
    origin_in_part: Vector3,
    /// Rotation from the part frame into the base frame (normals for shading).
    base_from_part: Matrix3<f64>,
    /// Rotation from the base frame into the part frame, for shadow rays.
    part_from_base_rot: Matrix3<f64>,
    /// The base frame's origin in the part frame.
    base_origin_in_part: Vector3,
    /// Direction towards the light in the part frame.
    light_in_part: Vector3,
    colour: [f64; 3],
    tag: Option<Tag>,
    /// Projected screen rectangle, inclusive.
    screen: [i64; 4],
    /// Rectangle of its shadow on the table plane: min x, min y, max x, max y.
    shadow_rect: [f64; 4],
}

/// What a shadow ray needs of a part, packed apart from [`Target`] so the shadow loop touches
/// little memory.
struct Caster {
    solid: Solid,
    /// Whether the part is convex (a convex part does not shadow itself where it faces the light).
    convex: bool,
    /// Rectangle of its shadow on the table plane: min x, min y, max x, max y.
    rect: [f64; 4],
    /// Centre in the base frame and the radius of a sphere holding the part.
    centre: Vector3,
    radius: f64,
    /// Rotation from the base frame into the part frame, and the base origin in the part frame.
    part_from_base_rot: Matrix3<f64>,
    base_origin_in_part: Vector3,
    /// Direction towards the light in the part frame.
    light_in_part: Vector3,
}

struct Tag {
    cells: [[bool; tag36h11::TOTAL_WIDTH]; tag36h11::TOTAL_WIDTH],
    half_m: f64,
}

struct Hit {
    t: f64,
    normal: Vector3,
    local: Vector3,
}

/// Renders the world as the camera at `base_from_camera` sees it.
pub fn render(
    world: &World,
    base_from_camera: &Isometry3,
    intrinsics: &Intrinsics,
    options: &RenderOptions,
) -> Frame {
    let light = Vector3::from(LIGHT_DIRECTION).normalize();
    let table_z = world.table().height_m;
    let targets = targets(world, base_from_camera, intrinsics, &light, table_z);
    let grid = ShadowGrid::new(&targets);
    let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![0f32; w * h];
    let mut ids = vec![0u16; w * h];
    let camera = base_from_camera.translation.vector;
    let base_from_camera_rot = base_from_camera.rotation.to_rotation_matrix().into_inner();
    let table = world.table();
    let casters: Vec<Caster> = targets
        .iter()
        .map(|t| Caster {
            solid: t.solid,
            convex: !matches!(t.solid, Solid::Tube { .. }),
            rect: t.shadow_rect,
            centre: t.centre_in_base,
            radius: t.radius,
            part_from_base_rot: t.part_from_base_rot,
            base_origin_in_part: t.base_origin_in_part,
            light_in_part: t.light_in_part,
        })
        .collect();
    let scene = Scene {
        casters: &casters,
        grid: &grid,
        light,
        shadow_slope: [-light.x / light.z, -light.y / light.z],
        table_z,
        table_rect: [
            table.centre_xy[0] - table.size_m[0] / 2.0,
            table.centre_xy[1] - table.size_m[1] / 2.0,
            table.centre_xy[0] + table.size_m[0] / 2.0,
            table.centre_xy[1] + table.size_m[1] / 2.0,
        ],
        table_colour: table.colour.map(f64::from),
    };
    rgb.par_chunks_mut(w * 3)
        .zip(depth.par_chunks_mut(w))
        .zip(ids.par_chunks_mut(w))
        .enumerate()
        .for_each(|(v, ((rgb_row, depth_row), id_row))| {
            let y = (v as f64 + 0.5 - intrinsics.cy) / intrinsics.fy;
            let x0 = (0.5 - intrinsics.cx) / intrinsics.fx;
            // The ray direction of pixel u in each part's frame is `start + u * step`.
            let row: Vec<(&Target, Vector3, Vector3)> = targets
                .iter()
                .filter(|t| t.screen[2] <= v as i64 && v as i64 <= t.screen[3])
                .map(|t| {
                    let start = t.part_from_camera * Vector3::new(x0, y, 1.0);
                    let step = t.part_from_camera.column(0) / intrinsics.fx;
                    (t, start, step)
                })
                .collect();
            let base_start = base_from_camera_rot * Vector3::new(x0, y, 1.0);
            let base_step = base_from_camera_rot.column(0) / intrinsics.fx;
            for u in 0..w {
                let mut best: Option<(&Target, f64, Face, Vector3)> = None;
                for (target, start, step) in &row {
                    if (u as i64) < target.screen[0] || (u as i64) > target.screen[1] {
                        continue;
                    }
                    let d = start + step * u as f64;
                    if let Some((t, face)) =
                        intersect(&target.solid, &target.origin_in_part, &d, NEAR_M)
                        && best.as_ref().is_none_or(|b| t < b.1)
                    {
                        best = Some((target, t, face, d));
                    }
                }
                let best = best.map(|(target, t, face, d)| {
                    let local = target.origin_in_part + d * t;
                    let hit = Hit {
                        t,
                        normal: face_normal(face, &local),
                        local,
                    };
                    (target, hit)
                });
                let dir_base = base_start + base_step * u as f64;
                let pixel = v * w + u;
                let noise = pixel_noise(options.seed, pixel as u64);
                let (colour, t, id, grazing) = match best {
                    Some((target, hit)) => {
                        let normal = target.base_from_part * hit.normal;
                        let point = camera + dir_base * hit.t;
                        let base_colour = surface_colour(target, &hit);
                        let lit = scene.shade(&point, &normal, Some(target.index));
                        let grazing = normal.dot(&dir_base).abs() / dir_base.norm() < 0.08;
                        (base_colour * lit, hit.t, target.id, grazing)
                    }
                    None => scene.background(&camera, &dir_base),
                };
                let out = &mut rgb_row[u * 3..u * 3 + 3];
                // `as` saturates: no clamp needed.
                for c in 0..3 {
                    out[c] = colour[c] as u8;
                }
                id_row[u] = id;
                let missing = noise.0 < options.missing_fraction || grazing || !t.is_finite();
                depth_row[u] = if missing {
                    0.0
                } else {
                    (t + noise.1 * options.depth_noise_std_m) as f32
                };
            }
        });
    let labels = world
        .bodies()
        .iter()
        .enumerate()
        .map(|(i, b)| SegmentLabel {
            id: (i + 1) as u16,
            body: b.name.clone(),
        })
        .collect();
    let rgb = image::RgbImage::from_raw(intrinsics.width, intrinsics.height, rgb)
        .unwrap_or_else(|| image::RgbImage::new(intrinsics.width, intrinsics.height));
    Frame {
        rgb,
        depth: DepthImage {
            width: intrinsics.width,
            height: intrinsics.height,
            data: depth,
        },
        intrinsics: *intrinsics,
        base_from_camera: *base_from_camera,
        ground_truth: Some(GroundTruthSegmentation { ids, labels }),
    }
}

/// Camera pose at `position` looking at `look_at`. The image's up direction is world up, or,
/// when looking straight down, away from the robot's base (the robot at the image's bottom).
pub fn look_at(position: [f64; 3], look_at: [f64; 3]) -> Isometry3 {
    let eye = Point3::from(position);
    let target = Point3::from(look_at);
    let z = (target - eye).normalize();
    let away = Vector3::new(target.x, target.y, 0.0);
    let up_hint = if z.z.abs() < 0.95 {
        Vector3::z()
    } else if away.norm() > 1e-6 {
        away.normalize()
    } else {
        -Vector3::y()
    };
    // Right-handed camera frame: x right, y down (away from up), z forward.
    let x = z.cross(&up_hint).normalize();
    let y = z.cross(&x);
    let rotation = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        eye.coords.into(),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

struct Scene<'a> {
    casters: &'a [Caster],
    grid: &'a ShadowGrid,
    light: Vector3,
    /// Horizontal shift per metre of height of a shadow on the table plane (−light.xy / light.z).
    shadow_slope: [f64; 2],
    table_z: f64,
    table_rect: [f64; 4],
    table_colour: [f64; 3],
}

impl Scene<'_> {
    /// Light reaching a point with the given normal: ambient plus direct light when unshadowed.
    /// `own` is the index of the part the point lies on.
    fn shade(&self, point: &Vector3, normal: &Vector3, own: Option<usize>) -> f64 {
        let lambert = normal.dot(&self.light).max(0.0);
        if lambert <= 0.0 {
            return 0.35;
        }
        let shadowed = self.in_shadow(point, own);
        0.35 + if shadowed { 0.0 } else { 0.65 * lambert }
    }

    /// Whether the light is blocked on its way to `point`. `own` is the part the point lies on:
    /// a convex part does not shadow itself where it faces the light.
    fn in_shadow(&self, point: &Vector3, own: Option<usize>) -> bool {
        let height = point.z - self.table_z;
        let sx = point.x + self.shadow_slope[0] * height;
        let sy = point.y + self.shadow_slope[1] * height;
        let origin = point + self.light * 1e-4;
        self.grid.candidates(sx, sy).iter().any(|&k| {
            let k = usize::from(k);
            let c = &self.casters[k];
            if own == Some(k) && c.convex {
                return false;
            }
            let r = &c.rect;
            if sx < r[0] || sx > r[2] || sy < r[1] || sy > r[3] {
                return false;
            }
            // Bounding-sphere test before the exact one: is the part's centre near the ray?
            let to_centre = c.centre - origin;
            let along = to_centre.dot(&self.light);
            if along < -c.radius || to_centre.norm_squared() - along * along > c.radius * c.radius {
                return false;
            }
            let o = c.part_from_base_rot * origin + c.base_origin_in_part;
            intersect(&c.solid, &o, &c.light_in_part, 1e-4).is_some()
        })
    }

    /// Colour and depth of a ray that meets no body: the table top, the floor or the far wall.
    /// Depth equals the ray parameter because camera-frame directions have z = 1.
    fn background(&self, camera: &Vector3, dir: &Vector3) -> ([f64; 3], f64, u16, bool) {
        if dir.z < -1e-9 {
            let t_table = (self.table_z - camera.z) / dir.z;
            let p = camera + dir * t_table;
            let r = &self.table_rect;
            let on_table = p.x >= r[0] && p.x <= r[2] && p.y >= r[1] && p.y <= r[3];
            if on_table && t_table > 0.0 {
                let lit = self.shade(&p, &Vector3::z(), None);
                let depth = t_table;
                return (scale(self.table_colour, lit), depth, 0, false);
            }
            let t_floor = (self.table_z - FLOOR_DROP_M - camera.z) / dir.z;
            if t_floor > 0.0 {
                return ([14.0, 14.0, 16.0], t_floor, 0, false);
            }
        }
        ([60.0, 64.0, 70.0], f64::INFINITY, 0, false)
    }
}

fn scale(c: [f64; 3], k: f64) -> [f64; 3] {
    [c[0] * k, c[1] * k, c[2] * k]
}

fn surface_colour(target: &Target, hit: &Hit) -> Colour {
    if let Some(tag) = &target.tag
        && hit.normal.z > 0.99
        && hit.local.x.abs() < tag.half_m
        && hit.local.y.abs() < tag.half_m
    {
        let n = tag36h11::TOTAL_WIDTH as f64;
        let cell = 2.0 * tag.half_m / n;
        let col = (((hit.local.x + tag.half_m) / cell) as usize).min(tag36h11::TOTAL_WIDTH - 1);
        let row = (((tag.half_m - hit.local.y) / cell) as usize).min(tag36h11::TOTAL_WIDTH - 1);
        return Colour(if tag.cells[row][col] {
            [235.0; 3]
        } else {
            [20.0; 3]
        });
    }
    Colour(target.colour)
}

/// An sRGB colour, 0–255 per channel. Shading scales it directly (no gamma round trip: a
/// `powf` per channel and pixel would cost more than the ray casting).
#[derive(Clone, Copy)]
struct Colour([f64; 3]);

impl std::ops::Mul<f64> for Colour {
    type Output = [f64; 3];
    fn mul(self, k: f64) -> [f64; 3] {
        scale(self.0, k)
    }
}

/// Two per-pixel random numbers from a hash: a uniform one in [0, 1) and one of zero mean and
/// unit variance (the sum of two uniforms, a triangular distribution: close enough to sensor
/// noise, and cheaper than a Gaussian sampler per pixel). A hash rather than a generator keeps
/// the rows independent for the parallel loop and the image the same for the same seed.
fn pixel_noise(seed: u64, pixel: u64) -> (f64, f64) {
    let mut z = seed ^ pixel.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    const UNIT: f64 = 1.0 / (1u64 << 21) as f64;
    let a = (z >> 43) as f64 * UNIT;
    let b = ((z >> 22) & 0x1F_FFFF) as f64 * UNIT;
    let c = (z & 0x1F_FFFF) as f64 * UNIT;
    // b + c − 1 has variance 1/6.
    (a, (b + c - 1.0) * 6f64.sqrt())
}

fn targets(
    world: &World,
    base_from_camera: &Isometry3,
    intrinsics: &Intrinsics,
    light: &Vector3,
    table_z: f64,
) -> Vec<Target> {
    let camera_from_base = base_from_camera.inverse();
    let mut out = Vec::new();
    for (i, (body, pose)) in world.placed_bodies().enumerate() {
        let parts = body.shape.parts();
        let top_part = parts
            .iter()
            .enumerate()
            .max_by(|a, b| {
                (a.1.offset.z + a.1.solid_half_height())
                    .total_cmp(&(b.1.offset.z + b.1.solid_half_height()))
            })
            .map(|(k, _)| k);
        for (k, part) in parts.iter().enumerate() {
            let base_from_part =
                pose * Isometry3::translation(part.offset.x, part.offset.y, part.offset.z);
            let camera_from_part = camera_from_base * base_from_part;
            let part_from_base = base_from_part.inverse();
            let part_from_camera = camera_from_part.inverse();
            let half = part.solid_half_extents();
            let corners: Vec<Point3> = (0..8)
                .map(|c| {
                    let s = |bit: usize| if c >> bit & 1 == 1 { 1.0 } else { -1.0 };
                    Point3::new(s(0) * half.x, s(1) * half.y, s(2) * half.z)
                })
                .collect();
            // Parts off screen still cast shadows into view: they keep an empty rectangle.
            let screen =
                screen_rect(&camera_from_part, &corners, intrinsics).unwrap_or([1, 0, 1, 0]);
            let shadow_rect = shadow_rect(&base_from_part, &corners, light, table_z);
            let tag = match (body.apriltag, top_part == Some(k)) {
                (Some(tag), true) => tag36h11::pattern(tag.id).map(|cells| Tag {
                    cells,
                    half_m: tag.size_m / 2.0,
                }),
                _ => None,
            };
            out.push(Target {
                id: (i + 1) as u16,
                index: out.len(),
                centre_in_base: base_from_part.translation.vector,
                radius: half.norm(),
                solid: part.solid,
                part_from_camera: part_from_camera.rotation.to_rotation_matrix().into_inner(),
                origin_in_part: part_from_camera.translation.vector,
                base_from_part: base_from_part.rotation.to_rotation_matrix().into_inner(),
                part_from_base_rot: part_from_base.rotation.to_rotation_matrix().into_inner(),
                base_origin_in_part: part_from_base.translation.vector,
                light_in_part: part_from_base.rotation * light,
                colour: body.colour.map(f64::from),
                tag,
                screen,
                shadow_rect,
            });
        }
    }
    out
}

/// The screen rectangle covering a part, `None` when it is wholly behind the camera or off
/// screen; the whole screen when it straddles the camera plane.
fn screen_rect(
    camera_from_part: &Isometry3,
    corners: &[Point3],
    intrinsics: &Intrinsics,
) -> Option<[i64; 4]> {
    let (w, h) = (i64::from(intrinsics.width), i64::from(intrinsics.height));
    let in_camera: Vec<Point3> = corners.iter().map(|c| camera_from_part * c).collect();
    if in_camera.iter().all(|p| p.z < NEAR_M) {
        return None;
    }
    if in_camera.iter().any(|p| p.z < NEAR_M) {
        return Some([0, w - 1, 0, h - 1]);
    }
    let mut r = [i64::MAX, i64::MIN, i64::MAX, i64::MIN];
    for p in &in_camera {
        let (u, v) = intrinsics.project(p)?;
        r[0] = r[0].min(u.floor() as i64 - 1);
        r[1] = r[1].max(u.ceil() as i64 + 1);
        r[2] = r[2].min(v.floor() as i64 - 1);
        r[3] = r[3].max(v.ceil() as i64 + 1);
    }
    let r = [r[0].max(0), r[1].min(w - 1), r[2].max(0), r[3].min(h - 1)];
    (r[0] <= r[1] && r[2] <= r[3]).then_some(r)
}

fn shadow_rect(
    base_from_part: &Isometry3,
    corners: &[Point3],
    light: &Vector3,
    table_z: f64,
) -> [f64; 4] {
    let mut r = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for c in corners {
        let p = base_from_part * c;
        let x = p.x - light.x / light.z * (p.z - table_z);
        let y = p.y - light.y / light.z * (p.z - table_z);
        // The part itself also covers its footprint (points below it on the plane).
        for (px, py) in [(x, y), (p.x, p.y)] {
            r[0] = r[0].min(px);
            r[1] = r[1].min(py);
            r[2] = r[2].max(px);
            r[3] = r[3].max(py);
        }
    }
    r
}

/// A uniform grid over the table plane listing the parts whose shadow may cover each cell.
struct ShadowGrid {
    origin: [f64; 2],
    /// Cells per metre.
    per_cell: f64,
    size: [usize; 2],
    /// Cell `c` lists `items[starts[c]..starts[c + 1]]` (one flat array: fewer cache misses
    /// than a vector per cell).
    starts: Vec<u32>,
    items: Vec<u16>,
}

impl ShadowGrid {
    const CELL_M: f64 = 0.02;

    fn new(targets: &[Target]) -> Self {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for t in targets {
            lo = [lo[0].min(t.shadow_rect[0]), lo[1].min(t.shadow_rect[1])];
            hi = [hi[0].max(t.shadow_rect[2]), hi[1].max(t.shadow_rect[3])];
        }
        if targets.is_empty() {
            return Self {
                origin: [0.0; 2],
                per_cell: 1.0 / Self::CELL_M,
                size: [0, 0],
                starts: vec![0],
                items: Vec::new(),
            };
        }
        let nx = (((hi[0] - lo[0]) / Self::CELL_M).ceil() as usize + 1).min(512);
        let ny = (((hi[1] - lo[1]) / Self::CELL_M).ceil() as usize + 1).min(512);
        let cell_m = ((hi[0] - lo[0]) / nx as f64)
            .max((hi[1] - lo[1]) / ny as f64)
            .max(Self::CELL_M);
        let mut cells = vec![Vec::new(); nx * ny];
        for (k, t) in targets.iter().enumerate() {
            let cx0 = ((t.shadow_rect[0] - lo[0]) / cell_m) as usize;
            let cy0 = ((t.shadow_rect[1] - lo[1]) / cell_m) as usize;
            let cx1 = (((t.shadow_rect[2] - lo[0]) / cell_m) as usize).min(nx - 1);
            let cy1 = (((t.shadow_rect[3] - lo[1]) / cell_m) as usize).min(ny - 1);
            for cy in cy0..=cy1 {
                for cx in cx0..=cx1 {
                    cells[cy * nx + cx].push(k as u16);
                }
            }
        }
        let mut starts = Vec::with_capacity(cells.len() + 1);
        let mut items = Vec::new();
        for cell in cells {
            starts.push(items.len() as u32);
            items.extend(cell);
        }
        starts.push(items.len() as u32);
        Self {
            origin: lo,
            per_cell: 1.0 / cell_m,
            size: [nx, ny],
            starts,
            items,
        }
    }

    fn candidates(&self, x: f64, y: f64) -> &[u16] {
        let fx = (x - self.origin[0]) * self.per_cell;
        let fy = (y - self.origin[1]) * self.per_cell;
        if fx < 0.0 || fy < 0.0 {
            return &[];
        }
        let (cx, cy) = (fx as usize, fy as usize);
        if cx >= self.size[0] || cy >= self.size[1] {
            return &[];
        }
        let c = cy * self.size[0] + cx;
        &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
    }
}

/// Which surface of a solid a ray met.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Face {
    /// A sphere's surface.
    Sphere,
    /// A box face: axis and sign of its normal.
    Box(usize, f64),
    /// A cylinder's side, from outside (`true`) or a tube's inner wall (`false`).
    Lateral(bool),
    /// A flat cap; the sign of its normal's z.
    Cap(f64),
}

/// Outward normal of a solid at a local point on the given face.
fn face_normal(face: Face, p: &Vector3) -> Vector3 {
    match face {
        Face::Sphere => p.normalize(),
        Face::Box(axis, sign) => match axis {
            0 => Vector3::new(sign, 0.0, 0.0),
            1 => Vector3::new(0.0, sign, 0.0),
            _ => Vector3::new(0.0, 0.0, sign),
        },
        Face::Lateral(outside) => {
            let radial = Vector3::new(p.x, p.y, 0.0).normalize();
            if outside { radial } else { -radial }
        }
        Face::Cap(sign) => Vector3::new(0.0, 0.0, sign),
    }
}

/// Nearest intersection beyond `t_min` of the ray `o + t d` with a solid in its own frame: the
/// ray parameter and the face.
fn intersect(solid: &Solid, o: &Vector3, d: &Vector3, t_min: f64) -> Option<(f64, Face)> {
    match *solid {
        Solid::Sphere(r) => {
            let a = d.dot(d);
            let b = o.dot(d);
            let c = o.dot(o) - r * r;
            let disc = b * b - a * c;
            if disc < 0.0 {
                return None;
            }
            let sq = disc.sqrt();
            let t = [(-b - sq) / a, (-b + sq) / a]
                .into_iter()
                .find(|&t| t > t_min)?;
            Some((t, Face::Sphere))
        }
        Solid::Box(h) => {
            let mut t0 = t_min;
            let mut t1 = f64::INFINITY;
            let mut axis = 3;
            for k in 0..3 {
                if d[k].abs() < 1e-12 {
                    if o[k].abs() > h[k] {
                        return None;
                    }
                    continue;
                }
                let inv = 1.0 / d[k];
                let (mut a, mut b) = ((-h[k] - o[k]) * inv, (h[k] - o[k]) * inv);
                if a > b {
                    std::mem::swap(&mut a, &mut b);
                }
                if a > t0 {
                    t0 = a;
                    axis = k;
                }
                t1 = t1.min(b);
                if t0 > t1 {
                    return None;
                }
            }
            if axis == 3 {
                return None; // the ray starts inside the box
            }
            Some((t0, Face::Box(axis, if d[axis] > 0.0 { -1.0 } else { 1.0 })))
        }
        Solid::Cylinder {
            radius,
            half_height,
        } => {
            let mut best = None;
            lateral(o, d, radius, half_height, t_min, true, &mut best);
            cap(o, d, half_height, 0.0, radius, t_min, &mut best);
            cap(o, d, -half_height, 0.0, radius, t_min, &mut best);
            best
        }
        Solid::Tube {
            outer,
            inner,
            half_height,
        } => {
            let mut best = None;
            lateral(o, d, outer, half_height, t_min, true, &mut best);
            lateral(o, d, inner, half_height, t_min, false, &mut best);
            cap(o, d, half_height, inner, outer, t_min, &mut best);
            cap(o, d, -half_height, inner, outer, t_min, &mut best);
            best
        }
    }
}

/// Hit of the lateral surface of a z-cylinder: the entering root for the outside (`outside`),
/// the leaving root for the inner wall of a tube.
fn lateral(
    o: &Vector3,
    d: &Vector3,
    r: f64,
    hh: f64,
    t_min: f64,
    outside: bool,
    best: &mut Option<(f64, Face)>,
) {
    let a = d.x * d.x + d.y * d.y;
    if a < 1e-14 {
        return;
    }
    let b = o.x * d.x + o.y * d.y;
    let c = o.x * o.x + o.y * o.y - r * r;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return;
    }
    let sq = disc.sqrt();
    let t = if outside {
        (-b - sq) / a
    } else {
        (-b + sq) / a
    };
    if t <= t_min || best.is_some_and(|(bt, _)| bt <= t) {
        return;
    }
    if (o.z + d.z * t).abs() > hh {
        return;
    }
    *best = Some((t, Face::Lateral(outside)));
}

/// Hit of a horizontal annulus (a disc when `r_in` is 0) at height `z`.
fn cap(
    o: &Vector3,
    d: &Vector3,
    z: f64,
    r_in: f64,
    r_out: f64,
    t_min: f64,
    best: &mut Option<(f64, Face)>,
) {
    if d.z.abs() < 1e-14 {
        return;
    }
    let t = (z - o.z) / d.z;
    if t <= t_min || best.is_some_and(|(bt, _)| bt <= t) {
        return;
    }
    let (x, y) = (o.x + d.x * t, o.y + d.y * t);
    let r2 = x * x + y * y;
    if r2 > r_out * r_out || r2 < r_in * r_in {
        return;
    }
    *best = Some((t, Face::Cap(z.signum())));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_hit_each_solid_at_the_right_distance() {
        let o = Vector3::new(0.0, 0.0, 1.0);
        let d = Vector3::new(0.0, 0.0, -1.0);
        let sphere = intersect(&Solid::Sphere(0.1), &o, &d, 0.0).expect("hits the sphere");
        assert!((sphere.0 - 0.9).abs() < 1e-12 && sphere.1 == Face::Sphere);
        let cube =
            intersect(&Solid::Box(Vector3::new(0.1, 0.1, 0.2)), &o, &d, 0.0).expect("hits the box");
        assert!((cube.0 - 0.8).abs() < 1e-12 && cube.1 == Face::Box(2, 1.0));
        let cyl = Solid::Cylinder {
            radius: 0.05,
            half_height: 0.1,
        };
        assert!((intersect(&cyl, &o, &d, 0.0).expect("cap").0 - 0.9).abs() < 1e-12);
        let tube = Solid::Tube {
            outer: 0.1,
            inner: 0.09,
            half_height: 0.1,
        };
        assert!(
            intersect(&tube, &o, &d, 0.0).is_none(),
            "straight down the hole"
        );
        let side = Vector3::new(1.0, 0.0, 0.0);
        let from_side =
            intersect(&tube, &side, &Vector3::new(-1.0, 0.0, 0.0), 0.0).expect("outer wall");
        assert!((from_side.0 - 0.9).abs() < 1e-12 && from_side.1 == Face::Lateral(true));
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let pose = look_at([0.0, -0.6, 1.0], [0.0, -0.6, 0.0]);
        let axis = pose.rotation * Vector3::z();
        assert!((axis - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
        let oblique = look_at([0.5, -0.6, 0.6], [0.0, -0.6, 0.0]);
        let forward = oblique.rotation * Vector3::z();
        let expected = Vector3::new(-0.5, 0.0, -0.6).normalize();
        assert!((forward - expected).norm() < 1e-9);
        // Image "down" (camera +y) points downwards in the world for an oblique view.
        assert!((oblique.rotation * Vector3::y()).z < 0.0);
    }
}
