//! The motion primitives the agent calls: pick, place and move to a vantage point.
//!
//! Each primitive first plans every motion it can before moving (so bad input, unreachable or
//! colliding goals are refused with the arm still), then drives a [`Robot`]. Planning alone is
//! available as [`Executor::plan_pick`] and [`Executor::plan_place`], which the benchmark uses.
//!
//! Grasps are top-down: the tool z axis points down, the fingers close along the tool y axis,
//! across the narrower side of a box. A pick goes to a pre-grasp pose above the grasp, descends
//! in a straight line, closes, and lifts straight up; a place goes above the release pose,
//! descends straight, opens and retreats straight up.

use crate::collision::{
    Collision, CollisionOptions, CollisionWorld, footprints_overlap, half_width_across, shape_aabb,
};
use crate::model::{DOF, JointVector, RobotModel};
use crate::planner::{MotionPlanner, PathError, PlannerConfig};
use crate::timing::time_parameterize;
use crate::{Isometry3, Point3, Vector3};
use graspgraph_types::{
    CameraMount, ExpectedGrasp, GraspFailure, GraspReport, NamedObstacle, PlacedShape,
    PlanningScene, ReleaseReport, Robot, RobotError, Shape, Trajectory, UnitQuaternion,
    VantagePoint,
};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Where to put the held object.
///
/// `point` gives the x and y where the held object's centroid should come to rest; its z is not
/// used: the height follows from what lies under the object there — the table, the top of
/// another object, or a container's floor (when the object fits through the opening). `onto`
/// names the body to put it on or into; with `None` the highest surface under the object is used.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaceTarget {
    /// Target position of the held object's centroid, base frame (x and y used), metres.
    pub point: Point3,
    /// The body to place on or into, when the caller means one.
    pub onto: Option<String>,
}

/// Why a primitive refused or failed. The messages are written for the model that called it:
/// what went wrong and what it can do instead.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MotionError {
    /// The run was interrupted (Ctrl-C or SIGTERM) before this motion began. Nothing moved.
    #[error(
        "the run was interrupted (Ctrl-C or SIGTERM) before this motion began. Nothing moved; no further motion starts"
    )]
    Stopped,
    /// An input was NaN, infinite or malformed. Nothing moved.
    #[error("invalid input: {what}. Nothing moved; call again with finite coordinates in metres")]
    InvalidInput {
        /// What was wrong.
        what: String,
    },
    /// The named object is not in the robot's planning scene. Nothing moved.
    #[error(
        "there is no object '{name}' in the robot's world. Nothing moved; use a name from the scene graph"
    )]
    UnknownObject {
        /// The name given.
        name: String,
    },
    /// The target lies beyond the arm's reach or outside its workspace box. Nothing moved.
    #[error(
        "the point ({:.3}, {:.3}, {:.3}) is outside the robot's workspace (reach {reach_m:.2} m from the base). Nothing moved; choose a point closer to the robot",
        point[0], point[1], point[2]
    )]
    TargetOutsideWorkspace {
        /// The point, base frame.
        point: [f64; 3],
        /// The arm's reach, metres.
        reach_m: f64,
    },
    /// No joint configuration puts the tool where the motion needs it. Nothing moved.
    #[error(
        "no arm configuration reaches {what}. Nothing moved; the pose is out of reach for the arm: choose another target"
    )]
    NoIk {
        /// The pose, in words.
        what: String,
    },
    /// The arm would collide at the goal. Nothing moved.
    #[error(
        "{what} is blocked: {collision}. Nothing moved; clear '{body}' away first or choose another target"
    )]
    GoalInCollision {
        /// The goal, in words.
        what: String,
        /// The body in the way.
        body: String,
        /// What touches.
        collision: Collision,
    },
    /// The planner found no collision-free motion. Nothing moved.
    #[error(
        "no collision-free motion to {what} was found ({reason}). Nothing moved; clear the way or choose another target"
    )]
    NoPath {
        /// The goal, in words.
        what: String,
        /// The planner's reason.
        reason: PathError,
    },
    /// The gripper already holds an object. Nothing moved.
    #[error("the gripper already holds '{object}'. Nothing moved; place it first (place_object)")]
    AlreadyHolding {
        /// What it holds.
        object: String,
    },
    /// The gripper holds nothing to place. Nothing moved.
    #[error(
        "the gripper holds nothing to place. Nothing moved; pick an object first (pick_object)"
    )]
    NotHolding,
    /// There is nothing under the place target to put the object on. Nothing moved.
    #[error("nothing lies under ({:.3}, {:.3}){onto} to put the object on. Nothing moved; choose a point over the table, an object or a container", point[0], point[1], onto = .onto.as_ref().map(|o| format!(" on '{o}'")).unwrap_or_default())]
    NoSupport {
        /// The target point.
        point: [f64; 3],
        /// The body the caller asked for.
        onto: Option<String>,
    },
    /// At the place point the held object would rest on the edge of a lower body and topple.
    /// Nothing moved.
    #[error("'{object}' would rest on the edge of '{on}' at ({:.3}, {:.3}) and topple. Nothing moved; get a free point with room for the whole of '{object}', away from '{on}'", point[0], point[1])]
    WouldTopple {
        /// The held object.
        object: String,
        /// The body under part of its footprint.
        on: String,
        /// The place point.
        point: [f64; 3],
    },
    /// A body under the held object's footprint at the place point rises above the surface the
    /// point lies on. Nothing moved.
    #[error("at ({:.3}, {:.3}) '{object}' would rest on '{by}', {:.3} m above the point, not on the surface there. Nothing moved; get a free point with room for the whole of '{object}'", point[0], point[1], rise_m)]
    SpotTaken {
        /// The held object.
        object: String,
        /// The body standing there.
        by: String,
        /// The place point.
        point: [f64; 3],
        /// How far that body's top rises above the point, metres.
        rise_m: f64,
    },
    /// The gripper did not take hold of the object; the arm went back up empty-handed.
    #[error("the grasp failed: {0}")]
    GraspFailed(GraspFailure),
    /// The robot refused or failed to execute a motion.
    #[error("the robot failed to execute the motion: {0}")]
    Robot(RobotError),
}

/// Settings of the primitives.
#[derive(Debug, Clone, PartialEq)]
pub struct ExecutionConfig {
    /// Collision options (margin, obstacle mode, workspace). `ignore` is set per primitive.
    pub collision: CollisionOptions,
    /// Planner settings.
    pub planner: PlannerConfig,
    /// Height of the pre-grasp and pre-place poses above the grasp and release, metres.
    pub approach_m: f64,
    /// How far a pick lifts the object straight up, metres.
    pub lift_m: f64,
    /// Gap left under the held object at release, beyond the collision margin, metres.
    pub release_gap_m: f64,
    /// How deep the finger pads reach below an object's top at most, metres.
    pub grasp_depth_m: f64,
}

