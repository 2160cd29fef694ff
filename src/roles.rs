//! What each process does in one tick, as plain functions of its inputs. Each role lives beside
//! its process loop in a crate of its own (`puzzle-agent-process`, `puzzle-coordinator-process`,
//! `puzzle-world-process`); the in-process closed loop (`sim`) and the separate processes call
//! exactly these.

pub use puzzle_agent_process::AgentRole;
pub use puzzle_coordinator_process::{CoordinatorRole, plan_scenario};
pub use puzzle_world_process::WorldRole;
