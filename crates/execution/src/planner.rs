//! Joint-space motion planning: RRT-Connect with shortcutting, and straight Cartesian segments.
//!
//! Edges are checked at a resolution derived from a bound on how far any point of the arm (and
//! the held object) can move: joint `j` moves a point at most `reach_j · |Δq_j|`, where `reach_j`
//! bounds the distance of everything beyond joint `j` from its axis. States along an edge are
//! checked so that consecutive ones are at most twice the collision margin apart in that bound;
//! every point of the arm between two checked states is then within one margin of where it was
//! at one of them, so an edge whose checked states all keep the margin is free everywhere — the
//! check is continuous, not just sampled.

use crate::Isometry3;
use crate::collision::CollisionWorld;
use crate::model::{DOF, JointVector, RobotModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Settings of the joint-space planner.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// RRT-Connect iterations (one sample and one connection attempt each) before giving up.
    pub max_iterations: usize,
    /// Largest joint-space step (Euclidean, radians) a tree grows by at once.
    pub step_rad: f64,
    /// Random shortcut attempts after a path is found.
    pub shortcut_attempts: usize,
    /// Seed of the planner's random numbers.
    pub seed: u64,
    /// Deviation allowed from the straight TCP line in Cartesian segments, metres.
    pub cartesian_tolerance_m: f64,
    /// Edge-check resolution used when the collision margin is 0 (displacement bound), metres.
    pub min_resolution_m: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            max_iterations: 4000,
            step_rad: 0.6,
            shortcut_attempts: 60,
            seed: 0x5eed,
            cartesian_tolerance_m: 0.002,
            min_resolution_m: 0.005,
        }
    }
}

/// Why a path was not found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PathError {
    /// The start state is in collision or out of limits.
    #[error("the start configuration is not free: {0}")]
    StartNotFree(crate::Collision),
    /// The goal state is in collision or out of limits.
    #[error("the goal configuration is not free: {0}")]
    GoalNotFree(crate::Collision),
    /// The search used its whole budget.
    #[error("no collision-free path found within {iterations} planner iterations")]
    Budget {
        /// Iterations spent.
        iterations: usize,
    },
    /// A Cartesian segment has no continuous IK solution.
    #[error("the straight tool motion to {target:?} is not reachable without a joint flip")]
    CartesianUnreachable {
        /// Target TCP position, base frame.
        target: [f64; 3],
    },
    /// A Cartesian segment collides.
    #[error("the straight tool motion collides: {0}")]
    CartesianCollision(crate::Collision),
}

/// A planner for one collision world.
#[derive(Debug)]
pub struct MotionPlanner<'a> {
    model: &'a RobotModel,
    world: &'a CollisionWorld,
    config: PlannerConfig,
    rng: ChaCha8Rng,
    reach_m: [f64; DOF],
    resolution_m: f64,
}

impl<'a> MotionPlanner<'a> {
    /// A planner for `model` in `world`.
    pub fn new(model: &'a RobotModel, world: &'a CollisionWorld, config: PlannerConfig) -> Self {
        let margin = world.options().margin_m;
        let resolution_m = if margin > 0.0 {
            2.0 * margin
        } else {
            config.min_resolution_m
        };
        Self {
            reach_m: reach_bounds(model, world.attached_extent_m()),
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            model,
            world,
            config,
            resolution_m,
        }
    }

    /// The collision world planned in.
    pub fn world(&self) -> &CollisionWorld {
        self.world
    }

    /// Whether the straight joint-space edge from `a` to `b` is free (both ends included).
    pub fn edge_free(&self, a: &JointVector, b: &JointVector) -> bool {
        self.world.is_free(self.model, a)
            && self.world.is_free(self.model, b)
            && self.edge_interior_free(a, b)
    }

    /// Number of intermediate states the edge check of `a`–`b` visits.
    pub fn edge_checks(&self, a: &JointVector, b: &JointVector) -> usize {
        let bound: f64 = (0..DOF)
            .map(|j| self.reach_m[j] * (b[j] - a[j]).abs())
            .sum();
        (bound / self.resolution_m).ceil() as usize
    }

    fn edge_interior_free(&self, a: &JointVector, b: &JointVector) -> bool {
        self.edge_interior_hit(a, b).is_none()
    }

    /// The first intermediate state of the edge found in collision, if any.
    fn edge_interior_hit(&self, a: &JointVector, b: &JointVector) -> Option<JointVector> {
        let n = self.edge_checks(a, b).max(1);
        // Visit the states in bisection order, so a collision in the middle is found early.
        let mut stride = n.next_power_of_two();
        while stride > 1 {
            let half = stride / 2;
            let mut k = half;
            while k < n {
                if !k.is_multiple_of(stride) {
                    let q = lerp(a, b, k as f64 / n as f64);
                    if !self.world.is_free(self.model, &q) {
                        return Some(q);
                    }
                }
                k += half;
            }
            stride = half;
        }
        None
    }

