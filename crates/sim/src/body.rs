//! Bodies of the world: their shapes (primitives and the compounds the paper's scenes need),
//! appearance, semantics and the solid parts the renderer and the physics work on.
//!
//! Every body has its own frame with the origin at the centre of its bottom face and z up, so a
//! body standing on a surface at height `h` has its frame at `z = h`.

use graspgraph_types::{Isometry3, Point3, Shape, Vector3};
use serde::{Deserialize, Serialize};

/// The shape of a body, in the body's frame (origin at the bottom centre, z up). Sizes in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum BodyShape {
    /// A box of the given full size along x, y, z (blocks, bases, labelled boxes without walls).
    Box {
        /// Full size along x, y and z.
        size_m: [f64; 3],
    },
    /// An upright cylinder (Hanoi discs, cans).
    Cylinder {
        /// Radius.
        radius_m: f64,
        /// Full height.
        height_m: f64,
    },
    /// A sphere (fruit, vegetables, a yarn ball).
    Sphere {
        /// Radius.
        radius_m: f64,
    },
    /// An open-topped container: a floor and walls. `round` containers are cylindrical boxes
    /// whose diameter is `size_m[0]`.
    Container {
        /// Outer size along x, y and z (height including the floor).
        size_m: [f64; 3],
        /// Whether the footprint is a circle (diameter `size_m[0]`) rather than a rectangle.
        #[serde(default)]
        round: bool,
        /// Wall and floor thickness.
        #[serde(default = "default_wall_m")]
        wall_m: f64,
    },
    /// A lid: a plate with a knob in the middle to grasp it by.
    Lid {
        /// Plate size along x and y (for a round lid the diameter is `size_m[0]`).
        size_m: [f64; 2],
        /// Whether the plate is round.
        #[serde(default)]
        round: bool,
        /// Plate thickness.
        thickness_m: f64,
        /// Knob radius.
        knob_radius_m: f64,
        /// Knob height above the plate.
        knob_height_m: f64,
    },
}

fn default_wall_m() -> f64 {
    0.006
}

/// One solid piece of a body, for rendering and contact tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// An axis-aligned box with half extents.
    Box(Vector3),
    /// A cylinder along z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Half height.
        half_height: f64,
    },
    /// A sphere.
    Sphere(f64),
    /// A hollow cylinder along z (the wall of a round container).
    Tube {
        /// Outer radius.
        outer: f64,
        /// Inner radius.
        inner: f64,
        /// Half height.
        half_height: f64,
    },
}

/// A solid placed in its body's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// The solid.
    pub solid: Solid,
    /// Pose of the solid in the body frame (translation only: parts are axis-aligned).
    pub offset: Vector3,
}

impl Part {
    fn new(solid: Solid, x: f64, y: f64, z: f64) -> Self {
        Self {
            solid,
            offset: Vector3::new(x, y, z),
        }
    }

    /// Half extents of the solid's bounding box in its own frame.
    pub fn solid_half_extents(&self) -> Vector3 {
        match self.solid {
            Solid::Box(h) => h,
            Solid::Sphere(r) => Vector3::new(r, r, r),
            Solid::Cylinder {
                radius,
                half_height,
            } => Vector3::new(radius, radius, half_height),
            Solid::Tube {
                outer, half_height, ..
            } => Vector3::new(outer, outer, half_height),
        }
    }

    /// Half the solid's height.
    pub fn solid_half_height(&self) -> f64 {
        self.solid_half_extents().z
    }

    /// Signed distance from a point in the part's own frame (negative inside).
    pub fn signed_distance(&self, p: &Vector3) -> f64 {
        match self.solid {
            Solid::Box(h) => {
                let q = p.abs() - h;
                let outside = Vector3::new(q.x.max(0.0), q.y.max(0.0), q.z.max(0.0)).norm();
                outside + q.x.max(q.y).max(q.z).min(0.0)
            }
            Solid::Sphere(r) => p.norm() - r,
            Solid::Cylinder {
                radius,
                half_height,
            } => cylinder_sdf(p.xy().norm() - radius, p.z.abs() - half_height),
            Solid::Tube {
                outer,
                inner,
                half_height,
            } => {
                let radial = p.xy().norm();
                let half_wall = 0.5 * (outer - inner);
                let mid = 0.5 * (outer + inner);
                cylinder_sdf((radial - mid).abs() - half_wall, p.z.abs() - half_height)
            }
        }
    }
}

