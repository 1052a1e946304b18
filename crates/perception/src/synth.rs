//! Test scenes: a ray-cast table with spheres, boxes and cylinders seen by a small RGB-D camera
//! from several vantage points, with ground-truth segmentation. For unit tests only; the
//! integration tests and the benchmark use the simulator's renderer.

use crate::geometry::base_from_camera_looking_at;
use graspgraph_types::{
    DepthImage, Frame, GroundTruthSegmentation, Intrinsics, Point3, SegmentLabel, Vector3,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr_lite::normal;

/// The solid of a test object, resting on the table.
#[derive(Debug, Clone, Copy)]
pub enum SynthShape {
    Sphere {
        radius: f64,
    },
    /// A box turned by `yaw` (radians) about the vertical through its centre.
    Cuboid {
        half: [f64; 3],
        yaw: f64,
    },
    Cylinder {
        radius: f64,
        half_height: f64,
    },
}

/// A named test object standing on the table at `xy`.
#[derive(Debug, Clone)]
pub struct SynthObject {
    pub name: String,
    pub xy: [f64; 2],
    pub shape: SynthShape,
    pub colour: [u8; 3],
    /// Centre height above the table top when resting on it (or on `on_top_of`'s top).
    pub lift: f64,
}

impl SynthObject {
    pub fn sphere(name: &str, xy: [f64; 2], radius: f64) -> Self {
        Self::new(
            name,
            xy,
            SynthShape::Sphere { radius },
            radius,
            [200, 40, 30],
        )
    }
    pub fn cuboid(name: &str, xy: [f64; 2], half: [f64; 3]) -> Self {
        Self::new(
            name,
            xy,
            SynthShape::Cuboid { half, yaw: 0.0 },
            half[2],
            [240, 240, 240],
        )
    }
    pub fn cylinder(name: &str, xy: [f64; 2], radius: f64, half_height: f64) -> Self {
        Self::new(
            name,
            xy,
            SynthShape::Cylinder {
                radius,
                half_height,
            },
            half_height,
            [40, 60, 200],
        )
    }
    fn new(name: &str, xy: [f64; 2], shape: SynthShape, lift: f64, colour: [u8; 3]) -> Self {
        Self {
            name: name.into(),
            xy,
            shape,
            colour,
            lift,
        }
    }
    pub fn with_colour(mut self, colour: [u8; 3]) -> Self {
        self.colour = colour;
        self
    }
    /// A cuboid turned by `yaw` radians about the vertical (other shapes are round about it).
    pub fn turned(mut self, yaw: f64) -> Self {
        if let SynthShape::Cuboid { yaw: turn, .. } = &mut self.shape {
            *turn = yaw;
        }
        self
    }
    /// Centre in the base frame.
    pub fn centre(&self, table_z: f64) -> Point3 {
        Point3::new(self.xy[0], self.xy[1], table_z + self.lift)
    }

    /// Ray parameter of the first hit of `origin + t·dir` (t > 0).
    fn hit(&self, table_z: f64, origin: &Point3, dir: &Vector3) -> Option<f64> {
        let c = self.centre(table_z);
        match self.shape {
            SynthShape::Sphere { radius } => {
                let oc = origin - c;
                let (a, b, cc) = (
                    dir.dot(dir),
                    2.0 * oc.dot(dir),
                    oc.dot(&oc) - radius * radius,
                );
                let disc = b * b - 4.0 * a * cc;
                (disc >= 0.0)
                    .then(|| (-b - disc.sqrt()) / (2.0 * a))
                    .filter(|t| *t > 0.0)
            }
            SynthShape::Cuboid { half, yaw } => {
                // The ray in the box's own axes, centred on it.
                let turn = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), -yaw);
                let (origin, dir) = (Point3::from(turn * (origin - c)), turn * dir);
                let c = Point3::origin();
                let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
                for axis in 0..3 {
                    let (lo, hi) = (c[axis] - half[axis], c[axis] + half[axis]);
                    if dir[axis].abs() < 1e-12 {
                        if origin[axis] < lo || origin[axis] > hi {
                            return None;
                        }
                    } else {
                        let (a, b) = (
                            (lo - origin[axis]) / dir[axis],
                            (hi - origin[axis]) / dir[axis],
                        );
                        t0 = t0.max(a.min(b));
                        t1 = t1.min(a.max(b));
                    }
                }
                (t0 <= t1 && t0 > 0.0).then_some(t0)
            }
            SynthShape::Cylinder {
                radius,
                half_height,
            } => {
                let mut best: Option<f64> = None;
                let (ox, oy) = (origin.x - c.x, origin.y - c.y);
                let a = dir.x * dir.x + dir.y * dir.y;
                if a > 1e-12 {
                    let b = 2.0 * (ox * dir.x + oy * dir.y);
                    let cc = ox * ox + oy * oy - radius * radius;
                    let disc = b * b - 4.0 * a * cc;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / (2.0 * a);
                        let z = origin.z + t * dir.z;
                        if t > 0.0 && (z - c.z).abs() <= half_height {
                            best = Some(t);
                        }
                    }
                }
                if dir.z.abs() > 1e-12 {
                    for cap in [c.z + half_height, c.z - half_height] {
                        let t = (cap - origin.z) / dir.z;
                        let (x, y) = (ox + t * dir.x, oy + t * dir.y);
                        if t > 0.0 && x * x + y * y <= radius * radius && best.is_none_or(|b| t < b)
                        {
                            best = Some(t);
                        }
                    }
                }
                best
            }
        }
    }
}

