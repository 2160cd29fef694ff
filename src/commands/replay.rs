//! `puzzle replay FILE.mcap [--until T] [--plot FILE] [--animate FILE.svg]`: the recorded scenario re-run from its
//! start and compared with the recording tick by tick; exit 0 when every message matched, 1 at
//! the first that differs (named by tick, kind and robot), 2 for a file that is not a
//! recording this build reads.

use crate::cli::ReplayArgs;
use crate::input::{Failure, io, plan_failure};
use crate::plot;
use crate::record::Recording;
use crate::record::replay::{Mismatch, Verdict, replay};
use crate::sim::Simulation;
use std::io::Write;

/// `puzzle replay`.
pub fn run(a: &ReplayArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, Failure> {
    if let Some(p) = &a.plot {
        plot::check_path(p).map_err(Failure::bad_input)?;
    }
    if let Some(p) = &a.animate {
        crate::animate::check_path(p).map_err(Failure::bad_input)?;
    }
    if let Some(t) = a.until
        && !(t >= 0.0 && t.is_finite())
    {
        return Err(Failure::bad_input(format!(
            "--until {t}: a time in seconds, 0 or more"
        )));
    }
    let rec = Recording::open(&a.file)?;
    let s = &rec.scenario;
    let label = a.file.display().to_string();
    let mut sim = Simulation::new(s).map_err(|e| plan_failure(&label, e))?;
    if rec.field("clock") != "lock-step" {
        let _ = writeln!(
            err,
            "note: {label} is of a {} run, which depends on when each message came: only a lock-step recording replays bit for bit",
            rec.field("clock")
        );
    }
    let until = a.until.map(|t| (t / s.dt() + 1e-9).floor() as u64);
    let verdict = replay(&rec, &mut sim, until);
    sim.record_final();
    if let Some(p) = &a.plot {
        plot::write(p, s, sim.trajectory(), sim.world().couplings())
            .map_err(|e| Failure::failed(format!("{}: cannot write picture: {e}", p.display())))?;
    }
    if let Some(p) = &a.animate {
        crate::animate::write(p, s, sim.trajectory()).map_err(|e| {
            Failure::failed(format!("{}: cannot write animation: {e}", p.display()))
        })?;
    }
    let dt = s.dt();
    match verdict {
        Verdict::Matched { last, compared } => {
            let upto = last.map_or("no ticks".to_string(), |l| {
                format!("ticks 0–{l} ({:.2} s)", l as f64 * dt)
            });
            writeln!(
                out,
                "{label}: MATCHES: {compared} messages of {upto} replayed bit for bit"
            )
            .map_err(io)?;
            Ok(0)
        }
        Verdict::Differs(m) => {
            writeln!(out, "{label}: DIFFERS: {}", describe(&m, dt)).map_err(io)?;
            Ok(1)
        }
    }
}

/// The first difference in words: tick, time, kind, robot, field and both values.
fn describe(m: &Mismatch, dt: f64) -> String {
    let robot = m.robot.map_or(String::new(), |r| format!(" of robot {r}"));
    let what = match &m.difference {
        Some(d) => format!(
            "`{}` recorded {}, replayed {}",
            d.path, d.recorded, d.replayed
        ),
        None => "the replay sent no such message".into(),
    };
    format!(
        "tick {} ({:.2} s): the {}{robot} differs: {what} (after {} matching messages)",
        m.tick,
        m.tick as f64 * dt,
        m.kind.name(),
        m.compared
    )
}