    /// A collision-free joint-space path from `start` to `goal`: the straight edge when free,
    /// otherwise RRT-Connect, shortcut. The path starts at `start` and ends at `goal`.
    pub fn plan(
        &mut self,
        start: &JointVector,
        goal: &JointVector,
    ) -> Result<Vec<JointVector>, PathError> {
        if let Some(c) = self.world.check(self.model, start) {
            return Err(PathError::StartNotFree(c));
        }
        if let Some(c) = self.world.check(self.model, goal) {
            return Err(PathError::GoalNotFree(c));
        }
        if self.edge_interior_free(start, goal) {
            return Ok(vec![*start, *goal]);
        }
        let path = self.rrt_connect(start, goal)?;
        Ok(self.shortcut(path))
    }

    fn rrt_connect(
        &mut self,
        start: &JointVector,
        goal: &JointVector,
    ) -> Result<Vec<JointVector>, PathError> {
        // Sample within the limits, no farther than half a turn beyond the span of start and
        // goal: the ±360° joints would otherwise send the trees around whole turns.
        let bounds: [(f64, f64); DOF] = std::array::from_fn(|j| {
            let joint = &self.model.joints[j];
            (
                joint.lower_rad.max(start[j].min(goal[j]) - PI),
                joint.upper_rad.min(start[j].max(goal[j]) + PI),
            )
        });
        let mut trees = [Tree::new(*start), Tree::new(*goal)];
        let mut from_start = true;
        for _ in 0..self.config.max_iterations {
            let sample: JointVector =
                std::array::from_fn(|j| self.rng.random_range(bounds[j].0..=bounds[j].1));
            let (grow, other) = if from_start { (0, 1) } else { (1, 0) };
            if let Some(new) = self.extend(&mut trees[grow], &sample) {
                let target = trees[grow].nodes[new].q;
                if let Some(reached) = self.connect(&mut trees[other], &target) {
                    let (s, g) = if from_start {
                        (new, reached)
                    } else {
                        (reached, new)
                    };
                    let mut path = trees[0].path_to_root(s);
                    path.reverse();
                    let tail = trees[1].path_to_root(g);
                    path.extend(tail.into_iter().skip(1));
                    return Ok(path);
                }
            }
            from_start = !from_start;
        }
        Err(PathError::Budget {
            iterations: self.config.max_iterations,
        })
    }

    /// Grows the tree one step towards `target`; the index of the new node.
    fn extend(&self, tree: &mut Tree, target: &JointVector) -> Option<usize> {
        let near = tree.nearest(target);
        let from = tree.nodes[near].q;
        let d = dist(&from, target);
        let to = if d > self.config.step_rad {
            lerp(&from, target, self.config.step_rad / d)
        } else {
            *target
        };
        if self.world.is_free(self.model, &to) && self.edge_interior_free(&from, &to) {
            tree.nodes.push(Node {
                q: to,
                parent: near,
            });
            Some(tree.nodes.len() - 1)
        } else {
            None
        }
    }

    /// Grows the tree towards `target` until it gets there (index of the node at `target`) or
    /// is stopped.
    fn connect(&self, tree: &mut Tree, target: &JointVector) -> Option<usize> {
        loop {
            let new = self.extend(tree, target)?;
            if dist(&tree.nodes[new].q, target) < 1e-9 {
                return Some(new);
            }
        }
    }

    /// Random shortcuts, then a greedy pass that jumps to the farthest directly visible waypoint.
    fn shortcut(&mut self, mut path: Vec<JointVector>) -> Vec<JointVector> {
        for _ in 0..self.config.shortcut_attempts {
            if path.len() < 3 {
                break;
            }
            let i = self.rng.random_range(0..path.len() - 2);
            let j = self.rng.random_range(i + 2..path.len());
            if self.edge_interior_free(&path[i], &path[j]) {
                path.drain(i + 1..j);
            }
        }
        let mut out = vec![path[0]];
        let mut i = 0;
        while i + 1 < path.len() {
            let j = (i + 1..path.len())
                .rev()
                .find(|&j| j == i + 1 || self.edge_interior_free(&path[i], &path[j]))
                .unwrap_or(i + 1);
            out.push(path[j]);
            i = j;
        }
        out
    }

    /// A joint path moving the TCP on a straight line (orientation interpolated) from where it
    /// is at `start` to `target`, every edge checked. The path starts at `start`.
    pub fn cartesian(
        &self,
        start: &JointVector,
        target: &Isometry3,
    ) -> Result<Vec<JointVector>, PathError> {
        let unreachable = || PathError::CartesianUnreachable {
            target: target.translation.vector.into(),
        };
        let from = self.model.base_from_tool(start);
        let end = self.ik_continuous(target, start).ok_or_else(unreachable)?;
        let mut path = vec![*start];
        self.subdivide(&from, target, start, &end, 0, &mut path)
            .ok_or_else(unreachable)?;
        for w in path.windows(2) {
            if let Some(c) = self.world.check(self.model, &w[1]) {
                return Err(PathError::CartesianCollision(c));
            }
            if let Some(c) = self
                .edge_interior_hit(&w[0], &w[1])
                .and_then(|q| self.world.check(self.model, &q))
            {
                return Err(PathError::CartesianCollision(c));
            }
        }
        Ok(path)
    }

