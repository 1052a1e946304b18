//! The execution layer of graspgraph: the robot model, kinematics, collision checking, motion
//! planning and the pick / place / scan primitives.
//!
//! The planner knows no simulator, no scene graph and no model: it plans against a
//! [`graspgraph_types::PlanningScene`] and drives a [`graspgraph_types::Robot`].
//!
//! - [`RobotModel`]: the arm as a value — the UR10e with an OnRobot RG6 from its DH parameters
//!   ([`RobotModel::ur10e`]) or any 6-DoF arm from URDF ([`RobotModel::from_urdf_str`]);
//!   forward kinematics, collision capsules ([`RobotModel::link_capsules`]), and inverse
//!   kinematics (closed form for UR arms, damped least squares otherwise).
//! - [`CollisionWorld`]: obstacles of one query — fixed bodies and every manipulable body but
//!   the one being grasped ([`ObstacleMode::StaticOnly`] reproduces the paper's planner, which
//!   ignored them), the held object, self-collision, the workspace box; exact GJK distances.
//! - [`MotionPlanner`]: RRT-Connect with shortcutting and continuous edge checks, and straight
//!   Cartesian segments; [`time_parameterize`] turns a path into a limit-respecting trajectory.
//! - [`Executor`]: `pick`, `place` and `move_to_vantage` on a robot, refusing bad input before
//!   any motion with a [`MotionError`] written for the model that called it.
//!
//! ```
//! use graspgraph_execution::{Executor, RobotModel};
//! use graspgraph_types::{Isometry3, NamedObstacle, PlacedShape, PlanningScene, Point3, Shape, Vector3};
//!
//! let ur10e = RobotModel::ur10e();
//! // At all-zero joints the UR10e stretches along −x: a2 + a3 = −1.184 m.
//! assert!((ur10e.base_from_flange(&[0.0; 6]).translation.x + 1.18425).abs() < 1e-9);
//!
//! let body = |name: &str, half: Vector3, at: Isometry3, manipulable| NamedObstacle {
//!     name: name.into(),
//!     shapes: vec![PlacedShape::new(Shape::Box { half_extents: half }, at)],
//!     manipulable,
//!     margin_m: 0.0,
//! };
//! let scene = PlanningScene {
//!     obstacles: vec![
//!         body("table", Vector3::new(1.0, 1.0, 0.02), Isometry3::translation(0.5, 0.0, -0.02), false),
//!         body("cube", Vector3::repeat(0.03), Isometry3::translation(0.7, 0.1, 0.03), true),
//!     ],
//!     attached: None,
//! };
//! let start = [std::f64::consts::PI, -1.9, 1.9, -1.57, -1.57, 0.0];
//! let plan = Executor::new(ur10e)
//!     .plan_pick(&scene, &start, "cube", &Point3::new(0.7, 0.1, 0.03))
//!     .expect("the cube is free to pick");
//! assert!((plan.base_from_tool_grasp.translation.x - 0.7).abs() < 1e-9);
//! assert!(plan.approach.duration_s() > 0.0);
//! ```

mod collision;
mod gjk;
mod ik;
mod limits;
mod model;
mod planner;
mod primitives;
mod timing;
mod urdf;

pub use collision::{Collision, CollisionOptions, CollisionWorld, ObstacleMode, Workspace};
pub use graspgraph_types::{Isometry3, Point3, Vector3};
pub use limits::{START_TOLERANCE_RAD, check_trajectory};
pub use model::{
    Capsule, CapsuleGeometry, ChainPoses, DOF, FINGERS_LINK, Gripper, Joint, JointVector, Link,
    RG6_TCP_FROM_FLANGE_M, RobotModel, UrDh,
};
pub use planner::{MotionPlanner, PathError, PlannerConfig};
pub use primitives::{
    ExecutionConfig, Executor, MotionError, PickPlan, PlacePlan, PlaceTarget, scene_after_grasp,
    scene_after_release, top_down,
};
pub use timing::{SAMPLE_RATE_HZ, time_parameterize};
pub use urdf::ModelError;
