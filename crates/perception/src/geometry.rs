//! Camera geometry: pixel rays (pinhole with Brown–Conrady distortion), the hand-eye chain
//! base → flange → camera, robust depth at a pixel, and depth → organised point cloud in the
//! robot's base frame.

use graspgraph_types::{
    CameraMount, DepthImage, Frame, Intrinsics, Isometry3, Point3, UnitQuaternion, Vector3,
};
use nalgebra::{Matrix3, Rotation3};

/// Why a pixel could not be lifted to 3D.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GeometryError {
    /// The pixel lies outside the image.
    #[error("pixel ({u:.1}, {v:.1}) lies outside the {width}x{height} image")]
    OutsideImage {
        /// Column.
        u: f64,
        /// Row.
        v: f64,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// No valid depth near the pixel (a hole in the depth image).
    #[error(
        "no valid depth within {radius_px} px of pixel ({u:.0}, {v:.0}): the depth camera saw nothing there; ask for a point on a visible surface"
    )]
    NoDepth {
        /// Column.
        u: f64,
        /// Row.
        v: f64,
        /// Half-size of the searched window.
        radius_px: u32,
    },
}

/// The camera pose in the base frame from the flange pose and the hand-eye mount:
/// `base_from_camera = base_from_flange · flange_from_camera`.
pub fn base_from_camera(base_from_flange: &Isometry3, mount: &CameraMount) -> Isometry3 {
    base_from_flange * mount.flange_from_camera
}

