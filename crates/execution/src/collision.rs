//! Collision checking of arm configurations against a planning scene.
//!
//! A [`CollisionWorld`] is built once per planning query from a [`PlanningScene`]: the table,
//! container walls and — unless [`ObstacleMode::StaticOnly`] is chosen, as the paper's planner
//! did — every manipulable body except the one being grasped. The held object moves with the
//! tool and is checked against the same bodies and the arm's proximal links; non-adjacent links
//! are checked against each other; every capsule must stay inside the workspace box.
//!
//! Each robot capsule is inflated by the safety margin. A bounding sphere per obstacle shape
//! rejects far pairs before the exact GJK distance is computed.

use crate::gjk::{Core, distance};
use crate::model::{ChainPoses, DOF, JointVector, RobotModel};
use crate::{Isometry3, Point3, Vector3};
use graspgraph_types::{PlacedShape, PlanningScene, Shape};

/// Which bodies of the planning scene are obstacles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObstacleMode {
    /// Fixed bodies and every manipulable body except the one being grasped.
    #[default]
    AllBodies,
    /// Fixed bodies only (table, container walls): manipulable bodies are ignored, as in the
    /// paper's cuRobo set-up. Kept for comparison; it lets the arm plough through clutter.
    StaticOnly,
}

/// An axis-aligned box in the base frame that every part of the arm must stay inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    /// Lower corner, metres.
    pub min: Point3,
    /// Upper corner, metres.
    pub max: Point3,
}

impl Workspace {
    /// Whether the point is inside.
    pub fn contains(&self, p: &Point3) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

impl Default for Workspace {
    /// A box around the UR10e's reach (1.3 m) above the mounting surface, allowing 5 cm below it.
    fn default() -> Self {
        Self {
            min: Point3::new(-1.6, -1.6, -0.05),
            max: Point3::new(1.6, 1.6, 2.0),
        }
    }
}

/// What to avoid and how closely.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionOptions {
    /// Clearance every robot capsule and the held object keep from obstacles, metres.
    pub margin_m: f64,
    /// Which bodies are obstacles.
    pub mode: ObstacleMode,
    /// A body to leave out (the one being grasped).
    pub ignore: Option<String>,
    /// The workspace box.
    pub workspace: Workspace,
}

impl Default for CollisionOptions {
    fn default() -> Self {
        Self {
            margin_m: 0.01,
            mode: ObstacleMode::AllBodies,
            ignore: None,
            workspace: Workspace::default(),
        }
    }
}

/// What a configuration collides with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Collision {
    /// A link touches a body of the scene.
    Body {
        /// Link name.
        link: String,
        /// Body name.
        body: String,
    },
    /// The held object touches a body of the scene or the arm.
    HeldObject {
        /// The held object.
        object: String,
        /// What it touches.
        with: String,
    },
    /// Two links of the arm touch.
    SelfCollision {
        /// One link.
        a: String,
        /// The other.
        b: String,
    },
    /// A link leaves the workspace box.
    OutsideWorkspace {
        /// Link name (or the held object).
        link: String,
    },
    /// A joint is beyond its limit.
    JointLimit {
        /// Joint name.
        joint: String,
    },
}

impl std::fmt::Display for Collision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Collision::Body { link, body } => write!(f, "the arm's {link} would hit '{body}'"),
            Collision::HeldObject { object, with } => {
                write!(f, "the held object '{object}' would hit '{with}'")
            }
            Collision::SelfCollision { a, b } => write!(f, "the arm's {a} would hit its {b}"),
            Collision::OutsideWorkspace { link } => {
                write!(f, "the {link} would leave the robot's workspace")
            }
            Collision::JointLimit { joint } => write!(f, "joint {joint} would pass its limit"),
        }
    }
}

/// An obstacle shape prepared for queries.
#[derive(Debug, Clone)]
struct Obstacle {
    body: usize,
    core: Core,
    /// Sphere-swept radius on top of the core (spheres and capsules).
    swept_m: f64,
    bound_centre: Vector3,
    bound_radius: f64,
    /// Axis-aligned bounds of the shape with its swept radius, base frame.
    aabb_min: Vector3,
    aabb_max: Vector3,
}

/// A shape of the held object in the tool frame. Its body's margin
/// ([`graspgraph_types::NamedObstacle::margin_m`]) does not apply while it is held: it is where
/// the fingers hold it.
#[derive(Debug, Clone)]
struct AttachedShape {
    shape: PlacedShape,
}

