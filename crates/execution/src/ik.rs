//! Inverse kinematics: closed form for UR arms, damped least squares for any other chain.
//!
//! The closed form follows from the UR geometry: joints 2–4 are parallel, so the wrist-2 centre
//! fixes the shoulder pan (two solutions), the tool axis fixes wrist 2 (two), and a planar
//! two-link problem gives the elbow (two) — up to eight solutions. Joints with ±360° range
//! have a 2π-shifted twin of each angle; the twin nearest the seed is taken, since both give the
//! same geometry.

use crate::Isometry3;
use crate::model::{DOF, JointVector, RobotModel, UrDh};
use nalgebra::{Matrix6, Rotation3, UnitQuaternion, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

impl RobotModel {
    /// Every IK solution for a TCP pose, each shifted by 2π per joint to lie nearest `seed`
    /// within limits, sorted by [`RobotModel::motion_time_s`] from `seed`.
    ///
    /// UR models use the closed form (up to 8 solutions); other chains run damped least squares
    /// from the seed and from a few seeded random starts, returning the distinct solutions found.
    pub fn ik_solutions(&self, base_from_tool: &Isometry3, seed: &JointVector) -> Vec<JointVector> {
        let base_from_flange = base_from_tool * self.flange_from_tool.inverse();
        let raw = match &self.dh {
            Some(dh) => ur_ik(dh, &base_from_flange),
            None => self.numeric_ik(&base_from_flange, seed),
        };
        let mut out: Vec<JointVector> = raw
            .iter()
            .filter_map(|q| self.nearest_equivalent(q, seed))
            .collect();
        out.sort_by(|a, b| {
            self.motion_time_s(seed, a)
                .total_cmp(&self.motion_time_s(seed, b))
        });
        out.dedup_by(|a, b| max_abs_diff(a, b) < 1e-6);
        out
    }

    /// The IK solution nearest `seed` that `accept` takes (e.g. a collision check), if any.
    pub fn ik_nearest(
        &self,
        base_from_tool: &Isometry3,
        seed: &JointVector,
        mut accept: impl FnMut(&JointVector) -> bool,
    ) -> Option<JointVector> {
        self.ik_solutions(base_from_tool, seed)
            .into_iter()
            .find(|q| accept(q))
    }

    /// Lower bound on the time to move from `a` to `b` at the planning velocity limits, seconds:
    /// the slowest joint's distance over its limit. The "nearest" solution is nearest in this sense.
    pub fn motion_time_s(&self, a: &JointVector, b: &JointVector) -> f64 {
        (0..DOF)
            .map(|i| (a[i] - b[i]).abs() / self.velocity_limit(i))
            .fold(0.0, f64::max)
    }

    /// `q` with each joint moved by a multiple of 2π to lie nearest `seed` within the limits;
    /// `None` when some joint has no equivalent within its limits.
    fn nearest_equivalent(&self, q: &JointVector, seed: &JointVector) -> Option<JointVector> {
        let mut out = *q;
        for i in 0..DOF {
            let joint = &self.joints[i];
            let turns = ((seed[i] - q[i]) / (2.0 * PI)).round();
            out[i] = [turns, turns - 1.0, turns + 1.0]
                .into_iter()
                .map(|k| q[i] + 2.0 * PI * k)
                .filter(|x| *x >= joint.lower_rad && *x <= joint.upper_rad)
                .min_by(|a, b| (a - seed[i]).abs().total_cmp(&(b - seed[i]).abs()))?;
        }
        Some(out)
    }

    /// Damped least squares from the seed, then from seeded random starts; distinct converged
    /// solutions wrapped to (−π, π].
    fn numeric_ik(&self, base_from_flange: &Isometry3, seed: &JointVector) -> Vec<JointVector> {
        // Fixed seed: the same pose always gives the same answers.
        let mut rng = ChaCha8Rng::seed_from_u64(0x1c0ffee);
        let mut found: Vec<JointVector> = Vec::new();
        for attempt in 0..24 {
            let start = if attempt == 0 {
                *seed
            } else {
                std::array::from_fn(|i| {
                    let j = &self.joints[i];
                    rng.random_range(j.lower_rad.max(-PI)..=j.upper_rad.min(PI))
                })
            };
            if let Some(q) = self.dls(base_from_flange, start) {
                let q = q.map(wrap_pi);
                if !found.iter().any(|f| max_abs_diff(f, &q) < 1e-4) {
                    found.push(q);
                }
            }
            if found.len() >= 8 {
                break;
            }
        }
        found
    }

    fn dls(&self, target: &Isometry3, mut q: JointVector) -> Option<JointVector> {
        const LAMBDA2: f64 = 1e-4;
        for _ in 0..200 {
            let poses = self.chain_poses(&q);
            let flange = poses.base_from_flange();
            let e_p = target.translation.vector - flange.translation.vector;
            let e_o = (target.rotation * flange.rotation.inverse()).scaled_axis();
            if e_p.norm() < 1e-9 && e_o.norm() < 1e-9 {
                return Some(q);
            }
            let mut jac = nalgebra::Matrix6::<f64>::zeros();
            for i in 0..DOF {
                let frame = &poses.frames[i + 1];
                let axis = frame.rotation * self.joints[i].axis.into_inner();
                let lever = flange.translation.vector - frame.translation.vector;
                let lin = axis.cross(&lever);
                jac.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
                jac.fixed_view_mut::<3, 1>(3, i).copy_from(&axis);
            }
            let e = Vector6::new(e_p.x, e_p.y, e_p.z, e_o.x, e_o.y, e_o.z);
            let jjt = jac * jac.transpose() + Matrix6::identity() * LAMBDA2;
            let step = jac.transpose() * jjt.lu().solve(&e)?;
            let scale = (0.5 / step.amax()).min(1.0);
            for i in 0..DOF {
                let j = &self.joints[i];
                q[i] = (q[i] + step[i] * scale).clamp(j.lower_rad, j.upper_rad);
            }
        }
        None
    }
}

/// Closed-form flange IK of a UR arm: up to eight solutions with angles in (−π, π].
fn ur_ik(dh: &UrDh, base_from_flange: &Isometry3) -> Vec<JointVector> {
    let (d, a) = (&dh.d, &dh.a);
    let r06 = base_from_flange.rotation.to_rotation_matrix();
    let p06 = base_from_flange.translation.vector;
    let z6 = r06.matrix().column(2).into_owned();
    // Wrist-2 centre: its distance d4 from the base axis along the shoulder axis fixes joint 1.
    let p05 = p06 - z6 * d[5];
    let r_xy = p05.x.hypot(p05.y);
    if r_xy < d[3].abs() + 1e-12 {
        return Vec::new();
    }
    let psi = p05.y.atan2(p05.x);
    let phi = (d[3] / r_xy).asin();
    let mut out = Vec::with_capacity(8);
    for th1 in [psi + phi, psi + PI - phi] {
        let base_from_1 = Isometry3::from_parts(
            nalgebra::Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), th1),
        ) * dh.fixed(0);
        let one_from_6 = base_from_1.inverse() * base_from_flange;
        let r = one_from_6.rotation.to_rotation_matrix();
        let r = r.matrix();
        let p16 = one_from_6.translation.vector;
        // R16 = Rz(θ2+θ3+θ4)·Ry(−θ5)·Rz(θ6): a ZYZ decomposition.
        let c5 = r[(2, 2)].clamp(-1.0, 1.0);
        for th5 in [c5.acos(), -c5.acos()] {
            let sb = -th5.sin();
            let th6 = if sb.abs() > 1e-9 {
                (r[(2, 1)] / sb).atan2(-r[(2, 0)] / sb)
            } else {
                // Wrist singularity: only θ4 + θ6 matters; keep wrist 3 at zero.
                0.0
            };
            let m = r
                * Rotation3::from_axis_angle(&Vector3::z_axis(), -th6).matrix()
                * Rotation3::from_axis_angle(&Vector3::y_axis(), th5).matrix();
            let th234 = m[(1, 0)].atan2(m[(0, 0)]);
            // Frame 4 origin (wrist-1 centre) in frame 1: back along z6 by d6, along z4 by d5.
            let z4 = Vector3::new(th234.sin(), -th234.cos(), 0.0);
            let p14 = p16 - r.column(2) * d[5] - z4 * d[4];
            let (x, y) = (p14.x, p14.y);
            let c3 = (x * x + y * y - a[1] * a[1] - a[2] * a[2]) / (2.0 * a[1] * a[2]);
            if c3.abs() > 1.0 + 1e-9 {
                continue;
            }
            let c3 = c3.clamp(-1.0, 1.0);
            for th3 in [c3.acos(), -c3.acos()] {
                let th2 = y.atan2(x) - (a[2] * th3.sin()).atan2(a[1] + a[2] * th3.cos());
                let th4 = th234 - th2 - th3;
                out.push([th1, th2, th3, th4, th5, th6].map(wrap_pi));
            }
        }
    }
    out
}

