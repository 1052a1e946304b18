//! The robot cell: the arm with its wrist camera, the execution layer's primitives, and the
//! vantage points of a scan. It is what the perception layer sees as [`Viewpoints`].
//!
//! The run's stop request ([`RobotCell::set_stop`]) is checked before every motion (a pick, a
//! place, each move to a vantage point): once it is raised no motion starts. A primitive already
//! under way runs to its end — on the simulator a pick's approach, descent, grasp and lift, a
//! place's approach, descent, release and retreat — so that the arm stops in a state the scene
//! graph can record, not half-way down to an object.

use graspgraph_execution::{Executor, MotionError, PlaceTarget, Point3};
use graspgraph_perception::{CaptureError, Viewpoints};
use graspgraph_providers::Stop;
use graspgraph_types::{Frame, GraspReport, ReleaseReport, Robot, VantagePoint, WristCamera};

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

/// The arm, its primitives and the vantage points it scans from.
pub struct RobotCell {
    robot: Box<dyn RobotBackend>,
    executor: Executor,
    vantage_points: Vec<VantagePoint>,
    /// The run's stop request: no motion starts once it is raised.
    stop: Stop,
    /// Motions begun so far (picks, places, moves to vantage points).
    motions: usize,
}

impl RobotCell {
    /// Builds a cell from a backend, the execution layer's executor (robot model and planner
    /// settings) and the scan's vantage points (the one named `top` is the top view).
    pub fn new(
        robot: Box<dyn RobotBackend>,
        executor: Executor,
        vantage_points: Vec<VantagePoint>,
    ) -> Self {
        Self {
            robot,
            executor,
            vantage_points,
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

    /// Picks `object` whose centroid is at `base_from_object_m` (base frame, metres).
    ///
    /// # Errors
    /// The execution layer's [`MotionError`], written for the model.
    pub fn pick(
        &mut self,
        object: &str,
        base_from_object_m: [f64; 3],
    ) -> Result<GraspReport, MotionError> {
        self.begin_motion()?;
        let robot: &mut dyn Robot = self.robot.as_mut();
        self.executor
            .pick(robot, object, Point3::from(base_from_object_m))
    }

    /// Places the held object at `base_from_place_m` (base frame, metres), on or into `onto`
    /// when given.
    ///
    /// # Errors
    /// The execution layer's [`MotionError`], written for the model.
    pub fn place(
        &mut self,
        base_from_place_m: [f64; 3],
        onto: Option<String>,
    ) -> Result<ReleaseReport, MotionError> {
        self.begin_motion()?;
        let robot: &mut dyn Robot = self.robot.as_mut();
        self.executor.place(
            robot,
            &PlaceTarget {
                point: Point3::from(base_from_place_m),
                onto,
            },
        )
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
        let mount = self.robot.mount();
        let robot: &mut dyn Robot = self.robot.as_mut();
        self.executor
            .move_to_vantage(robot, &mount, view)
            .map_err(|e| CaptureError::Unreachable {
                view: view.name.clone(),
                reason: e.to_string(),
            })?;
        Ok(self.robot.capture()?)
    }
}
