//! [`Ros2Robot`]: a [`Robot`] and [`WristCamera`] over ROS 2 — the arm through a
//! FollowJointTrajectory action and `/joint_states`, the gripper through a GripperCommand
//! action, the camera through colour, depth and camera-info topics (and, from a served
//! simulator, its ground-truth segmentation).
//!
//! Safety is checked here, before anything is sent: a trajectory must pass the arm model's
//! position and velocity limits ([`check_trajectory`]) from a fresh, valid joint state, and keep
//! the tool inside the workspace box. A driver that does not answer in time, rejects a goal or
//! aborts it stops the backend: every later motion is refused with the first fault, so the arm
//! is not commanded further until the program is restarted.

use crate::config::Ros2Config;
use crate::msg::{
    self, CameraInfo, FollowJointTrajectoryFeedback, FollowJointTrajectoryGoal,
    FollowJointTrajectoryResult, GripperCommand, GripperCommandGoal, GripperCommandResult, Header,
    Image, JointState, JointTolerance, JointTrajectory, JointTrajectoryPoint, LabelInfo, Time,
    TriggerRequest, TriggerResponse, follow_joint_trajectory_error,
};
use crate::node::{
    POLL, dds, name, poll_for, reliable, secs, spinning_node, status_qos, topic, wait_until,
};
use crate::wire;
use crate::{GroundTruthReport, Ros2Error};
use graspgraph_execution::{DOF, JointVector, RobotModel, check_trajectory};
use graspgraph_types::{
    CameraMount, ExpectedGrasp, Frame, GraspFailure, GraspReport, Intrinsics, Isometry3,
    PlanningScene, ReleaseReport, Robot, RobotError, SensorError, Support, Trajectory, WristCamera,
};
use ros2_client::action::{ActionClient, ActionClientQosPolicies};
use ros2_client::action_msgs::GoalStatusEnum;
use ros2_client::service::{Client, ServiceMapping};
use ros2_client::{Node, Subscription};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

type ArmClient = ActionClient<
    FollowJointTrajectoryGoal,
    FollowJointTrajectoryResult,
    FollowJointTrajectoryFeedback,
>;
type GripperClient = ActionClient<GripperCommandGoal, GripperCommandResult, GripperCommandResult>;

/// The latest joint state as received: the arm's positions or why they cannot be used.
#[derive(Debug, Clone)]
struct StateSample {
    joints: Result<JointVector, String>,
    received: Instant,
}

/// What the backend holds, as the execution layer expected it.
#[derive(Debug, Clone)]
struct Held {
    object: String,
    tool_from_object: Isometry3,
}

/// The label image and label info subscriptions, and whether the camera publishes them (seen
/// at the first capture: a real camera does not).
struct SegmentationTopics {
    image: Subscription<Image>,
    labels: Subscription<LabelInfo>,
    published: bool,
}

/// A robot driven over ROS 2 (see the module docs).
pub struct Ros2Robot {
    config: Ros2Config,
    model: RobotModel,
    latest: Arc<Mutex<Option<StateSample>>>,
    stop: Arc<AtomicBool>,
    arm: ArmClient,
    gripper: GripperClient,
    colour: Subscription<Image>,
    depth: Subscription<Image>,
    camera_info: Subscription<CameraInfo>,
    capture: Option<Client<TriggerRequest, TriggerResponse>>,
    segmentation: Option<SegmentationTopics>,
    ground_truth: Option<Client<TriggerRequest, TriggerResponse>>,
    intrinsics: Option<Intrinsics>,
    held: Option<Held>,
    fault: Option<String>,
    /// The node last: its endpoints above are dropped first.
    node: Node,
}

impl std::fmt::Debug for Ros2Robot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Robot")
            .field("arm_action", &self.config.arm_action)
            .field("held", &self.held.as_ref().map(|h| &h.object))
            .field("fault", &self.fault)
            .finish_non_exhaustive()
    }
}

fn action_qos() -> ActionClientQosPolicies {
    ActionClientQosPolicies {
        goal_service: reliable(10),
        result_service: reliable(10),
        cancel_service: reliable(10),
        feedback_subscription: reliable(10),
        status_subscription: status_qos(),
    }
}

/// How long after the first capture's camera info its label info may arrive, when the camera
/// publishes segmentation at all.
const SEGMENTATION_GRACE: Duration = Duration::from_millis(500);

