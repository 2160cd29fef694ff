//! Subcommands of `puzzle`. `main` parses arguments and calls [`run_cli`]; exit codes:
//! 0 done (formed; with a behaviour sequence, every step done), 1 not done within the time
//! limit, 2 bad input.

use crate::plot;
use crate::sim::{Progress, Simulation, plan_scenario};
use clap::{Args, Parser, Subcommand};
use puzzle_coordinator::PlanError;
use puzzle_shared::{AlignLaw, Scenario, ScenarioError};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The built-in default scenario: a 2×2 mesh of three non-pilots and one pilot, unaligned.
pub const DEFAULT_SCENARIO: &str = include_str!("../scenarios/mesh4.toml");
const DEFAULT_NAME: &str = "built-in mesh4";

#[derive(Parser, Debug)]
#[command(
    name = "puzzle",
    version,
    about = "PuzzleSwarm: couple a swarm of robots into a goal configuration"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Dry-run Alg. 2: the slot assignment and the goal pairs in execution order.
    Plan(PlanArgs),
    /// Run the closed loop headless in one process until the goal forms or time runs out.
    Simulate(SimulateArgs),
    /// Start a whole local swarm: the world, the coordinator and one agent process per robot.
    Run(RunArgs),
    /// The world process: bodies, pose stream and the lock-step clock.
    World(WorldArgs),
    /// The coordinator process: assignment, pair schedule and the assembly QPs.
    Coordinator(ProcessArgs),
    /// One agent process: the control of one robot.
    Agent(AgentArgs),
    /// Ask a running swarm how it is doing (read off the bus from its coordinator).
    Status(StatusArgs),
    /// Remove what killed processes left of a swarm's iceoryx2 files on this host (never a live
    /// process's).
    Clean(CleanArgs),
    /// Print a scenario file: a line or mesh goal and seeded random starts (for scale runs).
    Generate(GenerateArgs),
    /// Measure the pose → û → u* → PWM round trip of one tick over each transport.
    Bench(BenchArgs),
    /// Run one of the paper's experiments and write its table and plots.
    #[command(subcommand)]
    Experiment(ExperimentKind),
}

#[derive(Subcommand, Debug)]
pub enum ExperimentKind {
    /// Gap crossing (§VII-C, Fig. 7): coupled line and mesh assemblies drive across gaps to a
    /// platform 6 mm higher; writes trials.csv, max_gap.csv and fig7.svg.
    Gap(GapArgs),
    /// Formation at scale: lines, meshes, rings and random polyominoes of 4–256 robots from
    /// crowded random starts, one pilot in eight at random slots; writes runs.csv, table.md and
    /// formation.svg.
    Formation(FormationArgs),
}