impl Default for ExecutionConfig {
    fn default() -> Self {
        Self {
            collision: CollisionOptions::default(),
            planner: PlannerConfig::default(),
            approach_m: 0.12,
            lift_m: 0.15,
            release_gap_m: 0.005,
            grasp_depth_m: 0.05,
        }
    }
}

/// The planned motions of a pick, each a trajectory that starts and ends at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct PickPlan {
    /// From the start to the pre-grasp pose.
    pub approach: Trajectory,
    /// Straight down to the grasp.
    pub descend: Trajectory,
    /// Straight up with the object (planned from the estimated hold; re-planned after closing).
    pub lift: Trajectory,
    /// TCP pose at the grasp.
    pub base_from_tool_grasp: Isometry3,
    /// TCP pose at the end of the lift.
    pub base_from_tool_lifted: Isometry3,
    /// Joint positions at the end of the lift.
    pub lifted: JointVector,
    /// Gap between the finger pads for the approach and descent, metres.
    pub finger_opening_m: f64,
}

/// The planned motions of a place.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacePlan {
    /// From the start to above the release pose.
    pub approach: Trajectory,
    /// Straight down to the release pose.
    pub descend: Trajectory,
    /// Straight up after opening.
    pub retreat: Trajectory,
    /// TCP pose at release.
    pub base_from_tool_release: Isometry3,
    /// Joint positions at the end of the retreat.
    pub retreated: JointVector,
    /// Gap between the finger pads once opened to let go, metres.
    pub finger_opening_m: f64,
    /// How far the object falls onto its support once let go (the collision margin, the
    /// release gap and any drop into a container), metres.
    pub fall_m: f64,
}

/// Drives a [`Robot`] through the primitives with one robot model and configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Executor {
    /// The arm.
    pub model: RobotModel,
    /// Settings.
    pub config: ExecutionConfig,
}

/// Tool orientation pointing straight down, fingers closing along (sin ψ, −cos ψ, 0).
pub fn top_down(yaw_rad: f64) -> UnitQuaternion {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
}

/// `scene` with `object` taken from the obstacles and attached to the tool, held as it lies
/// when the TCP is at `base_from_tool` (the planner's estimate of a grasp).
pub fn scene_after_grasp(
    scene: &PlanningScene,
    object: &str,
    base_from_tool: &Isometry3,
) -> PlanningScene {
    let tool_from_base = base_from_tool.inverse();
    let mut out = scene.clone();
    if let Some(i) = out.obstacles.iter().position(|o| o.name == object) {
        let body = out.obstacles.remove(i);
        out.attached = Some(NamedObstacle {
            shapes: body
                .shapes
                .iter()
                .map(|s| PlacedShape::new(s.shape, tool_from_base * s.pose))
                .collect(),
            ..body
        });
    }
    out
}

/// `scene` with its attached object let go with the TCP at `base_from_tool`, resting where
/// `report` says: its shapes as the tool carried them, moved so that their centre is the
/// reported centroid. A body that toppled lies in an unknown pose: it becomes an upright cube
/// as wide as the held shapes' longest extent, around the reported centroid.
pub fn scene_after_release(
    scene: &PlanningScene,
    base_from_tool: &Isometry3,
    report: &ReleaseReport,
) -> PlanningScene {
    let mut out = scene.clone();
    let Some(held) = out.attached.take() else {
        return out;
    };
    let carried: Vec<PlacedShape> = held
        .shapes
        .iter()
        .map(|s| PlacedShape::new(s.shape, base_from_tool * s.pose))
        .collect();
    let (lo, hi) = carried.iter().map(shape_aabb).fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), (a, b)| (lo.inf(&a), hi.sup(&b)),
    );
    let rest = Vector3::from(report.position);
    let shapes = if carried.is_empty() {
        carried
    } else if report.toppled {
        let half = 0.5 * (hi - lo).max();
        vec![PlacedShape::new(
            Shape::Box {
                half_extents: Vector3::repeat(half),
            },
            Isometry3::translation(rest.x, rest.y, rest.z),
        )]
    } else {
        let shift = rest - 0.5 * (lo + hi);
        carried
            .into_iter()
            .map(|s| {
                let mut pose = s.pose;
                pose.translation.vector += shift;
                PlacedShape::new(s.shape, pose)
            })
            .collect()
    };
    out.obstacles.retain(|o| o.name != report.object);
    out.obstacles.push(NamedObstacle {
        name: report.object.clone(),
        shapes,
        ..held
    });
    out
}

impl Executor {
    /// An executor with the default configuration.
    pub fn new(model: RobotModel) -> Self {
        Self {
            model,
            config: ExecutionConfig::default(),
        }
    }

    /// Horizontal reach from the base axis to the TCP, metres (for the workspace check).
    pub fn reach_m(&self) -> f64 {
        match &self.model.dh {
            Some(dh) => (dh.a[1].abs() + dh.a[2].abs() + dh.d[4]).max(dh.d[3] + dh.d[5]),
            None => self
                .model
                .joints
                .iter()
                .map(|j| j.parent_from_joint.translation.vector.norm())
                .sum(),
        }
    }

    fn world(&self, scene: &PlanningScene, ignore: Option<&str>) -> CollisionWorld {
        CollisionWorld::new(
            scene,
            CollisionOptions {
                ignore: ignore.map(str::to_string),
                ..self.config.collision.clone()
            },
        )
    }

    fn check_target(&self, p: &Point3) -> Result<(), MotionError> {
        if !p.iter().all(|c| c.is_finite()) {
            return Err(MotionError::InvalidInput {
                what: format!("the target point {p:?} is not finite"),
            });
        }
        let horizontal = p.x.hypot(p.y);
        if horizontal > self.reach_m() || !self.config.collision.workspace.contains(p) {
            return Err(MotionError::TargetOutsideWorkspace {
                point: [p.x, p.y, p.z],
                reach_m: self.reach_m(),
            });
        }
        Ok(())
    }