impl Ros2Robot {
    /// Connects: joins the DDS domain, waits (up to `connect_timeout_s`) for the arm's and the
    /// gripper's action servers, the first valid joint state, and the camera's info (asking
    /// for a capture first when the camera has a capture service).
    ///
    /// # Errors
    /// An invalid config (the field named), DDS failing, or a part not found in time.
    pub fn connect(config: Ros2Config, model: RobotModel) -> Result<Self, Ros2Error> {
        config.validate()?;
        let mut node = spinning_node(config.domain_id, &config.node_name)?;
        let joint_topic = topic(&node, &config.joint_state_topic, msg::names::joint_state())?;
        let joint_states: Subscription<JointState> = node
            .create_subscription(&joint_topic, None)
            .map_err(dds("joint state subscription"))?;
        let image_topic = |node: &Node, full: &str| topic(node, full, msg::names::image());
        let colour_topic = image_topic(&node, &config.colour_topic)?;
        let depth_topic = image_topic(&node, &config.depth_topic)?;
        let info_topic = topic(&node, &config.camera_info_topic, msg::names::camera_info())?;
        let colour = node
            .create_subscription(&colour_topic, Some(reliable(2)))
            .map_err(dds("colour subscription"))?;
        let depth = node
            .create_subscription(&depth_topic, Some(reliable(2)))
            .map_err(dds("depth subscription"))?;
        let camera_info = node
            .create_subscription(&info_topic, Some(reliable(2)))
            .map_err(dds("camera info subscription"))?;
        let arm: ArmClient = node
            .create_action_client(
                ServiceMapping::Enhanced,
                &name(&config.arm_action)?,
                &msg::names::follow_joint_trajectory(),
                action_qos(),
            )
            .map_err(dds("arm action client"))?;
        let gripper: GripperClient = node
            .create_action_client(
                ServiceMapping::Enhanced,
                &name(&config.gripper_action)?,
                &msg::names::gripper_command(),
                action_qos(),
            )
            .map_err(dds("gripper action client"))?;
        let capture = if config.capture_service.is_empty() {
            None
        } else {
            Some(
                node.create_client::<TriggerRequest, TriggerResponse>(
                    ServiceMapping::Enhanced,
                    &name(&config.capture_service)?,
                    &msg::names::trigger(),
                    reliable(10),
                    reliable(10),
                )
                .map_err(dds("capture service client"))?,
            )
        };
        let ground_truth = if config.ground_truth_service.is_empty() {
            None
        } else {
            Some(
                node.create_client::<TriggerRequest, TriggerResponse>(
                    ServiceMapping::Enhanced,
                    &name(&config.ground_truth_service)?,
                    &msg::names::trigger(),
                    reliable(10),
                    reliable(10),
                )
                .map_err(dds("ground truth service client"))?,
            )
        };
        let segmentation = if config.segmentation_topic.is_empty() {
            None
        } else {
            let image = node
                .create_subscription(
                    &image_topic(&node, &config.segmentation_topic)?,
                    Some(reliable(2)),
                )
                .map_err(dds("segmentation subscription"))?;
            let labels = node
                .create_subscription(
                    &topic(&node, &config.label_info_topic, msg::names::label_info())?,
                    Some(reliable(2)),
                )
                .map_err(dds("label info subscription"))?;
            Some(SegmentationTopics {
                image,
                labels,
                published: false,
            })
        };
        let latest = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        spawn_state_reader(joint_states, config.joint_names.clone(), &latest, &stop)?;
        let timeout = secs(config.connect_timeout_s);
        let started = Instant::now();
        let left = || timeout.saturating_sub(started.elapsed());
        let timeout_s = config.connect_timeout_s;
        let missing = |what: &str, name: &str| Ros2Error::NotFound {
            what: what.to_string(),
            name: name.to_string(),
            timeout_s,
        };
        if !wait_until(|| arm.goal_client().wait_for_service(&node), left())
            || !wait_until(|| arm.result_client().wait_for_service(&node), left())
        {
            return Err(missing(
                "the arm's FollowJointTrajectory action",
                &config.arm_action,
            ));
        }
        if !wait_until(|| gripper.goal_client().wait_for_service(&node), left())
            || !wait_until(|| gripper.result_client().wait_for_service(&node), left())
        {
            return Err(missing(
                "the gripper's GripperCommand action",
                &config.gripper_action,
            ));
        }
        if let Some(capture) = &capture
            && !wait_until(|| capture.wait_for_service(&node), left())
        {
            return Err(missing(
                "the camera's capture service",
                &config.capture_service,
            ));
        }
        let mut robot = Self {
            config,
            model,
            latest,
            stop,
            arm,
            gripper,
            colour,
            depth,
            camera_info,
            capture,
            segmentation,
            ground_truth,
            intrinsics: None,
            held: None,
            fault: None,
            node,
        };
        let first = poll_for(left(), || {
            Ok(robot.sample().filter(|s| s.joints.is_ok()).map(|_| ()))
        })?;
        if first.is_none() {
            return Err(missing(
                "a valid joint state",
                &robot.config.joint_state_topic,
            ));
        }
        if robot.capture.is_some() {
            robot
                .trigger_capture()
                .map_err(|e| Ros2Error::Camera(e.to_string()))?;
        }
        let info = poll_for(left(), || {
            Ok(robot
                .camera_info
                .take()
                .ok()
                .flatten()
                .map(|(info, _)| info))
        })?
        .ok_or_else(|| missing("the camera info", &robot.config.camera_info_topic))?;
        robot.intrinsics = Some(wire::intrinsics(&info)?);
        // A camera with segmentation published its label info with that first capture's images.
        if let Some(topics) = &mut robot.segmentation {
            let grace = SEGMENTATION_GRACE.min(left());
            topics.published = poll_for(grace, || {
                Ok(topics.labels.take().ok().flatten().map(|_| ()))
            })?
            .is_some();
        }
        Ok(robot)
    }