#[derive(Args, Debug)]
pub struct FormationArgs {
    /// Goal shapes, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "line,mesh,ring,polyomino", value_parser = ["line", "mesh", "ring", "polyomino"])]
    pub shapes: Vec<String>,
    /// Numbers of robots, comma-separated (a ring takes the perimeter nearest each).
    #[arg(long, value_delimiter = ',', default_value = "4,9,16,36,64,144,256")]
    pub sizes: Vec<usize>,
    /// Seeds per shape and size (seed, seed + 1, …).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// One pilot in this many robots, at random slots (0: no pilots).
    #[arg(long, default_value_t = 8)]
    pub pilot_every: usize,
    /// Simulated seconds allowed per run: this many per robot, at least 300.
    #[arg(long, default_value_t = 8.0)]
    pub seconds_per_robot: f64,
    /// Runs at once (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// The single-pair alignment law (staged, or the paper's eq. 2).
    #[arg(long, default_value = "staged", value_parser = ["staged", "paper"])]
    pub law: String,
    /// Directory for runs.csv, table.md and formation.svg, and every run's scenario in
    /// scenarios/ (created if missing).
    #[arg(long, default_value = "formation-experiment")]
    pub out: PathBuf,
    /// Print the per-size rows as one JSON array instead of the table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct GapArgs {
    /// Seeded trials per configuration and gap.
    #[arg(long, default_value_t = 3)]
    pub trials: u32,
    /// Seed of the sweep (every trial's noise seed derives from it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Directory for the CSV files and the figure (created if missing).
    #[arg(long, default_value = "gap-experiment")]
    pub out: PathBuf,
    /// Numbers of robots, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,6,8,9")]
    pub robots: Vec<usize>,
    /// Layouts, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "line,mesh", value_parser = ["line", "mesh"])]
    pub layouts: Vec<String>,
    /// Pilot placements, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "none,front,back,both", value_parser = ["none", "front", "back", "both"])]
    pub pilots: Vec<String>,
    /// Gap lengths, millimetres: MIN:MAX:STEP.
    #[arg(long, default_value = "10:105:5")]
    pub gaps_mm: String,
    /// Print the maximum-gap table as one JSON array instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// all, memory (two threads), iceoryx2 or zenoh (two processes on loopback).
    #[arg(long, default_value = "all", value_parser = ["all", "memory", "iceoryx2", "zenoh"])]
    pub transport: String,
    /// Robots in the pose frame (its size).
    #[arg(long, default_value_t = 4)]
    pub robots: usize,
    /// Timed round trips per transport.
    #[arg(long, default_value_t = 10_000)]
    pub round_trips: u64,
    /// Print one JSON array instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Poll for up to this many µs before each receive blocks, on both sides (0: block at once).
    /// Saves the kernel's wake-up of a blocked process at the price of a busy core.
    #[arg(long, default_value_t = 0)]
    pub spin_us: u64,
    /// Be the agent side of the benchmark (the benchmark starts it itself).
    #[arg(long, hide = true)]
    pub agent_side: bool,
    #[arg(long, hide = true, default_value = "bench")]
    pub swarm: String,
    #[arg(long, hide = true)]
    pub connect: Vec<String>,
}

#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Goal layout.
    #[arg(long, default_value = "mesh", value_parser = ["mesh", "line"])]
    pub layout: String,
    /// Mesh rows (across the heading).
    #[arg(long, default_value_t = 2)]
    pub rows: usize,
    /// Mesh columns (along the heading); for a line, its length.
    #[arg(long, default_value_t = 2)]
    pub cols: usize,
    /// How many of the robots are pilots (the first ones).
    #[arg(long, default_value_t = 1)]
    pub pilots: usize,
    /// Seed of the start poses and of the actuation noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulated seconds before the run gives up (default: 60 s per robot, at least 300 s).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Control rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
}

/// How a process reaches the others.
#[derive(Args, Debug, Clone)]
pub struct TransportArgs {
    /// iceoryx2 (shared memory, this host) or zenoh (TCP, across hosts).
    #[arg(long, default_value = "iceoryx2", value_parser = ["iceoryx2", "zenoh"])]
    pub transport: String,
    /// Name of the swarm; processes of different swarms ignore each other.
    #[arg(long, default_value = "default")]
    pub swarm: String,
    /// zenoh: endpoints to listen on, e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    pub listen: Vec<String>,
    /// zenoh: endpoints to connect to.
    #[arg(long)]
    pub connect: Vec<String>,
    /// zenoh: find peers by multicast scouting as well (off: explicit endpoints only).
    #[arg(long)]
    pub multicast: bool,
}

#[derive(Args, Debug)]
pub struct ProcessArgs {
    #[command(flatten)]
    pub scenario: ScenarioArg,
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Poll for up to this many µs before each receive blocks (0: block at once). For a process
    /// with a core of its own, such as an agent on its robot's companion computer: it saves the
    /// kernel's wake-up on every message. Not for a host that runs many agents.
    #[arg(long, default_value_t = 0, value_name = "US")]
    pub spin_us: u64,
}

