//! The motion-planning benchmark: seeded tabletop pick-and-place problems in clutter.
//!
//! Each problem is a table with 10–20 boxes and cylinders in front of the UR10e, a start
//! configuration, an object to pick and a place target (a free spot on the table, or the top
//! of another box). A tenth of the problems pack 2–4 objects within 1.5–3 cm of the one to pick
//! (narrow gaps); another tenth start near joint limits: wrist 3 within 0.3 rad of ±360°,
//! wrist 1 a full turn round, the elbow bent to 2.3–2.8 rad (its limit is π).
//!
//! Every problem is checked when the set is made: its goals (pre-grasp, grasp, lift, above the
//! release, release, retreat) must be reachable and collision-free, proven by planning it once
//! with a large budget and another seed; a candidate whose goals fail is replaced by a fresh
//! one. All problems of the set are then counted. One measurement is the planning of the pick
//! and of the place (with the object held as planned), time parameterisation included, on one
//! thread.

use graspgraph_execution::{
    CollisionOptions, CollisionWorld, Executor, JointVector, MotionError, ObstacleMode, PathError,
    PlaceTarget, RobotModel, scene_after_grasp,
};
use graspgraph_types::{
    Isometry3, NamedObstacle, PlacedShape, PlanningScene, Point3, Shape, Trajectory, Vector3,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::f64::consts::PI;
use std::time::Instant;

/// Number of problems in the standard set.
pub const PROBLEMS: usize = 500;
/// Seed of the standard set.
pub const SEED: u64 = 20_250_101;

/// Kind of a benchmark problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProblemKind {
    /// Plain clutter.
    Clutter,
    /// Objects packed closely around the one to pick.
    NarrowGap,
    /// The start has joints close to their limits.
    NearJointLimit,
}

/// One pick-and-place planning problem.
#[derive(Debug, Clone)]
pub struct MotionProblem {
    /// Index in the set.
    pub index: usize,
    /// Its kind.
    pub kind: ProblemKind,
    /// Table and clutter.
    pub scene: PlanningScene,
    /// Start joint positions.
    pub start: JointVector,
    /// Name of the object to pick.
    pub object: String,
    /// Its centroid.
    pub centroid: Point3,
    /// Where to put it.
    pub target: PlaceTarget,
    /// Candidates drawn for this index and replaced because their goals were not all reachable
    /// and collision-free.
    pub rejected_candidates: usize,
}

/// Plan-time statistics, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanMs {
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

/// The benchmark's result, serialised as the one JSON object `--json` prints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionReport {
    /// Problems run.
    pub problems: usize,
    /// Fraction solved.
    pub success_rate: f64,
    /// Planning plus time parameterisation per problem.
    pub plan_ms: PlanMs,
    /// Threads used.
    pub threads: usize,
}

/// Outcome of one problem.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Solved or why not.
    pub result: Result<(), MotionError>,
    /// Wall time of planning and parameterisation, milliseconds.
    pub plan_ms: f64,
    /// The planned trajectories, when solved.
    pub trajectories: Vec<Trajectory>,
}

/// The start pose family: gripper down over the table in front of the robot (+x).
const READY: JointVector = [PI, -1.9, 1.9, -1.57, -1.57, 0.0];
const TABLE_TOP_Z: f64 = 0.0;

/// The standard problem set, generated for the UR10e.
pub fn standard_problems() -> Vec<MotionProblem> {
    problems(PROBLEMS, SEED)
}

/// `count` problems from `seed`, each checked solvable as the module doc describes.
pub fn problems(count: usize, seed: u64) -> Vec<MotionProblem> {
    let mut witness = Executor::new(RobotModel::ur10e());
    witness.config.planner.max_iterations = 20_000;
    witness.config.planner.seed = seed ^ 0xabcdef;
    (0..count)
        .map(|index| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(index as u64 * 7919));
            let kind = match index % 10 {
                3 => ProblemKind::NarrowGap,
                7 => ProblemKind::NearJointLimit,
                _ => ProblemKind::Clutter,
            };
            let mut rejected = 0;
            loop {
                if let Some(p) = candidate(&mut rng, index, kind)
                    && goals_reachable(&witness, &p)
                {
                    break MotionProblem {
                        rejected_candidates: rejected,
                        ..p
                    };
                }
                rejected += 1;
            }
        })
        .collect()
}

