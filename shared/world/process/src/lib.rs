//! The world process, beside the simulated world (`puzzle-world`): the world's part of a tick
//! ([`WorldRole`], which `puzzle simulate` calls too), the [`Bodies`] its loop steps (the
//! simulated ones, or real robots behind `puzzle-hardware`), its loop over a transport
//! ([`run_world`]: lock-step and real time as two strategies) and what a run reports
//! ([`WorldReport`], with the [`Summary`] `puzzle simulate` prints too). A [`Tap`] given to
//! [`run_world_on`] sees every message the world sees (`--record`, `--view`).

mod bodies;
mod process_loop;
mod role;
mod summary;
mod tap;

pub use bodies::{Bodies, BodyCounts};
pub use process_loop::{WorldReport, run_world, run_world_on};
pub use role::WorldRole;
pub use summary::{Summary, Trajectory};
pub use tap::Tap;
