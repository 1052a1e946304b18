//! The perception tools on simulator scenes: the paper's experiments rendered by graspgraph-sim,
//! seen through the stand-in VLM's text answers, the parsers and the cloud pipeline.

use graspgraph_perception::{
    CaptureError, KnownBody, PerceptionError, PerceptionOptions, SimulatorVlm, Viewpoints, point,
    scan, visible_apriltags, vqa,
};
use graspgraph_sim::render::{RenderOptions, look_at, render};
use graspgraph_sim::scenario::Scenario;
use graspgraph_sim::world::World;
use graspgraph_types::{Frame, Intrinsics, Point3, VantagePoint};
use std::collections::HashMap;

/// The simulated camera over a trial's world, moved to vantage points by decree (the execution
/// layer's job in the real system).
struct SimViews {
    world: World,
    views: Vec<VantagePoint>,
    held: Option<String>,
    captures: u64,
}

impl SimViews {
    fn new(scenario: &str) -> Self {
        let trial = Scenario::embedded(scenario)
            .and_then(|s| s.nominal(0))
            .unwrap_or_else(|e| panic!("{scenario}: {e}"));
        Self {
            world: trial.world,
            views: trial.vantage_points,
            held: None,
            captures: 0,
        }
    }

    /// Node names of every body but the table.
    fn bodies(&self) -> Vec<String> {
        self.world.body_names()
    }

    /// Scans `targets` from every view with the stand-in VLM and the default options.
    fn scan(&mut self, targets: &[String]) -> graspgraph_perception::ScanReport {
        let mut vlm = self.vlm();
        scan(self, &mut vlm, targets, &[], &PerceptionOptions::default()).expect("scan")
    }

    /// The stand-in VLM with the bodies' aliases and categories.
    fn vlm(&self) -> SimulatorVlm {
        SimulatorVlm::new(
            self.world
                .bodies()
                .iter()
                .map(|b| {
                    let mut names = b.aliases.clone();
                    names.push(b.category.clone());
                    (b.name.clone(), names)
                })
                .collect::<HashMap<_, _>>(),
        )
    }
}

impl Viewpoints for SimViews {
    fn held_object(&self) -> Option<String> {
        self.held.clone()
    }

    fn vantage_points(&self) -> Vec<VantagePoint> {
        self.views.clone()
    }

    fn capture_at(&mut self, view: &VantagePoint) -> Result<Frame, CaptureError> {
        self.captures += 1;
        let options = RenderOptions {
            depth_noise_std_m: 0.0003,
            seed: self.captures,
            ..RenderOptions::default()
        };
        Ok(render(
            &self.world,
            &look_at(view.camera_position, view.look_at),
            &Intrinsics::small(),
            &options,
        ))
    }
}

fn error_m(world: &World, name: &str, position: [f64; 3]) -> f64 {
    let truth = world
        .centroid(name)
        .unwrap_or_else(|| panic!("{name} is in the world"));
    (Point3::from(position) - truth).norm()
}

#[test]
fn every_object_of_exp3a_is_localised_within_5_mm() {
    let mut views = SimViews::new("exp3a");
    let targets = views.bodies();
    let report = views.scan(&targets);
    assert!(
        report.not_seen.is_empty() && report.unlocated.is_empty(),
        "{report:?}"
    );
    assert_eq!(report.located.len(), targets.len());
    for found in &report.located {
        let error = error_m(&views.world, &found.name, found.position);
        assert!(error < 0.005, "{}: {:.1} mm off", found.name, error * 1e3);
    }
}

#[test]
fn objects_inside_a_closed_box_are_reported_not_seen() {
    let mut views = SimViews::new("exp3c");
    let hidden: Vec<String> = views
        .bodies()
        .into_iter()
        .filter(|b| {
            views
                .world
                .inside(b)
                .is_some_and(|c| views.world.is_closed(c))
        })
        .collect();
    assert!(
        !hidden.is_empty(),
        "exp3c starts with the toolbox closed over its contents"
    );
    let report = views.scan(&hidden);
    assert_eq!(report.not_seen, hidden);
    assert!(report.located.is_empty());
}

#[test]
fn camera_tools_refuse_while_holding_and_do_not_move() {
    let mut views = SimViews::new("exp3a");
    views.held = Some("orange".into());
    let mut vlm = views.vlm();
    let options = PerceptionOptions::default();
    let refused = [
        scan(&mut views, &mut vlm, &["apple".into()], &[], &options).err(),
        point(&mut views, &mut vlm, "a free spot on the table", &options).err(),
        vqa(&mut views, &mut vlm, "How many fruits are there?", &options).err(),
        visible_apriltags(&mut views).err(),
    ];
    for error in refused {
        let error = error.expect("refused");
        assert!(
            matches!(error, PerceptionError::CameraBlocked { .. }),
            "{error}"
        );
        assert!(error.to_string().contains("holding 'orange'"));
    }
    assert_eq!(views.captures, 0);
}

