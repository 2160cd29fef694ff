//! What a run reports: the summary `puzzle simulate` prints and the world process reports, and
//! the poses sampled for pictures.

use puzzle_coordinator::StepReport;
use puzzle_shared::Pose;
use serde::Serialize;

/// The summary `puzzle simulate` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The goal was formed (the `form` step was done).
    pub formed: bool,
    /// Every step of the sequence was done (for a scenario without steps: `formed`).
    pub completed: bool,
    /// Each step that ran: outcome, start and duration.
    pub steps: Vec<StepReport>,
    pub sim_time_s: f64,
    pub ticks: u64,
    pub pairs_formed: usize,
    pub pairs_goal: usize,
    pub coupling_breaks: u64,
    /// Couplings undone on command (`decouple`); never breaks.
    pub releases: u64,
    pub collisions: u64,
    /// Robots that fell into a gap.
    pub falls: u64,
    /// Couplings latched in the world at the end.
    pub latched_pairs: usize,
    pub final_poses: Vec<[f64; 3]>,
    /// Pairs that stopped without being done while forming, why, and who took over the slot
    /// (the coordinator's record; a `run` world has none to report, its coordinator logs them).
    pub stalls: Vec<puzzle_coordinator::schedule::Stall>,
}

/// One robot's motion, sampled for pictures.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Sample times, seconds.
    pub times: Vec<f64>,
    /// `poses[k][r]`: robot r at sample k.
    pub poses: Vec<Vec<Pose>>,
}