fn cylinder_sdf(radial: f64, axial: f64) -> f64 {
    let outside = radial.max(0.0).hypot(axial.max(0.0));
    outside + radial.max(axial).min(0.0)
}

impl BodyShape {
    /// The solids making up the shape, in the body frame.
    pub fn parts(&self) -> Vec<Part> {
        match *self {
            BodyShape::Box { size_m: [x, y, z] } => {
                vec![Part::new(
                    Solid::Box(Vector3::new(x / 2.0, y / 2.0, z / 2.0)),
                    0.0,
                    0.0,
                    z / 2.0,
                )]
            }
            BodyShape::Cylinder { radius_m, height_m } => vec![Part::new(
                Solid::Cylinder {
                    radius: radius_m,
                    half_height: height_m / 2.0,
                },
                0.0,
                0.0,
                height_m / 2.0,
            )],
            BodyShape::Sphere { radius_m } => {
                vec![Part::new(Solid::Sphere(radius_m), 0.0, 0.0, radius_m)]
            }
            BodyShape::Container {
                size_m: [x, y, z],
                round,
                wall_m,
            } => {
                let wall_h = (z - wall_m) / 2.0;
                let wall_z = wall_m + wall_h;
                if round {
                    let r = x / 2.0;
                    vec![
                        Part::new(
                            Solid::Cylinder {
                                radius: r,
                                half_height: wall_m / 2.0,
                            },
                            0.0,
                            0.0,
                            wall_m / 2.0,
                        ),
                        Part::new(
                            Solid::Tube {
                                outer: r,
                                inner: r - wall_m,
                                half_height: wall_h,
                            },
                            0.0,
                            0.0,
                            wall_z,
                        ),
                    ]
                } else {
                    let (hx, hy, ht) = (x / 2.0, y / 2.0, wall_m / 2.0);
                    vec![
                        Part::new(Solid::Box(Vector3::new(hx, hy, ht)), 0.0, 0.0, ht),
                        Part::new(
                            Solid::Box(Vector3::new(hx, ht, wall_h)),
                            0.0,
                            hy - ht,
                            wall_z,
                        ),
                        Part::new(
                            Solid::Box(Vector3::new(hx, ht, wall_h)),
                            0.0,
                            -(hy - ht),
                            wall_z,
                        ),
                        Part::new(
                            Solid::Box(Vector3::new(ht, hy - wall_m, wall_h)),
                            hx - ht,
                            0.0,
                            wall_z,
                        ),
                        Part::new(
                            Solid::Box(Vector3::new(ht, hy - wall_m, wall_h)),
                            -(hx - ht),
                            0.0,
                            wall_z,
                        ),
                    ]
                }
            }
            BodyShape::Lid {
                size_m: [x, y],
                round,
                thickness_m,
                knob_radius_m,
                knob_height_m,
            } => {
                let plate = if round {
                    Solid::Cylinder {
                        radius: x / 2.0,
                        half_height: thickness_m / 2.0,
                    }
                } else {
                    Solid::Box(Vector3::new(x / 2.0, y / 2.0, thickness_m / 2.0))
                };
                vec![
                    Part::new(plate, 0.0, 0.0, thickness_m / 2.0),
                    Part::new(
                        Solid::Cylinder {
                            radius: knob_radius_m,
                            half_height: knob_height_m / 2.0,
                        },
                        0.0,
                        0.0,
                        thickness_m + knob_height_m / 2.0,
                    ),
                ]
            }
        }
    }

    /// Full height of the shape standing upright.
    pub fn height_m(&self) -> f64 {
        match *self {
            BodyShape::Box { size_m } | BodyShape::Container { size_m, .. } => size_m[2],
            BodyShape::Cylinder { height_m, .. } => height_m,
            BodyShape::Sphere { radius_m } => 2.0 * radius_m,
            BodyShape::Lid {
                thickness_m,
                knob_height_m,
                ..
            } => thickness_m + knob_height_m,
        }
    }

