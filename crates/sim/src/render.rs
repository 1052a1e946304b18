//! The wrist camera's renderer: RGB with Lambert shading and shadows, depth in metres with noise
//! and missing pixels, and ground-truth instance segmentation, by analytic ray casting.
//!
//! Each body part is intersected exactly in its own frame. A row of the image is cast part by
//! part, each part visiting only the pixels where the plane through the row's rays cuts its
//! bounding box, keeping the nearest hit per pixel; then the row is shaded. The table is a
//! plane. Shadows come from one fixed directional light: a point is shadowed when the ray
//! towards the light meets a part. A shadow map of 8 mm blocks over the table plane lists
//! the parts whose shadow may fall in each block, so only those are tested, and marks the
//! blocks one convex part shadows wholly, where table points need no test at all. Flat faces
//! are shaded from colours computed once per face. The images are the same as a ray test per
//! pixel against every part gives.

use crate::body::Solid;
use crate::tag36h11;
use crate::world::{Table, World};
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
    solid: Solid,
    /// Rotation from the camera frame into the part frame.
    part_from_camera: Matrix3<f64>,
    /// Camera origin in the part frame.
    origin_in_part: Vector3,
    /// Rotation from the part frame into the base frame (normals for shading).
    base_from_part: Matrix3<f64>,
    colour: [f64; 3],
    tag: Option<Tag>,
    /// Projected screen rectangle, inclusive.
    screen: [i64; 4],
    /// Corners of the part's bounding box in the camera frame (for each row's pixel interval).
    corners_in_camera: [Vector3; 8],
    /// Shading of the flat faces −x, +x, −y, +y, −z, +z (a box's faces, a cylinder's caps),
    /// which is the same all over each face but for shadows.
    flat: [FlatFace; 6],
}

/// The shading of a flat face of a part.
#[derive(Debug, Clone, Copy)]
struct FlatFace {
    /// Outward normal, base frame.
    normal: Vector3,
    /// Its colour in direct light, and in shadow (or facing away from the light).
    lit: [u8; 3],
    dark: [u8; 3],
    /// Whether it faces the light.
    faces_light: bool,
}

/// What a shadow ray needs of a part, packed apart from [`Target`] so the shadow loop touches
/// little memory.
struct Caster {
    solid: Solid,
    /// Whether the part is convex (a convex part does not shadow itself where it faces the light).
    convex: bool,
    /// Bounding rectangle of its shadow on the table plane: min x, min y, max x, max y.
    rect: [f64; 4],
    /// Rotation from the base frame into the part frame, and the base origin in the part frame.
    part_from_base_rot: Matrix3<f64>,
    base_origin_in_part: Vector3,
    /// Direction towards the light in the part frame.
    light_in_part: Vector3,
    /// For a box whose slabs the light crosses (no component of `light_in_part` near zero),
    /// the components' reciprocals.
    inverse_light: Option<[f64; 3]>,
    /// Convex hull, counter-clockwise, of the shadow of the part's bounding box on the table
    /// plane: it holds the part's shadow.
    hull: Vec<[f64; 2]>,
}

impl Caster {
    /// Whether the ray from `origin` (base frame) towards the light meets the part.
    #[inline(never)]
    fn blocks(&self, origin: &Vector3) -> bool {
        let o = self.part_from_base_rot * origin + self.base_origin_in_part;
        match (self.solid, self.inverse_light) {
            // The slab test of `intersect_box` with its divisions done once per part.
            (Solid::Box(h), Some(inv)) => {
                let (mut t0, mut t1, mut entered) = (1e-4, f64::INFINITY, false);
                for k in 0..3 {
                    let (a, b) = ((-h[k] - o[k]) * inv[k], (h[k] - o[k]) * inv[k]);
                    let (entry, exit) = if inv[k] > 0.0 { (a, b) } else { (b, a) };
                    if entry > t0 {
                        t0 = entry;
                        entered = true;
                    }
                    if exit < t1 {
                        t1 = exit;
                    }
                }
                entered && t0 <= t1
            }
            _ => intersect(&self.solid, &o, &self.light_in_part, 1e-4).is_some(),
        }
    }

    /// Whether the hull may overlap the axis-aligned rectangle `r` (min x, min y, max x, max y):
    /// false only when a hull edge or a rectangle side separates them.
    fn hull_touches(&self, r: &[f64; 4]) -> bool {
        let c = &self.rect;
        if r[2] < c[0] || r[0] > c[2] || r[3] < c[1] || r[1] > c[3] {
            return false;
        }
        let n = self.hull.len();
        (0..n).all(|i| {
            let (a, b) = (self.hull[i], self.hull[(i + 1) % n]);
            // Outward normal of a counter-clockwise edge; the rectangle corner furthest inside.
            let (nx, ny) = (b[1] - a[1], a[0] - b[0]);
            let x = if nx > 0.0 { r[0] } else { r[2] };
            let y = if ny > 0.0 { r[1] } else { r[3] };
            nx * (x - a[0]) + ny * (y - a[1]) <= 0.0
        })
    }
}