    /// Asks a served simulator whether its goal holds on its ground truth
    /// ([`Ros2Config::ground_truth_service`]); `None` when no such service answers (a real
    /// robot), within `wait`.
    ///
    /// # Errors
    /// A service that answers late or with something other than a [`GroundTruthReport`].
    pub fn ground_truth(&self, wait: Duration) -> Result<Option<GroundTruthReport>, Ros2Error> {
        let Some(client) = &self.ground_truth else {
            return Ok(None);
        };
        if !wait_until(|| client.wait_for_service(&self.node), wait) {
            return Ok(None);
        }
        let service = &self.config.ground_truth_service;
        let id = client
            .send_request(TriggerRequest::default())
            .map_err(dds(service))?;
        let timeout_s = self.config.capture_timeout_s;
        let response = poll_for(secs(timeout_s), || {
            Ok(match client.receive_response() {
                Ok(Some((rid, r))) if rid == id => Some(r),
                _ => None,
            })
        })?
        .ok_or_else(|| Ros2Error::NotFound {
            what: "the ground truth's answer".into(),
            name: service.clone(),
            timeout_s,
        })?;
        serde_json::from_str(&response.message).map_err(|e| {
            Ros2Error::Dds(format!(
                "{service} answered something other than a ground-truth report ({e})"
            ))
        })
    }

