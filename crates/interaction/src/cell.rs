//! The robot cell: the arm with its wrist camera, the execution layer's primitives, the
//! vantage points of a scan, and what the motion planner avoids. It is what the perception layer
//! sees as [`Viewpoints`].
//!
//! The planner's obstacles come from the camera ([`Obstacles::Perceived`], what a real robot
//! has) or from the robot's own world model (a simulator's ground truth). Perceived: before the
//! arm first moves the cell looks from where it stands, before the first pick or place it looks
//! from every vantage point too (unless a scan has); until the whole table has been seen, each
//! view a scan or that survey captures joins the scene the next move is planned in, and the
//! space no view has looked at is occupied but for where the arm stands; every scan replaces
//! what it saw ([`RobotCell::observe`]); bodies the scene graph knows name the depth at their
//! coordinates ([`RobotCell::know`]); a picked body travels with the hand and a placed one
//! rests where the robot reported it. A simulator can instead be asked for its ground truth.
//!
//! The run's stop request ([`RobotCell::set_stop`]) is checked before every motion (a pick, a
//! place, each move to a vantage point, a survey's included): once it is raised no motion starts.
//! A primitive already under way runs to its end — on the simulator a pick's approach, descent,
//! grasp and lift, a place's approach, descent, release and retreat — so that the arm stops in a
//! state the scene graph can record, not half-way down to an object.

use graspgraph_execution::{Executor, MotionError, ObstacleMode, PlaceTarget, Point3};
use graspgraph_perception::cloud::CloudConfig;
use graspgraph_perception::{
    CaptureError, KnownBody, Observation, ObstacleConfig, PerceivedScene, PerceptionError,
    ScanReport, UNSEEN, Viewpoints, observe,
};
use graspgraph_providers::Stop;
use graspgraph_types::{
    Frame, GraspReport, PlanningScene, ReleaseReport, Robot, VantagePoint, WristCamera,
};

/// A robot with a wrist camera: what the interaction layer drives. The simulator is the first
/// backend; a real arm implements the same two traits.
pub trait RobotBackend: Robot + WristCamera + Send {
    /// The backend as `Any`, so the code that built it (a benchmark reading the simulator's
    /// ground truth) can get its concrete type back.
    fn as_any(&self) -> &dyn std::any::Any;
}

impl<T: Robot + WristCamera + Send + 'static> RobotBackend for T {
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

/// Where the motion planner's obstacles come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Obstacles {
    /// What the camera saw ([`PerceivedScene`]), with these settings: what a real robot has.
    Perceived(ObstacleConfig),
    /// The robot's own world model ([`Robot::planning_scene`]: a simulator's ground truth),
    /// every body an obstacle.
    GroundTruth,
    /// The robot's own world model, fixed bodies only (table, container walls), as the paper's
    /// planner did: it lets the arm plough through clutter.
    Static,
}

/// Why the cell did not move.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CellError {
    /// The execution layer refused or failed the motion.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// The first look for obstacles, from where the arm stands, failed.
    #[error("the camera could not see what surrounds the arm before it moves ({0}). Nothing moved")]
    Look(String),
    /// Ground-truth obstacles were asked of a robot that has no world model of its own.
    #[error(
        "this robot has no world model of its own to plan on ground truth. Nothing moved; plan on perceived obstacles"
    )]
    NoGroundTruth,
}

/// The arm, its primitives, the vantage points it scans from and what it avoids.
pub struct RobotCell {
    robot: Box<dyn RobotBackend>,
    executor: Executor,
    vantage_points: Vec<VantagePoint>,
    obstacles: Obstacles,
    /// The perceived scene, once the camera has looked ([`Obstacles::Perceived`] only).
    perceived: Option<PerceivedScene>,
    /// The bodies the scene graph knows, with their coordinates (see [`RobotCell::know`]).
    known: Vec<KnownBody>,
    /// Whether the perceived scene comes from every vantage point (a scan or a survey).
    seen_all: bool,
    /// Until then, the frames it was fused from: each frame a scan captures joins them, so
    /// that its next move to a vantage point is planned in all that the camera has seen.
    frames: Vec<Frame>,
    /// The run's stop request: no motion starts once it is raised.
    stop: Stop,
    /// Motions begun so far (picks, places, moves to vantage points).
    motions: usize,
}