#[test]
fn a_free_spot_on_the_table_is_on_the_table_and_clear_of_objects() {
    let mut views = SimViews::new("exp3c");
    let mut vlm = views.vlm();
    let answer = point(
        &mut views,
        &mut vlm,
        "a free spot on the table",
        &PerceptionOptions::default(),
    )
    .expect("point");
    let table_z = views.world.table().height_m;
    assert!((answer.position[2] - table_z).abs() < 0.005, "{answer:?}");
    for body in views.bodies() {
        let c = views.world.centroid(&body).expect("placed");
        let gap = (c.x - answer.position[0]).hypot(c.y - answer.position[1]);
        assert!(gap > 0.08, "{answer:?} is {gap:.3} m from {body}");
    }
}

#[test]
fn vqa_counts_the_fruits_of_exp3a() {
    let mut views = SimViews::new("exp3a");
    let mut vlm = views.vlm();
    let fruits = views
        .world
        .bodies()
        .iter()
        .filter(|b| b.category == "fruit")
        .count();
    let answer = vqa(
        &mut views,
        &mut vlm,
        "How many fruits are on the table?",
        &PerceptionOptions::default(),
    )
    .expect("vqa");
    assert_eq!(answer, fruits.to_string());
}

/// Checks that exactly the uncovered tags of the world are reported, each over its body.
fn assert_uncovered_tags_seen(views: &mut SimViews, state: &str) {
    let sightings = visible_apriltags(views).expect("tags");
    let world = &views.world;
    let tagged: Vec<_> = world
        .bodies()
        .iter()
        .filter_map(|b| Some((b.name.clone(), b.apriltag?.id)))
        .collect();
    // A tag is visible when nothing rests on the body carrying it.
    let covered = |name: &str| {
        world.bodies().iter().any(|other| {
            matches!(world.support(&other.name), Some(graspgraph_types::Support::Body(b)) if b == name)
        })
    };
    let mut expected: Vec<u16> = tagged
        .iter()
        .filter(|(name, _)| !covered(name))
        .map(|(_, id)| *id)
        .collect();
    expected.sort_unstable();
    let seen: Vec<u16> = sightings.iter().map(|s| s.id as u16).collect();
    assert_eq!(seen, expected, "{state}");
    for s in &sightings {
        let (name, _) = tagged
            .iter()
            .find(|(_, id)| usize::from(*id) == s.id)
            .expect("a tagged body");
        let c = world.centroid(name).expect("placed");
        // The tag lies on the top face, centred over the centroid.
        assert!(
            (c.x - s.position[0]).hypot(c.y - s.position[1]) < 0.005,
            "{state}: {name}: {s:?}"
        );
        assert!(s.position[2] > c.z, "{state}: {name}: {s:?}");
    }
}

/// Takes `name` out of the world top-down and drops it over `xy`, as a pick and place would.
fn move_body(world: &mut World, name: &str, xy: [f64; 2]) {
    let c = world.centroid(name).expect("placed");
    let down = graspgraph_types::UnitQuaternion::from_axis_angle(
        &graspgraph_types::Vector3::x_axis(),
        std::f64::consts::PI,
    );
    let tool = |x: f64, y: f64, z: f64| {
        graspgraph_types::Isometry3::from_parts(
            graspgraph_types::Vector3::new(x, y, z).into(),
            down,
        )
    };
    world
        .grasp(
            &tool(c.x, c.y, c.z),
            &graspgraph_sim::world::Gripper::default(),
        )
        .expect("graspable");
    world.release(&tool(xy[0], xy[1], c.z + 0.1)).expect("held");
}

#[test]
fn exp2b_tags_are_found_with_ids_and_positions_and_covered_ones_are_not() {
    let mut views = SimViews::new("exp2b");
    assert_uncovered_tags_seen(&mut views, "the tower on base_1");
    // Midway through the puzzle: discs spread over the bases, then the small disc on the middle one.
    move_body(&mut views.world, "disc_1", [0.25, -0.65]);
    move_body(&mut views.world, "disc_2", [0.0, -0.65]);
    assert_uncovered_tags_seen(&mut views, "one disc per base");
    move_body(&mut views.world, "disc_1", [0.0, -0.65]);
    assert_uncovered_tags_seen(&mut views, "disc_1 on disc_2 on base_2");
}

/// `graspgraph bench paper --planner oracle --seed 7`, exp3c trial 19: the seed its layout was
/// drawn with (`bench::paper::trial_seed(7, "exp3c", 19)`).
const EXP3C_TRIAL_19_SEED: u64 = 1_439_797_588_592_098_708;

