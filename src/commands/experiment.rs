//! `puzzle experiment gap` and `puzzle experiment formation`: the sweeps, their progress on
//! stderr and their output files.

use super::common::{align_law, create_out_dir, print_json, write_out};
use crate::cli::{FormationArgs, GapArgs, LayoutArg, PilotsArg, ShapeArg};
use crate::experiment::{self, Layout, Pilots, Sweep};
use crate::formation::{self, Case, Shape};
use crate::input::{Failure, io};
use puzzle_physics::PhysicsConfig;
use std::io::Write;

/// `puzzle experiment gap`.
pub fn gap(a: &GapArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, Failure> {
    let trials = a.trials.unwrap_or(if a.physics { 5 } else { 3 });
    if trials == 0 {
        return Err(Failure::bad_input("--trials: must be at least 1"));
    }
    if a.hold_moment.is_some() && !a.physics {
        return Err(Failure::bad_input("--hold-moment: only with --physics"));
    }
    if (a.play_deg.is_some() || a.solver_iterations.is_some()) && !a.physics {
        return Err(Failure::bad_input(
            "--play-deg, --solver-iterations: only with --physics",
        ));
    }
    if a.solver_iterations == Some(0) {
        return Err(Failure::bad_input(
            "--solver-iterations: must be at least 1",
        ));
    }
    if let Some(m) = a.hold_moment.filter(|m| !(m.is_finite() && *m > 0.0)) {
        return Err(Failure::bad_input(format!(
            "--hold-moment: {m} is not a positive number of N·m"
        )));
    }
    if let Some(p) = a
        .play_deg
        .filter(|p| !(p.is_finite() && (0.0..90.0).contains(p)))
    {
        return Err(Failure::bad_input(format!(
            "--play-deg: {p} is not an angle from 0 to 90°"
        )));
    }
    let physics = a.physics.then(|| {
        let fitted = PhysicsConfig::default();
        PhysicsConfig {
            hold_moment_nm: a.hold_moment.unwrap_or(fitted.hold_moment_nm),
            play_rad: a.play_deg.map_or(fitted.play_rad, f64::to_radians),
            solver_iterations: a.solver_iterations.unwrap_or(fitted.solver_iterations),
            ..fitted
        }
    });
    if let Some(n) = a.robots.iter().find(|&&n| n == 0 || n > 64) {
        return Err(Failure::bad_input(format!(
            "--robots: {n} is not between 1 and 64"
        )));
    }
    let sweep = Sweep {
        layouts: a
            .layouts
            .iter()
            .map(|l| match l {
                LayoutArg::Line => Layout::Line,
                LayoutArg::Mesh => Layout::Mesh,
            })
            .collect(),
        robots: a.robots.clone(),
        pilots: a
            .pilots
            .iter()
            .map(|p| match p {
                PilotsArg::None => Pilots::None,
                PilotsArg::Front => Pilots::Front,
                PilotsArg::Back => Pilots::Back,
                PilotsArg::Both => Pilots::Both,
            })
            .collect(),
        gaps: gap_range(&a.gaps_mm)?,
        trials,
        seed: a.seed,
        bisect: physics.is_some(),
        physics,
        ..Sweep::default()
    };
    create_out_dir(&a.out)?;
    let configs = experiment::configs(&sweep).len();
    let _ = if sweep.bisect {
        writeln!(
            err,
            "gap experiment (physical world): {configs} configurations × {} trials, each a \
             bisection over {} gaps",
            sweep.trials,
            sweep.gaps.len()
        )
    } else {
        let total = configs * sweep.gaps.len() * sweep.trials as usize;
        writeln!(
            err,
            "gap experiment: {configs} configurations × {} gaps × {} trials = {total} trials",
            sweep.gaps.len(),
            sweep.trials
        )
    };
    let mut last = 0;
    let trials = experiment::run(&sweep, |done, total| {
        let tenth = done * 10 / total.max(1);
        if tenth > last {
            last = tenth;
            let _ = writeln!(err, "  {done}/{total} trials");
        }
    });
    let rows = experiment::max_gaps(&trials, &sweep);
    write_out(&a.out.join("trials.csv"), experiment::trials_csv(&trials))?;
    write_out(&a.out.join("max_gap.csv"), experiment::max_gaps_csv(&rows))?;
    write_out(&a.out.join("fig7.svg"), experiment::figure_svg(&rows))?;
    if a.json {
        print_json(out, &rows)?;
    } else {
        write!(out, "{}", experiment::max_gaps_table(&rows)).map_err(io)?;
        writeln!(
            out,
            "wrote {}, {} and {}",
            a.out.join("trials.csv").display(),
            a.out.join("max_gap.csv").display(),
            a.out.join("fig7.svg").display()
        )
        .map_err(io)?;
    }
    Ok(0)
}

/// `MIN:MAX:STEP` millimetres as gap lengths in metres.
fn gap_range(text: &str) -> Result<Vec<f64>, Failure> {
    let bad = |why: &str| {
        Failure::bad_input(format!(
            "--gaps-mm {text:?}: {why}; expected MIN:MAX:STEP in millimetres, e.g. 10:105:5"
        ))
    };
    let parts: Vec<f64> = text
        .split(':')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad("not three numbers"))?;
    let [lo, hi, step] = parts[..] else {
        return Err(bad("not three numbers"));
    };
    if !(lo.is_finite() && hi.is_finite() && step.is_finite())
        || lo <= 0.0
        || hi < lo
        || step <= 0.0
    {
        return Err(bad("need 0 < MIN ≤ MAX and STEP > 0"));
    }
    let n = ((hi - lo) / step + 1e-9).floor() as usize + 1;
    if n > 1000 {
        return Err(bad("more than 1000 gaps"));
    }
    Ok((0..n).map(|k| (lo + step * k as f64) / 1000.0).collect())
}

