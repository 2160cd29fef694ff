//! The world process, beside the simulated world (`puzzle-world`): the world's part of a tick
//! ([`WorldRole`], which `puzzle simulate` calls too), its loop over a transport
//! ([`run_world`]: lock-step and real time as two strategies) and what a run reports
//! ([`WorldReport`], with the [`Summary`] `puzzle simulate` prints too). A [`Tap`] given to
//! [`run_world_tapped`] sees every message the world sees (`--record`, `--view`).

mod process_loop;
mod role;
mod summary;
mod tap;

pub use process_loop::{WorldReport, run_world, run_world_tapped};
pub use role::WorldRole;
pub use summary::{Summary, Trajectory};
pub use tap::Tap;
