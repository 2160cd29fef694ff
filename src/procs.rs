//! The process subcommands: `world`, `coordinator`, `agent`, and `run`, which starts a whole
//! local swarm of them and collects the world's summary.

use crate::cli::{
    AgentArgs, Failure, ProcessArgs, RunArgs, TransportArgs, WorldArgs, io, load_scenario,
    plan_failure, scenario_label,
};
use crate::plot;
use crate::runtime::{AgentExit, LoopSettings, run_agent, run_coordinator, run_world};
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

fn settings(a: &TransportArgs) -> LoopSettings {
    LoopSettings {
        swarm: a.swarm.clone(),
        ..LoopSettings::default()
    }
}

fn scenario_of(p: &ProcessArgs) -> Result<puzzle_shared::Scenario, Failure> {
    let s = load_scenario(&p.scenario)?;
    crate::roles::plan_scenario(&s).map_err(|e| plan_failure(&scenario_label(&p.scenario), e))?;
    Ok(s)
}

pub fn cmd_world(a: &WorldArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, Failure> {
    let s = scenario_of(&a.process)?;
    if let Some(p) = &a.plot {
        plot::check_path(p).map_err(Failure::bad_input)?;
    }
    let mut t = make_transport(&a.process.transport)?;
    // Progress goes to stderr (the report, JSON or not, to stdout), every 10 s simulated.
    let every = (10.0 * s.world.control_rate_hz).round().max(1.0) as u64;
    let report = run_world(
        &s,
        t.as_mut(),
        &settings(&a.process.transport),
        |tick, done, goal| {
            if tick % every == 0 {
                let _ = writeln!(
                    err,
                    "  t = {:>6.1} s   pairs formed {done}/{goal}",
                    tick as f64 * s.dt()
                );
            }
        },
    )
    .map_err(transport_failure)?;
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
            "{}: {} in {:.1} s simulated ({} ticks), pairs {}/{}, breaks {}, collisions {}, missed commands {}",
            s.name,
            if m.formed { "FORMED" } else { "NOT FORMED" },
            m.sim_time_s,
            m.ticks,
            m.pairs_formed,
            m.pairs_goal,
            m.coupling_breaks,
            m.collisions,
            report.missed_commands
        )
    };
    writeln!(out, "{line}").map_err(io)?;
    Ok(if report.summary.formed { 0 } else { 1 })
}

pub fn cmd_coordinator(a: &ProcessArgs, err: &mut dyn Write) -> Result<i32, Failure> {
    let s = scenario_of(a)?;
    let mut t = make_transport(&a.transport)?;
    let _ = writeln!(
        err,
        "coordinator for {} ({} robots) waiting for the world on swarm {}",
        s.name,
        s.robots.len(),
        a.transport.swarm
    );
    let dropped =
        run_coordinator(&s, t.as_mut(), &settings(&a.transport)).map_err(transport_failure)?;
    let _ = writeln!(
        err,
        "coordinator: the world has stopped; dropped {dropped:?}"
    );
    Ok(0)
}

