//! `puzzle run`, the local swarm launcher: it starts the world, the coordinator and one agent
//! process per robot on this host (the same `puzzle` binary, one subcommand each), waits for
//! the world's report, stops every process it started, removes the swarm's files and prints the
//! summary. It takes plain options ([`RunOptions`]).

use crate::input::{Failure, io, load_scenario, plan_failure, scenario_label, with_random_starts};
use crate::observe::ObserveOptions;
use crate::plot;
use crate::procs::{LastStall, TransportKind, formed_word, free_loopback_port, left_out_note};
use crate::runtime::Latency;
use puzzle_transport::ice::IceConfig;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The picture `run` draws unless told otherwise, in the system's temporary directory (not
/// the working directory: a run from a checkout would leave it there).
pub const DEFAULT_PICTURE: &str = "puzzle-run.svg";

/// What `run` is asked.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The scenario file (None: the built-in one).
    pub scenario: Option<PathBuf>,
    pub transport: TransportKind,
    /// One JSON object instead of progress and a summary.
    pub json: bool,
    /// Where to draw the trajectories (None: [`DEFAULT_PICTURE`] in the temporary directory).
    pub plot: Option<PathBuf>,
    /// Draw nothing.
    pub no_plot: bool,
    pub lockstep: bool,
    /// The swarm's name (None: run<pid>).
    pub swarm: Option<String>,
    /// Seeded random starts instead of the scenario's.
    pub random_starts: Option<u64>,
    /// The world records the swarm's messages and serves them live.
    pub observe: ObserveOptions,
    /// The world drives the robots of this hardware file (real or emulated).
    pub hardware: Option<PathBuf>,
}

