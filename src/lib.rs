//! The `puzzle` front command's library. The control core lives in the workspace's other
//! crates; this one runs it:
//!
//! - [`roles`]: what each process does in one tick, as plain functions, and [`runtime`]: one
//!   loop per role over a transport, both re-exported from the role's process crate
//!   (`puzzle-agent-process`, `puzzle-coordinator-process`, `puzzle-world-process`); [`sim`]
//!   runs the ticks all in one process (the closed loop);
//! - [`procs`]: the process subcommands (`world`, `coordinator`, `agent`, `status`, `clean`);
//!   [`launch`]: `run`, the local swarm launcher; [`bench`]: the transport benchmark;
//!   [`hardware`]: real robots (`world --hardware`, `emulate`, `stop`), [`calibrate`]: one
//!   real robot's motor model (`calibrate`);
//! - [`plot`]: pictures; [`experiment`] (gap crossing) and [`formation`] (formation at scale);
//! - [`record`]: MCAP recordings, reading them back and replaying them; [`view`]: the live
//!   Foxglove view; [`observe`]: both as the taps of a run (`--record`, `--view`);
//! - [`cli`]: the arguments; [`commands`]: each subcommand's arguments turned into the plain
//!   options of the module that runs it; [`input`]: the scenario and the failure every
//!   subcommand shares.
//!
//! Modules import downwards only (`commands` → the runners → `runtime` / `sim` → `roles`); no
//! runner imports the CLI. Integration tests drive the same functions.

pub mod animate;
pub mod bench;
pub mod calibrate;
pub mod certs;
pub mod cli;
pub mod commands;
pub mod experiment;
pub mod formation;
pub mod hardware;
pub mod inject;
pub mod input;
pub mod launch;
pub mod observe;
pub mod plot;
pub mod procs;
pub mod record;
pub mod roles;
pub mod runtime;
pub mod sim;
pub mod view;