struct Tag {
    cells: [[bool; tag36h11::TOTAL_WIDTH]; tag36h11::TOTAL_WIDTH],
    half_m: f64,
}

struct Hit {
    normal: Vector3,
    local: Vector3,
}

/// The nearest surface seen so far at a pixel of the row being rendered.
#[derive(Clone, Copy)]
struct Nearest {
    t: f64,
    /// Index of the target, `u32::MAX` for none.
    target: u32,
    face: Face,
}

const NOTHING: Nearest = Nearest {
    t: f64::INFINITY,
    target: u32::MAX,
    face: Face::Sphere,
};

/// Renders the world as the camera at `base_from_camera` sees it (the module doc says how).
pub fn render(
    world: &World,
    base_from_camera: &Isometry3,
    intrinsics: &Intrinsics,
    options: &RenderOptions,
) -> Frame {
    let light = Vector3::from(LIGHT_DIRECTION).normalize();
    let table = world.table();
    let table_z = table.height_m;
    let (targets, casters) = targets(world, base_from_camera, intrinsics, &light, table_z);
    let shadows = ShadowMap::new(&casters, &light, table_z);
    let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
    keep_freed_frames();
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![0f32; w * h];
    let mut ids = vec![0u16; w * h];
    let camera = base_from_camera.translation.vector;
    let base_from_camera_rot = base_from_camera.rotation.to_rotation_matrix().into_inner();
    let scene = Scene::new(&casters, &shadows, light, table);
    // Pixel (u, v) looks along the ray through (u, v) itself: the OpenCV convention of the
    // intrinsics (integer coordinates at pixel centres) that the perception layer lifts with.
    let x0 = -intrinsics.cx / intrinsics.fx;
    rgb.par_chunks_mut(w * 3)
        .zip(depth.par_chunks_mut(w))
        .zip(ids.par_chunks_mut(w))
        .enumerate()
        .for_each_init(
            || (vec![NOTHING; w], vec![0.0; w]),
            |(nearest, ranges), (v, ((rgb_row, depth_row), id_row))| {
                let y = (v as f64 - intrinsics.cy) / intrinsics.fy;
                nearest.fill(NOTHING);
                for (k, target) in targets.iter().enumerate() {
                    let Some((u0, u1)) = row_interval(target, v as i64, y, intrinsics) else {
                        continue;
                    };
                    // The ray direction of pixel u in the part's frame is `start + u * step`.
                    let start = target.part_from_camera * Vector3::new(x0, y, 1.0);
                    let step = target.part_from_camera.column(0) / intrinsics.fx;
                    let row = Span {
                        pixels: &mut nearest[u0..=u1],
                        u0,
                        start,
                        step,
                        target: k as u32,
                    };
                    let o = &target.origin_in_part;
                    // One loop per kind of solid, so that the loop holds no dispatch.
                    match target.solid {
                        Solid::Box(h) => match BoxSlabs::along(&h, o, &row.ray(u0), &row.ray(u1)) {
                            Some(slabs) => row.cast(|d| slabs.intersect(d, NEAR_M)),
                            None => row.cast(|d| intersect_box(&h, o, d, NEAR_M)),
                        },
                        solid => row.cast(|d| intersect(&solid, o, d, NEAR_M)),
                    }
                }
                let base_start = base_from_camera_rot * Vector3::new(x0, y, 1.0);
                let base_step = base_from_camera_rot.column(0) / intrinsics.fx;
                let pixels = nearest
                    .iter()
                    .zip(rgb_row.chunks_exact_mut(3))
                    .zip(id_row.iter_mut())
                    .zip(ranges.iter_mut())
                    .enumerate();
                // Neighbouring pixels mostly look up the same shadow block.
                let (mut on_parts, mut on_table) = (BlockCursor::NONE, BlockCursor::NONE);
                for (u, (((best, rgb_out), id_out), range)) in pixels {
                    let dir_base = base_start + base_step * u as f64;
                    let target = targets.get(best.target as usize);
                    // A flat face without a tag: its shading is known but for shadows.
                    let flat = best
                        .face
                        .flat()
                        .filter(|_| target.is_some_and(|t| t.tag.is_none()));
                    let (colour, t, id, grazing) = match (target, flat) {
                        (Some(target), Some(flat)) => {
                            let face = &target.flat[flat];
                            let lit = face.faces_light
                                && !scene.in_shadow(
                                    &(camera + dir_base * best.t),
                                    best.target as usize,
                                    &mut on_parts,
                                );
                            let colour = if lit { face.lit } else { face.dark };
                            let grazing = face.normal.dot(&dir_base).abs() / dir_base.norm() < 0.08;
                            (colour, best.t, target.id, grazing)
                        }
                        (Some(target), None) => {
                            let d = target.part_from_camera
                                * Vector3::new(x0 + u as f64 / intrinsics.fx, y, 1.0);
                            let local = target.origin_in_part + d * best.t;
                            let hit = Hit {
                                normal: face_normal(best.face, &local),
                                local,
                            };
                            let normal = match best.face {
                                // Flat faces: a column of the rotation.
                                Face::Box(axis, sign) => target.base_from_part.column(axis) * sign,
                                Face::Cap(sign) => target.base_from_part.column(2) * sign,
                                _ => target.base_from_part * hit.normal,
                            };
                            let point = camera + dir_base * best.t;
                            let base_colour = surface_colour(target, &hit);
                            let lit =
                                scene.shade(&point, &normal, best.target as usize, &mut on_parts);
                            let grazing = normal.dot(&dir_base).abs() / dir_base.norm() < 0.08;
                            (to_rgb(base_colour * lit), best.t, target.id, grazing)
                        }
                        (None, _) => {
                            let (colour, t) = scene.background(&camera, &dir_base, &mut on_table);
                            (colour, t, 0, false)
                        }
                    };
                    rgb_out.copy_from_slice(&colour);
                    *id_out = id;
                    // The sensor misses surfaces seen edge-on.
                    *range = if grazing { f64::INFINITY } else { t };
                }
                sensor_noise(depth_row, ranges, (v * w) as u32, options);
            },
        );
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

/// Lets the allocator reuse the memory of dropped frames instead of returning it to the system.
///
/// A Zivid 2 frame is 21 MB in three buffers. glibc serves blocks that large from fresh memory
/// mappings and unmaps them when they are freed, so every frame's pages were faulted in anew:
/// 5,000 page faults, measured at 11 ms per frame on this machine (a third of the render budget).
/// Freeing a mapped block raises glibc's mmap threshold to its size (up to 32 MiB) and its trim
/// threshold to twice that; after one such block, frames come from the heap and their memory
/// stays there for the next frame. Done once per process; other allocators are not affected.
fn keep_freed_frames() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // Just under 32 MiB with glibc's chunk header and page rounding.
        drop(std::hint::black_box(vec![0u8; (32 << 20) - (64 << 10)]));
    });
}

