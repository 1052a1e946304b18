//! Which robot an episode drives: the trial's simulator called in process, the same simulator
//! served over ROS 2 and driven through the ROS 2 backend (the wire path of a real arm, with the
//! ground truth still at hand to score), or a robot somewhere on the ROS 2 network.

use graspgraph_execution::RobotModel;
use graspgraph_interaction::RobotBackend;
use graspgraph_ros2::{GroundTruthReport, Ros2Config, Ros2Error, Ros2Robot, Served, serve};
use graspgraph_sim::robot::SimRobot;
use graspgraph_sim::world::World;
use graspgraph_types::{
    CameraMount, ExpectedGrasp, Frame, GraspReport, PlanningScene, ReleaseReport, Robot,
    RobotError, SensorError, Trajectory, WristCamera,
};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

/// Which robot an episode drives.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum RobotLink {
    /// The trial's simulator, called in process.
    #[default]
    Simulator,
    /// The trial's simulator served over ROS 2 in this process under this config, and driven
    /// through the ROS 2 backend as a real arm is. Ground-truth obstacles and the score come
    /// from the served simulator. Each simulator served at once takes a DDS domain of its own,
    /// the lowest free one from the config's `domain_id` up, so that parallel trials never
    /// hear each other.
    SimulatorOverRos2(Ros2Config),
    /// A robot on the ROS 2 network under this config (a UR driver, or `graspgraph sim serve
    /// --ros2` in another process). Nothing here knows the world: obstacles must be perceived,
    /// and the goal is judged on the final scene graph.
    Ros2(Ros2Config),
}

/// The simulator served over ROS 2 and the client that drives it: every command goes over the
/// wire; only ground truth (the planning scene under ground-truth obstacles, and the score) is
/// read from the served simulator directly.
pub(crate) struct ServedSimulator {
    client: Ros2Robot,
    sim: Arc<Mutex<SimRobot>>,
    // Dropped after the client: the client's endpoints go first.
    _served: Served,
    _domain: Domain,
}

/// The DDS domains of the simulators served in this process now.
static DOMAINS_IN_USE: Mutex<std::collections::BTreeSet<u16>> =
    Mutex::new(std::collections::BTreeSet::new());

/// The highest DDS domain id (its ports must fit in 16 bits).
const MAX_DOMAIN_ID: u16 = 232;

/// A DDS domain held for one served simulator, free again once dropped.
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
                    "no free DDS domain between {from} and {MAX_DOMAIN_ID} for another served simulator: run fewer trials at once or lower robot.ros2.domain_id"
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

impl ServedSimulator {
    fn sim(&self) -> std::sync::MutexGuard<'_, SimRobot> {
        self.sim.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl Robot for ServedSimulator {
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
        self.sim().planning_scene()
    }
    fn observes_release(&self) -> bool {
        self.client.observes_release()
    }
}

impl WristCamera for ServedSimulator {
    fn mount(&self) -> CameraMount {
        self.client.mount()
    }
    fn capture(&mut self) -> Result<Frame, SensorError> {
        self.client.capture()
    }
}

/// The backend an episode's cell drives for `link`, from the trial's simulated robot.
///
/// # Errors
/// An invalid ROS 2 config, DDS failing, or the robot not found on the network.
pub(crate) fn connect(link: &RobotLink, sim: SimRobot) -> Result<Box<dyn RobotBackend>, Ros2Error> {
    Ok(match link {
        RobotLink::Simulator => Box::new(sim),
        RobotLink::SimulatorOverRos2(config) => {
            let domain = Domain::take(config.domain_id)?;
            let config = Ros2Config {
                domain_id: domain.0,
                ..config.clone()
            };
            let sim = Arc::new(Mutex::new(sim));
            let served = serve(Arc::clone(&sim), &config)?;
            let client = Ros2Robot::connect(config, RobotModel::ur10e())?;
            Box::new(ServedSimulator {
                client,
                sim,
                _served: served,
                _domain: domain,
            })
        }
        RobotLink::Ros2(config) => {
            Box::new(Ros2Robot::connect(config.clone(), RobotModel::ur10e())?)
        }
    })
}

/// Reads the simulator behind a backend, in process or served here; `None` for a robot on the
/// network.
pub(crate) fn with_simulator<T>(
    backend: &dyn RobotBackend,
    read: impl FnOnce(&SimRobot) -> T,
) -> Option<T> {
    let any = backend.as_any();
    if let Some(sim) = any.downcast_ref::<SimRobot>() {
        return Some(read(sim));
    }
    any.downcast_ref::<ServedSimulator>()
        .map(|served| read(&served.sim()))
}

/// The simulated world behind a backend (a copy), if there is one.
pub(crate) fn simulated_world(backend: &dyn RobotBackend) -> Option<World> {
    with_simulator(backend, |sim| sim.world().clone())
}

/// What an episode is scored on at its end.
pub(crate) enum Truth {
    /// The simulated world itself (in process, or served here).
    World(Box<World>),
    /// A simulator served in another process, through its ground-truth service.
    Served(GroundTruthReport),
    /// Nothing: a robot whose world nobody here knows.
    Unknown(String),
}

/// How long a robot over ROS 2 is given to show a ground-truth service.
const GROUND_TRUTH_WAIT: Duration = Duration::from_secs(2);

/// What the episode on `backend` can be scored on.
pub(crate) fn ground_truth(backend: &dyn RobotBackend) -> Truth {
    if let Some(world) = simulated_world(backend) {
        return Truth::World(Box::new(world));
    }
    let Some(client) = backend.as_any().downcast_ref::<Ros2Robot>() else {
        return Truth::Unknown("the robot backend reports no ground truth".into());
    };
    match client.ground_truth(GROUND_TRUTH_WAIT) {
        Ok(Some(report)) => Truth::Served(report),
        Ok(None) => Truth::Unknown(
            "the robot over ROS 2 offers no ground-truth service (a real arm has none)".into(),
        ),
        Err(e) => Truth::Unknown(format!("the ground-truth service failed: {e}")),
    }
}
