//! The process subcommands — `world`, `coordinator`, `agent` — and the two that look at a swarm
//! from outside: `status` (read off the bus) and `clean` (what killed processes left of
//! iceoryx2's files). They take plain options ([`ProcessOptions`] and the like), open the
//! transport and run the role's loop of [`crate::runtime`].

use crate::input::{Failure, io, load_scenario, plan_failure, scenario_label};
use crate::observe::{ObserveOptions, Observers};
use crate::plot;
use crate::record::RecordingInfo;
use crate::roles::WorldRole;
use crate::runtime::{Clock, LoopSettings, run_coordinator, run_world_on};
use puzzle_process::{check_swarm, process_settings};
use puzzle_shared::RobotId;
use puzzle_transport::codec::decode;
use puzzle_transport::ice::IceConfig;
use puzzle_transport::names;
use puzzle_transport::wire::{Message, Status};
use puzzle_world_process::Bodies;
use std::io::Write;

pub use puzzle_process::{TransportKind, TransportOptions, open_transport as make_transport};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What every process subcommand is told.
#[derive(Debug, Clone)]
pub struct ProcessOptions {
    /// The scenario file (None: the built-in one).
    pub scenario: Option<PathBuf>,
    pub transport: TransportOptions,
    /// How long each receive polls before it blocks, µs.
    pub spin_us: u64,
}

/// The world process's options.
#[derive(Debug, Clone)]
pub struct WorldOptions {
    pub process: ProcessOptions,
    /// The report as one JSON object.
    pub json: bool,
    /// Where to draw the trajectories.
    pub plot: Option<PathBuf>,
    pub lockstep: bool,
    /// Record the swarm's messages, serve them live.
    pub observe: ObserveOptions,
    /// Real robots behind this hardware file instead of the simulated bodies.
    pub hardware: Option<PathBuf>,
}

/// `status`'s options.
#[derive(Debug, Clone)]
pub struct StatusOptions {
    pub transport: TransportOptions,
    pub json: bool,
    /// How long to wait for the coordinator's status, seconds.
    pub wait_s: f64,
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

/// The loop settings of a process.
fn settings(a: &ProcessOptions) -> Result<LoopSettings, Failure> {
    process_settings(&a.transport.swarm, a.spin_us)
}

fn clock_name(c: Clock) -> &'static str {
    match c {
        Clock::LockStep => "lock-step",
        Clock::RealTime => "real time",
    }
}

/// The scenario of a process; the coordinator (the only process that plans) also checks that
/// it can be planned, so a bad goal is reported before anything waits.
fn scenario_of(p: &ProcessOptions, plans: bool) -> Result<puzzle_shared::Scenario, Failure> {
    let s = load_scenario(p.scenario.as_deref())?;
    if plans {
        crate::roles::plan_scenario(&s)
            .map_err(|e| plan_failure(&scenario_label(p.scenario.as_deref()), e))?;
    }
    Ok(s)
}

/// The world's options that can be refused before anything starts: where the picture and the
/// recording go, and real robots asked to run in lock-step.
fn check_world_options(a: &WorldOptions) -> Result<(), Failure> {
    if let Some(p) = &a.plot {
        plot::check_path(p).map_err(Failure::bad_input)?;
    }
    a.observe.check()?;
    if a.hardware.is_some() && a.lockstep {
        return Err(Failure::bad_input(
            "--lockstep: real robots cannot wait for the agents, they run in real time",
        ));
    }
    Ok(())
}

