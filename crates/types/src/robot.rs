//! The execution layer's view of a robot: joint trajectories, the gripper and the planning scene.

use crate::{Isometry3, PlacedShape};
use serde::{Deserialize, Serialize};

/// One sample of a time-parameterised joint trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    /// Seconds from the trajectory's start.
    pub time_from_start_s: f64,
    /// Joint positions, radians.
    pub positions: Vec<f64>,
    /// Joint velocities, radians per second.
    pub velocities: Vec<f64>,
}

/// A time-parameterised joint trajectory, sampled densely enough to be executed by linear
/// interpolation between points.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Samples in increasing time.
    pub points: Vec<TrajectoryPoint>,
}

impl Trajectory {
    /// Duration in seconds (0 for an empty trajectory).
    pub fn duration_s(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.time_from_start_s)
    }
}

/// An obstacle of the planning scene: a named body made of placed shapes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NamedObstacle {
    /// Body name (also its scene-graph node name).
    pub name: String,
    /// Its shapes, in the base frame.
    pub shapes: Vec<PlacedShape>,
    /// Whether the body can be moved by the robot (objects) rather than fixed (table, walls).
    pub manipulable: bool,
    /// Clearance the planner keeps from this body on top of its own margin, metres: how far a
    /// body seen by the camera may reach beyond its perceived shapes (0 for a body known
    /// exactly, as a simulator's ground truth). A box grows sideways by it (a camera sees the
    /// top of what it looks down on, not every side), any other shape all round. The shapes themselves stay as perceived, so
    /// that grasp widths and support heights are read from them unchanged; while the body is
    /// held (attached) the margin does not apply: it is where the fingers hold it.
    #[serde(default)]
    pub margin_m: f64,
}

/// What the planner must avoid, in the base frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanningScene {
    /// Fixed and manipulable bodies.
    pub obstacles: Vec<NamedObstacle>,
    /// The object in the gripper with its shapes in the tool (TCP) frame.
    pub attached: Option<NamedObstacle>,
}

/// Why a grasp did not take hold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(tag = "reason", rename_all = "snake_case")]
#[non_exhaustive]
pub enum GraspFailure {
    /// Nothing was between the fingers.
    #[error("the gripper closed on nothing: no object at the grasp point")]
    NothingThere,
    /// The object is wider than the gripper opens.
    #[error("'{object}' is {width_m:.3} m wide; the gripper opens to {max_m:.3} m")]
    TooWide {
        /// Object name.
        object: String,
        /// Its width.
        width_m: f64,
        /// The gripper's maximum opening.
        max_m: f64,
    },
    /// Something lies on or over the object.
    #[error("'{object}' is covered by '{by}': remove '{by}' first")]
    Covered {
        /// Object name.
        object: String,
        /// What covers it.
        by: String,
    },
    /// Heavier than the gripper can hold.
    #[error("'{object}' weighs {mass_kg:.2} kg; the gripper holds at most {max_kg:.2} kg")]
    TooHeavy {
        /// Object name.
        object: String,
        /// Its mass.
        mass_kg: f64,
        /// The limit.
        max_kg: f64,
    },
    /// The object slipped out while lifting.
    #[error("'{object}' slipped out of the gripper")]
    Slipped {
        /// Object name.
        object: String,
    },
}

/// What the gripper took hold of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspReport {
    /// Name of the grasped body.
    pub object: String,
    /// Pose of the body in the tool (TCP) frame, as held.
    pub tool_from_object: Isometry3,
    /// Gap between the finger pads once closed on it, metres.
    pub width_m: f64,
}

/// What the execution layer expects the fingers to close on: the object it planned the grasp
/// for. A simulator knows what it holds and reports its ground truth; a real gripper only
/// measures its finger gap, and its backend reports this expectation with that gap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpectedGrasp {
    /// Name of the body the grasp was planned for (empty when the caller does not know, as
    /// a served gripper command, which names no object).
    pub object: String,
    /// Where the body's centroid should sit in the tool (TCP) frame once held.
    pub tool_from_object: Isometry3,
    /// The width of the part the fingers close on, metres.
    pub width_m: f64,
}

