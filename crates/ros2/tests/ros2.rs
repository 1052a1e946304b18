//! The ROS 2 backend against the simulator served over ROS 2, and against drivers that fail.
//!
//! Every test runs its DDS participants inside a network namespace of its own with only
//! loopback (multicast discovery never leaves it): the test re-executes its own binary under
//! `unshare -n`, the inner run marked by an environment variable. Where `unshare` is not
//! permitted the test fails saying so.

use graspgraph_execution::{Executor, PlaceTarget, RobotModel};
use graspgraph_ros2::msg::{self, JointState};
use graspgraph_ros2::{Ros2Config, Ros2Robot, ServedLocally, serve};
use graspgraph_sim::robot::SimRobot;
use graspgraph_sim::scenario::Scenario;
use graspgraph_types::{Frame, Point3, Robot, RobotError, Trajectory, WristCamera};
use ros2_client::action::{ActionServerQosPolicies, AsyncActionServer, GoalEndStatus};
use ros2_client::service::ServiceMapping;
use ros2_client::{Context, Name, NodeName, NodeOptions};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const INNER: &str = "GRASPGRAPH_ROS2_TEST_NETNS";

/// Whether this process is the namespaced run of `test`; otherwise runs it there and checks
/// that it passed.
fn in_own_network(test: &str) -> bool {
    if std::env::var_os(INNER).is_some() {
        return true;
    }
    // One namespace at a time: the DDS stacks of parallel tests would share two cores.
    static SERIAL: Mutex<()> = Mutex::new(());
    let _one = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let exe = std::env::current_exe().expect("the test binary knows its path");
    let script = "ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo && exec \"$0\" --exact \"$1\" --nocapture --test-threads=1";
    let status = std::process::Command::new("unshare")
        .args(["-n", "sh", "-c", script])
        .arg(&exe)
        .arg(test)
        .env(INNER, "1")
        .status();
    match status {
        Err(e) => panic!(
            "cannot run `unshare -n` ({e}): the ROS 2 tests need a network namespace of their own (root or CAP_SYS_ADMIN) so that DDS discovery stays on loopback"
        ),
        Ok(s) => assert!(
            s.success(),
            "`{test}` failed inside its network namespace ({s}); if unshare or ip was refused, run the tests as root or with CAP_SYS_ADMIN and CAP_NET_ADMIN"
        ),
    }
    false
}

fn config() -> Ros2Config {
    Ros2Config {
        connect_timeout_s: 20.0,
        goal_response_timeout_s: 2.0,
        ..Ros2Config::default()
    }
}

fn served_exp1a() -> (Arc<Mutex<SimRobot>>, graspgraph_ros2::Served) {
    let trial = Scenario::embedded("exp1a")
        .expect("exp1a is embedded")
        .trial(0, 1)
        .expect("exp1a lays out");
    let sim = Arc::new(Mutex::new(trial.robot(1)));
    let served = serve(Arc::clone(&sim), &config()).expect("the simulator serves");
    (sim, served)
}

#[test]
fn the_client_picks_and_places_on_the_served_simulator() {
    if !in_own_network("the_client_picks_and_places_on_the_served_simulator") {
        return;
    }
    let trial = Scenario::embedded("exp1a")
        .expect("exp1a is embedded")
        .trial(0, 1)
        .expect("exp1a lays out");
    let mut robot = ServedLocally::start(trial.robot(1), &config(), RobotModel::ur10e())
        .expect("serves and connects");
    let served_q = robot.served().joint_positions();
    let read_q = robot.client().joint_positions();
    assert!(
        served_q
            .iter()
            .zip(&read_q)
            .all(|(a, b)| (a - b).abs() < 1e-12)
    );
    let frame: Frame = robot.capture().expect("a frame over ROS 2");
    let direct = robot.served().capture().expect("a frame in process");
    assert_eq!(frame.rgb.dimensions(), direct.rgb.dimensions());
    assert_eq!(frame.intrinsics, direct.intrinsics);
    // The simulator's segmentation travels with the frame, for its stand-in VLM.
    assert_eq!(frame.ground_truth, direct.ground_truth);
    assert!(frame.ground_truth.is_some());
    assert!(
        (frame.base_from_camera.translation.vector - direct.base_from_camera.translation.vector)
            .norm()
            < 1e-9
    );

    let orange = robot
        .served()
        .world()
        .centroid("orange")
        .expect("an orange");
    let executor = Executor::new(RobotModel::ur10e());
    // Planned on the simulator's ground truth: this test is about the wire, not perception.
    let mut scene = robot
        .planning_scene()
        .expect("the simulator's ground truth");
    let grasp = executor
        .pick(&mut robot, &mut scene, "orange", orange)
        .expect("picks over ROS 2");
    assert_eq!(grasp.object, "orange");
    assert!(
        (0.05..0.1).contains(&grasp.width_m),
        "gap {}",
        grasp.width_m
    );
    assert_eq!(robot.served().held_object().as_deref(), Some("orange"));
    let target = Point3::new(orange.x + 0.15, orange.y, orange.z);
    let release = executor
        .place(
            &mut robot,
            &mut scene,
            &PlaceTarget {
                point: target,
                onto: None,
            },
        )
        .expect("places over ROS 2");
    assert_eq!(release.object, "orange");
    let truth = robot
        .served()
        .world()
        .centroid("orange")
        .expect("the orange");
    assert!(robot.served().held_object().is_none());
    assert!(
        (truth.xy() - target.xy()).norm() < 0.02,
        "the orange lies at {truth} on the simulator, asked {target}"
    );
    assert!(
        (Point3::from(release.position).xy() - truth.xy()).norm() < 0.02,
        "reported {:?}, true {truth}",
        release.position
    );
}

