//! `puzzle emulate`: its arguments turned into the emulators' options.

use super::common::transport_options;
use crate::cli::EmulateArgs;
use crate::hardware::{EmulateOptions, cmd_emulate};
use crate::input::Failure;
use puzzle_hardware::emulate::{EmulatorOptions, Loss};
use puzzle_shared::RobotId;

pub fn run(
    a: EmulateArgs,
    out: &mut dyn std::io::Write,
    err: &mut dyn std::io::Write,
) -> Result<i32, Failure> {
    let losses = a
        .lose
        .iter()
        .map(|l| loss(l))
        .collect::<Result<Vec<_>, _>>()?;
    let finite = [a.delay_ms, a.jitter_ms, a.noise_mm, a.noise_deg, a.dropout];
    if finite.iter().any(|v| !v.is_finite() || *v < 0.0) || a.dropout > 1.0 {
        return Err(Failure::bad_input(
            "--delay-ms, --jitter-ms, --noise-mm, --noise-deg and --dropout take numbers of 0 or more (--dropout at most 1)",
        ));
    }
    cmd_emulate(
        &EmulateOptions {
            scenario: a.scenario.scenario,
            hardware: a.hardware,
            transport: transport_options(a.transport, puzzle_transport::secure::Role::Observer),
            emulator: EmulatorOptions {
                delay_ms: a.delay_ms,
                jitter_ms: a.jitter_ms,
                noise_m: a.noise_mm / 1e3,
                noise_rad: a.noise_deg.to_radians(),
                dropout: a.dropout,
                losses,
                seed: a.seed,
                record: a.record,
            },
            seconds: a.seconds,
        },
        out,
        err,
    )
}

/// `ID@FROM` or `ID@FROM-UNTIL` (seconds of the emulator's clock).
fn loss(text: &str) -> Result<Loss, Failure> {
    let bad = || {
        Failure::bad_input(format!(
            "--lose {text:?}: expected ID@FROM or ID@FROM-UNTIL (seconds)"
        ))
    };
    let (id, when) = text.split_once('@').ok_or_else(bad)?;
    let (from, until) = match when.split_once('-') {
        Some((f, u)) => (f, Some(u)),
        None => (when, None),
    };
    let seconds = |t: &str| t.parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0);
    Ok(Loss {
        robot: RobotId(id.parse().map_err(|_| bad())?),
        from_s: seconds(from).ok_or_else(bad)?,
        until_s: match until {
            Some(u) => Some(seconds(u).ok_or_else(bad)?),
            None => None,
        },
    })
}
