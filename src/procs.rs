//! The process subcommands: `world`, `coordinator`, `agent`, and `run`, which starts a whole
//! local swarm of them and collects the world's summary.

use crate::cli::{
    AgentArgs, CleanArgs, Failure, ProcessArgs, RunArgs, StatusArgs, TransportArgs, WorldArgs, io,
    load_scenario, plan_failure, scenario_label,
};
use crate::plot;
use crate::runtime::{
    AgentExit, Clock, LoopError, LoopSettings, run_agent, run_coordinator, run_world,
};
use puzzle_transport::codec::{Message, decode};
use puzzle_transport::ice::{IceConfig, IceTransport};
use puzzle_transport::zenoh_backend::{ZenohConfig, ZenohTransport};
use puzzle_transport::{Transport, TransportError, names};
use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn transport_failure(e: TransportError) -> Failure {
    match e {
        TransportError::NameTaken { name } => Failure::bad_input(format!(
            "{name} is already held by a running process; refusing to start a second one"
        )),
        e => Failure {
            code: 1,
            message: format!("transport: {e}"),
        },
    }
}

fn loop_failure(e: LoopError) -> Failure {
    match e {
        LoopError::Transport(e) => transport_failure(e),
        e @ LoopError::ForeignScenario { .. } => Failure::bad_input(e.to_string()),
        LoopError::Plan(m) => Failure::bad_input(m),
    }
}

/// A TCP port on 127.0.0.1 that is free now (for a zenoh endpoint of a local swarm).
pub fn free_loopback_port() -> Result<u16, Failure> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| Failure {
            code: 1,
            message: format!("no free loopback port: {e}"),
        })
}

/// Builds the transport the flags ask for.
pub fn make_transport(a: &TransportArgs) -> Result<Box<dyn Transport>, Failure> {
    if !names::valid_swarm(&a.swarm) {
        return Err(Failure::bad_input(format!(
            "--swarm: {:?} is not a valid swarm name (letters, digits, - and _, at most 64)",
            a.swarm
        )));
    }
    Ok(match a.transport.as_str() {
        "zenoh" => {
            let cfg = ZenohConfig {
                listen: a.listen.clone(),
                connect: a.connect.clone(),
                multicast_scouting: a.multicast,
                ..ZenohConfig::default()
            };
            Box::new(ZenohTransport::new(&cfg).map_err(transport_failure)?)
        }
        _ => {
            Box::new(IceTransport::new(&IceConfig::for_swarm(&a.swarm)).map_err(transport_failure)?)
        }
    })
}

fn settings(a: &ProcessArgs) -> Result<LoopSettings, Failure> {
    if a.spin_us > MAX_SPIN_US {
        return Err(Failure::bad_input(format!(
            "--spin-us: {} µs; at most {MAX_SPIN_US} (a tick at 100 Hz is 10 000)",
            a.spin_us
        )));
    }
    Ok(LoopSettings {
        swarm: a.transport.swarm.clone(),
        spin: Duration::from_micros(a.spin_us),
        ..LoopSettings::default()
    })
}

/// The longest poll before a receive blocks that a process may ask for, µs.
const MAX_SPIN_US: u64 = 10_000;

fn clock_name(c: Clock) -> &'static str {
    match c {
        Clock::LockStep => "lock-step",
        Clock::RealTime => "real time",
    }
}

/// The scenario of a process; the coordinator (the only process that plans) also checks that
/// it can be planned, so a bad goal is reported before anything waits.
fn scenario_of(p: &ProcessArgs, plans: bool) -> Result<puzzle_shared::Scenario, Failure> {
    let s = load_scenario(&p.scenario)?;
    if plans {
        crate::roles::plan_scenario(&s)
            .map_err(|e| plan_failure(&scenario_label(&p.scenario), e))?;
    }
    Ok(s)
}