/// The benchmark's figures for `problems`, every body an obstacle (what `--json` prints).
pub fn measure(problems: &[MotionProblem]) -> MotionReport {
    report(&run(&executor(ObstacleMode::AllBodies), problems))
}

/// Plans every problem with `executor`, timing each.
pub fn run(executor: &Executor, problems: &[MotionProblem]) -> Vec<Outcome> {
    problems.iter().map(|p| solve(executor, p)).collect()
}

/// Plans one problem: the pick, then the place from the lifted pose with the object held.
pub fn solve(executor: &Executor, p: &MotionProblem) -> Outcome {
    let t0 = Instant::now();
    let result = (|| {
        let pick = executor.plan_pick(&p.scene, &p.start, &p.object, &p.centroid)?;
        let held = scene_after_grasp(&p.scene, &p.object, &pick.base_from_tool_grasp);
        let place = executor.plan_place(&held, &pick.lifted, &p.target)?;
        Ok(vec![
            pick.approach,
            pick.descend,
            pick.lift,
            place.approach,
            place.descend,
            place.retreat,
        ])
    })();
    let plan_ms = t0.elapsed().as_secs_f64() * 1e3;
    match result {
        Ok(trajectories) => Outcome {
            result: Ok(()),
            plan_ms,
            trajectories,
        },
        Err(e) => Outcome {
            result: Err(e),
            plan_ms,
            trajectories: Vec::new(),
        },
    }
}

/// The report of a run.
pub fn report(outcomes: &[Outcome]) -> MotionReport {
    let mut ms: Vec<f64> = outcomes.iter().map(|o| o.plan_ms).collect();
    ms.sort_by(f64::total_cmp);
    let at = |q: f64| {
        if ms.is_empty() {
            0.0
        } else {
            ms[((ms.len() - 1) as f64 * q).round() as usize]
        }
    };
    let solved = outcomes.iter().filter(|o| o.result.is_ok()).count();
    MotionReport {
        problems: outcomes.len(),
        success_rate: if outcomes.is_empty() {
            0.0
        } else {
            solved as f64 / outcomes.len() as f64
        },
        plan_ms: PlanMs {
            median: at(0.5),
            p95: at(0.95),
            max: ms.last().copied().unwrap_or(0.0),
        },
        threads: 1,
    }
}

/// Fraction of solved problems whose trajectories, planned in the paper's static mode (ignoring
/// manipulable bodies), pass through a body of the clutter, checked at every sample.
pub fn static_mode_collision_rate(problems: &[MotionProblem], outcomes: &[Outcome]) -> f64 {
    let model = RobotModel::ur10e();
    let solved: Vec<_> = problems
        .iter()
        .zip(outcomes)
        .filter(|(_, o)| o.result.is_ok())
        .collect();
    let colliding = solved
        .iter()
        .filter(|(p, o)| {
            // The picked object is allowed near the fingers; every other body must stay clear.
            let world = CollisionWorld::new(
                &p.scene,
                CollisionOptions {
                    margin_m: 0.0,
                    ignore: Some(p.object.clone()),
                    ..Default::default()
                },
            );
            o.trajectories.iter().flat_map(|t| &t.points).any(|pt| {
                let q: JointVector = std::array::from_fn(|j| pt.positions[j]);
                !world.is_free(&model, &q)
            })
        })
        .count();
    if solved.is_empty() {
        0.0
    } else {
        colliding as f64 / solved.len() as f64
    }
}

