//! The `[robot.ros2]` table of the config file: every name, frame, deadline and limit the ROS 2
//! backend and the served simulator use. Both sides read the same table, so a simulator served
//! with a config is driven by a client with the same config.

use graspgraph_types::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The joint names of a UR arm as the `ur_robot_driver` publishes them, base to wrist.
pub const UR_JOINT_NAMES: [&str; 6] = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
];

/// The hand-eye transform: the camera's optical frame (z forward, x right, y down) in the
/// flange frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandEye {
    /// Translation, metres.
    pub translation_m: [f64; 3],
    /// Roll, pitch, yaw about the flange's x, y, z axes, radians.
    pub rpy_rad: [f64; 3],
}

impl HandEye {
    /// The transform as an isometry.
    pub fn flange_from_camera(&self) -> Isometry3 {
        let [x, y, z] = self.translation_m;
        let [r, p, yaw] = self.rpy_rad;
        Isometry3::from_parts(
            Vector3::new(x, y, z).into(),
            UnitQuaternion::from_euler_angles(r, p, yaw),
        )
    }
}

/// The `[robot.ros2]` table. Every field has a default: the `ur_robot_driver`'s names for the
/// arm and the simulator peer's for the rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// The DDS domain (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// This node's name.
    pub node_name: String,
    /// The arm's joints, base to wrist, as the driver names them.
    pub joint_names: Vec<String>,
    /// `sensor_msgs/JointState` topic.
    pub joint_state_topic: String,
    /// `control_msgs/action/FollowJointTrajectory` action.
    pub arm_action: String,
    /// `control_msgs/action/GripperCommand` action.
    pub gripper_action: String,
    /// Colour `sensor_msgs/Image` topic (`rgb8` or `bgr8`).
    pub colour_topic: String,
    /// Depth `sensor_msgs/Image` topic, registered to the colour image (`32FC1` metres or
    /// `16UC1` millimetres).
    pub depth_topic: String,
    /// `sensor_msgs/CameraInfo` of the colour image.
    pub camera_info_topic: String,
    /// Instance segmentation `sensor_msgs/Image` (`16UC1` ids) registered to the colour image,
    /// with the `vision_msgs/LabelInfo` of [`Ros2Config::label_info_topic`] naming each id: the
    /// served simulator's ground truth, which only its stand-in VLM reads. A camera that
    /// publishes no label info is taken without segmentation; empty: never subscribed.
    pub segmentation_topic: String,
    /// `vision_msgs/LabelInfo` of the segmentation (empty exactly when that topic is).
    pub label_info_topic: String,
    /// A `std_srvs/srv/Trigger` service that makes the camera capture (a Zivid driver's
    /// `capture`); empty: the camera streams and the next frames are taken.
    pub capture_service: String,
    /// A `std_srvs/srv/Trigger` service of a served simulator that answers whether its
    /// scenario's goal holds on its ground truth ([`crate::GroundTruthReport`] as JSON in the
    /// message); a real robot has none, and a run then judges nothing on ground truth. Empty:
    /// never asked.
    pub ground_truth_service: String,
    /// The camera's pose on the flange.
    pub flange_from_camera: HandEye,
    /// A joint state older than this refuses motion, seconds.
    pub joint_state_max_age_s: f64,
    /// How long to wait for the driver's servers and the first joint state when connecting, s.
    pub connect_timeout_s: f64,
    /// How long the driver may take to accept or reject a goal, seconds.
    pub goal_response_timeout_s: f64,
    /// How long past a trajectory's duration its result may take, seconds.
    pub result_margin_s: f64,
    /// Goal tolerance of every joint, radians; also the check of the final joint state.
    pub goal_tolerance_rad: f64,
    /// How long after the trajectory's end the goal tolerance may be reached, seconds.
    pub goal_time_tolerance_s: f64,
    /// The gripper's position command for closed fingers.
    pub gripper_position_closed: f64,
    /// Gripper position units per metre of finger gap (negative when the position grows as
    /// the fingers close; 1 when the position is the gap in metres).
    pub gripper_position_per_m: f64,
    /// The gripper command's `max_effort` (negative: no limit).
    pub gripper_max_effort: f64,
    /// A finger gap below this once closed means the fingers closed on nothing, metres.
    pub gripper_empty_gap_m: f64,
    /// How long a gripper command may take, seconds.
    pub gripper_timeout_s: f64,
    /// How long a capture may take, seconds.
    pub capture_timeout_s: f64,
    /// Lower corner of the box the tool must stay in, base frame, metres.
    pub workspace_min_m: [f64; 3],
    /// Upper corner of that box.
    pub workspace_max_m: [f64; 3],
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            domain_id: 0,
            node_name: "graspgraph".into(),
            joint_names: UR_JOINT_NAMES.iter().map(|n| n.to_string()).collect(),
            joint_state_topic: "/joint_states".into(),
            arm_action: "/scaled_joint_trajectory_controller/follow_joint_trajectory".into(),
            gripper_action: "/gripper_controller/gripper_cmd".into(),
            colour_topic: "/camera/color/image_raw".into(),
            depth_topic: "/camera/aligned_depth_to_color/image_raw".into(),
            camera_info_topic: "/camera/color/camera_info".into(),
            segmentation_topic: "/camera/segmentation/image_raw".into(),
            label_info_topic: "/camera/segmentation/label_info".into(),
            capture_service: "/camera/capture".into(),
            ground_truth_service: "/graspgraph/ground_truth".into(),
            flange_from_camera: HandEye {
                translation_m: [0.075, 0.0, 0.06],
                rpy_rad: [0.0; 3],
            },
            joint_state_max_age_s: 0.5,
            connect_timeout_s: 10.0,
            goal_response_timeout_s: 5.0,
            result_margin_s: 5.0,
            goal_tolerance_rad: 0.01,
            goal_time_tolerance_s: 0.5,
            gripper_position_closed: 0.0,
            gripper_position_per_m: 1.0,
            gripper_max_effort: 50.0,
            gripper_empty_gap_m: 0.003,
            gripper_timeout_s: 10.0,
            capture_timeout_s: 10.0,
            workspace_min_m: [-1.6, -1.6, -0.05],
            workspace_max_m: [1.6, 1.6, 2.0],
        }
    }
}