/// A table (x 0.1–1.0 m, y ±0.5 m) at `table_z` with objects on it.
pub struct SynthScene {
    pub table_z: f64,
    pub objects: Vec<SynthObject>,
    pub intrinsics: Intrinsics,
}

/// Tiny Box–Muller normal sampler (the tests need nothing more than rand's uniform draws).
mod rand_distr_lite {
    use rand::Rng;
    pub fn normal(rng: &mut impl Rng, sigma: f64) -> f64 {
        let u1: f64 = rng.random_range(f64::EPSILON..1.0);
        let u2: f64 = rng.random();
        sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

impl SynthScene {
    pub fn table_with(table_z: f64, objects: Vec<SynthObject>) -> Self {
        Self {
            table_z,
            objects,
            intrinsics: Intrinsics::small(),
        }
    }

    /// The scan vantage points: top, then `n - 1` oblique views around the workspace centre.
    pub fn vantage_points(&self, n: usize) -> Vec<([f64; 3], [f64; 3])> {
        let centre = [0.55, 0.0, self.table_z];
        (0..n)
            .map(|i| {
                if i == 0 {
                    ([0.55, 0.0, self.table_z + 0.75], centre)
                } else {
                    let azimuth = std::f64::consts::TAU * (i - 1) as f64 / (n - 1) as f64;
                    let (r, h) = (0.45, 0.5);
                    (
                        [
                            centre[0] + r * azimuth.cos(),
                            r * azimuth.sin(),
                            self.table_z + h,
                        ],
                        centre,
                    )
                }
            })
            .collect()
    }

    /// Renders one frame from `position` looking at `look_at`.
    pub fn render(&self, position: [f64; 3], look_at: [f64; 3], noise_m: f64, seed: u64) -> Frame {
        let intrinsics = self.intrinsics;
        let pose = base_from_camera_looking_at(position, look_at).expect("distinct points");
        let (w, h) = (intrinsics.width, intrinsics.height);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut depth = Vec::with_capacity((w * h) as usize);
        let mut ids = Vec::with_capacity((w * h) as usize);
        let mut rgb = image::RgbImage::new(w, h);
        let origin = Point3::from(pose.translation.vector);
        let table_id = self.objects.len() as u16 + 1;
        for v in 0..h {
            for u in 0..w {
                let ray_c = Vector3::new(
                    (f64::from(u) - intrinsics.cx) / intrinsics.fx,
                    (f64::from(v) - intrinsics.cy) / intrinsics.fy,
                    1.0,
                );
                let dir = pose.rotation * ray_c;
                let mut best: Option<(f64, u16, [u8; 3])> = None;
                for (i, o) in self.objects.iter().enumerate() {
                    if let Some(t) = o.hit(self.table_z, &origin, &dir)
                        && best.is_none_or(|b| t < b.0)
                    {
                        best = Some((t, i as u16 + 1, o.colour));
                    }
                }
                if dir.z < 0.0 {
                    let t = (self.table_z - origin.z) / dir.z;
                    let p = origin + t * dir;
                    if (0.1..=1.0).contains(&p.x)
                        && p.y.abs() <= 0.5
                        && best.is_none_or(|b| t < b.0)
                    {
                        best = Some((t, table_id, [150, 110, 70]));
                    }
                }
                match best {
                    Some((t, id, colour)) => {
                        depth.push((t + normal(&mut rng, noise_m)) as f32);
                        ids.push(id);
                        rgb.put_pixel(u, v, image::Rgb(colour));
                    }
                    None => {
                        depth.push(0.0);
                        ids.push(0);
                    }
                }
            }
        }
        let mut labels: Vec<SegmentLabel> = self
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| SegmentLabel {
                id: i as u16 + 1,
                body: o.name.clone(),
            })
            .collect();
        labels.push(SegmentLabel {
            id: table_id,
            body: "table".into(),
        });
        Frame {
            rgb,
            depth: DepthImage {
                width: w,
                height: h,
                data: depth,
            },
            intrinsics,
            base_from_camera: pose,
            ground_truth: Some(GroundTruthSegmentation { ids, labels }),
        }
    }

    /// Frames from the first `n` vantage points.
    pub fn frames(&self, noise_m: f64, n: usize) -> Vec<Frame> {
        self.vantage_points(n)
            .into_iter()
            .enumerate()
            .map(|(i, (p, l))| self.render(p, l, noise_m, i as u64))
            .collect()
    }
}