/// The executor the benchmark measures: default settings, every body an obstacle.
pub fn executor(mode: ObstacleMode) -> Executor {
    let mut e = Executor::new(RobotModel::ur10e());
    e.config.collision.mode = mode;
    e
}

/// Human-readable summary lines of a run in both obstacle modes.
pub fn summary(problems: &[MotionProblem]) -> Vec<String> {
    let all = run(&executor(ObstacleMode::AllBodies), problems);
    let r = report(&all);
    let rejected: usize = problems.iter().map(|p| p.rejected_candidates).sum();
    let mut lines = vec![
        format!(
            "motion: {} problems, success {:.2} %, plan ms median {:.3} p95 {:.3} max {:.3}, 1 thread",
            r.problems,
            100.0 * r.success_rate,
            r.plan_ms.median,
            r.plan_ms.p95,
            r.plan_ms.max
        ),
        format!(
            "  {rejected} candidate problems were replaced at generation (goals unreachable or in collision)"
        ),
    ];
    for (kind, label) in [
        (ProblemKind::Clutter, "clutter"),
        (ProblemKind::NarrowGap, "narrow gap"),
        (ProblemKind::NearJointLimit, "near joint limit"),
    ] {
        let of_kind: Vec<Outcome> = problems
            .iter()
            .zip(&all)
            .filter(|(p, _)| p.kind == kind)
            .map(|(_, o)| o.clone())
            .collect();
        let k = report(&of_kind);
        lines.push(format!(
            "  {label}: {} problems, success {:.2} %, median {:.3} ms",
            k.problems,
            100.0 * k.success_rate,
            k.plan_ms.median
        ));
    }
    for (p, o) in problems.iter().zip(&all) {
        if let Err(e) = &o.result {
            lines.push(format!("  problem {} ({:?}) failed: {e}", p.index, p.kind));
        }
    }
    let stat = run(&executor(ObstacleMode::StaticOnly), problems);
    let s = report(&stat);
    lines.push(format!(
        "static mode (manipulable bodies ignored, as in the paper): success {:.2} %, median {:.3} ms; {:.1} % of its plans pass through clutter",
        100.0 * s.success_rate,
        s.plan_ms.median,
        100.0 * static_mode_collision_rate(problems, &stat)
    ));
    lines
}

/// Goals reachable and collision-free: the witness planner solves the problem, or fails only in
/// its path search after every goal was found free.
fn goals_reachable(witness: &Executor, p: &MotionProblem) -> bool {
    let Ok(pick) = witness.plan_pick(&p.scene, &p.start, &p.object, &p.centroid) else {
        return false;
    };
    let held = scene_after_grasp(&p.scene, &p.object, &pick.base_from_tool_grasp);
    matches!(
        witness.plan_place(&held, &pick.lifted, &p.target),
        Ok(_)
            | Err(MotionError::NoPath {
                reason: PathError::Budget { .. },
                ..
            })
    )
}

/// An upright body with its footprint radius.
struct Placed {
    body: NamedObstacle,
    x: f64,
    y: f64,
    radius: f64,
    top: f64,
    half_min: f64,
    is_box: bool,
}

fn random_body(rng: &mut ChaCha8Rng, name: String, x: f64, y: f64) -> Placed {
    let yaw = rng.random_range(-PI..PI);
    if rng.random_bool(0.55) {
        let h = Vector3::new(
            rng.random_range(0.015..0.05),
            rng.random_range(0.015..0.05),
            rng.random_range(0.02..0.08),
        );
        let pose = Isometry3::new(Vector3::new(x, y, TABLE_TOP_Z + h.z), Vector3::z() * yaw);
        Placed {
            body: NamedObstacle {
                name,
                shapes: vec![PlacedShape::new(Shape::Box { half_extents: h }, pose)],
                manipulable: true,
                margin_m: 0.0,
            },
            x,
            y,
            radius: h.x.hypot(h.y),
            top: TABLE_TOP_Z + 2.0 * h.z,
            half_min: h.x.min(h.y),
            is_box: true,
        }
    } else {
        let r = rng.random_range(0.02..0.045);
        let hh = rng.random_range(0.025..0.09);
        let pose = Isometry3::translation(x, y, TABLE_TOP_Z + hh);
        Placed {
            body: NamedObstacle {
                name,
                shapes: vec![PlacedShape::new(
                    Shape::Cylinder {
                        radius: r,
                        half_height: hh,
                    },
                    pose,
                )],
                manipulable: true,
                margin_m: 0.0,
            },
            x,
            y,
            radius: r,
            top: TABLE_TOP_Z + 2.0 * hh,
            half_min: r,
            is_box: false,
        }
    }
}