/// That trial's world, with the toolbox lid laid aside at `xy` (the temporary spot's
/// neighbourhood, near the table's edges), scanned for both lids.
fn scan_lids_with_toolbox_lid_at(xy: [f64; 2]) -> (SimViews, graspgraph_perception::ScanReport) {
    let trial = Scenario::embedded("exp3c")
        .and_then(|s| s.trial(0, EXP3C_TRIAL_19_SEED))
        .expect("exp3c lays out");
    let mut views = SimViews {
        world: trial.world,
        views: trial.vantage_points,
        held: None,
        captures: 0,
    };
    move_body(&mut views.world, "toolbox_lid", xy);
    let lids = ["toolbox_lid".to_string(), "food_items_box_lid".into()];
    let report = views.scan(&lids);
    assert_eq!(report.located.len(), 2, "{report:?}");
    (views, report)
}

#[test]
fn a_lid_over_the_table_edge_is_located_on_the_table_not_below_it() {
    // Both lids reach out of the top view and are seen in part. Reaching 8 cm past the table's
    // edge at y = -0.2 (the floor lies 0.75 m below), the toolbox lid was put 0.30 m under the
    // table; now its height is exact and its position within a few centimetres.
    let (mut views, report) = scan_lids_with_toolbox_lid_at([0.5, -0.25]);
    let table_z = views.world.table().height_m;
    for found in &report.located {
        let truth = views.world.centroid(&found.name).expect("placed");
        assert!(
            (found.position[2] - truth.z).abs() < 0.005
                && (found.position[0] - truth.x).hypot(found.position[1] - truth.y) < 0.03,
            "{}: {:?}, truth {truth:?}",
            found.name,
            found.position
        );
    }
    // Reaching 12 cm past the edge at x = 0.7, its knob and outer part out of every view,
    // it was put 0.59 m under the table (the benchmark's trial: 0.51 m). Now the estimate is the
    // seen part's centre: on the 0.34 × 0.26 m plate, between the table and the plate's top.
    let (_, report) = scan_lids_with_toolbox_lid_at([0.65, -0.45]);
    let found = report
        .located
        .iter()
        .find(|o| o.name == "toolbox_lid")
        .expect("located");
    let [x, y, z] = found.position;
    assert!(
        (x - 0.65).abs() < 0.17 && (y + 0.45).abs() < 0.13 && z > table_z && z < table_z + 0.012,
        "{found:?}"
    );
    // The plane is the table's, not the floor's, and nothing under it is kept.
    let frames: Vec<Frame> = views
        .views
        .clone()
        .iter()
        .map(|v| views.capture_at(v).expect("rendered"))
        .collect();
    let fused =
        graspgraph_perception::cloud::fuse_views(&frames, &Default::default()).expect("fused");
    assert!(
        (fused.plane.z_at(0.5, -0.25) - table_z).abs() < 0.003,
        "{:?}",
        fused.plane
    );
    assert!(
        fused
            .voxels
            .iter()
            .all(|v| fused.plane.distance(&v.centroid) > 0.0)
    );
}

/// Scans `targets` over `world` from `vantage_points` with the stand-in VLM the benchmark uses
/// (the bodies' aliases).
fn scan_world(
    world: World,
    vantage_points: Vec<VantagePoint>,
    targets: &[&str],
) -> (SimViews, graspgraph_perception::ScanReport) {
    let mut vlm = SimulatorVlm::new(world.aliases());
    let mut views = SimViews {
        world,
        views: vantage_points,
        held: None,
        captures: 0,
    };
    let targets: Vec<String> = targets.iter().map(|t| t.to_string()).collect();
    let report = scan(
        &mut views,
        &mut vlm,
        &targets,
        &[],
        &PerceptionOptions::default(),
    )
    .expect("scan");
    (views, report)
}

/// Checks that every target was located within `horizontal_m` of its true centroid across and
/// within `vertical_m` of it in height (and between its bottom and its top).
fn assert_located_within(
    views: &SimViews,
    report: &graspgraph_perception::ScanReport,
    targets: &[&str],
    horizontal_m: f64,
    vertical_m: f64,
) {
    for target in targets {
        let found = report
            .located
            .iter()
            .find(|o| o.name == *target)
            .unwrap_or_else(|| panic!("{target} not located: {report:?}"));
        let truth = views.world.centroid(target).expect("placed");
        let half_height = views.world.body(target).expect("a body").shape.height_m() / 2.0;
        let vertical_m = vertical_m.min(half_height);
        let [x, y, z] = found.position;
        let across = (x - truth.x).hypot(y - truth.y);
        assert!(
            across < horizontal_m && (z - truth.z).abs() < vertical_m,
            "{target}: at {:?}, {:.1} mm across and {:.1} mm in height from {truth:?}",
            found.position,
            across * 1e3,
            (z - truth.z) * 1e3
        );
    }
}

