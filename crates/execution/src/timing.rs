//! Time parameterisation of joint paths under velocity and acceleration limits.
//!
//! Each straight segment of the path gets a synchronised trapezoidal velocity profile (all joints
//! start and stop together, the slowest joint at its limit) and the arm comes to rest at each
//! waypoint. Chosen over a blended time-optimal scheme (TOTG, TOPP-RA) because the arm then
//! follows exactly the segments the collision checker proved free, limits hold by construction,
//! and it costs microseconds; the price is a stop at every waypoint, which shortcutting keeps few.
//! `rsruckig` would add jerk limits but, like any point-to-point generator, leaves the straight
//! segment between waypoints unless every waypoint is a stop, which is what this does already.

use crate::model::{DOF, JointVector, RobotModel};
use graspgraph_types::{Trajectory, TrajectoryPoint};

/// Samples per second of the output trajectory.
pub const SAMPLE_RATE_HZ: f64 = 50.0;

/// A trajectory through `path` that rests at every waypoint, sampled at [`SAMPLE_RATE_HZ`] and at
/// each waypoint, within the model's scaled velocity and acceleration limits.
pub fn time_parameterize(model: &RobotModel, path: &[JointVector]) -> Trajectory {
    let mut points = Vec::new();
    let mut t0 = 0.0;
    if let Some(first) = path.first() {
        points.push(TrajectoryPoint {
            time_from_start_s: 0.0,
            positions: first.to_vec(),
            velocities: vec![0.0; DOF],
        });
    }
    for w in path.windows(2) {
        let profile = Profile::new(model, &w[0], &w[1]);
        if profile.duration_s <= 0.0 {
            continue;
        }
        let dt = 1.0 / SAMPLE_RATE_HZ;
        let steps = (profile.duration_s / dt).ceil() as usize;
        for k in 1..=steps {
            let t = (k as f64 * dt).min(profile.duration_s);
            let (s, ds) = profile.at(t);
            points.push(TrajectoryPoint {
                time_from_start_s: t0 + t,
                positions: (0..DOF).map(|j| w[0][j] + profile.delta[j] * s).collect(),
                velocities: (0..DOF).map(|j| profile.delta[j] * ds).collect(),
            });
        }
        t0 += profile.duration_s;
    }
    Trajectory { points }
}

/// A trapezoidal profile of the path parameter s from 0 to 1 along one segment.
struct Profile {
    delta: JointVector,
    accel: f64,
    peak: f64,
    ramp_s: f64,
    duration_s: f64,
}

impl Profile {
    fn new(model: &RobotModel, a: &JointVector, b: &JointVector) -> Self {
        let delta: JointVector = std::array::from_fn(|j| b[j] - a[j]);
        // Limits of ds/dt and d²s/dt²: the tightest joint decides.
        let mut v = f64::INFINITY;
        let mut acc = f64::INFINITY;
        for (j, &d) in delta.iter().enumerate() {
            if d.abs() > 1e-12 {
                v = v.min(model.velocity_limit(j) / d.abs());
                acc = acc.min(model.acceleration_limit(j) / d.abs());
            }
        }
        if !v.is_finite() {
            return Self {
                delta,
                accel: 0.0,
                peak: 0.0,
                ramp_s: 0.0,
                duration_s: 0.0,
            };
        }
        // Triangle when full speed is not reached within half the segment.
        let (peak, ramp_s, duration_s) = if v * v / acc >= 1.0 {
            let ramp = (1.0 / acc).sqrt();
            (acc * ramp, ramp, 2.0 * ramp)
        } else {
            let ramp = v / acc;
            (v, ramp, ramp + 1.0 / v)
        };
        Self {
            delta,
            accel: acc,
            peak,
            ramp_s,
            duration_s,
        }
    }

    /// (s, ds/dt) at time t.
    fn at(&self, t: f64) -> (f64, f64) {
        let (a, v, r, total) = (self.accel, self.peak, self.ramp_s, self.duration_s);
        if t <= r {
            (0.5 * a * t * t, a * t)
        } else if t <= total - r {
            (0.5 * a * r * r + v * (t - r), v)
        } else if t < total {
            let left = total - t;
            (1.0 - 0.5 * a * left * left, a * left)
        } else {
            (1.0, 0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_segment_starts_and_ends_at_rest_at_its_waypoints() {
        let m = RobotModel::ur10e();
        let a = [0.0; DOF];
        let b = [1.0, -0.5, 0.3, 0.0, 2.0, -1.0];
        let t = time_parameterize(&m, &[a, b]);
        let last = t.points.last().expect("non-empty");
        assert_eq!(last.positions, b.to_vec());
        assert!(last.velocities.iter().all(|v| v.abs() < 1e-12));
        // Joint 4 (wrist 2, 2 rad at 1.57 rad/s, 3.14 rad/s²) needs at least 2/1.57 s.
        assert!(t.duration_s() >= 2.0 / m.velocity_limit(4));
        for p in &t.points {
            for j in 0..DOF {
                assert!(p.velocities[j].abs() <= m.velocity_limit(j) + 1e-9);
            }
        }
    }

    #[test]
    fn a_short_segment_is_a_triangle() {
        let m = RobotModel::ur10e();
        let b = [0.0, 0.0, 0.0, 0.0, 0.0, 0.01];
        let t = time_parameterize(&m, &[[0.0; DOF], b]);
        let expect = 2.0 * (0.01 / m.acceleration_limit(5)).sqrt();
        assert!((t.duration_s() - expect).abs() < 1e-9);
    }
}