pub fn cmd_world(
    a: &WorldOptions,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    let s = scenario_of(&a.process, false)?;
    check_world_options(a)?;
    let mut hardware = match &a.hardware {
        Some(p) => Some(crate::hardware::start_bodies(&s, p, err)?),
        None => None,
    };
    let mut simulated = WorldRole::new(&s);
    let bodies: &mut dyn Bodies = match hardware.as_mut() {
        Some(h) => h,
        None => &mut simulated,
    };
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
    let info = RecordingInfo {
        source: "world",
        clock: match cfg.clock {
            Clock::LockStep => "lock-step",
            Clock::RealTime => "real-time",
        },
    };
    let mut observers = Observers::start(&a.observe, &s, info, err)?;
    // Progress goes to stderr (the report, JSON or not, to stdout), every 5 s simulated.
    let every = (5.0 * s.world.control_rate_hz).round().max(1.0) as u64;
    let tap = observers.tap();
    let report = run_world_on(
        &s,
        t.as_mut(),
        &cfg,
        bodies,
        |tick, done, goal| {
            if tick % every == 0 {
                let _ = writeln!(
                    err,
                    "  t = {:>6.1} s   pairs formed {done}/{goal}",
                    tick as f64 * s.dt()
                );
            }
        },
        tap,
    )
    .map_err(Failure::from)?;
    let hardware_report = hardware.as_ref().map(|h| h.report());
    drop(hardware); // every robot brakes
    drop(t);
    let report_json = serde_json::to_string(&report).expect("report serialises");
    observers.finish(report_json, err, "world: ")?;
    remove_dead_nodes(&a.process.transport, err);
    if let Some(h) = &hardware_report {
        let _ = writeln!(
            err,
            "hardware: {}",
            serde_json::to_string(h).expect("report serialises")
        );
    }
    if let Some(p) = &a.plot {
        plot::write(p, &s, &report.trajectory, &[]).map_err(|e| Failure {
            code: 1,
            message: format!("{}: cannot write picture: {e}", p.display()),
        })?;
    }
    let line = if a.json {
        let mut v = serde_json::to_value(&report).expect("report serialises");
        if let Some(h) = &hardware_report {
            v["hardware"] = serde_json::to_value(h).expect("report serialises");
        }
        v.to_string()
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
pub fn formed_word(formed: bool, without: bool, left_out: &[RobotId]) -> String {
    if formed {
        "FORMED".into()
    } else if without && !left_out.is_empty() {
        "FORMED WITHOUT THE LOST ROBOTS".into()
    } else {
        "NOT FORMED".into()
    }
}

pub fn left_out_note(left_out: &[RobotId]) -> String {
    if left_out.is_empty() {
        String::new()
    } else {
        let ids: Vec<String> = left_out.iter().map(|r| r.to_string()).collect();
        format!(", left out (agent lost): robots {}", ids.join(", "))
    }
}

/// The last stall as the summaries in words print it (`simulate`'s from its schedule, `run`'s
/// from the coordinator's `--stalls` file).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub struct LastStall {
    pub tick: u64,
    pub pair: usize,
    pub mover: usize,
    pub anchor: usize,
    pub reason: String,
    pub why: String,
}

impl LastStall {
    pub fn of(st: &puzzle_coordinator::schedule::Stall) -> Self {
        Self {
            tick: st.tick,
            pair: st.pair,
            mover: st.mover,
            anchor: st.anchor,
            reason: st.reason.to_string(),
            why: st.why.to_string(),
        }
    }

    /// The summary's line: how many stalls there were (`count`), and this last one.
    pub fn line(&self, s: &puzzle_shared::Scenario, count: usize) -> String {
        let robot = |k: usize| {
            s.robots
                .get(k)
                .map_or_else(|| "?".to_string(), |r| r.id.to_string())
        };
        let why = if self.why.is_empty() {
            String::new()
        } else {
            format!(": {}", self.why)
        };
        format!(
            "  stalls           {count} (last at {:.1} s: pair {}, robots {} and {}, {}{why})",
            self.tick as f64 * s.dt(),
            self.pair,
            robot(self.mover),
            robot(self.anchor),
            self.reason
        )
    }
}

pub fn cmd_coordinator(
    a: &ProcessOptions,
    stalls: Option<&std::path::Path>,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    let s = scenario_of(a, true)?;
    if let Some(p) = stalls {
        // Checked before the swarm waits on this process: an unwritable path is bad input.
        write_stalls(p, &[]).map_err(Failure::bad_input)?;
    }
    let mut t = make_transport(&a.transport)?;
    let _ = writeln!(
        err,
        "coordinator for {} ({} robots) waiting for the world on swarm {}",
        s.name,
        s.robots.len(),
        a.transport.swarm
    );
    let mut kept = |all: &[puzzle_coordinator::schedule::Stall]| {
        if let Some(p) = stalls
            && let Err(e) = write_stalls(p, all)
        {
            tracing::warn!("{e}");
        }
    };
    let dropped =
        run_coordinator(&s, t.as_mut(), &settings(a)?, &mut kept).map_err(Failure::from)?;
    let _ = writeln!(
        err,
        "coordinator: the world has stopped; dropped {dropped:?}"
    );
    Ok(0)
}

/// Writes `stalls` to `path` as one JSON array, whole or not at all (a reader never sees half a
/// file: written beside it, then renamed over it).
fn write_stalls(
    path: &std::path::Path,
    stalls: &[puzzle_coordinator::schedule::Stall],
) -> Result<(), String> {
    let text = serde_json::to_string(stalls).map_err(|e| format!("stalls: {e}"))?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".part");
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| format!("--stalls {}: cannot write: {e}", path.display()))
}