#[test]
fn each_disc_of_a_tower_of_hanoi_and_its_base_are_located() {
    // exp2b: three discs stacked on base_1, touching each other and the base: one cluster, claimed
    // by four nested boxes. disc_3, seen only as a ring around disc_2 and its wall, was unlocated,
    // disc_2 put 44 mm off and disc_1 14 mm; now each is within 1 mm across and 4 mm in height.
    let trial = Scenario::embedded("exp2b")
        .and_then(|s| s.trial(0, 1))
        .expect("exp2b lays out");
    let targets = ["base_1", "base_2", "base_3", "disc_1", "disc_2", "disc_3"];
    let (views, report) = scan_world(trial.world.clone(), trial.vantage_points.clone(), &targets);
    assert!(
        report.not_seen.is_empty() && report.unlocated.is_empty(),
        "{report:?}"
    );
    assert_located_within(&views, &report, &targets, 0.015, 0.006);
    // Midway through the puzzle: disc_1 on disc_2 on base_2, disc_3 alone on base_1.
    let mut world = trial.world;
    move_body(&mut world, "disc_1", [0.25, -0.65]);
    move_body(&mut world, "disc_2", [0.0, -0.65]);
    move_body(&mut world, "disc_1", [0.0, -0.65]);
    let (views, report) = scan_world(world, trial.vantage_points, &targets);
    assert_located_within(&views, &report, &targets, 0.015, 0.006);
}

#[test]
fn a_cube_on_a_cube_are_both_located() {
    // The boxes of two stacked cubes seen obliquely overlap without nesting. The sides of the
    // upper one were given to the lower one (voted out of its own box from above, at its
    // silhouette): the lower one was put 19 mm too high and the upper one 25 mm too low; now
    // both are within 2 mm.
    let trial = Scenario::embedded("exp2a")
        .and_then(|s| s.nominal(0))
        .expect("exp2a lays out");
    let white = trial.world.centroid("white_block").expect("placed");
    let world = moved(
        &trial.world,
        "red_block",
        [white.x, white.y],
        |w| matches!(w.support("red_block"), Some(graspgraph_types::Support::Body(b)) if b == "white_block"),
    );
    let targets = ["white_block", "red_block"];
    let (views, report) = scan_world(world, trial.vantage_points, &targets);
    assert_located_within(&views, &report, &targets, 0.015, 0.006);
}

/// `world` with `body` moved to `xy`, where `expected` must hold of the result.
fn moved(world: &World, body: &str, xy: [f64; 2], expected: impl Fn(&World) -> bool) -> World {
    let mut world = world.clone();
    move_body(&mut world, body, xy);
    assert!(
        expected(&world),
        "{body} at {xy:?}: {:?}",
        world.support(body)
    );
    world
}

#[test]
fn a_screwdriver_in_an_open_container_or_across_its_wall_is_located() {
    // exp1c's goal. Inside, its boxes nest in the container's and the walls rise beside it: it was
    // unlocated (ties), now 5 mm across. Across the wall it was put 82 mm off, now 3 mm.
    let trial = Scenario::embedded("exp1c")
        .and_then(|s| s.nominal(0))
        .expect("exp1c lays out");
    for (spot, inside) in [([0.28, -0.76], true), ([0.2, -0.7], false)] {
        let world = moved(&trial.world, "screwdriver", spot, |w| {
            w.inside("screwdriver").is_some() == inside
        });
        let targets = ["container", "screwdriver", "apple"];
        let (views, report) = scan_world(world, trial.vantage_points.clone(), &targets);
        assert_located_within(&views, &report, &targets, 0.01, 0.005);
    }
}

/// The range of `a · p` over the points `p` of the placed shapes (`a` a unit vector).
fn extent_along(
    shapes: &[graspgraph_types::PlacedShape],
    a: &graspgraph_types::Vector3,
) -> (f64, f64) {
    use graspgraph_types::{Shape, Vector3};
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in shapes {
        let centre = s.pose.translation.vector.dot(a);
        let axis = |v: Vector3| (s.pose.rotation * v).dot(a).abs();
        let reach = match s.shape {
            Shape::Box { half_extents } => {
                axis(Vector3::x()) * half_extents.x
                    + axis(Vector3::y()) * half_extents.y
                    + axis(Vector3::z()) * half_extents.z
            }
            Shape::Sphere { radius } => radius,
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let along = axis(Vector3::z());
                radius * (1.0 - along * along).max(0.0).sqrt() + half_height * along
            }
            Shape::Capsule {
                radius,
                half_height,
            } => radius + half_height * axis(Vector3::z()),
        };
        lo = lo.min(centre - reach);
        hi = hi.max(centre + reach);
    }
    (lo, hi)
}

