//! The robot as a value: kinematic chain, limits, tool offset, gripper and collision capsules.
//!
//! A [`RobotModel`] is a chain of revolute joints in URDF form (a fixed origin, then a rotation
//! about the joint's axis). The UR10e preset ([`RobotModel::ur10e`]) is built from the official
//! Denavit–Hartenberg parameters and carries them, which enables the closed-form inverse
//! kinematics; a model loaded from URDF ([`RobotModel::from_urdf_str`]) uses the numeric solver.
//!
//! Frames: the base frame is the DH base of the arm (z up along the shoulder-pan axis; at all-zero
//! joints the arm stretches along −x). `base_from_flange` is the tool flange (ISO 9409 plate),
//! `base_from_tool` the tool centre point (TCP) between the gripper's finger pads, z pointing out
//! of the flange (down for a top-down grasp).

use crate::{Isometry3, Point3, Vector3};
use nalgebra::{Translation3, Unit, UnitQuaternion};
use std::f64::consts::PI;

/// Number of joints of the arms this crate plans for.
pub const DOF: usize = 6;

/// Joint positions (radians), shoulder pan first.
pub type JointVector = [f64; DOF];

/// One revolute joint: where its axis sits on the previous link, and its limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Joint name (UR: `shoulder_pan`, `shoulder_lift`, `elbow`, `wrist_1`, `wrist_2`, `wrist_3`).
    pub name: String,
    /// Pose of the joint frame in the previous link's frame at zero angle.
    pub parent_from_joint: Isometry3,
    /// Rotation axis in the joint frame (unit).
    pub axis: Unit<Vector3>,
    /// Lower position limit, radians.
    pub lower_rad: f64,
    /// Upper position limit, radians.
    pub upper_rad: f64,
    /// Nominal (rated) velocity limit, rad/s, before the safety scale.
    pub max_velocity_rad_s: f64,
    /// Nominal acceleration limit, rad/s², before the safety scale.
    pub max_acceleration_rad_s2: f64,
}

/// The UR-family Denavit–Hartenberg parameters (standard convention), metres and radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UrDh {
    /// Link offsets d1..d6 (d2 = d3 = 0).
    pub d: [f64; DOF],
    /// Link lengths a1..a6 (only a2, a3 non-zero).
    pub a: [f64; DOF],
    /// Link twists α1..α6.
    pub alpha: [f64; DOF],
}

impl UrDh {
    /// The official UR10e parameters.
    pub fn ur10e() -> Self {
        Self {
            d: [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655],
            a: [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0],
            alpha: [PI / 2.0, 0.0, 0.0, PI / 2.0, -PI / 2.0, 0.0],
        }
    }

    /// The fixed part `Tz(d_i)·Tx(a_i)·Rx(α_i)` of DH transform `i` (0-based).
    pub fn fixed(&self, i: usize) -> Isometry3 {
        Isometry3::from_parts(
            Translation3::new(self.a[i], 0.0, self.d[i]),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.alpha[i]),
        )
    }
}

/// A capsule (segment swept by a sphere) of the robot's collision geometry, in the frame of the
/// link that carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsuleGeometry {
    /// One end of the inner segment.
    pub a: Point3,
    /// The other end.
    pub b: Point3,
    /// Radius, metres.
    pub radius: f64,
}

/// A rigid body of the arm and the capsules that bound it.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Link name.
    pub name: String,
    /// Frame that carries it: 0 = base, `i` in 1..=6 = after joint `i`, 7 = flange.
    pub frame: usize,
    /// Bounding capsules in that frame.
    pub capsules: Vec<CapsuleGeometry>,
}

/// The two-finger gripper on the flange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gripper {
    /// Largest finger opening, metres.
    pub max_opening_m: f64,
    /// How far the finger tips reach beyond the TCP along the tool z axis, metres.
    pub finger_tip_below_tcp_m: f64,
    /// Radius of the capsule bounding each finger, metres: a finger's centre stands this far
    /// outside the pad it closes with.
    pub finger_radius_m: f64,
}

/// A capsule of the robot placed in the base frame, as [`RobotModel::link_capsules`] returns it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// Index into [`RobotModel::links`] of the link it bounds.
    pub link: usize,
    /// One end of the inner segment, base frame.
    pub a: Point3,
    /// The other end, base frame.
    pub b: Point3,
    /// Radius, metres.
    pub radius: f64,
}

