//! Goal configurations: N relative poses (paper §II). Any rigid transform of a goal is the same goal.

use crate::geometry::{BodyGeometry, penetration};
use crate::math::Pose;
use serde::{Deserialize, Serialize};

/// How a goal was described in the scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum GoalLayout {
    /// `n` robots front to back along the heading.
    Line {
        /// How many robots.
        n: usize,
    },
    /// A rows × cols grid; rows run across the heading, columns along it.
    Mesh {
        /// Rows, across the heading.
        rows: usize,
        /// Columns, along the heading.
        cols: usize,
    },
    /// Explicit relative poses.
    Poses(Vec<Pose>),
}

/// In words, short at any size: `line of 4`, `3 × 3 mesh`, `36 poses` (a goal of poses is
/// not listed: `puzzle plan` printed 10 KB of them at 256 robots).
impl std::fmt::Display for GoalLayout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Line { n } => write!(f, "line of {n}"),
            Self::Mesh { rows, cols } => write!(f, "{rows} × {cols} mesh"),
            Self::Poses(p) => write!(f, "{} poses", p.len()),
        }
    }
}

/// Two connection points that coincide in a goal: point `point_a` of slot `a`, `point_b` of `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalContact {
    /// One slot.
    pub a: usize,
    /// Its connection point.
    pub point_a: usize,
    /// The other slot.
    pub b: usize,
    /// The other slot's connection point.
    pub point_b: usize,
    /// How far apart the two points are in the goal, metres (under [`COINCIDENT_TOL`]).
    pub distance: f64,
}

/// A goal configuration: slot poses, relative, metres and radians.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// Each slot's pose, relative to the goal's frame.
    pub poses: Vec<Pose>,
}

/// Two points closer than this count as coincident in a goal.
pub const COINCIDENT_TOL: f64 = 1e-6;

impl Goal {
    /// Generates the slot poses for `layout` with bodies of side `side`.
    pub fn generate(layout: &GoalLayout, side: f64) -> Self {
        let poses = match layout {
            // Slot 0 is the front of the line; each next slot sits one body length behind.
            GoalLayout::Line { n } => (0..*n)
                .map(|k| Pose::new(-(k as f64) * side, 0.0, 0.0))
                .collect(),
            // Row r, column c: column 0 is the front, row 0 the left.
            GoalLayout::Mesh { rows, cols } => (0..*rows)
                .flat_map(|r| {
                    (0..*cols).map(move |c| Pose::new(-(c as f64) * side, -(r as f64) * side, 0.0))
                })
                .collect(),
            GoalLayout::Poses(p) => p.clone(),
        };
        Self { poses }
    }

    /// How many slots.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// The goal has no slot.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Connection points of slots `a` and `b` that coincide (within [`COINCIDENT_TOL`]) with a
    /// knob meeting a hole on facing sides.
    pub fn contacts_between(&self, body: &BodyGeometry, a: usize, b: usize) -> Vec<GoalContact> {
        coincident_points(body, &self.poses[a], &self.poses[b], COINCIDENT_TOL)
            .into_iter()
            .map(|(pa, pb, d)| GoalContact {
                a,
                point_a: pa,
                b,
                point_b: pb,
                distance: d,
            })
            .collect()
    }

    /// Every coincident contact of the goal, each pair of slots once (a < b).
    pub fn all_contacts(&self, body: &BodyGeometry) -> Vec<GoalContact> {
        let mut out = Vec::new();
        for (a, b) in near_pairs(&self.poses, body) {
            out.extend(self.contacts_between(body, a, b));
        }
        out
    }

    /// Slots that have no connection pair with any other slot, and pairs of slots whose bodies
    /// overlap: a goal with either cannot be formed.
    pub fn defects(&self, body: &BodyGeometry) -> GoalDefects {
        let contacts = self.all_contacts(body);
        let isolated = (0..self.len())
            .filter(|&s| self.len() > 1 && !contacts.iter().any(|c| c.a == s || c.b == s))
            .collect();
        let mut overlapping = Vec::new();
        for (a, b) in near_pairs(&self.poses, body) {
            {
                let pa = body.outline_world(&self.poses[a]);
                let pb = body.outline_world(&self.poses[b]);
                if penetration(&pa, &pb).is_some_and(|d| d > 1e-6) {
                    overlapping.push((a, b));
                }
            }
        }
        GoalDefects {
            isolated,
            overlapping,
        }
    }
}

/// What makes a goal impossible to form.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GoalDefects {
    /// Slots with no connection pair to any other slot.
    pub isolated: Vec<usize>,
    /// Pairs of slots (a < b) whose bodies overlap.
    pub overlapping: Vec<(usize, usize)>,
}

/// Every pair (a < b, in order) of bodies at `poses` whose centres are close enough for them to
/// touch or overlap (within two circumradii and a millimetre): the others can do neither, so
/// O(N²) geometry becomes O(N²) subtractions plus the geometry of neighbours.
pub fn near_pairs(poses: &[Pose], body: &BodyGeometry) -> Vec<(usize, usize)> {
    let reach = 2.0 * body.circumradius() + 1e-3;
    let mut out = Vec::new();
    for a in 0..poses.len() {
        for b in a + 1..poses.len() {
            if poses[a].distance(&poses[b]) <= reach {
                out.push((a, b));
            }
        }
    }
    out
}

/// Point pairs (index on `a`, index on `b`, distance) of two bodies at `pa`, `pb` that are within
/// `tol` of each other, a knob facing a hole on opposite sides.
pub fn coincident_points(
    body: &BodyGeometry,
    pa: &Pose,
    pb: &Pose,
    tol: f64,
) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::new();
    for (i, ci) in body.points.iter().enumerate() {
        let wi = pa.transform_point(ci.offset());
        let ni = pa.rotate(ci.normal());
        for (j, cj) in body.points.iter().enumerate() {
            if ci.gender == cj.gender {
                continue;
            }
            let wj = pb.transform_point(cj.offset());
            let nj = pb.rotate(cj.normal());
            let d = (wi - wj).norm();
            if d <= tol && ni.dot(&nj) < -0.9 {
                out.push((i, j, d));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_layout_in_words_counts_its_poses_rather_than_listing_them() {
        let poses = Goal::generate(&GoalLayout::Line { n: 256 }, 0.05).poses;
        assert_eq!(GoalLayout::Poses(poses).to_string(), "256 poses");
        assert_eq!(GoalLayout::Line { n: 4 }.to_string(), "line of 4");
        assert_eq!(
            GoalLayout::Mesh { rows: 2, cols: 3 }.to_string(),
            "2 × 3 mesh"
        );
    }

    #[test]
    fn mesh_2x2_has_four_contacting_sides() {
        let body = BodyGeometry::puzzlebot();
        let g = Goal::generate(&GoalLayout::Mesh { rows: 2, cols: 2 }, body.side);
        let contacts = g.all_contacts(&body);
        // Four adjacent sides, two connection pairs per side.
        assert_eq!(contacts.len(), 8);
        assert_eq!(g.defects(&body), GoalDefects::default());
    }

    #[test]
    fn isolated_slot_is_a_defect() {
        let body = BodyGeometry::puzzlebot();
        let g = Goal {
            poses: vec![
                Pose::new(0.0, 0.0, 0.0),
                Pose::new(0.05, 0.0, 0.0),
                Pose::new(0.3, 0.0, 0.0),
            ],
        };
        assert_eq!(g.defects(&body).isolated, vec![2]);
    }
}