/// Indices describing a contact, turned into names only when reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Hit {
    Body {
        link: usize,
        body: usize,
    },
    Held {
        body: Option<usize>,
        link: Option<usize>,
    },
    SelfLinks(usize, usize),
    Outside {
        link: Option<usize>,
    },
    Limit(usize),
}

/// The obstacles of one planning query, ready for fast configuration checks.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    names: Vec<String>,
    obstacles: Vec<Obstacle>,
    attached_name: Option<String>,
    attached: Vec<AttachedShape>,
    /// Largest distance of the held object's points from the TCP, metres.
    attached_extent_m: f64,
    options: CollisionOptions,
}

/// The held object is checked against links carried by frames up to this one (base, shoulder,
/// upper arm, forearm); the wrist and gripper hold it.
const HELD_VS_FRAMES: usize = 3;

impl CollisionWorld {
    /// Builds the world for one query. Bodies named like the held object are left out (the
    /// held object is checked where the tool carries it).
    pub fn new(scene: &PlanningScene, options: CollisionOptions) -> Self {
        let mut names = Vec::new();
        let mut obstacles = Vec::new();
        let attached_name = scene.attached.as_ref().map(|a| a.name.clone());
        for body in &scene.obstacles {
            let skip = (options.mode == ObstacleMode::StaticOnly && body.manipulable)
                || options.ignore.as_deref() == Some(body.name.as_str())
                || attached_name.as_deref() == Some(body.name.as_str());
            if skip {
                continue;
            }
            let index = names.len();
            names.push(body.name.clone());
            for shape in &body.shapes {
                let (shape, extra_m) = grown_sideways(shape, body.margin_m.max(0.0));
                let (core, swept_m) = core_of(&shape, &Isometry3::identity());
                let swept_m = swept_m + extra_m;
                let half = aabb_half_extents(&shape) + Vector3::repeat(swept_m);
                let centre = shape.pose.translation.vector;
                obstacles.push(Obstacle {
                    body: index,
                    core,
                    swept_m,
                    bound_centre: centre,
                    bound_radius: shape.shape.bounding_radius(),
                    aabb_min: centre - half,
                    aabb_max: centre + half,
                });
            }
        }
        let attached: Vec<AttachedShape> = scene
            .attached
            .iter()
            .flat_map(|a| a.shapes.iter().map(|&shape| AttachedShape { shape }))
            .collect();
        let attached_extent_m = attached
            .iter()
            .map(|a| a.shape.pose.translation.vector.norm() + a.shape.shape.bounding_radius())
            .fold(0.0, f64::max);
        Self {
            names,
            obstacles,
            attached_name,
            attached,
            attached_extent_m,
            options,
        }
    }

    /// The options the world was built with.
    pub fn options(&self) -> &CollisionOptions {
        &self.options
    }

    /// Largest distance of the held object from the TCP (0 when nothing is held), metres.
    pub fn attached_extent_m(&self) -> f64 {
        self.attached_extent_m
    }

    /// Whether the configuration is within limits and free of collision.
    pub fn is_free(&self, model: &RobotModel, q: &JointVector) -> bool {
        self.first_hit(model, q).is_none()
    }

    /// The first collision found at `q`, if any, with the names of what touches.
    pub fn check(&self, model: &RobotModel, q: &JointVector) -> Option<Collision> {
        self.first_hit(model, q)
            .map(|hit| self.describe(model, hit))
    }

    /// Smallest clearance between the arm (capsule surfaces, without the margin) and any
    /// obstacle, and between the held object and any obstacle, metres (0 when touching).
    pub fn clearance_m(&self, model: &RobotModel, q: &JointVector) -> f64 {
        let poses = model.chain_poses(q);
        let mut best = f64::INFINITY;
        model.for_each_capsule(&poses, |c| {
            if model.links[c.link].frame == 0 {
                return;
            }
            let seg = Core::Segment(c.a.coords, c.b.coords);
            for o in &self.obstacles {
                best =
                    best.min((distance(&seg, &o.core, f64::MAX) - o.swept_m - c.radius).max(0.0));
            }
        });
        let base_from_tool = poses.base_from_flange() * model.flange_from_tool;
        for a in &self.attached {
            let (core, swept) = core_of(&a.shape, &base_from_tool);
            for o in &self.obstacles {
                best = best.min((distance(&core, &o.core, f64::MAX) - o.swept_m - swept).max(0.0));
            }
        }
        best
    }

