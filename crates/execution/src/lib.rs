//! The execution layer of graspgraph: the robot model, kinematics, collision checking, motion
//! planning and the pick / place / scan primitives.
//!
//! The planner knows no simulator, no scene graph and no model: it plans against a
//! [`graspgraph_types::PlanningScene`] and drives a [`graspgraph_types::Robot`].
//!
//! ```
//! use graspgraph_execution::RobotModel;
//! let ur10e = RobotModel::ur10e();
//! let home = ur10e.base_from_flange(&[0.0; 6]);
//! // At all-zero joints the UR10e stretches along −x: a2 + a3 = −1.184 m.
//! assert!((home.translation.x + 1.18425).abs() < 1e-9);
//! ```

mod collision;
mod gjk;
mod ik;
mod model;
mod planner;
mod primitives;
mod timing;
mod urdf;

pub use collision::{Collision, CollisionOptions, CollisionWorld, ObstacleMode, Workspace};
pub use graspgraph_types::{Isometry3, Point3, Vector3};
pub use model::{
    Capsule, CapsuleGeometry, ChainPoses, DOF, Gripper, Joint, JointVector, Link,
    RG6_TCP_FROM_FLANGE_M, RobotModel, UrDh,
};
pub use planner::{MotionPlanner, PathError, PlannerConfig};
pub use primitives::{
    ExecutionConfig, Executor, MotionError, PickPlan, PlacePlan, PlaceTarget, scene_after_grasp,
    top_down,
};
pub use timing::{SAMPLE_RATE_HZ, time_parameterize};
pub use urdf::ModelError;