/// Children that are killed and reaped however the run ends.
struct Children(Vec<(String, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The world's report as `run` reads it back from the world process's JSON.
#[derive(Debug, serde::Deserialize)]
struct ReportBack {
    summary: SummaryBack,
    missed_commands: u64,
    latency_us: Latency,
    left_out: Vec<puzzle_shared::RobotId>,
    formed_without_left_out: bool,
}

/// The part of the world's summary that `run` prints.
#[derive(Debug, serde::Deserialize)]
struct SummaryBack {
    formed: bool,
    completed: bool,
    sim_time_s: f64,
    ticks: u64,
    pairs_formed: usize,
    pairs_goal: usize,
    coupling_breaks: u64,
    collisions: u64,
    steps: Vec<StepBack>,
}

#[derive(Debug, serde::Deserialize)]
struct StepBack {
    step: String,
    outcome: String,
    started_s: f64,
    duration_s: f64,
}

/// How `run` starts the processes of its swarm.
struct Launch {
    exe: PathBuf,
    scenario_file: PathBuf,
    transport: TransportKind,
    swarm: String,
    /// zenoh: the world's endpoints, and every other process's.
    world_endpoints: Vec<String>,
    peer_endpoints: Vec<String>,
    hardware: Option<PathBuf>,
    /// Where the coordinator keeps the pairs that stalled (`coordinator --stalls`).
    stalls_file: PathBuf,
}

impl Launch {
    /// Every child: its role, the scenario, the transport and the swarm; zenoh endpoints after.
    fn args_for(&self, role: &str) -> Vec<String> {
        vec![
            role.to_string(),
            self.scenario_file.display().to_string(),
            "--transport".into(),
            self.transport.name().into(),
            "--swarm".into(),
            self.swarm.clone(),
        ]
    }

    fn spawn(&self, args: Vec<String>, stdout: Stdio, stderr: Stdio) -> Result<Child, Failure> {
        Command::new(&self.exe)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr)
            .spawn()
            .map_err(|e| Failure {
                code: 1,
                message: format!("cannot start {}: {e}", args.join(" ")),
            })
    }

    /// Starts the world (its report on a pipe, its progress on this stderr unless `--json`), the
    /// coordinator and one agent per robot.
    fn start(
        &self,
        s: &puzzle_shared::Scenario,
        a: &RunOptions,
        picture: Option<&PathBuf>,
    ) -> Result<Children, Failure> {
        let mut children = Children(Vec::new());
        let mut world = self.args_for("world");
        world.extend(self.world_endpoints.iter().cloned());
        world.push("--json".into());
        if a.lockstep {
            world.push("--lockstep".into());
        }
        if let Some(h) = &self.hardware {
            world.extend(["--hardware".to_string(), h.display().to_string()]);
        }
        if let Some(p) = picture {
            world.extend(["--plot".to_string(), p.display().to_string()]);
        }
        if let Some(p) = &a.observe.record {
            world.extend(["--record".to_string(), p.display().to_string()]);
        }
        if let Some(addr) = a.observe.view {
            world.push(format!("--view={}", addr.port()));
            world.extend(["--view-address".to_string(), addr.ip().to_string()]);
        }
        let quiet = a.json;
        // The world's progress lines are the run's progress.
        let world_err = if quiet {
            Stdio::null()
        } else {
            Stdio::inherit()
        };
        children.0.push((
            "world".into(),
            self.spawn(world, Stdio::piped(), world_err)?,
        ));
        let mut coordinator = self.args_for("coordinator");
        coordinator.extend(self.peer_endpoints.iter().cloned());
        coordinator.extend([
            "--stalls".to_string(),
            self.stalls_file.display().to_string(),
        ]);
        children.0.push((
            "coordinator".into(),
            self.spawn(coordinator, Stdio::null(), Stdio::null())?,
        ));
        for r in &s.robots {
            let mut agent = self.args_for("agent");
            agent.extend(self.peer_endpoints.iter().cloned());
            agent.extend(["--id".to_string(), r.id.to_string()]);
            children.0.push((
                format!("agent {}", r.id),
                self.spawn(agent, Stdio::null(), Stdio::null())?,
            ));
        }
        Ok(children)
    }
}

/// zenoh endpoints of a local swarm: the world's, and every other process's.
fn loopback_endpoints() -> Result<(Vec<String>, Vec<String>), Failure> {
    let port = free_loopback_port()?;
    let world = vec!["--listen".to_string(), format!("tcp/127.0.0.1:{port}")];
    // Every process also listens on a port of its own: zenoh peers that only connect to a hub
    // do not route to each other, peers that listen form a full mesh through it.
    let peers = vec![
        "--connect".to_string(),
        format!("tcp/127.0.0.1:{port}"),
        "--listen".to_string(),
        "tcp/127.0.0.1:0".to_string(),
    ];
    Ok((world, peers))
}

/// The scenario file the children read: the one given, unless the starts were changed (then
/// written into `dir`).
fn child_scenario(
    a: &RunOptions,
    s: &puzzle_shared::Scenario,
    dir: &std::path::Path,
) -> Result<PathBuf, Failure> {
    let io_failure =
        |p: &std::path::Path, e: std::io::Error| Failure::failed(format!("{}: {e}", p.display()));
    std::fs::create_dir_all(dir).map_err(|e| io_failure(dir, e))?;
    match &a.scenario {
        Some(p) if a.random_starts.is_none() => Ok(p.clone()),
        _ => {
            let p = dir.join("scenario.toml");
            std::fs::write(&p, s.to_toml()).map_err(|e| io_failure(&p, e))?;
            Ok(p)
        }
    }
}

/// Where `run` draws the trajectories (None: `--no-plot`), checked before anything starts.
fn run_picture(a: &RunOptions) -> Result<Option<PathBuf>, Failure> {
    if a.no_plot {
        return Ok(None);
    }
    let p = a
        .plot
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(DEFAULT_PICTURE));
    plot::check_path(&p).map_err(Failure::bad_input)?;
    Ok(Some(p))
}

