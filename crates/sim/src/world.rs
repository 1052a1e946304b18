//! The world: a table and bodies with their poses and what each rests on, and the physics-lite
//! that moves them. Deterministic: the same calls give the same world.
//!
//! Rules: a released or dropped body comes to rest on the highest support under its footprint (the
//! table, another body's top, a container's floor or contents); it ends inside a container when its
//! footprint fits within the opening; a body whose centre of mass is outside its support topples
//! beside it; a closed lid covers its container; a body the arm sweeps through is pushed aside (or
//! knocked over when it is tall), and what rested on it falls. Containers carry their contents.

use crate::body::{Body, BodyShape, Solid};
use crate::geometry::{Capsule, Footprint, is_upright, yaw_of};
use graspgraph_types::{
    GraspFailure, GraspReport, Isometry3, NamedObstacle, PlacedShape, PlanningScene, Point3,
    ReleaseReport, Shape, Support, UnitQuaternion, Vector3,
};
use nalgebra::Translation3;
use std::collections::HashMap;

/// How far a released body may sit below a support's top and still come to rest on it, metres
/// (perception puts place points a little low or high).
const SUPPORT_TOLERANCE_M: f64 = 0.03;

/// The table: a horizontal plate whose top is at `height_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table {
    /// Height of the top surface in the base frame, metres.
    pub height_m: f64,
    /// Centre of the top, base frame.
    pub centre_xy: [f64; 2],
    /// Size along x and y.
    pub size_m: [f64; 2],
    /// Colour of the top.
    pub colour: [u8; 3],
}

/// The RG6 two-finger gripper's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gripper {
    /// Widest opening, metres (RG6: 0.160).
    pub max_opening_m: f64,
    /// Heaviest object it holds, kilograms (RG6: 6).
    pub max_payload_kg: f64,
}

impl Default for Gripper {
    fn default() -> Self {
        Self {
            max_opening_m: 0.160,
            max_payload_kg: 6.0,
        }
    }
}

/// Where a body is put when the world is built.
#[derive(Debug, Clone, PartialEq)]
pub enum Placement {
    /// On the table with its centre at `xy`; it must land on the table.
    Table {
        /// Centre, base frame.
        xy: [f64; 2],
        /// Rotation about z, radians.
        yaw: f64,
    },
    /// On top of another body, offset from its centre.
    On {
        /// The body under it.
        support: String,
        /// Offset from the support's centre.
        offset_xy: [f64; 2],
        /// Rotation about z.
        yaw: f64,
    },
    /// Inside a container, offset from its centre.
    Inside {
        /// The container.
        container: String,
        /// Offset from the container's centre.
        offset_xy: [f64; 2],
        /// Rotation about z.
        yaw: f64,
    },
}

/// How a body rests, or that it is held.
#[derive(Debug, Clone, PartialEq)]
pub enum Rest {
    /// Resting on a support.
    Resting {
        /// What it rests on.
        support: Support,
        /// Innermost container it is inside.
        inside: Option<String>,
        /// Whether it lies toppled (not upright).
        toppled: bool,
    },
    /// In the gripper.
    Held,
}

/// Something that happened in the world, for the episode log.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The gripper took hold of a body.
    Grasped {
        /// The body.
        object: String,
    },
    /// The gripper let a body go and it came to rest.
    Released(ReleaseReport),
    /// The arm or the held body swept through a body and moved it.
    Pushed {
        /// The body pushed.
        object: String,
        /// Whether it was knocked over.
        toppled: bool,
    },
    /// During one executed motion the arm, the gripper or the held body touched a body (pushed
    /// or not: fixed bodies and the table are counted too). One entry per body per motion.
    Collided {
        /// The body touched (`table` for the table).
        body: String,
    },
}

/// How deep a capsule of the arm, the gripper or the held body must reach into a body to touch
/// it, metres (below this, sampling and rounding).
const CONTACT_M: f64 = 0.002;

/// What touched the bodies of the world at one arm pose: the names of the bodies (and `table`)
/// touched, without repeats.
pub type Contacts = Vec<String>;

/// One entry of the episode log: an event and every resting body's support after it.
#[derive(Debug, Clone, PartialEq)]
pub struct LogEntry {
    /// What happened.
    pub event: Event,
    /// Each resting body's support after the event (held bodies are left out).
    pub supports: Vec<(String, Support)>,
}

/// Why the world refused a body or a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WorldError {
    /// Two bodies share a name.
    #[error("body '{0}' is defined twice; give each body a unique name")]
    DuplicateBody(String),
    /// A placement names a body that is not in the world (yet).
    #[error("body '{body}' is placed relative to '{missing}', which is not defined before it")]
    UnknownReference {
        /// The body being placed.
        body: String,
        /// The name it refers to.
        missing: String,
    },
    /// A body did not land where its placement says.
    #[error(
        "body '{body}' does not land {wanted}: it {landed}; move it so it overlaps no other body"
    )]
    Misplaced {
        /// The body.
        body: String,
        /// Where it was meant to be.
        wanted: String,
        /// Where it landed.
        landed: String,
    },
    /// A body's shape has a non-positive or inconsistent size.
    #[error(
        "body '{0}' has an invalid shape: every size must be positive and walls thinner than the box"
    )]
    InvalidShape(String),
    /// Nothing is held.
    #[error("the gripper holds nothing")]
    NotHolding,
}