    /// Plans a top-down pick of `object` at `centroid` from joint state `start` in `scene`.
    /// Everything but the object being grasped is an obstacle.
    pub fn plan_pick(
        &self,
        scene: &PlanningScene,
        start: &JointVector,
        object: &str,
        centroid: &Point3,
    ) -> Result<PickPlan, MotionError> {
        check_joints(start)?;
        if let Some(held) = &scene.attached {
            return Err(MotionError::AlreadyHolding {
                object: held.name.clone(),
            });
        }
        self.check_target(centroid)?;
        let body = scene
            .obstacles
            .iter()
            .find(|o| o.name == object)
            .ok_or_else(|| MotionError::UnknownObject {
                name: object.to_string(),
            })?;
        // The part the fingers close on: of the body's shapes within reach of the centroid
        // estimate, the highest that fits between the fingers; when none near it fits but the
        // estimate lies on the body (a lid's plate, located off-centre when partly seen), the
        // fitting part nearest to it (the lid's knob); else the highest near it, else the nearest.
        let estimate = centroid.coords.xy();
        let max_opening_m = self.model.gripper.max_opening_m;
        let horizontal = |s: &PlacedShape| (s.pose.translation.vector.xy() - estimate).norm();
        let nearest = |a: &&PlacedShape, b: &&PlacedShape| horizontal(a).total_cmp(&horizontal(b));
        let highest = |a: &&PlacedShape, b: &&PlacedShape| a.top_z().total_cmp(&b.top_z());
        let fits = |s: &&PlacedShape| s.shape.grasp_width_m() <= max_opening_m;
        let near: Vec<&PlacedShape> = body
            .shapes
            .iter()
            .filter(|s| footprint_overlaps(s, &estimate, PART_REACH_M))
            .collect();
        let on_body = body
            .shapes
            .iter()
            .any(|s| footprint_overlaps(s, &estimate, 1e-9));
        let part = near
            .iter()
            .copied()
            .filter(fits)
            .max_by(highest)
            .or_else(|| {
                on_body
                    .then(|| body.shapes.iter().filter(fits).min_by(nearest))
                    .flatten()
            })
            .or_else(|| near.iter().copied().max_by(highest))
            .or_else(|| body.shapes.iter().min_by(nearest))
            .ok_or_else(|| MotionError::InvalidInput {
                what: format!("object '{object}' has no shape in the robot's world"),
            })?;
        // Close where the estimate lies; on a compound body's part beside it (the knob of a lid
        // located by its plate), on the part's own axis.
        let centre_xy = if body.shapes.len() > 1 && !footprint_overlaps(part, &estimate, 1e-9) {
            part.pose.translation.vector.xy()
        } else {
            estimate
        };
        let width = part.shape.grasp_width_m();
        if width > max_opening_m {
            return Err(MotionError::GraspFailed(GraspFailure::TooWide {
                object: object.to_string(),
                width_m: width,
                max_m: max_opening_m,
            }));
        }
        // The fingers open a little wider than the part for the descent, no wider, so that they
        // pass between the part and its neighbours (container walls, objects beside it).
        let opening_m = (width + 2.0 * FINGER_CLEARANCE_M).min(max_opening_m);
        let top = part.top_z();
        let part_bottom = part.pose.translation.z - part.shape.half_height();
        let bottom = body
            .shapes
            .iter()
            .map(|s| s.pose.translation.z - s.shape.half_height())
            .fold(f64::INFINITY, f64::min);
        // The approach avoids the object too; only the descent and lift may come close to it.
        let all = self.world(scene, None);
        let others = self.world(scene, Some(object));
        let what = format!("the grasp of '{object}'");
        let yaws = grasp_yaws(part, max_opening_m);
        // The finger tips stay above the part's own bottom and above any other part of the
        // body beneath it (a lid's plate under its knob) ...
        let own_floor = body
            .shapes
            .iter()
            .filter(|s| !std::ptr::eq(*s, part) && s.top_z() <= part.pose.translation.z)
            .map(PlacedShape::top_z)
            .fold(part_bottom, f64::max);
        let mut last = None;
        // At the centre in every direction first, then off it along a long part's axis with
        // the fingers across it.
        let tries = yaws.iter().map(|&yaw| (centre_xy, yaw)).chain(
            grasp_slides(part, &centre_xy)
                .into_iter()
                .flat_map(|xy| yaws.iter().take(2).map(move |&yaw| (xy, yaw))),
        );
        for (xy, yaw) in tries {
            // ... and above whatever other body lies below the part under the grasp axis (the
            // disc a disc is stacked on, as seen: a perceived top may stand a little proud of
            // where the part's own bottom was seen) or under a finger (the rim of a wider disc
            // beneath, seen apart from its middle).
            let across = nalgebra::Vector2::new(yaw.sin(), -yaw.cos())
                * (opening_m / 2.0 + self.model.gripper.finger_radius_m);
            let fingers = [xy + across, xy - across];
            let under = |s: &PlacedShape| {
                footprint_overlaps(s, &xy, 1e-9)
                    || fingers
                        .iter()
                        .any(|f| footprint_overlaps(s, f, self.model.gripper.finger_radius_m))
            };
            let floor = scene
                .obstacles
                .iter()
                .filter(|o| o.name != object)
                .flat_map(|o| o.shapes.iter())
                .filter(|s| under(s) && s.top_z() <= part.pose.translation.z)
                .map(PlacedShape::top_z)
                .fold(own_floor, f64::max);
            let lowest_tcp = floor
                + self.model.gripper.finger_tip_below_tcp_m
                + self.config.collision.margin_m
                + 0.003;
            let z = centroid
                .z
                .max(top - self.config.grasp_depth_m)
                .max(lowest_tcp);
            // Above whatever stands around the object (container walls, tall neighbours) before
            // moving sideways: the finger tips at the pre-grasp, the object's bottom after the
            // lift.
            let margin = self.config.collision.margin_m + 0.01;
            let around = surround_top(scene, &xy, SURROUND_M, Some(object));
            let pre_m = self
                .config
                .approach_m
                .max(around + self.model.gripper.finger_tip_below_tcp_m + margin - z);
            let lift_m = self.config.lift_m.max(around + margin - bottom);
            let grasp = Isometry3::from_parts(Vector3::new(xy.x, xy.y, z).into(), top_down(yaw));
            match self.plan_pick_at(
                opening_m,
                [&all, &others],
                start,
                &grasp,
                [pre_m, lift_m],
                &what,
            ) {
                Ok(plan) => return Ok(plan),
                Err(e) => last = Some(prefer(last, e)),
            }
        }
        Err(last.unwrap_or(MotionError::NoIk { what }))
    }