impl RobotCell {
    /// Builds a cell from a backend, the execution layer's executor (robot model and planner
    /// settings), the scan's vantage points (the one named `top` is the top view) and where the
    /// planner's obstacles come from ([`Obstacles::Static`] sets the executor to fixed bodies
    /// only).
    pub fn new(
        robot: Box<dyn RobotBackend>,
        mut executor: Executor,
        vantage_points: Vec<VantagePoint>,
        obstacles: Obstacles,
    ) -> Self {
        executor.config.collision.mode = match obstacles {
            Obstacles::Static => ObstacleMode::StaticOnly,
            Obstacles::Perceived(_) | Obstacles::GroundTruth => ObstacleMode::AllBodies,
        };
        Self {
            robot,
            executor,
            vantage_points,
            obstacles,
            perceived: None,
            known: Vec::new(),
            seen_all: false,
            frames: Vec::new(),
            stop: Stop::new(),
            motions: 0,
        }
    }

    /// Checks `stop` before every motion from now on.
    pub fn set_stop(&mut self, stop: Stop) {
        self.stop = stop;
    }

    /// Motions begun so far: picks, places and moves to vantage points (a scan makes several).
    pub fn motions(&self) -> usize {
        self.motions
    }

    /// Counts a motion about to begin, unless the run's stop request is raised.
    fn begin_motion(&mut self) -> Result<(), MotionError> {
        if self.stop.is_raised() {
            return Err(MotionError::Stopped);
        }
        self.motions += 1;
        Ok(())
    }

    /// The backend, for reading its state.
    pub fn robot(&self) -> &dyn RobotBackend {
        self.robot.as_ref()
    }

    /// What the planner avoids now: the perceived scene (`None` before the camera first
    /// looked), or the robot's world model.
    pub fn planning_scene(&self) -> Option<PlanningScene> {
        match self.obstacles {
            Obstacles::Perceived(_) => self.perceived.as_ref().map(|p| p.planning_scene().clone()),
            Obstacles::GroundTruth | Obstacles::Static => self.robot.planning_scene(),
        }
    }

    /// Takes in what a scan saw: with perceived obstacles, its observation replaces the scene
    /// (the held object stays in the hand), named after the bodies the scene graph knows.
    pub fn observe(&mut self, report: &ScanReport) {
        let (Obstacles::Perceived(config), Some(observation)) =
            (&self.obstacles, report.observation.clone())
        else {
            return;
        };
        let config = config.clone();
        self.take(observation, &config);
        self.seen_all = true;
        self.frames.clear();
    }

    /// Makes `observation` the perceived scene (the held object stays in the hand), named after
    /// the bodies the scene graph knows.
    fn take(&mut self, observation: Observation, config: &ObstacleConfig) {
        let scene = match self.perceived.take() {
            Some(mut scene) => {
                scene.observe(observation);
                scene
            }
            None => PerceivedScene::new(observation, config),
        };
        self.perceived.insert(scene).resolve(&self.known);
    }

    /// The perceived scene as the planner takes it: empty before the camera first looked. Until
    /// the whole table has been seen, the space no view has looked at is occupied, but for the
    /// space the arm stands in, which is its own (the unseen squares under its links now);
    /// after a scan or a survey the views have seen what they can.
    fn perceived_scene(&self) -> PlanningScene {
        let mut scene = self
            .perceived
            .as_ref()
            .map(|p| p.planning_scene().clone())
            .unwrap_or_default();
        if self.seen_all {
            scene.obstacles.retain(|o| o.name != UNSEEN);
            return scene;
        }
        let q = self.robot.joint_positions();
        if let (Some(unseen), Ok(q)) = (
            scene.obstacles.iter_mut().find(|o| o.name == UNSEEN),
            <[f64; 6]>::try_from(q.as_slice()),
        ) {
            let links = self.executor.model.link_capsules(&q);
            unseen.shapes.retain(|s| {
                let c = s.pose.translation.vector;
                let h = match s.shape {
                    graspgraph_types::Shape::Box { half_extents } => half_extents,
                    _ => return true,
                };
                !links.iter().any(|l| {
                    let lo = [l.a.x.min(l.b.x) - l.radius, l.a.y.min(l.b.y) - l.radius];
                    let hi = [l.a.x.max(l.b.x) + l.radius, l.a.y.max(l.b.y) + l.radius];
                    c.x + h.x >= lo[0]
                        && c.x - h.x <= hi[0]
                        && c.y + h.y >= lo[1]
                        && c.y - h.y <= hi[1]
                })
            });
        }
        scene
    }

