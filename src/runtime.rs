//! The runtime loops of the separate processes — world, coordinator, agent — over any
//! [`Transport`]. Each loop is the only code of its process that touches the transport and the
//! clock; the tick's work is done by the roles ([`crate::roles`]), exactly as in the in-process closed loop.
//!
//! Protocol, tick k:
//! 1. world → coordinator: `PoseFrame(k)` (poses, which agents are alive, the mode of time);
//! 2. coordinator → agents and world: `Directive(k)` (the frame's poses and mode of time, tasks,
//!    assemblies, C_conn, formed, robots left out) — an agent needs nothing else to act;
//! 3. each agent → coordinator and followers: `UHat(k)` (a follower first waits for its leader's);
//! 4. coordinator → each member of an assembly: `UStar(k)` (its u* of the assembly's QP);
//! 5. each agent → world: `Command(k)` (wheel PWM).
//!
//! Modes of time (the world chooses; frames and directives say which):
//! - **lock-step**: the world steps once it has the command of every live agent (one missing
//!   after the timeout counts as a miss and drives zero PWM) and holds its clock while no
//!   coordinator is alive. Deterministic: the same scenario gives `simulate`'s result bit for bit.
//!   The world re-sends the tick's frame while it waits and the coordinator re-sends the tick's
//!   directive (then, and while û are missing); whoever sees its tick's message again re-sends
//!   its own, so a message lost while subscriptions were still being discovered costs a retry,
//!   not a deadlock.
//! - **real-time**: the world steps every control period on the wall clock with the commands that
//!   came for the tick. A robot whose newest command is older than `stale_after` gets zero PWM
//!   (the firmware's command watchdog): with the coordinator gone, agents get no directive and
//!   send nothing, so every robot stops. A newer frame (coordinator) or directive (agent)
//!   pre-empts whatever was still awaited.
//!
//! Messages of other ticks or undecodable are dropped and counted; a frame or directive of
//! another scenario (hash) stops the process with [`LoopError::ForeignScenario`].
//!
//! Each role's loop reads as handlers of what it receives and lives beside its role: the
//! world's in `shared/world/process` (`puzzle-world-process`), the coordinator's in
//! `coordinator/process` (`puzzle-coordinator-process`), the agent's in `agent/process`
//! (`puzzle-agent-process`), all re-exported here; what the loops share — the endpoint (a
//! transport with the process's identity), events and waits, live agents, loop settings and the
//! scenario hash — sits next to the transport in `shared/process`.

pub use puzzle_agent_process::{AgentExit, run_agent};
pub use puzzle_coordinator_process::run_coordinator;
pub use puzzle_process::{
    Clock, Dropped, Latency, LoopError, LoopSettings, WARM_UP_TICKS, WARM_UP_TIMEOUT, scenario_hash,
};
pub use puzzle_world_process::{Tap, WorldReport, run_world, run_world_on};
