//! Integration tests of the `puzzle` front command and the closed loop.

mod cli;
mod formation;
mod processes;
mod runtime;
mod scenarios;
mod util;