/// The pixels of a row that one target may cover, with the target's rays.
struct Span<'a> {
    /// The nearest hits so far of pixels `u0..`.
    pixels: &'a mut [Nearest],
    u0: usize,
    /// The ray direction of pixel `u` in the part's frame is `start + u * step`.
    start: Vector3,
    step: Vector3,
    target: u32,
}

impl Span<'_> {
    /// The ray direction of pixel `u`.
    #[inline]
    fn ray(&self, u: usize) -> Vector3 {
        self.start + self.step * u as f64
    }

    /// Keeps the target's hits (from `hit`, a ray direction's parameter and face) nearer than
    /// those so far.
    #[inline]
    fn cast(self, hit: impl Fn(&Vector3) -> Option<(f64, Face)>) {
        let (start, step) = (self.start, self.step);
        for (u, best) in (self.u0..).zip(self.pixels.iter_mut()) {
            let d = start + step * u as f64;
            if let Some((t, face)) = hit(&d)
                && t < best.t
            {
                *best = Nearest {
                    t,
                    target: self.target,
                    face,
                };
            }
        }
    }
}

/// The pixels `u0..=u1` of the row whose rays have camera-frame directions `(x, y, 1)` where the
/// rays may meet the target: where the plane through those rays cuts the target's bounding box
/// (a convex polygon; its rays' `x` range lies between those of its vertices), widened by a
/// pixel and kept within the target's screen rectangle. `None` when the plane misses the box.
fn row_interval(
    target: &Target,
    v: i64,
    y: f64,
    intrinsics: &Intrinsics,
) -> Option<(usize, usize)> {
    let s = &target.screen;
    if v < s[2] || v > s[3] {
        return None;
    }
    let c = &target.corners_in_camera;
    // Signed distance (up to scale) of each corner from the row's plane Y = y Z.
    let side = c.map(|p| p.y - y * p.z);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut cut = false;
    for a in 0..8 {
        for bit in [1, 2, 4] {
            let b = a | bit;
            // Edges from corner a to the corner across one axis; the plane crosses the edge when
            // its ends lie on different sides (then the difference of sides is not zero).
            if b == a || (side[a] > 0.0) == (side[b] > 0.0) {
                continue;
            }
            let p = c[a] + (c[b] - c[a]) * (side[a] / (side[a] - side[b]));
            if p.z < NEAR_M {
                // The box reaches behind the camera: the whole screen rectangle.
                return Some((s[0] as usize, s[1] as usize));
            }
            cut = true;
            lo = lo.min(p.x / p.z);
            hi = hi.max(p.x / p.z);
        }
    }
    if !cut {
        return None;
    }
    let u0 = ((lo * intrinsics.fx + intrinsics.cx).floor() as i64 - 1).max(s[0]);
    let u1 = ((hi * intrinsics.fx + intrinsics.cx).ceil() as i64 + 1).min(s[1]);
    (u0 <= u1).then_some((u0 as usize, u1 as usize))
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
    shadows: &'a ShadowMap,
    light: Vector3,
    /// Horizontal shift per metre of height of a shadow on the table plane (−light.xy / light.z).
    shadow_slope: [f64; 2],
    table_z: f64,
    table_rect: [f64; 4],
    /// The table's colour where it is lit and where it is in shadow.
    table_lit: [u8; 3],
    table_shadowed: [u8; 3],
}