    fn first_hit(&self, model: &RobotModel, q: &JointVector) -> Option<Hit> {
        if let Some(j) = (0..DOF).find(|&j| {
            let joint = &model.joints[j];
            !(q[j] >= joint.lower_rad && q[j] <= joint.upper_rad)
        }) {
            return Some(Hit::Limit(j));
        }
        let poses = model.chain_poses(q);
        let margin = self.options.margin_m;
        let ws = &self.options.workspace;
        // Capsules of the arm in the base frame, on the stack.
        let mut caps = [(0usize, Vector3::zeros(), Vector3::zeros(), 0.0f64); 24];
        let mut n = 0;
        model.for_each_capsule(&poses, |c| {
            if n < caps.len() {
                caps[n] = (c.link, c.a.coords, c.b.coords, c.radius);
                n += 1;
            }
        });
        let caps = &caps[..n];
        for &(link, a, b, r) in caps {
            if model.links[link].frame == 0 {
                // The base stands on the mounting surface: neither obstacles nor the box apply.
                continue;
            }
            let shrunk = Workspace {
                min: ws.min + Vector3::repeat(r),
                max: ws.max - Vector3::repeat(r),
            };
            if !shrunk.contains(&Point3::from(a)) || !shrunk.contains(&Point3::from(b)) {
                return Some(Hit::Outside { link: Some(link) });
            }
            let seg = Core::Segment(a, b);
            let inflate = Vector3::repeat(r + margin);
            let (lo, hi) = (a.inf(&b) - inflate, a.sup(&b) + inflate);
            for o in &self.obstacles {
                // Cheap rejections first: bounding boxes (the table's sphere is huge), then the
                // bounding sphere (tight for rotated shapes).
                if (0..3).any(|i| lo[i] > o.aabb_max[i] || hi[i] < o.aabb_min[i]) {
                    continue;
                }
                let reach = r + margin + o.swept_m;
                if point_segment_distance(&o.bound_centre, &a, &b) > o.bound_radius + reach {
                    continue;
                }
                if distance(&seg, &o.core, reach) <= reach {
                    return Some(Hit::Body { link, body: o.body });
                }
            }
        }
        for &(i, j) in &model.self_collision_pairs {
            for &(li, a1, b1, r1) in caps.iter().filter(|c| c.0 == i) {
                for &(_, a2, b2, r2) in caps.iter().filter(|c| c.0 == j) {
                    let reach = r1 + r2;
                    if distance(&Core::Segment(a1, b1), &Core::Segment(a2, b2), reach) <= reach {
                        return Some(Hit::SelfLinks(li, j));
                    }
                }
            }
        }
        if !self.attached.is_empty() {
            return self.attached_hit(model, &poses, caps);
        }
        None
    }

    fn attached_hit(
        &self,
        model: &RobotModel,
        poses: &ChainPoses,
        caps: &[(usize, Vector3, Vector3, f64)],
    ) -> Option<Hit> {
        let margin = self.options.margin_m;
        let base_from_tool = poses.base_from_flange() * model.flange_from_tool;
        for a in &self.attached {
            let (core, swept) = core_of(&a.shape, &base_from_tool);
            let centre = (base_from_tool * a.shape.pose).translation.vector;
            let bound = a.shape.shape.bounding_radius();
            if !self.options.workspace.contains(&Point3::from(centre)) {
                return Some(Hit::Outside { link: None });
            }
            for o in &self.obstacles {
                let reach = swept + margin + o.swept_m;
                if (o.bound_centre - centre).norm() > o.bound_radius + bound + reach {
                    continue;
                }
                if distance(&core, &o.core, reach) <= reach {
                    return Some(Hit::Held {
                        body: Some(o.body),
                        link: None,
                    });
                }
            }
            for &(link, p, q, r) in caps
                .iter()
                .filter(|c| model.links[c.0].frame <= HELD_VS_FRAMES)
            {
                let reach = swept + r;
                if point_segment_distance(&centre, &p, &q) > bound + reach {
                    continue;
                }
                if distance(&core, &Core::Segment(p, q), reach) <= reach {
                    return Some(Hit::Held {
                        body: None,
                        link: Some(link),
                    });
                }
            }
        }
        None
    }