/// Every frame of the arm at one configuration, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainPoses {
    /// `frames[0]` is the base (identity), `frames[i]` the link after joint `i`, `frames[7]` the flange.
    pub frames: [Isometry3; DOF + 2],
}

impl ChainPoses {
    /// Flange pose in the base frame.
    pub fn base_from_flange(&self) -> Isometry3 {
        self.frames[DOF + 1]
    }
}

/// A serial 6-DoF arm with a gripper: kinematics, limits and collision geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    /// Model name.
    pub name: String,
    /// The six revolute joints, base to wrist.
    pub joints: Vec<Joint>,
    /// Flange pose in the last joint's frame.
    pub last_from_flange: Isometry3,
    /// Tool centre point in the flange frame.
    pub flange_from_tool: Isometry3,
    /// Fraction (0, 1] of the nominal velocity limits the planner may use.
    pub velocity_scale: f64,
    /// Fraction (0, 1] of the nominal acceleration limits the planner may use.
    pub acceleration_scale: f64,
    /// UR DH parameters when the chain is a UR arm; enables closed-form IK.
    pub dh: Option<UrDh>,
    /// Collision geometry, base first, gripper last.
    pub links: Vec<Link>,
    /// Pairs of indices into `links` checked for self-collision.
    pub self_collision_pairs: Vec<(usize, usize)>,
    /// The gripper.
    pub gripper: Gripper,
}

/// OnRobot RG6 TCP distance from the UR flange along the tool axis, metres.
///
/// The RG6 datasheet gives an overall length of 262 mm from the mounting face (with the
/// single quick changer) to the closed finger tips; the standard fingertip pads are about
/// 30 mm long, so the middle of the pads — where a top-down grasp holds an object — sits at
/// about 0.232 m. We use 0.23 m and let the finger tips reach 0.015 m beyond it.
pub const RG6_TCP_FROM_FLANGE_M: f64 = 0.23;

/// How far the RG6's finger tips reach beyond the TCP along the tool axis, metres.
const RG6_TIP_BELOW_TCP_M: f64 = 0.015;

/// The RG6's stroke: the widest gap between its finger pads, metres (datasheet: 160 mm).
const RG6_MAX_OPENING_M: f64 = 0.16;

/// Radius of the capsule bounding each RG6 finger, metres.
const FINGER_RADIUS_M: f64 = 0.012;

/// Name of the link that carries the gripper's fingers, whose spread follows the opening
/// (see [`RobotModel::with_finger_opening`]).
pub const FINGERS_LINK: &str = "fingers";

impl RobotModel {
    /// The UR10e with an OnRobot RG6, velocity and acceleration at half their nominal values.
    ///
    /// Limits: elbow ±180° (as UR's ROS description), the other joints ±360°; velocity
    /// 120°/s (shoulder pan and lift) and 180°/s (the rest). UR publishes no joint acceleration
    /// limits; we use the velocity limit reached in 0.5 s (4.19 and 6.28 rad/s² nominal).
    pub fn ur10e() -> Self {
        let dh = UrDh::ur10e();
        let names = [
            "shoulder_pan",
            "shoulder_lift",
            "elbow",
            "wrist_1",
            "wrist_2",
            "wrist_3",
        ];
        let joints = (0..DOF)
            .map(|i| {
                let limit = if i == 2 { PI } else { 2.0 * PI };
                let v = if i < 2 { 120f64 } else { 180f64 }.to_radians();
                Joint {
                    name: names[i].to_string(),
                    // URDF form: joint i's origin is the fixed part of the previous DH transform.
                    parent_from_joint: if i == 0 {
                        Isometry3::identity()
                    } else {
                        dh.fixed(i - 1)
                    },
                    axis: Vector3::z_axis(),
                    lower_rad: -limit,
                    upper_rad: limit,
                    max_velocity_rad_s: v,
                    max_acceleration_rad_s2: v / 0.5,
                }
            })
            .collect();
        let links = ur10e_links(&dh);
        let mut model = Self {
            name: "ur10e_rg6".to_string(),
            joints,
            last_from_flange: dh.fixed(DOF - 1),
            flange_from_tool: Isometry3::translation(0.0, 0.0, RG6_TCP_FROM_FLANGE_M),
            velocity_scale: 0.5,
            acceleration_scale: 0.5,
            dh: Some(dh),
            links,
            self_collision_pairs: Vec::new(),
            gripper: Gripper {
                max_opening_m: RG6_MAX_OPENING_M,
                finger_tip_below_tcp_m: RG6_TIP_BELOW_TCP_M,
                finger_radius_m: FINGER_RADIUS_M,
            },
        };
        model.self_collision_pairs = ur10e_self_pairs();
        model
    }

