//! [`serve`]: any [`Robot`] + [`WristCamera`] as a ROS 2 peer — the FollowJointTrajectory and
//! GripperCommand action servers, `/joint_states`, and the camera's colour, depth and info
//! topics (and a simulator's ground-truth segmentation with its label info) published on each
//! call of the capture service — under the same names a
//! [`crate::Ros2Robot`] with the same config drives. The simulator needs no ROS code of its own.

use crate::config::Ros2Config;
use crate::msg::{
    self, FollowJointTrajectoryFeedback, FollowJointTrajectoryGoal, FollowJointTrajectoryResult,
    GripperCommandGoal, GripperCommandResult, Header, JointState, Time, TriggerRequest,
    TriggerResponse, follow_joint_trajectory_error,
};
use crate::node::{POLL, dds, name, reliable, spinning_node, status_qos, topic};
use crate::{GroundTruthReport, Ros2Error, wire};
use graspgraph_types::{
    ExpectedGrasp, Isometry3, Robot, RobotError, Trajectory, TrajectoryPoint, WristCamera,
};
use ros2_client::action::{ActionServerQosPolicies, AsyncActionServer, GoalEndStatus};
use ros2_client::service::ServiceMapping;
use std::future::Future;
use std::pin::pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::task::{Context as TaskContext, Poll};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How often `/joint_states` is published.
pub const JOINT_STATE_RATE_HZ: f64 = 200.0;

/// The served robot's threads; dropping it (or [`Served::stop`]) ends them.
pub struct Served {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl Served {
    /// Stops serving and waits for the threads.
    pub fn stop(mut self) {
        self.shut_down();
    }

    fn shut_down(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for thread in self.threads.drain(..) {
            // A thread that panicked has nothing left to clean up.
            drop(thread.join());
        }
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        self.shut_down();
    }
}

/// Polls `future` until it is ready, or `None` once `stop` is raised.
fn until_stopped<F: Future>(future: F, stop: &AtomicBool) -> Option<F::Output> {
    let mut future = pin!(future);
    let waker = futures::task::noop_waker();
    let mut cx = TaskContext::from_waker(&waker);
    loop {
        if let Poll::Ready(out) = future.as_mut().poll(&mut cx) {
            return Some(out);
        }
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        std::thread::sleep(POLL);
    }
}

fn lock<R>(robot: &Mutex<R>) -> std::sync::MutexGuard<'_, R> {
    robot.lock().unwrap_or_else(PoisonError::into_inner)
}

fn server_qos() -> ActionServerQosPolicies {
    ActionServerQosPolicies {
        goal_service: reliable(10),
        result_service: reliable(10),
        cancel_service: reliable(10),
        feedback_publisher: reliable(10),
        status_publisher: status_qos(),
    }
}

fn spawn(name: &str, f: impl FnOnce() + Send + 'static) -> Result<JoinHandle<()>, Ros2Error> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(f)
        .map_err(|e| Ros2Error::Dds(format!("cannot start thread {name}: {e}")))
}

/// Serves `robot` over ROS 2 under `config`'s names until the returned [`Served`] is dropped.
///
/// # Errors
/// An invalid config or DDS failing to set up.
pub fn serve<R>(robot: Arc<Mutex<R>>, config: &Ros2Config) -> Result<Served, Ros2Error>
where
    R: Robot + WristCamera + Send + 'static,
{
    serve_with_ground_truth(robot, config, None)
}

/// A simulator's judge of its own world, for the ground-truth service.
pub type GroundTruthJudge<R> = Box<dyn Fn(&R) -> GroundTruthReport + Send>;