    fn sample(&self) -> Option<StateSample> {
        self.latest
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// The current joint state if it is recent and valid, else why motion is refused.
    fn fresh_joints(&self) -> Result<JointVector, RobotError> {
        let topic = &self.config.joint_state_topic;
        let sample = self.sample().ok_or_else(|| {
            RobotError::Fault(format!("no joint state received on {topic}; nothing moved"))
        })?;
        let age = sample.received.elapsed().as_secs_f64();
        if age > self.config.joint_state_max_age_s {
            return Err(RobotError::Fault(format!(
                "the joint state on {topic} is {age:.2} s old (the bound is {:.2} s): the driver stopped publishing; nothing moved",
                self.config.joint_state_max_age_s
            )));
        }
        sample.joints.map_err(|e| {
            RobotError::Fault(format!(
                "unusable joint state on {topic}: {e}; nothing moved"
            ))
        })
    }

    /// A joint state received after `after`, valid.
    fn joints_after(&self, after: Instant, timeout: Duration) -> Result<JointVector, RobotError> {
        let sample = poll_for(timeout, || Ok(self.sample().filter(|s| s.received > after)))
            .ok()
            .flatten()
            .ok_or_else(|| {
                RobotError::Fault(format!(
                    "no joint state arrived on {} after the motion",
                    self.config.joint_state_topic
                ))
            })?;
        sample.joints.map_err(|e| {
            RobotError::Fault(format!(
                "unusable joint state on {}: {e}",
                self.config.joint_state_topic
            ))
        })
    }

    fn refuse_if_faulted(&self) -> Result<(), RobotError> {
        match &self.fault {
            Some(fault) => Err(RobotError::Fault(format!(
                "the arm was stopped after a driver fault ({fault}); it takes no further command. Check the robot, then restart"
            ))),
            None => Ok(()),
        }
    }

    /// Latches `fault`: the backend commands nothing after it.
    fn fail(&mut self, fault: String) -> RobotError {
        self.fault = Some(fault.clone());
        RobotError::Fault(fault)
    }

    /// Checks every sample's tool position against the workspace box.
    fn check_workspace(&self, trajectory: &Trajectory) -> Result<(), RobotError> {
        for (k, p) in trajectory.points.iter().enumerate() {
            let q: JointVector = p.positions.as_slice().try_into().map_err(|_| {
                RobotError::Malformed(format!("point {k} has {} positions", p.positions.len()))
            })?;
            let tool = self.model.base_from_tool(&q).translation.vector;
            let flange = self.model.base_from_flange(&q).translation.vector;
            for at in [tool, flange] {
                if !self.config.in_workspace(&at.into()) {
                    return Err(RobotError::OutsideWorkspace {
                        point: k,
                        position: [at.x, at.y, at.z],
                    });
                }
            }
        }
        Ok(())
    }

    fn goal(&self, trajectory: &Trajectory) -> FollowJointTrajectoryGoal {
        let points = trajectory
            .points
            .iter()
            .map(|p| JointTrajectoryPoint {
                positions: p.positions.clone(),
                velocities: p.velocities.clone(),
                time_from_start: Time::from_secs_f64(p.time_from_start_s),
                ..JointTrajectoryPoint::default()
            })
            .collect();
        FollowJointTrajectoryGoal {
            trajectory: JointTrajectory {
                header: Header::default(),
                joint_names: self.config.joint_names.clone(),
                points,
            },
            goal_tolerance: self
                .config
                .joint_names
                .iter()
                .map(|n| JointTolerance {
                    name: n.clone(),
                    position: self.config.goal_tolerance_rad,
                    ..JointTolerance::default()
                })
                .collect(),
            goal_time_tolerance: Time::from_secs_f64(self.config.goal_time_tolerance_s),
            ..FollowJointTrajectoryGoal::default()
        }
    }

    /// Asks the camera driver to capture, when it has a capture service.
    fn trigger_capture(&self) -> Result<(), SensorError> {
        let Some(capture) = &self.capture else {
            return Ok(());
        };
        let service = &self.config.capture_service;
        let id = capture
            .send_request(TriggerRequest::default())
            .map_err(|e| SensorError::Device(format!("cannot call {service}: {e:?}")))?;
        let response = poll_for(secs(self.config.capture_timeout_s), || {
            Ok(match capture.receive_response() {
                Ok(Some((rid, r))) if rid == id => Some(r),
                _ => None,
            })
        })
        .ok()
        .flatten()
        .ok_or_else(|| {
            SensorError::Device(format!(
                "{service} did not answer within {} s",
                self.config.capture_timeout_s
            ))
        })?;
        if response.success {
            Ok(())
        } else {
            Err(SensorError::Device(format!(
                "{service} failed: {}",
                response.message
            )))
        }
    }

    /// Sends a gripper command for a finger gap and waits for its result.
    fn command_gripper(&mut self, gap_m: f64) -> Result<GripperCommandResult, RobotError> {
        self.refuse_if_faulted()?;
        let action = self.config.gripper_action.clone();
        let goal = GripperCommandGoal {
            command: GripperCommand {
                position: self.config.gripper_position(gap_m),
                max_effort: self.config.gripper_max_effort,
            },
        };
        let (status, result) = self.run_goal(
            |robot: &Self| robot.gripper.send_goal(goal).map_err(|e| format!("{e:?}")),
            |robot: &Self, id| {
                robot
                    .gripper
                    .request_result(id)
                    .map_err(|e| format!("{e:?}"))
            },
            |robot: &Self, id| {
                robot
                    .gripper
                    .receive_goal_response(id)
                    .ok()
                    .flatten()
                    .map(|r| r.accepted)
            },
            |robot: &Self, id| robot.gripper.receive_result(id).ok().flatten(),
            |robot: &Self, goal| drop(robot.gripper.cancel_goal(goal)),
            &action,
            secs(self.config.gripper_timeout_s),
        )?;
        if status != GoalStatusEnum::Succeeded {
            return Err(self.fail(format!("the gripper's {action} goal ended {status:?}")));
        }
        if !result.position.is_finite() {
            return Err(self.fail(format!(
                "the gripper's {action} result has position {}",
                result.position
            )));
        }
        Ok(result)
    }

    /// Sends one action goal and waits for its acceptance and its result; a missing answer,
    /// a rejection or a timeout latches a fault (after cancelling the goal in flight).
    #[allow(clippy::too_many_arguments)] // the two actions' clients have distinct types
    fn run_goal<R>(
        &mut self,
        send: impl Fn(
            &Self,
        ) -> Result<
            (
                ros2_client::service::RmwRequestId,
                ros2_client::action::GoalId,
            ),
            String,
        >,
        request_result: impl Fn(
            &Self,
            ros2_client::action::GoalId,
        ) -> Result<ros2_client::service::RmwRequestId, String>,
        response: impl Fn(&Self, ros2_client::service::RmwRequestId) -> Option<bool>,
        result: impl Fn(&Self, ros2_client::service::RmwRequestId) -> Option<(GoalStatusEnum, R)>,
        cancel: impl Fn(&Self, ros2_client::action::GoalId),
        action: &str,
        result_timeout: Duration,
    ) -> Result<(GoalStatusEnum, R), RobotError> {
        let (request, goal) =
            send(self).map_err(|e| self.fail(format!("cannot send the goal to {action}: {e}")))?;
        let accepted = poll_for(secs(self.config.goal_response_timeout_s), || {
            Ok(response(self, request))
        })
        .ok()
        .flatten();
        match accepted {
            None => {
                cancel(self, goal);
                return Err(self.fail(format!(
                    "{action} did not answer the goal within {} s",
                    self.config.goal_response_timeout_s
                )));
            }
            Some(false) => return Err(self.fail(format!("{action} rejected the goal"))),
            Some(true) => {}
        }
        let asked = request_result(self, goal)
            .map_err(|e| self.fail(format!("cannot ask {action} for its result: {e}")))?;
        match poll_for(result_timeout, || Ok(result(self, asked)))
            .ok()
            .flatten()
        {
            Some(done) => Ok(done),
            None => {
                cancel(self, goal);
                Err(self.fail(format!(
                    "{action} gave no result within {:.1} s; the goal was cancelled",
                    result_timeout.as_secs_f64()
                )))
            }
        }
    }
}

/// Reads the joint-state topic on a thread of its own, keeping the latest sample and when it
/// arrived, until `stop` is raised.
fn spawn_state_reader(
    joint_states: Subscription<JointState>,
    names: Vec<String>,
    latest: &Arc<Mutex<Option<StateSample>>>,
    stop: &Arc<AtomicBool>,
) -> Result<(), Ros2Error> {
    let (latest, stop) = (Arc::clone(latest), Arc::clone(stop));
    std::thread::Builder::new()
        .name("ros2-joint-states".into())
        .spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let mut newest = None;
                while let Ok(Some((state, _))) = joint_states.take() {
                    newest = Some(state);
                }
                match newest {
                    Some(state) => {
                        let joints = wire::arm_joints(&names, &state)
                            .map_err(|e| e.to_string())
                            .and_then(|q| {
                                q.as_slice()
                                    .try_into()
                                    .map_err(|_| "not six joints".to_string())
                            });
                        *latest.lock().unwrap_or_else(PoisonError::into_inner) =
                            Some(StateSample {
                                joints,
                                received: Instant::now(),
                            });
                    }
                    None => std::thread::sleep(POLL),
                }
            }
        })
        .map_err(|e| Ros2Error::Dds(format!("cannot start the joint-state thread: {e}")))?;
    Ok(())
}