#[derive(Debug, Clone)]
struct Held {
    index: usize,
    tool_from_body: Isometry3,
    /// Bodies carried along with the held one (a container's contents and lid), with their
    /// poses in the held body's frame.
    riders: Vec<(usize, Isometry3)>,
}

/// The simulated tabletop.
#[derive(Debug, Clone)]
pub struct World {
    table: Table,
    bodies: Vec<Body>,
    poses: Vec<Isometry3>,
    rests: Vec<Rest>,
    index: HashMap<String, usize>,
    held: Option<Held>,
    log: Vec<LogEntry>,
}

impl World {
    /// An empty world with the given table.
    pub fn new(table: Table) -> Self {
        Self {
            table,
            bodies: Vec::new(),
            poses: Vec::new(),
            rests: Vec::new(),
            index: HashMap::new(),
            held: None,
            log: Vec::new(),
        }
    }

    /// The table.
    pub fn table(&self) -> &Table {
        &self.table
    }

    /// Adds a body and lets it come to rest where `placement` says.
    pub fn add_body(&mut self, body: Body, placement: Placement) -> Result<(), WorldError> {
        if self.index.contains_key(&body.name) {
            return Err(WorldError::DuplicateBody(body.name));
        }
        if body.shape.check().is_err() {
            return Err(WorldError::InvalidShape(body.name));
        }
        let (xy, yaw, wanted) = match &placement {
            Placement::Table { xy, yaw } => (*xy, *yaw, Support::Table),
            Placement::On {
                support,
                offset_xy,
                yaw,
            } => {
                let at = self.reference_xy(&body.name, support)?;
                (
                    [at[0] + offset_xy[0], at[1] + offset_xy[1]],
                    *yaw,
                    Support::Body(support.clone()),
                )
            }
            Placement::Inside {
                container,
                offset_xy,
                yaw,
            } => {
                let at = self.reference_xy(&body.name, container)?;
                (
                    [at[0] + offset_xy[0], at[1] + offset_xy[1]],
                    *yaw,
                    Support::Container(container.clone()),
                )
            }
        };
        let name = body.name.clone();
        let i = self.bodies.len();
        self.index.insert(name.clone(), i);
        self.bodies.push(body);
        self.poses.push(Isometry3::identity());
        self.rests.push(Rest::Held);
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let (support, inside, toppled) = self.drop_body(i, xy, rotation, f64::INFINITY, false);
        let ok = match (&wanted, &placement) {
            (Support::Container(c), _) => inside.as_deref() == Some(c.as_str()),
            _ => support == wanted,
        };
        if !ok || toppled {
            self.index.remove(&name);
            self.bodies.pop();
            self.poses.pop();
            self.rests.pop();
            return Err(WorldError::Misplaced {
                body: name,
                wanted: describe_support(&wanted),
                landed: if toppled {
                    format!("topples over and lands {}", describe_support(&support))
                } else {
                    format!("lands {}", describe_support(&support))
                },
            });
        }
        Ok(())
    }

    fn reference_xy(&self, body: &str, name: &str) -> Result<[f64; 2], WorldError> {
        let j = self
            .index_of(name)
            .ok_or_else(|| WorldError::UnknownReference {
                body: body.to_string(),
                missing: name.to_string(),
            })?;
        let t = self.poses[j].translation;
        Ok([t.x, t.y])
    }

    /// All bodies, in the order they were added.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// Every body's other names, by node name (what a stand-in VLM matches requests against).
    pub fn aliases(&self) -> HashMap<String, Vec<String>> {
        self.bodies
            .iter()
            .map(|b| (b.name.clone(), b.aliases.clone()))
            .collect()
    }

    /// The body a scene-graph node or a person calls `name`: the body of that name, else the one
    /// body answering to it as an alias (`ball_of_yarn` → `yarn`); `None` when no body or
    /// several do.
    pub fn body_named(&self, name: &str) -> Option<&Body> {
        self.body(name).or_else(|| {
            let mut answering = self.bodies.iter().filter(|b| b.answers_to(name));
            let first = answering.next()?;
            answering.next().is_none().then_some(first)
        })
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }

    /// The body of that name.
    pub fn body(&self, name: &str) -> Option<&Body> {
        self.index_of(name).map(|i| &self.bodies[i])
    }

    /// Pose of a body's frame (bottom centre) in the base frame.
    pub fn pose(&self, name: &str) -> Option<Isometry3> {
        self.index_of(name).map(|i| self.poses[i])
    }

    /// Centroid of a body in the base frame.
    pub fn centroid(&self, name: &str) -> Option<Point3> {
        self.index_of(name).map(|i| self.centroid_of(i))
    }

    fn centroid_of(&self, i: usize) -> Point3 {
        self.poses[i] * self.bodies[i].shape.centroid()
    }