/// Share of the light that reaches shadowed surfaces (and those facing away from the light).
const AMBIENT: f64 = 0.35;

impl<'a> Scene<'a> {
    fn new(casters: &'a [Caster], shadows: &'a ShadowMap, light: Vector3, table: &Table) -> Self {
        let table_colour = table.colour.map(f64::from);
        Self {
            casters,
            shadows,
            light,
            shadow_slope: [-light.x / light.z, -light.y / light.z],
            table_z: table.height_m,
            table_rect: [
                table.centre_xy[0] - table.size_m[0] / 2.0,
                table.centre_xy[1] - table.size_m[1] / 2.0,
                table.centre_xy[0] + table.size_m[0] / 2.0,
                table.centre_xy[1] + table.size_m[1] / 2.0,
            ],
            // The table faces up: the light meets it at `light.z`.
            table_lit: to_rgb(scale(table_colour, AMBIENT + (1.0 - AMBIENT) * light.z)),
            table_shadowed: to_rgb(scale(table_colour, AMBIENT)),
        }
    }

    /// Light reaching a point on part `own` with the given normal: ambient, plus direct light
    /// when unshadowed.
    fn shade(
        &self,
        point: &Vector3,
        normal: &Vector3,
        own: usize,
        cursor: &mut BlockCursor,
    ) -> f64 {
        let lambert = normal.dot(&self.light).max(0.0);
        if lambert <= 0.0 {
            return AMBIENT;
        }
        let shadowed = self.in_shadow(point, own, cursor);
        AMBIENT
            + if shadowed {
                0.0
            } else {
                (1.0 - AMBIENT) * lambert
            }
    }

    /// Whether the light is blocked on its way to `point`, on part `own`.
    #[inline(always)]
    fn in_shadow(&self, point: &Vector3, own: usize, cursor: &mut BlockCursor) -> bool {
        let height = point.z - self.table_z;
        let sx = point.x + self.shadow_slope[0] * height;
        let sy = point.y + self.shadow_slope[1] * height;
        self.shadows
            .block(sx, sy, cursor)
            .is_some_and(|block| self.blocked(block, point, [sx, sy], Some(own)))
    }

    /// Whether the light is blocked on its way to `point`, whose shadow on the table plane is
    /// `shadow_xy`, in `block`, by one of the block's candidates. `own` is the part the point
    /// lies on (`None` for the table): a convex part does not shadow itself where it faces the
    /// light.
    #[inline]
    fn blocked(
        &self,
        block: Block,
        point: &Vector3,
        shadow_xy: [f64; 2],
        own: Option<usize>,
    ) -> bool {
        let [sx, sy] = shadow_xy;
        let origin = point + self.light * 1e-4;
        self.shadows.candidates(block).iter().any(|&k| {
            let k = usize::from(k);
            let c = &self.casters[k];
            if own == Some(k) && c.convex {
                return false;
            }
            let r = &c.rect;
            if sx < r[0] || sx > r[2] || sy < r[1] || sy > r[3] {
                return false;
            }
            c.blocks(&origin)
        })
    }

    /// Whether the table point (x, y) is in shadow.
    #[inline]
    fn table_in_shadow(&self, x: f64, y: f64, cursor: &mut BlockCursor) -> bool {
        // The table faces up, and its points are their own shadow points.
        self.shadows.block(x, y, cursor).is_some_and(|block| {
            block.full || self.blocked(block, &Vector3::new(x, y, self.table_z), [x, y], None)
        })
    }

    /// Colour and depth of a ray that meets no body: the table top, the floor or the far wall.
    /// Depth equals the ray parameter because camera-frame directions have z = 1.
    #[inline]
    fn background(
        &self,
        camera: &Vector3,
        dir: &Vector3,
        cursor: &mut BlockCursor,
    ) -> ([u8; 3], f64) {
        if dir.z < -1e-9 {
            let t_table = (self.table_z - camera.z) / dir.z;
            let (x, y) = (camera.x + dir.x * t_table, camera.y + dir.y * t_table);
            let r = &self.table_rect;
            let on_table = x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3];
            if on_table && t_table > 0.0 {
                let colour = if self.table_in_shadow(x, y, cursor) {
                    self.table_shadowed
                } else {
                    self.table_lit
                };
                return (colour, t_table);
            }
            let t_floor = (self.table_z - FLOOR_DROP_M - camera.z) / dir.z;
            if t_floor > 0.0 {
                return ([14, 14, 16], t_floor);
            }
        }
        ([60, 64, 70], f64::INFINITY)
    }
}

