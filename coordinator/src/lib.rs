//! The coordinator's pure core: the paper's global decisions.
//!
//! - [`assignment`]: Alg. 1 (MST over the pose graph, then the closest connection-point pair
//!   per edge) and Alg. 2 (centre alignment, sorted goal pairs, Hungarian assignment).
//! - [`connections`]: C_conn (every knob–hole pair within ε) and the assemblies it makes,
//!   detected once per tick and handed to whichever step runs.
//! - [`order`]: the build order, planned by disassembly so that no slot is ever walled in,
//!   and the constraints a parallel schedule keeps.
//! - [`schedule`]: Alg. 3's bookkeeping (busy, C_goal, C_exec, C_conn, completion at ε) as a
//!   state machine that turns poses into per-robot tasks and assemblies.
//! - [`sequence`]: behaviour sequences (form, drive, cross, decouple, go) step by step, each
//!   with its completion test and time limit.
//! - [`sight`]: each robot's share of a tick's directive, what its agent's task looks at.
//! - [`qp`]: the assembly QP of eq. 6 with the linearised pair constraints of eq. 5, each
//!   robot's feasibility polygon and box, solved with clarabel once per assembly.
//!
//! Every function takes inputs and returns outputs; the runtime loop owns clocks and transports.

pub mod assignment;
pub mod connections;
pub mod lap;
pub mod order;
pub mod qp;
pub mod schedule;
pub mod sequence;
pub mod sight;

pub use assignment::{GoalPair, Plan, PlanError, PlanOptions, plan};
pub use connections::Connections;
pub use qp::{QpOutcome, QpSettings, solve_assembly};
pub use schedule::{Directive, Schedule, ScheduleSettings};
pub use sequence::{Decision, Sequence, SequenceSetup, StepReport};
