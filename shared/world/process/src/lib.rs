//! The world process, beside the simulated world (`puzzle-world`): the world's part of a tick
//! ([`WorldRole`], which `puzzle simulate` calls too), its loop over a transport
//! ([`run_world`]: lock-step and real time as two strategies) and what a run reports
//! ([`WorldReport`], with the [`Summary`] `puzzle simulate` prints too).

mod process_loop;
mod role;
mod summary;

pub use process_loop::{WorldReport, run_world};
pub use role::WorldRole;
pub use summary::{Summary, Trajectory};