    /// Plans a pick at one grasp pose with the fingers `opening_m` apart; `all` holds every
    /// body, `others` every body but the one grasped.
    fn plan_pick_at(
        &self,
        opening_m: f64,
        [all, others]: [&CollisionWorld; 2],
        start: &JointVector,
        grasp: &Isometry3,
        [pre_m, lift_m]: [f64; 2],
        what: &str,
    ) -> Result<PickPlan, MotionError> {
        let up = |h: f64| {
            Isometry3::from_parts(
                (grasp.translation.vector + Vector3::z() * h).into(),
                grasp.rotation,
            )
        };
        let model = &self.model.with_finger_opening(opening_m);
        let pre = up(pre_m);
        let lifted = up(lift_m);
        let q_pre = self.free_ik(
            model,
            all,
            &pre,
            start,
            &format!("the pre-grasp pose above {what}"),
        )?;
        let near = MotionPlanner::new(model, others, self.config.planner.clone());
        let down = near
            .cartesian(&q_pre, grasp)
            .map_err(|e| self.segment_error(e, what))?;
        let q_grasp = *down.last().unwrap_or(&q_pre);
        // The vertical lift is checked for the arm only: the object rises out of its own
        // footprint, and whatever lies on top of it makes the grasp itself fail.
        let lift = near
            .cartesian(&q_grasp, &lifted)
            .map_err(|e| self.segment_error(e, &format!("the lift after {what}")))?;
        let mut planner = MotionPlanner::new(model, all, self.config.planner.clone());
        let approach = planner
            .plan(start, &q_pre)
            .map_err(|reason| MotionError::NoPath {
                what: format!("the pre-grasp pose above {what}"),
                reason,
            })?;
        Ok(PickPlan {
            approach: time_parameterize(model, &approach),
            descend: time_parameterize(model, &down),
            lifted: *lift.last().unwrap_or(&q_grasp),
            lift: time_parameterize(model, &lift),
            base_from_tool_grasp: *grasp,
            base_from_tool_lifted: lifted,
            finger_opening_m: opening_m,
        })
    }

    /// Plans a place of the held object (`scene.attached`) at `target` from joint state `start`.
    pub fn plan_place(
        &self,
        scene: &PlanningScene,
        start: &JointVector,
        target: &PlaceTarget,
    ) -> Result<PlacePlan, MotionError> {
        check_joints(start)?;
        let held = scene.attached.as_ref().ok_or(MotionError::NotHolding)?;
        self.check_target(&target.point)?;
        if let Some(onto) = &target.onto
            && !scene.obstacles.iter().any(|o| &o.name == onto)
        {
            return Err(MotionError::UnknownObject { name: onto.clone() });
        }
        let world = self.world(scene, None);
        // After release the object stays where it is and the fingers rise around it.
        let empty = PlanningScene {
            obstacles: scene.obstacles.clone(),
            attached: None,
        };
        let after = self.world(&empty, Some(&held.name));
        // The fingers let go opening a little wider than the object, no wider, so that they rise
        // between it and its neighbours (planned that wide all along, which is conservative).
        let opening_m = (2.0 * half_width_across(&held.shapes, &Vector3::y())
            + 2.0 * FINGER_CLEARANCE_M)
            .min(self.model.gripper.max_opening_m);
        let start_yaw = yaw_of(&self.model.base_from_tool(start).rotation);
        let what = format!("the place pose of '{}'", held.name);
        let mut last = None;
        // The target point first, then free spots around it (inside a container's opening, or
        // within a few centimetres of a point on the table) when it is blocked.
        let (points, drops) = place_candidates(scene, held, target);
        let tries = drops
            .iter()
            .flat_map(|&drop| points.iter().enumerate().map(move |(i, &p)| (i, p, drop)));
        for (i, point, drop) in tries {
            let target = &PlaceTarget {
                point,
                onto: target.onto.clone(),
            };
            for dyaw in TURNS_RAD {
                let rotation = top_down(start_yaw + dyaw);
                let point = [target.point.x, target.point.y, target.point.z];
                let release = match self.release_pose(scene, held, &rotation, target, drop) {
                    Ok(release) => release,
                    Err(NoRelease::NothingUnder) => {
                        let no_support = MotionError::NoSupport {
                            point,
                            onto: target.onto.clone(),
                        };
                        if i == 0 && target.onto.is_none() {
                            return Err(no_support);
                        }
                        last.get_or_insert(no_support);
                        continue;
                    }
                    Err(NoRelease::WouldTopple { on }) => {
                        last.get_or_insert(MotionError::WouldTopple {
                            object: held.name.clone(),
                            on,
                            point,
                        });
                        continue;
                    }
                    Err(NoRelease::Taken { by, rise_m }) => {
                        last.get_or_insert(MotionError::SpotTaken {
                            object: held.name.clone(),
                            by,
                            point,
                            rise_m,
                        });
                        continue;
                    }
                };
                // Above the walls or neighbours around the target with the held object's bottom,
                // and with the finger tips on the way out.
                let xy = target.point.coords.xy();
                let around = surround_top(scene, &xy, SURROUND_M, None);
                let clear = self.config.collision.margin_m + 0.01;
                let tip = self.model.gripper.finger_tip_below_tcp_m;
                let z = release.tcp.translation.z;
                let above_m = self
                    .config
                    .approach_m
                    .max(around + clear + release.tcp_above_bottom_m - z)
                    .max(around + clear + tip - z);
                match self.plan_place_at(
                    opening_m,
                    [&world, &after],
                    start,
                    &release.tcp,
                    [above_m, release.fall_m],
                    &what,
                ) {
                    Ok(plan) => return Ok(plan),
                    // Report the failure at the requested point, not an alternative's.
                    Err(e) if last.is_none() || i == 0 => last = Some(prefer(last, e)),
                    Err(_) => {}
                }
            }
        }
        Err(last.unwrap_or(MotionError::NoIk { what }))
    }

    /// Plans a place at one release pose with the fingers `opening_m` apart; `after` is the
    /// world once the object is let go, `above_m` the height of the pose above the release and
    /// `fall_m` how far the object falls once let go.
    fn plan_place_at(
        &self,
        opening_m: f64,
        [world, after]: [&CollisionWorld; 2],
        start: &JointVector,
        release: &Isometry3,
        [above_m, fall_m]: [f64; 2],
        what: &str,
    ) -> Result<PlacePlan, MotionError> {
        let up = |p: &Isometry3, h: f64| {
            Isometry3::from_parts((p.translation.vector + Vector3::z() * h).into(), p.rotation)
        };
        let model = &self.model.with_finger_opening(opening_m);
        let above = up(release, above_m);
        let q_above = self.free_ik(
            model,
            world,
            &above,
            start,
            &format!("the pose above {what}"),
        )?;
        let planner = MotionPlanner::new(model, world, self.config.planner.clone());
        let down = planner
            .cartesian(&q_above, release)
            .map_err(|e| self.segment_error(e, what))?;
        let q_release = *down.last().unwrap_or(&q_above);
        let retreat_planner = MotionPlanner::new(model, after, self.config.planner.clone());
        let retreat = retreat_planner
            .cartesian(&q_release, &above)
            .map_err(|e| self.segment_error(e, &format!("the retreat after {what}")))?;
        let mut planner = planner;
        let approach = planner
            .plan(start, &q_above)
            .map_err(|reason| MotionError::NoPath {
                what: format!("the pose above {what}"),
                reason,
            })?;
        Ok(PlacePlan {
            approach: time_parameterize(model, &approach),
            descend: time_parameterize(model, &down),
            retreated: *retreat.last().unwrap_or(&q_release),
            retreat: time_parameterize(model, &retreat),
            base_from_tool_release: *release,
            finger_opening_m: opening_m,
            fall_m,
        })
    }

