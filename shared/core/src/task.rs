//! What the coordinator asks of each robot, and the couplings it sees (Alg. 3's vocabulary).

use crate::math::Pose;
use serde::{Deserialize, Serialize};

/// A connection pair seen in the poses: point `point_a` of robot `a` within ε of point
/// `point_b` of robot `b` (an element of C_conn). Robots are scenario indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ConnPair {
    /// One robot of the pair.
    pub a: usize,
    /// Its connection point (an index into its body's points).
    pub point_a: usize,
    /// The other robot.
    pub b: usize,
    /// The other robot's connection point.
    pub point_b: usize,
}

/// Connected components of the coupling graph C_conn over `n` robots: `comp[r]` is the smallest
/// robot index of r's assembly (a free robot is its own). The coordinator's assemblies and an
/// agent's view of them both come from here.
pub fn components(n: usize, conn: &[ConnPair]) -> Vec<usize> {
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], x: usize) -> usize {
        let mut r = x;
        while p[r] != r {
            r = p[r];
        }
        let mut y = x;
        while p[y] != r {
            let next = p[y];
            p[y] = r;
            y = next;
        }
        r
    }
    for c in conn {
        let (ra, rb) = (find(&mut parent, c.a), find(&mut parent, c.b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            parent[hi] = lo;
        }
    }
    (0..n).map(|r| find(&mut parent, r)).collect()
}

impl ConnPair {
    /// The same pair seen from robot `r` (which must be `a` or `b`): (my point, partner, partner point).
    pub fn from_side(&self, r: usize) -> Option<(usize, usize, usize)> {
        if self.a == r {
            Some((self.point_a, self.b, self.point_b))
        } else if self.b == r {
            Some((self.point_b, self.a, self.point_a))
        } else {
            None
        }
    }
}

/// A robot's task for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Task {
    /// Free and not needed now: stand still.
    Idle,
    /// Anchor of a pair being executed, or a member of an assembly that is not moving: stand still.
    Hold,
    /// Align `my_point` with `partner_point` of robot `partner` (busy in Alg. 3): drive to the pose
    /// `relative` expressed in the partner's frame (the goal's relative pose of the two slots).
    Dock {
        /// The goal pair being docked (its index in the plan's pair list).
        pair: usize,
        /// The robot docked to.
        partner: usize,
        /// The own connection point to bring to the partner's.
        my_point: usize,
        /// The partner's connection point.
        partner_point: usize,
        /// The pose to reach, in the partner's frame.
        relative: Pose,
        /// The lane to arrive by: +1 driving forward (from behind the goal pose), −1 in reverse
        /// (from in front), 0 either (the mover picks). The coordinator fixes it so that two
        /// movers' lanes never overlap and none runs through a placed slot.
        approach: i8,
    },
    /// Member of a moving assembly: mimic robot `leader` (Alg. 3's û_j = û_i).
    Follow {
        /// The robot whose û to take.
        leader: usize,
    },
    /// A free robot in the way of another's docking corridor: drive to `goal` (metres) and wait.
    Clear {
        /// Where to wait, metres.
        goal: [f64; 2],
    },
    /// Leader of an assembly that drives as one (the `drive` and `cross` steps): this û, which
    /// the coordinator chose for the whole assembly; the others follow it (Alg. 3's mimic).
    Steer {
        /// The assembly's û, `[v, ω]` (m/s, rad/s).
        u: [f64; 2],
    },
    /// Decoupling: the pairs are released; drive straight along the own heading at `speed`
    /// (m/s, negative: in reverse) until the coordinator says the robot is clear.
    Release {
        /// Speed along the own heading, m/s (negative: in reverse).
        speed: f64,
    },
    /// A free robot's individual goal (the `go` step): drive to `goal` (metres) and stop there.
    Goto {
        /// Where to stop, metres.
        goal: [f64; 2],
    },
    /// A free robot next in line, waiting in its own lane: drive to `goal` (metres), then turn
    /// on the spot to `heading` (radians) and wait, so that its dock starts on the axis and
    /// aligned.
    Wait {
        /// Where to wait, metres.
        goal: [f64; 2],
        /// Which way to face there, radians.
        heading: f64,
        /// How it gets there along `heading`'s axis, as it will dock: +1 driving forward, −1 in
        /// reverse.
        approach: i8,
    },
}

impl Task {
    /// The task drives the robot (everything but `Idle` and `Hold`).
    pub fn is_moving(&self) -> bool {
        matches!(
            self,
            Task::Dock { .. }
                | Task::Follow { .. }
                | Task::Clear { .. }
                | Task::Steer { .. }
                | Task::Release { .. }
                | Task::Goto { .. }
                | Task::Wait { .. }
        )
    }
}