    /// How the body rests (or that it is held).
    pub fn rest(&self, name: &str) -> Option<&Rest> {
        self.index_of(name).map(|i| &self.rests[i])
    }

    /// What the body rests on; `None` when held or unknown.
    pub fn support(&self, name: &str) -> Option<&Support> {
        match self.rest(name)? {
            Rest::Resting { support, .. } => Some(support),
            Rest::Held => None,
        }
    }

    /// The innermost container the body is inside.
    pub fn inside(&self, name: &str) -> Option<&str> {
        match self.rest(name)? {
            Rest::Resting { inside, .. } => inside.as_deref(),
            Rest::Held => None,
        }
    }

    /// Whether `object` is inside `container`, directly or through containers inside it.
    pub fn is_inside(&self, object: &str, container: &str) -> bool {
        let mut current = self.inside(object);
        let mut hops = 0;
        while let Some(c) = current {
            if c == container {
                return true;
            }
            hops += 1;
            if hops > self.bodies.len() {
                break;
            }
            current = self.inside(c);
        }
        false
    }

    /// The lid resting on a container and covering its opening, if any.
    pub fn lid_on(&self, container: &str) -> Option<&str> {
        let c = self.index_of(container)?;
        let (opening_half, _) = self.bodies[c].shape.opening()?;
        let centre = self.poses[c].translation;
        self.bodies.iter().enumerate().find_map(|(i, b)| {
            let on_it = matches!(&self.rests[i], Rest::Resting { support: Support::Body(s), .. } if s == container);
            let t = self.poses[i].translation;
            let [hx, hy] = b.shape.footprint_half_m();
            let covers = hx.min(hy) + 1e-9 >= opening_half[0].min(opening_half[1])
                && (t.x - centre.x).hypot(t.y - centre.y) < 0.5 * opening_half[0].min(opening_half[1]);
            (on_it && matches!(b.shape, BodyShape::Lid { .. }) && covers).then_some(b.name.as_str())
        })
    }

    /// Whether a lid closes the container.
    pub fn is_closed(&self, container: &str) -> bool {
        self.lid_on(container).is_some()
    }

    /// The lid that shuts `name` in: the lid on the innermost closed container it is inside, at
    /// any depth.
    pub fn shut_in_by(&self, name: &str) -> Option<&str> {
        let mut enclosing = self.inside(name);
        let mut hops = 0;
        while let Some(c) = enclosing {
            if let Some(lid) = self.lid_on(c) {
                return Some(lid);
            }
            hops += 1;
            if hops > self.bodies.len() {
                break;
            }
            enclosing = self.inside(c);
        }
        None
    }

    /// Name of the held body.
    pub fn held(&self) -> Option<&str> {
        self.held
            .as_ref()
            .map(|h| self.bodies[h.index].name.as_str())
    }

    /// The episode log: every grasp, release and push so far.
    pub fn log(&self) -> &[LogEntry] {
        &self.log
    }

    /// Each body's pose, for rendering: name, body and pose.
    pub fn placed_bodies(&self) -> impl Iterator<Item = (&Body, &Isometry3)> {
        self.bodies.iter().zip(self.poses.iter())
    }

    fn supports_snapshot(&self) -> Vec<(String, Support)> {
        self.bodies
            .iter()
            .zip(&self.rests)
            .filter_map(|(b, r)| match r {
                Rest::Resting { support, .. } => Some((b.name.clone(), support.clone())),
                Rest::Held => None,
            })
            .collect()
    }

    fn record(&mut self, event: Event) {
        let supports = self.supports_snapshot();
        self.log.push(LogEntry { event, supports });
    }

    // ---- geometry of bodies at their poses ----

    fn aabb(&self, i: usize, pose: &Isometry3) -> (Point3, Point3) {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        let rot = pose.rotation.to_rotation_matrix();
        let abs_rot = rot.matrix().abs();
        for part in self.bodies[i].shape.parts() {
            let half = part.solid_half_extents();
            let world_half = match part.solid {
                Solid::Sphere(_) => half,
                _ => abs_rot * half,
            };
            let c = pose * Point3::from(part.offset);
            lo = lo.inf(&(c - world_half));
            hi = hi.sup(&(c + world_half));
        }
        (lo, hi)
    }