/// [`serve`], and with `judge` the ground-truth service
/// ([`Ros2Config::ground_truth_service`]) answering what it says of the served robot.
///
/// # Errors
/// An invalid config or DDS failing to set up.
pub fn serve_with_ground_truth<R>(
    robot: Arc<Mutex<R>>,
    config: &Ros2Config,
    judge: Option<GroundTruthJudge<R>>,
) -> Result<Served, Ros2Error>
where
    R: Robot + WristCamera + Send + 'static,
{
    config.validate()?;
    let mut node = spinning_node(config.domain_id, &format!("{}_served", config.node_name))?;
    let stop = Arc::new(AtomicBool::new(false));
    let joint_topic = topic(&node, &config.joint_state_topic, msg::names::joint_state())?;
    let joint_states = node
        .create_publisher::<JointState>(&joint_topic, None)
        .map_err(dds("joint state publisher"))?;
    let colour = node
        .create_publisher(
            &topic(&node, &config.colour_topic, msg::names::image())?,
            Some(reliable(2)),
        )
        .map_err(dds("colour publisher"))?;
    let depth = node
        .create_publisher(
            &topic(&node, &config.depth_topic, msg::names::image())?,
            Some(reliable(2)),
        )
        .map_err(dds("depth publisher"))?;
    let info = node
        .create_publisher(
            &topic(&node, &config.camera_info_topic, msg::names::camera_info())?,
            Some(reliable(2)),
        )
        .map_err(dds("camera info publisher"))?;
    // The simulator's ground-truth segmentation, for its stand-in VLM.
    let segmentation = if config.segmentation_topic.is_empty() {
        None
    } else {
        let image = node
            .create_publisher(
                &topic(&node, &config.segmentation_topic, msg::names::image())?,
                Some(reliable(2)),
            )
            .map_err(dds("segmentation publisher"))?;
        let labels = node
            .create_publisher(
                &topic(&node, &config.label_info_topic, msg::names::label_info())?,
                Some(reliable(2)),
            )
            .map_err(dds("label info publisher"))?;
        Some((image, labels))
    };
    let capture = node
        .create_server::<TriggerRequest, TriggerResponse>(
            ServiceMapping::Enhanced,
            &name(&config.capture_service)?,
            &msg::names::trigger(),
            reliable(10),
            reliable(10),
        )
        .map_err(dds("capture service"))?;
    let arm = AsyncActionServer::new(
        node.create_action_server::<FollowJointTrajectoryGoal, FollowJointTrajectoryResult, FollowJointTrajectoryFeedback>(
            ServiceMapping::Enhanced,
            &name(&config.arm_action)?,
            &msg::names::follow_joint_trajectory(),
            server_qos(),
        )
        .map_err(dds("arm action server"))?,
    );
    let gripper = AsyncActionServer::new(
        node.create_action_server::<GripperCommandGoal, GripperCommandResult, GripperCommandResult>(
            ServiceMapping::Enhanced,
            &name(&config.gripper_action)?,
            &msg::names::gripper_command(),
            server_qos(),
        )
        .map_err(dds("gripper action server"))?,
    );
    let ground_truth = match judge {
        Some(judge) if !config.ground_truth_service.is_empty() => Some((
            node.create_server::<TriggerRequest, TriggerResponse>(
                ServiceMapping::Enhanced,
                &name(&config.ground_truth_service)?,
                &msg::names::trigger(),
                reliable(10),
                reliable(10),
            )
            .map_err(dds("ground truth service"))?,
            judge,
        )),
        _ => None,
    };
    let node = Arc::new(Mutex::new(node));
    let mut threads = Vec::new();
    if let Some((server, judge)) = ground_truth {
        let (r, s) = (Arc::clone(&robot), Arc::clone(&stop));
        threads.push(spawn("ros2-serve-ground-truth", move || {
            while let Some(Ok((id, _))) = until_stopped(server.async_receive_request(), &s) {
                let report = judge(&lock(&r));
                let response = TriggerResponse {
                    success: report.goal_met,
                    message: serde_json::to_string(&report).unwrap_or_default(),
                };
                drop(server.send_response(id, response));
            }
        })?);
    }

    let (r, s, names) = (
        Arc::clone(&robot),
        Arc::clone(&stop),
        config.joint_names.clone(),
    );
    let keep = Arc::clone(&node);
    threads.push(spawn("ros2-serve-joint-states", move || {
        let _node = keep;
        let period = Duration::from_secs_f64(1.0 / JOINT_STATE_RATE_HZ);
        let mut next = Instant::now();
        while !s.load(Ordering::Relaxed) {
            let position = lock(&r).joint_positions();
            let state = JointState {
                header: Header {
                    stamp: Time::now(),
                    frame_id: String::new(),
                },
                name: names.clone(),
                position,
                ..JointState::default()
            };
            // A full send window drops this sample; the next one follows in 5 ms.
            drop(joint_states.publish(state));
            next += period;
            std::thread::sleep(next.saturating_duration_since(Instant::now()));
        }
    })?);

    let (r, s, names) = (
        Arc::clone(&robot),
        Arc::clone(&stop),
        config.joint_names.clone(),
    );
    threads.push(spawn("ros2-serve-arm", move || {
        while let Some(Ok(handle)) = until_stopped(arm.receive_new_goal(), &s) {
            let Some(goal) = arm.get_new_goal(handle.clone()) else {
                continue;
            };
            let trajectory = match to_trajectory(&names, &goal) {
                Ok(t) => t,
                Err(_) => {
                    until_stopped(arm.reject_goal(handle), &s);
                    continue;
                }
            };
            let Some(Ok(accepted)) = until_stopped(arm.accept_goal(handle), &s) else {
                continue;
            };
            let Some(Ok(executing)) = until_stopped(arm.start_executing_goal(accepted), &s) else {
                continue;
            };
            let (status, result) = match lock(&r).execute(&trajectory) {
                Ok(()) => (
                    GoalEndStatus::Succeeded,
                    FollowJointTrajectoryResult::default(),
                ),
                Err(e) => (
                    GoalEndStatus::Aborted,
                    FollowJointTrajectoryResult {
                        error_code: match e {
                            RobotError::StartMismatch { .. } => {
                                follow_joint_trajectory_error::PATH_TOLERANCE_VIOLATED
                            }
                            _ => follow_joint_trajectory_error::INVALID_GOAL,
                        },
                        error_string: e.to_string(),
                    },
                ),
            };
            until_stopped(arm.send_result_response(executing, status, result), &s);
        }
    })?);

    let (r, s, cfg) = (Arc::clone(&robot), Arc::clone(&stop), config.clone());
    threads.push(spawn("ros2-serve-gripper", move || {
        while let Some(Ok(handle)) = until_stopped(gripper.receive_new_goal(), &s) {
            let Some(goal) = gripper.get_new_goal(handle) else {
                continue;
            };
            let gap_m = cfg.gripper_gap_m(goal.command.position);
            if !gap_m.is_finite() {
                until_stopped(gripper.reject_goal(handle), &s);
                continue;
            }
            let Some(Ok(accepted)) = until_stopped(gripper.accept_goal(handle), &s) else {
                continue;
            };
            let Some(Ok(executing)) = until_stopped(gripper.start_executing_goal(accepted), &s)
            else {
                continue;
            };
            let (status, result) = gripper_motion(&mut *lock(&r), &cfg, gap_m);
            until_stopped(gripper.send_result_response(executing, status, result), &s);
        }
    })?);

    let (r, s) = (Arc::clone(&robot), Arc::clone(&stop));
    threads.push(spawn("ros2-serve-camera", move || {
        while let Some(Ok((id, _))) = until_stopped(capture.async_receive_request(), &s) {
            let frame = lock(&r).capture();
            let response = match frame {
                Ok(frame) => {
                    let header = Header {
                        stamp: Time::now(),
                        frame_id: "camera_color_optical_frame".into(),
                    };
                    drop(
                        info.publish(wire::camera_info_message(header.clone(), &frame.intrinsics)),
                    );
                    // Before the images: a client has the labels when the pair is complete.
                    if let (Some((image, labels)), Some(truth)) =
                        (&segmentation, &frame.ground_truth)
                    {
                        let (ids, names) = wire::segmentation_messages(
                            header.clone(),
                            frame.rgb.width(),
                            frame.rgb.height(),
                            truth,
                        );
                        drop(labels.publish(names));
                        drop(image.publish(ids));
                    }
                    drop(colour.publish(wire::colour_message(header.clone(), &frame.rgb)));
                    drop(depth.publish(wire::depth_message(header, &frame.depth)));
                    TriggerResponse {
                        success: true,
                        message: String::new(),
                    }
                }
                Err(e) => TriggerResponse {
                    success: false,
                    message: e.to_string(),
                },
            };
            drop(capture.send_response(id, response));
        }
    })?);
    Ok(Served { stop, threads })
}