    /// The bodies the scene graph knows and their coordinates (base frame, metres): depth the
    /// camera saw at them is named after them, so that they can be picked and placed on.
    pub fn know(&mut self, known: Vec<KnownBody>) {
        if known == self.known {
            return;
        }
        self.known = known;
        if let Some(scene) = &mut self.perceived {
            scene.resolve(&self.known);
        }
    }

    /// Adds one body the scene graph knows, or moves it to `at`, in or on `inside` (see
    /// [`RobotCell::know`]).
    pub(crate) fn know_at(&mut self, name: &str, at: [f64; 3], inside: Option<&str>) {
        let mut known = self.known.clone();
        known.retain(|k| k.name != name);
        known.push(KnownBody::new(name, at, inside));
        self.know(known);
    }

    /// What the scene graph puts `name` in or on, as the cell was told.
    pub(crate) fn known_inside(&self, name: &str) -> Option<String> {
        self.known
            .iter()
            .find(|k| k.name == name)
            .and_then(|k| k.inside.clone())
    }

    /// The scene to plan the next motion in. With perceived obstacles the camera first looks
    /// from where the arm stands, if it has not looked yet; for a pick or a place (`whole`) it
    /// also looks from every vantage point, if no scan or survey has, so that the whole table
    /// has been seen before anything is grasped.
    fn scene(&mut self, whole: bool) -> Result<PlanningScene, CellError> {
        let config = match &self.obstacles {
            Obstacles::GroundTruth | Obstacles::Static => {
                return self.robot.planning_scene().ok_or(CellError::NoGroundTruth);
            }
            Obstacles::Perceived(config) => config.clone(),
        };
        if self.perceived.is_none() {
            self.look(&config, false)?;
        }
        if whole && !self.seen_all {
            self.look(&config, true)?;
        }
        Ok(self.perceived_scene())
    }

    /// Looks for obstacles from where the arm stands and, with `survey`, from every vantage
    /// point it can reach (planning each move in what it has seen so far).
    fn look(&mut self, config: &ObstacleConfig, survey: bool) -> Result<(), CellError> {
        if let Some(held) = self.robot.held_object() {
            return Err(CellError::Look(format!(
                "the gripper holds '{held}' in front of the lens"
            )));
        }
        let capture = |robot: &mut Box<dyn RobotBackend>| {
            robot.capture().map_err(|e| CellError::Look(e.to_string()))
        };
        self.frames = vec![capture(&mut self.robot)?];
        self.take_look(config)?;
        if !survey {
            return Ok(());
        }
        let mount = self.robot.mount();
        for view in self.vantage_points.clone() {
            self.begin_motion()?;
            let scene = self.perceived_scene();
            let robot: &mut dyn Robot = self.robot.as_mut();
            // A vantage point the arm cannot reach is left out; the others see the table.
            if self
                .executor
                .move_to_vantage(robot, &scene, &mount, &view)
                .is_ok()
            {
                let frame = capture(&mut self.robot)?;
                self.frames.push(frame);
                self.take_look(config)?;
            }
        }
        self.seen_all = true;
        self.frames.clear();
        Ok(())
    }

    /// Makes the frames of the current look the perceived scene, named after the bodies the
    /// scene graph knows.
    fn take_look(&mut self, config: &ObstacleConfig) -> Result<(), CellError> {
        let observation = observe(&self.frames, Vec::new(), &CloudConfig::default())
            .map_err(|e| CellError::Look(PerceptionError::from(e).to_string()))?;
        self.take(observation, config);
        Ok(())
    }

    /// Keeps what a motion changed in the scene (a body attached or let go), when perceived.
    fn keep(&mut self, scene: PlanningScene) {
        if let Some(perceived) = &mut self.perceived {
            *perceived.planning_scene_mut() = scene;
        }
    }

    /// Picks `object` whose centroid is at `base_from_object_m` (base frame, metres).
    ///
    /// # Errors
    /// [`CellError`], written for the model: the execution layer's refusal or failure, or no
    /// obstacles to plan with.
    pub fn pick(
        &mut self,
        object: &str,
        base_from_object_m: [f64; 3],
    ) -> Result<GraspReport, CellError> {
        self.begin_motion()?;
        let mut scene = self.scene(true)?;
        let robot: &mut dyn Robot = self.robot.as_mut();
        let result =
            self.executor
                .pick(robot, &mut scene, object, Point3::from(base_from_object_m));
        self.keep(scene);
        Ok(result?)
    }