/// `puzzle experiment formation`.
pub fn formation(
    a: &FormationArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    if a.seeds == 0 {
        return Err(Failure::bad_input("--seeds: must be at least 1"));
    }
    if let Some(n) = a.sizes.iter().find(|&&n| !(2..=1024).contains(&n)) {
        return Err(Failure::bad_input(format!(
            "--sizes: {n} is not between 2 and 1024"
        )));
    }
    if !(a.seconds_per_robot.is_finite() && a.seconds_per_robot > 0.0) {
        return Err(Failure::bad_input(
            "--seconds-per-robot: must be a positive number",
        ));
    }
    let mut cases = Vec::new();
    for &shape in &a.shapes {
        let shape = match shape {
            ShapeArg::Line => Shape::Line,
            ShapeArg::Mesh => Shape::Mesh,
            ShapeArg::Ring => Shape::Ring,
            ShapeArg::Polyomino => Shape::Polyomino,
        };
        for &size in &a.sizes {
            for seed in a.seed..a.seed + a.seeds {
                cases.push(Case {
                    shape,
                    size,
                    seed,
                    pilot_every: a.pilot_every,
                    time_limit_s: (a.seconds_per_robot * size as f64).max(300.0),
                    law: align_law(a.law),
                });
            }
        }
    }
    let scenarios = a.out.join("scenarios");
    create_out_dir(&scenarios)?;
    if a.scenarios_only {
        return write_formation_scenarios(&cases, &scenarios, out);
    }
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let _ = writeln!(
        err,
        "formation experiment: {} runs, {jobs} at a time",
        cases.len()
    );
    let runs = run_formation_cases(&cases, jobs, &scenarios, err);
    let rows = formation::rows(&runs);
    let mut table = formation::table(&rows);
    for shape in [Shape::Line, Shape::Mesh, Shape::Ring, Shape::Polyomino] {
        if let Some(e) = formation::growth_exponent(&rows, shape, 16) {
            table.push_str(&format!(
                "\n{}: time to form grows as N^{e:.2} (least squares over N ≥ 16 that formed)\n",
                shape.name()
            ));
        }
    }
    write_out(&a.out.join("runs.csv"), formation::runs_csv(&runs))?;
    write_out(&a.out.join("table.md"), table.clone())?;
    write_out(&a.out.join("formation.svg"), formation::figure_svg(&rows))?;
    if a.json {
        print_json(out, &rows)?;
    } else {
        write!(out, "{table}").map_err(io)?;
        writeln!(
            out,
            "wrote runs.csv, table.md and formation.svg in {}",
            a.out.display()
        )
        .map_err(io)?;
    }
    Ok(0)
}

/// `--scenarios-only`: every case's scenario file, one path printed per line.
fn write_formation_scenarios(
    cases: &[Case],
    scenarios: &std::path::Path,
    out: &mut dyn Write,
) -> Result<i32, Failure> {
    for case in cases {
        let (scenario, path) = scenario_file(case, scenarios);
        write_out(&path, scenario.to_toml())?;
        writeln!(out, "{}", path.display()).map_err(io)?;
    }
    Ok(0)
}

/// Case `case`'s scenario and the file it is kept in: `NAME.toml` in `scenarios`.
fn scenario_file(
    case: &Case,
    scenarios: &std::path::Path,
) -> (puzzle_shared::Scenario, std::path::PathBuf) {
    let scenario = formation::scenario(case);
    let path = scenarios.join(format!("{}.toml", scenario.name));
    (scenario, path)
}

/// Runs the formation cases on `jobs` threads, larger ones first, writing each case's scenario
/// into `scenarios` (so any run can be repeated with `puzzle simulate`) and a line per finished
/// run to `err`. Returns the runs in case order.
fn run_formation_cases(
    cases: &[Case],
    jobs: usize,
    scenarios: &std::path::Path,
    err: &mut dyn Write,
) -> Vec<formation::Run> {
    // Larger runs first (the queue is popped from its end), so the last ones to finish are short.
    let mut queue: Vec<usize> = (0..cases.len()).collect();
    queue.sort_by_key(|&k| (cases[k].size, std::cmp::Reverse(k)));
    let queue = std::sync::Mutex::new(queue);
    let mut runs = vec![None; cases.len()];
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            let (tx, queue) = (tx.clone(), &queue);
            scope.spawn(move || {
                loop {
                    let next = queue.lock().expect("queue").pop();
                    let Some(k) = next else { break };
                    let (scenario, path) = scenario_file(&cases[k], scenarios);
                    let saved = write_out(&path, scenario.to_toml()).err();
                    let run = formation::run_scenario(&cases[k], &scenario);
                    let _ = tx.send((k, run, saved));
                }
            });
        }
        drop(tx);
        for (done, (k, r, saved)) in rx.iter().enumerate() {
            if let Some(f) = saved {
                let _ = writeln!(err, "warning: {}", f.message);
            }
            let _ = writeln!(
                err,
                "  [{}/{}] {} {:>3} robots seed {}: {} in {:.0} s, {}/{} pairs, {} collisions, shape error {:.1} mm{}",
                done + 1,
                cases.len(),
                r.shape.name(),
                r.robots,
                r.seed,
                if r.success { "formed" } else { "NOT formed" },
                r.time_s,
                r.pairs_formed,
                r.pairs_goal,
                r.collisions,
                r.shape_error_mm,
                r.refused
                    .as_deref()
                    .map(|m| format!(" (refused: {m})"))
                    .unwrap_or_default()
            );
            runs[k] = Some(r);
        }
    });
    runs.into_iter().flatten().collect()
}
