//! What one robot's agent reads of a tick: its task and the part of the swarm that task needs.
//!
//! The coordinator knows every pose; an agent needs only those its task looks at (its partner,
//! the members of its assembly that move with it, the bodies near it and along its way). A
//! [`Sight`] carries exactly those, so what an agent reads and computes per tick does not grow
//! with the swarm. The coordinator cuts one per robot per tick (`puzzle_coordinator::sight`);
//! `puzzle simulate` hands the agents the same sights as the processes get over the wire, so
//! both agree bit for bit.

use crate::math::Pose;
use crate::task::{ConnPair, Task};

/// One robot as another robot's agent sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    /// Its index, scenario order.
    pub index: usize,
    /// Its pose this tick.
    pub pose: Pose,
    /// Its assembly: the smallest robot index of it (its own index when free), as
    /// [`crate::components`] names assemblies.
    pub assembly: usize,
    /// Its assembly has three robots or more (a wall a way is planned round).
    pub wall: bool,
}

/// One robot's share of a tick's directive.
#[derive(Debug, Clone, PartialEq)]
pub struct Sight {
    /// Its task.
    pub task: Task,
    /// Another robot follows it this tick (leader mimic): it sends its û where followers read it.
    pub leads: bool,
    /// The members of its assembly it sees, itself included (itself alone when free). A moving
    /// task sees every member (they move as one body); a still one its coupled neighbours.
    pub assembly: Vec<usize>,
    /// Every robot it sees, itself included, ascending by index.
    pub seen: Vec<Seen>,
    /// C_conn between robots it sees.
    pub conn: Vec<ConnPair>,
}