    fn footprint_at(&self, i: usize, pose: &Isometry3) -> Footprint {
        let shape = &self.bodies[i].shape;
        let t = pose.translation;
        if is_upright(pose) {
            let [hx, hy] = shape.footprint_half_m();
            if shape.is_round() {
                Footprint::Disc {
                    centre: [t.x, t.y],
                    radius: hx,
                }
            } else {
                Footprint::Rect {
                    centre: [t.x, t.y],
                    half: [hx, hy],
                    yaw: yaw_of(pose),
                }
            }
        } else {
            let (lo, hi) = self.aabb(i, pose);
            Footprint::Rect {
                centre: [(lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0],
                half: [(hi.x - lo.x) / 2.0, (hi.y - lo.y) / 2.0],
                yaw: 0.0,
            }
        }
    }

    fn footprint(&self, i: usize) -> Footprint {
        self.footprint_at(i, &self.poses[i])
    }

    fn opening_footprint(&self, i: usize) -> Option<(Footprint, f64)> {
        let pose = &self.poses[i];
        if !is_upright(pose) {
            return None;
        }
        let (half, floor) = self.bodies[i].shape.opening()?;
        let t = pose.translation;
        let fp = if self.bodies[i].shape.is_round() {
            Footprint::Disc {
                centre: [t.x, t.y],
                radius: half[0],
            }
        } else {
            Footprint::Rect {
                centre: [t.x, t.y],
                half,
                yaw: yaw_of(pose),
            }
        };
        Some((fp, t.z + floor))
    }

    fn top_z(&self, i: usize) -> f64 {
        self.aabb(i, &self.poses[i]).1.z
    }

    fn dependents(&self, i: usize) -> Vec<usize> {
        let name = &self.bodies[i].name;
        (0..self.bodies.len())
            .filter(|&j| match &self.rests[j] {
                Rest::Resting {
                    support: Support::Body(s) | Support::Container(s),
                    ..
                } => s == name,
                Rest::Held => false,
                Rest::Resting { .. } => false,
            })
            .collect()
    }

    fn is_container(&self, i: usize) -> bool {
        self.bodies[i].shape.opening().is_some()
    }

    /// Bodies that move with body `i`: for a container, its contents and lid (transitively).
    fn riders(&self, i: usize) -> Vec<usize> {
        let mut out = Vec::new();
        if !self.is_container(i) {
            return out;
        }
        let mut stack = self.dependents(i);
        while let Some(j) = stack.pop() {
            if !out.contains(&j) && j != i {
                out.push(j);
                stack.extend(self.dependents(j));
            }
        }
        out
    }

    // ---- settling ----

    /// Lets body `i` fall from a pose with its lowest point at `from_bottom_z` and centre at `xy`,
    /// onto the highest support under it; topples it when unstable. Returns the rest it took.
    fn drop_body(
        &mut self,
        i: usize,
        xy: [f64; 2],
        rotation: UnitQuaternion,
        from_bottom_z: f64,
        mut toppled: bool,
    ) -> (Support, Option<String>, bool) {
        let mut xy = xy;
        let mut rotation = rotation;
        for _attempt in 0..3 {
            let probe = Isometry3::from_parts(Translation3::new(xy[0], xy[1], 0.0), rotation);
            let lift = -self.aabb(i, &probe).0.z;
            let fp = self.footprint_at(i, &probe);
            let (surface_z, support) = self.highest_support(i, &fp, from_bottom_z);
            self.poses[i] =
                Isometry3::from_parts(Translation3::new(xy[0], xy[1], surface_z + lift), rotation);
            let inside = self.inside_for(&support);
            self.rests[i] = Rest::Resting {
                support: support.clone(),
                inside: inside.clone(),
                toppled,
            };
            // Stability: the centre of mass must lie over the supporting body's top.
            let Support::Body(under) = &support else {
                return (support, inside, toppled);
            };
            let Some(u) = self.index_of(under) else {
                return (support, inside, toppled);
            };
            if toppled {
                return (support, inside, toppled);
            }
            let com = self.centroid_of(i);
            let under_fp = self.footprint(u);
            let is_sphere = |k: usize| matches!(self.bodies[k].shape, BodyShape::Sphere { .. });
            // Nothing rests on a ball, and a ball does not rest on a lying body: it rolls off.
            let rolls = is_sphere(u) || (is_sphere(i) && !is_upright(&self.poses[u]));
            if rolls {
                let Some(lower) = self.lower_spot_beside(i, u, rotation, surface_z) else {
                    return (support, inside, toppled);
                };
                xy = lower;
                toppled = true;
                continue;
            }
            if under_fp.signed_distance([com.x, com.y]) <= 0.0 {
                return (support, inside, toppled);
            }
            let c = under_fp.centre();
            let mut dir = Vector3::new(com.x - c[0], com.y - c[1], 0.0);
            if dir.norm() < 1e-9 {
                dir = Vector3::x();
            }
            let dir = dir.normalize();
            let height = self.bodies[i].shape.height_m();
            let reach = (under_fp.signed_distance([com.x, com.y]) + height / 2.0).max(height / 2.0);
            xy = [com.x + dir.x * reach, com.y + dir.y * reach];
            if !is_sphere(i) {
                let axis = Vector3::z().cross(&dir);
                rotation = UnitQuaternion::from_axis_angle(
                    &nalgebra::Unit::new_normalize(axis),
                    std::f64::consts::FRAC_PI_2,
                ) * rotation;
            }
            toppled = true;
        }
        let support = match &self.rests[i] {
            Rest::Resting { support, .. } => support.clone(),
            Rest::Held => Support::Table,
        };
        let inside = self.inside_for(&support);
        (support, inside, toppled)
    }

    /// Where body `i`, rolling off body `u`, comes to rest lower than `surface_z`. Inside a
    /// container it stays inside: the lowest free spot on a grid over the opening; elsewhere the
    /// lowest of a ring of spots around `u`, nearest ring first.
    fn lower_spot_beside(
        &self,
        i: usize,
        u: usize,
        rotation: UnitQuaternion,
        surface_z: f64,
    ) -> Option<[f64; 2]> {
        let centre = self.footprint(u).centre();
        let [ui, _] = self.bodies[u].shape.footprint_half_m();
        let [ri, _] = self.bodies[i].shape.footprint_half_m();
        let container = self
            .inside(&self.bodies[u].name)
            .and_then(|c| self.index_of(c))
            .and_then(|c| self.opening_footprint(c));
        let spots: Vec<Vec<[f64; 2]>> = match &container {
            Some((opening, _)) => {
                let c = opening.centre();
                let half = match *opening {
                    Footprint::Disc { radius, .. } => [radius; 2],
                    Footprint::Rect { half, .. } => half,
                };
                let grid = (0..81)
                    .map(|k| {
                        let (gx, gy) = (f64::from(k % 9) / 4.0 - 1.0, f64::from(k / 9) / 4.0 - 1.0);
                        [c[0] + gx * half[0], c[1] + gy * half[1]]
                    })
                    .collect();
                vec![grid]
            }
            None => (0..3)
                .map(|ring| {
                    let distance = ui + ri + 0.005 + 0.03 * f64::from(ring);
                    (0..8)
                        .map(|k| {
                            let angle = f64::from(k) * std::f64::consts::FRAC_PI_4;
                            [
                                centre[0] + distance * angle.cos(),
                                centre[1] + distance * angle.sin(),
                            ]
                        })
                        .collect()
                })
                .collect(),
        };
        let here = self.poses[i].translation;
        for ring in spots {
            let mut best: Option<([f64; 2], f64, f64)> = None;
            for xy in ring {
                let probe = Isometry3::from_parts(Translation3::new(xy[0], xy[1], 0.0), rotation);
                let fp = self.footprint_at(i, &probe);
                if let Some((opening, _)) = &container
                    && !fp.within(opening, 0.0)
                {
                    continue;
                }
                let (z, _) = self.highest_support(i, &fp, surface_z);
                let d = (xy[0] - here.x).hypot(xy[1] - here.y);
                let better =
                    best.is_none_or(|(_, bz, bd)| z < bz - 1e-6 || (z < bz + 1e-6 && d < bd));
                if z < surface_z - 1e-6 && better {
                    best = Some((xy, z, d));
                }
            }
            if let Some((xy, _, _)) = best {
                return Some(xy);
            }
        }
        None
    }

    fn inside_for(&self, support: &Support) -> Option<String> {
        match support {
            Support::Table => None,
            Support::Container(c) => Some(c.clone()),
            Support::Body(b) => self.inside(b).map(str::to_string),
        }
    }

    fn highest_support(&self, i: usize, fp: &Footprint, max_z: f64) -> (f64, Support) {
        let mut best = (self.table.height_m, Support::Table);
        let limit = max_z + SUPPORT_TOLERANCE_M;
        let held = self.held.as_ref();
        for j in 0..self.bodies.len() {
            let carried = held.is_some_and(|h| h.index == j || h.riders.iter().any(|r| r.0 == j));
            if j == i || carried || matches!(self.rests[j], Rest::Held) {
                continue;
            }
            let candidate = match self.opening_footprint(j) {
                Some((opening, floor_z)) if opening.signed_distance(fp.centre()) < 0.0 => {
                    if fp.within(&opening, 0.0) {
                        Some((floor_z, Support::Container(self.bodies[j].name.clone())))
                    } else {
                        Some((self.top_z(j), Support::Body(self.bodies[j].name.clone())))
                    }
                }
                _ => fp
                    .overlaps(&self.footprint(j), 0.0)
                    .then(|| (self.top_z(j), Support::Body(self.bodies[j].name.clone()))),
            };
            if let Some((z, s)) = candidate
                && z <= limit
                && z > best.0
            {
                best = (z, s);
            }
        }
        best
    }

    /// Drops the bodies that rested on body `i` after it moved away, recursively.
    fn resettle_dependents_of(&mut self, name: &str) {
        let mut queue: Vec<usize> = (0..self.bodies.len())
            .filter(|&j| {
                matches!(&self.rests[j], Rest::Resting { support: Support::Body(s) | Support::Container(s), .. } if s == name)
            })
            .collect();
        let mut guard = 0;
        while let Some(j) = queue.pop() {
            guard += 1;
            if guard > 4 * self.bodies.len() {
                break;
            }
            let pose = self.poses[j];
            let bottom = self.aabb(j, &pose).0.z;
            let t = pose.translation;
            let before = self.rests[j].clone();
            let Rest::Resting { toppled, .. } = before else {
                continue;
            };
            self.drop_body(j, [t.x, t.y], pose.rotation, bottom, toppled);
            if self.rests[j] != before || self.poses[j] != pose {
                let n = self.bodies[j].name.clone();
                queue.extend((0..self.bodies.len()).filter(|&k| {
                    matches!(&self.rests[k], Rest::Resting { support: Support::Body(s) | Support::Container(s), .. } if *s == n)
                }));
            }
        }
    }

    // ---- the gripper ----

    /// Closes the gripper with its tool frame at `base_from_tool`: takes hold of the body whose
    /// grasp point lies between the fingers, or says why not.
    pub fn grasp(
        &mut self,
        base_from_tool: &Isometry3,
        gripper: &Gripper,
    ) -> Result<GraspReport, GraspFailure> {
        let tcp = base_from_tool.translation.vector;
        let mut best: Option<(usize, f64)> = None;
        for i in 0..self.bodies.len() {
            if matches!(self.rests[i], Rest::Held) {
                continue;
            }
            let pose = self.poses[i];
            let shape = &self.bodies[i].shape;
            let (lo, hi) = self.aabb(i, &pose);
            let axis = pose * Point3::new(0.0, 0.0, shape.grasp_height_m());
            let reach = if is_upright(&pose) {
                shape.grasp_width_m() / 2.0 + 0.015
            } else {
                ((hi.x - lo.x).min(hi.y - lo.y)) / 2.0 + 0.015
            };
            let horizontal = (tcp.x - axis.x).hypot(tcp.y - axis.y);
            let vertical_ok = tcp.z >= lo.z - 0.02 && tcp.z <= hi.z + 0.02;
            // Of the bodies between the fingers, the one whose grasp point is nearest the TCP
            // (a lemon inside a box rather than the box, the top disc rather than the one under it).
            let distance = (tcp - axis.coords).norm();
            if horizontal <= reach && vertical_ok && best.is_none_or(|(_, d)| distance < d) {
                best = Some((i, distance));
            }
        }
        let Some((i, _)) = best else {
            return Err(GraspFailure::NothingThere);
        };
        let body = &self.bodies[i];
        let name = body.name.clone();
        if !self.is_container(i)
            && let Some(&k) = self.dependents(i).first()
        {
            return Err(GraspFailure::Covered {
                object: name,
                by: self.bodies[k].name.clone(),
            });
        }
        if let Some(lid) = self.shut_in_by(&name) {
            let by = lid.to_string();
            return Err(GraspFailure::Covered { object: name, by });
        }
        let width = if is_upright(&self.poses[i]) {
            body.shape.grasp_width_m()
        } else {
            let (lo, hi) = self.aabb(i, &self.poses[i]);
            (hi.x - lo.x).min(hi.y - lo.y)
        };
        if width > gripper.max_opening_m {
            return Err(GraspFailure::TooWide {
                object: name,
                width_m: width,
                max_m: gripper.max_opening_m,
            });
        }
        let riders = self.riders(i);
        let mass: f64 = body.mass_kg + riders.iter().map(|&r| self.bodies[r].mass_kg).sum::<f64>();
        if mass > gripper.max_payload_kg {
            return Err(GraspFailure::TooHeavy {
                object: name,
                mass_kg: mass,
                max_kg: gripper.max_payload_kg,
            });
        }
        let tool_from_body = base_from_tool.inverse() * self.poses[i];
        let body_from_base = self.poses[i].inverse();
        let riders = riders
            .into_iter()
            .map(|r| (r, body_from_base * self.poses[r]))
            .collect();
        self.rests[i] = Rest::Held;
        self.held = Some(Held {
            index: i,
            tool_from_body,
            riders,
        });
        self.record(Event::Grasped {
            object: name.clone(),
        });
        self.resettle_dependents_of(&name);
        Ok(GraspReport {
            object: name,
            tool_from_object: tool_from_body,
            width_m: width,
        })
    }

    /// Lets a grasp that took hold go again at once (a slip): the body falls back where it is.
    pub fn slip(&mut self, base_from_tool: &Isometry3) -> Result<ReleaseReport, WorldError> {
        self.release(base_from_tool)
    }

    /// Moves the held body (and what it carries) with the tool.
    pub fn carry(&mut self, base_from_tool: &Isometry3) {
        let Some(held) = &self.held else {
            return;
        };
        let pose = base_from_tool * held.tool_from_body;
        self.poses[held.index] = pose;
        for &(r, body_from_rider) in &held.riders {
            self.poses[r] = pose * body_from_rider;
        }
    }

    /// Opens the gripper with the tool at `base_from_tool`: the held body falls onto what is
    /// under it and comes to rest.
    pub fn release(&mut self, base_from_tool: &Isometry3) -> Result<ReleaseReport, WorldError> {
        self.carry(base_from_tool);
        let held = self.held.take().ok_or(WorldError::NotHolding)?;
        let i = held.index;
        let pose = self.poses[i];
        // A top-down grasp keeps the body's orientation; it falls upright unless it lay toppled.
        let yaw = yaw_of(&pose);
        let rotation = if is_upright(&pose) {
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        } else {
            pose.rotation
        };
        let bottom = self.aabb(i, &pose).0.z;
        let t = pose.translation;
        let (support, inside, toppled) =
            self.drop_body(i, [t.x, t.y], rotation, bottom, !is_upright(&pose));
        let new_pose = self.poses[i];
        let delta = new_pose * pose.inverse();
        for (r, _) in &held.riders {
            self.poses[*r] = delta * self.poses[*r];
        }
        let c = self.centroid_of(i);
        let report = ReleaseReport {
            object: self.bodies[i].name.clone(),
            support,
            inside,
            toppled,
            position: [c.x, c.y, c.z],
        };
        self.record(Event::Released(report.clone()));
        Ok(report)
    }

    // ---- the arm sweeping through bodies ----

    /// Every body (fixed ones included) and the table that the arm's capsules, the gripper's
    /// capsules or the held body reach into at this pose, as [`World::sweep`] judges contact
    /// (the body standing between the fingers under the tool centre at `tcp_xy` is not touched
    /// by the gripper; what presses on a body from above does not count). `arm` holds only the
    /// links that move: the base stands on the table.
    pub fn contacts(&self, arm: &[Capsule], gripper: &[Capsule], tcp_xy: [f64; 2]) -> Contacts {
        let carried = self.carried_capsules();
        let mut touched = Vec::new();
        let riding = |i: usize| {
            self.held
                .as_ref()
                .is_some_and(|h| h.riders.iter().any(|&(r, _)| r == i))
        };
        for i in 0..self.bodies.len() {
            if matches!(self.rests[i], Rest::Held) || riding(i) {
                continue;
            }
            let sweepers: Vec<Capsule> = arm
                .iter()
                .chain(carried.iter())
                .chain(gripper.iter().filter(|_| !self.straddled(i, tcp_xy)))
                .copied()
                .collect();
            if self.deepest_contact(i, &sweepers).is_some() {
                touched.push(self.bodies[i].name.clone());
            }
        }
        let t = &self.table;
        let on_table = |p: &Point3| {
            (p.x - t.centre_xy[0]).abs() <= t.size_m[0] / 2.0
                && (p.y - t.centre_xy[1]).abs() <= t.size_m[1] / 2.0
        };
        let below_top = arm
            .iter()
            .chain(gripper)
            .chain(carried.iter())
            .flat_map(|c| c.samples().into_iter().map(move |p| (p, c.radius)))
            .any(|(p, r)| on_table(&p) && p.z - r < t.height_m - CONTACT_M);
        if below_top {
            touched.push("table".to_string());
        }
        touched
    }

    /// Records that one executed motion touched `bodies` (see [`Event::Collided`]).
    pub fn record_collisions(&mut self, bodies: Contacts) {
        for body in bodies {
            self.record(Event::Collided { body });
        }
    }

    /// The bodies touched, one entry per body per executed motion, in order.
    pub fn collisions(&self) -> Vec<&str> {
        self.log
            .iter()
            .filter_map(|e| match &e.event {
                Event::Collided { body } => Some(body.as_str()),
                _ => None,
            })
            .collect()
    }

    /// The capsules of the held body and what it carries.
    fn carried_capsules(&self) -> Vec<Capsule> {
        let mut carried: Vec<Capsule> = Vec::new();
        if let Some(h) = &self.held {
            carried.push(self.body_capsule(h.index));
            for &(r, _) in &h.riders {
                carried.push(self.body_capsule(r));
            }
        }
        carried
    }

    /// Whether body `i` stands between the fingers under the tool centre at `tcp_xy`.
    fn straddled(&self, i: usize, tcp_xy: [f64; 2]) -> bool {
        let centre = self.centroid_of(i);
        (centre.x - tcp_xy[0]).hypot(centre.y - tcp_xy[1])
            <= self.bodies[i].shape.grasp_width_m() / 2.0 + 0.015
    }

    /// Pushes aside (or knocks over) every body that the arm's capsules, the gripper's capsules
    /// or the held body pass through. The gripper does not push the body standing between its
    /// fingers under the tool centre at `tcp_xy` (the one it is about to grasp). Returns the
    /// names of the bodies moved.
    pub fn sweep(&mut self, arm: &[Capsule], gripper: &[Capsule], tcp_xy: [f64; 2]) -> Vec<String> {
        let carried = self.carried_capsules();
        let mut moved = Vec::new();
        for i in 0..self.bodies.len() {
            if self.bodies[i].fixed || matches!(self.rests[i], Rest::Held) {
                continue;
            }
            let straddled = self.straddled(i, tcp_xy);
            let sweepers: Vec<Capsule> = arm
                .iter()
                .chain(carried.iter())
                .chain(gripper.iter().filter(|_| !straddled))
                .copied()
                .collect();
            let Some((push_dir, depth)) = self.deepest_contact(i, &sweepers) else {
                continue;
            };
            let body = &self.bodies[i];
            let [hx, hy] = body.shape.footprint_half_m();
            let tall = body.shape.height_m() > 2.4 * hx.min(hy);
            let pose = self.poses[i];
            let t = pose.translation;
            let rolls = matches!(body.shape, BodyShape::Sphere { .. });
            let distance = depth + 0.01 + if rolls { 0.05 } else { 0.0 };
            let xy = [t.x + push_dir.x * distance, t.y + push_dir.y * distance];
            let mut rotation = pose.rotation;
            let knocked = tall && is_upright(&pose);
            if knocked {
                let axis = Vector3::z().cross(&push_dir);
                rotation = UnitQuaternion::from_axis_angle(
                    &nalgebra::Unit::new_normalize(axis),
                    std::f64::consts::FRAC_PI_2,
                ) * rotation;
            }
            let bottom = self.aabb(i, &pose).0.z;
            let name = body.name.clone();
            let was_toppled = matches!(self.rests[i], Rest::Resting { toppled: true, .. });
            self.drop_body(i, xy, rotation, bottom, knocked || was_toppled);
            self.resettle_dependents_of(&name);
            self.record(Event::Pushed {
                object: name.clone(),
                toppled: knocked,
            });
            moved.push(name);
        }
        moved
    }

    fn body_capsule(&self, i: usize) -> Capsule {
        let (lo, hi) = self.aabb(i, &self.poses[i]);
        let radius = ((hi.x - lo.x).min(hi.y - lo.y) / 2.0).max(0.005);
        let c = Point3::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0, 0.0);
        let z0 = lo.z + radius;
        let z1 = (hi.z - radius).max(z0);
        Capsule {
            a: Point3::new(c.x, c.y, z0),
            b: Point3::new(c.x, c.y, z1),
            radius,
        }
    }