    /// Velocity limit the planner uses for joint `i` (nominal × safety scale), rad/s.
    pub fn velocity_limit(&self, i: usize) -> f64 {
        self.joints[i].max_velocity_rad_s * self.velocity_scale
    }

    /// Acceleration limit the planner uses for joint `i` (nominal × safety scale), rad/s².
    pub fn acceleration_limit(&self, i: usize) -> f64 {
        self.joints[i].max_acceleration_rad_s2 * self.acceleration_scale
    }

    /// Whether every joint lies within its position limits.
    pub fn within_limits(&self, q: &JointVector) -> bool {
        self.joints
            .iter()
            .zip(q)
            .all(|(j, &x)| x >= j.lower_rad && x <= j.upper_rad)
    }

    /// Poses of every frame of the chain at `q`.
    pub fn chain_poses(&self, q: &JointVector) -> ChainPoses {
        let mut frames = [Isometry3::identity(); DOF + 2];
        let mut pose = Isometry3::identity();
        for (i, (joint, &angle)) in self.joints.iter().zip(q).enumerate() {
            pose = pose
                * joint.parent_from_joint
                * UnitQuaternion::from_axis_angle(&joint.axis, angle);
            frames[i + 1] = pose;
        }
        frames[DOF + 1] = pose * self.last_from_flange;
        ChainPoses { frames }
    }

    /// Flange pose in the base frame at `q` (forward kinematics).
    pub fn base_from_flange(&self, q: &JointVector) -> Isometry3 {
        self.chain_poses(q).base_from_flange()
    }

    /// TCP pose in the base frame at `q` (forward kinematics through the tool offset).
    pub fn base_from_tool(&self, q: &JointVector) -> Isometry3 {
        self.base_from_flange(q) * self.flange_from_tool
    }

    /// The arm's collision geometry at `q`: every link's capsules in the base frame, base first,
    /// the gripper last (`link` indexes [`RobotModel::links`]; the gripper is the link named
    /// `gripper`, attached to the flange).
    ///
    /// The simulator can use it to find bodies the arm sweeps through: a body is hit when any
    /// capsule's segment comes closer to it than the capsule's radius. Links carried by the base
    /// frame (frame 0) stand on the table, so a table contact with them is not a collision.
    pub fn link_capsules(&self, q: &JointVector) -> Vec<Capsule> {
        let poses = self.chain_poses(q);
        let mut out = Vec::with_capacity(16);
        self.for_each_capsule(&poses, |c| out.push(c));
        out
    }

    /// Calls `f` with each capsule at the given chain poses (no allocation).
    pub(crate) fn for_each_capsule(&self, poses: &ChainPoses, mut f: impl FnMut(Capsule)) {
        for (index, link) in self.links.iter().enumerate() {
            let pose = &poses.frames[link.frame];
            for c in &link.capsules {
                f(Capsule {
                    link: index,
                    a: pose * c.a,
                    b: pose * c.b,
                    radius: c.radius,
                });
            }
        }
    }

    /// This model with the fingers' pads `opening_m` apart (clamped to the gripper's stroke),
    /// as they are while the fingers close on, hold or let go of an object of that width. A
    /// model without a [`FINGERS_LINK`] (one loaded from URDF) is returned unchanged.
    pub fn with_finger_opening(&self, opening_m: f64) -> RobotModel {
        let mut model = self.clone();
        let opening_m = opening_m.clamp(0.0, self.gripper.max_opening_m);
        if let Some(i) = model.link_index(FINGERS_LINK) {
            model.links[i].capsules = finger_capsules(opening_m);
        }
        model
    }

    /// Index into [`RobotModel::links`] of the link named `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }
}