/// An sRGB colour as bytes; `as` saturates, so no clamp is needed.
fn to_rgb(c: [f64; 3]) -> [u8; 3] {
    c.map(|c| c as u8)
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

/// The depth row of the true ranges `ranges` (infinite where the sensor sees nothing): noise
/// added, and a random `missing_fraction` of the pixels missing (0). `first_pixel` is the row's
/// first pixel's index in the image.
///
/// Per pixel, two 32-bit hashes of the seed and the pixel index give a uniform number (does
/// the pixel go missing?) and two more whose sum, less its mean, has a triangular distribution
/// of unit variance: close enough to sensor noise, and cheaper than a Gaussian sampler. Hashes
/// rather than a generator keep the rows independent for the parallel loop and the image the
/// same for the same seed. The two 32-bit hashes cost fewer instructions than the 64-bit hash
/// with unsigned-to-float conversions they replaced (measured with callgrind).
fn sensor_noise(depth: &mut [f32], ranges: &[f64], first_pixel: u32, options: &RenderOptions) {
    // Hash of the 64-bit seed to 32 bits.
    let seed = (options.seed ^ (options.seed >> 32)) as u32;
    let seed = mix32(seed ^ 0x9E37_79B9);
    // A pixel goes missing when the top 24 bits of its first hash fall under this.
    let missing = (options.missing_fraction.clamp(0.0, 1.0) * f64::from(1u32 << 24)).ceil() as u32;
    // Two 16-bit uniforms summed: mean 65535, variance 2 · (65536² − 1) / 12.
    let unit = 6f64.sqrt() / 65536.0 * options.depth_noise_std_m;
    for (k, (out, &range)) in depth.iter_mut().zip(ranges).enumerate() {
        let pixel = first_pixel.wrapping_add(k as u32).wrapping_mul(2);
        let (h1, h2) = (mix32(pixel ^ seed), mix32((pixel | 1) ^ seed));
        let noise = ((h2 >> 16) as i32 + (h2 & 0xFFFF) as i32 - 65535) as f64 * unit;
        *out = if (h1 >> 8) < missing || !range.is_finite() {
            0.0
        } else {
            (range + noise) as f32
        };
    }
}

/// A 32-bit integer hash with good avalanche (Wellons's "lowbias32" constants).
fn mix32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7FEB_352D);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846C_A68B);
    x ^ (x >> 16)
}

/// The parts to cast primary rays at, and the same parts as shadow casters (index for index).
fn targets(
    world: &World,
    base_from_camera: &Isometry3,
    intrinsics: &Intrinsics,
    light: &Vector3,
    table_z: f64,
) -> (Vec<Target>, Vec<Caster>) {
    let camera_from_base = base_from_camera.inverse();
    let mut targets = Vec::new();
    let mut casters = Vec::new();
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
            let corners: [Point3; 8] = std::array::from_fn(|c| {
                let s = |bit: usize| if c >> bit & 1 == 1 { 1.0 } else { -1.0 };
                Point3::new(s(0) * half.x, s(1) * half.y, s(2) * half.z)
            });
            // Parts off screen still cast shadows into view: they keep an empty rectangle.
            let screen =
                screen_rect(&camera_from_part, &corners, intrinsics).unwrap_or([1, 0, 1, 0]);
            let tag = match (body.apriltag, top_part == Some(k)) {
                (Some(tag), true) => tag36h11::pattern(tag.id).map(|cells| Tag {
                    cells,
                    half_m: tag.size_m / 2.0,
                }),
                _ => None,
            };
            targets.push(Target {
                id: (i + 1) as u16,
                solid: part.solid,
                part_from_camera: part_from_camera.rotation.to_rotation_matrix().into_inner(),
                origin_in_part: part_from_camera.translation.vector,
                base_from_part: base_from_part.rotation.to_rotation_matrix().into_inner(),
                colour: body.colour.map(f64::from),
                tag,
                screen,
                corners_in_camera: corners.map(|c| (camera_from_part * c).coords),
                flat: std::array::from_fn(|f| {
                    let rotation = base_from_part.rotation.to_rotation_matrix();
                    let sign = if f % 2 == 1 { 1.0 } else { -1.0 };
                    let normal = rotation.matrix().column(f / 2) * sign;
                    let lambert = normal.dot(light).max(0.0);
                    let colour = body.colour.map(f64::from);
                    FlatFace {
                        normal,
                        lit: to_rgb(scale(colour, AMBIENT + (1.0 - AMBIENT) * lambert)),
                        dark: to_rgb(scale(colour, AMBIENT)),
                        faces_light: lambert > 0.0,
                    }
                }),
            });
            let hull = shadow_hull(&corners.map(|c| base_from_part * c), light, table_z);
            let light_in_part = part_from_base.rotation * light;
            casters.push(Caster {
                solid: part.solid,
                convex: !matches!(part.solid, Solid::Tube { .. }),
                rect: bounds(&hull),
                part_from_base_rot: part_from_base.rotation.to_rotation_matrix().into_inner(),
                base_origin_in_part: part_from_base.translation.vector,
                light_in_part,
                inverse_light: (matches!(part.solid, Solid::Box(_))
                    && light_in_part.iter().all(|l| l.abs() >= 1e-12))
                .then(|| light_in_part.map(|l| 1.0 / l).into()),
                hull,
            });
        }
    }
    (targets, casters)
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

