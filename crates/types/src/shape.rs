//! Primitive collision and rendering shapes, and shapes placed in the world.

use crate::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

/// A primitive solid in its own frame (centred at the origin, axis along z for cylinders and capsules).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Shape {
    /// An axis-aligned box with the given half extents.
    Box {
        /// Half the size along x, y and z.
        half_extents: Vector3,
    },
    /// A cylinder along z.
    Cylinder {
        /// Radius in metres.
        radius: f64,
        /// Half the height in metres.
        half_height: f64,
    },
    /// A sphere.
    Sphere {
        /// Radius in metres.
        radius: f64,
    },
    /// A capsule along z: a segment of length `2 * half_height` swept by a sphere.
    Capsule {
        /// Radius in metres.
        radius: f64,
        /// Half the length of the inner segment in metres.
        half_height: f64,
    },
}

impl Shape {
    /// Half the extent along the shape's own z axis.
    pub fn half_height(&self) -> f64 {
        match *self {
            Shape::Box { half_extents } => half_extents.z,
            Shape::Cylinder { half_height, .. } => half_height,
            Shape::Sphere { radius } => radius,
            Shape::Capsule {
                radius,
                half_height,
            } => half_height + radius,
        }
    }

    /// Radius of the smallest sphere around the shape's origin that contains it.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Shape::Box { half_extents } => half_extents.norm(),
            Shape::Cylinder {
                radius,
                half_height,
            } => radius.hypot(half_height),
            Shape::Sphere { radius } => radius,
            Shape::Capsule {
                radius,
                half_height,
            } => radius + half_height,
        }
    }

    /// Width across the shape in the horizontal plane (what a top-down gripper must span),
    /// taking the narrower horizontal side of a box.
    pub fn grasp_width_m(&self) -> f64 {
        match *self {
            Shape::Box { half_extents } => 2.0 * half_extents.x.min(half_extents.y),
            Shape::Cylinder { radius, .. }
            | Shape::Sphere { radius }
            | Shape::Capsule { radius, .. } => 2.0 * radius,
        }
    }
}

/// A shape at a pose in some frame (the base frame unless the holder says otherwise).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlacedShape {
    /// The solid.
    pub shape: Shape,
    /// Where its own frame sits.
    pub pose: Isometry3,
}

impl PlacedShape {
    /// Places `shape` at `pose`.
    pub fn new(shape: Shape, pose: Isometry3) -> Self {
        Self { shape, pose }
    }

    /// Height of the highest point, assuming the shape's z axis is vertical (upright bodies).
    pub fn top_z(&self) -> f64 {
        self.pose.translation.z + self.shape.half_height()
    }
}