/// Whether `point` lies in one of the shapes (boxes and upright cylinders: what a perceived scene
/// is made of), faces included (a point on the face two neighbouring boxes share lies in both).
fn inside_shapes(shapes: &[graspgraph_types::PlacedShape], point: &Point3) -> bool {
    shapes.iter().any(|s| {
        let local = s.pose.inverse_transform_point(point);
        match s.shape {
            graspgraph_types::Shape::Box { half_extents } => {
                (0..3).all(|i| local[i].abs() <= half_extents[i] + 1e-9)
            }
            graspgraph_types::Shape::Cylinder {
                radius,
                half_height,
            } => local.x.hypot(local.y) <= radius + 1e-9 && local.z.abs() <= half_height + 1e-9,
            graspgraph_types::Shape::Sphere { radius } => local.coords.norm() <= radius + 1e-9,
            graspgraph_types::Shape::Capsule { .. } => false,
        }
    })
}

#[test]
fn a_perceived_scene_holds_a_box_around_each_scanned_object_within_the_margin() {
    use graspgraph_perception::obstacles::{TABLE, UNEXPLAINED};
    use graspgraph_perception::{ObstacleConfig, PerceivedScene};
    let mut views = SimViews::new("exp3a");
    let targets = views.bodies();
    let report = views.scan(&targets);
    let config = ObstacleConfig::default();
    let scene = PerceivedScene::new(report.observation.clone().expect("observed"), &config);
    let scene = scene.planning_scene();
    let truth = views
        .world
        .planning_scene(&graspgraph_types::Isometry3::identity());
    for body in truth.obstacles.iter().filter(|o| o.name != "table") {
        let seen = scene
            .obstacles
            .iter()
            .find(|o| o.name == body.name)
            .unwrap_or_else(|| panic!("{} is in the perceived scene", body.name));
        assert_eq!(seen.margin_m, config.margin_m);
        // Along the perceived body's own axes (and up), the body lies within its shapes grown
        // by the margin, and they reach no further than the margin beyond it.
        let yaw = seen.shapes[0].pose.rotation;
        let axes = [
            yaw * graspgraph_types::Vector3::x(),
            yaw * graspgraph_types::Vector3::y(),
            graspgraph_types::Vector3::z(),
        ];
        // The simulator's round walls are octagons of boxes, whose corners reach past the circle
        // by 1/cos(22.5°) - 1 (8.2 %) of its radius: where no view saw a corner, the perceived
        // wall follows the circle.
        let octagon_overshoot = match views.world.body(&body.name).map(|b| b.shape) {
            Some(shape @ graspgraph_sim::body::BodyShape::Container { round: true, .. }) => {
                shape.footprint_half_m()[0] * (1.0 / (std::f64::consts::PI / 8.0).cos() - 1.0)
            }
            _ => 0.0,
        };
        // Unfinished: a sphere's side facing away from every view lies in the shadow of its top,
        // and is seen up to a third of its radius short (an exp3a apple: 11 mm), more than the
        // margin. Growing unseen sides until a view saw the space beyond free is the next step.
        let unseen_side = match views.world.body(&body.name).map(|b| b.shape) {
            Some(graspgraph_sim::body::BodyShape::Sphere { radius_m }) => radius_m / 3.0,
            _ => 0.0,
        };
        for (i, a) in axes.iter().enumerate() {
            let (true_lo, true_hi) = extent_along(&body.shapes, a);
            let (seen_lo, seen_hi) = extent_along(&seen.shapes, a);
            let m = config.margin_m.max(octagon_overshoot);
            let short = m.max(unseen_side);
            assert!(
                seen_lo - short <= true_lo && seen_hi + short >= true_hi,
                "{}: axis {i}: seen [{seen_lo:.3}, {seen_hi:.3}], truth [{true_lo:.3}, {true_hi:.3}]",
                body.name
            );
            assert!(
                true_lo - m <= seen_lo && true_hi + m >= seen_hi,
                "{}: axis {i} too loose: seen [{seen_lo:.3}, {seen_hi:.3}], truth [{true_lo:.3}, {true_hi:.3}]",
                body.name
            );
        }
    }
    // The open boxes keep their walls and an empty middle to put things in.
    for container in ["small_box", "large_box"] {
        let seen = scene
            .obstacles
            .iter()
            .find(|o| o.name == container)
            .expect("container");
        assert!(seen.shapes.len() > 4, "{container}: {:?}", seen.shapes);
        let c = views.world.centroid(container).expect("container");
        assert!(
            !inside_shapes(&seen.shapes, &Point3::new(c.x, c.y, 0.05)),
            "{container}: the middle is free"
        );
        let radius = views
            .world
            .body(container)
            .expect("body")
            .shape
            .footprint_half_m()[0];
        assert!(
            inside_shapes(&seen.shapes, &Point3::new(c.x + radius - 0.003, c.y, 0.06)),
            "{container}: a wall stands at its rim"
        );
    }
    assert!(scene.obstacles.iter().any(|o| o.name == TABLE));
    assert!(
        scene.obstacles.iter().all(|o| o.name != UNEXPLAINED),
        "everything the views showed is a scanned body"
    );
}