/// A node of a peer the test plays (a driver, a publisher), on the default domain.
fn peer_node(name: &str) -> ros2_client::Node {
    Context::new()
        .expect("DDS")
        .new_node(NodeName::new("/", name).expect("name"), NodeOptions::new())
        .expect("node")
}

/// The `sensor_msgs/JointState` topic `name` with ROS 2's default QoS.
fn joint_state_topic(node: &ros2_client::Node, name: &str) -> ros2_client::dds::rustdds::Topic {
    node.create_topic(
        &Name::parse(name).expect("name"),
        ros2_client::MessageTypeName::new("sensor_msgs", "JointState"),
        &ros2_client::QosProfile::publisher_default(),
    )
    .expect("topic")
}

/// A fake arm driver on the default action name whose every goal gets `answer`.
fn fake_arm(answer: &'static str) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut node = peer_node("fake_arm");
        let spinner = node.spinner().expect("spinner");
        std::thread::spawn(move || futures::executor::block_on(spinner.spin()));
        let qos = ros2_client::QosProfile::publisher_default();
        let server = AsyncActionServer::new(
            node.create_action_server::<msg::FollowJointTrajectoryGoal, msg::FollowJointTrajectoryResult, msg::FollowJointTrajectoryFeedback>(
                ServiceMapping::Enhanced,
                &Name::parse(&config().arm_action).expect("name"),
                &ros2_client::ActionTypeName::new("control_msgs", "FollowJointTrajectory"),
                ActionServerQosPolicies {
                    goal_service: qos.clone(),
                    result_service: qos.clone(),
                    cancel_service: qos.clone(),
                    feedback_publisher: qos.clone(),
                    status_publisher: qos,
                },
            )
            .expect("server"),
        );
        futures::executor::block_on(async {
            loop {
                let Ok(handle) = server.receive_new_goal().await else {
                    continue;
                };
                match answer {
                    "reject" => drop(server.reject_goal(handle).await),
                    "silent" => {}
                    "lie" => {
                        // Success, while the arm never moves.
                        let accepted = server.accept_goal(handle).await.expect("accept");
                        let executing = server
                            .start_executing_goal(accepted)
                            .await
                            .expect("execute");
                        let result = msg::FollowJointTrajectoryResult {
                            error_code: msg::follow_joint_trajectory_error::SUCCESSFUL,
                            error_string: String::new(),
                        };
                        drop(
                            server
                                .send_result_response(executing, GoalEndStatus::Succeeded, result)
                                .await,
                        );
                    }
                    _ => {
                        let accepted = server.accept_goal(handle).await.expect("accept");
                        let executing = server
                            .start_executing_goal(accepted)
                            .await
                            .expect("execute");
                        let result = msg::FollowJointTrajectoryResult {
                            error_code: msg::follow_joint_trajectory_error::PATH_TOLERANCE_VIOLATED,
                            error_string: "protective stop".into(),
                        };
                        drop(
                            server
                                .send_result_response(executing, GoalEndStatus::Aborted, result)
                                .await,
                        );
                    }
                }
            }
        });
    })
}

/// The simulator served on other names, with a fake arm driver on the client's arm action.
fn with_fake_arm(
    answer: &'static str,
) -> (Arc<Mutex<SimRobot>>, graspgraph_ros2::Served, Ros2Robot) {
    let trial = Scenario::embedded("exp1a")
        .expect("exp1a")
        .trial(0, 1)
        .expect("lays out");
    let sim = Arc::new(Mutex::new(trial.robot(1)));
    let elsewhere = Ros2Config {
        arm_action: "/unused/follow_joint_trajectory".into(),
        ..config()
    };
    let served = serve(Arc::clone(&sim), &elsewhere).expect("serves");
    fake_arm(answer);
    let client = Ros2Robot::connect(config(), RobotModel::ur10e()).expect("connects");
    (sim, served, client)
}