pub fn cmd_world(a: &WorldArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, Failure> {
    let s = scenario_of(&a.process, false)?;
    if let Some(p) = &a.plot {
        plot::check_path(p).map_err(Failure::bad_input)?;
    }
    let mut t = make_transport(&a.process.transport)?;
    let cfg = LoopSettings {
        clock: if a.lockstep {
            Clock::LockStep
        } else {
            Clock::RealTime
        },
        ..settings(&a.process)?
    };
    let _ = writeln!(
        err,
        "world for {} ({} robots, {}) on swarm {}: waiting for the coordinator and every agent",
        s.name,
        s.robots.len(),
        clock_name(cfg.clock),
        cfg.swarm
    );
    // Progress goes to stderr (the report, JSON or not, to stdout), every 5 s simulated.
    let every = (5.0 * s.world.control_rate_hz).round().max(1.0) as u64;
    let report = run_world(&s, t.as_mut(), &cfg, |tick, done, goal| {
        if tick % every == 0 {
            let _ = writeln!(
                err,
                "  t = {:>6.1} s   pairs formed {done}/{goal}",
                tick as f64 * s.dt()
            );
        }
    })
    .map_err(loop_failure)?;
    drop(t);
    remove_dead_nodes(&a.process.transport, err);
    if let Some(p) = &a.plot {
        plot::write(p, &s, &report.trajectory, &[]).map_err(|e| Failure {
            code: 1,
            message: format!("{}: cannot write picture: {e}", p.display()),
        })?;
    }
    let line = if a.json {
        serde_json::to_string(&report).expect("report serialises")
    } else {
        let m = &report.summary;
        format!(
            "{}: {} in {:.1} s simulated ({} ticks, {}), pairs {}/{}, breaks {}, collisions {}, missed commands {}, latency p50 {} µs p99 {} µs{}",
            s.name,
            formed_word(m.formed, report.formed_without_left_out, &report.left_out),
            m.sim_time_s,
            m.ticks,
            clock_name(report.clock),
            m.pairs_formed,
            m.pairs_goal,
            m.coupling_breaks,
            m.collisions,
            report.missed_commands,
            report.latency_us.p50,
            report.latency_us.p99,
            left_out_note(&report.left_out),
        )
    };
    writeln!(out, "{line}").map_err(io)?;
    Ok(if report.summary.completed { 0 } else { 1 })
}

/// "FORMED", "FORMED WITHOUT …" or "NOT FORMED".
fn formed_word(formed: bool, without: bool, left_out: &[u32]) -> String {
    if formed {
        "FORMED".into()
    } else if without && !left_out.is_empty() {
        "FORMED WITHOUT THE LOST ROBOTS".into()
    } else {
        "NOT FORMED".into()
    }
}

fn left_out_note(left_out: &[u32]) -> String {
    if left_out.is_empty() {
        String::new()
    } else {
        let ids: Vec<String> = left_out.iter().map(|r| r.to_string()).collect();
        format!(", left out (agent lost): robots {}", ids.join(", "))
    }
}

pub fn cmd_coordinator(a: &ProcessArgs, err: &mut dyn Write) -> Result<i32, Failure> {
    let s = scenario_of(a, true)?;
    let mut t = make_transport(&a.transport)?;
    let _ = writeln!(
        err,
        "coordinator for {} ({} robots) waiting for the world on swarm {}",
        s.name,
        s.robots.len(),
        a.transport.swarm
    );
    let dropped = run_coordinator(&s, t.as_mut(), &settings(a)?).map_err(loop_failure)?;
    let _ = writeln!(
        err,
        "coordinator: the world has stopped; dropped {dropped:?}"
    );
    Ok(0)
}

pub fn cmd_agent(a: &AgentArgs, err: &mut dyn Write) -> Result<i32, Failure> {
    let s = scenario_of(&a.process, false)?;
    let Some(index) = s.robots.iter().position(|r| r.id.0 == a.id) else {
        let ids: Vec<String> = s.robots.iter().map(|r| r.id.to_string()).collect();
        return Err(Failure::bad_input(format!(
            "{}: --id: the scenario has no robot {} (it has {})",
            scenario_label(&a.process.scenario),
            a.id,
            ids.join(", ")
        )));
    };
    let mut t = make_transport(&a.process.transport)?;
    let _ = writeln!(
        err,
        "agent {} waiting for the world and coordinator on swarm {}",
        a.id, a.process.transport.swarm
    );
    let (exit, dropped) =
        run_agent(&s, index, t.as_mut(), &settings(&a.process)?).map_err(loop_failure)?;
    let _ = writeln!(
        err,
        "agent {}: {}; dropped {dropped:?}",
        a.id,
        match exit {
            AgentExit::Completed => "the sequence is done",
            AgentExit::Failed => "the sequence ended NOT done (a step failed or timed out)",
            AgentExit::Silent => "the world has stopped",
        }
    );
    Ok(exit.code())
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

pub fn cmd_run(a: &RunArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, Failure> {
    let mut s = load_scenario(&a.scenario)?;
    if let Some(seed) = a.random_starts {
        s = crate::cli::with_random_starts(&s, seed)?;
    }
    crate::roles::plan_scenario(&s).map_err(|e| plan_failure(&scenario_label(&a.scenario), e))?;
    let picture = if a.no_plot {
        None
    } else {
        Some(
            a.plot
                .clone()
                .unwrap_or_else(|| std::env::temp_dir().join(DEFAULT_PICTURE)),
        )
    };
    if let Some(p) = &picture {
        plot::check_path(p).map_err(Failure::bad_input)?;
    }
    let swarm = a
        .swarm
        .clone()
        .unwrap_or_else(|| format!("run{}", std::process::id()));
    if !names::valid_swarm(&swarm) {
        return Err(Failure::bad_input(format!(
            "--swarm: {swarm:?} is not a valid swarm name (letters, digits, - and _, at most 64)"
        )));
    }
    let exe = std::env::current_exe().map_err(|e| Failure {
        code: 1,
        message: format!("cannot find the puzzle binary: {e}"),
    })?;
    // The children read the same scenario: write it out unless it is a file as it stands.
    let dir = std::env::temp_dir().join(format!("puzzleswarm-{swarm}"));
    std::fs::create_dir_all(&dir).map_err(|e| Failure {
        code: 1,
        message: format!("{}: {e}", dir.display()),
    })?;
    let scenario_file: PathBuf = match &a.scenario.scenario {
        Some(p) if a.random_starts.is_none() => p.clone(),
        _ => {
            let p = dir.join("scenario.toml");
            std::fs::write(&p, s.to_toml()).map_err(|e| Failure {
                code: 1,
                message: format!("{}: {e}", p.display()),
            })?;
            p
        }
    };
    // Every child: its role, the scenario, the transport and the swarm; zenoh endpoints after.
    let args_for = |role: &str| -> Vec<String> {
        vec![
            role.to_string(),
            scenario_file.display().to_string(),
            "--transport".into(),
            a.transport.clone(),
            "--swarm".into(),
            swarm.clone(),
        ]
    };
    let (mut world_endpoints, mut peer_endpoints) = (Vec::new(), Vec::new());
    if a.transport == "zenoh" {
        let port = free_loopback_port()?;
        world_endpoints = vec!["--listen".to_string(), format!("tcp/127.0.0.1:{port}")];
        // Every process also listens on a port of its own: zenoh peers that only connect to a
        // hub do not route to each other, peers that listen form a full mesh through it.
        peer_endpoints = vec![
            "--connect".to_string(),
            format!("tcp/127.0.0.1:{port}"),
            "--listen".to_string(),
            "tcp/127.0.0.1:0".to_string(),
        ];
    }
    let spawn = |args: Vec<String>, stdout: Stdio, stderr: Stdio| -> Result<Child, Failure> {
        Command::new(&exe)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr)
            .spawn()
            .map_err(|e| Failure {
                code: 1,
                message: format!("cannot start {}: {e}", args.join(" ")),
            })
    };
    let clock = if a.lockstep { "lock-step" } else { "real time" };
    if !a.json {
        let _ = writeln!(
            err,
            "running {} with {} processes over {} ({clock}; swarm {swarm}: `puzzle status --swarm {swarm}` shows it)",
            s.name,
            s.robots.len() + 2,
            a.transport
        );
    }
    let mut children = Children(Vec::new());
    let mut world_args = args_for("world");
    world_args.extend(world_endpoints);
    world_args.push("--json".into());
    if a.lockstep {
        world_args.push("--lockstep".into());
    }
    if let Some(p) = &picture {
        world_args.extend(["--plot".to_string(), p.display().to_string()]);
    }
    // The world's progress lines are the run's progress.
    let world_err = if a.json {
        Stdio::null()
    } else {
        Stdio::inherit()
    };
    children.0.push((
        "world".into(),
        spawn(world_args, Stdio::piped(), world_err)?,
    ));
    let mut coordinator = args_for("coordinator");
    coordinator.extend(peer_endpoints.iter().cloned());
    children.0.push((
        "coordinator".into(),
        spawn(coordinator, Stdio::null(), Stdio::null())?,
    ));
    for r in &s.robots {
        let mut agent = args_for("agent");
        agent.extend(peer_endpoints.iter().cloned());
        agent.extend(["--id".to_string(), r.id.to_string()]);
        children.0.push((
            format!("agent {}", r.id),
            spawn(agent, Stdio::null(), Stdio::null())?,
        ));
    }
    let processes = children.0.len();
    // The world ends the run; its stdout carries the report.
    let mut report_text = String::new();
    if let Some(o) = children.0[0].1.stdout.as_mut() {
        let _ = o.read_to_string(&mut report_text);
    }
    let world_status = children.0[0].1.wait().map_err(|e| Failure {
        code: 1,
        message: format!("world: {e}"),
    })?;
    // The others stop by themselves once the goal forms; give them a moment, then stop them.
    let deadline = Instant::now() + Duration::from_secs(5);
    for (_, c) in &mut children.0[1..] {
        while Instant::now() < deadline && matches!(c.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    drop(children);
    let _ = std::fs::remove_dir_all(&dir);
    if a.transport == "iceoryx2" {
        // The root directory and the swarm's shared-memory segments, including those of a
        // process that had to be killed; left alone while someone else (an observer, a
        // `puzzle status`) still has a node there.
        let ice = IceConfig::for_swarm(&swarm);
        if !ice.in_use().unwrap_or(true) {
            let _ = ice.remove_all();
        }
    }
    let mut report: serde_json::Value =
        serde_json::from_str(report_text.trim()).map_err(|_| Failure {
            code: 1,
            message: format!("the world process ended ({world_status}) without a report"),
        })?;
    let summary = report
        .get_mut("summary")
        .map(|v| v.take())
        .unwrap_or_default();
    let formed = summary
        .get("formed")
        .and_then(|f| f.as_bool())
        .unwrap_or(false);
    let completed = summary
        .get("completed")
        .and_then(|f| f.as_bool())
        .unwrap_or(false);
    if a.json {
        let mut v = summary.clone();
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
            v[key] = report[key].clone();
        }
        writeln!(out, "{v}").map_err(io)?;
    } else {
        let left_out: Vec<u32> = report["left_out"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|x| x.as_u64())
                    .map(|x| x as u32)
                    .collect()
            })
            .unwrap_or_default();
        let without = report["formed_without_left_out"].as_bool().unwrap_or(false);
        writeln!(
            out,
            "{}: {} with {processes} processes over {} ({clock}) in {} s simulated ({} ticks)",
            s.name,
            formed_word(formed, without, &left_out),
            a.transport,
            summary["sim_time_s"],
            summary["ticks"]
        )
        .map_err(io)?;
        writeln!(
            out,
            "  pairs formed     {}/{}{}",
            summary["pairs_formed"],
            summary["pairs_goal"],
            left_out_note(&left_out)
        )
        .map_err(io)?;
        writeln!(
            out,
            "  coupling breaks  {}\n  collisions       {}\n  missed commands  {}",
            summary["coupling_breaks"], summary["collisions"], report["missed_commands"]
        )
        .map_err(io)?;
        writeln!(
            out,
            "  pose → command   p50 {} µs, p99 {} µs",
            report["latency_us"]["p50"], report["latency_us"]["p99"]
        )
        .map_err(io)?;
        if !s.steps.is_empty() {
            for r in summary["steps"].as_array().into_iter().flatten() {
                writeln!(
                    out,
                    "  step {:<9} {:<10} from {:>6.1} s, took {:>6.1} s",
                    r["step"].as_str().unwrap_or("?"),
                    r["outcome"].as_str().unwrap_or("?"),
                    r["started_s"].as_f64().unwrap_or(0.0),
                    r["duration_s"].as_f64().unwrap_or(0.0)
                )
                .map_err(io)?;
            }
            writeln!(
                out,
                "  sequence         {}",
                if completed { "done" } else { "NOT done" }
            )
            .map_err(io)?;
        }
        if let Some(p) = &picture {
            writeln!(out, "  picture          {}", p.display()).map_err(io)?;
        }
    }
    Ok(if completed { 0 } else { 1 })
}

/// The picture `run` draws unless told otherwise, in the system's temporary directory (not
/// the working directory: a run from a checkout would leave it there).
pub const DEFAULT_PICTURE: &str = "puzzle-run.svg";

/// `puzzle clean`: removes the iceoryx2 files that killed processes of a swarm left on this host
/// (of every swarm with files here without `--swarm`); a live process's files stay.
pub fn cmd_clean(a: &CleanArgs, out: &mut dyn Write) -> Result<i32, Failure> {
    let swarms = match &a.swarm {
        Some(swarm) if !names::valid_swarm(swarm) => {
            return Err(Failure::bad_input(format!(
                "--swarm: {swarm:?} is not a valid swarm name (letters, digits, - and _, at most 64)"
            )));
        }
        Some(swarm) => vec![swarm.clone()],
        None => IceConfig::local_swarms().map_err(transport_failure)?,
    };
    if swarms.is_empty() {
        writeln!(out, "no swarm has iceoryx2 files on this host").map_err(io)?;
    }
    for swarm in &swarms {
        let cleaned = IceConfig::for_swarm(swarm)
            .remove_dead()
            .map_err(transport_failure)?;
        writeln!(
            out,
            "swarm {swarm}: removed {} dead process nodes; {}",
            cleaned.removed,
            if cleaned.alive == 0 {
                "none alive, its files are gone".to_string()
            } else {
                format!("{} live nodes left alone", cleaned.alive)
            }
        )
        .map_err(io)?;
    }
    Ok(0)
}

/// Removes what dead processes left of the swarm's iceoryx2 files (the world does it as it
/// ends, so a killed agent's or coordinator's files do not outlive the run).
fn remove_dead_nodes(a: &TransportArgs, err: &mut dyn Write) {
    if a.transport != "iceoryx2" {
        return;
    }
    match IceConfig::for_swarm(&a.swarm).remove_dead() {
        Ok(c) if c.removed > 0 => {
            let _ = writeln!(
                err,
                "world: removed the files of {} dead process nodes of swarm {}",
                c.removed, a.swarm
            );
        }
        Ok(_) => {}
        Err(e) => tracing::warn!(swarm = %a.swarm, "cannot remove dead nodes' files: {e}"),
    }
}

/// `puzzle status`: the swarm as its coordinator sees it, read off the bus.
pub fn cmd_status(a: &StatusArgs, out: &mut dyn Write) -> Result<i32, Failure> {
    let mut t = make_transport(&a.transport)?;
    let topic = names::coordinator_status(&a.transport.swarm);
    t.subscribe(&topic).map_err(transport_failure)?;
    let deadline = Instant::now() + Duration::from_secs_f64(a.wait.max(0.0));
    let mut garbage = 0;
    let status = loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break None;
        }
        match t.recv(left).map_err(transport_failure)? {
            Some(r) => match decode(&r.bytes) {
                Ok((h, m @ Message::Status { .. })) => break Some((h.tick, m)),
                Ok(_) => {}
                Err(_) => garbage += 1,
            },
            None => break None,
        }
    };
    let Some((
        tick,
        Message::Status {
            formed,
            pairs_done,
            pairs_goal,
            left_out,
            robots,
        },
    )) = status
    else {
        return Err(Failure {
            code: 1,
            message: format!(
                "no coordinator answered on swarm {} ({}) within {} s{}",
                a.transport.swarm,
                a.transport.transport,
                a.wait,
                if garbage > 0 {
                    format!("; {garbage} undecodable messages")
                } else {
                    String::new()
                }
            ),
        });
    };
    if a.json {
        let v = serde_json::json!({
            "robots": robots.iter().map(|r| serde_json::json!({
                "id": r.id,
                "kind": if r.pilot { "pilot" } else { "non-pilot" },
                "alive": r.alive,
                "busy": r.busy,
                "assembly": r.assembly,
                "pairs": r.pairs,
            })).collect::<Vec<_>>(),
            "formed": formed && left_out.is_empty(),
            "formed_without_left_out": formed,
            "left_out": left_out,
            "pairs_formed": pairs_done,
            "pairs_goal": pairs_goal,
            "tick": tick,
        });
        writeln!(out, "{v}").map_err(io)?;
    } else {
        writeln!(
            out,
            "swarm {} at tick {tick}: {}, pairs formed {pairs_done}/{pairs_goal}{}",
            a.transport.swarm,
            if formed {
                formed_word(left_out.is_empty(), true, &left_out)
            } else {
                "forming".into()
            },
            left_out_note(&left_out)
        )
        .map_err(io)?;
        writeln!(out, "  robot  kind       alive  busy  assembly  pairs").map_err(io)?;
        for r in &robots {
            writeln!(
                out,
                "  {:>5}  {:<9}  {:<5}  {:<4}  {:>8}  {:>5}",
                r.id,
                if r.pilot { "pilot" } else { "non-pilot" },
                if r.alive { "yes" } else { "NO" },
                if r.busy { "yes" } else { "no" },
                r.assembly
                    .map(|a| a.to_string())
                    .unwrap_or_else(|| "-".into()),
                r.pairs
            )
            .map_err(io)?;
        }
    }
    Ok(0)
}
