//! Integration tests of the execution layer against a kinematic double of the robot.
//!
//! `FakeRobot` is a scripted stand-in for the simulator: it executes trajectories by jumping to
//! their last sample (after checking them), grasps whatever body contains the TCP, and drops a
//! released body onto what lies under it. Every trajectory it receives is checked by an
//! independent collision and limit checker that samples points along the arm's capsules densely
//! and measures analytic point-to-shape distances (no GJK, no planner code).

use graspgraph_execution::{
    Collision, CollisionOptions, CollisionWorld, DOF, Executor, JointVector, MotionError,
    MotionPlanner, ObstacleMode, PlaceTarget, RobotModel, time_parameterize,
};
use graspgraph_types::{
    CameraMount, ExpectedGrasp, GraspFailure, GraspReport, Intrinsics, Isometry3, NamedObstacle,
    PlacedShape, PlanningScene, Point3, ReleaseReport, Robot, RobotError, Shape, Support,
    Trajectory, VantagePoint, Vector3,
};

/// Start pose: gripper down above the table in front of the robot (+x side).
const READY: JointVector = [std::f64::consts::PI, -1.9, 1.9, -1.57, -1.57, 0.0];

fn table() -> NamedObstacle {
    NamedObstacle {
        name: "table".into(),
        shapes: vec![PlacedShape::new(
            Shape::Box {
                half_extents: Vector3::new(1.2, 1.2, 0.02),
            },
            Isometry3::translation(0.0, 0.0, -0.02),
        )],
        manipulable: false,
        margin_m: 0.0,
    }
}

fn cube(name: &str, x: f64, y: f64, half: f64) -> NamedObstacle {
    NamedObstacle {
        name: name.into(),
        shapes: vec![PlacedShape::new(
            Shape::Box {
                half_extents: Vector3::new(half, half, half),
            },
            Isometry3::translation(x, y, half),
        )],
        manipulable: true,
        margin_m: 0.0,
    }
}

fn tall(name: &str, x: f64, y: f64, half: Vector3) -> NamedObstacle {
    NamedObstacle {
        name: name.into(),
        shapes: vec![PlacedShape::new(
            Shape::Box { half_extents: half },
            Isometry3::translation(x, y, half.z),
        )],
        manipulable: false,
        margin_m: 0.0,
    }
}

/// Distance from a point to a placed shape's surface (0 inside), by closed-form geometry.
fn point_shape_distance(p: &Point3, s: &PlacedShape) -> f64 {
    let l = s.pose.inverse_transform_point(p);
    match s.shape {
        Shape::Box { half_extents: h } => {
            let d = Vector3::new(
                (l.x.abs() - h.x).max(0.0),
                (l.y.abs() - h.y).max(0.0),
                (l.z.abs() - h.z).max(0.0),
            );
            d.norm()
        }
        Shape::Cylinder {
            radius,
            half_height,
        } => {
            let radial = (l.x.hypot(l.y) - radius).max(0.0);
            let axial = (l.z.abs() - half_height).max(0.0);
            radial.hypot(axial)
        }
        Shape::Sphere { radius } => (l.coords.norm() - radius).max(0.0),
        Shape::Capsule {
            radius,
            half_height,
        } => {
            let z = l.z.clamp(-half_height, half_height);
            ((l - Point3::new(0.0, 0.0, z)).norm() - radius).max(0.0)
        }
    }
}

/// How deep a point lies inside a placed shape (negative outside), by closed-form geometry.
fn inside_depth(p: &Point3, s: &PlacedShape) -> f64 {
    let l = s.pose.inverse_transform_point(p);
    match s.shape {
        Shape::Box { half_extents: h } => {
            (h.x - l.x.abs()).min(h.y - l.y.abs()).min(h.z - l.z.abs())
        }
        Shape::Cylinder {
            radius,
            half_height,
        } => (radius - l.x.hypot(l.y)).min(half_height - l.z.abs()),
        Shape::Sphere { radius } => radius - l.coords.norm(),
        Shape::Capsule {
            radius,
            half_height,
        } => radius - (l - Point3::new(0.0, 0.0, l.z.clamp(-half_height, half_height))).norm(),
    }
}

/// Points spread over a held shape (a 4×4×4 grid over its bounding box, kept when inside).
fn shape_samples(s: &PlacedShape) -> Vec<Point3> {
    let h = match s.shape {
        Shape::Box { half_extents } => half_extents,
        Shape::Cylinder {
            radius,
            half_height,
        }
        | Shape::Capsule {
            radius,
            half_height,
        } => Vector3::new(
            radius,
            radius,
            half_height
                + if matches!(s.shape, Shape::Capsule { .. }) {
                    radius
                } else {
                    0.0
                },
        ),
        Shape::Sphere { radius } => Vector3::repeat(radius),
    };
    let mut out = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..4 {
                let f = |n: i32, e: f64| e * (n as f64 * 2.0 / 3.0 - 1.0);
                let local = Point3::new(f(i, h.x), f(j, h.y), f(k, h.z));
                let world = s.pose * local;
                if inside_depth(&world, s) >= -1e-12 {
                    out.push(world);
                }
            }
        }
    }
    out
}

/// The independent check of one configuration: every link capsule (but the base) keeps its
/// radius from every obstacle shape except `except`, sampled every 5 mm along its segment.
fn independent_collision(
    model: &RobotModel,
    scene: &PlanningScene,
    q: &JointVector,
    except: Option<&str>,
) -> Option<String> {
    for c in model.link_capsules(q) {
        if c.link == 0 {
            continue;
        }
        let n = ((c.b - c.a).norm() / 0.005).ceil().max(1.0) as usize;
        for k in 0..=n {
            let p = c.a + (c.b - c.a) * (k as f64 / n as f64);
            for body in scene
                .obstacles
                .iter()
                .filter(|b| Some(b.name.as_str()) != except)
            {
                for s in &body.shapes {
                    if point_shape_distance(&p, s) < c.radius - 1e-9 {
                        return Some(format!("{} hits {}", model.links[c.link].name, body.name));
                    }
                }
            }
        }
    }
    None
}

