//! The embedded simulator of graspgraph: a tabletop world with a UR10e arm, an RG6 gripper and a
//! wrist-mounted RGB-D camera, and the paper's ten experiments as scenarios with ground-truth goals.
//!
//! ```
//! use graspgraph_sim::world::{Placement, Table, World};
//! use graspgraph_sim::body::{Body, BodyShape};
//! let mut world = World::new(Table { height_m: 0.0, centre_xy: [0.0, -0.6], size_m: [1.2, 0.8], colour: [180, 150, 110] });
//! let orange = Body { name: "orange".into(), shape: BodyShape::Sphere { radius_m: 0.037 }, colour: [255, 140, 0],
//!     category: "fruit".into(), mass_kg: 0.15, aliases: vec![], apriltag: None, fixed: false };
//! world.add_body(orange, Placement::Table { xy: [0.1, -0.6], yaw: 0.0 }).expect("room on the table");
//! assert!((world.centroid("orange").expect("added").z - 0.037).abs() < 1e-9);
//! ```

pub mod body;
pub mod geometry;
pub mod goal;
pub mod render;
pub mod robot;
pub mod scenario;
pub mod tag36h11;
pub mod world;