    /// Places the held object at `base_from_place_m` (base frame, metres), on or into `onto`
    /// when given.
    ///
    /// # Errors
    /// [`CellError`], written for the model.
    pub fn place(
        &mut self,
        base_from_place_m: [f64; 3],
        onto: Option<String>,
    ) -> Result<ReleaseReport, CellError> {
        self.begin_motion()?;
        let mut scene = self.scene(true)?;
        let robot: &mut dyn Robot = self.robot.as_mut();
        let result = self.executor.place(
            robot,
            &mut scene,
            &PlaceTarget {
                point: Point3::from(base_from_place_m),
                onto,
            },
        );
        self.keep(scene);
        Ok(result?)
    }
}

impl Viewpoints for RobotCell {
    fn held_object(&self) -> Option<String> {
        self.robot.held_object()
    }

    fn vantage_points(&self) -> Vec<VantagePoint> {
        self.vantage_points.clone()
    }

    fn capture_at(&mut self, view: &VantagePoint) -> Result<Frame, CaptureError> {
        self.begin_motion().map_err(|_| CaptureError::Stopped {
            view: view.name.clone(),
        })?;
        let unreachable = |reason: String| CaptureError::Unreachable {
            view: view.name.clone(),
            reason,
        };
        let scene = self.scene(false).map_err(|e| unreachable(e.to_string()))?;
        let mount = self.robot.mount();
        let robot: &mut dyn Robot = self.robot.as_mut();
        self.executor
            .move_to_vantage(robot, &scene, &mount, view)
            .map_err(|e| unreachable(e.to_string()))?;
        let frame = self.robot.capture()?;
        // Before the whole table has been seen, what this view shows joins the scene the next
        // move is planned in.
        if let Obstacles::Perceived(config) = &self.obstacles
            && !self.seen_all
            && !self.frames.is_empty()
        {
            let config = config.clone();
            self.frames.push(frame.clone());
            // A view that adds nothing usable leaves the scene as it was.
            if self.take_look(&config).is_err() {
                self.frames.pop();
            }
        }
        Ok(frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use graspgraph_execution::RobotModel;
    use graspgraph_perception::scan::{PerceptionOptions, scan};
    use graspgraph_perception::{SimulatorVlm, obstacles};
    use graspgraph_sim::robot::SimRobot;
    use graspgraph_sim::scenario::Scenario;
    use graspgraph_types::{Isometry3, PlacedShape};

    fn sim(cell: &RobotCell) -> &SimRobot {
        cell.robot()
            .as_any()
            .downcast_ref::<SimRobot>()
            .expect("the simulator")
    }

    /// Centre of the axis-aligned box around upright boxes, cylinders and spheres (what a
    /// perceived body is made of).
    fn centre(shapes: &[PlacedShape], frame: &Isometry3) -> [f64; 3] {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for s in shapes {
            let pose = frame * s.pose;
            let h = match s.shape {
                graspgraph_types::Shape::Box { half_extents } => half_extents,
                graspgraph_types::Shape::Cylinder {
                    radius,
                    half_height,
                } => graspgraph_types::Vector3::new(radius, radius, half_height),
                graspgraph_types::Shape::Sphere { radius } => {
                    graspgraph_types::Vector3::repeat(radius)
                }
                other => panic!("perceived bodies are boxes, cylinders and spheres, not {other:?}"),
            };
            let r = pose.rotation.to_rotation_matrix().matrix().abs() * h;
            for i in 0..3 {
                lo[i] = lo[i].min(pose.translation.vector[i] - r[i]);
                hi[i] = hi[i].max(pose.translation.vector[i] + r[i]);
            }
        }
        [0, 1, 2].map(|i| (lo[i] + hi[i]) / 2.0)
    }

    /// A trial of the embedded scenario `id` and a cell on its simulator, planning on perceived
    /// obstacles.
    fn perceived_cell(id: &str, seed: u64) -> (graspgraph_sim::scenario::Trial, RobotCell) {
        let trial = Scenario::embedded(id)
            .and_then(|s| s.trial(0, seed))
            .expect("the scenario lays out");
        let cell = RobotCell::new(
            Box::new(trial.robot(seed)),
            Executor::new(RobotModel::ur10e()),
            trial.vantage_points.clone(),
            Obstacles::Perceived(ObstacleConfig::default()),
        );
        (trial, cell)
    }

    #[test]
    fn on_perceived_obstacles_a_picked_body_travels_with_the_hand_and_rests_where_reported() {
        let (trial, mut cell) = perceived_cell("exp3a", 3);
        assert!(cell.planning_scene().is_none(), "nothing seen yet");
        let mut vlm = SimulatorVlm::new(trial.world.aliases());
        let targets = trial.world.body_names();
        let report = scan(
            &mut cell,
            &mut vlm,
            &targets,
            &[],
            &PerceptionOptions::default(),
        )
        .expect("scan");
        cell.observe(&report);
        let scene = cell.planning_scene().expect("seen");
        for name in &targets {
            assert!(scene.obstacles.iter().any(|o| &o.name == name), "{name}");
        }
        assert!(scene.obstacles.iter().any(|o| o.name == obstacles::TABLE));

        let orange = report
            .located
            .iter()
            .find(|l| l.name == "orange")
            .expect("located");
        cell.pick("orange", orange.position).expect("pick");
        let scene = cell.planning_scene().expect("seen");
        assert!(scene.obstacles.iter().all(|o| o.name != "orange"));
        let held = scene.attached.expect("the orange is in the hand");
        assert_eq!(held.name, "orange");
        // Where the hand is now, the perceived orange is where the simulator has it.
        let at = centre(&held.shapes, &sim(&cell).base_from_tool());
        let truth = sim(&cell).world().centroid("orange").expect("orange");
        let off = (graspgraph_types::Point3::from(at) - truth).norm();
        assert!(off < 0.01, "{:.1} mm", off * 1e3);

        let bowl = sim(&cell).world().centroid("large_box").expect("box");
        let released = cell
            .place([bowl.x, bowl.y, bowl.z], Some("large_box".into()))
            .expect("place into the large box");
        let scene = cell.planning_scene().expect("seen");
        assert!(scene.attached.is_none());
        let placed = scene
            .obstacles
            .iter()
            .find(|o| o.name == "orange")
            .expect("placed");
        let at = centre(&placed.shapes, &Isometry3::identity());
        for i in 0..3 {
            assert!((at[i] - released.position[i]).abs() < 1e-9, "{at:?}");
        }
        assert!(
            sim(&cell).world().collisions().is_empty(),
            "{:?}",
            sim(&cell).world().collisions()
        );
    }

    #[test]
    fn each_view_of_a_scan_joins_the_scene_its_next_move_is_planned_in() {
        let (trial, mut cell) = perceived_cell("exp3b", 1);
        // The table's extent and the shapes of what stands on it, as perceived.
        let seen = |cell: &RobotCell| {
            let scene = cell.planning_scene().expect("seen");
            let table = scene
                .obstacles
                .iter()
                .find(|o| o.name == obstacles::TABLE)
                .and_then(|o| o.shapes.first().copied())
                .expect("a table");
            let area = match table.shape {
                graspgraph_types::Shape::Box { half_extents } => {
                    4.0 * half_extents.x * half_extents.y
                }
                other => panic!("the table is a slab, not {other:?}"),
            };
            let shapes: usize = scene.obstacles.iter().map(|o| o.shapes.len()).sum();
            (area, shapes)
        };
        // What a scan does: the first move looks from where the arm stands, then each view.
        let views = cell.vantage_points();
        cell.capture_at(&views[0]).expect("the first view");
        let before = seen(&cell);
        for view in &views[1..] {
            cell.capture_at(view).expect("reachable");
        }
        // The views saw more of the table than the look from the start and the first view.
        let after = seen(&cell);
        assert!(after.0 > before.0 + 0.1, "{after:?} after {before:?}");
        // Once a scan's observation replaces the scene, the frames are let go.
        let mut vlm = SimulatorVlm::new(trial.world.aliases());
        let report = scan(
            &mut cell,
            &mut vlm,
            &["lemon".to_string()],
            &[],
            &PerceptionOptions::default(),
        )
        .expect("scan");
        cell.observe(&report);
        assert!(cell.frames.is_empty());
        assert!(
            sim(&cell).world().collisions().is_empty(),
            "{:?}",
            sim(&cell).world().collisions()
        );
    }

    #[test]
    fn until_the_table_is_seen_the_space_no_view_saw_is_occupied_but_where_the_arm_stands() {
        let (trial, mut cell) = perceived_cell("exp1a", 2);
        let views = cell.vantage_points();
        cell.capture_at(&views[0]).expect("the first view");
        let scene = cell.perceived_scene();
        let unseen = scene
            .obstacles
            .iter()
            .find(|o| o.name == UNSEEN)
            .expect("the start look and one view leave part of the table unseen");
        assert!(!unseen.manipulable && !unseen.shapes.is_empty());
        let q: [f64; 6] = cell
            .robot()
            .joint_positions()
            .try_into()
            .expect("six joints");
        let links = cell.executor.model.link_capsules(&q);
        let centre = views[0].look_at;
        for s in &unseen.shapes {
            let graspgraph_types::Shape::Box { half_extents: h } = s.shape else {
                panic!("unseen space is boxes: {s:?}");
            };
            let c = s.pose.translation.vector;
            // Up to 0.25 m over the table, from the plane.
            assert!(
                (c.z + h.z - 0.25).abs() < 0.02 && (c.z - h.z).abs() < 0.02,
                "{s:?}"
            );
            // Not where the views looked.
            assert!(
                (c.x - centre[0]).abs() > h.x || (c.y - centre[1]).abs() > h.y,
                "{s:?}"
            );
            // Not under the arm.
            for l in &links {
                let under = [0, 1].map(|i| {
                    let (a, b) = (l.a[i].min(l.b[i]), l.a[i].max(l.b[i]));
                    c[i] + h[i] >= a - l.radius && c[i] - h[i] <= b + l.radius
                });
                assert!(!(under[0] && under[1]), "{s:?} under {l:?}");
            }
        }
        // Once a scan has seen the table, the views have seen what they can.
        let mut vlm = SimulatorVlm::new(trial.world.aliases());
        let report = scan(
            &mut cell,
            &mut vlm,
            &["orange".to_string()],
            &[],
            &PerceptionOptions::default(),
        )
        .expect("scan");
        cell.observe(&report);
        assert!(
            cell.perceived_scene()
                .obstacles
                .iter()
                .all(|o| o.name != UNSEEN)
        );
    }

    #[test]
    fn ground_truth_obstacles_need_a_robot_that_knows_its_world() {
        struct Blind;
        impl Robot for Blind {
            fn joint_positions(&self) -> Vec<f64> {
                vec![0.0; 6]
            }
            fn execute(
                &mut self,
                _: &graspgraph_types::Trajectory,
            ) -> Result<(), graspgraph_types::RobotError> {
                Ok(())
            }
            fn close_gripper(
                &mut self,
                _: &graspgraph_types::ExpectedGrasp,
            ) -> Result<GraspReport, graspgraph_types::RobotError> {
                Err(graspgraph_types::RobotError::Fault("no gripper".into()))
            }
            fn open_gripper(
                &mut self,
                _: f64,
            ) -> Result<Option<ReleaseReport>, graspgraph_types::RobotError> {
                Ok(None)
            }
            fn held_object(&self) -> Option<String> {
                None
            }
            fn planning_scene(&self) -> Option<PlanningScene> {
                None
            }
        }
        impl WristCamera for Blind {
            fn mount(&self) -> graspgraph_types::CameraMount {
                graspgraph_types::CameraMount {
                    flange_from_camera: Isometry3::identity(),
                    intrinsics: graspgraph_types::Intrinsics::small(),
                }
            }
            fn capture(&mut self) -> Result<Frame, graspgraph_types::SensorError> {
                Err(graspgraph_types::SensorError::Device("no camera".into()))
            }
        }
        let executor = || Executor::new(RobotModel::ur10e());
        let mut cell = RobotCell::new(
            Box::new(Blind),
            executor(),
            Vec::new(),
            Obstacles::GroundTruth,
        );
        assert_eq!(
            cell.pick("cube", [0.5, 0.0, 0.02]),
            Err(CellError::NoGroundTruth)
        );
        let mut cell = RobotCell::new(
            Box::new(Blind),
            executor(),
            Vec::new(),
            Obstacles::Perceived(ObstacleConfig::default()),
        );
        let refused = cell.pick("cube", [0.5, 0.0, 0.02]).expect_err("no look");
        assert!(
            matches!(refused, CellError::Look(ref why) if why.contains("no camera")),
            "{refused}"
        );
    }
}