/// What supports a released body where it came to rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "name", rename_all = "snake_case")]
pub enum Support {
    /// The table top.
    Table,
    /// The top of another body.
    Body(String),
    /// The floor or contents of a container.
    Container(String),
}

/// Where a released body came to rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReleaseReport {
    /// Name of the released body.
    pub object: String,
    /// What it rests on.
    pub support: Support,
    /// The innermost container it ended inside, if any.
    pub inside: Option<String>,
    /// Whether it toppled or rolled off where it was put.
    pub toppled: bool,
    /// Final position of its centroid in the base frame.
    pub position: [f64; 3],
}

/// Why the robot refused or failed a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RobotError {
    /// A trajectory sample breaks a joint position or velocity limit.
    #[error("trajectory breaks the limit of joint {joint}: {detail}")]
    LimitViolation {
        /// Joint index (0 = shoulder pan).
        joint: usize,
        /// What was exceeded.
        detail: String,
    },
    /// The trajectory does not start at the current joint state.
    #[error("trajectory starts {distance_rad:.4} rad away from the current joint state")]
    StartMismatch {
        /// Largest joint difference.
        distance_rad: f64,
    },
    /// The trajectory is malformed (wrong joint count, non-finite value, time going backwards).
    #[error("malformed trajectory: {0}")]
    Malformed(String),
    /// Closing the gripper while it already holds something.
    #[error("the gripper already holds '{0}'")]
    AlreadyHolding(String),
    /// Opening the gripper while it holds nothing.
    #[error("the gripper holds nothing to release")]
    NotHolding,
    /// A grasp did not take hold.
    #[error(transparent)]
    Grasp(#[from] GraspFailure),
    /// A trajectory sample puts the tool outside the workspace box.
    #[error(
        "trajectory point {point} puts the tool at ({:.3}, {:.3}, {:.3}) m, outside the workspace",
        position[0], position[1], position[2]
    )]
    OutsideWorkspace {
        /// Index of the sample.
        point: usize,
        /// The tool's position there, base frame, metres.
        position: [f64; 3],
    },
    /// Hardware or backend fault.
    #[error("robot fault: {0}")]
    Fault(String),
}

/// A 6-DoF (or URDF-described) arm with a two-finger gripper, as the execution layer drives it.
/// Implementations must refuse a trajectory that breaks their limits before moving.
pub trait Robot {
    /// Current joint positions, radians.
    fn joint_positions(&self) -> Vec<f64>;
    /// Executes a trajectory that starts at the current joint state. One movement at a time:
    /// the call returns when the motion is over.
    fn execute(&mut self, trajectory: &Trajectory) -> Result<(), RobotError>;
    /// Closes the gripper and reports what it holds; `expected` is what the grasp was planned
    /// for (a backend that cannot see what it holds reports that, with its measured gap).
    fn close_gripper(&mut self, expected: &ExpectedGrasp) -> Result<GraspReport, RobotError>;
    /// Opens the fingers `width_m` apart (at most the stroke). With a body held this lets it go
    /// and reports where it came to rest; with nothing held it only pre-shapes the fingers for
    /// the next grasp (`None`).
    fn open_gripper(&mut self, width_m: f64) -> Result<Option<ReleaseReport>, RobotError>;
    /// Name of the held body, if any.
    fn held_object(&self) -> Option<String>;
    /// The bodies around the arm as the robot's own world model knows them now, where it has
    /// one: a simulator answers with its ground truth (for the `ground-truth` obstacle mode and
    /// for scoring); a real arm knows no such thing and answers `None`, and the planner then
    /// avoids what the camera saw.
    fn planning_scene(&self) -> Option<PlanningScene>;
    /// Whether [`Robot::open_gripper`]'s reports say what a released body came to rest on as
    /// seen (a simulator's do). A robot that cannot see it (a real arm) reports the table, and
    /// the caller records the support the place meant instead.
    fn observes_release(&self) -> bool {
        true
    }
}