#[derive(Args, Debug)]
pub struct WorldArgs {
    #[command(flatten)]
    pub process: ProcessArgs,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write a picture of the trajectories (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Step only when every live agent has answered (deterministic, faster than real time)
    /// instead of on the wall clock at the scenario's control rate.
    #[arg(long)]
    pub lockstep: bool,
}

#[derive(Args, Debug)]
pub struct StatusArgs {
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// How long to wait for the coordinator's status, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub wait: f64,
}

#[derive(Args, Debug)]
pub struct CleanArgs {
    /// The swarm to clean (default: every swarm with files on this host).
    #[arg(long)]
    pub swarm: Option<String>,
}

#[derive(Args, Debug)]
pub struct AgentArgs {
    #[command(flatten)]
    pub process: ProcessArgs,
    /// The robot this agent drives (its id in the scenario).
    #[arg(long)]
    pub id: u32,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// iceoryx2 (shared memory) or zenoh (over loopback).
    #[arg(long, default_value = "iceoryx2", value_parser = ["iceoryx2", "zenoh"])]
    pub transport: String,
    /// Print one JSON object instead of progress and a summary.
    #[arg(long)]
    pub json: bool,
    /// Write the picture of the trajectories here (.svg or .png; default puzzle-run.svg in the
    /// system's temporary directory).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Do not write a picture.
    #[arg(long, conflicts_with = "plot")]
    pub no_plot: bool,
    /// Lock-step instead of real time: deterministic (the same result as `simulate`) and
    /// faster than real time.
    #[arg(long)]
    pub lockstep: bool,
    /// Name of the swarm (default: run<pid>).
    #[arg(long)]
    pub swarm: Option<String>,
    /// Replace the start poses with seeded random ones, as `simulate --random-starts` does.
    #[arg(long, value_name = "SEED")]
    pub random_starts: Option<u64>,
}

#[derive(Args, Debug)]
pub struct ScenarioArg {
    /// Scenario file (TOML). Without one, the built-in 2×2 mesh of four robots.
    pub scenario: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// Print one JSON object instead of progress and a summary.
    #[arg(long)]
    pub json: bool,
    /// Write a picture of the trajectories (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Replace the start poses with seeded random ones (0.6 m square, 0.2 m apart, any heading).
    #[arg(long, value_name = "SEED")]
    pub random_starts: Option<u64>,
    /// Override the scenario's alignment law.
    #[arg(long, value_parser = ["staged", "paper"])]
    pub law: Option<String>,
}

/// A failure that ends the command, with its exit code.
#[derive(Debug)]
pub struct Failure {
    pub code: i32,
    pub message: String,
}

impl Failure {
    pub fn bad_input(message: impl Into<String>) -> Self {
        Self {
            code: 2,
            message: message.into(),
        }
    }
}

impl From<ScenarioError> for Failure {
    fn from(e: ScenarioError) -> Self {
        Failure::bad_input(e.to_string())
    }
}

/// Loads the scenario named on the command line, or the built-in one.
pub fn load_scenario(arg: &ScenarioArg) -> Result<Scenario, Failure> {
    match &arg.scenario {
        Some(path) => Ok(Scenario::load(path)?),
        None => Ok(Scenario::from_toml(DEFAULT_SCENARIO, DEFAULT_NAME)?),
    }
}

pub fn plan_failure(file: &str, e: PlanError) -> Failure {
    Failure::bad_input(format!("{file}: goal: cannot plan: {e}"))
}

pub fn scenario_label(arg: &ScenarioArg) -> String {
    arg.scenario
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| DEFAULT_NAME.to_string())
}