    /// The IK solution for `pose` nearest `seed` when it is close enough to be a continuous
    /// continuation (no joint moves more than half a turn).
    fn ik_continuous(&self, pose: &Isometry3, seed: &JointVector) -> Option<JointVector> {
        self.model
            .ik_solutions(pose, seed)
            .into_iter()
            .next()
            .filter(|q| (0..DOF).all(|j| (q[j] - seed[j]).abs() < 0.5 * PI))
    }

    /// Appends joint waypoints after `qa` up to `qb` so that linear joint interpolation keeps the
    /// TCP within tolerance of the line from `pa` to `pb`.
    fn subdivide(
        &self,
        pa: &Isometry3,
        pb: &Isometry3,
        qa: &JointVector,
        qb: &JointVector,
        depth: usize,
        out: &mut Vec<JointVector>,
    ) -> Option<()> {
        let tol = self.config.cartesian_tolerance_m;
        let within = [0.25, 0.5, 0.75].iter().all(|&s| {
            let line = interpolate_pose(pa, pb, s).translation.vector;
            let at = self
                .model
                .base_from_tool(&lerp(qa, qb, s))
                .translation
                .vector;
            (line - at).norm() <= tol
        });
        if within {
            out.push(*qb);
            return Some(());
        }
        if depth >= 10 {
            return None;
        }
        let pm = interpolate_pose(pa, pb, 0.5);
        let qm = self.ik_continuous(&pm, qa)?;
        self.subdivide(pa, &pm, qa, &qm, depth + 1, out)?;
        self.subdivide(&pm, pb, &qm, qb, depth + 1, out)
    }
}

/// Pose a fraction `s` of the way from `a` to `b` (straight translation, slerped rotation).
fn interpolate_pose(a: &Isometry3, b: &Isometry3, s: f64) -> Isometry3 {
    a.lerp_slerp(b, s)
}

#[derive(Debug, Clone, Copy)]
struct Node {
    q: JointVector,
    parent: usize,
}

#[derive(Debug)]
struct Tree {
    nodes: Vec<Node>,
}

impl Tree {
    fn new(root: JointVector) -> Self {
        Self {
            nodes: vec![Node { q: root, parent: 0 }],
        }
    }

    fn nearest(&self, q: &JointVector) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, n) in self.nodes.iter().enumerate() {
            let d = dist_sq(&n.q, q);
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// Configurations from node `i` back to the root (root last).
    fn path_to_root(&self, mut i: usize) -> Vec<JointVector> {
        let mut out = vec![self.nodes[i].q];
        while i != 0 {
            i = self.nodes[i].parent;
            out.push(self.nodes[i].q);
        }
        out
    }
}

/// For each joint, a bound on the distance from its axis of every point it moves: the chain
/// lengths out to each later frame plus the extent of the geometry that frame carries (the held
/// object included for the flange).
fn reach_bounds(model: &RobotModel, attached_extent_m: f64) -> [f64; DOF] {
    let mut offsets = [0.0; DOF + 2];
    for (offset, joint) in offsets[2..=DOF].iter_mut().zip(&model.joints[1..]) {
        *offset = joint.parent_from_joint.translation.vector.norm();
    }
    offsets[DOF + 1] = model.last_from_flange.translation.vector.norm();
    let mut extent = [0.0f64; DOF + 2];
    for link in &model.links {
        for c in &link.capsules {
            let e = c.a.coords.norm().max(c.b.coords.norm()) + c.radius;
            extent[link.frame] = extent[link.frame].max(e);
        }
    }
    let tool = model.flange_from_tool.translation.vector.norm();
    extent[DOF + 1] = extent[DOF + 1].max(tool + attached_extent_m);
    std::array::from_fn(|j| {
        let mut chain = 0.0;
        let mut best = 0.0f64;
        for f in j + 1..DOF + 2 {
            if f > j + 1 {
                chain += offsets[f];
            }
            best = best.max(chain + extent[f]);
        }
        best
    })
}

pub(crate) fn lerp(a: &JointVector, b: &JointVector, s: f64) -> JointVector {
    std::array::from_fn(|j| a[j] + (b[j] - a[j]) * s)
}

fn dist_sq(a: &JointVector, b: &JointVector) -> f64 {
    (0..DOF).map(|j| (a[j] - b[j]).powi(2)).sum()
}

fn dist(a: &JointVector, b: &JointVector) -> f64 {
    dist_sq(a, b).sqrt()
}