impl Drop for Ros2Robot {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

impl Robot for Ros2Robot {
    /// The latest valid joint state (motion itself insists on a fresh one); empty before any.
    fn joint_positions(&self) -> Vec<f64> {
        match self.sample().map(|s| s.joints) {
            Some(Ok(q)) => q.to_vec(),
            _ => Vec::new(),
        }
    }

    fn execute(&mut self, trajectory: &Trajectory) -> Result<(), RobotError> {
        self.refuse_if_faulted()?;
        let current = self.fresh_joints()?;
        check_trajectory(&self.model, &current, trajectory)?;
        self.check_workspace(trajectory)?;
        let goal = self.goal(trajectory);
        let action = self.config.arm_action.clone();
        let timeout = secs(trajectory.duration_s() + self.config.result_margin_s);
        let (status, result) = self.run_goal(
            move |robot: &Self| {
                robot
                    .arm
                    .send_goal(goal.clone())
                    .map_err(|e| format!("{e:?}"))
            },
            |robot: &Self, id| robot.arm.request_result(id).map_err(|e| format!("{e:?}")),
            |robot: &Self, id| {
                robot
                    .arm
                    .receive_goal_response(id)
                    .ok()
                    .flatten()
                    .map(|r| r.accepted)
            },
            |robot: &Self, id| robot.arm.receive_result(id).ok().flatten(),
            |robot: &Self, goal| drop(robot.arm.cancel_goal(goal)),
            &action,
            timeout,
        )?;
        let finished = Instant::now();
        if status != GoalStatusEnum::Succeeded
            || result.error_code != follow_joint_trajectory_error::SUCCESSFUL
        {
            return Err(self.fail(format!(
                "{action} ended the trajectory {status:?} with error {} ({}): {}",
                result.error_code,
                follow_joint_trajectory_error::describe(result.error_code),
                result.error_string.chars().take(400).collect::<String>()
            )));
        }
        let end = trajectory
            .points
            .last()
            .map(|p| p.positions.clone())
            .unwrap_or_default();
        // The joint states received just after the result may have left the driver before the
        // arm stopped: the arm is off only if it stays off through the settling time.
        let settle = secs(self.config.goal_time_tolerance_s + self.config.joint_state_max_age_s);
        let off_from_end = |here: &JointVector| {
            (0..DOF)
                .map(|i| (here[i] - end[i]).abs())
                .fold(0.0, f64::max)
        };
        let tolerance = self.config.goal_tolerance_rad;
        let settled = poll_for(settle, || {
            Ok(self
                .sample()
                .filter(|s| s.received > finished)
                .and_then(|s| s.joints.ok())
                .filter(|here| off_from_end(here) <= tolerance))
        })
        .ok()
        .flatten();
        if settled.is_some() {
            return Ok(());
        }
        let here = self
            .joints_after(finished, Duration::ZERO)
            .map_err(|e| self.fail(e.to_string()))?;
        let off = off_from_end(&here);
        if off > tolerance {
            return Err(self.fail(format!(
                "{action} reported success but the arm is {off:.4} rad from the trajectory's end (tolerance {:.4} rad)",
                self.config.goal_tolerance_rad
            )));
        }
        Ok(())
    }

