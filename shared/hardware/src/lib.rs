//! PuzzleSwarm on real robots. The world process (`puzzle world --hardware HW.toml`) steps
//! [`HardwareBodies`] instead of the simulated ones: poses come from the tracker's NatNet
//! stream ([`tracker`], decoded by [`natnet`]) and each robot's command goes out through the
//! base station ([`link`]: one tokio task per robot connection, speaking the PuzzleBot firmware
//! of [`puzzlebot`] behind the [`link::Firmware`] trait), which brakes what the agents, the
//! tracker or an emergency stop leave unattended. [`config`] reads the hardware file.
//! [`emulate`] is the other side of both protocols — simulated bodies (`puzzle-world`) behind
//! one TCP client per robot and a NatNet stream with noise and dropouts — so all of it runs
//! and is tested without a lab. [`calibrate`] fits one robot's motor model (§VI-A) to PWM
//! holds that [`rig`] drives through the same link and tracker (`puzzle calibrate`).
//!
//! Nothing here is part of the control core: sockets, clocks and threads stay in this crate.

pub mod bodies;
pub mod calibrate;
pub mod config;
pub mod emulate;
pub mod link;
pub mod natnet;
pub mod puzzlebot;
pub mod rig;
pub mod tracker;

pub use bodies::{HardwareBodies, HardwareError, HardwareReport};
pub use config::{ConfigError, HardwareConfig};