    /// The release of `held` with the given tool rotation so that its centroid is over the
    /// target and its bottom a small gap (plus `drop_m`) above the support under it.
    ///
    /// Into an open container, what it already holds under the footprint bears the object too.
    /// On a point (no `onto`), or on a container's contents, the highest surface under the
    /// object's footprint must also lie under its centre: an object let go over the edge of a
    /// lower neighbour (a lid over an apple, a wrench half over a screwdriver in a box) would rest
    /// tilted on it and topple.
    fn release_pose(
        &self,
        scene: &PlanningScene,
        held: &NamedObstacle,
        rotation: &UnitQuaternion,
        target: &PlaceTarget,
        drop_m: f64,
    ) -> Result<Release, NoRelease> {
        let oriented = Isometry3::from_parts(Vector3::zeros().into(), *rotation);
        let shapes: Vec<PlacedShape> = held
            .shapes
            .iter()
            .map(|s| PlacedShape::new(s.shape, oriented * s.pose))
            .collect();
        let n = shapes.len().max(1) as f64;
        let centre = shapes
            .iter()
            .map(|s| s.pose.translation.vector)
            .sum::<Vector3>()
            / n;
        let bottom = shapes
            .iter()
            .map(|s| s.pose.translation.z - s.shape.half_height())
            .fold(f64::INFINITY, f64::min);
        let xy = target.point.coords.xy();
        // The held shapes as they will stand, centred over the point.
        let over = Isometry3::translation(xy.x - centre.x, xy.y - centre.y, 0.0);
        let placed: Vec<PlacedShape> = shapes
            .iter()
            .map(|s| PlacedShape::new(s.shape, over * s.pose))
            .collect();
        // Into an open container (walls around the point), what it already holds under the
        // footprint bears the object too: the container's floor, or the contents' tops.
        let into = target.onto.as_ref().filter(|n| {
            scene
                .obstacles
                .iter()
                .find(|o| &o.name == *n)
                .is_some_and(|o| !floor_and_walls(o, &xy).1.is_empty())
        });
        let under: Vec<(&NamedObstacle, &PlacedShape)> = scene
            .obstacles
            .iter()
            .filter(|o| into.is_some() || target.onto.as_ref().is_none_or(|n| n == &o.name))
            .flat_map(|o| o.shapes.iter().map(move |s| (o, s)))
            .filter(|(_, s)| placed.iter().any(|h| footprints_overlap(h, s)))
            .collect();
        let support = under
            .iter()
            .map(|(_, s)| s.top_z())
            .fold(None, |acc: Option<f64>, z| {
                Some(acc.map_or(z, |a| a.max(z)))
            })
            .ok_or(NoRelease::NothingUnder)?;
        // On a point, the object rests on the surface the point lies on: a higher top under its
        // footprint is a body standing there (a spot beside the apple must not stack on it).
        let rise_m = support - target.point.z;
        if target.onto.is_none() && rise_m > POINT_SURFACE_M {
            let by = under
                .iter()
                .find(|(_, s)| s.top_z() >= support)
                .map_or_else(String::new, |(o, _)| o.name.clone());
            return Err(NoRelease::Taken { by, rise_m });
        }
        // On a point, or on what a container holds, the highest surface must lie under the
        // centre; a container's own walls and floor hold whatever rests on them.
        let highest = || {
            under
                .iter()
                .filter(|(_, s)| s.top_z() >= support - SAME_SURFACE_M)
        };
        let on_contents = into.is_some_and(|n| highest().all(|(o, _)| &o.name != n));
        if (target.onto.is_none() || on_contents)
            && !highest().any(|(_, s)| footprint_overlaps(s, &xy, 1e-9))
        {
            let on = highest()
                .next()
                .map_or_else(String::new, |(o, _)| o.name.clone());
            return Err(NoRelease::WouldTopple { on });
        }
        let fall_m = self.config.collision.margin_m + self.config.release_gap_m + drop_m;
        let tcp = Vector3::new(xy.x - centre.x, xy.y - centre.y, support + fall_m - bottom);
        Ok(Release {
            tcp: Isometry3::from_parts(tcp.into(), *rotation),
            tcp_above_bottom_m: -bottom,
            fall_m,
        })
    }

    fn free_ik(
        &self,
        model: &RobotModel,
        world: &CollisionWorld,
        pose: &Isometry3,
        seed: &JointVector,
        what: &str,
    ) -> Result<JointVector, MotionError> {
        let solutions = model.ik_solutions(pose, seed);
        if solutions.is_empty() {
            return Err(MotionError::NoIk {
                what: what.to_string(),
            });
        }
        let mut first_collision = None;
        for q in &solutions {
            match world.check(model, q) {
                None => return Ok(*q),
                Some(c) => {
                    first_collision.get_or_insert(c);
                }
            }
        }
        let collision = first_collision.unwrap_or(Collision::JointLimit {
            joint: String::new(),
        });
        Err(goal_in_collision(what, collision))
    }

    fn segment_error(&self, e: PathError, what: &str) -> MotionError {
        match e {
            PathError::CartesianUnreachable { .. } => MotionError::NoIk {
                what: format!("a straight tool motion for {what}"),
            },
            PathError::CartesianCollision(c) => goal_in_collision(what, c),
            reason => MotionError::NoPath {
                what: what.to_string(),
                reason,
            },
        }
    }

