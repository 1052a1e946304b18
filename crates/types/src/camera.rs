//! Camera geometry and RGB-D frames from the wrist camera.

use crate::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics in pixels, with optional Brown–Conrady distortion `[k1, k2, p1, p2, k3]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Distortion coefficients `[k1, k2, p1, p2, k3]`; all zero for an ideal pinhole.
    #[serde(default)]
    pub distortion: [f64; 5],
}

impl Intrinsics {
    /// Zivid 2 M70-like preset: 1944×1200 colour and depth, about 70° horizontal field of view.
    pub fn zivid2() -> Self {
        Self {
            width: 1944,
            height: 1200,
            fx: 1390.0,
            fy: 1390.0,
            cx: 972.0,
            cy: 600.0,
            distortion: [0.0; 5],
        }
    }

    /// A smaller camera with the same field of view, for fast simulation and tests (486×300).
    pub fn small() -> Self {
        Self {
            width: 486,
            height: 300,
            fx: 347.5,
            fy: 347.5,
            cx: 243.0,
            cy: 150.0,
            distortion: [0.0; 5],
        }
    }

    /// Pixel (u, v) of a point in the camera frame (z forward, x right, y down), or `None`
    /// when the point is behind the camera. Distortion is ignored here.
    pub fn project(&self, point_in_camera: &Point3) -> Option<(f64, f64)> {
        (point_in_camera.z > 1e-9).then(|| {
            (
                self.fx * point_in_camera.x / point_in_camera.z + self.cx,
                self.fy * point_in_camera.y / point_in_camera.z + self.cy,
            )
        })
    }

    /// The point in the camera frame seen at pixel (u, v) with the given depth (metres along z).
    pub fn unproject(&self, u: f64, v: f64, depth_m: f64) -> Point3 {
        Point3::new(
            (u - self.cx) / self.fx * depth_m,
            (v - self.cy) / self.fy * depth_m,
            depth_m,
        )
    }
}

/// Where the camera sits on the flange, and what it sees with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraMount {
    /// Hand-eye transform: camera frame (z forward, x right, y down) expressed in the flange frame.
    pub flange_from_camera: Isometry3,
    /// The camera's intrinsics.
    pub intrinsics: Intrinsics,
}

/// A depth image in metres along the camera's z axis; `0.0` or a non-finite value marks a missing pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major depths, `width * height` of them.
    pub data: Vec<f32>,
}

impl DepthImage {
    /// Depth at pixel (u, v) when valid.
    pub fn get(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.data[(v * self.width + u) as usize];
        (d.is_finite() && d > 0.0).then_some(d)
    }
}

/// One label of a ground-truth segmentation: which body an instance id stands for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentLabel {
    /// Instance id as stored in [`GroundTruthSegmentation::ids`] (0 is reserved for the background).
    pub id: u16,
    /// The body's name in the world (and its scene-graph node name).
    pub body: String,
}

/// Ground-truth instance segmentation from the simulator. Only the simulator's stand-in VLM and the
/// benchmarks may read it; the perception pipeline proper never does.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruthSegmentation {
    /// Row-major instance ids, `width * height` of them; 0 is background.
    pub ids: Vec<u16>,
    /// What each non-zero id stands for.
    pub labels: Vec<SegmentLabel>,
}

/// One capture of the wrist camera.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Colour image.
    pub rgb: image::RgbImage,
    /// Depth image, same size as `rgb`.
    pub depth: DepthImage,
    /// The camera's intrinsics at capture time.
    pub intrinsics: Intrinsics,
    /// Camera pose in the robot's base frame at capture time.
    pub base_from_camera: Isometry3,
    /// Ground truth, when the frame comes from the simulator.
    pub ground_truth: Option<GroundTruthSegmentation>,
}

/// Why a camera could not capture.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SensorError {
    /// The gripper holds an object, which hangs in front of the lens.
    #[error(
        "the camera is blocked: the gripper is holding '{held}'. Place it first (place_object), then use the camera"
    )]
    BlockedByHeldObject {
        /// Name of the held object.
        held: String,
    },
    /// The device failed.
    #[error("camera failure: {0}")]
    Device(String),
}

/// The wrist-mounted RGB-D camera.
pub trait WristCamera {
    /// The camera's mounting and intrinsics.
    fn mount(&self) -> CameraMount;
    /// Captures one RGB-D frame at the arm's current pose.
    fn capture(&mut self) -> Result<Frame, SensorError>;
}

/// A named camera viewpoint for scanning: where the wrist camera should be and what it should look at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VantagePoint {
    /// Name, e.g. `top` or `left`.
    pub name: String,
    /// Camera position in the base frame, metres.
    pub camera_position: [f64; 3],
    /// Point the optical axis passes through, in the base frame, metres.
    pub look_at: [f64; 3],
}