/// A field of the `[robot.ros2]` table that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("robot.ros2.{field}: {detail}")]
pub struct ConfigError {
    /// The field's name.
    pub field: &'static str,
    /// What is wrong with it.
    pub detail: String,
}

impl Ros2Config {
    /// Checks every field.
    ///
    /// # Errors
    /// The first unusable field, named.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field: &'static str, detail: String| Err(ConfigError { field, detail });
        if self.joint_names.len() != 6 {
            return bad(
                "joint_names",
                format!(
                    "{} names given; the arm has 6 joints",
                    self.joint_names.len()
                ),
            );
        }
        for (i, name) in self.joint_names.iter().enumerate() {
            if name.trim().is_empty() {
                return bad("joint_names", format!("name {i} is empty"));
            }
            if self.joint_names[..i].contains(name) {
                return bad("joint_names", format!("'{name}' is named twice"));
            }
        }
        if ros2_client::NodeName::new("/", &self.node_name).is_err() {
            return bad(
                "node_name",
                format!("'{}' is not a ROS 2 node name", self.node_name),
            );
        }
        let names = [
            ("joint_state_topic", &self.joint_state_topic),
            ("arm_action", &self.arm_action),
            ("gripper_action", &self.gripper_action),
            ("colour_topic", &self.colour_topic),
            ("depth_topic", &self.depth_topic),
            ("camera_info_topic", &self.camera_info_topic),
        ];
        for (field, name) in names {
            if ros2_client::Name::parse(name).is_err() || !name.starts_with('/') {
                return bad(
                    field,
                    format!("'{name}' is not an absolute ROS 2 name (like /joint_states)"),
                );
            }
        }
        let optional = [
            ("segmentation_topic", &self.segmentation_topic),
            ("label_info_topic", &self.label_info_topic),
            ("ground_truth_service", &self.ground_truth_service),
        ];
        for (field, name) in optional {
            if !name.is_empty()
                && (ros2_client::Name::parse(name).is_err() || !name.starts_with('/'))
            {
                return bad(
                    field,
                    format!("'{name}' is not an absolute ROS 2 name; leave it empty for none"),
                );
            }
        }
        if self.segmentation_topic.is_empty() != self.label_info_topic.is_empty() {
            return bad(
                "label_info_topic",
                "the segmentation topic and its label info are given together or both left empty"
                    .into(),
            );
        }
        if !self.capture_service.is_empty()
            && (ros2_client::Name::parse(&self.capture_service).is_err()
                || !self.capture_service.starts_with('/'))
        {
            return bad(
                "capture_service",
                format!(
                    "'{}' is not an absolute ROS 2 name; leave it empty for a streaming camera",
                    self.capture_service
                ),
            );
        }
        let positive = [
            ("joint_state_max_age_s", self.joint_state_max_age_s),
            ("connect_timeout_s", self.connect_timeout_s),
            ("goal_response_timeout_s", self.goal_response_timeout_s),
            ("result_margin_s", self.result_margin_s),
            ("goal_tolerance_rad", self.goal_tolerance_rad),
            ("gripper_empty_gap_m", self.gripper_empty_gap_m),
            ("gripper_timeout_s", self.gripper_timeout_s),
            ("capture_timeout_s", self.capture_timeout_s),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0 && value < 1e6) {
                return bad(
                    field,
                    format!("{value} is not a positive number of its unit"),
                );
            }
        }
        let finite = [
            ("goal_time_tolerance_s", self.goal_time_tolerance_s),
            ("gripper_position_closed", self.gripper_position_closed),
            ("gripper_max_effort", self.gripper_max_effort),
        ];
        for (field, value) in finite {
            if !value.is_finite() {
                return bad(field, format!("{value} is not a finite number"));
            }
        }
        if self.goal_time_tolerance_s < 0.0 {
            return bad(
                "goal_time_tolerance_s",
                format!("{} is negative", self.goal_time_tolerance_s),
            );
        }
        if !self.gripper_position_per_m.is_finite() || self.gripper_position_per_m == 0.0 {
            return bad(
                "gripper_position_per_m",
                format!(
                    "{} is not a finite non-zero scale",
                    self.gripper_position_per_m
                ),
            );
        }
        let hand_eye = self.flange_from_camera;
        if !hand_eye
            .translation_m
            .iter()
            .chain(&hand_eye.rpy_rad)
            .all(|v| v.is_finite())
        {
            return bad(
                "flange_from_camera",
                "its translation and rotation must be finite".into(),
            );
        }
        let (lo, hi) = (self.workspace_min_m, self.workspace_max_m);
        if !lo.iter().chain(&hi).all(|v| v.is_finite()) || (0..3).any(|i| lo[i] >= hi[i]) {
            return bad(
                "workspace_min_m",
                format!(
                    "{lo:?} .. {hi:?} (workspace_max_m) is not a box: each lower bound must be finite and below its upper"
                ),
            );
        }
        Ok(())
    }

    /// Whether a tool position lies in the workspace box.
    pub fn in_workspace(&self, p: &Point3) -> bool {
        (0..3).all(|i| p[i] >= self.workspace_min_m[i] && p[i] <= self.workspace_max_m[i])
    }

    /// The gripper's position command for a finger gap.
    pub fn gripper_position(&self, gap_m: f64) -> f64 {
        self.gripper_position_closed + gap_m * self.gripper_position_per_m
    }

    /// The finger gap a gripper position stands for.
    pub fn gripper_gap_m(&self, position: f64) -> f64 {
        (position - self.gripper_position_closed) / self.gripper_position_per_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_name_the_ur_driver_action() {
        let config = Ros2Config::default();
        assert_eq!(config.validate(), Ok(()));
        assert_eq!(
            config.arm_action,
            "/scaled_joint_trajectory_controller/follow_joint_trajectory"
        );
    }

    #[test]
    fn a_bad_field_is_named() {
        type Spoil = fn(&mut Ros2Config);
        let cases: [(Spoil, &str); 6] = [
            (|c| c.joint_names.truncate(5), "joint_names"),
            (
                |c| c.joint_names[3] = c.joint_names[0].clone(),
                "joint_names",
            ),
            (|c| c.arm_action = "follow".into(), "arm_action"),
            (
                |c| c.joint_state_max_age_s = f64::NAN,
                "joint_state_max_age_s",
            ),
            (|c| c.workspace_max_m[2] = -1.0, "workspace_min_m"),
            (|c| c.label_info_topic.clear(), "label_info_topic"),
        ];
        for (spoil, field) in cases {
            let mut config = Ros2Config::default();
            spoil(&mut config);
            let error = config.validate().expect_err("a spoilt field is refused");
            assert_eq!(error.field, field, "{error}");
            assert!(
                error
                    .to_string()
                    .starts_with(&format!("robot.ros2.{field}:"))
            );
        }
    }

    #[test]
    fn gripper_positions_map_to_gaps_and_back() {
        let config = Ros2Config {
            gripper_position_closed: 0.8,
            gripper_position_per_m: -0.8 / 0.085,
            ..Ros2Config::default()
        };
        assert!((config.gripper_position(0.085)).abs() < 1e-12);
        assert!((config.gripper_gap_m(0.8)).abs() < 1e-12);
        assert!((config.gripper_gap_m(config.gripper_position(0.04)) - 0.04).abs() < 1e-12);
    }
}
