//! The ROS 2 message, service and action types this crate speaks, as CDR structs: the fields of
//! the `.msg`/`.action` definitions of `std_msgs`, `builtin_interfaces`, `sensor_msgs`,
//! `geometry_msgs`, `trajectory_msgs`, `control_msgs`, `vision_msgs` and `std_srvs` (ROS 2
//! Humble and later),
//! in their order, so that they read and write the bytes a ROS 2 node does.

use ros2_client::{ActionTypeName, Message, MessageTypeName, ServiceTypeName};
use serde::{Deserialize, Serialize};

/// `builtin_interfaces/Time` and `builtin_interfaces/Duration` (the same two fields).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, `[0, 10^9)`.
    pub nanosec: u32,
}

impl Time {
    /// A time (or duration) of `seconds`, rounded to the nanosecond; negative or non-finite
    /// values become zero and values past `i32::MAX` seconds saturate.
    pub fn from_secs_f64(seconds: f64) -> Self {
        if !seconds.is_finite() || seconds <= 0.0 {
            return Self::default();
        }
        let whole = seconds.floor().min(f64::from(i32::MAX));
        let nanosec = (((seconds - whole) * 1e9).round() as u32).min(999_999_999);
        Self {
            sec: whole as i32,
            nanosec,
        }
    }

    /// The time in seconds.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// The system clock now.
    pub fn now() -> Self {
        let since = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Self::from_secs_f64(since.as_secs_f64())
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When the data was taken.
    pub stamp: Time,
    /// The frame the data is expressed in.
    pub frame_id: String,
}

/// `sensor_msgs/JointState`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names, in the order of the arrays below.
    pub name: Vec<String>,
    /// Positions, radians.
    pub position: Vec<f64>,
    /// Velocities, radians per second (may be empty).
    pub velocity: Vec<f64>,
    /// Efforts (may be empty).
    pub effort: Vec<f64>,
}
impl Message for JointState {}

/// `sensor_msgs/Image`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Stamp and the camera's optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `bgr8`, `32FC1`, `16UC1`, ...).
    pub encoding: String,
    /// Whether multi-byte pixel values are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// `step * height` bytes.
    pub data: Vec<u8>,
}
impl Message for Image {}

/// `vision_msgs/VisionClass`: one id of a label image and the class it stands for.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VisionClass {
    /// The id as stored in the label image's pixels.
    pub class_id: u16,
    /// What the id stands for (here a body's name).
    pub class_name: String,
}

/// `vision_msgs/LabelInfo`: what the ids of a label image stand for. Published with the
/// instance segmentation image of the same stamp (the served simulator's ground truth).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LabelInfo {
    /// Stamp of the label image it describes.
    pub header: Header,
    /// Each non-zero id and its name.
    pub class_map: Vec<VisionClass>,
    /// The confidence threshold the labels passed (1 for ground truth).
    pub threshold: f32,
}
impl Message for LabelInfo {}

/// `sensor_msgs/RegionOfInterest`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Leftmost column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether to rectify the region.
    pub do_rectify: bool,
}

/// `sensor_msgs/CameraInfo`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and the camera's optical frame.
    pub header: Header,
    /// Rows of the calibrated image.
    pub height: u32,
    /// Columns of the calibrated image.
    pub width: u32,
    /// `plumb_bob` (k1, k2, t1, t2, k3) or another model.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsic matrix, row-major 3×3.
    pub k: [f64; 9],
    /// Rectification rotation, row-major 3×3.
    pub r: [f64; 9],
    /// Projection matrix, row-major 3×4.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}
impl Message for CameraInfo {}

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, metres.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
}

/// `trajectory_msgs/JointTrajectoryPoint`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    /// Positions, radians.
    pub positions: Vec<f64>,
    /// Velocities, radians per second.
    pub velocities: Vec<f64>,
    /// Accelerations.
    pub accelerations: Vec<f64>,
    /// Efforts.
    pub effort: Vec<f64>,
    /// Time from the trajectory's start.
    pub time_from_start: Time,
}

