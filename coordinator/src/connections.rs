//! C_conn and the assemblies it makes, from one tick's poses (Alg. 3's first step).
//!
//! The coordinator detects the couplings once per tick ([`Connections::detect`]) and hands the
//! result to whichever step runs: the schedule while forming, the drive, decouple and go steps
//! of a [`crate::Sequence`] otherwise. Poses go in here, and nothing downstream looks at the
//! couplings any other way.

use crate::schedule::Directive;
use puzzle_shared::goal::coincident_points;
use puzzle_shared::{BodyGeometry, ConnPair, Pose, Task};

/// C_conn of one tick and its connected components.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Connections {
    /// C_conn: every knob–hole pair of two robots within ε.
    pub pairs: Vec<ConnPair>,
    /// `comp[r]`: the smallest robot index of robot r's assembly (r itself when free).
    pub comp: Vec<usize>,
}

impl Connections {
    /// C_conn of `poses` (ε = `eps`, metres) and the assemblies it makes.
    pub fn detect(poses: &[Pose], body: &BodyGeometry, eps: f64) -> Self {
        Self::of(poses.len(), detect_connections(poses, body, eps))
    }

    /// The assemblies that `pairs` make among `n` robots.
    pub fn of(n: usize, pairs: Vec<ConnPair>) -> Self {
        let comp = components(n, &pairs);
        Self { pairs, comp }
    }

    /// A robot that is not in robot `r`'s assembly, if any: the whole swarm is one assembly
    /// when there is none.
    pub fn outside_of(&self, r: usize) -> Option<usize> {
        self.comp.iter().position(|&c| c != self.comp[r])
    }

    /// A directive with these tasks and the assemblies of these couplings (members in ascending
    /// order, assemblies ordered by their smallest member, as the schedule orders them).
    pub fn directive(&self, tasks: Vec<Task>) -> Directive {
        let n = self.comp.len();
        let mut assemblies: Vec<Vec<usize>> = Vec::new();
        let mut assembly_of = vec![None; n];
        for root in 0..n {
            let members: Vec<usize> = (0..n).filter(|&r| self.comp[r] == root).collect();
            if members.len() >= 2 {
                for &m in &members {
                    assembly_of[m] = Some(assemblies.len());
                }
                assemblies.push(members);
            }
        }
        Directive {
            tasks,
            assemblies,
            assembly_of,
            conn: self.pairs.clone(),
        }
    }
}

/// C_conn from poses: every knob–hole pair of two robots within `eps` of each other.
pub fn detect_connections(poses: &[Pose], body: &BodyGeometry, eps: f64) -> Vec<ConnPair> {
    let reach = 2.0 * body.circumradius() + eps;
    let mut out = Vec::new();
    for a in 0..poses.len() {
        for b in a + 1..poses.len() {
            if poses[a].distance(&poses[b]) > reach {
                continue;
            }
            for (pa, pb, _) in coincident_points(body, &poses[a], &poses[b], eps) {
                out.push(ConnPair {
                    a,
                    point_a: pa,
                    b,
                    point_b: pb,
                });
            }
        }
    }
    out
}

/// Connected components of the coupling graph (shared with the agents' view of assemblies).
pub use puzzle_shared::components;
