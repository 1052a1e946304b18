//! Value types shared by the layers of graspgraph.
//!
//! Perception, planning, the simulator and the agent depend on these types, not on each other:
//! a pose, a collision shape, an RGB-D frame, a joint trajectory, the paper's tools
//! ([`ToolName`], [`ToolSet`]) and a call of one ([`ToolCall`]). The two traits [`Robot`] and
//! [`WristCamera`] are what the execution and perception layers drive; the simulator is their
//! first backend.
//!
//! Conventions: SI units (metres, seconds, kilograms) and radians everywhere; every pose is in the
//! robot's base frame (z up) unless its name says otherwise (`flange_from_camera`).
//!
//! ```
//! use graspgraph_types::{Point3, Shape, PlacedShape, Isometry3};
//! let cube = PlacedShape::new(Shape::Box { half_extents: [0.02; 3].into() }, Isometry3::translation(0.5, 0.0, 0.1));
//! assert!((cube.top_z() - 0.12).abs() < 1e-12);
//! let _p: Point3 = Point3::new(0.0, 0.0, 0.0);
//! ```

mod camera;
mod goal;
mod robot;
mod shape;
mod tool;

pub use camera::{
    CameraMount, DepthImage, Frame, GroundTruthSegmentation, Intrinsics, SegmentLabel, SensorError,
    VantagePoint, WristCamera,
};
pub use goal::Predicate;
pub use robot::{
    ExpectedGrasp, GraspFailure, GraspReport, NamedObstacle, PlanningScene, ReleaseReport, Robot,
    RobotError, Support, Trajectory, TrajectoryPoint,
};
pub use shape::{PlacedShape, Shape};
pub use tool::{ToolCall, ToolName, ToolSet, UnknownTool};

/// A point in metres, in the frame its name gives (the base frame when unnamed).
pub type Point3 = nalgebra::Point3<f64>;
/// A displacement or direction in metres.
pub type Vector3 = nalgebra::Vector3<f64>;
/// A rigid transform; `a_from_b` maps coordinates in frame b to frame a.
pub type Isometry3 = nalgebra::Isometry3<f64>;
/// A rotation.
pub type UnitQuaternion = nalgebra::UnitQuaternion<f64>;