    fn describe(&self, model: &RobotModel, hit: Hit) -> Collision {
        let link = |i: usize| model.links[i].name.clone();
        let held = || self.attached_name.clone().unwrap_or_default();
        match hit {
            Hit::Body { link: l, body } => Collision::Body {
                link: link(l),
                body: self.names[body].clone(),
            },
            Hit::Held { body, link: l } => Collision::HeldObject {
                object: held(),
                with: match (body, l) {
                    (Some(b), _) => self.names[b].clone(),
                    (None, Some(l)) => format!("the arm's {}", link(l)),
                    (None, None) => String::new(),
                },
            },
            Hit::SelfLinks(a, b) => Collision::SelfCollision {
                a: link(a),
                b: link(b),
            },
            Hit::Outside { link: l } => Collision::OutsideWorkspace {
                link: l.map_or_else(|| format!("held object '{}'", held()), link),
            },
            Hit::Limit(j) => Collision::JointLimit {
                joint: model.joints[j].name.clone(),
            },
        }
    }
}

/// A body's shape grown by its margin ([`graspgraph_types::NamedObstacle::margin_m`]): a box
/// along its own x and y, an upright cylinder in radius (the sides of an upright body, which a
/// camera sees in part; its top it sees), any other shape all round (returned as the radius to
/// sweep it by).
fn grown_sideways(shape: &PlacedShape, margin_m: f64) -> (PlacedShape, f64) {
    match shape.shape {
        Shape::Box { half_extents } if margin_m > 0.0 => (
            PlacedShape::new(
                Shape::Box {
                    half_extents: half_extents + Vector3::new(margin_m, margin_m, 0.0),
                },
                shape.pose,
            ),
            0.0,
        ),
        Shape::Cylinder {
            radius,
            half_height,
        } if margin_m > 0.0 && upright(shape) => (
            PlacedShape::new(
                Shape::Cylinder {
                    radius: radius + margin_m,
                    half_height,
                },
                shape.pose,
            ),
            0.0,
        ),
        _ => (*shape, margin_m),
    }
}

/// Whether the shape's own z axis is the base frame's (a tolerance for rounding).
fn upright(shape: &PlacedShape) -> bool {
    (shape.pose.rotation * Vector3::z()).z > 1.0 - 1e-9
}

/// Whether the footprints (the shapes seen from above) of two upright shapes overlap: each is
/// flattened onto one plane, boxes about their yaw, round shapes as discs, and GJK measures
/// the gap between them.
pub(crate) fn footprints_overlap(a: &PlacedShape, b: &PlacedShape) -> bool {
    let (a, ra) = footprint(a);
    let (b, rb) = footprint(b);
    distance(&a, &b, ra + rb) <= ra + rb
}

/// A shape's footprint as a flat core at z = 0 and its swept radius.
fn footprint(shape: &PlacedShape) -> (Core, f64) {
    // As thin as a core may be: GJK stays well conditioned at this thickness.
    const FLAT_M: f64 = 1e-6;
    let t = shape.pose.translation.vector;
    let centre = Vector3::new(t.x, t.y, 0.0);
    let yaw = shape.pose.rotation.euler_angles().2;
    let rotation = *nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix();
    match shape.shape {
        Shape::Box { half_extents } => (
            Core::Box {
                centre,
                rotation,
                half: Vector3::new(half_extents.x, half_extents.y, FLAT_M),
            },
            0.0,
        ),
        Shape::Cylinder { radius, .. } | Shape::Sphere { radius } => (
            Core::Cylinder {
                centre,
                rotation,
                radius,
                half_height: FLAT_M,
            },
            0.0,
        ),
        Shape::Capsule {
            radius,
            half_height,
        } => {
            let axis = shape.pose.rotation * Vector3::new(0.0, 0.0, half_height);
            let flat = Vector3::new(axis.x, axis.y, 0.0);
            (Core::Segment(centre - flat, centre + flat), radius)
        }
    }
}

/// Lower and upper corners of the axis-aligned box around a placed shape, base frame.
pub(crate) fn shape_aabb(shape: &PlacedShape) -> (Vector3, Vector3) {
    let (_, swept) = core_of(shape, &Isometry3::identity());
    let half = aabb_half_extents(shape) + Vector3::repeat(swept);
    let centre = shape.pose.translation.vector;
    (centre - half, centre + half)
}

/// Half extents of the axis-aligned box around a placed shape's core (without swept radius).
fn aabb_half_extents(shape: &PlacedShape) -> Vector3 {
    let r = shape.pose.rotation.to_rotation_matrix();
    let abs = r.matrix().abs();
    let local = match shape.shape {
        Shape::Box { half_extents } => half_extents,
        Shape::Cylinder {
            radius,
            half_height,
        } => Vector3::new(radius, radius, half_height),
        Shape::Sphere { .. } => Vector3::zeros(),
        Shape::Capsule { half_height, .. } => Vector3::new(0.0, 0.0, half_height),
    };
    abs * local
}

