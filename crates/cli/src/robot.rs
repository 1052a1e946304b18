//! Which robot a command drives: `--robot sim|ros2` over the config file's `[robot]` table,
//! whose `[robot.ros2]` table names every topic, action, frame, deadline and limit of the ROS 2
//! backend (see `graspgraph_ros2::Ros2Config`).

use graspgraph_harness::backend::RobotLink;
use graspgraph_ros2::Ros2Config;
use serde::{Deserialize, Serialize};

/// Which robot a run drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobotChoice {
    /// The embedded simulator, in process.
    #[default]
    Sim,
    /// A robot over ROS 2 under the config's `[robot.ros2]` names: a UR arm's
    /// `ur_robot_driver` with gripper and camera drivers, or `graspgraph sim serve --ros2`.
    /// `bench paper --robot ros2` serves each trial's simulator over ROS 2 in process.
    Ros2,
}

/// The config file's `[robot]` table.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// The robot when `--robot` is not given.
    #[serde(default)]
    pub kind: RobotChoice,
    /// The ROS 2 backend's names and limits.
    #[serde(default)]
    pub ros2: Ros2Config,
}

impl RobotConfig {
    /// The robot a run drives: `flag` over the table's `kind`.
    ///
    /// # Errors
    /// A field of `[robot.ros2]` that cannot be used, named.
    pub fn link(&self, flag: Option<RobotChoice>) -> anyhow::Result<RobotLink> {
        Ok(match flag.unwrap_or(self.kind) {
            RobotChoice::Sim => RobotLink::Simulator,
            RobotChoice::Ros2 => {
                self.ros2.validate()?;
                RobotLink::Ros2(self.ros2.clone())
            }
        })
    }
}
