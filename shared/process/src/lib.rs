//! What every PuzzleSwarm process shares around its role's loop, next to the transport: the
//! loop machinery ([`loops`]: the endpoint, events and waits, live agents, loop settings, the
//! scenario hash) and how a process opens its transport and ends with an exit code ([`open`]).
//! The role loops live beside their roles: the agent's in `agent/process`, the coordinator's
//! in `coordinator/process`, the world's in `shared/world/process`. The control core does not
//! depend on this crate.

pub mod loops;
pub mod open;

pub use loops::{
    Clock, Dropped, Latency, LoopError, LoopSettings, WARM_UP_TICKS, WARM_UP_TIMEOUT, scenario_hash,
};
mod logging;
pub use logging::init_logging;
pub use open::{
    Failure, MAX_SPIN_US, TlsOptions, TransportKind, TransportOptions, check_swarm, open_transport,
    process_settings, zenoh_config,
};