/// Capsules of the UR10e and the RG6, written in DH frames and moved into joint frames.
///
/// Radii follow the arm's housings (shoulder and elbow tubes ≈ 0.15 m across, wrists ≈ 0.09 m);
/// the upper arm tube sits 0.176 m and the forearm 0.039 m along the shoulder axis from the base
/// axis, as in UR's mesh offsets.
fn ur10e_links(dh: &UrDh) -> Vec<Link> {
    let p = Point3::new;
    let (a2, a3, d4, d5, d6) = (dh.a[1], dh.a[2], dh.d[3], dh.d[4], dh.d[5]);
    // (name, frame index, capsules in DH frame `frame`)
    let raw: Vec<(&str, usize, Vec<CapsuleGeometry>)> = vec![
        (
            "base",
            0,
            vec![cap(p(0.0, 0.0, 0.0), p(0.0, 0.0, 0.12), 0.095)],
        ),
        (
            "shoulder",
            1,
            vec![cap(p(0.0, 0.0, -0.06), p(0.0, 0.0, 0.17), 0.085)],
        ),
        (
            "upper_arm",
            2,
            vec![
                cap(p(-a2 - 0.05, 0.0, 0.176), p(-0.05, 0.0, 0.176), 0.065),
                cap(p(0.0, 0.0, 0.04), p(0.0, 0.0, 0.176), 0.075),
            ],
        ),
        (
            "forearm",
            3,
            vec![
                cap(p(-a3 - 0.05, 0.0, 0.039), p(-0.02, 0.0, 0.039), 0.05),
                cap(p(0.0, 0.0, 0.02), p(0.0, 0.0, d4), 0.05),
            ],
        ),
        (
            "wrist_1",
            4,
            vec![cap(p(0.0, 0.0, 0.0), p(0.0, 0.0, d5 - 0.02), 0.048)],
        ),
        (
            "wrist_2",
            5,
            vec![cap(p(0.0, 0.0, -0.04), p(0.0, 0.0, d6 - 0.03), 0.048)],
        ),
    ];
    let mut links: Vec<Link> = raw
        .into_iter()
        .map(|(name, frame, capsules)| {
            // DH frame i = joint frame i · fixed(i-1): points map through the fixed part.
            let joint_from_dh = if frame == 0 {
                Isometry3::identity()
            } else {
                dh.fixed(frame - 1)
            };
            Link {
                name: name.to_string(),
                frame,
                capsules: capsules
                    .into_iter()
                    .map(|c| CapsuleGeometry {
                        a: joint_from_dh * c.a,
                        b: joint_from_dh * c.b,
                        radius: c.radius,
                    })
                    .collect(),
            }
        })
        .collect();
    // The RG6 on the flange (frame 7): body along the tool axis, and the finger linkage with
    // the two fingers (their own link, so that the opening can change) across the flange's y axis.
    links.push(Link {
        name: "gripper".to_string(),
        frame: DOF + 1,
        capsules: vec![cap(p(0.0, 0.0, 0.03), p(0.0, 0.0, 0.13), 0.05)],
    });
    links.push(Link {
        name: FINGERS_LINK.to_string(),
        frame: DOF + 1,
        capsules: finger_capsules(RG6_MAX_OPENING_M),
    });
    links
}

/// The RG6's finger linkage and two fingers with their pads `opening_m` apart. The linkage
/// arms swing in with the fingers, so the linkage is as wide as the fingers (at most 0.14 m
/// between its ends, fully open) and each finger runs from the linkage down to its tip.
fn finger_capsules(opening_m: f64) -> Vec<CapsuleGeometry> {
    let tips = RG6_TCP_FROM_FLANGE_M + RG6_TIP_BELOW_TCP_M;
    let y = opening_m / 2.0 + FINGER_RADIUS_M;
    let arm = y.min(0.07);
    let linkage = cap(
        Point3::new(0.0, -arm, 0.15),
        Point3::new(0.0, arm, 0.15),
        0.03,
    );
    let finger = |y: f64| {
        cap(
            Point3::new(0.0, y, 0.16),
            Point3::new(0.0, y, tips - FINGER_RADIUS_M),
            FINGER_RADIUS_M,
        )
    };
    vec![linkage, finger(-y), finger(y)]
}