/// The agent process of robot `id` (the same as the lean `puzzle-agent` binary's).
pub fn cmd_agent(
    a: &ProcessOptions,
    id: u32,
    host: Option<&str>,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    let s = scenario_of(a, false)?;
    puzzle_agent_process::agent_process(
        &s,
        &scenario_label(a.scenario.as_deref()),
        id,
        &a.transport,
        a.spin_us,
        host,
        err,
    )
}

/// `puzzle bridge`'s options.
#[derive(Debug, Clone)]
pub struct BridgeCommand {
    pub swarm: String,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    pub multicast: bool,
    /// The swarm's certificate directory, and this host's label in its roster.
    pub tls: Option<std::path::PathBuf>,
    pub host_name: Option<String>,
    pub discovery_ms: u64,
    pub json: bool,
}

/// The longest discovery period a bridge may be given, ms.
const MAX_DISCOVERY_MS: u64 = 10_000;

/// `puzzle bridge`: this host's iceoryx2 processes joined to the swarm's zenoh peers, until
/// SIGINT or SIGTERM; then what it forwarded.
pub fn cmd_bridge(
    a: &BridgeCommand,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    check_swarm(&a.swarm)?;
    if a.discovery_ms == 0 || a.discovery_ms > MAX_DISCOVERY_MS {
        return Err(Failure::bad_input(format!(
            "--discovery-ms: {} ms; from 1 to {MAX_DISCOVERY_MS}",
            a.discovery_ms
        )));
    }
    let tls = match (&a.tls, &a.host_name) {
        (Some(dir), Some(host)) => Some(puzzle_process::TlsOptions {
            dir: dir.clone(),
            role: puzzle_transport::secure::Role::Bridge(host.clone()),
        }),
        (Some(_), None) => {
            return Err(Failure::bad_input(
                "--tls: a bridge needs --host-name LABEL, its host's label in the roster (its certificate is bridge-LABEL)",
            ));
        }
        (None, _) => None,
    };
    let zenoh = puzzle_process::zenoh_config(&TransportOptions {
        kind: TransportKind::Zenoh,
        swarm: a.swarm.clone(),
        listen: a.listen.clone(),
        connect: a.connect.clone(),
        multicast: a.multicast,
        tls,
    })?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    puzzle_bridge::stop_on_signal(std::sync::Arc::clone(&stop)).map_err(Failure::from)?;
    let _ = writeln!(
        err,
        "bridge of swarm {} on this host: listening on {:?}, connecting to {:?}",
        a.swarm, a.listen, a.connect
    );
    let options = puzzle_bridge::BridgeOptions {
        swarm: a.swarm.clone(),
        zenoh,
        discovery: Duration::from_millis(a.discovery_ms),
    };
    let stats = puzzle_bridge::run_bridge(&options, &stop).map_err(Failure::from)?;
    let line = if a.json {
        serde_json::to_string(&stats).expect("stats serialise")
    } else {
        format!(
            "bridge: {} messages to zenoh ({:.1} µs each), {} to iceoryx2 ({:.1} µs each), {} echoes dropped, {} denied by access control, {} links refused, CPU {:.0} ms",
            stats.to_zenoh,
            stats.to_zenoh_mean_us,
            stats.to_ice,
            stats.to_ice_mean_us,
            stats.echoes,
            stats.refusals.denied,
            stats.refusals.refused_links,
            stats.cpu_ms
        )
    };
    writeln!(out, "{line}").map_err(io)?;
    Ok(0)
}

