//! Integration tests of the `puzzle` front command and the closed loop.

mod calibrate;
mod certs;
mod cli;
mod formation;
mod hardware;
mod hosts;
mod pilots;
mod processes;
mod record;
mod recovery;
mod relay;
mod runtime;
mod scenarios;
mod sequences;
mod util;
mod worlds;