/// A short, valid motion of the wrist from where the arm is.
fn nudge(client: &Ros2Robot) -> Trajectory {
    let q = client.joint_positions();
    let mut end = q.clone();
    end[5] += 0.05;
    Trajectory {
        points: vec![
            graspgraph_types::TrajectoryPoint {
                time_from_start_s: 0.0,
                positions: q,
                velocities: vec![0.0; 6],
            },
            graspgraph_types::TrajectoryPoint {
                time_from_start_s: 0.5,
                positions: end,
                velocities: vec![0.0; 6],
            },
        ],
    }
}

/// One fake driver per namespace: each case is a test of its own.
fn a_failed_goal_is_a_fault_and_nothing_more_is_sent(answer: &'static str, says: &str) {
    let (sim, served, mut client) = with_fake_arm(answer);
    let before = sim.lock().expect("sim").joint_positions();
    let trajectory = nudge(&client);
    let error = client
        .execute(&trajectory)
        .expect_err("the driver fails the goal");
    assert!(
        matches!(&error, RobotError::Fault(m) if m.contains(says)),
        "{answer}: {error}"
    );
    let again = client
        .execute(&trajectory)
        .expect_err("stopped after the fault");
    assert!(again.to_string().contains("no further command"), "{again}");
    assert_eq!(sim.lock().expect("sim").joint_positions(), before);
    drop((client, served));
}

#[test]
fn a_rejected_goal_is_a_fault_and_nothing_more_is_sent() {
    if in_own_network("a_rejected_goal_is_a_fault_and_nothing_more_is_sent") {
        a_failed_goal_is_a_fault_and_nothing_more_is_sent("reject", "rejected the goal");
    }
}

#[test]
fn an_aborted_goal_is_a_fault_naming_the_drivers_error() {
    if in_own_network("an_aborted_goal_is_a_fault_naming_the_drivers_error") {
        a_failed_goal_is_a_fault_and_nothing_more_is_sent(
            "abort",
            "Aborted with error -4 (path tolerance violated): protective stop",
        );
    }
}

/// The joint states are waited on through the settling time before a success is doubted (the
/// first received after the result may have left the driver before the arm stopped), and a
/// success they never bear out is still a fault.
#[test]
fn a_success_the_joint_states_never_bear_out_is_a_fault() {
    if in_own_network("a_success_the_joint_states_never_bear_out_is_a_fault") {
        a_failed_goal_is_a_fault_and_nothing_more_is_sent(
            "lie",
            "reported success but the arm is 0.0500 rad from the trajectory's end",
        );
    }
}

#[test]
fn a_driver_that_never_answers_is_a_fault_after_its_deadline() {
    if in_own_network("a_driver_that_never_answers_is_a_fault_after_its_deadline") {
        a_failed_goal_is_a_fault_and_nothing_more_is_sent(
            "silent",
            "did not answer the goal within 2 s",
        );
    }
}

fn publish_states(states: Vec<JointState>, every: Duration, stop_after: Option<usize>) {
    std::thread::spawn(move || {
        let mut node = peer_node("fake_states");
        let topic = joint_state_topic(&node, "/joint_states");
        let publisher = node
            .create_publisher::<JointState>(&topic, None)
            .expect("publisher");
        for k in 0.. {
            if stop_after.is_some_and(|n| k >= n) {
                std::thread::sleep(Duration::from_secs(600));
            }
            drop(publisher.publish(states[k % states.len()].clone()));
            std::thread::sleep(every);
        }
    });
}

