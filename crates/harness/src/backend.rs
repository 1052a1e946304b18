//! Which robot an episode drives: the trial's simulator called in process, the same simulator
//! served over ROS 2 and driven through the ROS 2 backend (the wire path of a real arm, with the
//! ground truth still at hand to score), or a robot somewhere on the ROS 2 network.

use graspgraph_execution::RobotModel;
use graspgraph_interaction::RobotBackend;
use graspgraph_ros2::{GroundTruthReport, Ros2Config, Ros2Error, Ros2Robot, ServedLocally};
use graspgraph_sim::robot::SimRobot;
use graspgraph_sim::world::World;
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

/// The backend an episode's cell drives for `link`, from the trial's simulated robot.
///
/// # Errors
/// An invalid ROS 2 config, DDS failing, or the robot not found on the network.
pub(crate) fn connect(link: &RobotLink, sim: SimRobot) -> Result<Box<dyn RobotBackend>, Ros2Error> {
    Ok(match link {
        RobotLink::Simulator => Box::new(sim),
        RobotLink::SimulatorOverRos2(config) => {
            Box::new(ServedLocally::start(sim, config, RobotModel::ur10e())?)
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
    any.downcast_ref::<ServedLocally<SimRobot>>()
        .map(|served| read(&served.served()))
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
