//! Robot body geometry: a convex outline and the connection points on it.
//!
//! The default body is the PuzzleBot of the paper's Fig. 2a: a square of side L = 0.05 m with
//! eight connection points, two on each side at ±L/4 from the side's midpoint. Each side carries
//! one knob and one hole. Walking counter-clockwise around the outline, the point ahead on each
//! side is the knob; with that rotational convention any side can mate with any side of another
//! body (relative headings a multiple of 90°) and a knob always meets a hole.

use crate::math::{Pose, Vec2};
use serde::{Deserialize, Serialize};

/// Whether a connection point is a passive knob or the hole that receives one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Gender {
    /// A passive knob that enters a hole.
    Knob,
    /// A hole that receives a knob.
    Hole,
}

/// One connection point in the body frame (x forward, y left), metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConnectionPoint {
    /// Position in the body frame, metres.
    pub offset: [f64; 2],
    /// Outward unit normal of the side the point sits on.
    pub normal: [f64; 2],
    /// Knob or hole.
    pub gender: Gender,
}

impl ConnectionPoint {
    /// [`Self::offset`] as a vector.
    pub fn offset(&self) -> Vec2 {
        Vec2::new(self.offset[0], self.offset[1])
    }
    /// [`Self::normal`] as a vector.
    pub fn normal(&self) -> Vec2 {
        Vec2::new(self.normal[0], self.normal[1])
    }
}

/// A rigid body outline (convex, counter-clockwise vertices in the body frame) and its points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyGeometry {
    /// Side length of the square body, metres (the paper's L; 0.05 for a PuzzleBot).
    pub side: f64,
    /// The outline's vertices, counter-clockwise, body frame, metres.
    pub outline: Vec<[f64; 2]>,
    /// The connection points, in the order their indices name them.
    pub points: Vec<ConnectionPoint>,
}

impl BodyGeometry {
    /// The paper's PuzzleBot body: square of side `side` with eight connection points.
    pub fn square(side: f64) -> Self {
        let h = side / 2.0;
        let q = side / 4.0;
        let pt = |x: f64, y: f64, nx: f64, ny: f64, gender| ConnectionPoint {
            offset: [x, y],
            normal: [nx, ny],
            gender,
        };
        use Gender::{Hole, Knob};
        Self {
            side,
            outline: vec![[h, -h], [h, h], [-h, h], [-h, -h]],
            points: vec![
                pt(h, -q, 1.0, 0.0, Hole),
                pt(h, q, 1.0, 0.0, Knob),
                pt(q, h, 0.0, 1.0, Hole),
                pt(-q, h, 0.0, 1.0, Knob),
                pt(-h, q, -1.0, 0.0, Hole),
                pt(-h, -q, -1.0, 0.0, Knob),
                pt(-q, -h, 0.0, -1.0, Hole),
                pt(q, -h, 0.0, -1.0, Knob),
            ],
        }
    }

    /// A PuzzleBot's body: [`Self::square`] of side 0.05 m.
    pub fn puzzlebot() -> Self {
        Self::square(0.05)
    }

    /// World position of connection point `k` for a body at `pose`.
    pub fn point_world(&self, pose: &Pose, k: usize) -> Vec2 {
        pose.transform_point(self.points[k].offset())
    }

    /// Outline vertices in the world frame.
    pub fn outline_world(&self, pose: &Pose) -> Vec<Vec2> {
        self.outline
            .iter()
            .map(|v| pose.transform_point(Vec2::new(v[0], v[1])))
            .collect()
    }

    /// Radius of the smallest circle about the body origin that contains the outline.
    pub fn circumradius(&self) -> f64 {
        // One square root of the largest square: the same value (a square root is monotone),
        // and this is asked for every body near every mover every tick.
        self.outline
            .iter()
            .map(|v| v[0] * v[0] + v[1] * v[1])
            .fold(0.0, f64::max)
            .sqrt()
    }
}

/// Penetration depth of two convex polygons by the separating-axis test: `None` when they are
/// separated (or only touch), otherwise the smallest overlap along any edge normal, metres.
pub fn penetration(a: &[Vec2], b: &[Vec2]) -> Option<f64> {
    let mut min_overlap = f64::INFINITY;
    for poly in [a, b] {
        for k in 0..poly.len() {
            let e = poly[(k + 1) % poly.len()] - poly[k];
            let n = Vec2::new(-e.y, e.x).normalize();
            let (amin, amax) = project(a, n);
            let (bmin, bmax) = project(b, n);
            let overlap = amax.min(bmax) - amin.max(bmin);
            if overlap <= 0.0 {
                return None;
            }
            min_overlap = min_overlap.min(overlap);
        }
    }
    Some(min_overlap)
}

fn project(poly: &[Vec2], n: Vec2) -> (f64, f64) {
    poly.iter()
        .map(|p| p.dot(&n))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| {
            (lo.min(d), hi.max(d))
        })
}

/// Smallest distance between two convex polygons; 0 when they overlap or touch.
pub fn polygon_distance(a: &[Vec2], b: &[Vec2]) -> f64 {
    signed_distance(a, b).max(0.0)
}

/// [`polygon_distance`] where the polygons are apart, the negated [`penetration`] depth where
/// they overlap: unlike the distance, it tells a body touching another from one pressed into it.
pub fn signed_distance(a: &[Vec2], b: &[Vec2]) -> f64 {
    if let Some(depth) = penetration(a, b) {
        return -depth;
    }
    let mut d = f64::INFINITY;
    for (p, q) in [(a, b), (b, a)] {
        for v in p {
            for k in 0..q.len() {
                d = d.min(point_segment_distance(*v, q[k], q[(k + 1) % q.len()]));
            }
        }
    }
    d
}

/// Distance from point `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t - p).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eight_points_two_per_side_alternating_gender() {
        let g = BodyGeometry::puzzlebot();
        assert_eq!(g.points.len(), 8);
        for side in 0..4 {
            let a = &g.points[2 * side];
            let b = &g.points[2 * side + 1];
            assert_eq!(a.normal, b.normal);
            assert_ne!(a.gender, b.gender);
        }
    }

    #[test]
    fn squares_side_by_side_touch_but_do_not_overlap() {
        let g = BodyGeometry::puzzlebot();
        let a = g.outline_world(&Pose::new(0.0, 0.0, 0.0));
        let b = g.outline_world(&Pose::new(0.05, 0.0, 0.0));
        assert!(penetration(&a, &b).is_none());
        let c = g.outline_world(&Pose::new(0.049, 0.0, 0.0));
        assert!((penetration(&a, &c).unwrap() - 0.001).abs() < 1e-9);
        let d = g.outline_world(&Pose::new(0.06, 0.0, 0.0));
        assert!((polygon_distance(&a, &d) - 0.01).abs() < 1e-9);
    }
}
