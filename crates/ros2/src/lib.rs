//! The ROS 2 edge of graspgraph, in pure Rust (`ros2-client` over RustDDS: nothing of ROS 2 is
//! installed).
//!
//! - [`Ros2Robot`]: a [`graspgraph_types::Robot`] and [`graspgraph_types::WristCamera`] over
//!   ROS 2 — a UR arm through the `ur_robot_driver`'s FollowJointTrajectory action and
//!   `/joint_states` (by joint name), a gripper through a GripperCommand action, an RGB-D
//!   camera through `sensor_msgs/Image` and `CameraInfo`. Limits are checked before anything
//!   is sent; a driver fault stops the backend.
//! - [`serve`]: any robot and camera (the simulator) served as a ROS 2 peer under the same
//!   names, so the whole system runs over ROS 2 without hardware.
//! - [`ServedLocally`]: a robot served in this process and the client that drives it, each on
//!   a DDS domain of its own (a simulator run over the wire, still at hand to score).
//! - [`Ros2Config`]: the `[robot.ros2]` table both read.
//! - [`GroundTruthReport`]: a served simulator's answer to "does the goal hold?", so that a run
//!   over ROS 2 in another process is still scored on ground truth.
//!
//! Every DDS participant discovers its peers by multicast: on one machine, try it inside a
//! network namespace with only loopback (see the README).
//!
//! ```
//! use graspgraph_ros2::{Ros2Config, UR_JOINT_NAMES};
//! let config = Ros2Config::default();
//! assert_eq!(config.joint_names, UR_JOINT_NAMES);
//! assert!(config.validate().is_ok());
//! ```

mod client;
mod config;
mod local;
pub mod msg;
mod node;
mod serve;
pub mod wire;

pub use client::Ros2Robot;
pub use config::{ConfigError, HandEye, Ros2Config, UR_JOINT_NAMES};
pub use local::ServedLocally;
pub use serve::{JOINT_STATE_RATE_HZ, Served, serve, serve_with_ground_truth};

/// What a served simulator says of its own world when asked over its ground-truth service
/// ([`Ros2Config::ground_truth_service`]): the scenario's goal judged on the simulator's
/// ground truth, so that a run in another process is scored as one in process is.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundTruthReport {
    /// Whether the goal holds.
    pub goal_met: bool,
    /// The goal's conjuncts that do not hold, one line each.
    pub unmet: Vec<String>,
    /// The bodies the arm, the gripper or a held body touched so far, one entry per body per
    /// motion.
    pub collisions: Vec<String>,
}

/// Why the ROS 2 backend could not start or serve.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Ros2Error {
    /// A field of the `[robot.ros2]` table.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// DDS refused to set up an entity.
    #[error("DDS: {0}")]
    Dds(String),
    /// A part of the robot did not appear on the network in time.
    #[error(
        "{what} ({name}) was not found within {timeout_s} s: is the driver running, in the same ROS_DOMAIN_ID and network?"
    )]
    NotFound {
        /// What was waited for.
        what: String,
        /// Its topic or action name.
        name: String,
        /// How long.
        timeout_s: f64,
    },
    /// A received message could not be used.
    #[error(transparent)]
    Wire(#[from] wire::WireError),
    /// The camera failed while connecting.
    #[error("camera: {0}")]
    Camera(String),
}