/// The pose of a camera at `position` whose optical axis (z) points at `look_at`, image x to the
/// right and image y downwards (towards base −z); looking straight down, image y points to base −x.
/// Both points are in the base frame, metres. `None` when the two points coincide.
pub fn base_from_camera_looking_at(position: [f64; 3], look_at: [f64; 3]) -> Option<Isometry3> {
    let eye = Vector3::from(position);
    let z = (Vector3::from(look_at) - eye).try_normalize(1e-9)?;
    let x = z
        .cross(&Vector3::z())
        .try_normalize(1e-6)
        .or_else(|| z.cross(&Vector3::x()).try_normalize(1e-6))?;
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Some(Isometry3::from_parts(
        eye.into(),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// Whether the intrinsics carry any distortion.
fn is_distorted(intrinsics: &Intrinsics) -> bool {
    intrinsics.distortion.iter().any(|k| *k != 0.0)
}

/// Applies Brown–Conrady distortion to normalised coordinates.
fn distort(k: &[f64; 5], x: f64, y: f64) -> (f64, f64) {
    let [k1, k2, p1, p2, k3] = *k;
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    (
        x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    )
}

/// The normalised ray `(x/z, y/z)` seen at pixel (u, v): the pixel undistorted by fixed-point
/// iteration (the usual inverse of Brown–Conrady; converges in a few steps for camera-grade
/// distortion).
pub fn pixel_to_ray(intrinsics: &Intrinsics, u: f64, v: f64) -> (f64, f64) {
    let xd = (u - intrinsics.cx) / intrinsics.fx;
    let yd = (v - intrinsics.cy) / intrinsics.fy;
    if !is_distorted(intrinsics) {
        return (xd, yd);
    }
    let (mut x, mut y) = (xd, yd);
    for _ in 0..20 {
        let (dx, dy) = distort(&intrinsics.distortion, x, y);
        x += xd - dx;
        y += yd - dy;
    }
    (x, y)
}

/// The pixel a camera-frame point projects to, with distortion; `None` behind the camera.
pub fn project(intrinsics: &Intrinsics, point_in_camera: &Point3) -> Option<(f64, f64)> {
    if point_in_camera.z <= 1e-9 {
        return None;
    }
    let (x, y) = (
        point_in_camera.x / point_in_camera.z,
        point_in_camera.y / point_in_camera.z,
    );
    let (xd, yd) = if is_distorted(intrinsics) {
        distort(&intrinsics.distortion, x, y)
    } else {
        (x, y)
    };
    Some((
        intrinsics.fx * xd + intrinsics.cx,
        intrinsics.fy * yd + intrinsics.cy,
    ))
}

/// Median of the valid depths in the `(2r+1)²` window around pixel (u, v): robust to holes
/// (missing pixels are skipped) and to single wrong pixels; at an object's edge it takes the
/// surface that covers most of the window.
pub fn robust_depth(depth: &DepthImage, u: u32, v: u32, radius_px: u32) -> Option<f32> {
    let (u0, u1) = (
        u.saturating_sub(radius_px),
        (u + radius_px).min(depth.width.saturating_sub(1)),
    );
    let (v0, v1) = (
        v.saturating_sub(radius_px),
        (v + radius_px).min(depth.height.saturating_sub(1)),
    );
    let mut values: Vec<f32> = (v0..=v1)
        .flat_map(|y| (u0..=u1).map(move |x| (x, y)))
        .filter_map(|(x, y)| depth.get(x, y))
        .collect();
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    let (_, median, _) = values.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*median)
}

/// Half-size of the window [`lift_pixel`] takes the depth median over (7×7 pixels).
pub const DEPTH_WINDOW_RADIUS_PX: u32 = 3;

/// The base-frame point seen at pixel (u, v) of the frame, with the robust depth around it.
///
/// # Errors
/// [`GeometryError::OutsideImage`] or [`GeometryError::NoDepth`].
pub fn lift_pixel(frame: &Frame, u: f64, v: f64) -> Result<Point3, GeometryError> {
    let (width, height) = (frame.depth.width, frame.depth.height);
    if !(u >= 0.0 && v >= 0.0 && u < f64::from(width) && v < f64::from(height)) {
        return Err(GeometryError::OutsideImage {
            u,
            v,
            width,
            height,
        });
    }
    // In range and non-negative (checked above): the casts keep the pixel.
    let (pu, pv) = (u as u32, v as u32);
    let depth_m = f64::from(
        robust_depth(&frame.depth, pu, pv, DEPTH_WINDOW_RADIUS_PX).ok_or(
            GeometryError::NoDepth {
                u,
                v,
                radius_px: DEPTH_WINDOW_RADIUS_PX,
            },
        )?,
    );
    let (x, y) = pixel_to_ray(&frame.intrinsics, u, v);
    Ok(frame.base_from_camera * Point3::new(x * depth_m, y * depth_m, depth_m))
}

/// Per-pixel normalised rays of a camera: separable (one x per column, one y per row) for an
/// ideal pinhole, a full table when the lens distorts.
pub(crate) enum Rays {
    /// `x = xs[u]`, `y = ys[v]`.
    Pinhole {
        /// Per column.
        xs: Vec<f32>,
        /// Per row.
        ys: Vec<f32>,
    },
    /// `(x, y)` per pixel, row-major.
    Table(Vec<[f32; 2]>),
}

impl Rays {
    /// The rays of `intrinsics`' pixel grid (pixel centres at integer coordinates).
    pub(crate) fn new(intrinsics: &Intrinsics) -> Self {
        if is_distorted(intrinsics) {
            let table = (0..intrinsics.height)
                .flat_map(|v| (0..intrinsics.width).map(move |u| (u, v)))
                .map(|(u, v)| {
                    let (x, y) = pixel_to_ray(intrinsics, f64::from(u), f64::from(v));
                    [x as f32, y as f32]
                })
                .collect();
            Rays::Table(table)
        } else {
            Rays::Pinhole {
                xs: (0..intrinsics.width)
                    .map(|u| ((f64::from(u) - intrinsics.cx) / intrinsics.fx) as f32)
                    .collect(),
                ys: (0..intrinsics.height)
                    .map(|v| ((f64::from(v) - intrinsics.cy) / intrinsics.fy) as f32)
                    .collect(),
            }
        }
    }

    /// The ray at pixel (u, v) of a `width`-wide image.
    #[inline]
    pub(crate) fn at(&self, u: usize, v: usize, width: usize) -> (f32, f32) {
        match self {
            Rays::Pinhole { xs, ys } => (xs[u], ys[v]),
            Rays::Table(table) => {
                let [x, y] = table[v * width + u];
                (x, y)
            }
        }
    }
}

/// An organised point cloud: one point per depth pixel, in the base frame, `None` where the depth
/// is missing. Neighbours in the cloud are neighbours in the pixel grid.
#[derive(Debug, Clone, PartialEq)]
pub struct OrganisedCloud {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major points in the base frame, metres.
    pub points: Vec<Option<[f32; 3]>>,
}

impl OrganisedCloud {
    /// The point at pixel (u, v), if the depth there was valid.
    pub fn get(&self, u: u32, v: u32) -> Option<[f32; 3]> {
        if u >= self.width || v >= self.height {
            return None;
        }
        self.points[(v * self.width + u) as usize]
    }
}

/// Lifts every depth pixel of the frame to the base frame.
pub fn organised_cloud(frame: &Frame) -> OrganisedCloud {
    let rays = Rays::new(&frame.intrinsics);
    let transform = frame.base_from_camera.cast::<f32>();
    let width = frame.depth.width as usize;
    let points = frame
        .depth
        .data
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            (d.is_finite() && d > 0.0).then(|| {
                let (x, y) = rays.at(i % width, i / width, width);
                let p = transform * nalgebra::Point3::new(x * d, y * d, d);
                [p.x, p.y, p.z]
            })
        })
        .collect();
    OrganisedCloud {
        width: frame.depth.width,
        height: frame.depth.height,
        points,
    }
}

/// Area of a pixel box `[x_min, y_min, x_max, y_max]`, 0 when it is empty.
pub fn box_area(b: &[f64; 4]) -> f64 {
    (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0)
}