/// `puzzle clean`: removes the iceoryx2 files that killed processes of a swarm left on this host
/// (of every swarm with files here without `--swarm`); a live process's files stay.
pub fn cmd_clean(swarm: Option<&str>, out: &mut dyn Write) -> Result<i32, Failure> {
    let swarms = match swarm {
        Some(swarm) => {
            check_swarm(swarm)?;
            vec![swarm.to_string()]
        }
        None => IceConfig::local_swarms().map_err(Failure::from)?,
    };
    if swarms.is_empty() {
        writeln!(out, "no swarm has iceoryx2 files on this host").map_err(io)?;
    }
    for swarm in &swarms {
        let cleaned = IceConfig::for_swarm(swarm)
            .remove_dead()
            .map_err(Failure::from)?;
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
fn remove_dead_nodes(a: &TransportOptions, err: &mut dyn Write) {
    if a.kind != TransportKind::Iceoryx2 {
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

/// The host of every agent that said which (`--host-name`), from the liveness names.
fn agent_hosts(
    t: &mut dyn puzzle_transport::Transport,
    swarm: &str,
) -> std::collections::BTreeMap<RobotId, String> {
    t.alive()
        .unwrap_or_default()
        .iter()
        .filter_map(|n| names::host_of_alive(swarm, n))
        .collect()
}

/// `puzzle status`: the swarm as its coordinator sees it, read off the bus.
pub fn cmd_status(a: &StatusOptions, out: &mut dyn Write) -> Result<i32, Failure> {
    let mut t = make_transport(&a.transport)?;
    let topic = names::coordinator_status(&a.transport.swarm);
    t.subscribe(&topic).map_err(Failure::from)?;
    let deadline = Instant::now() + Duration::from_secs_f64(a.wait_s.max(0.0));
    let mut garbage = 0;
    let status = loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break None;
        }
        match t.recv(left).map_err(Failure::from)? {
            Some(r) => match decode(&r.bytes) {
                Ok((h, Message::Status(m))) => break Some((h.tick, m)),
                Ok(_) => {}
                Err(_) => garbage += 1,
            },
            None => break None,
        }
    };
    let hosts = agent_hosts(t.as_mut(), &a.transport.swarm);
    let host_of = |id: RobotId| hosts.get(&id).cloned();
    let Some((
        tick,
        Status {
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
                a.transport.kind.name(),
                a.wait_s,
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
                "host": host_of(r.id),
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
        writeln!(
            out,
            "  robot  kind       alive  busy  assembly  pairs  host"
        )
        .map_err(io)?;
        for r in &robots {
            writeln!(
                out,
                "  {:>5}  {:<9}  {:<5}  {:<4}  {:>8}  {:>5}  {}",
                r.id,
                if r.pilot { "pilot" } else { "non-pilot" },
                if r.alive { "yes" } else { "NO" },
                if r.busy { "yes" } else { "no" },
                r.assembly
                    .map(|a| a.to_string())
                    .unwrap_or_else(|| "-".into()),
                r.pairs,
                host_of(r.id).unwrap_or_else(|| "-".into())
            )
            .map_err(io)?;
        }
    }
    Ok(0)
}