/// Regression: one look sees only part of the table, and the table's slab covered only that
/// part, so the arm's upper links were planned through the unseen table on the way to the next
/// vantage point.
#[test]
fn the_table_is_taken_to_reach_on_where_one_look_did_not_see() {
    use graspgraph_perception::cloud::CloudConfig;
    use graspgraph_perception::obstacles::TABLE;
    use graspgraph_perception::{ObstacleConfig, PerceivedScene, observe};
    let mut views = SimViews::new("exp1a");
    let view = views.vantage_points()[0].clone();
    let frame = views.capture_at(&view).expect("one look");
    let observation = observe(&[frame], Vec::new(), &CloudConfig::default()).expect("a plane");
    let scene = PerceivedScene::new(observation, &ObstacleConfig::default());
    let table = &scene
        .planning_scene()
        .obstacles
        .iter()
        .find(|o| o.name == TABLE)
        .expect("the table")
        .shapes;
    let truth = *views.world.table();
    let half = [truth.size_m[0] / 2.0, truth.size_m[1] / 2.0];
    for (sx, sy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
        let corner = Point3::new(
            truth.centre_xy[0] + sx * (half[0] - 0.05),
            truth.centre_xy[1] + sy * (half[1] - 0.05),
            truth.height_m - 0.01,
        );
        assert!(
            inside_shapes(table, &corner),
            "{corner:?} lies in the table"
        );
    }
}

#[test]
fn depth_no_scanned_body_explains_is_occupied_until_the_graph_names_it() {
    use graspgraph_perception::obstacles::UNEXPLAINED;
    use graspgraph_perception::{ObstacleConfig, PerceivedScene};
    let mut views = SimViews::new("exp3a");
    // The orange is not asked for: as an object the scene graph does not hold.
    let targets: Vec<String> = views
        .bodies()
        .into_iter()
        .filter(|b| b != "orange")
        .collect();
    let report = views.scan(&targets);
    let mut perceived = PerceivedScene::new(
        report.observation.clone().expect("observed"),
        &ObstacleConfig::default(),
    );
    let orange = views.world.centroid("orange").expect("orange");
    let voxels = |scene: &PerceivedScene| {
        scene
            .planning_scene()
            .obstacles
            .iter()
            .find(|o| o.name == UNEXPLAINED)
            .map(|o| o.shapes.clone())
            .unwrap_or_default()
    };
    let occupied = voxels(&perceived);
    assert!(
        inside_shapes(&occupied, &orange),
        "the orange's centre is occupied"
    );
    let top = Point3::new(orange.x, orange.y, orange.z + 0.03);
    assert!(inside_shapes(&occupied, &top), "up to its top");
    assert!(
        !inside_shapes(&occupied, &Point3::new(orange.x, orange.y, orange.z + 0.08)),
        "not far above it"
    );
    // Sideways the columns reach half a voxel beyond the surface seen, not out to the edges of
    // the grid's squares: the orange rests on the table, so its radius is its centre's height.
    let reach =
        orange.z + graspgraph_perception::cloud::CloudConfig::default().voxel_m / 2.0 + 0.001;
    for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
        let beside = Point3::new(orange.x + dx * reach, orange.y + dy * reach, orange.z);
        assert!(!inside_shapes(&occupied, &beside), "{beside:?} is free");
    }
    // Once the scene graph knows an orange there, the depth is the orange.
    perceived.resolve(&[KnownBody::new(
        "orange",
        [orange.x, orange.y, orange.z],
        None,
    )]);
    let scene = perceived.planning_scene();
    let body = scene
        .obstacles
        .iter()
        .find(|o| o.name == "orange")
        .expect("named");
    assert!(inside_shapes(&body.shapes, &orange));
    assert!(!inside_shapes(&voxels(&perceived), &orange));
}

