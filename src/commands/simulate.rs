//! `puzzle simulate`: the whole closed loop in one process, with progress on stderr and a
//! summary (or one JSON object) on stdout.

use super::common::{align_law, observe_options};
use crate::cli::SimulateArgs;
use crate::input::{Failure, io, load_scenario, plan_failure, scenario_label, with_random_starts};
use crate::observe::Observers;
use crate::plot;
use crate::record::RecordingInfo;
use crate::sim::{Progress, Simulation, Summary};
use puzzle_shared::{Scenario, StepKind};
use std::io::Write;

/// `puzzle simulate`.
pub fn run(a: &SimulateArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, Failure> {
    let path = a.scenario.scenario.as_deref();
    let s = scenario(a)?;
    if let Some(p) = &a.plot {
        plot::check_path(p).map_err(Failure::bad_input)?;
    }
    let observe = observe_options(&a.observe);
    observe.check()?;
    let mut sim = Simulation::new(&s).map_err(|e| plan_failure(&scenario_label(path), e))?;
    let info = RecordingInfo {
        source: "simulate",
        clock: "lock-step",
    };
    let mut observers = Observers::start(&observe, &s, info, err)?;
    if !a.json {
        let _ = writeln!(
            err,
            "simulating {} ({} robots, law {}, seed {}, limit {} s)",
            s.name,
            s.robots.len(),
            s.control.law.as_str(),
            s.world.seed,
            s.world.time_limit_s
        );
    }
    let json = a.json;
    let summary = sim.run_tapped(
        |p: &Progress| {
            if !json
                && p.tick
                    .is_multiple_of(((10.0 * s.world.control_rate_hz) as u64).max(1))
            {
                let _ = writeln!(
                    err,
                    "  t = {:>6.1} s   {:<8}  pairs formed {}/{}",
                    p.sim_time_s,
                    p.step.map_or("-", StepKind::name),
                    p.pairs_formed,
                    p.pairs_goal
                );
            }
        },
        observers.tap(),
    );
    let summary_json = serde_json::to_string(&summary).expect("summary serialises");
    observers.finish(summary_json, err, "")?;
    if let Some(path) = &a.plot {
        plot::write(path, &s, sim.trajectory(), sim.world().couplings()).map_err(|e| {
            Failure::failed(format!("{}: cannot write picture: {e}", path.display()))
        })?;
    }
    if json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(&summary).expect("summary serialises")
        )
        .map_err(io)?;
    } else {
        print_summary(out, &s, &summary)?;
        if let Some(path) = &a.plot {
            writeln!(out, "  picture          {}", path.display()).map_err(io)?;
        }
    }
    Ok(if summary.completed { 0 } else { 1 })
}

/// The scenario with the overrides of the command line: seed, random starts, law.
fn scenario(a: &SimulateArgs) -> Result<Scenario, Failure> {
    let mut s = load_scenario(a.scenario.scenario.as_deref())?;
    if let Some(seed) = a.seed {
        s.world.seed = seed;
    }
    if let Some(seed) = a.random_starts {
        s = with_random_starts(&s, seed)?;
        if let Some(noise) = a.seed {
            s.world.seed = noise;
        }
    }
    if let Some(law) = a.law {
        s.control.law = align_law(law);
    }
    Ok(s)
}

/// The summary in words: the verdict, each step, the pairs and the final poses.
fn print_summary(out: &mut dyn Write, s: &Scenario, summary: &Summary) -> Result<(), Failure> {
    let verdict = match (s.steps.is_empty(), summary.completed) {
        (true, true) => "FORMED",
        (true, false) => "NOT FORMED",
        (false, true) => "SEQUENCE DONE",
        (false, false) => "SEQUENCE NOT DONE",
    };
    writeln!(
        out,
        "{}: {verdict} in {:.1} s simulated ({} ticks)",
        s.name, summary.sim_time_s, summary.ticks
    )
    .map_err(io)?;
    if !s.steps.is_empty() {
        print_steps(out, s, summary)?;
    }
    writeln!(
        out,
        "  pairs formed     {}/{}",
        summary.pairs_formed, summary.pairs_goal
    )
    .map_err(io)?;
    writeln!(out, "  coupling breaks  {}", summary.coupling_breaks).map_err(io)?;
    writeln!(out, "  collisions       {}", summary.collisions).map_err(io)?;
    if let Some(last) = summary.stalls.last() {
        let line = crate::procs::LastStall::of(last).line(s, summary.stalls.len());
        writeln!(out, "{line}").map_err(io)?;
    }
    writeln!(out, "  final poses (x m, y m, θ rad):").map_err(io)?;
    for (r, p) in summary.final_poses.iter().enumerate() {
        writeln!(
            out,
            "    robot {:>4} ({:<9}) [{:+.4}, {:+.4}, {:+.3}]",
            s.robots[r].id,
            s.robots[r].kind.as_str(),
            p[0],
            p[1],
            p[2]
        )
        .map_err(io)?;
    }
    Ok(())
}

/// Each step's outcome and times, the steps that did not run, releases and falls.
fn print_steps(out: &mut dyn Write, s: &Scenario, summary: &Summary) -> Result<(), Failure> {
    writeln!(out, "  step       outcome     start s   took s").map_err(io)?;
    for r in &summary.steps {
        let outcome = match r.outcome {
            puzzle_shared::StepOutcome::Done => "done",
            puzzle_shared::StepOutcome::TimedOut => "timed out",
            puzzle_shared::StepOutcome::Failed => "failed",
        };
        writeln!(
            out,
            "  {:<10} {:<10} {:>8.1} {:>8.1}{}",
            r.step,
            outcome,
            r.started_s,
            r.duration_s,
            if r.note.is_empty() {
                String::new()
            } else {
                format!("   ({})", r.note)
            }
        )
        .map_err(io)?;
    }
    let ran = summary.steps.len();
    for st in s.steps.iter().skip(ran) {
        writeln!(out, "  {:<10} not run", st.action.name()).map_err(io)?;
    }
    writeln!(out, "  released pairs   {}", summary.releases).map_err(io)?;
    writeln!(out, "  robots fallen    {}", summary.falls).map_err(io)?;
    Ok(())
}
