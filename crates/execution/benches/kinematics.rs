//! Criterion benchmarks of the planner's inner operations: one collision check of a
//! configuration in a cluttered tabletop scene, one closed-form IK call, one forward kinematics.

// `criterion_group!` defines an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use graspgraph_execution::{CollisionOptions, CollisionWorld, RobotModel, top_down};
use graspgraph_types::{Isometry3, NamedObstacle, PlacedShape, PlanningScene, Shape, Vector3};
use std::hint::black_box;

/// A table and 15 boxes and cylinders in a grid in front of the robot.
fn cluttered_scene() -> PlanningScene {
    let mut obstacles = vec![NamedObstacle {
        name: "table".into(),
        shapes: vec![PlacedShape::new(
            Shape::Box {
                half_extents: Vector3::new(0.9, 1.2, 0.02),
            },
            Isometry3::translation(0.5, 0.0, -0.02),
        )],
        manipulable: false,
        margin_m: 0.0,
    }];
    for k in 0..15 {
        let (x, y) = (0.45 + 0.15 * (k % 4) as f64, -0.45 + 0.2 * (k / 4) as f64);
        let shape = if k % 2 == 0 {
            Shape::Box {
                half_extents: Vector3::new(0.03, 0.04, 0.05),
            }
        } else {
            Shape::Cylinder {
                radius: 0.035,
                half_height: 0.06,
            }
        };
        obstacles.push(NamedObstacle {
            name: format!("object_{k}"),
            shapes: vec![PlacedShape::new(
                shape,
                Isometry3::translation(x, y, shape.half_height()),
            )],
            manipulable: true,
            margin_m: 0.0,
        });
    }
    PlanningScene {
        obstacles,
        attached: None,
    }
}

fn benches(c: &mut Criterion) {
    let model = RobotModel::ur10e();
    let world = CollisionWorld::new(&cluttered_scene(), CollisionOptions::default());
    let tcp = Isometry3::from_parts(Vector3::new(0.6, 0.1, 0.2).into(), top_down(0.3));
    let seed = [std::f64::consts::PI, -1.9, 1.9, -1.57, -1.57, 0.0];
    let q = model
        .ik_nearest(&tcp, &seed, |q| world.is_free(&model, q))
        .expect("the benchmark pose is reachable and free");
    c.bench_function("collision_check_ur10e_16_bodies", |b| {
        b.iter(|| world.is_free(black_box(&model), black_box(&q)))
    });
    c.bench_function("ik_closed_form_ur10e_all_solutions", |b| {
        b.iter(|| model.ik_solutions(black_box(&tcp), black_box(&seed)))
    });
    c.bench_function("fk_ur10e_tool", |b| {
        b.iter(|| model.base_from_tool(black_box(&q)))
    });
}

criterion_group!(kinematics, benches);
criterion_main!(kinematics);