/// Area of the intersection of two pixel boxes, 0 when they do not overlap.
pub fn box_overlap(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    box_area(&[
        a[0].max(b[0]),
        a[1].max(b[1]),
        a[2].min(b[2]),
        a[3].min(b[3]),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use graspgraph_types::Intrinsics;

    #[test]
    fn box_areas_and_overlaps_are_zero_when_empty() {
        let a = [0.0, 0.0, 4.0, 2.0];
        assert_eq!(box_area(&a), 8.0);
        assert_eq!(box_area(&[3.0, 0.0, 1.0, 2.0]), 0.0);
        assert_eq!(box_overlap(&a, &[2.0, 1.0, 6.0, 6.0]), 2.0);
        assert_eq!(box_overlap(&a, &[5.0, 0.0, 6.0, 2.0]), 0.0);
    }

    fn flat_frame(depth_m: f32) -> Frame {
        let intrinsics = Intrinsics::small();
        let n = (intrinsics.width * intrinsics.height) as usize;
        Frame {
            rgb: image::RgbImage::new(intrinsics.width, intrinsics.height),
            depth: DepthImage {
                width: intrinsics.width,
                height: intrinsics.height,
                data: vec![depth_m; n],
            },
            intrinsics,
            // Camera 1 m above the base origin looking straight down (z forward = -z of base).
            base_from_camera: Isometry3::from_parts(
                Vector3::new(0.0, 0.0, 1.0).into(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            ),
            ground_truth: None,
        }
    }

    #[test]
    fn distortion_round_trips() {
        let mut intrinsics = Intrinsics::zivid2();
        intrinsics.distortion = [-0.12, 0.05, 0.001, -0.0007, 0.01];
        for (u, v) in [(10.0, 15.0), (972.0, 600.0), (1900.0, 1150.0)] {
            let (x, y) = pixel_to_ray(&intrinsics, u, v);
            let (pu, pv) = project(&intrinsics, &Point3::new(x, y, 1.0)).expect("in front");
            assert!((pu - u).abs() < 1e-6 && (pv - v).abs() < 1e-6, "{u},{v}");
        }
    }

    #[test]
    fn looking_at_points_the_optical_axis_at_the_target() {
        for (eye, target) in [
            ([0.5, 0.0, 0.8], [0.5, 0.0, 0.0]),
            ([0.2, 0.4, 0.5], [0.6, 0.0, 0.0]),
        ] {
            let pose = base_from_camera_looking_at(eye, target).expect("distinct points");
            let camera_from_base = pose.inverse();
            let t = camera_from_base * Point3::from(target);
            assert!(t.x.abs() < 1e-9 && t.y.abs() < 1e-9 && t.z > 0.0);
            // Image y points downwards (or to base -x when looking straight down).
            let down = pose.rotation * Vector3::y();
            assert!(down.z < 0.0 || down.x < -0.999);
        }
        assert!(base_from_camera_looking_at([1.0; 3], [1.0; 3]).is_none());
    }

    #[test]
    fn hand_eye_chain_composes_flange_and_mount() {
        let mount = CameraMount {
            flange_from_camera: Isometry3::translation(0.0, 0.05, 0.02),
            intrinsics: Intrinsics::small(),
        };
        let base_from_flange = Isometry3::translation(0.4, 0.0, 0.6);
        let origin = base_from_camera(&base_from_flange, &mount) * Point3::origin();
        assert!((origin - Point3::new(0.4, 0.05, 0.62)).norm() < 1e-12);
    }

    #[test]
    fn robust_depth_ignores_holes_and_outliers() {
        let mut frame = flat_frame(0.8);
        let w = frame.depth.width;
        // A hole at the pixel itself and one wild value nearby.
        frame.depth.data[(100 * w + 100) as usize] = 0.0;
        frame.depth.data[(100 * w + 101) as usize] = 5.0;
        assert_eq!(robust_depth(&frame.depth, 100, 100, 3), Some(0.8));
        // A window entirely in a hole has no depth.
        for v in 0..10 {
            for u in 0..10 {
                frame.depth.data[(v * w + u) as usize] = f32::NAN;
            }
        }
        assert_eq!(robust_depth(&frame.depth, 2, 2, 2), None);
        assert!(matches!(
            lift_pixel(&frame, 2.0, 2.0),
            Err(GeometryError::NoDepth { .. })
        ));
        assert!(matches!(
            lift_pixel(&frame, -1.0, 2.0),
            Err(GeometryError::OutsideImage { .. })
        ));
    }

    #[test]
    fn lifting_the_principal_point_lands_under_the_camera() {
        let frame = flat_frame(0.8);
        let p = lift_pixel(&frame, 243.0, 150.0).expect("valid depth");
        assert!((p - Point3::new(0.0, 0.0, 0.2)).norm() < 1e-6);
        let cloud = organised_cloud(&frame);
        let q = cloud.get(243, 150).expect("valid");
        assert!((q[2] - 0.2).abs() < 1e-6 && q[0].abs() < 1e-6);
        // Pixel x to the right maps to base +x, pixel y down maps to base -y (camera flipped).
        let r = cloud.get(443, 150).expect("valid");
        assert!(r[0] > 0.4 && r[1].abs() < 1e-6);
    }
}