    /// Closes the fingers fully; the gap they stop at says whether something is between them.
    /// What is held is the execution layer's expectation: a gripper cannot see it.
    fn close_gripper(&mut self, expected: &ExpectedGrasp) -> Result<GraspReport, RobotError> {
        if let Some(held) = &self.held {
            return Err(RobotError::AlreadyHolding(held.object.clone()));
        }
        let result = self.command_gripper(0.0)?;
        let gap_m = self.config.gripper_gap_m(result.position);
        if gap_m < self.config.gripper_empty_gap_m {
            return Err(RobotError::Grasp(GraspFailure::NothingThere));
        }
        self.held = Some(Held {
            object: expected.object.clone(),
            tool_from_object: expected.tool_from_object,
        });
        Ok(GraspReport {
            object: expected.object.clone(),
            tool_from_object: expected.tool_from_object,
            width_m: gap_m,
        })
    }

    /// Opens the fingers; a released body is reported where the tool let it go (a real arm
    /// cannot see what it came to rest on: the table unless the camera says otherwise).
    fn open_gripper(&mut self, width_m: f64) -> Result<Option<ReleaseReport>, RobotError> {
        if !width_m.is_finite() || width_m < 0.0 {
            return Err(RobotError::Malformed(format!(
                "the finger opening {width_m} m is not a non-negative number"
            )));
        }
        self.command_gripper(width_m)?;
        let Some(held) = self.held.take() else {
            return Ok(None);
        };
        let q = self.fresh_joints()?;
        let at = (self.model.base_from_tool(&q) * held.tool_from_object)
            .translation
            .vector;
        Ok(Some(ReleaseReport {
            object: held.object,
            support: Support::Table,
            inside: None,
            toppled: false,
            position: [at.x, at.y, at.z],
        }))
    }

