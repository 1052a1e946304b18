//! Loading a [`RobotModel`] from URDF, so another 6-DoF arm can be described without code.
//!
//! The chain runs from the URDF's root link to the named tip link (the flange). Fixed joints fold
//! into the next joint's origin; revolute and continuous joints become the model's joints
//! (exactly six). Links hanging off the chain by fixed joints (a gripper, a camera) are carried
//! too. Each collision primitive becomes one bounding capsule: a cylinder or capsule along its
//! axis, a sphere as a zero-length capsule, a box along its longest side with the radius of its
//! cross-section's half diagonal. Mesh collision geometry is refused: the planner cannot bound
//! it, and silently leaving a link without geometry would let the arm hit things.
//!
//! URDF has no acceleration limits before version 1.2; where a joint gives none, the velocity
//! limit reached in 0.5 s is used, as for the UR10e preset.

use crate::gjk::{Core, distance};
use crate::model::{CapsuleGeometry, DOF, Gripper, Joint, Link, RobotModel};
use crate::{Isometry3, Point3, Vector3};
use nalgebra::{Translation3, Unit, UnitQuaternion};
use std::collections::HashMap;
use std::f64::consts::PI;

/// Why a URDF could not become a robot model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The XML is not valid URDF.
    #[error("invalid URDF: {0}")]
    Parse(String),
    /// The tip link is not in the file.
    #[error("the URDF has no link '{0}'; name the flange link as the tip")]
    UnknownLink(String),
    /// Following joints from the tip back to the root comes round to a link again.
    #[error(
        "the joints from '{link}' towards the root form a loop; a URDF is a tree: give each link one parent joint"
    )]
    JointLoop {
        /// The link reached twice.
        link: String,
    },
    /// A joint on the chain is of a kind the planner does not drive.
    #[error("joint '{joint}' is {kind}; only revolute, continuous and fixed joints are supported")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// The chain does not have six movable joints.
    #[error("the chain to '{tip}' has {found} movable joints; the planner drives exactly {DOF}")]
    WrongJointCount {
        /// The tip link.
        tip: String,
        /// Movable joints found.
        found: usize,
    },
    /// A link's collision geometry is a mesh.
    #[error(
        "link '{link}' has mesh collision geometry; describe it with boxes, cylinders, capsules or spheres"
    )]
    MeshGeometry {
        /// Link name.
        link: String,
    },
}

impl RobotModel {
    /// A model from URDF text: the chain from the root link to `tip_link` (the flange), the TCP
    /// at `flange_from_tool`, and the given gripper. Velocity and acceleration run at half their
    /// limits, as for [`RobotModel::ur10e`]; the model uses the numeric IK.
    pub fn from_urdf_str(
        xml: &str,
        tip_link: &str,
        flange_from_tool: Isometry3,
        gripper: Gripper,
    ) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_from_string(xml).map_err(|e| ModelError::Parse(e.to_string()))?;
        if !robot.links.iter().any(|l| l.name == tip_link) {
            return Err(ModelError::UnknownLink(tip_link.to_string()));
        }
        let by_child: HashMap<&str, &urdf_rs::Joint> = robot
            .joints
            .iter()
            .map(|j| (j.child.link.as_str(), j))
            .collect();
        let mut chain = Vec::new();
        let mut link = tip_link;
        while let Some(j) = by_child.get(link) {
            // A tree's chain has each joint once: more steps than joints means a loop.
            if chain.len() == by_child.len() {
                return Err(ModelError::JointLoop {
                    link: link.to_owned(),
                });
            }
            chain.push(*j);
            link = j.parent.link.as_str();
        }
        chain.reverse();
        let root = link.to_string();

