//! Newtypes for a robot's two names, so its place in scenario order is never mistaken for its id.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A robot's id as written in the scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct RobotId(pub u32);

/// A robot's place in the scenario's robot list (scenario order), as the wire carries it: every
/// per-robot list of a message (poses, tasks, live) is in this order, and an index names a robot
/// within one swarm only, where a [`RobotId`] names it in file names, topics and logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct RobotIndex(pub u32);

impl RobotIndex {
    /// The index of the robot at `r` in scenario order (a scenario holds far fewer than 2³²).
    pub fn of(r: usize) -> Self {
        RobotIndex(r as u32)
    }

    /// The index, for indexing per-robot lists.
    pub fn get(self) -> usize {
        self.0 as usize
    }
}

impl fmt::Display for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}