    /// Picks `object` at `centroid` in `scene` (what the arm must avoid): plans the approach,
    /// descent and lift, moves, closes the gripper, and lifts with the object. Once the fingers
    /// hold it, `scene` carries the object attached to the tool as it lay when they closed
    /// ([`scene_after_grasp`] at the TCP pose read back from the robot). Returns what the
    /// gripper holds.
    pub fn pick(
        &self,
        robot: &mut dyn Robot,
        scene: &mut PlanningScene,
        object: &str,
        centroid: Point3,
    ) -> Result<GraspReport, MotionError> {
        if let Some(held) = robot.held_object() {
            return Err(MotionError::AlreadyHolding { object: held });
        }
        let start = current_joints(robot)?;
        let plan = self.plan_pick(scene, &start, object, &centroid)?;
        robot
            .open_gripper(plan.finger_opening_m)
            .map_err(MotionError::Robot)?;
        execute(robot, &plan.approach)?;
        execute(robot, &plan.descend)?;
        // What the fingers should close on, for a backend that cannot see it: the planned part's
        // width (the descent opening less its clearance; exact below the stroke's end).
        let expected = ExpectedGrasp {
            object: object.to_string(),
            tool_from_object: plan.base_from_tool_grasp.inverse()
                * Isometry3::translation(centroid.x, centroid.y, centroid.z),
            width_m: (plan.finger_opening_m - 2.0 * FINGER_CLEARANCE_M).max(0.0),
        };
        let report = match robot.close_gripper(&expected) {
            Ok(r) => r,
            Err(RobotError::Grasp(failure)) => {
                // Go back up empty-handed so the arm is clear for the next command.
                execute(robot, &reversed(&plan.descend))?;
                return Err(MotionError::GraspFailed(failure));
            }
            Err(e) => return Err(MotionError::Robot(e)),
        };
        // The body the fingers closed on, as the scene names it (the one planned for, unless
        // the robot reports another body of the scene).
        let held = if scene.obstacles.iter().any(|o| o.name == report.object) {
            report.object.clone()
        } else {
            object.to_string()
        };
        let here = current_joints(robot)?;
        *scene = scene_after_grasp(scene, &held, &self.model.base_from_tool(&here));
        // Re-plan the lift from where the arm is, without the held object (it rises out of its
        // own footprint; see `plan_pick_at`).
        let lifted = plan.base_from_tool_lifted;
        let empty = PlanningScene {
            attached: None,
            ..scene.clone()
        };
        let world = self.world(&empty, Some(&held));
        let model = self.model.with_finger_opening(report.width_m);
        let planner = MotionPlanner::new(&model, &world, self.config.planner.clone());
        let lift = planner
            .cartesian(&here, &lifted)
            .map_err(|e| self.segment_error(e, &format!("the lift of '{}'", report.object)))?;
        execute(robot, &time_parameterize(&model, &lift))?;
        Ok(report)
    }

    /// Places the held object (`scene.attached`) at `target`, avoiding what `scene` holds: plans
    /// the approach, descent and retreat, moves, opens the gripper and retreats. Once the
    /// fingers let go, `scene` holds the object where the robot reports it came to rest
    /// ([`scene_after_release`]). Returns that report.
    pub fn place(
        &self,
        robot: &mut dyn Robot,
        scene: &mut PlanningScene,
        target: &PlaceTarget,
    ) -> Result<ReleaseReport, MotionError> {
        if robot.held_object().is_none() {
            return Err(MotionError::NotHolding);
        }
        let start = current_joints(robot)?;
        let plan = self.plan_place(scene, &start, target)?;
        execute(robot, &plan.approach)?;
        execute(robot, &plan.descend)?;
        let mut report = robot
            .open_gripper(plan.finger_opening_m)
            .map_err(MotionError::Robot)?
            .ok_or(MotionError::NotHolding)?;
        // A robot that cannot see where the body came to rest reports where the tool let it go:
        // it falls the gap left under it onto its support.
        if !robot.observes_release() {
            report.position[2] -= plan.fall_m;
        }
        let here = current_joints(robot)?;
        *scene = scene_after_release(scene, &self.model.base_from_tool(&here), &report);
        execute(robot, &plan.retreat)?;
        Ok(report)
    }

    /// Moves the arm, avoiding what `scene` holds, so the wrist camera is at
    /// `view.camera_position` looking at `view.look_at`, the image rotated about the optical
    /// axis as far as needed to find a free pose.
    pub fn move_to_vantage(
        &self,
        robot: &mut dyn Robot,
        scene: &PlanningScene,
        mount: &CameraMount,
        view: &VantagePoint,
    ) -> Result<(), MotionError> {
        let start = current_joints(robot)?;
        let trajectory = self.plan_vantage(scene, &start, mount, view)?;
        execute(robot, &trajectory)
    }

    /// Plans the motion of [`Executor::move_to_vantage`] without moving.
    pub fn plan_vantage(
        &self,
        scene: &PlanningScene,
        start: &JointVector,
        mount: &CameraMount,
        view: &VantagePoint,
    ) -> Result<Trajectory, MotionError> {
        check_joints(start)?;
        let eye = Point3::from(view.camera_position);
        let at = Point3::from(view.look_at);
        if !at.iter().all(|c| c.is_finite()) {
            return Err(MotionError::InvalidInput {
                what: format!("the look-at point of vantage '{}' is not finite", view.name),
            });
        }
        self.check_target(&eye)?;
        let forward = at - eye;
        if forward.norm() < 1e-6 {
            return Err(MotionError::InvalidInput {
                what: format!("vantage '{}' looks at its own camera position", view.name),
            });
        }
        let world = self.world(scene, None);
        let what = format!("the camera pose of vantage '{}'", view.name);
        let flange_from_tool = self.model.flange_from_tool;
        let camera_from_flange = mount.flange_from_camera.inverse();
        let mut last = None;
        for roll in TURNS_RAD {
            let base_from_camera =
                Isometry3::from_parts(eye.coords.into(), look_rotation(&forward, roll));
            let tool = base_from_camera * camera_from_flange * flange_from_tool;
            let q = match self.free_ik(&self.model, &world, &tool, start, &what) {
                Ok(q) => q,
                Err(e) => {
                    last = Some(prefer(last, e));
                    continue;
                }
            };
            let mut planner = MotionPlanner::new(&self.model, &world, self.config.planner.clone());
            match planner.plan(start, &q) {
                Ok(path) => return Ok(time_parameterize(&self.model, &path)),
                Err(reason) => {
                    last = Some(prefer(
                        last,
                        MotionError::NoPath {
                            what: what.clone(),
                            reason,
                        },
                    ))
                }
            }
        }
        Err(last.unwrap_or(MotionError::NoIk { what }))
    }
}

/// Rotation of a camera frame (z forward, x right, y down) looking along `forward`, rolled by
/// `roll` about its optical axis from the pose whose image "down" points most downwards.
fn look_rotation(forward: &Vector3, roll: f64) -> UnitQuaternion {
    let z = forward.normalize();
    // Image-down direction: world down projected off the optical axis, or +x for a view
    // straight down or up.
    let down = -Vector3::z();
    let mut y = down - z * z.dot(&down);
    if y.norm() < 1e-6 {
        y = Vector3::x() - z * z.x;
    }
    let y = y.normalize();
    let x = y.cross(&z);
    let base =
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    UnitQuaternion::from_rotation_matrix(&base)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll)
}