    /// Half size of the footprint along x and y (for round shapes both are the radius).
    pub fn footprint_half_m(&self) -> [f64; 2] {
        match *self {
            BodyShape::Box { size_m } => [size_m[0] / 2.0, size_m[1] / 2.0],
            BodyShape::Container { size_m, round, .. } => {
                if round {
                    [size_m[0] / 2.0; 2]
                } else {
                    [size_m[0] / 2.0, size_m[1] / 2.0]
                }
            }
            BodyShape::Cylinder { radius_m, .. } | BodyShape::Sphere { radius_m } => [radius_m; 2],
            BodyShape::Lid { size_m, round, .. } => {
                if round {
                    [size_m[0] / 2.0; 2]
                } else {
                    [size_m[0] / 2.0, size_m[1] / 2.0]
                }
            }
        }
    }

    /// Whether the footprint is round (support tests use a circle rather than a rectangle).
    pub fn is_round(&self) -> bool {
        match *self {
            BodyShape::Box { .. } => false,
            BodyShape::Cylinder { .. } | BodyShape::Sphere { .. } => true,
            BodyShape::Container { round, .. } | BodyShape::Lid { round, .. } => round,
        }
    }

    /// Width the gripper must span to grasp the body top-down: the knob for a lid, the narrower
    /// side otherwise.
    pub fn grasp_width_m(&self) -> f64 {
        match *self {
            BodyShape::Lid { knob_radius_m, .. } => 2.0 * knob_radius_m,
            _ => {
                let [hx, hy] = self.footprint_half_m();
                2.0 * hx.min(hy)
            }
        }
    }

    /// Height in the body frame where the gripper closes: the knob for a lid, the centroid otherwise.
    pub fn grasp_height_m(&self) -> f64 {
        match *self {
            BodyShape::Lid {
                thickness_m,
                knob_height_m,
                ..
            } => thickness_m + knob_height_m / 2.0,
            _ => self.height_m() / 2.0,
        }
    }

    /// The opening of a container: half size of its inner free area and the height of its floor's
    /// top in the body frame. `None` for other shapes.
    pub fn opening(&self) -> Option<([f64; 2], f64)> {
        match *self {
            BodyShape::Container {
                size_m,
                round,
                wall_m,
            } => {
                let hx = size_m[0] / 2.0 - wall_m;
                let hy = if round { hx } else { size_m[1] / 2.0 - wall_m };
                Some(([hx, hy], wall_m))
            }
            _ => None,
        }
    }

    /// Collision shapes for the planning scene, in the body frame. A round container's wall is
    /// approximated by eight boxes around its rim.
    pub fn collision_shapes(&self) -> Vec<(Shape, Isometry3)> {
        let mut out = Vec::new();
        for part in self.parts() {
            let at = Isometry3::translation(part.offset.x, part.offset.y, part.offset.z);
            match part.solid {
                Solid::Box(h) => out.push((Shape::Box { half_extents: h }, at)),
                Solid::Sphere(r) => out.push((Shape::Sphere { radius: r }, at)),
                Solid::Cylinder {
                    radius,
                    half_height,
                } => out.push((
                    Shape::Cylinder {
                        radius,
                        half_height,
                    },
                    at,
                )),
                Solid::Tube {
                    outer,
                    inner,
                    half_height,
                } => {
                    let mid = 0.5 * (outer + inner);
                    let half_len = mid * (std::f64::consts::PI / 8.0).tan();
                    for k in 0..8 {
                        let angle = f64::from(k) * std::f64::consts::FRAC_PI_4;
                        let pose = at
                            * Isometry3::new(
                                Vector3::new(mid * angle.cos(), mid * angle.sin(), 0.0),
                                Vector3::z() * angle,
                            );
                        out.push((
                            Shape::Box {
                                half_extents: Vector3::new(
                                    0.5 * (outer - inner),
                                    half_len,
                                    half_height,
                                ),
                            },
                            pose,
                        ));
                    }
                }
            }
        }
        out
    }

    /// Centroid of the shape in the body frame (centre of its bounding box).
    pub fn centroid(&self) -> Point3 {
        Point3::new(0.0, 0.0, self.height_m() / 2.0)
    }