    /// The horizontal direction to push body `i` and how deep the deepest sweeper reaches into it.
    fn deepest_contact(&self, i: usize, sweepers: &[Capsule]) -> Option<(Vector3, f64)> {
        let pose = self.poses[i];
        let inverse = pose.inverse();
        let parts = self.bodies[i].shape.parts();
        let centre = self.centroid_of(i);
        // What presses from above (a body set down on it) does not push it sideways.
        let push_below_z = self.top_z(i) - 0.02;
        let mut best: Option<(Vector3, f64)> = None;
        for capsule in sweepers {
            for p in capsule.samples() {
                if p.z > push_below_z {
                    continue;
                }
                let local = inverse * p;
                let d = parts
                    .iter()
                    .map(|part| part.signed_distance(&(local.coords - part.offset)))
                    .fold(f64::INFINITY, f64::min);
                let depth = capsule.radius - d;
                if depth > CONTACT_M && best.is_none_or(|(_, b)| depth > b) {
                    let mut dir = Vector3::new(centre.x - p.x, centre.y - p.y, 0.0);
                    if dir.norm() < 1e-6 {
                        dir = Vector3::x();
                    }
                    best = Some((dir.normalize(), depth));
                }
            }
        }
        best
    }

    // ---- the planner's view ----

    /// The planning scene: every resting body's collision shapes in the base frame, and the held
    /// body (with what it carries) attached in the tool frame.
    pub fn planning_scene(&self, base_from_tool: &Isometry3) -> PlanningScene {
        let shapes_of = |i: usize, frame: &Isometry3| -> Vec<PlacedShape> {
            self.bodies[i]
                .shape
                .collision_shapes()
                .into_iter()
                .map(|(shape, at)| PlacedShape::new(shape, frame * self.poses[i] * at))
                .collect()
        };
        let identity = Isometry3::identity();
        let carried: Vec<usize> = self
            .held
            .as_ref()
            .map(|h| {
                std::iter::once(h.index)
                    .chain(h.riders.iter().map(|r| r.0))
                    .collect()
            })
            .unwrap_or_default();
        let mut obstacles = vec![NamedObstacle {
            name: graspgraph_scene_graph::DEFAULT_CONTAINER.to_string(),
            shapes: vec![PlacedShape::new(
                Shape::Box {
                    half_extents: Vector3::new(
                        self.table.size_m[0] / 2.0,
                        self.table.size_m[1] / 2.0,
                        0.02,
                    ),
                },
                Isometry3::translation(
                    self.table.centre_xy[0],
                    self.table.centre_xy[1],
                    self.table.height_m - 0.02,
                ),
            )],
            manipulable: false,
            margin_m: 0.0,
        }];
        obstacles.extend(
            (0..self.bodies.len())
                .filter(|i| !carried.contains(i))
                .map(|i| NamedObstacle {
                    name: self.bodies[i].name.clone(),
                    shapes: shapes_of(i, &identity),
                    manipulable: !self.bodies[i].fixed,
                    margin_m: 0.0,
                }),
        );
        let attached = self.held.as_ref().map(|h| {
            let tool_from_base = base_from_tool.inverse();
            NamedObstacle {
                name: self.bodies[h.index].name.clone(),
                shapes: carried
                    .iter()
                    .flat_map(|&i| shapes_of(i, &tool_from_base))
                    .collect(),
                manipulable: true,
                margin_m: 0.0,
            }
        });
        PlanningScene {
            obstacles,
            attached,
        }
    }
}

fn describe_support(s: &Support) -> String {
    match s {
        Support::Table => "on the table".to_string(),
        Support::Body(b) => format!("on '{b}'"),
        Support::Container(c) => format!("inside '{c}'"),
    }
}
