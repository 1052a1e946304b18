//! Small geometric helpers of the physics: footprints on the table plane and capsules the arm
//! sweeps with.

use graspgraph_types::{Isometry3, Point3, Vector3};

/// A footprint on the horizontal plane: a disc or a rotated rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Footprint {
    /// A disc.
    Disc {
        /// Centre.
        centre: [f64; 2],
        /// Radius.
        radius: f64,
    },
    /// A rectangle with half sizes, rotated by `yaw` about z.
    Rect {
        /// Centre.
        centre: [f64; 2],
        /// Half sizes along its own x and y.
        half: [f64; 2],
        /// Rotation about z, radians.
        yaw: f64,
    },
}

impl Footprint {
    /// The centre.
    pub fn centre(&self) -> [f64; 2] {
        match *self {
            Footprint::Disc { centre, .. } | Footprint::Rect { centre, .. } => centre,
        }
    }

    /// Signed distance from a point to the footprint's boundary (negative inside).
    pub fn signed_distance(&self, p: [f64; 2]) -> f64 {
        match *self {
            Footprint::Disc { centre, radius } => {
                (p[0] - centre[0]).hypot(p[1] - centre[1]) - radius
            }
            Footprint::Rect { centre, half, yaw } => {
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                let (s, c) = yaw.sin_cos();
                let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
                let (qx, qy) = (lx.abs() - half[0], ly.abs() - half[1]);
                qx.max(0.0).hypot(qy.max(0.0)) + qx.max(qy).min(0.0)
            }
        }
    }

    /// Whether the two footprints overlap by more than `margin` metres.
    pub fn overlaps(&self, other: &Footprint, margin: f64) -> bool {
        // Distance from the other's nearest point: sample the other's boundary and centre. The
        // footprints are small convex shapes; 32 boundary samples bound the error to well under
        // a millimetre for the sizes on a table.
        let inner = |a: &Footprint, b: &Footprint| {
            b.samples().iter().any(|&p| a.signed_distance(p) < -margin)
        };
        inner(self, other) || inner(other, self)
    }

    /// Whether the footprint lies wholly within `other` (with `margin` to spare).
    pub fn within(&self, other: &Footprint, margin: f64) -> bool {
        self.samples()
            .iter()
            .all(|&p| other.signed_distance(p) <= -margin)
    }

    fn samples(&self) -> Vec<[f64; 2]> {
        let mut out = vec![self.centre()];
        match *self {
            Footprint::Disc { centre, radius } => {
                for k in 0..32 {
                    let a = f64::from(k) * std::f64::consts::TAU / 32.0;
                    out.push([centre[0] + radius * a.cos(), centre[1] + radius * a.sin()]);
                }
            }
            Footprint::Rect { centre, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                for k in 0..32 {
                    let t = f64::from(k % 8) / 8.0 * 2.0 - 1.0;
                    let (lx, ly) = match k / 8 {
                        0 => (t * half[0], -half[1]),
                        1 => (half[0], t * half[1]),
                        2 => (-t * half[0], half[1]),
                        _ => (-half[0], -t * half[1]),
                    };
                    out.push([centre[0] + c * lx - s * ly, centre[1] + s * lx + c * ly]);
                }
            }
        }
        out
    }
}

/// A capsule: a segment swept by a sphere. The arm's links and the gripper's fingers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end of the inner segment, base frame.
    pub a: Point3,
    /// The other end.
    pub b: Point3,
    /// Radius.
    pub radius: f64,
}

impl Capsule {
    /// Points along the inner segment no further apart than the radius.
    pub fn samples(&self) -> Vec<Point3> {
        let len = (self.b - self.a).norm();
        let n = ((len / self.radius.max(0.005)).ceil() as usize).clamp(1, 64);
        (0..=n)
            .map(|k| self.a + (self.b - self.a) * (k as f64 / n as f64))
            .collect()
    }
}

/// Yaw (rotation about z) of a pose, radians.
pub fn yaw_of(pose: &Isometry3) -> f64 {
    let x = pose.rotation * Vector3::x();
    x.y.atan2(x.x)
}

/// Whether the pose keeps its z axis vertical (within about 3°).
pub fn is_upright(pose: &Isometry3) -> bool {
    (pose.rotation * Vector3::z()).z > 0.9986
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rect_and_disc_overlap_and_containment() {
        let rect = Footprint::Rect {
            centre: [0.0, 0.0],
            half: [0.1, 0.05],
            yaw: 0.0,
        };
        let near = Footprint::Disc {
            centre: [0.12, 0.0],
            radius: 0.03,
        };
        let far = Footprint::Disc {
            centre: [0.2, 0.0],
            radius: 0.03,
        };
        assert!(rect.overlaps(&near, 0.0));
        assert!(!rect.overlaps(&far, 0.0));
        let small = Footprint::Disc {
            centre: [0.0, 0.0],
            radius: 0.04,
        };
        assert!(small.within(&rect, 0.0));
        assert!(!near.within(&rect, 0.0));
        let rotated = Footprint::Rect {
            centre: [0.0, 0.0],
            half: [0.1, 0.05],
            yaw: std::f64::consts::FRAC_PI_2,
        };
        assert!(rotated.signed_distance([0.0, 0.09]) < 0.0);
        assert!(rotated.signed_distance([0.09, 0.0]) > 0.0);
    }
}