/// `trajectory_msgs/JointTrajectory`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    /// Stamp (zero: start now).
    pub header: Header,
    /// The joints of every point, in order.
    pub joint_names: Vec<String>,
    /// Samples in increasing time.
    pub points: Vec<JointTrajectoryPoint>,
}

/// `trajectory_msgs/MultiDOFJointTrajectoryPoint`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiDofJointTrajectoryPoint {
    /// One transform per joint.
    pub transforms: Vec<Transform>,
    /// One twist per joint.
    pub velocities: Vec<Twist>,
    /// One twist per joint.
    pub accelerations: Vec<Twist>,
    /// Time from the trajectory's start.
    pub time_from_start: Time,
}

/// `trajectory_msgs/MultiDOFJointTrajectory` (always empty here: the arm has no planar joints).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiDofJointTrajectory {
    /// Stamp.
    pub header: Header,
    /// Joint names.
    pub joint_names: Vec<String>,
    /// Samples.
    pub points: Vec<MultiDofJointTrajectoryPoint>,
}

/// `control_msgs/JointTolerance`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTolerance {
    /// Joint name.
    pub name: String,
    /// Position tolerance, radians (0: the server's default, negative: none).
    pub position: f64,
    /// Velocity tolerance.
    pub velocity: f64,
    /// Acceleration tolerance.
    pub acceleration: f64,
}

/// `control_msgs/JointComponentTolerance`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointComponentTolerance {
    /// Joint name.
    pub joint_name: String,
    /// Which component (x, y, z axis, translation, rotation).
    pub component: u16,
    /// Position tolerance.
    pub position: f64,
    /// Velocity tolerance.
    pub velocity: f64,
    /// Acceleration tolerance.
    pub acceleration: f64,
}

/// The goal of `control_msgs/action/FollowJointTrajectory`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryGoal {
    /// The trajectory of the arm's joints.
    pub trajectory: JointTrajectory,
    /// Planar and floating joints (none).
    pub multi_dof_trajectory: MultiDofJointTrajectory,
    /// Tolerances along the way.
    pub path_tolerance: Vec<JointTolerance>,
    /// Component tolerances along the way.
    pub component_path_tolerance: Vec<JointComponentTolerance>,
    /// Tolerances at the end.
    pub goal_tolerance: Vec<JointTolerance>,
    /// Component tolerances at the end.
    pub component_goal_tolerance: Vec<JointComponentTolerance>,
    /// How long after the trajectory's end the goal tolerance may still be reached.
    pub goal_time_tolerance: Time,
}
impl Message for FollowJointTrajectoryGoal {}

/// The result of `control_msgs/action/FollowJointTrajectory`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryResult {
    /// 0 success; the negative codes of [`follow_joint_trajectory_error`].
    pub error_code: i32,
    /// The driver's explanation.
    pub error_string: String,
}
impl Message for FollowJointTrajectoryResult {}

/// The feedback of `control_msgs/action/FollowJointTrajectory`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryFeedback {
    /// Stamp.
    pub header: Header,
    /// Joint names of the points below.
    pub joint_names: Vec<String>,
    /// Where the arm should be.
    pub desired: JointTrajectoryPoint,
    /// Where it is.
    pub actual: JointTrajectoryPoint,
    /// The difference.
    pub error: JointTrajectoryPoint,
    /// Planar and floating joints.
    pub multi_dof_joint_names: Vec<String>,
    /// Their desired state.
    pub multi_dof_desired: MultiDofJointTrajectoryPoint,
    /// Their actual state.
    pub multi_dof_actual: MultiDofJointTrajectoryPoint,
    /// Their error.
    pub multi_dof_error: MultiDofJointTrajectoryPoint,
}
impl Message for FollowJointTrajectoryFeedback {}