fn region_point(rng: &mut ChaCha8Rng) -> (f64, f64) {
    (rng.random_range(0.4..1.0), rng.random_range(-0.55..0.55))
}

fn fits(placed: &[Placed], x: f64, y: f64, radius: f64, gap: f64) -> bool {
    placed
        .iter()
        .all(|p| (p.x - x).hypot(p.y - y) >= p.radius + radius + gap)
}

fn candidate(rng: &mut ChaCha8Rng, index: usize, kind: ProblemKind) -> Option<MotionProblem> {
    let n = rng.random_range(10..=20usize);
    let mut placed: Vec<Placed> = Vec::new();
    // The object to pick first, then (narrow gap) its close neighbours, then the clutter.
    let (x, y) = region_point(rng);
    placed.push(random_body(rng, "target_object".into(), x, y));
    if kind == ProblemKind::NarrowGap {
        let neighbours = rng.random_range(2..=4);
        for k in 0..200 {
            if placed.len() > neighbours {
                break;
            }
            let angle = rng.random_range(-PI..PI);
            let body = random_body(rng, format!("neighbour_{k}"), 0.0, 0.0);
            let gap = rng.random_range(0.015..0.03);
            let d = placed[0].radius + body.radius + gap;
            let (nx, ny) = (placed[0].x + d * angle.cos(), placed[0].y + d * angle.sin());
            if fits(&placed[1..], nx, ny, body.radius, 0.01) {
                placed.push(random_body_at(body, nx, ny));
            }
        }
    }
    let mut tries = 0;
    while placed.len() < n && tries < 2000 {
        tries += 1;
        let (x, y) = region_point(rng);
        let body = random_body(rng, format!("object_{}", placed.len()), x, y);
        if fits(&placed, x, y, body.radius, 0.02) {
            placed.push(body);
        }
    }
    if placed.len() < 10 {
        return None;
    }
    let held_radius = placed[0].radius;
    let held_height = placed[0].top - TABLE_TOP_Z;
    // A place target: the top of another box (one problem in four), or a free table spot.
    let onto = rng.random_bool(0.25).then(|| {
        placed[1..]
            .iter()
            .filter(|p| p.is_box && p.half_min >= 0.03 && p.top + held_height < 0.3)
            .map(|p| (p.body.name.clone(), p.x, p.y))
            .next()
    });
    let target = match onto.flatten() {
        Some((name, x, y)) => PlaceTarget {
            point: Point3::new(x, y, 0.0),
            onto: Some(name),
        },
        None => {
            let mut spot = None;
            for _ in 0..500 {
                let (x, y) = region_point(rng);
                if fits(&placed[1..], x, y, held_radius, 0.03) {
                    spot = Some((x, y));
                    break;
                }
            }
            let (x, y) = spot?;
            PlaceTarget {
                point: Point3::new(x, y, 0.0),
                onto: None,
            }
        }
    };
    let mut obstacles = vec![NamedObstacle {
        name: "table".into(),
        shapes: vec![PlacedShape::new(
            Shape::Box {
                half_extents: Vector3::new(0.9, 1.2, 0.02),
            },
            Isometry3::translation(0.5, 0.0, TABLE_TOP_Z - 0.02),
        )],
        manipulable: false,
        margin_m: 0.0,
    }];
    let centroid = placed[0].body.shapes[0].pose.translation.vector;
    obstacles.extend(placed.into_iter().map(|p| p.body));
    let scene = PlanningScene {
        obstacles,
        attached: None,
    };
    let start = start_configuration(rng, kind, &scene)?;
    Some(MotionProblem {
        index,
        kind,
        scene,
        start,
        object: "target_object".into(),
        centroid: centroid.into(),
        target,
        rejected_candidates: 0,
    })
}

