//! `puzzle calibrate HW.toml --robot ID`: the motor model of one real robot (§VI-A), measured
//! through the hardware file's link and tracker. A thin loop: the grid, the fit and the
//! snippet are `puzzle_hardware::calibrate`'s pure functions, the link and the tracker its
//! [`Rig`], which brakes the robot however the loop ends.

use crate::input::{Failure, io};
use puzzle_hardware::HardwareConfig;
use puzzle_hardware::calibrate::{FitOptions, Hold, fit, grid, hold_velocity, profile_snippet};
use puzzle_hardware::rig::{Rig, RigError};
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

/// The share of each hold left out as the transient (the wheels spinning up).
pub const TRANSIENT: f64 = 0.3;

/// `puzzle calibrate`'s options.
#[derive(Debug, Clone)]
pub struct CalibrateOptions {
    pub hardware: PathBuf,
    pub robot: u32,
    /// Each PWM pair is held this long, s.
    pub hold_s: f64,
    /// Braked between holds, s.
    pub brake_s: f64,
    /// PWM levels: every pair of them is held (and its mirror).
    pub levels: Vec<i32>,
    /// How long to wait for the robot to connect and be tracked, s.
    pub patience_s: f64,
}

/// Drives the grid's holds, prints each hold's (v, ω) as it ends (on `err`) and then the fit
/// and its profile snippet (on `out`).
pub fn cmd_calibrate(
    o: &CalibrateOptions,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    let file = o.hardware.display().to_string();
    for (name, v) in [
        ("--hold", o.hold_s),
        ("--brake", o.brake_s),
        ("--patience", o.patience_s),
    ] {
        if !v.is_finite() || v <= 0.0 || v > 3600.0 {
            return Err(Failure::bad_input(format!(
                "{name} {v}: seconds above 0 and up to 3600"
            )));
        }
    }
    let pairs = grid(&o.levels).map_err(|e| Failure::bad_input(format!("--grid: {e}")))?;
    let hw =
        HardwareConfig::load_file(&o.hardware).map_err(|e| Failure::bad_input(e.to_string()))?;
    let k = hw
        .robots
        .iter()
        .position(|r| r.id.0 == o.robot)
        .ok_or_else(|| {
            let ids: Vec<String> = hw.robots.iter().map(|r| r.id.to_string()).collect();
            Failure::bad_input(format!(
                "{file}: no [[robot]] with id {} (the file has {})",
                o.robot,
                if ids.is_empty() {
                    "none".to_string()
                } else {
                    ids.join(", ")
                }
            ))
        })?;
    let robot = &hw.robots[k];
    let _ = writeln!(
        err,
        "calibrate: robot {} ({}) through the base station on {}, rigid body {} on {}: waiting up to {} s",
        robot.id, robot.address, hw.link.listen, robot.rigid_body, hw.tracker.listen, o.patience_s
    );
    let rig = Rig::start(&hw, k, Duration::from_secs_f64(o.patience_s))
        .map_err(|e| rig_failure(&file, e))?;
    let holds = drive(&rig, &pairs, o, err).map_err(|e| rig_failure(&file, e))?;
    // The robot brakes (and confirms it) before the numbers are printed.
    drop(rig);
    let c = fit(&holds, &FitOptions::default())
        .map_err(|e| Failure::bad_input(format!("robot {}: {e}", o.robot)))?;
    let still = c.still_up_to.map_or(
        "every hold moved: add lower levels to bracket it".to_string(),
        |s| format!("above {s}, which moved nothing"),
    );
    writeln!(
        out,
        "robot {}: k_v = {:.7} m/s per PWM, k_omega = {:.6} rad/s per PWM ({} holds fitted, {} on the polygon's edge left out)",
        o.robot, c.k_v, c.k_omega, c.fitted, c.on_edge
    )
    .map_err(io)?;
    writeln!(out, "M_min = {} ({still})", c.m_min).map_err(io)?;
    let corner = |p: Option<[f64; 2]>| {
        p.map_or("not measured".to_string(), |[v, w]| {
            format!("({v:.4}, {w:.4})")
        })
    };
    writeln!(
        out,
        "A = {}, B = {}\n\n{}",
        corner(c.a),
        corner(c.b_v.map(|v| [v, 0.0])),
        profile_snippet(o.robot, &c)
    )
    .map_err(io)?;
    Ok(0)
}

/// Each hold in turn: PWM, hold, brake; its mean (v, ω) after the transient.
fn drive(
    rig: &Rig,
    pairs: &[puzzle_hardware::link::WheelPwm],
    o: &CalibrateOptions,
    err: &mut dyn Write,
) -> Result<Vec<Hold>, RigError> {
    let hold = Duration::from_secs_f64(o.hold_s);
    let settle = Duration::from_secs_f64(o.hold_s * TRANSIENT);
    let brake = Duration::from_secs_f64(o.brake_s);
    let mut holds = Vec::with_capacity(pairs.len());
    for (n, &pwm) in pairs.iter().enumerate() {
        let samples = rig.hold(pwm, hold, settle, brake)?;
        let line = match hold_velocity(&samples) {
            Some((v, omega)) => {
                holds.push(Hold { pwm, v, omega });
                format!(
                    "v = {v:+.4} m/s, omega = {omega:+.3} rad/s ({} poses)",
                    samples.len()
                )
            }
            None => "too few poses after the transient: left out".to_string(),
        };
        let _ = writeln!(
            err,
            "hold {:>3}/{}: PWM {:>4},{:>4}: {line}",
            n + 1,
            pairs.len(),
            pwm.left,
            pwm.right
        );
    }
    Ok(holds)
}

/// What stopped the rig: an interrupt is 1 (not done), the rest names the file's field at
/// fault and is bad input.
fn rig_failure(file: &str, e: RigError) -> Failure {
    match e {
        RigError::Interrupted => Failure::failed(e.to_string()),
        _ => Failure::bad_input(format!("{file}: {e}")),
    }
}