/// Checks a trajectory sample by sample and between samples (5 sub-steps, 4 ms apart): limits, finite
/// differences of velocity and acceleration, and independent collision checks.
fn check_trajectory(
    model: &RobotModel,
    scene: &PlanningScene,
    t: &Trajectory,
    except: Option<&str>,
) {
    for p in &t.points {
        assert_eq!(p.positions.len(), DOF);
        for j in 0..DOF {
            let joint = &model.joints[j];
            assert!(p.positions[j] >= joint.lower_rad && p.positions[j] <= joint.upper_rad);
            assert!(
                p.velocities[j].abs() <= model.velocity_limit(j) + 1e-9,
                "velocity of joint {j}"
            );
        }
    }
    for w in t.points.windows(2) {
        let dt = w[1].time_from_start_s - w[0].time_from_start_s;
        assert!(dt > 0.0, "time must increase");
        for j in 0..DOF {
            let v = (w[1].positions[j] - w[0].positions[j]) / dt;
            assert!(
                v.abs() <= model.velocity_limit(j) + 1e-6,
                "mean velocity of joint {j}: {v}"
            );
            let a = (w[1].velocities[j] - w[0].velocities[j]) / dt;
            assert!(
                a.abs() <= model.acceleration_limit(j) + 1e-6,
                "acceleration of joint {j}: {a}"
            );
        }
        for k in 0..5 {
            let s = k as f64 / 5.0;
            let q: JointVector = std::array::from_fn(|j| {
                w[0].positions[j] + (w[1].positions[j] - w[0].positions[j]) * s
            });
            if let Some(hit) = independent_collision(model, scene, &q, except) {
                panic!("trajectory collides at {q:?}: {hit}");
            }
            if let Some(held) = &scene.attached {
                let tcp = model.base_from_tool(&q);
                for shape in &held.shapes {
                    let placed = PlacedShape::new(shape.shape, tcp * shape.pose);
                    for p in shape_samples(&placed) {
                        for body in &scene.obstacles {
                            for s in &body.shapes {
                                assert!(
                                    inside_depth(&p, s) < 1e-3,
                                    "held '{}' enters '{}' at {q:?}",
                                    held.name,
                                    body.name
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}

/// A kinematic double of the robot.
struct FakeRobot {
    model: RobotModel,
    /// Gap between the finger pads now, metres.
    opening_m: f64,
    q: JointVector,
    scene: PlanningScene,
    /// Body being manipulated (excluded from the independent check while near the fingers).
    manipulated: Option<String>,
    executed: usize,
    scripted_failure: Option<GraspFailure>,
    /// Reports a released body where the tool let it go, not where it came to rest, as a real
    /// arm over ROS 2 does.
    blind_release: bool,
}

impl FakeRobot {
    fn new(obstacles: Vec<NamedObstacle>) -> Self {
        let model = RobotModel::ur10e();
        Self {
            opening_m: model.gripper.max_opening_m,
            model,
            q: READY,
            scene: PlanningScene {
                obstacles,
                attached: None,
            },
            manipulated: None,
            executed: 0,
            scripted_failure: None,
            blind_release: false,
        }
    }

    fn tcp(&self) -> Isometry3 {
        self.model.base_from_tool(&self.q)
    }
}

impl Robot for FakeRobot {
    fn joint_positions(&self) -> Vec<f64> {
        self.q.to_vec()
    }

    fn execute(&mut self, trajectory: &Trajectory) -> Result<(), RobotError> {
        let first = trajectory
            .points
            .first()
            .ok_or_else(|| RobotError::Malformed("empty".into()))?;
        let distance = (0..DOF)
            .map(|j| (first.positions[j] - self.q[j]).abs())
            .fold(0.0, f64::max);
        if distance > 1e-6 {
            return Err(RobotError::StartMismatch {
                distance_rad: distance,
            });
        }
        check_trajectory(
            &self.model.with_finger_opening(self.opening_m),
            &self.scene,
            trajectory,
            self.manipulated.as_deref(),
        );
        let last = trajectory.points.last().expect("checked non-empty above");
        self.q = std::array::from_fn(|j| last.positions[j]);
        self.executed += 1;
        Ok(())
    }

    fn close_gripper(&mut self, _expected: &ExpectedGrasp) -> Result<GraspReport, RobotError> {
        if let Some(a) = &self.scene.attached {
            return Err(RobotError::AlreadyHolding(a.name.clone()));
        }
        if let Some(f) = self.scripted_failure.take() {
            return Err(RobotError::Grasp(f));
        }
        let tcp = self.tcp();
        let p = Point3::from(tcp.translation.vector);
        let index = self
            .scene
            .obstacles
            .iter()
            .position(|b| {
                b.manipulable && b.shapes.iter().any(|s| point_shape_distance(&p, s) < 1e-6)
            })
            .ok_or(RobotError::Grasp(GraspFailure::NothingThere))?;
        let body = self.scene.obstacles.remove(index);
        let width_m = body.shapes[0].shape.grasp_width_m();
        let tool_from_base = tcp.inverse();
        let tool_from_object = tool_from_base * body.shapes[0].pose;
        self.scene.attached = Some(NamedObstacle {
            shapes: body
                .shapes
                .iter()
                .map(|s| PlacedShape::new(s.shape, tool_from_base * s.pose))
                .collect(),
            ..body
        });
        let name = self
            .scene
            .attached
            .as_ref()
            .map(|a| a.name.clone())
            .unwrap_or_default();
        self.opening_m = width_m;
        Ok(GraspReport {
            object: name,
            tool_from_object,
            width_m,
        })
    }

    fn open_gripper(&mut self, width_m: f64) -> Result<Option<ReleaseReport>, RobotError> {
        self.opening_m = width_m.min(self.model.gripper.max_opening_m);
        let Some(held) = self.scene.attached.take() else {
            return Ok(None);
        };
        let tcp = self.tcp();
        let mut shapes: Vec<PlacedShape> = held
            .shapes
            .iter()
            .map(|s| PlacedShape::new(s.shape, tcp * s.pose))
            .collect();
        let centre = shapes[0].pose.translation.vector;
        let let_go = centre;
        let bottom = shapes[0].pose.translation.z - shapes[0].shape.half_height();
        // Drop onto the highest body under the centroid.
        let (support, top) = self
            .scene
            .obstacles
            .iter()
            .flat_map(|b| b.shapes.iter().map(move |s| (b, s)))
            .filter(|(_, s)| {
                point_shape_distance(&Point3::new(centre.x, centre.y, s.pose.translation.z), s)
                    < 1e-9
            })
            .map(|(b, s)| (b.name.clone(), s.top_z()))
            .filter(|(_, z)| *z <= bottom + 1e-9)
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .ok_or_else(|| RobotError::Fault("nothing under the released body".into()))?;
        for s in &mut shapes {
            s.pose.translation.z -= bottom - top;
        }
        let position = if self.blind_release {
            let_go
        } else {
            shapes[0].pose.translation.vector
        };
        let name = held.name.clone();
        self.scene.obstacles.push(NamedObstacle { shapes, ..held });
        Ok(Some(ReleaseReport {
            object: name,
            support: if support == "table" {
                Support::Table
            } else {
                Support::Body(support)
            },
            inside: None,
            toppled: false,
            position: position.into(),
        }))
    }

    fn held_object(&self) -> Option<String> {
        self.scene.attached.as_ref().map(|a| a.name.clone())
    }

    fn planning_scene(&self) -> Option<PlanningScene> {
        Some(self.scene.clone())
    }

    fn observes_release(&self) -> bool {
        !self.blind_release
    }
}

/// Picks on the fake robot's own (true) scene.
fn pick(
    exec: &Executor,
    robot: &mut FakeRobot,
    object: &str,
    centroid: Point3,
) -> Result<GraspReport, MotionError> {
    let mut scene = robot.scene.clone();
    exec.pick(robot, &mut scene, object, centroid)
}

/// Places on the fake robot's own (true) scene.
fn place(
    exec: &Executor,
    robot: &mut FakeRobot,
    target: &PlaceTarget,
) -> Result<ReleaseReport, MotionError> {
    let mut scene = robot.scene.clone();
    exec.place(robot, &mut scene, target)
}

/// Moves to a vantage point in the fake robot's own (true) scene.
fn move_to_vantage(
    exec: &Executor,
    robot: &mut FakeRobot,
    mount: &CameraMount,
    view: &VantagePoint,
) -> Result<(), MotionError> {
    let scene = robot.scene.clone();
    exec.move_to_vantage(robot, &scene, mount, view)
}

fn clutter() -> Vec<NamedObstacle> {
    vec![
        table(),
        cube("red_cube", 0.7, 0.0, 0.03),
        cube("blue_cube", 0.7, 0.2, 0.03),
        cube("green_cube", 0.55, -0.2, 0.025),
        tall("box_wall", 0.85, -0.25, Vector3::new(0.05, 0.15, 0.12)),
    ]
}

#[test]
fn pick_and_place_moves_the_object_and_every_motion_is_checked() {
    let exec = Executor::new(RobotModel::ur10e());
    let mut robot = FakeRobot::new(clutter());
    robot.manipulated = Some("red_cube".into());
    let grasp =
        pick(&exec, &mut robot, "red_cube", Point3::new(0.7, 0.0, 0.03)).expect("pick succeeds");
    assert_eq!(grasp.object, "red_cube");
    assert_eq!(robot.held_object().as_deref(), Some("red_cube"));
    // The lift raised the held cube to lift height above its grasp.
    assert!(robot.tcp().translation.z > 0.03 + 0.14);
    let report = place(
        &exec,
        &mut robot,
        &PlaceTarget {
            point: Point3::new(0.5, 0.25, 0.0),
            onto: None,
        },
    )
    .expect("place succeeds");
    assert_eq!(report.support, Support::Table);
    assert!((report.position[0] - 0.5).abs() < 1e-6 && (report.position[1] - 0.25).abs() < 1e-6);
    // Dropped by at most the margin plus the release gap.
    assert!((report.position[2] - 0.03).abs() < 1e-9);
    assert!(robot.held_object().is_none());
    // approach, descend, lift, approach, descend, retreat
    assert_eq!(robot.executed, 6);
}

#[test]
fn the_scene_carries_the_picked_body_with_the_hand_and_keeps_it_where_it_came_to_rest() {
    let exec = Executor::new(RobotModel::ur10e());
    let mut robot = FakeRobot::new(clutter());
    robot.manipulated = Some("red_cube".into());
    // The caller's scene (what a camera saw): the cube a little bigger than it is.
    let mut scene = robot.scene.clone();
    scene.obstacles[1].margin_m = 0.01;
    exec.pick(
        &mut robot,
        &mut scene,
        "red_cube",
        Point3::new(0.7, 0.0, 0.03),
    )
    .expect("pick succeeds");
    assert!(scene.obstacles.iter().all(|o| o.name != "red_cube"));
    let held = scene.attached.clone().expect("the cube is in the hand");
    assert_eq!((held.name.as_str(), held.margin_m), ("red_cube", 0.01));
    // Held where the robot holds it: the same pose in the tool frame.
    let truth = robot.scene.attached.clone().expect("held");
    let offset = held.shapes[0].pose.translation.vector - truth.shapes[0].pose.translation.vector;
    assert!(offset.norm() < 1e-9, "{offset:?}");
    let report = exec
        .place(
            &mut robot,
            &mut scene,
            &PlaceTarget {
                point: Point3::new(0.5, 0.25, 0.0),
                onto: None,
            },
        )
        .expect("place succeeds");
    assert!(scene.attached.is_none());
    let placed = scene
        .obstacles
        .iter()
        .find(|o| o.name == "red_cube")
        .expect("back among the obstacles");
    let at = placed.shapes[0].pose.translation.vector;
    assert!(
        (at - Vector3::from(report.position)).norm() < 1e-9,
        "{at:?}"
    );
    assert_eq!(placed.margin_m, 0.01);
}

/// Picks the green cube and places it onto the blue one on a fake robot that does or does not
/// see where a released body rests; returns the robot, the planning scene the primitives kept
/// and the place's report.
fn stack_green_on_blue(blind_release: bool) -> (FakeRobot, PlanningScene, ReleaseReport) {
    let exec = Executor::new(RobotModel::ur10e());
    let mut robot = FakeRobot::new(clutter());
    robot.blind_release = blind_release;
    robot.manipulated = Some("green_cube".into());
    let mut scene = robot.scene.clone();
    exec.pick(
        &mut robot,
        &mut scene,
        "green_cube",
        Point3::new(0.55, -0.2, 0.025),
    )
    .expect("pick succeeds");
    let target = PlaceTarget {
        point: Point3::new(0.7, 0.2, 0.0),
        onto: Some("blue_cube".into()),
    };
    let report = exec
        .place(&mut robot, &mut scene, &target)
        .expect("place succeeds");
    (robot, scene, report)
}

#[test]
fn place_onto_another_object_stacks_it() {
    let (_, _, report) = stack_green_on_blue(false);
    assert_eq!(report.support, Support::Body("blue_cube".into()));
    assert!((report.position[2] - (0.06 + 0.025)).abs() < 1e-9);
}

/// Pegs 1 cm thick and `height` tall, 5 cm apart over a 0.4 m square centred at (`x`, `y`), as
/// one body named `name`: the held 6 cm cube covers one from every point within the tolerance
/// of a point near the middle.
fn pegs(name: &str, x: f64, y: f64, height: f64) -> NamedObstacle {
    let shapes = (-4..=4)
        .flat_map(|i| (-4..=4).map(move |j| (i, j)))
        .map(|(i, j)| {
            PlacedShape::new(
                Shape::Box {
                    half_extents: Vector3::new(0.005, 0.005, height / 2.0),
                },
                Isometry3::translation(
                    x + 0.05 * f64::from(i),
                    y + 0.05 * f64::from(j),
                    height / 2.0,
                ),
            )
        })
        .collect();
    NamedObstacle {
        name: name.into(),
        shapes,
        manipulable: false,
        margin_m: 0.0,
    }
}

#[test]
fn a_robot_that_cannot_see_a_release_has_the_body_rest_on_its_support() {
    let (robot, scene, report) = stack_green_on_blue(true);
    let z = |scene: &PlanningScene| {
        scene
            .obstacles
            .iter()
            .find(|o| o.name == "green_cube")
            .map(|o| o.shapes[0].pose.translation.z)
            .expect("the cube")
    };
    // On the blue cube's top (0.06 m), as it lies in the robot's world, though the robot said
    // where the tool let it go.
    assert!((z(&scene) - z(&robot.scene)).abs() < 1e-9, "{}", z(&scene));
    assert!(
        (report.position[2] - (0.06 + 0.025)).abs() < 1e-9,
        "{:?}",
        report.position
    );
}

#[test]
fn a_place_at_a_point_onto_a_neighbour_is_refused_and_nothing_moves() {
    let exec = Executor::new(RobotModel::ur10e());
    let mut bodies = clutter();
    bodies.push(pegs("pegs", 0.2, 0.6, 0.04));
    let mut robot = FakeRobot::new(bodies);
    robot.manipulated = Some("red_cube".into());
    pick(&exec, &mut robot, "red_cube", Point3::new(0.7, 0.0, 0.03)).expect("pick succeeds");
    let moves = robot.executed;
    let at = |x: f64, y: f64| PlaceTarget {
        point: Point3::new(x, y, 0.0),
        onto: None,
    };
    // A point on the table among the pegs is not a place on their tops, between them or over
    // one.
    for (x, y) in [(0.225, 0.625), (0.2, 0.6)] {
        let err = place(&exec, &mut robot, &at(x, y)).expect_err("pegs stand there");
        assert!(
            matches!(&err, MotionError::SpotTaken { object, by, rise_m, .. }
                if object == "red_cube" && by == "pegs" && (rise_m - 0.04).abs() < 1e-9),
            "{err}"
        );
        assert!(err.to_string().contains("Nothing moved"), "{err}");
    }
    assert_eq!(robot.executed, moves, "no motion");
    assert_eq!(robot.held_object().as_deref(), Some("red_cube"));
}

#[test]
fn a_place_at_a_blocked_point_on_the_table_finds_room_beside_it() {
    let exec = Executor::new(RobotModel::ur10e());
    // One peg, 8 cm tall, stands at the point: the cube goes down on the table next to it.
    let mut bodies = clutter();
    bodies.push(tall("peg", 0.5, 0.3, Vector3::new(0.005, 0.005, 0.04)));
    let mut robot = FakeRobot::new(bodies);
    robot.manipulated = Some("red_cube".into());
    pick(&exec, &mut robot, "red_cube", Point3::new(0.7, 0.0, 0.03)).expect("pick succeeds");
    let target = PlaceTarget {
        point: Point3::new(0.5, 0.3, 0.0),
        onto: None,
    };
    let report = place(&exec, &mut robot, &target).expect("there is room beside the peg");
    assert_eq!(report.support, Support::Table);
    let [dx, dy] = [report.position[0] - 0.5, report.position[1] - 0.3];
    // Clear of the peg (the cube's half side and the peg's), within the point's tolerance.
    assert!(dx.abs().max(dy.abs()) > 0.035, "{:?}", report.position);
    assert!(dx.hypot(dy) <= 0.12 + 1e-9, "{:?}", report.position);
    assert!(
        (report.position[2] - 0.03).abs() < 0.02,
        "{:?}",
        report.position
    );
}

/// An open bin: a floor and four walls 0.25 m high, as one body.
fn bin(name: &str, x: f64, y: f64) -> NamedObstacle {
    let wall = |dx: f64, dy: f64, hx: f64, hy: f64| {
        PlacedShape::new(
            Shape::Box {
                half_extents: Vector3::new(hx, hy, 0.125),
            },
            Isometry3::translation(x + dx, y + dy, 0.125),
        )
    };
    NamedObstacle {
        name: name.into(),
        shapes: vec![
            PlacedShape::new(
                Shape::Box {
                    half_extents: Vector3::new(0.15, 0.15, 0.005),
                },
                Isometry3::translation(x, y, 0.005),
            ),
            wall(0.145, 0.0, 0.005, 0.15),
            wall(-0.145, 0.0, 0.005, 0.15),
            wall(0.0, 0.145, 0.15, 0.005),
            wall(0.0, -0.145, 0.15, 0.005),
        ],
        manipulable: false,
        margin_m: 0.0,
    }
}

#[test]
fn pick_out_of_one_bin_and_place_into_another() {
    let exec = Executor::new(RobotModel::ur10e());
    let mut obstacles = vec![table(), bin("bin_a", 0.6, -0.3), bin("bin_b", 0.6, 0.3)];
    let mut c = cube("red_cube", 0.6, -0.3, 0.025);
    c.shapes[0].pose.translation.z += 0.01;
    obstacles.push(c);
    let mut robot = FakeRobot::new(obstacles);
    robot.manipulated = Some("red_cube".into());
    pick(&exec, &mut robot, "red_cube", Point3::new(0.6, -0.3, 0.035)).expect("pick from the bin");
    // The lift brought the cube's bottom above the walls.
    let held_bottom = robot.tcp().translation.z - 0.025;
    assert!(held_bottom > 0.25, "{held_bottom}");
    let target = PlaceTarget {
        point: Point3::new(0.6, 0.3, 0.0),
        onto: Some("bin_b".into()),
    };
    let report = place(&exec, &mut robot, &target).expect("place into the bin");
    assert_eq!(report.support, Support::Body("bin_b".into()));
    // On the bin's floor (top at 0.01 m), inside its walls.
    assert!(
        (report.position[2] - (0.01 + 0.025)).abs() < 1e-9,
        "{:?}",
        report.position
    );
    // Inside the walls (inner faces 0.14 m from the centre), and towards a wall rather than in
    // the middle, leaving room for what comes next.
    let (dx, dy) = (report.position[0] - 0.6, report.position[1] - 0.3);
    assert!(
        dx.abs() + 0.025 < 0.14 && dy.abs() + 0.025 < 0.14,
        "{:?}",
        report.position
    );
    assert!(dx.hypot(dy) > 0.05, "{:?}", report.position);
}

/// Regression: a place into a box took only the box's floor as support, so where the fingers
/// did not fit down to the floor beside what the box held, the object was let go from higher up
/// with its centre beside the contents, and would rest tilted on their edge (a wrench half over
/// a screwdriver in a toolbox toppled).
#[test]
fn a_place_into_a_box_over_its_contents_rests_on_them_centred() {
    let exec = Executor::new(RobotModel::ur10e());
    let mut bar = tall("bar", 0.6, -0.3, Vector3::new(0.08, 0.02, 0.02));
    bar.manipulable = true;
    // A block on the bin's floor (top at 0.01 m) that every spot the bar fits at overlaps.
    let mut block = tall("block", 0.6, 0.3, Vector3::new(0.09, 0.03, 0.015));
    block.shapes[0].pose.translation.z += 0.01;
    let mut robot = FakeRobot::new(vec![table(), bin("bin", 0.6, 0.3), block, bar]);
    robot.manipulated = Some("bar".into());
    pick(&exec, &mut robot, "bar", Point3::new(0.6, -0.3, 0.02)).expect("pick succeeds");
    let target = PlaceTarget {
        point: Point3::new(0.6, 0.3, 0.0),
        onto: Some("bin".into()),
    };
    let report = place(&exec, &mut robot, &target).expect("place into the bin");
    assert_eq!(report.support, Support::Body("block".into()), "{report:?}");
    let (dx, dy) = (report.position[0] - 0.6, report.position[1] - 0.3);
    assert!(
        dx.abs() <= 0.09 && dy.abs() <= 0.03,
        "{:?}",
        report.position
    );
    assert!(
        (report.position[2] - (0.04 + 0.02)).abs() < 1e-9,
        "{:?}",
        report.position
    );
}

#[test]
fn a_lid_is_picked_by_its_knob_and_a_wide_box_is_refused() {
    let exec = Executor::new(RobotModel::ur10e());
    let lid = NamedObstacle {
        name: "lid".into(),
        shapes: vec![
            PlacedShape::new(
                Shape::Box {
                    half_extents: Vector3::new(0.17, 0.13, 0.005),
                },
                Isometry3::translation(0.7, -0.1, 0.005),
            ),
            PlacedShape::new(
                Shape::Cylinder {
                    radius: 0.015,
                    half_height: 0.015,
                },
                Isometry3::translation(0.7, -0.1, 0.025),
            ),
        ],
        manipulable: true,
        margin_m: 0.0,
    };
    let mut robot = FakeRobot::new(vec![table(), lid]);
    robot.manipulated = Some("lid".into());
    let grasp = pick(&exec, &mut robot, "lid", Point3::new(0.7, -0.1, 0.008))
        .expect("the knob fits the gripper");
    assert_eq!(grasp.object, "lid");
    // Held at the knob: the TCP was between the plate's top (0.01 m) and the knob's top (0.04 m).
    // The tool z axis points down: the plate's centre (z 0.005 m) lies that far below the TCP.
    let tcp_z = 0.005 + grasp.tool_from_object.translation.z;
    assert!(tcp_z > 0.01 && tcp_z < 0.04, "{tcp_z}");
    let mut robot = FakeRobot::new(vec![
        table(),
        tall("wide_box", 0.5, 0.35, Vector3::new(0.13, 0.13, 0.05)),
    ]);
    robot.scene.obstacles[1].manipulable = true;
    let r = pick(&exec, &mut robot, "wide_box", Point3::new(0.5, 0.35, 0.05));
    assert!(
        matches!(
            r,
            Err(MotionError::GraspFailed(GraspFailure::TooWide { .. }))
        ),
        "{r:?}"
    );
    assert_eq!(robot.executed, 0);
}

#[test]
fn a_long_part_blocked_at_its_middle_is_grasped_off_centre() {
    // A 0.26 m tool turned 30°, a ball against the middle of its side: closing at the centre
    // puts a finger (with the collision margin) into the ball, and so does closing less than
    // 5.1 cm from it.
    let exec = Executor::new(RobotModel::ur10e());
    let (centre, yaw) = (Point3::new(0.7, -0.1, 0.015), 30f64.to_radians());
    let across = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
    let bar = NamedObstacle {
        name: "bar".into(),
        shapes: vec![PlacedShape::new(
            Shape::Box {
                half_extents: Vector3::new(0.13, 0.015, 0.015),
            },
            Isometry3::from_parts(
                centre.coords.into(),
                graspgraph_types::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            ),
        )],
        manipulable: true,
        margin_m: 0.0,
    };
    let ball_at = centre + across * 0.046 + Vector3::z() * 0.015;
    let ball = NamedObstacle {
        name: "ball".into(),
        shapes: vec![PlacedShape::new(
            Shape::Sphere { radius: 0.03 },
            Isometry3::translation(ball_at.x, ball_at.y, ball_at.z),
        )],
        manipulable: true,
        margin_m: 0.0,
    };
    let mut robot = FakeRobot::new(vec![table(), bar, ball]);
    robot.manipulated = Some("bar".into());
    let grasp = pick(&exec, &mut robot, "bar", centre).expect("grasped off its centre");
    assert_eq!(grasp.object, "bar");
    // The bar's centre lies along its axis from the TCP, within the middle half of its length.
    let off = grasp.tool_from_object.translation.vector.xy().norm();
    assert!((0.051..=0.065 + 1e-9).contains(&off), "{off}");
}

#[test]
fn the_fingers_stay_above_the_rim_of_a_wider_body_beneath_the_part() {
    // A disc on a wider one, as perceived: the lower disc is the ring its top shows around the
    // upper disc (four boxes 1.5 cm wide, tops 2.85 cm above the table), the upper disc from
    // 2.5 cm up to 6 cm (its bottom seen lower than the ring's top). Closing as low as the upper
    // disc's own bottom allows puts the finger tips 9.5 mm above the ring, inside the 1 cm
    // collision margin.
    let exec = Executor::new(RobotModel::ur10e());
    let (x, y) = (0.7, -0.1);
    let upper = NamedObstacle {
        name: "upper".into(),
        shapes: vec![PlacedShape::new(
            Shape::Cylinder {
                radius: 0.05,
                half_height: 0.0175,
            },
            Isometry3::translation(x, y, 0.0425),
        )],
        manipulable: true,
        margin_m: 0.0,
    };
    let side = |dx: f64, dy: f64, half: [f64; 2]| {
        PlacedShape::new(
            Shape::Box {
                half_extents: Vector3::new(half[0], half[1], 0.01425),
            },
            Isometry3::translation(x + dx, y + dy, 0.01425),
        )
    };
    let ring = NamedObstacle {
        name: "lower".into(),
        shapes: vec![
            side(0.0575, 0.0, [0.0075, 0.065]),
            side(-0.0575, 0.0, [0.0075, 0.065]),
            side(0.0, 0.0575, [0.05, 0.0075]),
            side(0.0, -0.0575, [0.05, 0.0075]),
        ],
        manipulable: true,
        margin_m: 0.0,
    };
    let mut robot = FakeRobot::new(vec![table(), ring, upper]);
    robot.manipulated = Some("upper".into());
    let grasp = pick(&exec, &mut robot, "upper", Point3::new(x, y, 0.0425))
        .expect("grasped above the ring");
    // The tool z axis points down: the disc's centre lies that far below the TCP. The finger
    // tips (1.5 cm below it) stay more than the margin above the ring.
    let tcp_z = 0.0425 + grasp.tool_from_object.translation.z;
    assert!(tcp_z - 0.015 > 0.0285 + 0.01 && tcp_z < 0.06, "{tcp_z}");
}

#[test]
fn bad_input_is_refused_before_any_motion() {
    let exec = Executor::new(RobotModel::ur10e());
    let mut robot = FakeRobot::new(clutter());
    let nan = pick(
        &exec,
        &mut robot,
        "red_cube",
        Point3::new(f64::NAN, 0.0, 0.0),
    );
    assert!(
        matches!(nan, Err(MotionError::InvalidInput { .. })),
        "{nan:?}"
    );
    let unknown = pick(&exec, &mut robot, "unicorn", Point3::new(0.7, 0.0, 0.03));
    assert!(matches!(unknown, Err(MotionError::UnknownObject { ref name }) if name == "unicorn"));
    let far = pick(&exec, &mut robot, "red_cube", Point3::new(2.5, 0.0, 0.03));
    assert!(
        matches!(far, Err(MotionError::TargetOutsideWorkspace { .. })),
        "{far:?}"
    );
    let not_holding = place(
        &exec,
        &mut robot,
        &PlaceTarget {
            point: Point3::new(0.5, 0.0, 0.0),
            onto: None,
        },
    );
    assert!(matches!(not_holding, Err(MotionError::NotHolding)));
    // Within the reach bound but inside the wrist offset around the base axis: no IK exists.
    let near_axis = pick(&exec, &mut robot, "red_cube", Point3::new(0.05, 0.0, 0.3));
    assert!(
        matches!(near_axis, Err(MotionError::NoIk { .. })),
        "{near_axis:?}"
    );
    assert_eq!(robot.executed, 0);
    assert_eq!(robot.q, READY);
    // The message tells the model what to do.
    let text = far.expect_err("refused").to_string();
    assert!(
        text.contains("outside the robot's workspace") && text.contains("closer"),
        "{text}"
    );
}

#[test]
fn holding_rules_are_enforced() {
    let exec = Executor::new(RobotModel::ur10e());
    let mut robot = FakeRobot::new(clutter());
    robot.manipulated = Some("red_cube".into());
    pick(&exec, &mut robot, "red_cube", Point3::new(0.7, 0.0, 0.03)).expect("pick succeeds");
    let moves = robot.executed;
    let again = pick(&exec, &mut robot, "blue_cube", Point3::new(0.7, 0.2, 0.03));
    assert!(
        matches!(again, Err(MotionError::AlreadyHolding { ref object }) if object == "red_cube")
    );
    assert_eq!(robot.executed, moves);
}

#[test]
fn a_failed_grasp_is_passed_through_and_the_arm_backs_off() {
    let exec = Executor::new(RobotModel::ur10e());
    let mut robot = FakeRobot::new(clutter());
    robot.manipulated = Some("red_cube".into());
    robot.scripted_failure = Some(GraspFailure::Slipped {
        object: "red_cube".into(),
    });
    let r = pick(&exec, &mut robot, "red_cube", Point3::new(0.7, 0.0, 0.03));
    assert!(
        matches!(
            r,
            Err(MotionError::GraspFailed(GraspFailure::Slipped { .. }))
        ),
        "{r:?}"
    );
    assert!(robot.held_object().is_none());
    // Back at the pre-grasp height after the failure.
    assert!(robot.tcp().translation.z > 0.1);
    // A grasp at an empty spot: the gripper closes on nothing.
    let mut robot = FakeRobot::new(clutter());
    let r = pick(&exec, &mut robot, "red_cube", Point3::new(0.6, 0.1, 0.03));
    assert!(
        matches!(r, Err(MotionError::GraspFailed(GraspFailure::NothingThere))),
        "{r:?}"
    );
}

#[test]
fn a_blocked_grasp_names_the_body_in_the_way() {
    let exec = Executor::new(RobotModel::ur10e());
    // A shelf board 5 cm over the cube: the gripper cannot get down to it.
    let mut shelf = tall("shelf", 0.7, 0.0, Vector3::new(0.2, 0.2, 0.01));
    shelf.shapes[0].pose.translation.z = 0.12;
    let mut robot = FakeRobot::new(vec![table(), cube("red_cube", 0.7, 0.0, 0.03), shelf]);
    let r = pick(&exec, &mut robot, "red_cube", Point3::new(0.7, 0.0, 0.03));
    match &r {
        Err(MotionError::GoalInCollision { body, .. }) => assert_eq!(body, "shelf"),
        other => panic!("expected a blocked goal, got {other:?}"),
    }
    assert!(r.expect_err("blocked").to_string().contains("'shelf'"));
    assert_eq!(robot.executed, 0);
}

#[test]
fn no_path_within_budget_is_reported() {
    let model = RobotModel::ur10e();
    let mut exec = Executor::new(model);
    exec.config.planner.max_iterations = 1;
    // A wall between the start (over +x) and a cube behind the robot (−x).
    let mut robot = FakeRobot::new(vec![
        table(),
        cube("red_cube", -0.7, 0.0, 0.03),
        tall("wall", 0.0, 0.6, Vector3::new(1.0, 0.02, 0.8)),
        tall("wall2", 0.0, -0.6, Vector3::new(1.0, 0.02, 0.8)),
        tall("roof", 0.0, 0.0, Vector3::new(0.02, 0.58, 0.02)),
    ]);
    robot.scene.obstacles.last_mut().expect("pushed").shapes[0]
        .pose
        .translation = Vector3::new(0.3, 0.0, 1.1).into();
    let r = pick(&exec, &mut robot, "red_cube", Point3::new(-0.7, 0.0, 0.03));
    assert!(matches!(r, Err(MotionError::NoPath { .. })), "{r:?}");
    assert_eq!(robot.executed, 0);
}

#[test]
fn a_path_around_an_obstacle_is_found_and_checked_independently() {
    let model = RobotModel::ur10e();
    // A tall wall straight between two table poses in front of the robot.
    let scene = PlanningScene {
        obstacles: vec![
            table(),
            tall("wall", 0.65, 0.0, Vector3::new(0.15, 0.02, 0.35)),
        ],
        attached: None,
    };
    let world = CollisionWorld::new(&scene, CollisionOptions::default());
    let exec = Executor::new(model.clone());
    let down = graspgraph_execution::top_down(0.0);
    let at = |y: f64| Isometry3::from_parts(Vector3::new(0.65, y, 0.1).into(), down);
    let a = model
        .ik_nearest(&at(-0.25), &READY, |q| world.is_free(&model, q))
        .expect("free start");
    let b = model
        .ik_nearest(&at(0.25), &a, |q| world.is_free(&model, q))
        .expect("free goal");
    let mut planner = MotionPlanner::new(&model, &world, exec.config.planner.clone());
    assert!(
        !planner.edge_free(&a, &b),
        "the straight edge must be blocked for this test"
    );
    let path = planner.plan(&a, &b).expect("a path around the wall exists");
    assert!(path.len() >= 3);
    assert_eq!(path[0], a);
    assert_eq!(*path.last().expect("non-empty"), b);
    check_trajectory(&model, &scene, &time_parameterize(&model, &path), None);
    // The same seed gives the same path.
    let mut again = MotionPlanner::new(&model, &world, exec.config.planner.clone());
    assert_eq!(again.plan(&a, &b).expect("same problem"), path);
}

#[test]
fn static_mode_ignores_manipulable_bodies() {
    let model = RobotModel::ur10e();
    let down = graspgraph_execution::top_down(0.0);
    // A box wider than the fingers open, with the TCP sunk into it.
    let tcp = Isometry3::from_parts(Vector3::new(0.7, 0.0, 0.15).into(), down);
    let scene = PlanningScene {
        obstacles: vec![table(), cube("cube", 0.7, 0.0, 0.1)],
        attached: None,
    };
    let all = CollisionWorld::new(&scene, CollisionOptions::default());
    let stat = CollisionWorld::new(
        &scene,
        CollisionOptions {
            mode: ObstacleMode::StaticOnly,
            ..Default::default()
        },
    );
    let q = model
        .ik_nearest(&tcp, &READY, |q| stat.is_free(&model, q))
        .expect("reachable");
    assert!(
        matches!(all.check(&model, &q), Some(Collision::Body { ref body, .. }) if body == "cube")
    );
    assert!(stat.is_free(&model, &q));
}

#[test]
fn move_to_vantage_puts_the_camera_at_the_view() {
    let exec = Executor::new(RobotModel::ur10e());
    let mut robot = FakeRobot::new(clutter());
    let mount = CameraMount {
        flange_from_camera: Isometry3::translation(0.0, 0.09, 0.05),
        intrinsics: Intrinsics::small(),
    };
    let view = VantagePoint {
        name: "top".into(),
        camera_position: [0.65, 0.0, 0.8],
        look_at: [0.65, 0.0, 0.0],
    };
    move_to_vantage(&exec, &mut robot, &mount, &view).expect("vantage reachable");
    let camera = robot.model.base_from_flange(&robot.q) * mount.flange_from_camera;
    assert!((camera.translation.vector - Vector3::new(0.65, 0.0, 0.8)).norm() < 1e-6);
    let axis = camera.rotation * Vector3::z();
    assert!((axis - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6);
    let bad = VantagePoint {
        camera_position: [0.65, f64::INFINITY, 0.8],
        ..view
    };
    let r = move_to_vantage(&exec, &mut robot, &mount, &bad);
    assert!(matches!(r, Err(MotionError::InvalidInput { .. })), "{r:?}");
}

/// The URDF reader (any 6-DoF arm from a file), fuzzed (`graspgraph_fuzz`): mutations of the
/// UR10e's URDF are refused with a reason or give a model whose forward kinematics work at
/// the home pose. `./dev fuzz` runs it a million times.
mod fuzz {
    use super::*;
    use graspgraph_fuzz::{Target, text};

    #[test]
    fn urdf() {
        let gripper = RobotModel::ur10e().gripper;
        Target::new("urdf", env!("CARGO_MANIFEST_DIR"))
            .seeds([include_str!("../robots/ur10e.urdf")])
            .words([
                "<joint name=\"j\" type=\"revolute\"><parent link=\"flange\"/><child link=\"base_link\"/></joint>",
                "<link name=\"flange\"/>",
                "type=\"continuous\"",
                "type=\"fixed\"",
                "<limit lower=\"nan\" upper=\"inf\" effort=\"1\" velocity=\"-1\"/>",
                "<axis xyz=\"0 0 0\"/>",
                "<origin xyz=\"1e308 0 0\" rpy=\"nan 0 0\"/>",
                "<capsule radius=\"0.05\" length=\"0.1\"/>",
                "<box size=\"0 0 0\"/>",
            ])
            .cases(300)
            .run(|input| {
                let text = text(input);
                for tip in ["flange", "wrist_3_link", "base_link"] {
                    if let Ok(model) =
                        RobotModel::from_urdf_str(&text, tip, Isometry3::identity(), gripper)
                    {
                        let home = [0.0; DOF];
                        let _ = model.within_limits(&home);
                        let _ = model.base_from_tool(&home);
                        let _ = model.link_capsules(&home);
                    }
                }
            });
    }
}