/// Convex hull, counter-clockwise, of the shadows on the table plane of points in the base frame
/// (Andrew's monotone chain: eight points do not call for a geometry library).
fn shadow_hull(points: &[Point3; 8], light: &Vector3, table_z: f64) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points
        .iter()
        .map(|p| {
            let drop = (p.z - table_z) / light.z;
            [p.x - light.x * drop, p.y - light.y * drop]
        })
        .collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    // Lower chain left to right, then upper chain right to left.
    for chain in [p.clone(), p.iter().rev().copied().collect()] {
        let floor = hull.len();
        for q in chain {
            while hull.len() >= floor + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    if hull.len() < 3 {
        // Degenerate (a part seen edge-on by the light): the points' bounding box holds them.
        let r = bounds(&p);
        return vec![[r[0], r[1]], [r[2], r[1]], [r[2], r[3]], [r[0], r[3]]];
    }
    hull
}

/// Bounding rectangle of points: min x, min y, max x, max y.
fn bounds(points: &[[f64; 2]]) -> [f64; 4] {
    points.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |r, p| {
            [
                r[0].min(p[0]),
                r[1].min(p[1]),
                r[2].max(p[0]),
                r[3].max(p[1]),
            ]
        },
    )
}

/// Square blocks over the table plane, each listing the parts whose shadow may touch it (their
/// shadow hull overlaps the block) and saying whether one of them shadows all of the block's
/// table surface: then a table point there needs no ray test. A part shadows a block wholly
/// when it is convex and the rays from the block's four corners meet it (the table points whose
/// rays meet a convex part form a convex region: its shadow).
struct ShadowMap {
    origin: [f64; 2],
    /// Blocks per metre.
    per_block: f64,
    /// Blocks along x and y, and the same as floats (for the range test of a lookup).
    size: [usize; 2],
    size_f64: [f64; 2],
    blocks: Vec<Block>,
    /// The blocks' candidate lists end to end (one flat array: fewer cache misses than a
    /// vector per block).
    items: Vec<u16>,
}

/// The block of a [`ShadowMap`] lookup: its indices along x and y (as floats, compared with a
/// point's block coordinates, whose integer parts they are) and what it holds.
#[derive(Debug, Clone, Copy)]
struct BlockCursor {
    cell: [f64; 2],
    block: Option<Block>,
}

impl BlockCursor {
    /// No block yet (no point falls in a cell at infinity).
    const NONE: Self = Self {
        cell: [f64::INFINITY; 2],
        block: None,
    };
}

/// One block of a [`ShadowMap`]: its candidates are `items[start..start + len]`.
#[derive(Debug, Clone, Copy)]
struct Block {
    start: u32,
    len: u32,
    /// Whether a table point in the block is in shadow for sure.
    full: bool,
}

impl ShadowMap {
    /// Side of a block, metres: small enough that few blocks straddle a shadow's edge, large
    /// enough that classifying them costs little next to the pixels.
    const BLOCK_M: f64 = 0.008;
    /// Most blocks along a side (far-flung shadows make the blocks larger instead).
    const MAX_BLOCKS: usize = 1024;

    fn new(casters: &[Caster], light: &Vector3, table_z: f64) -> Self {
        let all = casters.iter().fold(
            [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ],
            |r, c| {
                [
                    r[0].min(c.rect[0]),
                    r[1].min(c.rect[1]),
                    r[2].max(c.rect[2]),
                    r[3].max(c.rect[3]),
                ]
            },
        );
        if !all.iter().all(|x| x.is_finite()) {
            // No casters.
            return Self {
                origin: [0.0; 2],
                per_block: 1.0 / Self::BLOCK_M,
                size: [0, 0],
                size_f64: [0.0; 2],
                blocks: Vec::new(),
                items: Vec::new(),
            };
        }
        let span = [all[2] - all[0], all[3] - all[1]];
        let block_m = (span[0].max(span[1]) / Self::MAX_BLOCKS as f64).max(Self::BLOCK_M);
        let nx = (span[0] / block_m) as usize + 1;
        let ny = (span[1] / block_m) as usize + 1;
        let origin = [all[0], all[1]];
        let block_rect = |bx: usize, by: usize| {
            let x = origin[0] + bx as f64 * block_m;
            let y = origin[1] + by as f64 * block_m;
            [x, y, x + block_m, y + block_m]
        };
        let mut lists = vec![Vec::new(); nx * ny];
        for (k, c) in casters.iter().enumerate() {
            let bx0 = ((c.rect[0] - origin[0]) / block_m) as usize;
            let by0 = ((c.rect[1] - origin[1]) / block_m) as usize;
            let bx1 = (((c.rect[2] - origin[0]) / block_m) as usize).min(nx - 1);
            let by1 = (((c.rect[3] - origin[1]) / block_m) as usize).min(ny - 1);
            for by in by0..=by1 {
                for bx in bx0..=bx1 {
                    if c.hull_touches(&block_rect(bx, by)) {
                        lists[by * nx + bx].push(k as u16);
                    }
                }
            }
        }
        let full: Vec<bool> = lists
            .par_iter()
            .enumerate()
            .map(|(b, list)| {
                let r = block_rect(b % nx, b / nx);
                let corners = [[r[0], r[1]], [r[2], r[1]], [r[0], r[3]], [r[2], r[3]]]
                    .map(|[x, y]| Vector3::new(x, y, table_z) + light * 1e-4);
                list.iter().any(|&k| {
                    let c = &casters[usize::from(k)];
                    c.convex && corners.iter().all(|o| c.blocks(o))
                })
            })
            .collect();
        let mut blocks = Vec::with_capacity(lists.len());
        let mut items = Vec::new();
        for (list, full) in lists.into_iter().zip(full) {
            blocks.push(Block {
                start: items.len() as u32,
                len: list.len() as u32,
                full,
            });
            items.extend(list);
        }
        Self {
            origin,
            per_block: 1.0 / block_m,
            size: [nx, ny],
            size_f64: [nx as f64, ny as f64],
            blocks,
            items,
        }
    }