/// How far from a requested point on the table (no `onto` body) a place may move to find room,
/// metres. A model's point is good to a few centimetres, and a spot asked for "next to" a group
/// may lie in a gap between its bodies that the object fits but the open fingers, or the
/// camera's margins around bodies it saw from one side, do not: about a hand's width away there
/// is room. The nearest room wins, and the place's result says how far the object moved.
const POINT_TOLERANCE_M: f64 = 0.12;

/// Gap left on each side between an object and the finger pads as they open around it, metres.
const FINGER_CLEARANCE_M: f64 = 0.01;

/// How far from the centroid estimate a part of a compound body may lie to be grasped, metres.
const PART_REACH_M: f64 = 0.03;

/// Spacing of alternative release points, metres.
const CANDIDATE_STEP_M: f64 = 0.02;

/// Heights above the gentlest release from which an object may be dropped into a container,
/// metres.
const CONTAINER_DROPS_M: [f64; 3] = [0.0, 0.03, 0.06];

/// Turns about the tool axis tried when a pose is blocked, quarter turns first, then the
/// diagonals: the camera's roll about its optical axis at a vantage point, and the tool's yaw at
/// each release point relative to the yaw the object is carried at (the fingers and the held
/// object turn to fit between walls and what a container holds already).
const TURNS_RAD: [f64; 8] = [
    0.0,
    FRAC_PI_2,
    -FRAC_PI_2,
    PI,
    FRAC_PI_4,
    -FRAC_PI_4,
    3.0 * FRAC_PI_4,
    -3.0 * FRAC_PI_4,
];

/// Release points to try for `target`, and the heights of the drop to try at them (in that
/// order: every point at the lowest drop first). Inside a container: a grid over its floor where
/// the held object clears the walls, the spots nearest the walls first, so that what is put in
/// later still finds room in the middle, let go just above the floor or, where the fingers do
/// not fit between the walls and the contents, dropped from a few centimetres. On a solid body:
/// its centre only. On the table: the point, then rings around it within [`POINT_TOLERANCE_M`].
fn place_candidates(
    scene: &PlanningScene,
    held: &NamedObstacle,
    target: &PlaceTarget,
) -> (Vec<Point3>, &'static [f64]) {
    let xy = target.point.coords.xy();
    let at = |x: f64, y: f64| Point3::new(x, y, target.point.z);
    // The held object's shapes are in the tool frame, centred under the TCP.
    let held_radius = held
        .shapes
        .iter()
        .map(|s| s.pose.translation.vector.xy().norm() + horizontal_radius(&s.shape))
        .fold(0.0, f64::max);
    let body = target
        .onto
        .as_ref()
        .and_then(|n| scene.obstacles.iter().find(|o| &o.name == n));
    let Some(body) = body else {
        // Rings every step out to the tolerance, the last one at the tolerance itself.
        let radii = (1..)
            .map(|k| f64::from(k) * CANDIDATE_STEP_M)
            .take_while(|r| *r < POINT_TOLERANCE_M - 1e-9)
            .chain([POINT_TOLERANCE_M]);
        let rings = radii.flat_map(|r| {
            (0..8).map(move |k| {
                let a = f64::from(k) * FRAC_PI_4;
                at(xy.x + r * a.cos(), xy.y + r * a.sin())
            })
        });
        return (std::iter::once(target.point).chain(rings).collect(), &[0.0]);
    };
    let centre = |s: &PlacedShape| s.pose.translation.vector.xy();
    let (floor, walls) = floor_and_walls(body, &xy);
    if walls.is_empty() {
        return (vec![target.point], &[0.0]);
    }
    let reach = walls
        .iter()
        .map(|s| (centre(s) - xy).norm() + horizontal_radius(&s.shape))
        .fold(0.0, f64::max);
    let steps = (reach / CANDIDATE_STEP_M).ceil() as i32;
    let mut out: Vec<Point3> = (-steps..=steps)
        .flat_map(|i| (-steps..=steps).map(move |j| (i, j)))
        .map(|(i, j)| {
            nalgebra::Vector2::new(
                xy.x + f64::from(i) * CANDIDATE_STEP_M,
                xy.y + f64::from(j) * CANDIDATE_STEP_M,
            )
        })
        .filter(|p| {
            floor.iter().any(|s| footprint_overlaps(s, p, 1e-9))
                && !walls
                    .iter()
                    .any(|s| footprint_overlaps(s, p, held_radius + 0.005))
        })
        .map(|p| at(p.x, p.y))
        .collect();
    if out.is_empty() {
        // Nothing fits: try the point itself so that the caller hears why.
        return (vec![target.point], &[0.0]);
    }
    out.sort_by(|a, b| {
        let d = |p: &Point3| (p.coords.xy() - xy).norm();
        d(b).total_cmp(&d(a))
    });
    (out, &CONTAINER_DROPS_M)
}

/// A body's shapes split at `xy`: those whose footprint holds the point (a container's floor,
/// or the body itself) and the others (its walls: an open container has some).
fn floor_and_walls<'a>(
    body: &'a NamedObstacle,
    xy: &nalgebra::Vector2<f64>,
) -> (Vec<&'a PlacedShape>, Vec<&'a PlacedShape>) {
    body.shapes
        .iter()
        .partition(|s| footprint_overlaps(s, xy, 1e-9))
}

/// A release pose and what follows from it.
struct Release {
    /// The TCP pose at release.
    tcp: Isometry3,
    /// Height of the TCP above the held object's bottom, metres.
    tcp_above_bottom_m: f64,
    /// How far the object falls onto its support once let go, metres.
    fall_m: f64,
}

/// Why no release pose exists at a place candidate.
enum NoRelease {
    /// Nothing lies under the footprint.
    NothingUnder,
    /// The highest surface under the footprint does not lie under the object's centre.
    WouldTopple {
        /// The body of that surface.
        on: String,
    },
    /// On a point, a body stands under the footprint above the point's surface.
    Taken {
        /// That body.
        by: String,
        /// How far its top rises above the point, metres.
        rise_m: f64,
    },
}

/// How far above a place point (no body named) the surface it rests on may lie, metres: a
/// point from the depth image lies on the surface seen there, to within its noise.
const POINT_SURFACE_M: f64 = 0.02;

/// Tops within this height of each other are one surface for a released object, metres.
const SAME_SURFACE_M: f64 = 0.005;

/// Radius around a grasp or release point within which walls and neighbours set the height of
/// the approach, lift and retreat poses, metres (a container's walls stand within it).
const SURROUND_M: f64 = 0.2;