/// The `error_code` values of a FollowJointTrajectory result.
pub mod follow_joint_trajectory_error {
    /// Done.
    pub const SUCCESSFUL: i32 = 0;
    /// The goal was malformed.
    pub const INVALID_GOAL: i32 = -1;
    /// The joint names did not match the controller's.
    pub const INVALID_JOINTS: i32 = -2;
    /// The header's stamp lay in the past.
    pub const OLD_HEADER_TIMESTAMP: i32 = -3;
    /// A joint left the path tolerance.
    pub const PATH_TOLERANCE_VIOLATED: i32 = -4;
    /// A joint was outside the goal tolerance at the end.
    pub const GOAL_TOLERANCE_VIOLATED: i32 = -5;

    /// What a code means, in words.
    pub fn describe(code: i32) -> &'static str {
        match code {
            SUCCESSFUL => "successful",
            INVALID_GOAL => "invalid goal",
            INVALID_JOINTS => "invalid joints",
            OLD_HEADER_TIMESTAMP => "old header timestamp",
            PATH_TOLERANCE_VIOLATED => "path tolerance violated",
            GOAL_TOLERANCE_VIOLATED => "goal tolerance violated",
            _ => "unknown error code",
        }
    }
}

/// `control_msgs/GripperCommand`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GripperCommand {
    /// Target position (the driver's unit; see the config's gripper mapping).
    pub position: f64,
    /// Largest effort to apply (negative: no limit).
    pub max_effort: f64,
}

/// The goal of `control_msgs/action/GripperCommand`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GripperCommandGoal {
    /// What to do.
    pub command: GripperCommand,
}
impl Message for GripperCommandGoal {}

/// The result (and feedback) of `control_msgs/action/GripperCommand`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GripperCommandResult {
    /// Where the fingers are.
    pub position: f64,
    /// The effort applied.
    pub effort: f64,
    /// Whether the fingers stopped short of the target (on an object).
    pub stalled: bool,
    /// Whether they reached the target.
    pub reached_goal: bool,
}
impl Message for GripperCommandResult {}

/// `std_srvs/srv/Trigger` request (CDR needs one member even when a request has none).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerRequest {
    /// Unused.
    pub structure_needs_at_least_one_member: u8,
}
impl Message for TriggerRequest {}

/// `std_srvs/srv/Trigger` response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerResponse {
    /// Whether it worked.
    pub success: bool,
    /// Why not, or what happened.
    pub message: String,
}
impl Message for TriggerResponse {}

/// DDS type names of the types above.
pub(crate) mod names {
    use super::*;

    pub fn joint_state() -> MessageTypeName {
        MessageTypeName::new("sensor_msgs", "JointState")
    }
    pub fn image() -> MessageTypeName {
        MessageTypeName::new("sensor_msgs", "Image")
    }
    pub fn camera_info() -> MessageTypeName {
        MessageTypeName::new("sensor_msgs", "CameraInfo")
    }
    pub fn label_info() -> MessageTypeName {
        MessageTypeName::new("vision_msgs", "LabelInfo")
    }
    pub fn follow_joint_trajectory() -> ActionTypeName {
        ActionTypeName::new("control_msgs", "FollowJointTrajectory")
    }
    pub fn gripper_command() -> ActionTypeName {
        ActionTypeName::new("control_msgs", "GripperCommand")
    }
    pub fn trigger() -> ServiceTypeName {
        ServiceTypeName::new("std_srvs", "Trigger")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_round_trip_through_seconds() {
        let t = Time::from_secs_f64(12.25);
        assert_eq!((t.sec, t.nanosec), (12, 250_000_000));
        assert_eq!(t.as_secs_f64(), 12.25);
        assert_eq!(Time::from_secs_f64(f64::NAN), Time::default());
        assert_eq!(Time::from_secs_f64(-1.0), Time::default());
    }
}
