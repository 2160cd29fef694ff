//! The `puzzle` front command's library: the in-process closed loop ([`sim`]), pictures
//! ([`plot`]) and the subcommands ([`cli`]). Integration tests drive the same functions.

pub mod cli;
pub mod plot;
pub mod procs;
pub mod roles;
pub mod runtime;
pub mod sim;