/// Highest top of the bodies (but `except`) whose footprint overlaps the disc at `xy`; the
/// lowest finite value when there are none.
fn surround_top(
    scene: &PlanningScene,
    xy: &nalgebra::Vector2<f64>,
    radius: f64,
    except: Option<&str>,
) -> f64 {
    scene
        .obstacles
        .iter()
        .filter(|o| Some(o.name.as_str()) != except)
        .flat_map(|o| o.shapes.iter())
        .filter(|s| footprint_overlaps(s, xy, radius))
        .map(PlacedShape::top_z)
        .fold(f64::MIN, f64::max)
}

/// Step between the grasp positions tried along a long part's axis, metres.
const GRASP_SLIDE_M: f64 = 0.015;

/// Where else to close on a long part when its centre is blocked (a fruit against the middle
/// of a tool's handle): points along the longer horizontal axis of a box at least twice as long
/// as it is wide, [`GRASP_SLIDE_M`] apart, nearest `xy` first, within the middle half of its
/// length (a grasp farther out would let it tip in the fingers).
fn grasp_slides(part: &PlacedShape, xy: &nalgebra::Vector2<f64>) -> Vec<nalgebra::Vector2<f64>> {
    let Shape::Box { half_extents } = part.shape else {
        return Vec::new();
    };
    let (long, narrow, along) = if half_extents.x >= half_extents.y {
        (half_extents.x, half_extents.y, Vector3::x())
    } else {
        (half_extents.y, half_extents.x, Vector3::y())
    };
    if long < 2.0 * narrow {
        return Vec::new();
    }
    let axis = (part.pose.rotation * along).xy().normalize();
    let centre = part.pose.translation.vector.xy();
    // Steps are counted from `xy`, kept where they lie within the middle half.
    let steps = (long / GRASP_SLIDE_M).floor() as i32;
    (1..=steps)
        .flat_map(|k| [k, -k])
        .map(|k| xy + axis * (f64::from(k) * GRASP_SLIDE_M))
        .filter(|p| (p - centre).dot(&axis).abs() <= 0.5 * long)
        .collect()
}

/// Yaws to try for a top-down grasp of a part: across the narrow side of a box first, then
/// across its long side when that fits in the gripper; eight directions for round parts.
fn grasp_yaws(part: &PlacedShape, max_opening_m: f64) -> Vec<f64> {
    match (part.shape, part.pose) {
        (Shape::Box { half_extents }, pose) => {
            let yaw = yaw_of(&pose.rotation);
            // Fingers close along the box's narrower horizontal axis.
            let narrow = if half_extents.x <= half_extents.y {
                yaw
            } else {
                yaw + FRAC_PI_2
            };
            let y = narrow + FRAC_PI_2;
            let mut yaws = vec![y, y + PI];
            if 2.0 * half_extents.x.max(half_extents.y) <= max_opening_m {
                yaws.extend([y + FRAC_PI_2, y - FRAC_PI_2]);
            }
            yaws
        }
        _ => (0..8).map(|k| k as f64 * FRAC_PI_4).collect(),
    }
}

/// Yaw (rotation about the base z axis) of the frame's x axis.
fn yaw_of(rotation: &UnitQuaternion) -> f64 {
    let x = rotation * Vector3::x();
    x.y.atan2(x.x)
}

/// Radius of the shape's footprint disc when upright.
fn horizontal_radius(shape: &Shape) -> f64 {
    match *shape {
        Shape::Box { half_extents } => half_extents.x.hypot(half_extents.y),
        Shape::Cylinder { radius, .. }
        | Shape::Sphere { radius }
        | Shape::Capsule { radius, .. } => radius,
    }
}

/// Whether the upright shape's footprint overlaps the disc at `xy` with `radius`.
fn footprint_overlaps(shape: &PlacedShape, xy: &nalgebra::Vector2<f64>, radius: f64) -> bool {
    let local =
        shape
            .pose
            .inverse_transform_point(&Point3::new(xy.x, xy.y, shape.pose.translation.z));
    match shape.shape {
        Shape::Box { half_extents } => {
            let dx = (local.x.abs() - half_extents.x).max(0.0);
            let dy = (local.y.abs() - half_extents.y).max(0.0);
            dx.hypot(dy) < radius
        }
        other => local.x.hypot(local.y) < radius + horizontal_radius(&other),
    }
}

/// Of two failures, the more informative one for the caller (a named blocking body beats a
/// planner budget, which beats a missing IK).
fn prefer(old: Option<MotionError>, new: MotionError) -> MotionError {
    let rank = |e: &MotionError| match e {
        MotionError::GoalInCollision { .. } => 3,
        MotionError::NoPath { .. } => 2,
        _ => 1,
    };
    match old {
        Some(o) if rank(&o) >= rank(&new) => o,
        _ => new,
    }
}

fn goal_in_collision(what: &str, collision: Collision) -> MotionError {
    let body = match &collision {
        Collision::Body { body, .. } => body.clone(),
        Collision::HeldObject { with, .. } => with.clone(),
        Collision::SelfCollision { .. } | Collision::JointLimit { .. } => "the arm itself".into(),
        Collision::OutsideWorkspace { .. } => "the workspace boundary".into(),
    };
    MotionError::GoalInCollision {
        what: what.to_string(),
        body,
        collision,
    }
}

fn check_joints(q: &JointVector) -> Result<(), MotionError> {
    if q.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(MotionError::InvalidInput {
            what: format!("the joint state {q:?} is not finite"),
        })
    }
}

fn current_joints(robot: &dyn Robot) -> Result<JointVector, MotionError> {
    let q = robot.joint_positions();
    let q: JointVector = q
        .as_slice()
        .try_into()
        .map_err(|_| MotionError::InvalidInput {
            what: format!(
                "the robot reports {} joints; this planner drives {DOF}",
                q.len()
            ),
        })?;
    check_joints(&q)?;
    Ok(q)
}

fn execute(robot: &mut dyn Robot, trajectory: &Trajectory) -> Result<(), MotionError> {
    if trajectory.points.len() < 2 {
        return Ok(());
    }
    robot.execute(trajectory).map_err(MotionError::Robot)
}

/// The same path backwards in time (for a trajectory that starts and ends at rest).
fn reversed(trajectory: &Trajectory) -> Trajectory {
    let total = trajectory.duration_s();
    Trajectory {
        points: trajectory
            .points
            .iter()
            .rev()
            .map(|p| graspgraph_types::TrajectoryPoint {
                time_from_start_s: total - p.time_from_start_s,
                positions: p.positions.clone(),
                velocities: p.velocities.iter().map(|v| -v).collect(),
            })
            .collect(),
    }
}