/// `puzzle run`: the whole swarm as processes on this host.
pub fn cmd_run(a: &RunOptions, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, Failure> {
    let mut s = load_scenario(a.scenario.as_deref())?;
    if let Some(seed) = a.random_starts {
        s = with_random_starts(&s, seed)?;
    }
    crate::roles::plan_scenario(&s)
        .map_err(|e| plan_failure(&scenario_label(a.scenario.as_deref()), e))?;
    let picture = run_picture(a)?;
    a.observe.check()?;
    let swarm = a
        .swarm
        .clone()
        .unwrap_or_else(|| format!("run{}", std::process::id()));
    puzzle_process::check_swarm(&swarm)?;
    let exe = std::env::current_exe().map_err(|e| Failure {
        code: 1,
        message: format!("cannot find the puzzle binary: {e}"),
    })?;
    let dir = std::env::temp_dir().join(format!("puzzleswarm-{swarm}"));
    let (world_endpoints, peer_endpoints) = if a.transport == TransportKind::Zenoh {
        loopback_endpoints()?
    } else {
        (Vec::new(), Vec::new())
    };
    let launch = Launch {
        exe,
        scenario_file: child_scenario(a, &s, &dir)?,
        transport: a.transport,
        swarm: swarm.clone(),
        world_endpoints,
        peer_endpoints,
        hardware: a.hardware.clone(),
        stalls_file: dir.join("stalls.json"),
    };
    let clock = if a.lockstep { "lock-step" } else { "real time" };
    if !a.json {
        let _ = writeln!(
            err,
            "running {} with {} processes over {} ({clock}; swarm {swarm}: `puzzle status --swarm {swarm}` shows it)",
            s.name,
            s.robots.len() + 2,
            a.transport.name()
        );
    }
    // Told to stop (Ctrl-C reaches the whole process group, a `kill` only this process), `run`
    // stops its children and cleans up as when the world ends by itself: ended by the signal
    // instead, it left about a hundred of the swarm's shared-memory segments behind.
    let stop = Arc::new(AtomicBool::new(false));
    puzzle_bridge::stop_on_signal(Arc::clone(&stop)).map_err(Failure::from)?;
    let mut children = launch.start(&s, a, picture.as_ref())?;
    let processes = children.0.len();
    let (report_text, world_status) = await_world(&mut children, &stop)?;
    drop(children);
    // The world's summary has no stalls (the coordinator re-plans them): the coordinator's file.
    let stalls = std::fs::read_to_string(&launch.stalls_file)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .filter(serde_json::Value::is_array)
        .unwrap_or_else(|| serde_json::json!([]));
    clean_up(a.transport, &swarm, &dir);
    if stop.load(Ordering::SeqCst) {
        return Err(Failure {
            code: 130,
            message: format!("interrupted: every process of swarm {swarm} was stopped"),
        });
    }
    let no_report = || Failure {
        code: 1,
        message: format!("the world process ended ({world_status}) without a report"),
    };
    let raw: serde_json::Value =
        serde_json::from_str(report_text.trim()).map_err(|_| no_report())?;
    let report: ReportBack = serde_json::from_value(raw.clone()).map_err(|_| no_report())?;
    if a.json {
        let mut v = raw["summary"].clone();
        v["stalls"] = stalls;
        v["processes"] = serde_json::json!(processes);
        v["picture"] = serde_json::json!(picture.as_ref().map(|p| p.display().to_string()));
        for key in [
            "clock",
            "missed_commands",
            "overruns",
            "startup_s",
            "latency_us",
            "left_out",
            "formed_without_left_out",
            "dropped",
        ] {
            v[key] = raw[key].clone();
        }
        if !raw["hardware"].is_null() {
            v["hardware"] = raw["hardware"].clone();
        }
        writeln!(out, "{v}").map_err(io)?;
    } else {
        let header = format!(
            "{}: {} with {processes} processes over {} ({clock})",
            s.name,
            formed_word(
                report.summary.formed,
                report.formed_without_left_out,
                &report.left_out
            ),
            a.transport.name(),
        );
        print_run_summary(out, &header, &report, !s.steps.is_empty(), picture.as_ref())?;
        let all: Vec<LastStall> = serde_json::from_value(stalls).unwrap_or_default();
        if let Some(last) = all.last() {
            writeln!(out, "{}", last.line(&s, all.len())).map_err(io)?;
        }
    }
    Ok(if report.summary.completed { 0 } else { 1 })
}

/// Removes what the run's processes leave: the children's directory `dir` and, over iceoryx2,
/// the root directory and the swarm's shared-memory segments, including those of a process
/// that had to be killed; left alone while someone else (an observer, a `puzzle status`) still
/// has a node there.
fn clean_up(transport: TransportKind, swarm: &str, dir: &std::path::Path) {
    let _ = std::fs::remove_dir_all(dir);
    if transport == TransportKind::Iceoryx2 {
        let ice = IceConfig::for_swarm(swarm);
        if !ice.in_use().unwrap_or(true) {
            let _ = ice.remove_all();
        }
    }
}

/// Waits for the world to end (its stdout carries the report), then gives the others a moment
/// to stop by themselves (they do once the sequence is over). Once `stop` is set, every child
/// is killed instead.
fn await_world(
    children: &mut Children,
    stop: &AtomicBool,
) -> Result<(String, std::process::ExitStatus), Failure> {
    let reader = children.0[0].1.stdout.take().map(|mut o| {
        std::thread::spawn(move || {
            let mut text = String::new();
            let _ = o.read_to_string(&mut text);
            text
        })
    });
    let world_status = loop {
        if stop.load(Ordering::SeqCst) {
            for (_, c) in &mut children.0 {
                let _ = c.kill();
            }
        }
        match children.0[0].1.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => {
                return Err(Failure {
                    code: 1,
                    message: format!("world: {e}"),
                });
            }
        }
    };
    let report_text = reader
        .map(|r| r.join().unwrap_or_default())
        .unwrap_or_default();
    let deadline = Instant::now() + Duration::from_secs(5);
    for (_, c) in &mut children.0[1..] {
        while Instant::now() < deadline && matches!(c.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    Ok((report_text, world_status))
}

/// `run`'s summary in words.
fn print_run_summary(
    out: &mut dyn Write,
    header: &str,
    report: &ReportBack,
    steps: bool,
    picture: Option<&PathBuf>,
) -> Result<(), Failure> {
    let m = &report.summary;
    writeln!(
        out,
        "{header} in {} s simulated ({} ticks)",
        m.sim_time_s, m.ticks
    )
    .map_err(io)?;
    writeln!(
        out,
        "  pairs formed     {}/{}{}",
        m.pairs_formed,
        m.pairs_goal,
        left_out_note(&report.left_out)
    )
    .map_err(io)?;
    writeln!(
        out,
        "  coupling breaks  {}\n  collisions       {}\n  missed commands  {}",
        m.coupling_breaks, m.collisions, report.missed_commands
    )
    .map_err(io)?;
    writeln!(
        out,
        "  pose → command   p50 {} µs, p99 {} µs",
        report.latency_us.p50, report.latency_us.p99
    )
    .map_err(io)?;
    if steps {
        for r in &m.steps {
            writeln!(
                out,
                "  step {:<9} {:<10} from {:>6.1} s, took {:>6.1} s",
                r.step, r.outcome, r.started_s, r.duration_s
            )
            .map_err(io)?;
        }
        writeln!(
            out,
            "  sequence         {}",
            if m.completed { "done" } else { "NOT done" }
        )
        .map_err(io)?;
    }
    if let Some(p) = picture {
        writeln!(out, "  picture          {}", p.display()).map_err(io)?;
    }
    Ok(())
}