    /// The block holding the table-plane point (x, y), `None` where no part's shadow may fall.
    /// `cursor` holds the block of an earlier lookup, returned again while the points stay in it.
    #[inline]
    fn block(&self, x: f64, y: f64, cursor: &mut BlockCursor) -> Option<Block> {
        let fx = (x - self.origin[0]) * self.per_block;
        let fy = (y - self.origin[1]) * self.per_block;
        let [bx, by] = cursor.cell;
        if fx >= bx && fx < bx + 1.0 && fy >= by && fy < by + 1.0 {
            return cursor.block;
        }
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.size_f64[0] && fy < self.size_f64[1]) {
            return None;
        }
        // In range: the casts truncate without saturating (cheaper than casts to usize).
        let (bx, by) = (fx as u32, fy as u32);
        let block = self.blocks[by as usize * self.size[0] + bx as usize];
        let block = (block.len > 0).then_some(block);
        *cursor = BlockCursor {
            cell: [f64::from(bx), f64::from(by)],
            block,
        };
        block
    }

    /// The parts whose shadow may touch the block.
    fn candidates(&self, block: Block) -> &[u16] {
        let start = block.start as usize;
        &self.items[start..start + block.len as usize]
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

impl Face {
    /// The index of a flat face in [`Target::flat`]; `None` for a curved one.
    fn flat(self) -> Option<usize> {
        match self {
            Face::Box(axis, sign) => Some(2 * axis + usize::from(sign > 0.0)),
            Face::Cap(sign) => Some(4 + usize::from(sign > 0.0)),
            Face::Sphere | Face::Lateral(_) => None,
        }
    }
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
        Solid::Box(h) => intersect_box(&h, o, d, t_min),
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

/// Nearest intersection beyond `t_min` of the ray `o + t d` with the box of half extents `h`
/// (slabs: the ray is inside the box between the last entry and the first exit).
#[inline]
fn intersect_box(h: &Vector3, o: &Vector3, d: &Vector3, t_min: f64) -> Option<(f64, Face)> {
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
        let (a, b) = ((-h[k] - o[k]) * inv, (h[k] - o[k]) * inv);
        let (entry, exit) = if a > b { (b, a) } else { (a, b) };
        if entry > t0 {
            t0 = entry;
            axis = k;
        }
        if exit < t1 {
            t1 = exit;
        }
    }
    if axis == 3 || t0 > t1 {
        return None; // the ray misses the box, or starts inside it
    }
    Some((t0, Face::Box(axis, if d[axis] > 0.0 { -1.0 } else { 1.0 })))
}

/// A box's slabs for the rays of a span whose direction components keep their signs (and stay
/// off zero) along it: then the face by which each slab is entered is known, and
/// [`BoxSlabs::intersect`] gives what [`intersect_box`] gives with fewer tests.
struct BoxSlabs {
    /// Numerators of the ray parameters where the rays enter and leave each slab.
    entry: Vector3,
    exit: Vector3,
    /// Sign of the normal of the face by which the rays enter each slab.
    face_sign: [f64; 3],
}

impl BoxSlabs {
    /// The slabs of the box of half extents `h` seen from `o` for the rays from direction
    /// `first` to `last` (the directions along a span change linearly, so their components
    /// lie between those of its ends); `None` if a component changes sign or nears zero.
    fn along(h: &Vector3, o: &Vector3, first: &Vector3, last: &Vector3) -> Option<Self> {
        let steady = (0..3).all(|k| {
            (first[k] > 0.0) == (last[k] > 0.0) && first[k].abs() >= 1e-12 && last[k].abs() >= 1e-12
        });
        steady.then(|| {
            let (near, far) = ((-h - o), (h - o));
            let pick = |k: usize, forward: bool| if forward { near[k] } else { far[k] };
            Self {
                entry: Vector3::from_fn(|k, _| pick(k, first[k] > 0.0)),
                exit: Vector3::from_fn(|k, _| pick(k, first[k] <= 0.0)),
                face_sign: std::array::from_fn(|k| if first[k] > 0.0 { -1.0 } else { 1.0 }),
            }
        })
    }

    #[inline]
    fn intersect(&self, d: &Vector3, t_min: f64) -> Option<(f64, Face)> {
        let mut t0 = t_min;
        let mut t1 = f64::INFINITY;
        let mut axis = 3;
        for k in 0..3 {
            let inv = 1.0 / d[k];
            let (entry, exit) = (self.entry[k] * inv, self.exit[k] * inv);
            if entry > t0 {
                t0 = entry;
                axis = k;
            }
            if exit < t1 {
                t1 = exit;
            }
        }
        if axis == 3 || t0 > t1 {
            return None; // the ray misses the box, or starts inside it
        }
        Some((t0, Face::Box(axis, self.face_sign[axis])))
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
    fn the_shadow_map_agrees_with_a_ray_test_at_every_table_point() {
        use crate::body::{Body, BodyShape};
        use crate::world::Placement;
        let table = Table {
            height_m: 0.1,
            centre_xy: [0.0, -0.6],
            size_m: [1.0, 0.8],
            colour: [200, 180, 140],
        };
        let mut world = World::new(table);
        let shapes = [
            BodyShape::Box {
                size_m: [0.12, 0.05, 0.08],
            },
            BodyShape::Sphere { radius_m: 0.04 },
            BodyShape::Cylinder {
                radius_m: 0.03,
                height_m: 0.15,
            },
            BodyShape::Container {
                size_m: [0.2, 0.16, 0.1],
                round: true,
                wall_m: 0.005,
            },
        ];
        for (k, shape) in shapes.into_iter().enumerate() {
            let body = Body {
                name: format!("body_{k}"),
                shape,
                colour: [90, 90, 200],
                category: "object".to_string(),
                mass_kg: 0.1,
                aliases: Vec::new(),
                apriltag: None,
                fixed: false,
            };
            let xy = [-0.3 + 0.2 * k as f64, -0.6 + 0.05 * k as f64];
            world
                .add_body(
                    body,
                    Placement::Table {
                        xy,
                        yaw: 0.4 * k as f64,
                    },
                )
                .expect("the bodies stand apart on the table");
        }
        let light = Vector3::from(LIGHT_DIRECTION).normalize();
        // Straight above the box.
        let camera = look_at([-0.3, -0.6, 0.9], [-0.3, -0.6, table.height_m]);
        let intrinsics = Intrinsics::small();
        let (_, casters) = targets(&world, &camera, &intrinsics, &light, table.height_m);
        let shadows = ShadowMap::new(&casters, &light, table.height_m);
        let scene = Scene::new(&casters, &shadows, light, &table);
        let (mut shadowed, mut full) = (0, 0);
        let mut cursor = BlockCursor::NONE;
        // Every 2 mm over the bodies and their shadows.
        for i in 0..400 {
            for j in 0..150 {
                let (x, y) = (-0.4 + 0.002 * f64::from(i), -0.75 + 0.002 * f64::from(j));
                let origin = Vector3::new(x, y, table.height_m) + light * 1e-4;
                let by_ray = casters.iter().any(|c| c.blocks(&origin));
                assert_eq!(
                    scene.table_in_shadow(x, y, &mut cursor),
                    by_ray,
                    "table point ({x}, {y})"
                );
                shadowed += usize::from(by_ray);
                full += usize::from(shadows.block(x, y, &mut cursor).is_some_and(|b| b.full));
            }
        }
        // The bodies' shadows cover thousands of the points, most of them in blocks that need
        // no ray test.
        assert!(shadowed > 3000, "{shadowed} points in shadow");
        assert!(
            full > shadowed / 2,
            "{full} of {shadowed} in wholly shadowed blocks"
        );
        // And the renderer draws the table darker in the box's shadow than beside it.
        let frame = render(&world, &camera, &intrinsics, &RenderOptions::default());
        let colour = |x: f64, y: f64| {
            let p = camera.inverse() * Point3::new(x, y, table.height_m);
            let (u, v) = intrinsics.project(&p).expect("in front of the camera");
            frame.rgb.get_pixel(u as u32, v as u32).0
        };
        // The box spans x −0.36..−0.24 and y −0.625..−0.575; its shadow reaches 2.8 cm further
        // towards −x and 2 cm towards −y.
        assert_eq!(colour(-0.375, -0.62), scene.table_shadowed);
        assert_eq!(colour(-0.225, -0.58), scene.table_lit);
        let sum = |c: [u8; 3]| c.iter().map(|&c| u32::from(c)).sum::<u32>();
        assert!(sum(scene.table_shadowed) < sum(scene.table_lit) / 2);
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
