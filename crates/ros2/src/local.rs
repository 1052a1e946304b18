//! A robot served over ROS 2 in this process and the client that drives it: the wire path of a
//! real arm, with the served robot (a simulator) still at hand.

use crate::{Ros2Config, Ros2Error, Ros2Robot, Served, serve};
use graspgraph_execution::RobotModel;
use graspgraph_types::{
    CameraMount, ExpectedGrasp, Frame, GraspReport, PlanningScene, ReleaseReport, Robot,
    RobotError, SensorError, Trajectory, WristCamera,
};
use std::collections::BTreeSet;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

/// A robot and camera served over ROS 2 in this process on a DDS domain of its own, and the
/// [`Ros2Robot`] that drives it. Every command, joint state and frame goes over the wire; only
/// the planning scene is read from the served robot directly (a simulator's ground truth, for
/// planning on ground-truth obstacles), and [`ServedLocally::served`] reads the rest of it (for
/// scoring).
pub struct ServedLocally<R> {
    client: Ros2Robot,
    robot: Arc<Mutex<R>>,
    // Dropped after the client: the client's endpoints go first.
    _served: Served,
    _domain: Domain,
}

impl<R: Robot + WristCamera + Send + 'static> ServedLocally<R> {
    /// Serves `robot` under `config` and connects a client to it for `model`, on the lowest DDS
    /// domain from `config.domain_id` up that no other robot served in this process holds, so
    /// that robots served at once (parallel trials) never hear each other.
    ///
    /// # Errors
    /// An invalid config, no free domain, DDS failing, or the client not finding the server.
    pub fn start(robot: R, config: &Ros2Config, model: RobotModel) -> Result<Self, Ros2Error> {
        let domain = Domain::take(config.domain_id)?;
        let config = Ros2Config {
            domain_id: domain.0,
            ..config.clone()
        };
        let robot = Arc::new(Mutex::new(robot));
        let served = serve(Arc::clone(&robot), &config)?;
        let client = Ros2Robot::connect(config, model)?;
        Ok(Self {
            client,
            robot,
            _served: served,
            _domain: domain,
        })
    }

    /// The served robot, read directly, not over the wire.
    pub fn served(&self) -> MutexGuard<'_, R> {
        self.robot.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The client that drives it.
    pub fn client(&self) -> &Ros2Robot {
        &self.client
    }
}

impl<R: Robot + WristCamera + Send + 'static> Robot for ServedLocally<R> {
    fn joint_positions(&self) -> Vec<f64> {
        self.client.joint_positions()
    }
    fn execute(&mut self, trajectory: &Trajectory) -> Result<(), RobotError> {
        self.client.execute(trajectory)
    }
    fn close_gripper(&mut self, expected: &ExpectedGrasp) -> Result<GraspReport, RobotError> {
        self.client.close_gripper(expected)
    }
    fn open_gripper(&mut self, width_m: f64) -> Result<Option<ReleaseReport>, RobotError> {
        self.client.open_gripper(width_m)
    }
    fn held_object(&self) -> Option<String> {
        self.client.held_object()
    }
    fn planning_scene(&self) -> Option<PlanningScene> {
        self.served().planning_scene()
    }
    fn observes_release(&self) -> bool {
        self.client.observes_release()
    }
}

impl<R: Robot + WristCamera + Send + 'static> WristCamera for ServedLocally<R> {
    fn mount(&self) -> CameraMount {
        self.client.mount()
    }
    fn capture(&mut self) -> Result<Frame, SensorError> {
        self.client.capture()
    }
}

/// The DDS domains of the robots served in this process now.
static DOMAINS_IN_USE: Mutex<BTreeSet<u16>> = Mutex::new(BTreeSet::new());

/// The highest DDS domain id (its ports must fit in 16 bits).
const MAX_DOMAIN_ID: u16 = 232;

/// A DDS domain held for one served robot, free again once dropped.
struct Domain(u16);

impl Domain {
    fn take(from: u16) -> Result<Self, Ros2Error> {
        let mut used = DOMAINS_IN_USE
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let id = (from..=MAX_DOMAIN_ID)
            .find(|id| !used.contains(id))
            .ok_or_else(|| {
                Ros2Error::Dds(format!(
                    "no free DDS domain between {from} and {MAX_DOMAIN_ID} for another served robot: run fewer trials at once or lower robot.ros2.domain_id"
                ))
            })?;
        used.insert(id);
        Ok(Self(id))
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        DOMAINS_IN_USE
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .remove(&self.0);
    }
}