#[test]
fn a_box_named_from_depth_keeps_its_walls_beside_what_the_graph_puts_in_it() {
    use graspgraph_perception::{ObstacleConfig, PerceivedScene};
    // exp3b: the lemon lies in the open toolbox, 2 cm from its wall; neither is scanned, so both
    // are depth that the scene graph names.
    let mut views = SimViews::new("exp3b");
    let targets: Vec<String> = views
        .bodies()
        .into_iter()
        .filter(|b| b != "toolbox" && b != "lemon")
        .collect();
    let report = views.scan(&targets);
    let mut perceived = PerceivedScene::new(
        report.observation.clone().expect("observed"),
        &ObstacleConfig::default(),
    );
    let at = |name: &str| {
        let c = views.world.centroid(name).expect("body");
        [c.x, c.y, c.z]
    };
    perceived.resolve(&[
        KnownBody::new("toolbox", at("toolbox"), None),
        KnownBody::new("lemon", at("lemon"), Some("toolbox")),
    ]);
    let scene = perceived.planning_scene();
    let shapes = |name: &str| {
        scene
            .obstacles
            .iter()
            .find(|o| o.name == name)
            .unwrap_or_else(|| panic!("{name} is named"))
            .shapes
            .clone()
    };
    let (toolbox, lemon) = (shapes("toolbox"), shapes("lemon"));
    let [lx, ly, lz] = at("lemon");
    let rim = at("toolbox")[0]
        + views
            .world
            .body("toolbox")
            .expect("body")
            .shape
            .footprint_half_m()[0];
    // The wall the lemon lies against, at the lemon's side, half-way up the box.
    let wall = Point3::new(rim - 0.003, ly, 0.06);
    assert!(inside_shapes(&toolbox, &wall), "the wall stays the box's");
    assert!(
        !inside_shapes(&lemon, &wall),
        "the lemon does not reach into the wall"
    );
    assert!(
        inside_shapes(&lemon, &Point3::new(lx, ly, lz)),
        "the lemon is where it lies"
    );
    assert!(
        !inside_shapes(&toolbox, &Point3::new(lx, ly, lz)),
        "the box's middle is free of the lemon"
    );
}

/// The readers of VLM answers in each coordinate profile, and the stand-in VLM's readers of
/// requests, fuzzed (`graspgraph_fuzz`); `./dev fuzz` runs each a million times.
mod fuzz {
    use super::*;
    use graspgraph_fuzz::{Target, text};
    use graspgraph_perception::parse::{ParseError, parse_boxes, parse_point, parse_presence};
    use graspgraph_perception::{ModelProfile, Vlm, VlmQuery};

    /// Answers as models write them.
    const ANSWERS: [&str; 12] = [
        "1",
        "Yes, there is a lemon on the left.",
        "```\n0\n```",
        "Sure! Here are the boxes:\n```json\n[\n  {\"bbox_2d\": [120, 300, 80, 200], \"label\": \"apple\"},\n  {\"bbox_2d\": [\"500\", 40, 560, 90], \"label\": \"lemon\"},\n  {\"bbox_2d\": [700, 700, 7",
        "[{\"bbox_2d\": [0, 0, 1000, 500], \"label\": \"table\"}, {\"bbox\": [10, 20, 30, 40]}]",
        "{\"box_2d\": [1, 2, 3, 4], \"label\": \"cup\"} and {\"box\": [5, 5, 5, 9]}",
        "<points x1=\"412\" y1=\"300\" alt=\"free spot\">free spot</points>",
        "<point x='10.5' y=20>lemon</point>",
        "<points 120 340>lemon</points>",
        "```json\n{\"point_2d\": [77, 88], \"label\": \"spot\"}\n```",
        "The point is at (640, 480).",
        "I cannot see any of those objects.",
    ];
    const WORDS: [&str; 10] = [
        "\"bbox_2d\": ",
        "\"point_2d\": ",
        "\"label\": \"x\"",
        "<points x1=\"",
        "\" y1=\"",
        "</points>",
        "yes",
        "no",
        "[1, 2, 3, 4]",
        "(5, 6)",
    ];

    fn profiles() -> [ModelProfile; 3] {
        [
            ModelProfile::qwen2_5_vl(),
            ModelProfile::qwen2_vl(),
            ModelProfile::qwen3_vl(),
        ]
    }

    /// Image sizes: the Zivid's, the small camera's, degenerate ones.
    const SIZES: [(u32, u32); 5] = [(1944, 1200), (486, 300), (1, 1), (0, 0), (u32::MAX, 7)];

    /// An error quotes the answer shortened: a huge answer does not make a huge message.
    fn assert_short(error: &ParseError) {
        assert!(error.to_string().chars().count() <= 400, "{error}");
    }