/// A trajectory goal as the robot's own trajectory, its joints reordered by name.
fn to_trajectory(names: &[String], goal: &FollowJointTrajectoryGoal) -> Result<Trajectory, String> {
    let order: Vec<usize> = names
        .iter()
        .map(|n| {
            goal.trajectory
                .joint_names
                .iter()
                .position(|g| g == n)
                .ok_or_else(|| format!("the goal has no joint '{n}'"))
        })
        .collect::<Result<_, _>>()?;
    let pick = |values: &[f64]| -> Vec<f64> {
        if values.is_empty() {
            Vec::new()
        } else {
            order
                .iter()
                .map(|&i| values.get(i).copied().unwrap_or(f64::NAN))
                .collect()
        }
    };
    Ok(Trajectory {
        points: goal
            .trajectory
            .points
            .iter()
            .map(|p| TrajectoryPoint {
                time_from_start_s: p.time_from_start.as_secs_f64(),
                positions: pick(&p.positions),
                velocities: pick(&p.velocities),
            })
            .collect(),
    })
}

/// Moves the served gripper towards `gap_m`: closing grasps (the served robot reports what
/// is between the fingers; a command names no object), opening releases or pre-shapes.
fn gripper_motion<R: Robot>(
    robot: &mut R,
    config: &Ros2Config,
    gap_m: f64,
) -> (GoalEndStatus, GripperCommandResult) {
    let done = |gap: f64, stalled: bool| GripperCommandResult {
        position: config.gripper_position(gap),
        effort: if stalled {
            config.gripper_max_effort
        } else {
            0.0
        },
        stalled,
        reached_goal: !stalled,
    };
    if gap_m < config.gripper_empty_gap_m && robot.held_object().is_none() {
        let unknown = ExpectedGrasp {
            object: String::new(),
            tool_from_object: Isometry3::identity(),
            width_m: 0.0,
        };
        return match robot.close_gripper(&unknown) {
            Ok(report) => (GoalEndStatus::Succeeded, done(report.width_m, true)),
            Err(RobotError::Grasp(_)) => (GoalEndStatus::Succeeded, done(0.0, false)),
            Err(_) => (GoalEndStatus::Aborted, done(0.0, false)),
        };
    }
    match robot.open_gripper(gap_m) {
        Ok(_) => (GoalEndStatus::Succeeded, done(gap_m, false)),
        Err(_) => (GoalEndStatus::Aborted, done(gap_m, false)),
    }
}