/// Half the width of `shapes` across `axis` (unit) through the origin of their frame: the
/// largest distance of any of their points from the plane normal to `axis`, metres.
pub(crate) fn half_width_across(shapes: &[PlacedShape], axis: &Vector3) -> f64 {
    shapes
        .iter()
        .map(|s| {
            let (core, swept) = core_of(s, &Isometry3::identity());
            core.support(axis)
                .dot(axis)
                .max(-core.support(&-axis).dot(axis))
                + swept
        })
        .fold(0.0, f64::max)
}

/// The GJK core of a placed shape moved by `frame`, and its sphere-swept radius.
fn core_of(shape: &PlacedShape, frame: &Isometry3) -> (Core, f64) {
    let pose = frame * shape.pose;
    let centre = pose.translation.vector;
    let rotation = *pose.rotation.to_rotation_matrix().matrix();
    match shape.shape {
        Shape::Box { half_extents } => (
            Core::Box {
                centre,
                rotation,
                half: half_extents,
            },
            0.0,
        ),
        Shape::Cylinder {
            radius,
            half_height,
        } => (
            Core::Cylinder {
                centre,
                rotation,
                radius,
                half_height,
            },
            0.0,
        ),
        Shape::Sphere { radius } => (Core::Point(centre), radius),
        Shape::Capsule {
            radius,
            half_height,
        } => {
            let axis = rotation.column(2) * half_height;
            (Core::Segment(centre - axis, centre + axis), radius)
        }
    }
}