    /// Checks that every size is positive and finite; returns the offending field otherwise.
    pub fn check(&self) -> Result<(), &'static str> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let ok = match *self {
            BodyShape::Box { size_m } => size_m.iter().all(|&v| positive(v)),
            BodyShape::Cylinder { radius_m, height_m } => positive(radius_m) && positive(height_m),
            BodyShape::Sphere { radius_m } => positive(radius_m),
            BodyShape::Container {
                size_m,
                round,
                wall_m,
            } => {
                size_m.iter().all(|&v| positive(v))
                    && positive(wall_m)
                    && 2.0 * wall_m < size_m[0].min(if round { size_m[0] } else { size_m[1] })
                    && wall_m < size_m[2]
            }
            BodyShape::Lid {
                size_m,
                thickness_m,
                knob_radius_m,
                knob_height_m,
                ..
            } => {
                size_m.iter().all(|&v| positive(v))
                    && positive(thickness_m)
                    && positive(knob_radius_m)
                    && positive(knob_height_m)
            }
        };
        if ok { Ok(()) } else { Err("shape") }
    }
}

/// An AprilTag printed on a body's top face, centred.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AprilTag {
    /// tag36h11 id.
    pub id: u16,
    /// Side length of the whole printed tag (white border included), metres.
    pub size_m: f64,
}

/// A body's description: what it is, independent of where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// Unique name (the scene-graph node name), snake_case.
    pub name: String,
    /// Shape in the body frame.
    pub shape: BodyShape,
    /// Colour, sRGB.
    pub colour: [u8; 3],
    /// Semantic category, e.g. `fruit`, `vegetable`, `tool`, `block`, `container`.
    pub category: String,
    /// Mass in kilograms.
    pub mass_kg: f64,
    /// Other names a person (or the simulator's VLM) may use, e.g. `ball of yarn`.
    pub aliases: Vec<String>,
    /// Optional AprilTag on the top face.
    pub apriltag: Option<AprilTag>,
    /// Fixed to the table: never pushed by the arm, and a fixed obstacle for the planner.
    pub fixed: bool,
}

impl Body {
    /// Whether `name` is this body's name or one of its aliases (case-insensitive, `_` = space).
    pub fn answers_to(&self, name: &str) -> bool {
        let norm = |s: &str| s.trim().to_lowercase().replace('_', " ");
        let wanted = norm(name);
        norm(&self.name) == wanted || self.aliases.iter().any(|a| norm(a) == wanted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn container_parts_leave_the_opening_free() {
        let shape = BodyShape::Container {
            size_m: [0.3, 0.2, 0.1],
            round: false,
            wall_m: 0.01,
        };
        let parts = shape.parts();
        assert_eq!(parts.len(), 5);
        let inside = Vector3::new(0.0, 0.0, 0.05);
        assert!(
            parts
                .iter()
                .all(|p| p.signed_distance(&(inside - p.offset)) > 0.0)
        );
        let in_wall = Vector3::new(0.145, 0.0, 0.05);
        assert!(
            parts
                .iter()
                .any(|p| p.signed_distance(&(in_wall - p.offset)) < 0.0)
        );
        let (half, floor) = shape.opening().expect("a container has an opening");
        assert!((half[0] - 0.14).abs() < 1e-12 && (floor - 0.01).abs() < 1e-12);
    }

    #[test]
    fn tube_distance_is_zero_on_both_walls() {
        let tube = Part::new(
            Solid::Tube {
                outer: 0.1,
                inner: 0.09,
                half_height: 0.05,
            },
            0.0,
            0.0,
            0.0,
        );
        assert!(tube.signed_distance(&Vector3::new(0.1, 0.0, 0.0)).abs() < 1e-12);
        assert!(tube.signed_distance(&Vector3::new(0.0, 0.09, 0.0)).abs() < 1e-12);
        assert!((tube.signed_distance(&Vector3::zeros()) - 0.09).abs() < 1e-12);
    }

    #[test]
    fn lid_is_grasped_by_its_knob() {
        let lid = BodyShape::Lid {
            size_m: [0.3, 0.2],
            round: false,
            thickness_m: 0.01,
            knob_radius_m: 0.015,
            knob_height_m: 0.03,
        };
        assert!((lid.grasp_width_m() - 0.03).abs() < 1e-12);
        assert!((lid.grasp_height_m() - 0.025).abs() < 1e-12);
    }
}
