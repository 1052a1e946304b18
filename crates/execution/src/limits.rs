//! The limits every robot backend checks before it moves: a trajectory is refused when it is
//! malformed, does not start at the arm's joint state, or breaks a joint position or velocity
//! limit of the arm's model.

use crate::model::{DOF, JointVector, RobotModel};
use graspgraph_types::{RobotError, Trajectory, TrajectoryPoint};

/// How far a trajectory may start from the current state, radians.
pub const START_TOLERANCE_RAD: f64 = 1e-3;
/// Slack on velocity limits for rounding in the time parameterisation.
const VELOCITY_SLACK: f64 = 1.05;

/// Checks `trajectory` against `model`'s joint position and velocity limits and against the
/// arm's joint state `current` (its first point must be within [`START_TOLERANCE_RAD`]).
///
/// # Errors
/// [`RobotError::Malformed`], [`RobotError::StartMismatch`] or [`RobotError::LimitViolation`]
/// naming the point and joint.
pub fn check_trajectory(
    model: &RobotModel,
    current: &JointVector,
    trajectory: &Trajectory,
) -> Result<(), RobotError> {
    let first = trajectory
        .points
        .first()
        .ok_or_else(|| RobotError::Malformed("the trajectory has no points".to_string()))?;
    if first.positions.len() == DOF {
        let distance = first
            .positions
            .iter()
            .zip(current)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if distance > START_TOLERANCE_RAD {
            return Err(RobotError::StartMismatch {
                distance_rad: distance,
            });
        }
    }
    let mut previous: Option<&TrajectoryPoint> = None;
    for (k, p) in trajectory.points.iter().enumerate() {
        if p.positions.len() != DOF || (!p.velocities.is_empty() && p.velocities.len() != DOF) {
            return Err(RobotError::Malformed(format!(
                "point {k} has {} positions and {} velocities; the UR10e has {DOF} joints",
                p.positions.len(),
                p.velocities.len()
            )));
        }
        if !p.time_from_start_s.is_finite()
            || p.positions
                .iter()
                .chain(&p.velocities)
                .any(|v| !v.is_finite())
        {
            return Err(RobotError::Malformed(format!(
                "point {k} holds a non-finite value"
            )));
        }
        for (i, joint) in model.joints.iter().enumerate() {
            let q = p.positions[i];
            if q < joint.lower_rad - 1e-9 || q > joint.upper_rad + 1e-9 {
                return Err(RobotError::LimitViolation {
                    joint: i,
                    detail: format!(
                        "position {q:.4} rad at point {k} is outside [{:.4}, {:.4}]",
                        joint.lower_rad, joint.upper_rad
                    ),
                });
            }
            let limit = model.velocity_limit(i) * VELOCITY_SLACK;
            if let Some(&v) = p.velocities.get(i)
                && v.abs() > limit
            {
                return Err(RobotError::LimitViolation {
                    joint: i,
                    detail: format!("velocity {v:.4} rad/s at point {k} exceeds {limit:.4} rad/s"),
                });
            }
        }
        if let Some(prev) = previous {
            let dt = p.time_from_start_s - prev.time_from_start_s;
            if dt <= 0.0 {
                return Err(RobotError::Malformed(format!(
                    "time does not increase at point {k}"
                )));
            }
            for i in 0..DOF {
                let v = (p.positions[i] - prev.positions[i]).abs() / dt;
                let limit = model.velocity_limit(i) * VELOCITY_SLACK + 1e-6;
                if v > limit {
                    return Err(RobotError::LimitViolation {
                        joint: i,
                        detail: format!(
                            "moving {v:.4} rad/s between points {} and {k} exceeds {limit:.4} rad/s",
                            k - 1
                        ),
                    });
                }
            }
        }
        previous = Some(p);
    }
    Ok(())
}