/// Distance from point `p` to segment `ab`.
pub(crate) fn point_segment_distance(p: &Vector3, a: &Vector3, b: &Vector3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared().max(1e-300)).clamp(0.0, 1.0);
    (a + ab * t - p).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use graspgraph_types::NamedObstacle;

    fn table() -> NamedObstacle {
        NamedObstacle {
            name: "table".into(),
            shapes: vec![PlacedShape::new(
                Shape::Box {
                    half_extents: Vector3::new(1.0, 1.0, 0.02),
                },
                Isometry3::translation(0.0, 0.0, -0.02),
            )],
            manipulable: false,
            margin_m: 0.0,
        }
    }

    fn block(name: &str, x: f64, y: f64, z: f64) -> NamedObstacle {
        NamedObstacle {
            name: name.into(),
            shapes: vec![PlacedShape::new(
                Shape::Box {
                    half_extents: Vector3::new(0.05, 0.05, 0.05),
                },
                Isometry3::translation(x, y, z),
            )],
            manipulable: true,
            margin_m: 0.0,
        }
    }

    /// A pose with the gripper pointing down about 0.5 m in front of the base.
    const DOWN: JointVector = [0.0, -1.9, 1.9, -1.57, -1.57, 0.0];

    #[test]
    fn a_reaching_pose_is_free_over_the_table() {
        let m = RobotModel::ur10e();
        let world = CollisionWorld::new(
            &PlanningScene {
                obstacles: vec![table()],
                attached: None,
            },
            CollisionOptions::default(),
        );
        assert_eq!(world.check(&m, &DOWN), None);
        assert_eq!(world.check(&m, &[0.0, -1.57, 0.0, -1.57, 0.0, 0.0]), None);
    }

    #[test]
    fn a_margin_grows_upright_boxes_and_cylinders_sideways_only() {
        let cylinder = PlacedShape::new(
            Shape::Cylinder {
                radius: 0.05,
                half_height: 0.01,
            },
            Isometry3::translation(0.0, 0.0, 0.05),
        );
        let (grown, extra) = grown_sideways(&cylinder, 0.005);
        assert_eq!(extra, 0.0);
        assert_eq!(
            grown.shape,
            Shape::Cylinder {
                radius: 0.055,
                half_height: 0.01
            }
        );
        let ball = PlacedShape::new(Shape::Sphere { radius: 0.05 }, Isometry3::identity());
        assert_eq!(grown_sideways(&ball, 0.005), (ball, 0.005));
    }

    #[test]
    fn footprints_overlap_as_seen_from_above_whatever_the_heights() {
        use super::footprints_overlap;
        use graspgraph_types::UnitQuaternion;
        let upright = |shape: Shape, x: f64, y: f64, z: f64, yaw: f64| {
            PlacedShape::new(
                shape,
                Isometry3::from_parts(
                    Vector3::new(x, y, z).into(),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                ),
            )
        };
        let square = |half: f64| Shape::Box {
            half_extents: Vector3::new(half, half, 0.03),
        };
        let held = upright(square(0.03), 0.0, 0.0, 0.2, 0.0);
        // Beside the corner: inside the circle around the square (0.042 m), clear of the square.
        let corner = upright(square(0.01), 0.045, 0.045, 0.0, 0.0);
        assert!(!footprints_overlap(&held, &corner));
        // Beside its side, 1 cm off; turned 45°, the square's corner reaches it.
        let side = upright(square(0.01), 0.05, 0.0, 0.0, 0.0);
        assert!(!footprints_overlap(&held, &side));
        let turned = upright(square(0.03), 0.0, 0.0, 0.2, std::f64::consts::FRAC_PI_4);
        assert!(footprints_overlap(&turned, &side));
        // A ball far below whose disc reaches into the square.
        let ball = upright(Shape::Sphere { radius: 0.02 }, 0.045, 0.0, -1.0, 0.0);
        assert!(footprints_overlap(&held, &ball));
        let away = upright(Shape::Sphere { radius: 0.02 }, 0.055, 0.0, -1.0, 0.0);
        assert!(!footprints_overlap(&held, &away));
    }

    #[test]
    fn a_body_at_the_tool_is_named_unless_ignored_or_static_mode() {
        let m = RobotModel::ur10e();
        let tcp = m.base_from_tool(&DOWN).translation.vector;
        let scene = PlanningScene {
            obstacles: vec![table(), block("cube", tcp.x, tcp.y, tcp.z)],
            attached: None,
        };
        let all = CollisionWorld::new(&scene, CollisionOptions::default());
        assert!(
            matches!(all.check(&m, &DOWN), Some(Collision::Body { body, .. }) if body == "cube")
        );
        let ignoring = CollisionWorld::new(
            &scene,
            CollisionOptions {
                ignore: Some("cube".into()),
                ..Default::default()
            },
        );
        assert!(ignoring.is_free(&m, &DOWN));
        let static_only = CollisionWorld::new(
            &scene,
            CollisionOptions {
                mode: ObstacleMode::StaticOnly,
                ..Default::default()
            },
        );
        assert!(static_only.is_free(&m, &DOWN));
    }

    #[test]
    fn the_held_object_moves_with_the_tool() {
        let m = RobotModel::ur10e();
        let tcp = m.base_from_tool(&DOWN).translation.vector;
        let held = NamedObstacle {
            name: "can".into(),
            shapes: vec![PlacedShape::new(
                Shape::Cylinder {
                    radius: 0.03,
                    half_height: 0.06,
                },
                Isometry3::identity(),
            )],
            manipulable: true,
            margin_m: 0.0,
        };
        // A block just below the held can's bottom (the tool z axis points down).
        let scene = PlanningScene {
            obstacles: vec![table(), block("box", tcp.x, tcp.y, tcp.z - 0.06 - 0.055)],
            attached: Some(held.clone()),
        };
        let world = CollisionWorld::new(&scene, CollisionOptions::default());
        assert!(
            matches!(world.check(&m, &DOWN), Some(Collision::HeldObject { with, .. }) if with == "box")
        );
        let empty_handed = CollisionWorld::new(
            &PlanningScene {
                attached: None,
                ..scene
            },
            CollisionOptions::default(),
        );
        assert!(empty_handed.is_free(&m, &DOWN));
    }

    #[test]
    fn limits_self_collision_and_workspace_are_reported() {
        let m = RobotModel::ur10e();
        let world = CollisionWorld::new(&PlanningScene::default(), CollisionOptions::default());
        let mut q = DOWN;
        q[2] = 3.5;
        assert!(
            matches!(world.check(&m, &q), Some(Collision::JointLimit { joint }) if joint == "elbow")
        );
        // Elbow folded fully back: the forearm lies on the upper arm.
        let folded = [0.0, -1.57, 3.1, 0.0, 0.0, 0.0];
        assert!(matches!(
            world.check(&m, &folded),
            Some(Collision::SelfCollision { .. })
        ));
        // Stretched straight down through the floor.
        let down = [0.0, 1.57, 0.0, 0.0, 0.0, 0.0];
        assert!(matches!(
            world.check(&m, &down),
            Some(Collision::OutsideWorkspace { .. })
        ));
    }
}