#[test]
fn a_stale_nan_or_unknown_joint_state_refuses_motion() {
    if !in_own_network("a_stale_nan_or_unknown_joint_state_refuses_motion") {
        return;
    }
    // The simulator serves on another joint-state topic; the client's is fed by hand.
    let trial = Scenario::embedded("exp1a")
        .expect("exp1a")
        .trial(0, 1)
        .expect("lays out");
    let sim = Arc::new(Mutex::new(trial.robot(1)));
    let q = sim.lock().expect("sim").joint_positions();
    let served = serve(
        Arc::clone(&sim),
        &Ros2Config {
            joint_state_topic: "/sim/joint_states".into(),
            ..config()
        },
    )
    .expect("serves");
    let good = JointState {
        name: graspgraph_ros2::UR_JOINT_NAMES
            .iter()
            .map(|n| n.to_string())
            .collect(),
        position: q.clone(),
        ..JointState::default()
    };
    let mut nan = good.clone();
    nan.position[1] = f64::NAN;
    let mut unknown = good.clone();
    unknown.name = (1..=6).map(|i| format!("joint_{i}")).collect();
    // Good states, then nothing: the state goes stale.
    publish_states(vec![good.clone()], Duration::from_millis(5), Some(40));
    let mut client = Ros2Robot::connect(config(), RobotModel::ur10e()).expect("connects");
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs_f64(config().joint_state_max_age_s + 0.5) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let trajectory = nudge(&client);
    let stale = client.execute(&trajectory).expect_err("stale");
    assert!(stale.to_string().contains("s old"), "{stale}");
    for (bad, says) in [
        (nan, "not a finite angle"),
        (unknown, "has no joint 'shoulder_pan_joint'"),
    ] {
        // Each bad publisher falls silent before the next starts, the last state still fresh.
        publish_states(vec![bad], Duration::from_millis(5), Some(40));
        std::thread::sleep(Duration::from_millis(300));
        let error = client.execute(&trajectory).expect_err("unusable state");
        assert!(error.to_string().contains(says), "{error}");
    }
    assert_eq!(
        sim.lock().expect("sim").joint_positions(),
        q,
        "the arm never moved"
    );
    drop(served);
}

/// The Python peer (Cyclone DDS from PyPI, installed by `./dev test` into
/// `.cache/pip-cyclonedds`) running `role` on `topic` for `seconds`.
fn cyclonedds_peer(role: &str, topic: &str, seconds: f64) -> std::process::Child {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let packages = root.join(".cache/pip-cyclonedds");
    assert!(
        packages.join("cyclonedds").is_dir(),
        "the ROS 2 tests' peer is not installed in {}: run ./dev test (or scripts/setup-ros2-peer.sh)",
        packages.display()
    );
    std::process::Command::new("python3")
        .arg(root.join("crates/ros2/tests/cyclonedds_peer.py"))
        .args([role, topic, &seconds.to_string()])
        .env("PYTHONPATH", packages)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("python3 runs the peer")
}

/// The wire types against a DDS that is not ours: Cyclone DDS hears the served simulator's
/// `/joint_states` with the six UR10e joint names at the served rate, and a JointState that
/// Cyclone publishes (joints out of order, a gripper joint among them) reads here by name.
#[test]
fn a_third_party_dds_peer_reads_the_served_joint_states_and_writes_ones_we_read() {
    if !in_own_network(
        "a_third_party_dds_peer_reads_the_served_joint_states_and_writes_ones_we_read",
    ) {
        return;
    }
    let (_sim, _served) = served_exp1a();
    let listen_s = 3.0;
    let listener = cyclonedds_peer("listen", "/joint_states", listen_s);
    let mut publisher = cyclonedds_peer("publish", "/peer_joint_states", 10.0);

    let mut node = peer_node("interop_reader");
    let topic = joint_state_topic(&node, "/peer_joint_states");
    let reader = node
        .create_subscription::<JointState>(&topic, None)
        .expect("subscription");
    let names: Vec<String> = graspgraph_ros2::UR_JOINT_NAMES
        .iter()
        .map(|n| n.to_string())
        .collect();
    let deadline = Instant::now() + Duration::from_secs(10);
    let read = loop {
        if let Ok(Some((state, _))) = reader.take() {
            break Some(state);
        }
        if Instant::now() > deadline {
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    drop(publisher.kill());
    drop(publisher.wait());
    let state = read.expect("a JointState from Cyclone DDS within 10 s");
    let joints = graspgraph_ros2::wire::arm_joints(&names, &state).expect("the arm's joints");
    assert_eq!(joints, vec![0.1, -0.2, 0.3, 0.4, -0.5, 0.6]);
    assert_eq!(state.header.frame_id, "base");

    let heard = listener.wait_with_output().expect("the listener ends");
    let line = String::from_utf8_lossy(&heard.stdout);
    let summary: serde_json::Value =
        serde_json::from_str(line.trim()).unwrap_or_else(|e| panic!("{e}: {line}"));
    assert_eq!(
        summary["names"],
        serde_json::json!(graspgraph_ros2::UR_JOINT_NAMES)
    );
    // 200 Hz served; discovery takes part of the listening time.
    let messages = summary["messages"].as_u64().unwrap_or(0);
    assert!(
        messages as f64 >= 0.25 * graspgraph_ros2::JOINT_STATE_RATE_HZ * listen_s,
        "{summary}"
    );
}
