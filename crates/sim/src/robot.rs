//! The simulated robot: a UR10e (the execution layer's [`RobotModel`]) with an RG6 gripper and a
//! wrist camera, acting on a [`World`]. Implements [`Robot`] and [`WristCamera`].
//!
//! `execute` refuses a trajectory that is malformed, does not start at the current joint state or
//! breaks a position or velocity limit, before moving. While the arm moves, every body its links,
//! its gripper or the held body sweep through is pushed aside or knocked over. `capture` renders
//! the world from the camera's pose; a held body hangs in front of the lens and shows in the image.

use crate::geometry::Capsule;
use crate::render::{self, RenderOptions};
use crate::world::{Contacts, Gripper, World};
use graspgraph_execution::{DOF, JointVector, RobotModel, check_trajectory, top_down};
use graspgraph_types::{
    CameraMount, ExpectedGrasp, Frame, GraspFailure, GraspReport, Intrinsics, Isometry3,
    PlanningScene, ReleaseReport, Robot, RobotError, SensorError, Trajectory, Vector3, WristCamera,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Largest joint step between the arm poses at which sweeps are checked, radians.
const SWEEP_STEP_RAD: f64 = 0.01;

/// The wrist camera's default mounting: beside the gripper on the flange, 75 mm off the tool
/// axis and 60 mm out from the flange plate, looking along the tool axis.
pub fn default_flange_from_camera() -> Isometry3 {
    Isometry3::translation(0.075, 0.0, 0.06)
}

/// The simulated UR10e with its gripper, camera and world.
#[derive(Debug, Clone)]
pub struct SimRobot {
    world: World,
    model: RobotModel,
    /// `model` with the fingers as they are now (what sweeps through the world).
    fingers: RobotModel,
    joints: JointVector,
    mount: CameraMount,
    gripper: Gripper,
    slip_probability: f64,
    render_options: RenderOptions,
    rng: ChaCha8Rng,
    captures: u64,
    /// Trajectories executed so far.
    trajectories: u64,
}

impl SimRobot {
    /// A robot over `world` in its ready pose (tool pointing down 0.5 m above the table's centre),
    /// with the small camera preset, no slip, and randomness from `seed`.
    pub fn new(world: World, seed: u64) -> Self {
        let model = RobotModel::ur10e();
        let table = world.table();
        let ready = Isometry3::from_parts(
            Vector3::new(table.centre_xy[0], table.centre_xy[1], table.height_m + 0.5).into(),
            top_down(0.0),
        );
        let seed_joints = [0.0, -1.2, 1.6, -1.97, -1.57, 0.0];
        let joints = model
            .ik_solutions(&ready, &seed_joints)
            .into_iter()
            .next()
            .unwrap_or(seed_joints);
        Self {
            world,
            fingers: model.clone(),
            model,
            joints,
            mount: CameraMount {
                flange_from_camera: default_flange_from_camera(),
                intrinsics: Intrinsics::small(),
            },
            gripper: Gripper::default(),
            slip_probability: 0.0,
            render_options: RenderOptions {
                seed,
                ..RenderOptions::default()
            },
            rng: ChaCha8Rng::seed_from_u64(seed),
            captures: 0,
            trajectories: 0,
        }
    }

    /// Uses the given camera intrinsics (e.g. [`Intrinsics::zivid2`]).
    pub fn with_intrinsics(mut self, intrinsics: Intrinsics) -> Self {
        self.mount.intrinsics = intrinsics;
        self
    }

    /// Makes each grasp slip out with this probability (seeded), for fault tests.
    pub fn with_slip_probability(mut self, probability: f64) -> Self {
        self.slip_probability = probability.clamp(0.0, 1.0);
        self
    }

    /// Uses these depth-noise settings (the seed is kept from [`SimRobot::new`] unless set here).
    pub fn with_render_options(mut self, options: RenderOptions) -> Self {
        self.render_options = options;
        self
    }

    /// Puts the arm at `joints` without moving through the world (initial setup only).
    pub fn with_joints(mut self, joints: JointVector) -> Self {
        self.joints = joints;
        self
    }

    /// How many trajectories the arm has executed (each segment of a pick or place, each move
    /// to a vantage point): zero means the arm never moved.
    pub fn trajectories_executed(&self) -> u64 {
        self.trajectories
    }

    /// The world, for ground-truth queries.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The arm's model (kinematics, limits).
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// Current TCP pose in the base frame.
    pub fn base_from_tool(&self) -> Isometry3 {
        self.model.base_from_tool(&self.joints)
    }

    /// Current camera pose in the base frame.
    pub fn base_from_camera(&self) -> Isometry3 {
        self.model.base_from_flange(&self.joints) * self.mount.flange_from_camera
    }

    /// Moves the arm to `q`, carrying the held body and sweeping bodies out of the way; adds
    /// what it touched on the way to `touched`.
    fn step_to(&mut self, q: JointVector, touched: &mut Contacts) {
        self.joints = q;
        let tool = self.base_from_tool();
        self.world.carry(&tool);
        let (mut base, mut arm, mut gripper) = (Vec::new(), Vec::new(), Vec::new());
        for c in self.fingers.link_capsules(&q) {
            let capsule = Capsule {
                a: c.a,
                b: c.b,
                radius: c.radius,
            };
            // What the flange carries (the gripper and its fingers); the base stands on the
            // table.
            match self.fingers.links[c.link].frame {
                0 => base.push(capsule),
                f if f == DOF + 1 => gripper.push(capsule),
                _ => arm.push(capsule),
            }
        }
        let tcp = [tool.translation.vector.x, tool.translation.vector.y];
        for body in self.world.contacts(&arm, &gripper, tcp) {
            if !touched.contains(&body) {
                touched.push(body);
            }
        }
        arm.extend(base);
        self.world.sweep(&arm, &gripper, tcp);
    }
}

impl Robot for SimRobot {
    fn joint_positions(&self) -> Vec<f64> {
        self.joints.to_vec()
    }

    fn execute(&mut self, trajectory: &Trajectory) -> Result<(), RobotError> {
        check_trajectory(&self.model, &self.joints, trajectory)?;
        let mut touched = Contacts::new();
        self.trajectories += 1;
        let mut current = self.joints;
        for p in &trajectory.points {
            let mut target = [0.0; DOF];
            target.copy_from_slice(&p.positions);
            let span = (0..DOF)
                .map(|i| (target[i] - current[i]).abs())
                .fold(0.0, f64::max);
            let steps = ((span / SWEEP_STEP_RAD).ceil() as usize).max(1);
            for s in 1..=steps {
                let f = s as f64 / steps as f64;
                let mut q = [0.0; DOF];
                for i in 0..DOF {
                    q[i] = current[i] + (target[i] - current[i]) * f;
                }
                self.step_to(q, &mut touched);
            }
            current = target;
        }
        self.world.record_collisions(touched);
        Ok(())
    }

    /// Reports the body between the fingers, the ground truth, whatever `_expected` says.
    fn close_gripper(&mut self, _expected: &ExpectedGrasp) -> Result<GraspReport, RobotError> {
        if let Some(held) = self.world.held() {
            return Err(RobotError::AlreadyHolding(held.to_string()));
        }
        let tool = self.base_from_tool();
        let report = self.world.grasp(&tool, &self.gripper);
        // The fingers close on the body, or all the way when there is nothing between them.
        self.fingers = self
            .model
            .with_finger_opening(report.as_ref().map_or(0.0, |r| r.width_m));
        let report = report?;
        if self.slip_probability > 0.0 && self.rng.random::<f64>() < self.slip_probability {
            self.world
                .release(&tool)
                .map_err(|e| RobotError::Fault(e.to_string()))?;
            return Err(RobotError::Grasp(GraspFailure::Slipped {
                object: report.object,
            }));
        }
        Ok(report)
    }

    fn open_gripper(&mut self, width_m: f64) -> Result<Option<ReleaseReport>, RobotError> {
        if !width_m.is_finite() {
            return Err(RobotError::Malformed(format!(
                "the finger opening {width_m} m is not a finite number"
            )));
        }
        self.fingers = self.model.with_finger_opening(width_m);
        if self.world.held().is_none() {
            return Ok(None);
        }
        let tool = self.base_from_tool();
        self.world
            .release(&tool)
            .map(Some)
            .map_err(|_| RobotError::NotHolding)
    }

    fn held_object(&self) -> Option<String> {
        self.world.held().map(str::to_string)
    }

    /// The simulator's ground truth.
    fn planning_scene(&self) -> Option<PlanningScene> {
        Some(self.world.planning_scene(&self.base_from_tool()))
    }
}

impl WristCamera for SimRobot {
    fn mount(&self) -> CameraMount {
        self.mount
    }

    /// Renders the truth, held body included: refusing the camera while holding is the
    /// perception layer's rule, not the sensor's.
    fn capture(&mut self) -> Result<Frame, SensorError> {
        self.captures += 1;
        let options = RenderOptions {
            seed: self.render_options.seed ^ self.captures.wrapping_mul(0x9E37_79B9),
            ..self.render_options
        };
        Ok(render::render(
            &self.world,
            &self.base_from_camera(),
            &self.mount.intrinsics,
            &options,
        ))
    }
}
