//! Integration tests of the `puzzle` front command and the closed loop.

mod cli;
mod formation;
mod scenarios;
mod util;