/// Self-collision pairs of the UR10e: non-adjacent links that cannot touch at every pose.
/// Wrist 1 / wrist 2 / gripper sit within each other's housings by design and are skipped.
fn ur10e_self_pairs() -> Vec<(usize, usize)> {
    // indices: 0 base, 1 shoulder, 2 upper_arm, 3 forearm, 4 wrist_1, 5 wrist_2, 6 gripper,
    // 7 fingers
    vec![
        (0, 3),
        (0, 4),
        (0, 5),
        (0, 6),
        (1, 3),
        (1, 4),
        (1, 5),
        (1, 6),
        (2, 4),
        (2, 5),
        (2, 6),
        (3, 6),
        (0, 7),
        (1, 7),
        (2, 7),
        (3, 7),
    ]
}

fn cap(a: Point3, b: Point3, radius: f64) -> CapsuleGeometry {
    CapsuleGeometry { a, b, radius }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ur10e_home_pose_matches_dh_closed_form() {
        let m = RobotModel::ur10e();
        let f = m.base_from_flange(&[0.0; DOF]);
        // At all zeros: x = a2 + a3, y = -(d4 + d6), z = d1 - d5; flange z axis along -y.
        let t = f.translation.vector;
        assert!((t.x - (-0.6127 - 0.57155)).abs() < 1e-12);
        assert!((t.y - (-0.17415 - 0.11655)).abs() < 1e-12);
        assert!((t.z - (0.1807 - 0.11985)).abs() < 1e-12);
        let z = f.rotation * Vector3::z();
        assert!((z - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        let tool = m.base_from_tool(&[0.0; DOF]);
        assert!((tool.translation.vector.y - (t.y - RG6_TCP_FROM_FLANGE_M)).abs() < 1e-12);
    }

    #[test]
    fn shoulder_lift_raises_the_arm() {
        let m = RobotModel::ur10e();
        // Shoulder lift −90° points the upper arm straight up.
        let f = m.base_from_flange(&[0.0, -PI / 2.0, 0.0, 0.0, 0.0, 0.0]);
        let t = f.translation.vector;
        // Upper arm and forearm stand vertical; the wrist-2 offset d5 now points along −x.
        assert!((t.z - (0.1807 + 0.6127 + 0.57155)).abs() < 1e-9, "{t}");
        assert!((t.x + 0.11985).abs() < 1e-9, "{t}");
    }

    #[test]
    fn capsules_follow_the_flange() {
        let m = RobotModel::ur10e();
        let q = [0.3, -1.2, 1.0, -1.4, -1.57, 0.2];
        let caps = m.link_capsules(&q);
        let gripper = m.link_index("gripper").expect("the preset has a gripper");
        let flange = m.base_from_flange(&q);
        let body = caps
            .iter()
            .find(|c| c.link == gripper)
            .expect("gripper has capsules");
        assert!((body.a - flange * Point3::new(0.0, 0.0, 0.03)).norm() < 1e-12);
        assert_eq!(caps.len(), 12);
    }

    #[test]
    fn finger_pads_sit_at_the_commanded_opening_within_the_stroke() {
        let q = [0.3, -1.2, 1.0, -1.4, -1.57, 0.2];
        let pad_gap = |m: &RobotModel| {
            let fingers = m.link_index(FINGERS_LINK).expect("the preset has fingers");
            let tool = m.base_from_tool(&q);
            let ys: Vec<f64> = m
                .link_capsules(&q)
                .iter()
                .filter(|c| c.link == fingers && (c.radius - FINGER_RADIUS_M).abs() < 1e-12)
                .map(|c| (tool.inverse() * c.a).y)
                .collect();
            (ys[0] - ys[1]).abs() - 2.0 * FINGER_RADIUS_M
        };
        let m = RobotModel::ur10e();
        assert!((pad_gap(&m) - 0.16).abs() < 1e-9, "fully open by default");
        assert!((pad_gap(&m.with_finger_opening(0.07)) - 0.07).abs() < 1e-9);
        assert!((pad_gap(&m.with_finger_opening(0.5)) - 0.16).abs() < 1e-9);
        assert!(pad_gap(&m.with_finger_opening(-1.0)).abs() < 1e-9);
    }
}