        // Frame index and pose in that frame of every link on (or fixed to) the chain.
        let mut frame_of: HashMap<String, (usize, Isometry3)> = HashMap::new();
        frame_of.insert(root.clone(), (0, Isometry3::identity()));
        let mut joints = Vec::new();
        let mut pending = Isometry3::identity();
        for j in &chain {
            let origin = pose(&j.origin);
            match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    pending *= origin;
                    frame_of.insert(j.child.link.clone(), (joints.len(), pending));
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let continuous = j.joint_type == urdf_rs::JointType::Continuous;
                    let (lower, upper) = if continuous || !j.limit.lower.is_finite() {
                        (-2.0 * PI, 2.0 * PI)
                    } else {
                        (j.limit.lower, j.limit.upper)
                    };
                    let v = j.limit.velocity;
                    joints.push(Joint {
                        name: j.name.clone(),
                        parent_from_joint: pending * origin,
                        axis: Unit::new_normalize(Vector3::from(j.axis.xyz.0)),
                        lower_rad: lower,
                        upper_rad: upper,
                        max_velocity_rad_s: v,
                        max_acceleration_rad_s2: if j.limit.acceleration.is_finite() {
                            j.limit.acceleration
                        } else {
                            v / 0.5
                        },
                    });
                    pending = Isometry3::identity();
                    frame_of.insert(j.child.link.clone(), (joints.len(), Isometry3::identity()));
                }
                ref other => {
                    return Err(ModelError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            }
        }
        if joints.len() != DOF {
            return Err(ModelError::WrongJointCount {
                tip: tip_link.to_string(),
                found: joints.len(),
            });
        }
        // The flange frame (index DOF + 1) carries the tip; links fixed to the last joint's
        // frame are re-expressed in it.
        let last_from_flange = pending;
        for (_, (frame, pose)) in frame_of.iter_mut() {
            if *frame == DOF {
                *frame = DOF + 1;
                *pose = last_from_flange.inverse() * *pose;
            }
        }
        // Links fixed to chain links but off the chain (grippers, cameras).
        loop {
            let mut added = false;
            for j in &robot.joints {
                if j.joint_type != urdf_rs::JointType::Fixed || frame_of.contains_key(&j.child.link)
                {
                    continue;
                }
                if let Some(&(frame, parent)) = frame_of.get(&j.parent.link) {
                    frame_of.insert(j.child.link.clone(), (frame, parent * pose(&j.origin)));
                    added = true;
                }
            }
            if !added {
                break;
            }
        }

        let mut links = Vec::new();
        for l in &robot.links {
            let Some(&(frame, frame_from_link)) = frame_of.get(&l.name) else {
                continue;
            };
            let mut capsules = Vec::new();
            for c in &l.collision {
                let placed = frame_from_link * pose(&c.origin);
                capsules.push(bounding_capsule(&c.geometry, &placed).ok_or_else(|| {
                    ModelError::MeshGeometry {
                        link: l.name.clone(),
                    }
                })?);
            }
            if !capsules.is_empty() {
                links.push(Link {
                    name: l.name.clone(),
                    frame,
                    capsules,
                });
            }
        }
        links.sort_by_key(|l| l.frame);
        let mut model = Self {
            name: robot.name,
            joints,
            last_from_flange,
            flange_from_tool,
            velocity_scale: 0.5,
            acceleration_scale: 0.5,
            dh: None,
            links,
            self_collision_pairs: Vec::new(),
            gripper,
        };
        model.self_collision_pairs = default_self_pairs(&model);
        Ok(model)
    }
}

/// Link pairs checked for self-collision: links two or more frames apart that do not already
/// touch at the all-zero configuration (a touching pair is part of the design, as MoveIt's set-up
/// assistant also assumes).
fn default_self_pairs(model: &RobotModel) -> Vec<(usize, usize)> {
    let caps = model.link_capsules(&[0.0; DOF]);
    let touch = |i: usize, j: usize| {
        caps.iter().filter(|c| c.link == i).any(|a| {
            caps.iter().filter(|c| c.link == j).any(|b| {
                let d = distance(
                    &Core::Segment(a.a.coords, a.b.coords),
                    &Core::Segment(b.a.coords, b.b.coords),
                    a.radius + b.radius,
                );
                d <= a.radius + b.radius
            })
        })
    };
    let mut pairs = Vec::new();
    for i in 0..model.links.len() {
        for j in i + 1..model.links.len() {
            if model.links[j].frame >= model.links[i].frame + 2 && !touch(i, j) {
                pairs.push((i, j));
            }
        }
    }
    pairs
}

fn pose(p: &urdf_rs::Pose) -> Isometry3 {
    Isometry3::from_parts(
        Translation3::new(p.xyz.0[0], p.xyz.0[1], p.xyz.0[2]),
        UnitQuaternion::from_euler_angles(p.rpy.0[0], p.rpy.0[1], p.rpy.0[2]),
    )
}

