//! Distance between convex shapes by the Gilbert–Johnson–Keerthi algorithm.
//!
//! Every collision query of the planner reduces to "how far apart are two convex cores"
//! (a box, a cylinder, a segment or a point), with sphere-swept radii added on top: a capsule
//! is a segment core with a radius, a sphere a point core. GJK needs only a support function
//! per shape, so one routine serves every shape pair.
//!
//! Hand-written rather than taken from parry: parry3d ≥ 0.30 is built on glam, while the
//! workspace's poses are nalgebra 0.34, and the planner's hot loop wants no conversions.

use crate::Vector3;
use nalgebra::Matrix3;

/// A convex core shape in the base frame, given by its support mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Core {
    /// A single point.
    Point(Vector3),
    /// A segment between two points.
    Segment(Vector3, Vector3),
    /// A box: centre, rotation (columns = box axes in the base frame), half extents.
    Box {
        centre: Vector3,
        rotation: Matrix3<f64>,
        half: Vector3,
    },
    /// A cylinder along its own z axis: centre, rotation, radius, half height.
    Cylinder {
        centre: Vector3,
        rotation: Matrix3<f64>,
        radius: f64,
        half_height: f64,
    },
}

impl Core {
    /// The point of the shape farthest along `d`.
    pub(crate) fn support(&self, d: &Vector3) -> Vector3 {
        match self {
            Core::Point(p) => *p,
            Core::Segment(a, b) => {
                if a.dot(d) >= b.dot(d) {
                    *a
                } else {
                    *b
                }
            }
            Core::Box {
                centre,
                rotation,
                half,
            } => {
                let l = rotation.tr_mul(d);
                let local = Vector3::new(
                    half.x.copysign(l.x),
                    half.y.copysign(l.y),
                    half.z.copysign(l.z),
                );
                centre + rotation * local
            }
            Core::Cylinder {
                centre,
                rotation,
                radius,
                half_height,
            } => {
                let l = rotation.tr_mul(d);
                let radial = l.x.hypot(l.y);
                let (x, y) = if radial > 1e-12 {
                    (radius * l.x / radial, radius * l.y / radial)
                } else {
                    (0.0, 0.0)
                };
                centre + rotation * Vector3::new(x, y, half_height.copysign(l.z))
            }
        }
    }

    /// Any point of the shape (its centre or first end).
    fn any_point(&self) -> Vector3 {
        match self {
            Core::Point(p) | Core::Segment(p, _) => *p,
            Core::Box { centre, .. } | Core::Cylinder { centre, .. } => *centre,
        }
    }
}

/// Distance between two cores, or a lower bound above `stop_beyond` as soon as one is proven
/// (the caller only needs to know the shapes are farther apart than that). 0 when they overlap.
pub(crate) fn distance(a: &Core, b: &Core, stop_beyond: f64) -> f64 {
    let support = |d: &Vector3| a.support(d) - b.support(&-d);
    let mut simplex = Simplex::new(a.any_point() - b.any_point());
    let mut v = simplex.points[0];
    for _ in 0..64 {
        let vv = v.norm_squared();
        if vv < 1e-18 {
            return 0.0;
        }
        let w = support(&-v);
        // Lower bound on the distance from the separating plane through w.
        let vw = v.dot(&w);
        if vw > 0.0 && vw * vw > stop_beyond * stop_beyond * vv {
            return vw / vv.sqrt();
        }
        // Converged: w brings no progress towards the origin.
        if vv - vw <= 1e-10 * vv.max(1e-6) {
            return vv.sqrt();
        }
        if simplex.contains(&w) {
            return vv.sqrt();
        }
        simplex.push(w);
        match simplex.closest_to_origin() {
            Some(next) => v = next,
            None => return 0.0,
        }
    }
    v.norm()
}

/// The current simplex of GJK: up to four points of the Minkowski difference.
struct Simplex {
    points: [Vector3; 4],
    len: usize,
}

impl Simplex {
    fn new(p: Vector3) -> Self {
        Self {
            points: [p; 4],
            len: 1,
        }
    }

    fn contains(&self, w: &Vector3) -> bool {
        self.points[..self.len]
            .iter()
            .any(|p| (p - w).norm_squared() < 1e-20)
    }

    fn push(&mut self, w: Vector3) {
        self.points[self.len] = w;
        self.len += 1;
    }

    /// Reduces the simplex to the smallest face holding the point closest to the origin and
    /// returns that point; `None` when the origin is inside the tetrahedron.
    fn closest_to_origin(&mut self) -> Option<Vector3> {
        match self.len {
            2 => {
                let (a, b) = (self.points[0], self.points[1]);
                let ab = b - a;
                let t = (-a.dot(&ab) / ab.norm_squared().max(1e-300)).clamp(0.0, 1.0);
                if t <= 0.0 {
                    self.keep(&[0]);
                    Some(a)
                } else if t >= 1.0 {
                    self.keep(&[1]);
                    Some(b)
                } else {
                    Some(a + ab * t)
                }
            }
            3 => {
                let (p, keep) = closest_on_triangle(self.points[0], self.points[1], self.points[2]);
                self.keep_mask(keep, [0, 1, 2]);
                Some(p)
            }
            4 => self.closest_on_tetrahedron(),
            _ => Some(self.points[0]),
        }
    }

    fn keep(&mut self, idx: &[usize]) {
        let old = self.points;
        for (k, &i) in idx.iter().enumerate() {
            self.points[k] = old[i];
        }
        self.len = idx.len();
    }

