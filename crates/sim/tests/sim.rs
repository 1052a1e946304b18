//! Integration tests of the simulator: the ten scenarios, the physics rules, the robot, rendering.

use graspgraph_sim::body::{AprilTag, Body, BodyShape};
use graspgraph_sim::goal;
use graspgraph_sim::render::{RenderOptions, look_at, render};
use graspgraph_sim::robot::SimRobot;
use graspgraph_sim::scenario::{EMBEDDED_IDS, Scenario, ScenarioError, Trial};
use graspgraph_sim::world::{Gripper, Placement, Table, World};
use graspgraph_types::{
    ExpectedGrasp, GraspFailure, Intrinsics, Isometry3, Predicate, Robot, RobotError, Support,
    ToolName, Trajectory, TrajectoryPoint, UnitQuaternion, Vector3, WristCamera,
};
use std::collections::BTreeMap;

fn table() -> Table {
    Table {
        height_m: 0.0,
        centre_xy: [0.0, -0.65],
        size_m: [1.4, 0.9],
        colour: [196, 170, 132],
    }
}

fn body(name: &str, shape: BodyShape) -> Body {
    Body {
        name: name.to_string(),
        shape,
        colour: [200, 50, 50],
        category: "block".to_string(),
        mass_kg: 0.1,
        aliases: Vec::new(),
        apriltag: None,
        fixed: false,
    }
}

fn cube(name: &str, side: f64) -> Body {
    body(
        name,
        BodyShape::Box {
            size_m: [side, side, side],
        },
    )
}

fn container() -> Body {
    Body {
        fixed: true,
        ..body(
            "box",
            BodyShape::Container {
                size_m: [0.3, 0.24, 0.12],
                round: false,
                wall_m: 0.006,
            },
        )
    }
}

fn lid() -> Body {
    body(
        "lid",
        BodyShape::Lid {
            size_m: [0.3, 0.24],
            round: false,
            thickness_m: 0.01,
            knob_radius_m: 0.015,
            knob_height_m: 0.03,
        },
    )
}

fn on_table(xy: [f64; 2]) -> Placement {
    Placement::Table { xy, yaw: 0.0 }
}

