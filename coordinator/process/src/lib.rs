//! The coordinator process, beside the coordinator's pure core (`puzzle-coordinator`): the
//! coordinator's part of a tick ([`CoordinatorRole`], which `puzzle simulate` calls too, and
//! [`plan_scenario`], Alg. 2 on a scenario's start poses) and its loop over a transport
//! ([`run_coordinator`]: for each pose frame the directive, the status, the û and u*).

mod process_loop;
mod role;

pub use process_loop::run_coordinator;
pub use role::{CoordinatorRole, Cut, plan_scenario};