/// Wraps an angle to (−π, π].
fn wrap_pi(x: f64) -> f64 {
    let y = x.rem_euclid(2.0 * PI);
    if y > PI { y - 2.0 * PI } else { y }
}

fn max_abs_diff(a: &JointVector, b: &JointVector) -> f64 {
    (0..DOF).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose_error(a: &Isometry3, b: &Isometry3) -> f64 {
        (a.translation.vector - b.translation.vector).norm() + a.rotation.angle_to(&b.rotation)
    }

    #[test]
    fn closed_form_round_trips_on_random_configurations() {
        let m = RobotModel::ur10e();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..300 {
            let q: JointVector = std::array::from_fn(|i| {
                let j = &m.joints[i];
                rng.random_range(j.lower_rad..=j.upper_rad)
            });
            let target = m.base_from_tool(&q);
            let sols = m.ik_solutions(&target, &q);
            assert!(!sols.is_empty(), "no solution for {q:?}");
            for s in &sols {
                assert!(
                    pose_error(&m.base_from_tool(s), &target) < 1e-8,
                    "{s:?} for {q:?}"
                );
                assert!(m.within_limits(s));
            }
            // The configuration itself is among the solutions (the nearest one).
            assert!(max_abs_diff(&sols[0], &q) < 1e-6, "{:?} vs {q:?}", sols[0]);
        }
    }

    #[test]
    fn a_generic_pose_has_eight_solutions() {
        let m = RobotModel::ur10e();
        let q = [0.4, -1.1, 1.3, -1.7, -1.4, 0.3];
        assert_eq!(m.ik_solutions(&m.base_from_tool(&q), &q).len(), 8);
    }

    #[test]
    fn out_of_reach_has_no_solution() {
        let m = RobotModel::ur10e();
        let far = Isometry3::translation(2.5, 0.0, 0.3);
        assert!(m.ik_solutions(&far, &[0.0; DOF]).is_empty());
    }

    #[test]
    fn numeric_fallback_round_trips() {
        let mut m = RobotModel::ur10e();
        m.dh = None;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let q: JointVector = std::array::from_fn(|_| rng.random_range(-2.5..2.5));
            let target = m.base_from_tool(&q);
            let seed = q.map(|x| x + 0.2);
            let sol = m
                .ik_nearest(&target, &seed, |_| true)
                .expect("reachable by construction");
            assert!(pose_error(&m.base_from_tool(&sol), &target) < 1e-7);
        }
    }

    #[test]
    fn shifted_twin_nearest_the_seed_is_chosen() {
        let m = RobotModel::ur10e();
        let q = [0.4, -1.1, 1.3, -1.7, -1.4, -0.3];
        let mut seed = q;
        seed[5] = -0.3 + 2.0 * PI - 0.1;
        let s = m.ik_solutions(&m.base_from_tool(&q), &seed);
        assert!((s[0][5] - (-0.3 + 2.0 * PI)).abs() < 1e-9);
    }
}