    /// Every reader of VLM answers on the same inputs, in each profile, for the Zivid's image and
    /// one more size (picked by the answer's length): never a panic; boxes are finite,
    /// non-empty and inside the image; a point is a pixel of it.
    fn check_answer(answer: &str) {
        if let Err(error) = parse_presence(answer) {
            assert_short(&error);
        }
        let sizes = [SIZES[0], SIZES[1 + answer.len() % (SIZES.len() - 1)]];
        for profile in profiles() {
            for (width, height) in sizes {
                let (w, h) = (f64::from(width), f64::from(height));
                match parse_boxes(answer, &profile, width, height) {
                    Ok(boxes) => {
                        assert!(!boxes.is_empty());
                        for b in &boxes {
                            let [x0, y0, x1, y1] = b.bbox_px;
                            assert!(b.bbox_px.iter().all(|v| v.is_finite()), "{b:?}");
                            assert!(0.0 <= x0 && x0 < x1 && x1 <= w, "{b:?} in {width}x{height}");
                            assert!(0.0 <= y0 && y0 < y1 && y1 <= h, "{b:?} in {width}x{height}");
                        }
                    }
                    Err(error) => assert_short(&error),
                }
                match parse_point(answer, &profile, width, height) {
                    Ok([u, v]) => {
                        assert!(u.is_finite() && v.is_finite());
                        assert!((0.0..=(w - 1.0).max(0.0)).contains(&u), "{u} in {width}");
                        assert!((0.0..=(h - 1.0).max(0.0)).contains(&v), "{v} in {height}");
                    }
                    Err(error) => assert_short(&error),
                }
            }
        }
    }

    #[test]
    fn vlm_answers() {
        Target::new("vlm_answers", env!("CARGO_MANIFEST_DIR"))
            .seeds(ANSWERS)
            .words(WORDS)
            .cases(600)
            .run(|input| check_answer(&text(input)));
    }

    /// A small frame of exp3a seen from above, with ground truth, for the stand-in VLM.
    fn small_frame() -> (SimulatorVlm, Frame) {
        let views = SimViews::new("exp3a");
        let intrinsics = Intrinsics {
            width: 162,
            height: 100,
            fx: 115.8,
            fy: 115.8,
            cx: 81.0,
            cy: 50.0,
            distortion: [0.0; 5],
        };
        let top = &views.views[0];
        let frame = render(
            &views.world,
            &look_at(top.camera_position, top.look_at),
            &intrinsics,
            &RenderOptions::default(),
        );
        (views.vlm(), frame)
    }

    /// The stand-in VLM reads the text of every query a model may send it (object names,
    /// point requests, questions): never a panic, and its answers read back through the
    /// parsers of a real model's answers (binary presence, boxes or none, a point in the image
    /// or "I cannot tell").
    #[test]
    fn simulator_vlm_requests() {
        let (vlm, frame) = small_frame();
        let (width, height) = (frame.depth.width, frame.depth.height);
        Target::new("simulator_vlm_requests", env!("CARGO_MANIFEST_DIR"))
            .seeds([
                "orange",
                "a free spot between the apple and the lemon",
                "the free spot next to the apple, the orange and the peach",
                "an empty space inside the large box with room for the orange",
                "the knob on the lid of the small box",
                "on top of the small_box",
                "How many fruits are on the table?",
                "What colour is the lemon?",
                "Is there a garlic?",
                "List the objects you see.",
            ])
            .words([
                "between ",
                " and ",
                "near ",
                "room for ",
                "inside ",
                "knob ",
                "on top of ",
            ])
            .max_len(4096)
            .cases(300)
            .run(|input| {
                let text = text(input).into_owned();
                let mut vlm = vlm.clone();
                let profile = vlm.profile().clone();
                let ask = |vlm: &mut SimulatorVlm, query: VlmQuery| {
                    vlm.ask(&query, &frame).expect("a frame with ground truth")
                };
                let presence = ask(
                    &mut vlm,
                    VlmQuery::Presence {
                        object: text.clone(),
                    },
                );
                assert!(parse_presence(&presence).is_ok(), "{presence}");
                let objects: Vec<String> = text.split(',').map(str::to_owned).collect();
                let boxes = ask(&mut vlm, VlmQuery::Boxes { objects });
                match parse_boxes(&boxes, &profile, width, height) {
                    Ok(_) | Err(ParseError::NoBoxes { .. }) => {}
                    Err(other) => panic!("{boxes}: {other}"),
                }
                let point = ask(
                    &mut vlm,
                    VlmQuery::Point {
                        request: text.clone(),
                    },
                );
                if point != "I cannot tell where that is." {
                    let pixel = parse_point(&point, &profile, width, height);
                    assert!(pixel.is_ok(), "{point}: {pixel:?}");
                }
                let _ = ask(&mut vlm, VlmQuery::Vqa { question: text });
            });
    }
}