fn random_body_at(mut body: Placed, x: f64, y: f64) -> Placed {
    for s in &mut body.body.shapes {
        s.pose.translation.x = x;
        s.pose.translation.y = y;
    }
    body.x = x;
    body.y = y;
    body
}

fn start_configuration(
    rng: &mut ChaCha8Rng,
    kind: ProblemKind,
    scene: &PlanningScene,
) -> Option<JointVector> {
    let model = RobotModel::ur10e();
    let world = CollisionWorld::new(scene, CollisionOptions::default());
    for _ in 0..100 {
        let mut q: JointVector = std::array::from_fn(|j| READY[j] + rng.random_range(-0.3..0.3));
        if kind == ProblemKind::NearJointLimit {
            // Wrists one turn round, within 0.3 rad of ±2π; elbow bent towards π.
            let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            q[5] = sign * (2.0 * PI - rng.random_range(0.02..0.3));
            q[3] += 2.0 * PI;
            q[3] = q[3].min(2.0 * PI - 0.02);
            q[2] = rng.random_range(2.3..2.8);
            q[1] = rng.random_range(-2.6..-2.1);
        }
        if world.is_free(&model, &q) {
            return Some(q);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn problems_are_deterministic_and_varied() {
        let a = problems(6, 1);
        let b = problems(6, 1);
        assert_eq!(a.len(), 6);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.start, y.start);
            assert_eq!(x.scene, y.scene);
            let objects = x.scene.obstacles.len() - 1;
            assert!((10..=20).contains(&objects), "{objects} objects");
        }
        assert_eq!(a[3].kind, ProblemKind::NarrowGap);
    }

    #[test]
    fn report_counts_and_orders() {
        let outcome = |ok: bool, ms: f64| Outcome {
            result: if ok {
                Ok(())
            } else {
                Err(MotionError::NotHolding)
            },
            plan_ms: ms,
            trajectories: Vec::new(),
        };
        let r = report(&[
            outcome(true, 3.0),
            outcome(false, 1.0),
            outcome(true, 2.0),
            outcome(true, 10.0),
        ]);
        assert_eq!(r.problems, 4);
        assert!((r.success_rate - 0.75).abs() < 1e-12);
        assert_eq!(r.plan_ms.max, 10.0);
        let json = serde_json::to_string(&r).expect("plain numbers serialise");
        assert!(
            json.starts_with("{\"problems\":4,\"success_rate\":0.75,\"plan_ms\":{\"median\":"),
            "{json}"
        );
        assert!(json.ends_with(",\"threads\":1}"), "{json}");
    }

    #[test]
    fn a_few_problems_are_solved_with_collision_free_trajectories() {
        let set = problems(3, 5);
        let exec = executor(ObstacleMode::AllBodies);
        let out = run(&exec, &set);
        let solved = out.iter().filter(|o| o.result.is_ok()).count();
        assert!(
            solved >= 2,
            "{:?}",
            out.iter().map(|o| &o.result).collect::<Vec<_>>()
        );
        for (p, o) in set.iter().zip(&out) {
            for t in o.trajectories.iter().take(1) {
                // The approach keeps clear of everything, the object to pick included.
                let world = CollisionWorld::new(
                    &p.scene,
                    CollisionOptions {
                        margin_m: 0.0,
                        ..Default::default()
                    },
                );
                let model = RobotModel::ur10e();
                for pt in &t.points {
                    let q: JointVector = std::array::from_fn(|j| pt.positions[j]);
                    assert!(world.is_free(&model, &q));
                }
            }
        }
    }
}