/// The tool pose holding the TCP at `p`, pointing down.
fn tool_at(p: [f64; 3]) -> Isometry3 {
    Isometry3::from_parts(
        Vector3::new(p[0], p[1], p[2]).into(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// The UR10e's joints holding the TCP at `p`, pointing down (the first IK solution near the
/// ready pose).
fn joints_at(p: [f64; 3]) -> [f64; 6] {
    graspgraph_execution::RobotModel::ur10e()
        .ik_solutions(&tool_at(p), &[0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
        .into_iter()
        .next()
        .expect("reachable")
}

/// Grasps `name` at its grasp point with a top-down tool, the way the oracle agent does.
fn grasp(world: &mut World, name: &str) -> Result<(), GraspFailure> {
    let pose = world.pose(name).expect("body exists");
    let shape = world.body(name).expect("body exists").shape;
    let p = pose * graspgraph_types::Point3::new(0.0, 0.0, shape.grasp_height_m());
    world
        .grasp(&tool_at([p.x, p.y, p.z]), &Gripper::default())
        .map(|_| ())
}

/// Moves the held body (grasped by [`grasp`]) so its bottom is at `bottom_z` over `xy`, and
/// lets it go.
fn release_over(world: &mut World, xy: [f64; 2], bottom_z: f64) -> graspgraph_types::ReleaseReport {
    let held = world.held().expect("holding").to_string();
    let grasp_height = world.body(&held).expect("held body").shape.grasp_height_m();
    world
        .release(&tool_at([xy[0], xy[1], bottom_z + grasp_height]))
        .expect("holding")
}

#[test]
fn all_ten_scenarios_validate_render_and_name_the_papers_nodes() {
    let scenarios = Scenario::all_embedded().expect("embedded scenarios parse");
    let ids: Vec<&str> = scenarios.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(ids, EMBEDDED_IDS);
    for scenario in &scenarios {
        scenario
            .validate()
            .unwrap_or_else(|e| panic!("{} does not validate: {e}", scenario.id));
        let trial = scenario.nominal(0).expect("validated");
        assert!(trial.scene_graph.contains_node("workspace"));
        assert!(trial.scene_graph.contains_node("table"));
        let top = trial
            .vantage_points
            .iter()
            .find(|v| v.name == "top")
            .expect("every scenario has a top view");
        let frame = render(
            &trial.world,
            &look_at(top.camera_position, top.look_at),
            &Intrinsics::small(),
            &RenderOptions::default(),
        );
        let seg = frame
            .ground_truth
            .expect("simulated frames carry ground truth");
        let seen: std::collections::BTreeSet<u16> = seg.ids.iter().copied().collect();
        // Every body that nothing covers shows in the top view.
        for (k, b) in trial.world.bodies().iter().enumerate() {
            let covered = trial.world.bodies().iter().any(
                |o| matches!(trial.world.support(&o.name), Some(Support::Body(s)) if s == &b.name),
            ) || trial
                .world
                .inside(&b.name)
                .is_some_and(|c| trial.world.is_closed(c));
            if !covered {
                assert!(
                    seen.contains(&((k + 1) as u16)),
                    "{}: '{}' is not visible from the top",
                    scenario.id,
                    b.name
                );
            }
        }
    }
    let exp3a = Scenario::embedded("exp3a").expect("exp3a");
    let names: Vec<&str> = exp3a.configurations[0]
        .bodies
        .iter()
        .map(|b| b.name.as_str())
        .collect();
    for n in [
        "orange",
        "apple",
        "lemon",
        "garlic",
        "red_onion",
        "small_box",
        "large_box",
    ] {
        assert!(names.contains(&n), "exp3a lacks {n}");
    }
}

#[test]
fn same_seed_gives_the_same_world_and_other_seeds_move_bodies() {
    let scenario = Scenario::embedded("exp3a").expect("exp3a");
    let a = scenario.trial(0, 7).expect("lays out");
    let b = scenario.trial(0, 7).expect("lays out");
    let c = scenario.trial(0, 8).expect("lays out");
    let pose = |t: &Trial| t.world.pose("orange").expect("orange");
    assert_eq!(pose(&a), pose(&b));
    assert_ne!(pose(&a), pose(&c));
    assert_eq!(
        a.scene_graph.to_json_pretty(),
        b.scene_graph.to_json_pretty()
    );
    // Fixed boxes do not jitter.
    assert_eq!(a.world.pose("large_box"), c.world.pose("large_box"));
}

/// Runs a trial's reference plan with perfect perception: picks at the true grasp point, places
/// on the named body or at the point a correct VLM gave.
fn run_reference_plan(trial: &Trial) -> World {
    let mut world = trial.world.clone();
    let mut points: BTreeMap<String, [f64; 3]> = BTreeMap::new();
    for (k, call) in trial.reference_plan.iter().enumerate() {
        let arg = |key: &str| call.arguments[key].as_str().unwrap_or("").to_string();
        match call.tool {
            ToolName::PickObject => grasp(&mut world, &arg("object_name"))
                .unwrap_or_else(|e| panic!("{} step {}: {e}", trial.scenario, k + 1)),
            ToolName::PlaceObject => {
                let target = arg("place_position_name");
                let (xy, z) = if let Some(p) = points.get(&target) {
                    ([p[0], p[1]], p[2] + 0.005)
                } else {
                    let c = world.centroid(&target).expect("target body");
                    let top = world.pose(&target).expect("target").translation.z
                        + world.body(&target).expect("target").shape.height_m();
                    ([c.x, c.y], top + 0.005)
                };
                release_over(&mut world, xy, z);
            }
            ToolName::AddObjectToScenegraph => {
                // Literal coordinates, or a placeholder for a VLM answer.
                let answer = match call.arguments["coordinates"].as_str() {
                    Some(coords) => {
                        let step: usize = coords
                            .trim_start_matches("{{step_")
                            .trim_end_matches("}}")
                            .parse()
                            .expect("a step placeholder");
                        trial.reference_answers[&step].clone()
                    }
                    None => call.arguments["coordinates"].clone(),
                };
                let p: [f64; 3] = serde_json::from_value(answer).expect("a point");
                points.insert(arg("object_name"), p);
            }
            _ => {}
        }
    }
    world
}

#[test]
fn reference_plans_reach_the_goal_with_perfect_perception() {
    for scenario in Scenario::all_embedded().expect("embedded") {
        for k in 0..scenario.configurations.len() {
            let trial = scenario.nominal(k).expect("lays out");
            assert!(
                !trial.goal_met(&trial.world).expect("evaluates"),
                "{} starts solved",
                scenario.id
            );
            if trial.reference_plan.is_empty() {
                continue;
            }
            let end = run_reference_plan(&trial);
            let unmet = goal::unmet(&end, &trial.goal).expect("evaluates");
            assert!(
                unmet.is_empty(),
                "{}/{}: unmet {unmet:?}",
                scenario.id,
                trial.configuration
            );
        }
    }
}

#[test]
fn released_body_lands_in_a_container_on_a_stack_or_on_the_table() {
    let mut world = World::new(table());
    world
        .add_body(container(), on_table([0.2, -0.7]))
        .expect("fits");
    world
        .add_body(cube("a", 0.05), on_table([-0.2, -0.6]))
        .expect("fits");
    world
        .add_body(cube("b", 0.05), on_table([-0.1, -0.6]))
        .expect("fits");
    grasp(&mut world, "a").expect("graspable");
    let report = release_over(&mut world, [0.21, -0.7], 0.2);
    assert_eq!(report.support, Support::Container("box".to_string()));
    assert_eq!(report.inside.as_deref(), Some("box"));
    assert!((report.position[2] - (0.006 + 0.025)).abs() < 1e-9);
    grasp(&mut world, "b").expect("graspable");
    let report = release_over(&mut world, [0.21, -0.7], 0.2);
    assert_eq!(report.support, Support::Body("a".to_string()));
    assert_eq!(
        report.inside.as_deref(),
        Some("box"),
        "on a body inside counts as inside"
    );
    assert!(world.is_inside("b", "box"));
    // Picking the lower cube is refused: another rests on it.
    assert_eq!(
        grasp(&mut world, "a"),
        Err(GraspFailure::Covered {
            object: "a".to_string(),
            by: "b".to_string()
        })
    );
}

#[test]
fn stacks_hold_when_centred_and_topple_when_the_centre_of_mass_overhangs() {
    let mut world = World::new(table());
    world
        .add_body(cube("base", 0.05), on_table([0.0, -0.6]))
        .expect("fits");
    world
        .add_body(cube("top", 0.05), on_table([0.2, -0.6]))
        .expect("fits");
    grasp(&mut world, "top").expect("graspable");
    let stable = release_over(&mut world, [0.01, -0.6], 0.06);
    assert_eq!(stable.support, Support::Body("base".to_string()));
    assert!(!stable.toppled);
    assert!((stable.position[2] - 0.075).abs() < 1e-9);
    grasp(&mut world, "top").expect("graspable");
    let toppled = release_over(&mut world, [0.04, -0.6], 0.06);
    assert!(
        toppled.toppled,
        "centre of mass 4 cm off a 2.5 cm half-width"
    );
    assert_eq!(toppled.support, Support::Table);
    assert!(toppled.position[0] > 0.04);
    assert!(matches!(
        world.rest("top"),
        Some(graspgraph_sim::world::Rest::Resting { toppled: true, .. })
    ));
}

#[test]
fn a_closed_lid_blocks_grasps_and_the_view_into_its_container() {
    let mut world = World::new(table());
    world
        .add_body(container(), on_table([0.0, -0.7]))
        .expect("fits");
    let mut lemon = body("lemon", BodyShape::Sphere { radius_m: 0.03 });
    lemon.colour = [250, 225, 40];
    world
        .add_body(
            lemon,
            Placement::Inside {
                container: "box".to_string(),
                offset_xy: [0.0, 0.0],
                yaw: 0.0,
            },
        )
        .expect("fits inside");
    world
        .add_body(
            lid(),
            Placement::On {
                support: "box".to_string(),
                offset_xy: [0.0, 0.0],
                yaw: 0.0,
            },
        )
        .expect("rests on the rim");
    assert!(world.is_closed("box"));
    assert_eq!(world.lid_on("box"), Some("lid"));
    assert_eq!(
        grasp(&mut world, "lemon"),
        Err(GraspFailure::Covered {
            object: "lemon".to_string(),
            by: "lid".to_string()
        })
    );
    let camera = look_at([0.0, -0.7, 0.7], [0.0, -0.7, 0.0]);
    let lemon_id = 2u16;
    let visible = |w: &World| {
        let frame = render(w, &camera, &Intrinsics::small(), &RenderOptions::default());
        let seg = frame.ground_truth.expect("ground truth");
        seg.ids.iter().filter(|&&i| i == lemon_id).count()
    };
    assert_eq!(visible(&world), 0, "the lid hides the lemon");
    grasp(&mut world, "lid").expect("the knob is free");
    release_over(&mut world, [0.4, -0.45], 0.05);
    assert!(!world.is_closed("box"));
    assert!(visible(&world) > 100, "open box: the lemon shows");
}

#[test]
fn grasps_fail_with_reasons() {
    let mut world = World::new(table());
    world
        .add_body(cube("wide", 0.2), on_table([0.0, -0.6]))
        .expect("fits");
    let mut heavy = cube("heavy", 0.05);
    heavy.mass_kg = 8.0;
    world.add_body(heavy, on_table([0.3, -0.6])).expect("fits");
    assert!(matches!(
        grasp(&mut world, "wide"),
        Err(GraspFailure::TooWide { .. })
    ));
    assert!(matches!(
        grasp(&mut world, "heavy"),
        Err(GraspFailure::TooHeavy { .. })
    ));
    assert_eq!(
        world.grasp(&tool_at([-0.3, -0.6, 0.02]), &Gripper::default()),
        Err(GraspFailure::NothingThere)
    );
}

fn trajectory(from: &[f64], to: &[f64], seconds: f64) -> Trajectory {
    let n = 50;
    Trajectory {
        points: (0..=n)
            .map(|k| {
                let f = k as f64 / n as f64;
                TrajectoryPoint {
                    time_from_start_s: seconds * f,
                    positions: from.iter().zip(to).map(|(a, b)| a + (b - a) * f).collect(),
                    velocities: from
                        .iter()
                        .zip(to)
                        .map(|(a, b)| (b - a) / seconds)
                        .collect(),
                }
            })
            .collect(),
    }
}

#[test]
fn the_robot_refuses_bad_trajectories_and_knocks_over_what_it_sweeps() {
    let mut world = World::new(table());
    let mut bottle = body(
        "bottle",
        BodyShape::Cylinder {
            radius_m: 0.025,
            height_m: 0.2,
        },
    );
    bottle.colour = [60, 30, 20];
    // Put the bottle where the TCP passes 5 cm above the table.
    let low = joints_at([0.0, -0.7, 0.05]);
    let high = joints_at([0.3, -0.7, 0.05]);
    world
        .add_body(bottle, on_table([0.15, -0.7]))
        .expect("fits");
    let mut robot = SimRobot::new(world, 1).with_joints(low);
    let start = robot.joint_positions();
    // Not starting at the current state.
    let off: Vec<f64> = start.iter().map(|q| q + 0.1).collect();
    assert!(matches!(
        robot.execute(&trajectory(&off, &high, 3.0)),
        Err(RobotError::StartMismatch { .. })
    ));
    // Too fast for the velocity limits.
    assert!(matches!(
        robot.execute(&trajectory(&start, &high, 0.01)),
        Err(RobotError::LimitViolation { .. })
    ));
    assert!(robot.world().log().is_empty(), "refused before moving");
    robot
        .execute(&trajectory(&start, &high, 4.0))
        .expect("within limits");
    let moved = robot.world().log().iter().any(|e| {
        matches!(&e.event, graspgraph_sim::world::Event::Pushed { object, toppled: true } if object == "bottle")
    });
    assert!(
        moved,
        "the gripper swept through the tall bottle and knocked it over"
    );
    assert!(robot.world().pose("bottle").expect("bottle").translation.x > 0.15);
    let tcp = robot.base_from_tool().translation.vector;
    assert!((tcp.x - 0.3).abs() < 1e-6);
    assert_eq!(
        robot.world().collisions(),
        ["bottle"],
        "one motion touched the bottle: one collision"
    );
}

#[test]
fn collisions_with_fixed_bodies_and_the_table_are_counted_once_per_motion() {
    let mut world = World::new(table());
    let mut post = body(
        "post",
        BodyShape::Box {
            size_m: [0.04, 0.04, 0.2],
        },
    );
    post.fixed = true;
    world.add_body(post, on_table([0.15, -0.7])).expect("fits");
    let low = joints_at([0.0, -0.7, 0.05]);
    let high = joints_at([0.3, -0.7, 0.05]);
    let mut robot = SimRobot::new(world, 1).with_joints(low);
    let start = robot.joint_positions();
    robot
        .execute(&trajectory(&start, &high, 4.0))
        .expect("within limits");
    assert_eq!(robot.world().collisions(), ["post"]);
    assert!(
        robot.world().pose("post").expect("post").translation.x == 0.15,
        "a fixed body is not pushed"
    );
    // Back the same way: the second motion touches it again; then down into the table.
    let here = robot.joint_positions();
    robot
        .execute(&trajectory(&here, &low, 4.0))
        .expect("within limits");
    assert_eq!(robot.world().collisions(), ["post", "post"]);
    let here = robot.joint_positions();
    let into_table = joints_at([0.0, -0.7, -0.03]);
    robot
        .execute(&trajectory(&here, &into_table, 4.0))
        .expect("within limits");
    let counted = robot.world().collisions().len();
    assert_eq!(robot.world().collisions()[counted - 1], "table");
    // Up, well above everything: the fingers leave the table, and nothing else is touched.
    let here = robot.joint_positions();
    let clear = joints_at([-0.2, -0.6, 0.4]);
    robot
        .execute(&trajectory(&here, &clear, 4.0))
        .expect("within limits");
    let here = robot.joint_positions();
    robot
        .execute(&trajectory(&here, &joints_at([-0.3, -0.6, 0.4]), 2.0))
        .expect("within limits");
    assert_eq!(
        robot.world().collisions().len(),
        counted + 1,
        "leaving the table counts once"
    );
}

#[test]
fn the_robot_picks_carries_and_places_and_the_camera_sees_the_held_body() {
    let mut world = World::new(table());
    let mut orange = body("orange", BodyShape::Sphere { radius_m: 0.037 });
    orange.colour = [255, 130, 0];
    world.add_body(orange, on_table([0.1, -0.6])).expect("fits");
    let grasp_q = joints_at([0.1, -0.6, 0.037]);
    let lift_q = joints_at([0.1, -0.6, 0.3]);
    let place_q = joints_at([-0.2, -0.7, 0.04]);
    let mut robot = SimRobot::new(world, 3).with_joints(grasp_q);
    // The simulator reports what it holds, whatever the grasp was planned for.
    let planned_for = ExpectedGrasp {
        object: "apple".into(),
        tool_from_object: Isometry3::identity(),
        width_m: 0.08,
    };
    let report = robot
        .close_gripper(&planned_for)
        .expect("orange between the fingers");
    assert_eq!(report.object, "orange");
    assert!(
        (report.width_m - 0.074).abs() < 1e-9,
        "the fingers close on the orange's diameter"
    );
    assert_eq!(robot.held_object().as_deref(), Some("orange"));
    let scene = robot
        .planning_scene()
        .expect("the simulator knows its world");
    assert!(scene.obstacles.iter().all(|o| o.name != "orange"));
    assert_eq!(
        scene.attached.as_ref().map(|a| a.name.as_str()),
        Some("orange")
    );
    let start = robot.joint_positions();
    robot
        .execute(&trajectory(&start, &lift_q, 3.0))
        .expect("lift");
    let frame = robot.capture().expect("the sensor renders the truth");
    let seg = frame.ground_truth.expect("ground truth");
    let held_pixels = seg.ids.iter().filter(|&&i| i == 1).count();
    assert!(
        held_pixels * 10 > seg.ids.len(),
        "the held orange fills a large part of the image ({held_pixels} px)"
    );
    let start = robot.joint_positions();
    robot
        .execute(&trajectory(&start, &place_q, 4.0))
        .expect("place");
    let release = robot
        .open_gripper(0.11)
        .expect("holding")
        .expect("the orange is let go");
    assert_eq!(release.support, Support::Table);
    assert!((release.position[0] + 0.2).abs() < 0.01 && (release.position[1] + 0.7).abs() < 0.01);
    assert_eq!(robot.open_gripper(0.16), Ok(None), "only the fingers move");
    assert!(matches!(
        robot.open_gripper(f64::NAN),
        Err(RobotError::Malformed(_))
    ));
}

#[test]
fn fingers_sweep_at_their_opening() {
    // A cube with a neighbour 6 cm beside it across the fingers: fully open, the descending
    // fingers shove the neighbour; opened to the cube's width plus 2 cm a side, they pass.
    let descend_beside = |opening_m: f64| {
        let mut world = World::new(table());
        world
            .add_body(cube("a", 0.05), on_table([0.1, -0.6]))
            .expect("fits");
        world
            .add_body(cube("b", 0.05), on_table([0.1, -0.49]))
            .expect("fits");
        let mut robot = SimRobot::new(world, 3).with_joints(joints_at([0.1, -0.6, 0.3]));
        assert_eq!(robot.open_gripper(opening_m), Ok(None));
        let start = robot.joint_positions();
        robot
            .execute(&trajectory(&start, &joints_at([0.1, -0.6, 0.03]), 3.0))
            .expect("within limits");
        robot.world().pose("b").expect("b").translation.y
    };
    assert!((descend_beside(0.09) + 0.49).abs() < 1e-9, "b stays put");
    assert!(descend_beside(0.16) > -0.48, "b is pushed away");
}

#[test]
fn slip_probability_one_always_slips() {
    let mut world = World::new(table());
    world
        .add_body(cube("a", 0.05), on_table([0.1, -0.6]))
        .expect("fits");
    let mut robot = SimRobot::new(world, 5)
        .with_joints(joints_at([0.1, -0.6, 0.025]))
        .with_slip_probability(1.0);
    assert!(matches!(
        robot.close_gripper(&ExpectedGrasp {
            object: "a".into(),
            tool_from_object: Isometry3::identity(),
            width_m: 0.05,
        }),
        Err(RobotError::Grasp(GraspFailure::Slipped { .. }))
    ));
    assert_eq!(robot.held_object(), None);
    assert_eq!(robot.world().support("a"), Some(&Support::Table));
}

#[test]
fn hanoi_rule_is_checked_over_the_whole_episode() {
    let scenario = Scenario::embedded("exp2b").expect("exp2b");
    let trial = scenario.nominal(0).expect("lays out");
    let mut world = trial.world.clone();
    let rule = Predicate::HanoiRule {
        discs: vec!["disc_1".into(), "disc_2".into(), "disc_3".into()],
    };
    assert!(goal::evaluate(&world, &rule).expect("evaluates"));
    // disc_1 to base_3, then disc_2 onto disc_1 (illegal), then back off again.
    grasp(&mut world, "disc_1").expect("top disc");
    let b3 = world.centroid("base_3").expect("base");
    release_over(&mut world, [b3.x, b3.y], 0.02);
    grasp(&mut world, "disc_2").expect("now on top");
    let d1 = world.centroid("disc_1").expect("disc");
    release_over(&mut world, [d1.x, d1.y], 0.05);
    assert_eq!(
        world.support("disc_2"),
        Some(&Support::Body("disc_1".into()))
    );
    assert!(!goal::evaluate(&world, &rule).expect("evaluates"));
    grasp(&mut world, "disc_2").expect("on top");
    let b2 = world.centroid("base_2").expect("base");
    release_over(&mut world, [b2.x, b2.y], 0.02);
    assert!(
        !goal::evaluate(&world, &rule).expect("evaluates"),
        "the violation stays in the episode"
    );
}

#[test]
fn apriltags_render_as_decodable_tag36h11() {
    let mut world = World::new(table());
    let mut plate = cube("plate", 0.1);
    plate.shape = BodyShape::Box {
        size_m: [0.12, 0.12, 0.01],
    };
    plate.colour = [200, 200, 200];
    plate.apriltag = Some(AprilTag {
        id: 17,
        size_m: 0.1,
    });
    world.add_body(plate, on_table([0.0, -0.6])).expect("fits");
    let camera = look_at([0.0, -0.6, 0.5], [0.0, -0.6, 0.0]);
    let frame = render(
        &world,
        &camera,
        &Intrinsics::small(),
        &RenderOptions::default(),
    );
    let gray = image::DynamicImage::ImageRgb8(frame.rgb).into_luma8();
    let (w, h) = gray.dimensions();
    let mut img =
        apriltag::Image::zeros_with_stride(w as usize, h as usize, w as usize).expect("allocates");
    for (x, y, p) in gray.enumerate_pixels() {
        img[(x as usize, y as usize)] = p.0[0];
    }
    let mut detector = apriltag::DetectorBuilder::new()
        .add_family_bits(apriltag::Family::tag_36h11(), 1)
        .build()
        .expect("detector");
    let ids: Vec<usize> = detector.detect(&img).iter().map(|d| d.id()).collect();
    assert_eq!(ids, vec![17]);
}

#[test]
fn bad_scenarios_name_the_file_the_field_and_the_body() {
    let base = include_str!("../scenarios/exp1a.toml");
    let unknown = base.replacen("mass_kg = 0.18", "mass_kg = 0.18\nweight = 1", 1);
    let err = Scenario::from_toml_str(&unknown, "bad.toml").expect_err("unknown field");
    assert!(
        matches!(&err, ScenarioError::Parse { file, message } if file == "bad.toml" && message.contains("weight")),
        "{err}"
    );
    let overlap = base.replacen("at = [0.18, -0.72]", "at = [-0.17, -0.72]", 1);
    let err = Scenario::from_toml_str(&overlap, "overlap.toml")
        .expect("parses")
        .validate()
        .expect_err("yarn overlaps the apple");
    let text = err.to_string();
    assert!(
        text.contains("overlap.toml") && text.contains("bodies[1]") && text.contains("yarn"),
        "{text}"
    );
    let ghost = base.replacen("a = \"apple\"", "a = \"pear\"", 1);
    let err = Scenario::from_toml_str(&ghost, "ghost.toml")
        .expect("parses")
        .validate()
        .expect_err("pear is no body");
    let text = err.to_string();
    assert!(
        text.contains("ghost.toml") && text.contains("`goal`") && text.contains("pear"),
        "{text}"
    );
    let graph = r#"scene_graph = '''{
  "workspace": {"affordance": ["None"], "contains": ["table"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
  "table": {"affordance": ["fixed in space"], "contains": ["apple", "yarn"], "position_in_cartesian_space": "irrelevant", "things_to_know": "None", "coordinates": []},
  "apple": {"affordance": ["pickable"], "contains": ["orange"], "position_in_cartesian_space": "x", "things_to_know": "x", "coordinates": []},
  "yarn": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "x", "things_to_know": "x", "coordinates": []},
  "orange": {"affordance": ["pickable"], "contains": [], "position_in_cartesian_space": "x", "things_to_know": "x", "coordinates": []}
}'''
"#;
    let disagreeing = base.replacen("goal =", &format!("{graph}goal ="), 1);
    let err = Scenario::from_toml_str(&disagreeing, "graph.toml")
        .expect("parses")
        .validate()
        .expect_err("the graph puts the orange in the apple");
    let text = err.to_string();
    assert!(
        text.contains("graph.toml") && text.contains("scene_graph") && text.contains("orange"),
        "{text}"
    );
}

/// Regression: `jitter_m = inf` panicked in the layout's random draw, and NaN positions, bodies
/// off the table, a negative table and tag id 65535 passed validation.
#[test]
fn numbers_out_of_range_are_refused_with_the_field_named() {
    let base = include_str!("../scenarios/exp1a.toml");
    let apple_tag = "aliases = [\"red apple\"]\napriltag = { id = 65535, size_m = 0.04 }";
    let cases: Vec<(String, &str)> = vec![
        (
            base.replacen("jitter_m = 0.03", "jitter_m = inf", 1),
            "bodies[0].jitter_m",
        ),
        (
            base.replacen("jitter_m = 0.03", "jitter_m = 1e308", 1),
            "bodies[0].jitter_m",
        ),
        (
            base.replacen("jitter_m = 0.03", "jitter_m = -0.01", 1),
            "bodies[0].jitter_m",
        ),
        (
            base.replacen("at = [-0.18, -0.72]", "at = [nan, -0.72]", 1),
            "bodies[0].at",
        ),
        (
            base.replacen("at = [-0.18, -0.72]", "at = [-0.18, inf]", 1),
            "bodies[0].at",
        ),
        (
            base.replacen("at = [-0.18, -0.72]", "at = [1e9, -0.72]", 1),
            "bodies[0].at",
        ),
        (
            base.replacen("at = [-0.18, -0.72]", "at = [0.0, 0.5]", 1),
            "bodies[0].at",
        ),
        (
            base.replacen("mass_kg = 0.18", "mass_kg = nan", 1),
            "bodies[0].mass_kg",
        ),
        (
            base.replacen("radius_m = 0.04", "radius_m = nan", 1),
            "bodies[0].shape",
        ),
        (
            base.replacen("radius_m = 0.04", "radius_m = 1e9", 1),
            "bodies[0].shape",
        ),
        (
            base.replacen("aliases = [\"red apple\"]", apple_tag, 1),
            "bodies[0].apriltag.id",
        ),
        (
            base.replacen(
                "initial_graph",
                "table = { size_m = [-1.4, 0.9] }\ninitial_graph",
                1,
            ),
            "table.size_m",
        ),
        (
            base.replacen(
                "initial_graph",
                "table = { height_m = nan }\ninitial_graph",
                1,
            ),
            "table.height_m",
        ),
    ];
    for (text, field) in cases {
        let err = Scenario::from_toml_str(&text, "bad.toml")
            .and_then(|s| s.validate())
            .expect_err(field);
        assert!(
            matches!(&err, ScenarioError::Invalid { field: f, .. } if f == field),
            "{field}: {err}"
        );
    }
}

/// Regression: configurations and vantage points were not counted, and every configuration is
/// a copy of the bodies laid out four times by `validate`: a 3 MB file of 100,000 two-line
/// configurations meant 400,000 layouts (with 256 bodies, 25 million body copies as well).
/// Counts are checked where the file is read, naming the field, and ordering a
/// configuration's 256 bodies is no longer cubic in their count.
#[test]
fn too_many_configurations_or_vantage_points_are_refused_where_the_file_is_read() {
    let base = include_str!("../scenarios/exp1a.toml");
    let configurations = format!(
        "{base}\n{}",
        "[[configurations]]\nname = \"c\"\n".repeat(100_000)
    );
    let views = format!(
        "{base}\n{}",
        "[[vantage_points]]\nname = \"v\"\ncamera_position = [0.0, -0.6, 0.8]\nlook_at = [0.0, -0.6, 0.0]\n"
            .repeat(65)
    );
    for (text, field) in [
        (configurations, "configurations"),
        (views, "vantage_points"),
    ] {
        // Not `expect_err`: the scenario read by mistake would print as hundreds of megabytes.
        let result = Scenario::from_toml_str(&text, "big.toml");
        assert!(
            matches!(&result, Err(ScenarioError::Invalid { field: f, .. }) if f == field),
            "{field}: {:?}",
            result.as_ref().err()
        );
    }
    // 256 bodies, each on the one defined after it, in 64 configurations: read and ordered.
    let mut stack = String::from(
        "version = 1\nid = \"stack\"\ntitle = \"t\"\ntools = [\"pick_object\"]\nrequests = [\"r\"]\ngoal = { op = \"on_table\", object = \"b0\" }\n",
    );
    for i in 0..256 {
        let place = if i == 255 {
            "at = [0.0, -0.6]".to_owned()
        } else {
            format!("on = \"b{}\"", i + 1)
        };
        stack.push_str(&format!(
            "[[bodies]]\nname = \"b{i}\"\nshape = {{ type = \"sphere\", radius_m = 0.01 }}\ncolour = [1, 2, 3]\ncategory = \"c\"\nmass_kg = 0.1\n{place}\nnode = {{ affordance = [], things_to_know = \"\", position_in_cartesian_space = \"\" }}\n"
        ));
    }
    stack.push_str(&"[[configurations]]\nname = \"c\"\n".repeat(64));
    let scenario = Scenario::from_toml_str(&stack, "stack.toml").expect("a valid file");
    assert_eq!(scenario.configurations.len(), 64);
    let order: Vec<&str> = scenario.configurations[0]
        .bodies
        .iter()
        .map(|b| b.name.as_str())
        .collect();
    assert_eq!(order.first(), Some(&"b255"), "the base first");
    assert_eq!(order.last(), Some(&"b0"), "the top last");
}

/// The scenario file parser, fuzzed (`graspgraph_fuzz`); `./dev fuzz` runs it a million times.
mod fuzz {
    use super::*;
    use graspgraph_fuzz::{Target, text};

    const SCENARIOS: [&str; 10] = [
        include_str!("../scenarios/exp1a.toml"),
        include_str!("../scenarios/exp1b1.toml"),
        include_str!("../scenarios/exp1b2.toml"),
        include_str!("../scenarios/exp1c.toml"),
        include_str!("../scenarios/exp1d.toml"),
        include_str!("../scenarios/exp2a.toml"),
        include_str!("../scenarios/exp2b.toml"),
        include_str!("../scenarios/exp3a.toml"),
        include_str!("../scenarios/exp3b.toml"),
        include_str!("../scenarios/exp3c.toml"),
    ];

    /// Mutations of the embedded scenario files: parsing, validating and laying out a trial end
    /// in a value or an error naming its field, never a panic; a scenario that validates lays
    /// out every configuration, with a valid scene graph and a goal over its bodies.
    #[test]
    fn scenario_toml() {
        assert_eq!(SCENARIOS.len(), EMBEDDED_IDS.len());
        Target::new("scenario_toml", env!("CARGO_MANIFEST_DIR"))
            .seeds(SCENARIOS)
            .words([
                "[[bodies]]\n",
                "[[configurations]]\nname = \"c\"\n",
                "[[configurations.placements]]\n",
                "[[reference_plan]]\n",
                "[[vantage_points]]\n",
                "[table]\n",
                "jitter_m = ",
                "at = [0.0, -0.6]",
                "on = \"apple\"",
                "inside = \"apple\"",
                "apriltag = { id = 586, size_m = 0.04 }",
                "shape = { type = \"sphere\", radius_m = 0.04 }",
                "goal = { op = \"not\", predicate = { op = \"on_table\", object = \"_\" } }",
                "{ op = \"for_all\", category = \"fruit\", predicate = ",
                "scene_graph = \"{}\"",
            ])
            .max_len(32 * 1024)
            .cases(150)
            .run(|input| {
                let scenario = match Scenario::from_toml_str(&text(input), "fuzzed.toml") {
                    Ok(scenario) => scenario,
                    Err(ScenarioError::Invalid { field, .. }) => {
                        assert!(!field.is_empty(), "an invalid scenario names its field");
                        return;
                    }
                    Err(_) => return,
                };
                match scenario.validate() {
                    Ok(()) => {
                        for k in 0..scenario.configurations.len() {
                            let trial = scenario.trial(k, 1);
                            let trial =
                                trial.unwrap_or_else(|e| panic!("validated but no trial: {e}"));
                            let graph = graspgraph_scene_graph::SceneGraph::from_json_str(
                                &trial.scene_graph.to_json_pretty(),
                            );
                            assert_eq!(graph.ok().as_ref(), Some(&trial.scene_graph));
                            for name in trial.goal.bodies() {
                                assert!(trial.world.body(name).is_some(), "goal names {name}");
                            }
                        }
                    }
                    Err(ScenarioError::Invalid { field, .. }) => assert!(!field.is_empty()),
                    Err(other) => panic!("validation failed otherwise: {other}"),
                }
            });
    }
}