    fn held_object(&self) -> Option<String> {
        self.held.as_ref().map(|h| h.object.clone())
    }

    /// None: a real arm has no world model; the planner avoids what the camera saw.
    fn planning_scene(&self) -> Option<PlanningScene> {
        None
    }

    /// False: a gripper cannot see what a body came to rest on.
    fn observes_release(&self) -> bool {
        false
    }
}

impl WristCamera for Ros2Robot {
    fn mount(&self) -> CameraMount {
        CameraMount {
            flange_from_camera: self.config.flange_from_camera.flange_from_camera(),
            intrinsics: self.intrinsics.unwrap_or_else(Intrinsics::small),
        }
    }

    /// Takes the next colour and depth images with the same stamp (after a capture request
    /// when the camera has a capture service), at the arm's current joint state.
    fn capture(&mut self) -> Result<Frame, SensorError> {
        let device = |e: wire::WireError| SensorError::Device(e.to_string());
        let q = self
            .fresh_joints()
            .map_err(|e| SensorError::Device(e.to_string()))?;
        // What arrived before this capture was seen from elsewhere.
        while let Ok(Some(_)) = self.colour.take() {}
        while let Ok(Some(_)) = self.depth.take() {}
        if let Some(topics) = &self.segmentation {
            while let Ok(Some(_)) = topics.image.take() {}
            while let Ok(Some(_)) = topics.labels.take() {}
        }
        self.trigger_capture()?;
        let (mut colour, mut depth): (Option<Image>, Option<Image>) = (None, None);
        let (mut ids, mut labels): (Option<Image>, Option<LabelInfo>) = (None, None);
        let wants_segmentation = self.segmentation.as_ref().is_some_and(|t| t.published);
        let pair = poll_for(secs(self.config.capture_timeout_s), || {
            while let Ok(Some((info, _))) = self.camera_info.take() {
                self.intrinsics =
                    Some(wire::intrinsics(&info).map_err(|e| Ros2Error::Camera(e.to_string()))?);
            }
            while let Ok(Some((image, _))) = self.colour.take() {
                colour = Some(image);
            }
            while let Ok(Some((image, _))) = self.depth.take() {
                depth = Some(image);
            }
            if let Some(topics) = &self.segmentation {
                while let Ok(Some((image, _))) = topics.image.take() {
                    ids = Some(image);
                }
                while let Ok(Some((info, _))) = topics.labels.take() {
                    labels = Some(info);
                }
            }
            let segmented = |stamp: &Time| {
                !wants_segmentation
                    || ids.as_ref().is_some_and(|i| i.header.stamp == *stamp)
                        && labels.as_ref().is_some_and(|l| l.header.stamp == *stamp)
            };
            Ok(match (&colour, &depth) {
                (Some(c), Some(d))
                    if c.header.stamp == d.header.stamp && segmented(&c.header.stamp) =>
                {
                    Some((c.clone(), d.clone()))
                }
                _ => None,
            })
        })
        .map_err(|e| SensorError::Device(e.to_string()))?;
        let (colour, depth) = pair.ok_or_else(|| {
            let segmentation = if wants_segmentation {
                format!(
                    " (and the label image and info on {} and {})",
                    self.config.segmentation_topic, self.config.label_info_topic
                )
            } else {
                String::new()
            };
            SensorError::Device(format!(
                "no colour and depth images with the same stamp on {} and {}{segmentation} within {} s",
                self.config.colour_topic, self.config.depth_topic, self.config.capture_timeout_s
            ))
        })?;
        let intrinsics = self.intrinsics.ok_or_else(|| {
            SensorError::Device(format!(
                "no camera info on {}",
                self.config.camera_info_topic
            ))
        })?;
        let rgb = wire::colour_image(&colour, &intrinsics).map_err(device)?;
        let depth = wire::depth_image(&depth, &intrinsics).map_err(device)?;
        let ground_truth = match (wants_segmentation, &ids, &labels) {
            (true, Some(ids), Some(labels)) => {
                Some(wire::segmentation(ids, labels, &intrinsics).map_err(device)?)
            }
            _ => None,
        };
        Ok(Frame {
            rgb,
            depth,
            intrinsics,
            base_from_camera: self.model.base_from_flange(&q)
                * self.config.flange_from_camera.flange_from_camera(),
            ground_truth,
        })
    }
}