pub fn cmd_agent(a: &AgentArgs, err: &mut dyn Write) -> Result<i32, Failure> {
    let s = scenario_of(&a.process)?;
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
    let (exit, _) = run_agent(&s, index, t.as_mut(), &settings(&a.process.transport))
        .map_err(transport_failure)?;
    Ok(if exit == AgentExit::Formed { 0 } else { 1 })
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
    let s = load_scenario(&a.scenario)?;
    crate::roles::plan_scenario(&s).map_err(|e| plan_failure(&scenario_label(&a.scenario), e))?;
    if let Some(p) = &a.plot {
        plot::check_path(p).map_err(Failure::bad_input)?;
    }
    let exe = std::env::current_exe().map_err(|e| Failure {
        code: 1,
        message: format!("cannot find the puzzle binary: {e}"),
    })?;
    let swarm = format!("run{}", std::process::id());
    // The children read the same scenario: write it out if it is the built-in one.
    let dir = std::env::temp_dir().join(format!("puzzleswarm-{swarm}"));
    std::fs::create_dir_all(&dir).map_err(|e| Failure {
        code: 1,
        message: format!("{}: {e}", dir.display()),
    })?;
    let scenario_file: PathBuf = match &a.scenario.scenario {
        Some(p) => p.clone(),
        None => {
            let p = dir.join("scenario.toml");
            std::fs::write(&p, crate::cli::DEFAULT_SCENARIO).map_err(|e| Failure {
                code: 1,
                message: format!("{}: {e}", p.display()),
            })?;
            p
        }
    };
    let mut common: Vec<String> = vec![
        scenario_file.display().to_string(),
        "--transport".into(),
        a.transport.clone(),
        "--swarm".into(),
        swarm.clone(),
    ];
    let mut world_extra: Vec<String> = Vec::new();
    if a.transport == "zenoh" {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map_err(|e| Failure {
                code: 1,
                message: format!("no free loopback port: {e}"),
            })?
            .port();
        world_extra = vec!["--listen".into(), format!("tcp/127.0.0.1:{port}")];
        // Every process also listens on a port of its own: zenoh peers that only connect to a
        // hub do not route to each other, peers that listen form a full mesh through it.
        common.extend([
            "--connect".to_string(),
            format!("tcp/127.0.0.1:{port}"),
            "--listen".to_string(),
            "tcp/127.0.0.1:0".to_string(),
        ]);
    }
    let spawn = |args: Vec<String>, stdout: Stdio| -> Result<Child, Failure> {
        Command::new(&exe)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| Failure {
                code: 1,
                message: format!("cannot start {args:?}: {e}"),
            })
    };
    let mut children = Children(Vec::new());
    if !a.json {
        let _ = writeln!(
            err,
            "running {} with {} processes over {} (swarm {swarm})",
            s.name,
            s.robots.len() + 2,
            a.transport
        );
    }
    let mut world_args: Vec<String> = vec!["world".into()];
    world_args.extend(common.iter().take(5).cloned());
    world_args.extend(world_extra);
    world_args.push("--json".into());
    if let Some(p) = &a.plot {
        world_args.extend(["--plot".to_string(), p.display().to_string()]);
    }
    let world = Command::new(&exe)
        .args(&world_args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(if a.json {
            Stdio::null()
        } else {
            Stdio::inherit()
        })
        .spawn()
        .map_err(|e| Failure {
            code: 1,
            message: format!("cannot start the world: {e}"),
        })?;
    children.0.push(("world".into(), world));
    let mut coord = vec!["coordinator".to_string()];
    coord.extend(common.iter().cloned());
    children
        .0
        .push(("coordinator".into(), spawn(coord, Stdio::null())?));
    for r in &s.robots {
        let mut args = vec!["agent".to_string()];
        args.extend(common.iter().cloned());
        args.extend(["--id".to_string(), r.id.to_string()]);
        children
            .0
            .push((format!("agent {}", r.id), spawn(args, Stdio::null())?));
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
        // process that had to be killed.
        let _ = IceConfig::for_swarm(&swarm).remove_all();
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
    if a.json {
        let mut v = summary.clone();
        v["processes"] = serde_json::json!(processes);
        v["missed_commands"] = report["missed_commands"].clone();
        writeln!(out, "{v}").map_err(io)?;
    } else {
        writeln!(
            out,
            "{}: {} with {processes} processes over {} in {} s simulated ({} ticks)",
            s.name,
            if formed { "FORMED" } else { "NOT FORMED" },
            a.transport,
            summary["sim_time_s"],
            summary["ticks"]
        )
        .map_err(io)?;
        writeln!(
            out,
            "  pairs formed     {}/{}",
            summary["pairs_formed"], summary["pairs_goal"]
        )
        .map_err(io)?;
        writeln!(
            out,
            "  coupling breaks  {}\n  collisions       {}\n  missed commands  {}",
            summary["coupling_breaks"], summary["collisions"], report["missed_commands"]
        )
        .map_err(io)?;
        if let Some(p) = &a.plot {
            writeln!(out, "  picture          {}", p.display()).map_err(io)?;
        }
    }
    Ok(if formed { 0 } else { 1 })
}