    fn keep_mask(&mut self, mask: [bool; 3], idx: [usize; 3]) {
        let old = self.points;
        let mut n = 0;
        for (k, &i) in idx.iter().enumerate() {
            if mask[k] {
                self.points[n] = old[i];
                n += 1;
            }
        }
        self.len = n;
    }

    fn closest_on_tetrahedron(&mut self) -> Option<Vector3> {
        let [a, b, c, d] = self.points;
        let faces = [
            ([0, 1, 2], 3),
            ([0, 1, 3], 2),
            ([0, 2, 3], 1),
            ([1, 2, 3], 0),
        ];
        let pts = [a, b, c, d];
        let mut best: Option<(f64, Vector3, [bool; 3], [usize; 3])> = None;
        for (face, opposite) in faces {
            let (p0, p1, p2) = (pts[face[0]], pts[face[1]], pts[face[2]]);
            let n = (p1 - p0).cross(&(p2 - p0));
            let side_origin = -p0.dot(&n);
            let side_opposite = (pts[opposite] - p0).dot(&n);
            // The origin is outside this face when it lies on the other side from the 4th point.
            if side_origin * side_opposite < 0.0 {
                let (p, mask) = closest_on_triangle(p0, p1, p2);
                let dist = p.norm_squared();
                if best.as_ref().is_none_or(|b| dist < b.0) {
                    best = Some((dist, p, mask, face));
                }
            }
        }
        let (_, p, mask, face) = best?;
        self.keep_mask(mask, face);
        Some(p)
    }
}

/// Closest point of triangle abc to the origin and which vertices span the feature holding it
/// (Voronoi-region method).
fn closest_on_triangle(a: Vector3, b: Vector3, c: Vector3) -> (Vector3, [bool; 3]) {
    let ab = b - a;
    let ac = c - a;
    let ap = -a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [true, false, false]);
    }
    let bp = -b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [false, true, false]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let t = d1 / (d1 - d3);
        return (a + ab * t, [true, true, false]);
    }
    let cp = -c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [false, false, true]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let t = d2 / (d2 - d6);
        return (a + ac * t, [true, false, true]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * t, [false, true, true]);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (a + ab * v + ac * w, [true, true, true])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box(centre: Vector3) -> Core {
        Core::Box {
            centre,
            rotation: Matrix3::identity(),
            half: Vector3::new(0.5, 0.5, 0.5),
        }
    }

    #[test]
    fn point_to_box_face_edge_and_inside() {
        let b = unit_box(Vector3::zeros());
        let face = distance(&Core::Point(Vector3::new(2.0, 0.1, 0.0)), &b, f64::MAX);
        assert!((face - 1.5).abs() < 1e-9, "{face}");
        let edge = distance(&Core::Point(Vector3::new(1.5, 1.5, 0.0)), &b, f64::MAX);
        assert!((edge - 2f64.sqrt()).abs() < 1e-9, "{edge}");
        let inside = distance(&Core::Point(Vector3::new(0.1, 0.2, 0.0)), &b, f64::MAX);
        assert_eq!(inside, 0.0);
    }

    #[test]
    fn segment_to_segment_skew() {
        let s1 = Core::Segment(Vector3::new(-1.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0));
        let s2 = Core::Segment(Vector3::new(0.3, -1.0, 0.7), Vector3::new(0.3, 1.0, 0.7));
        assert!((distance(&s1, &s2, f64::MAX) - 0.7).abs() < 1e-9);
    }

    #[test]
    fn segment_to_cylinder_side_and_cap() {
        let cyl = Core::Cylinder {
            centre: Vector3::zeros(),
            rotation: Matrix3::identity(),
            radius: 0.1,
            half_height: 0.2,
        };
        let side = Core::Segment(Vector3::new(0.5, -1.0, 0.0), Vector3::new(0.5, 1.0, 0.0));
        assert!((distance(&side, &cyl, f64::MAX) - 0.4).abs() < 1e-9);
        let above = Core::Segment(Vector3::new(-1.0, 0.0, 0.5), Vector3::new(1.0, 0.0, 0.5));
        assert!((distance(&above, &cyl, f64::MAX) - 0.3).abs() < 1e-9);
        let through = Core::Segment(Vector3::new(-1.0, 0.0, 0.1), Vector3::new(1.0, 0.0, 0.1));
        assert_eq!(distance(&through, &cyl, f64::MAX), 0.0);
    }

    #[test]
    fn early_exit_gives_a_lower_bound_beyond_the_threshold() {
        let b = unit_box(Vector3::new(10.0, 0.0, 0.0));
        let d = distance(&Core::Point(Vector3::zeros()), &b, 1.0);
        assert!(d > 1.0 && d <= 9.5 + 1e-9, "{d}");
    }

    #[test]
    fn rotated_boxes() {
        let r =
            nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_4);
        let a = Core::Box {
            centre: Vector3::zeros(),
            rotation: *r.matrix(),
            half: Vector3::new(0.5, 0.5, 0.5),
        };
        let b = unit_box(Vector3::new(2.0, 0.0, 0.0));
        // The rotated box's corner reaches x = √2/2.
        let expect = 2.0 - 0.5 - 0.5 * 2f64.sqrt();
        assert!((distance(&a, &b, f64::MAX) - expect).abs() < 1e-9);
    }
}