/// Runs one parsed command; returns the exit code, having printed its output.
pub fn run_cli(cli: Cli, out: &mut dyn Write, err: &mut dyn Write) -> i32 {
    let result = match cli.command {
        Command::Plan(a) => cmd_plan(&a, out),
        Command::Simulate(a) => cmd_simulate(&a, out, err),
        Command::Run(a) => crate::procs::cmd_run(&a, out, err),
        Command::World(a) => crate::procs::cmd_world(&a, out, err),
        Command::Coordinator(a) => crate::procs::cmd_coordinator(&a, err),
        Command::Agent(a) => crate::procs::cmd_agent(&a, err),
        Command::Status(a) => crate::procs::cmd_status(&a, out),
        Command::Clean(a) => crate::procs::cmd_clean(&a, out),
        Command::Generate(a) => cmd_generate(&a, out),
        Command::Bench(a) => crate::bench::cmd_bench(&a, out, err),
        Command::Experiment(ExperimentKind::Gap(a)) => cmd_gap(&a, out, err),
        Command::Experiment(ExperimentKind::Formation(a)) => cmd_formation(&a, out, err),
    };
    match result {
        Ok(code) => code,
        Err(f) => {
            let _ = writeln!(err, "error: {}", f.message);
            f.code
        }
    }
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

fn cmd_formation(
    a: &FormationArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    use crate::formation::{self, Case, Shape};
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
    for shape in &a.shapes {
        let shape = Shape::parse(shape).expect("clap checked the shape");
        for &size in &a.sizes {
            for seed in a.seed..a.seed + a.seeds {
                cases.push(Case {
                    shape,
                    size,
                    seed,
                    pilot_every: a.pilot_every,
                    time_limit_s: (a.seconds_per_robot * size as f64).max(300.0),
                    law: if a.law == "paper" {
                        puzzle_shared::AlignLaw::Paper
                    } else {
                        puzzle_shared::AlignLaw::Staged
                    },
                });
            }
        }
    }
    let scenarios = a.out.join("scenarios");
    create_out_dir(&scenarios)?;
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
        writeln!(
            out,
            "{}",
            serde_json::to_string(&rows).expect("rows serialise")
        )
        .map_err(io)?;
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

/// Runs the formation cases on `jobs` threads, larger ones first, writing each case's scenario
/// into `scenarios` (so any run can be repeated with `puzzle simulate`) and a line per finished
/// run to `err`. Returns the runs in case order.
fn run_formation_cases(
    cases: &[crate::formation::Case],
    jobs: usize,
    scenarios: &std::path::Path,
    err: &mut dyn Write,
) -> Vec<crate::formation::Run> {
    use crate::formation;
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
                    let scenario = formation::scenario(&cases[k]);
                    let path = scenarios.join(format!("{}.toml", scenario.name));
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

/// Creates an experiment's output directory (and its parents).
fn create_out_dir(dir: &std::path::Path) -> Result<(), Failure> {
    std::fs::create_dir_all(dir).map_err(|e| Failure {
        code: 1,
        message: format!("{}: cannot create the output directory: {e}", dir.display()),
    })
}

/// Writes one output file of an experiment.
fn write_out(path: &std::path::Path, text: String) -> Result<(), Failure> {
    std::fs::write(path, text).map_err(|e| Failure {
        code: 1,
        message: format!("{}: cannot write: {e}", path.display()),
    })
}

fn cmd_gap(a: &GapArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, Failure> {
    use crate::experiment::{self, Layout, Pilots, Sweep};
    if a.trials == 0 {
        return Err(Failure::bad_input("--trials: must be at least 1"));
    }
    if let Some(n) = a.robots.iter().find(|&&n| n == 0 || n > 64) {
        return Err(Failure::bad_input(format!(
            "--robots: {n} is not between 1 and 64"
        )));
    }
    let sweep = Sweep {
        layouts: a
            .layouts
            .iter()
            .map(|l| {
                if l == "line" {
                    Layout::Line
                } else {
                    Layout::Mesh
                }
            })
            .collect(),
        robots: a.robots.clone(),
        pilots: a
            .pilots
            .iter()
            .map(|p| match p.as_str() {
                "front" => Pilots::Front,
                "back" => Pilots::Back,
                "both" => Pilots::Both,
                _ => Pilots::None,
            })
            .collect(),
        gaps: gap_range(&a.gaps_mm)?,
        trials: a.trials,
        seed: a.seed,
        ..Sweep::default()
    };
    create_out_dir(&a.out)?;
    let total = experiment::configs(&sweep).len() * sweep.gaps.len() * sweep.trials as usize;
    let _ = writeln!(
        err,
        "gap experiment: {} configurations × {} gaps × {} trials = {total} trials",
        experiment::configs(&sweep).len(),
        sweep.gaps.len(),
        sweep.trials
    );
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
        writeln!(
            out,
            "{}",
            serde_json::to_string(&rows).expect("rows serialise")
        )
        .map_err(io)?;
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

/// An output that could not be written ends the command with 1.
pub fn io(e: std::io::Error) -> Failure {
    Failure {
        code: 1,
        message: format!("cannot write output: {e}"),
    }
}

fn cmd_plan(a: &PlanArgs, out: &mut dyn Write) -> Result<i32, Failure> {
    let s = load_scenario(&a.scenario)?;
    let p = plan_scenario(&s).map_err(|e| plan_failure(&scenario_label(&a.scenario), e))?;
    let id = |r: usize| s.robots[r].id.0;
    if a.json {
        let v = json!({
            "assignment": (0..s.robots.len()).map(|r| json!({"robot": id(r), "slot": p.slot_of[r]})).collect::<Vec<_>>(),
            "assignment_cost": p.assignment_cost,
            "pairs": p.pairs.iter().map(|g| json!({
                "a": {"robot": id(p.robot_of[g.slot_a]), "point": g.point_a},
                "b": {"robot": id(p.robot_of[g.slot_b]), "point": g.point_b},
                "slot_distance": g.slot_distance,
            })).collect::<Vec<_>>(),
            "mst_weight": p.mst_weight,
        });
        writeln!(out, "{v}").map_err(io)?;
    } else {
        writeln!(
            out,
            "scenario {} — {} robots, goal {:?}",
            s.name,
            s.robots.len(),
            s.layout
        )
        .map_err(io)?;
        writeln!(
            out,
            "assignment (cost Σ‖p′_g − p‖² = {:.6} m²):",
            p.assignment_cost
        )
        .map_err(io)?;
        for r in 0..s.robots.len() {
            writeln!(
                out,
                "  robot {:>4} ({:<9}) → slot {}",
                id(r),
                s.robots[r].kind.as_str(),
                p.slot_of[r]
            )
            .map_err(io)?;
        }
        writeln!(
            out,
            "goal pairs in execution order (MST weight {:.3} m):",
            p.mst_weight
        )
        .map_err(io)?;
        for (k, g) in p.pairs.iter().enumerate() {
            writeln!(
                out,
                "  {k:>3}: robot {} point {} ↔ robot {} point {}  ({:.3} m)",
                id(p.robot_of[g.slot_a]),
                g.point_a,
                id(p.robot_of[g.slot_b]),
                g.point_b,
                g.slot_distance
            )
            .map_err(io)?;
        }
    }
    Ok(0)
}

fn cmd_simulate(
    a: &SimulateArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    let mut s = load_scenario(&a.scenario)?;
    if let Some(seed) = a.seed {
        s.world.seed = seed;
    }
    if let Some(seed) = a.random_starts {
        s = with_random_starts(&s, seed)?;
        if let Some(noise) = a.seed {
            s.world.seed = noise;
        }
    }
    if let Some(law) = &a.law {
        s.control.law = if law == "paper" {
            AlignLaw::Paper
        } else {
            AlignLaw::Staged
        };
    }
    if let Some(p) = &a.plot {
        plot::check_path(p).map_err(Failure::bad_input)?;
    }
    let mut sim = Simulation::new(&s).map_err(|e| plan_failure(&scenario_label(&a.scenario), e))?;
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
    let summary = sim.run(|p: &Progress| {
        if !json
            && p.tick
                .is_multiple_of(((10.0 * s.world.control_rate_hz) as u64).max(1))
        {
            let _ = writeln!(
                err,
                "  t = {:>6.1} s   {:<8}  pairs formed {}/{}",
                p.sim_time_s,
                p.step.unwrap_or("-"),
                p.pairs_formed,
                p.pairs_goal
            );
        }
    });
    if let Some(path) = &a.plot {
        plot::write(path, &s, sim.trajectory(), sim.world().couplings()).map_err(|e| Failure {
            code: 1,
            message: format!("{}: cannot write picture: {e}", path.display()),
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
            writeln!(out, "  step       outcome     start s   took s").map_err(io)?;
            for r in &summary.steps {
                let outcome = match r.outcome {
                    puzzle_coordinator::Outcome::Done => "done",
                    puzzle_coordinator::Outcome::TimedOut => "timed out",
                    puzzle_coordinator::Outcome::Failed => "failed",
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
        }
        writeln!(
            out,
            "  pairs formed     {}/{}",
            summary.pairs_formed, summary.pairs_goal
        )
        .map_err(io)?;
        writeln!(out, "  coupling breaks  {}", summary.coupling_breaks).map_err(io)?;
        writeln!(out, "  collisions       {}", summary.collisions).map_err(io)?;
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
        if let Some(path) = &a.plot {
            writeln!(out, "  picture          {}", path.display()).map_err(io)?;
        }
    }
    Ok(if summary.completed { 0 } else { 1 })
}

/// `s` with seeded random starts in the 0.6 m square (at least 0.2 m apart, any heading); the
/// seed also becomes the noise seed.
pub fn with_random_starts(s: &Scenario, seed: u64) -> Result<Scenario, Failure> {
    let starts = puzzle_shared::scenario::random_starts(s.robots.len(), seed, 0.3, 0.2)
        .ok_or_else(|| {
            Failure::bad_input(format!(
                "--random-starts: {} robots do not fit the 0.6 m start square",
                s.robots.len()
            ))
        })?;
    Ok(s.with_starts(&starts, seed))
}

fn cmd_generate(a: &GenerateArgs, out: &mut dyn Write) -> Result<i32, Failure> {
    let n = if a.layout == "line" {
        a.cols
    } else {
        a.rows * a.cols
    };
    if n == 0 || n > 4096 {
        return Err(Failure::bad_input(format!(
            "--rows/--cols: {n} robots; between 1 and 4096, please"
        )));
    }
    if a.pilots > n {
        return Err(Failure::bad_input(format!(
            "--pilots: {} pilots for {n} robots",
            a.pilots
        )));
    }
    if !(a.rate.is_finite() && a.rate > 0.0) {
        return Err(Failure::bad_input(format!(
            "--rate: {} Hz is not a control rate",
            a.rate
        )));
    }
    let (goal, rows_cols) = if a.layout == "line" {
        (format!("layout = \"line\"\nn = {n}"), format!("line{n}"))
    } else {
        (
            format!("layout = \"mesh\"\nrows = {}\ncols = {}", a.rows, a.cols),
            format!("mesh{}x{}", a.rows, a.cols),
        )
    };
    // The start square grows with √N so the robots are as crowded as in the 2×2 default.
    let half = 0.3 * (n as f64 / 4.0).sqrt().max(1.0);
    let starts = puzzle_shared::scenario::random_starts(n, a.seed, half, 0.2)
        .ok_or_else(|| Failure::bad_input(format!("{n} robots do not fit the start square")))?;
    let limit = a.time_limit.unwrap_or((60.0 * n as f64).max(300.0));
    let mut text = format!(
        "name = \"{rows_cols}-seed{}\"\n\n[goal]\n{goal}\n\n[world]\nseed = {}\ntime_limit_s = {limit:?}\ncontrol_rate_hz = {:?}\n",
        a.seed, a.seed, a.rate
    );
    for (k, p) in starts.iter().enumerate() {
        let kind = if k < a.pilots { "pilot" } else { "non-pilot" };
        text.push_str(&format!(
            "\n[[robot]]\nid = {}\nkind = \"{kind}\"\nstart = [{:?}, {:?}, {:?}]\n",
            k + 1,
            p.x,
            p.y,
            p.theta
        ));
    }
    // What is printed must load: the same validation as any scenario file.
    Scenario::from_toml(&text, "generated")?;
    write!(out, "{text}").map_err(io)?;
    Ok(0)
}

/// Whether `path` names a picture format this build can write.
pub fn picture_kind(path: &Path) -> Option<&'static str> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("svg") => Some("svg"),
        Some("png") => Some("png"),
        _ => None,
    }
}