/// The capsule bounding a URDF primitive placed at `placed`; `None` for a mesh.
fn bounding_capsule(geometry: &urdf_rs::Geometry, placed: &Isometry3) -> Option<CapsuleGeometry> {
    let along = |axis: Vector3, half: f64, radius: f64| CapsuleGeometry {
        a: placed * Point3::from(-axis * half),
        b: placed * Point3::from(axis * half),
        radius,
    };
    match geometry {
        urdf_rs::Geometry::Cylinder { radius, length }
        | urdf_rs::Geometry::Capsule { radius, length } => {
            Some(along(Vector3::z(), length / 2.0, *radius))
        }
        urdf_rs::Geometry::Sphere { radius } => Some(along(Vector3::z(), 0.0, *radius)),
        urdf_rs::Geometry::Box { size } => {
            let h = Vector3::from(size.0) / 2.0;
            let longest = h.imax();
            let (o1, o2) = ((longest + 1) % 3, (longest + 2) % 3);
            let mut axis = Vector3::zeros();
            axis[longest] = 1.0;
            Some(along(axis, h[longest], h[o1].hypot(h[o2])))
        }
        urdf_rs::Geometry::Mesh { .. } => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    const UR10E: &str = include_str!("../robots/ur10e.urdf");

    fn load() -> RobotModel {
        let dh = RobotModel::ur10e();
        RobotModel::from_urdf_str(UR10E, "flange", dh.flange_from_tool, dh.gripper)
            .expect("the bundled URDF is valid")
    }

    #[test]
    fn urdf_ur10e_has_the_dh_kinematics() {
        let dh = RobotModel::ur10e();
        let urdf = load();
        assert_eq!(urdf.joints.len(), DOF);
        assert_eq!(urdf.joints[2].upper_rad, PI);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..50 {
            let q: [f64; DOF] = std::array::from_fn(|_| rng.random_range(-3.0..3.0));
            let a = dh.base_from_tool(&q);
            let b = urdf.base_from_tool(&q);
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-9);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
        }
    }

    #[test]
    fn urdf_model_solves_ik_numerically_and_carries_the_gripper() {
        let urdf = load();
        assert!(urdf.dh.is_none());
        let q = [0.3, -1.4, 1.6, -1.7, -1.5, 0.4];
        let target = urdf.base_from_tool(&q);
        let sol = urdf
            .ik_nearest(&target, &[0.2, -1.3, 1.5, -1.6, -1.4, 0.3], |_| true)
            .expect("reachable by construction");
        let reached = urdf.base_from_tool(&sol);
        assert!((reached.translation.vector - target.translation.vector).norm() < 1e-7);
        let gripper = urdf
            .link_index("gripper_link")
            .expect("fixed to the flange");
        assert_eq!(urdf.links[gripper].frame, DOF + 1);
        // Box 0.07 × 0.18 × 0.12: a capsule along y, radius hypot(0.035, 0.06).
        let c = urdf.links[gripper].capsules[0];
        assert!((c.radius - 0.035f64.hypot(0.06)).abs() < 1e-12);
        assert!(!urdf.self_collision_pairs.is_empty());
    }

    #[test]
    fn bad_urdfs_are_refused_with_the_reason() {
        let g = RobotModel::ur10e().gripper;
        let id = Isometry3::identity();
        assert!(matches!(
            RobotModel::from_urdf_str(UR10E, "hand", id, g),
            Err(ModelError::UnknownLink(l)) if l == "hand"
        ));
        assert!(matches!(
            RobotModel::from_urdf_str(UR10E, "wrist_2_link", id, g),
            Err(ModelError::WrongJointCount { found: 5, .. })
        ));
        let mesh = UR10E.replace(
            r#"<sphere radius="0.045"/>"#,
            r#"<mesh filename="wrist3.stl"/>"#,
        );
        assert!(matches!(
            RobotModel::from_urdf_str(&mesh, "flange", id, g),
            Err(ModelError::MeshGeometry { link }) if link == "wrist_3_link"
        ));
        let prismatic = UR10E.replace(
            r#"<joint name="elbow_joint" type="revolute">"#,
            r#"<joint name="elbow_joint" type="prismatic">"#,
        );
        assert!(matches!(
            RobotModel::from_urdf_str(&prismatic, "flange", id, g),
            Err(ModelError::UnsupportedJoint { joint, .. }) if joint == "elbow_joint"
        ));
        assert!(matches!(
            RobotModel::from_urdf_str("<robot", "flange", id, g),
            Err(ModelError::Parse(_))
        ));
    }

    /// Regression: a joint whose child is a link above it on the chain made the walk from the
    /// tip to the root go round for ever (a hang, memory growing).
    #[test]
    fn a_loop_of_joints_is_refused_not_followed_for_ever() {
        let g = RobotModel::ur10e().gripper;
        let looped = UR10E.replace(
            "</robot>",
            r#"<joint name="back" type="fixed"><parent link="flange"/><child link="base_link"/></joint></robot>"#,
        );
        assert!(matches!(
            RobotModel::from_urdf_str(&looped, "flange", Isometry3::identity(), g),
            Err(ModelError::JointLoop { .. })
        ));
    }
}
