//! The `puzzle` front command's library: the per-process tick functions ([`roles`]), the
//! in-process closed loop over them ([`sim`]), the process loops over a transport ([`runtime`]),
//! the process subcommands and the local swarm launcher ([`procs`]), pictures ([`plot`]), the
//! experiments ([`experiment`]: gap crossing; [`formation`]: formation at scale), the
//! transport benchmark ([`bench`]) and argument parsing ([`cli`]). Integration tests drive the same functions.

pub mod bench;
pub mod cli;
pub mod experiment;
pub mod formation;
pub mod plot;
pub mod procs;
pub mod roles;
pub mod runtime;
pub mod sim;
