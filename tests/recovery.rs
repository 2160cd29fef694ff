//! Processes started one by one over iceoryx2, killed with SIGKILL and started again: an agent's
//! loss re-plans the goal without its robot and its return completes the goal; a coordinator's
//! loss holds the world's clock and a new coordinator finishes from the poses; a process on
//! another scenario is refused; garbage and stale messages on the bus change nothing.

use crate::util::{Proc, puzzle, scenario_path, status_robot, stderr, stdout};
use puzzle_shared::Pwm;
use puzzle_transport::Transport;
use puzzle_transport::codec::{decode, encode};
use puzzle_transport::ice::{IceConfig, IceTransport};
use puzzle_transport::names;
use puzzle_transport::wire::{self, Header, Message, PoseFrame};
use serde_json::Value;
use std::process::Output;
use std::time::{Duration, Instant};

/// Every wait of these tests ends here at the latest; a test that needs longer has hung.
const PATIENCE: Duration = Duration::from_secs(240);

/// The processes of one swarm: killed and reaped, and the swarm's shared memory removed,
/// however the test ends.
struct Swarm {
    name: String,
    scenario: String,
    /// `--lockstep` for the world, or nothing (real time).
    clock: Vec<String>,
    /// Transport flags of the world, and of every other process (zenoh: endpoints on loopback).
    world_transport: Vec<String>,
    transport: Vec<String>,
    world: Option<Proc>,
    others: Vec<(String, Proc)>,
}

impl Swarm {
    /// A lock-step swarm over iceoryx2.
    fn new(name: &str, scenario: &str) -> Self {
        let _ = IceConfig::for_swarm(name).remove_all();
        let flags = vec!["--transport".to_string(), "iceoryx2".into()];
        Self {
            name: name.into(),
            scenario: scenario_path(scenario).display().to_string(),
            clock: vec!["--lockstep".into()],
            world_transport: flags.clone(),
            transport: flags,
            world: None,
            others: Vec::new(),
        }
    }

    /// A lock-step swarm over zenoh on loopback: the world listens on a free port, every other
    /// process connects to it and listens on a port of its own.
    fn over_zenoh(name: &str, scenario: &str) -> Self {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free loopback port")
            .port();
        let zenoh = |more: &[String]| {
            let mut v = vec!["--transport".to_string(), "zenoh".into()];
            v.extend(more.iter().cloned());
            v
        };
        let mut swarm = Self::new(name, scenario);
        swarm.world_transport = zenoh(&["--listen".into(), format!("tcp/127.0.0.1:{port}")]);
        swarm.transport = zenoh(&[
            "--connect".into(),
            format!("tcp/127.0.0.1:{port}"),
            "--listen".into(),
            "tcp/127.0.0.1:0".into(),
        ]);
        swarm
    }

    fn in_real_time(mut self) -> Self {
        self.clock.clear();
        self
    }

    fn args(&self, role: &str, scenario: &str) -> Vec<String> {
        let mut v = vec![
            role.into(),
            scenario.into(),
            "--swarm".into(),
            self.name.clone(),
        ];
        v.extend(if role == "world" {
            self.world_transport.clone()
        } else {
            self.transport.clone()
        });
        v
    }

    fn spawn(args: &[String]) -> Proc {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_puzzle"));
        c.args(args);
        Proc::start(c)
    }

    fn start_world(&mut self) {
        let mut args = self.args("world", &self.scenario);
        args.extend(self.clock.iter().cloned());
        args.push("--json".into());
        self.world = Some(Self::spawn(&args));
    }

    fn start(&mut self, label: &str, role: &str, extra: &[&str]) {
        self.start_on(label, role, &self.scenario.clone(), extra);
    }

    fn start_on(&mut self, label: &str, role: &str, scenario: &str, extra: &[&str]) {
        let mut args = self.args(role, scenario);
        args.extend(extra.iter().map(|s| s.to_string()));
        let p = Self::spawn(&args);
        self.others.push((label.into(), p));
    }

    fn start_all(&mut self, robots: &[u32]) {
        self.start_world();
        self.start("coordinator", "coordinator", &[]);
        for id in robots {
            self.start(&format!("agent {id}"), "agent", &["--id", &id.to_string()]);
        }
    }

    fn take(&mut self, label: &str) -> Proc {
        let k = self
            .others
            .iter()
            .position(|(l, _)| l == label)
            .unwrap_or_else(|| panic!("no process {label}"));
        self.others.remove(k).1
    }

    /// SIGKILL, no goodbye; the child is reaped.
    fn kill(&mut self, label: &str) {
        let mut p = self.take(label);
        p.child.kill().expect("kill");
        p.child.wait().expect("reap");
    }

    /// Waits for a process to exit by itself and returns its output.
    fn wait_exit(&mut self, label: &str) -> Output {
        self.take(label).output(label, PATIENCE)
    }

    /// Waits for the world to end and returns its JSON report.
    fn world_report(&mut self) -> Value {
        let o = self
            .world
            .take()
            .expect("a world was started")
            .output("world", PATIENCE);
        assert_eq!(o.status.code(), Some(0), "world: {}", stderr(&o));
        serde_json::from_str(stdout(&o).trim()).expect("the world prints one JSON object")
    }

    /// `puzzle status --json` for this swarm, until `want` holds.
    fn status_until(&self, what: &str, want: impl Fn(&Value) -> bool) -> Value {
        let start = Instant::now();
        let mut last = Value::Null;
        while start.elapsed() < PATIENCE {
            let mut args = vec!["status", "--json", "--swarm", &self.name, "--wait", "2"];
            args.extend(self.transport.iter().map(|s| s.as_str()));
            let o = puzzle(&args);
            if o.status.code() == Some(0) {
                last = serde_json::from_str(stdout(&o).trim()).expect("status prints JSON");
                if want(&last) {
                    return last;
                }
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        panic!(
            "swarm {}: {what} did not happen; last status {last}",
            self.name
        );
    }
}

impl Drop for Swarm {
    fn drop(&mut self) {
        for p in self
            .world
            .iter_mut()
            .chain(self.others.iter_mut().map(|o| &mut o.1))
        {
            let _ = p.child.kill();
            let _ = p.child.wait();
        }
        let _ = IceConfig::for_swarm(&self.name).remove_all();
    }
}

fn mesh4_ids() -> Vec<u32> {
    crate::util::shipped("mesh4")
        .robots
        .iter()
        .map(|r| r.id.0)
        .collect()
}

/// The robot that closes the last goal pair of mesh4's plan (it is still free early on).
fn last_mover() -> u32 {
    plan_pairs().last().expect("mesh4 has pairs").1
}

fn robot(status: &Value, id: u32) -> &Value {
    status_robot(status, u64::from(id))
}

#[test]
fn a_killed_agent_is_planned_around_and_rejoins_when_restarted() {
    kill_and_restart_an_agent(Swarm::new("recover-agent", "mesh4"));
}

#[test]
fn a_killed_agent_rejoins_over_zenoh() {
    kill_and_restart_an_agent(Swarm::over_zenoh("recover-agent-zenoh", "mesh4"));
}

fn kill_and_restart_an_agent(mut swarm: Swarm) {
    let ids = mesh4_ids();
    let lost = last_mover();
    swarm.start_all(&ids);
    swarm.status_until("the run starting", |s| s["tick"].as_u64() > Some(50));
    swarm.kill(&format!("agent {lost}"));

    // The coordinator drops the robot, re-plans without it, and the rest couple.
    let reduced = swarm.status_until("the goal without the lost robot forming", |s| {
        s["formed_without_left_out"] == Value::Bool(true)
    });
    check_reduced(&reduced, &[lost], 2, "an L of three: two pairs");
    let rest: Vec<u32> = ids.iter().copied().filter(|&id| id != lost).collect();
    for &id in &rest {
        assert!(robot(&reduced, id)["assembly"].is_u64(), "{reduced}");
        assert_eq!(
            robot(&reduced, id)["assembly"],
            robot(&reduced, rest[0])["assembly"],
            "the other three are one assembly: {reduced}"
        );
    }

    // The same id again: it rejoins and the whole goal forms.
    swarm.start(
        &format!("agent {lost}"),
        "agent",
        &["--id", &lost.to_string()],
    );
    let report = swarm.world_report();
    let summary = &report["summary"];
    assert_eq!(summary["formed"], Value::Bool(true), "{report}");
    assert_eq!(summary["pairs_formed"].as_u64(), Some(3));
    assert_eq!(report["left_out"], serde_json::json!([]));
    assert_eq!(summary["coupling_breaks"].as_u64(), Some(0));
}

/// The coordinator's status once it has re-planned without the robots `lost`: they are not
/// alive and left out, and what is left formed its `pairs` pairs (`what`), not the whole goal.
fn check_reduced(reduced: &Value, lost: &[u32], pairs: u64, what: &str) {
    for &id in lost {
        assert_eq!(robot(reduced, id)["alive"], Value::Bool(false), "{reduced}");
    }
    assert_eq!(reduced["left_out"], serde_json::json!(lost));
    assert_eq!(reduced["formed"], Value::Bool(false), "not the whole goal");
    assert_eq!(
        (
            reduced["pairs_formed"].as_u64(),
            reduced["pairs_goal"].as_u64()
        ),
        (Some(pairs), Some(pairs)),
        "{what}"
    );
}

/// mesh4's plan as (a, b) robot pairs, the root's first.
fn plan_pairs() -> Vec<(u32, u32)> {
    let o = puzzle(&[
        "plan",
        "--json",
        &scenario_path("mesh4").display().to_string(),
    ]);
    let v: Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let robot = |end: &Value| end["robot"].as_u64().unwrap() as u32;
    v["pairs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (robot(&p["a"]), robot(&p["b"])))
        .collect()
}

/// In real time, the agents of robot 3 (the goal's root) and robot 4 are killed: the goal is
/// re-grown from another root and robots 1 and 2 couple under it. That coupling is none of the
/// full plan's pairs, so when the two agents come back the coordinator has robots 1 and 2 let go
/// and back off, and the whole goal forms.
#[test]
fn the_goal_forms_after_the_agents_holding_its_root_come_back() {
    let pairs = plan_pairs();
    assert_eq!(pairs[0].0, 3, "robot 3 is mesh4's root: {pairs:?}");
    assert!(
        !pairs.iter().any(|&(a, b)| (a.min(b), a.max(b)) == (1, 2)),
        "1-2 is none of the full plan's pairs: {pairs:?}"
    );
    let ids = mesh4_ids();
    let lost = [3, 4];
    let mut swarm = Swarm::new("recover-root", "mesh4").in_real_time();
    swarm.start_all(&ids);
    swarm.status_until("the run starting", |s| s["tick"].as_u64() > Some(50));
    for id in lost {
        swarm.kill(&format!("agent {id}"));
    }

    // Re-planned without both: robots 1 and 2, one pair, one assembly.
    let reduced = swarm.status_until("the goal without robots 3 and 4 forming", |s| {
        s["formed_without_left_out"] == Value::Bool(true)
    });
    check_reduced(&reduced, &lost, 1, "two robots: one pair");
    assert!(robot(&reduced, 1)["assembly"].is_u64(), "{reduced}");
    assert_eq!(
        robot(&reduced, 1)["assembly"],
        robot(&reduced, 2)["assembly"],
        "robots 1 and 2 coupled: {reduced}"
    );

    // Both come back: 1-2 is let go and the full plan's three pairs form.
    for id in lost {
        swarm.start(&format!("agent {id}"), "agent", &["--id", &id.to_string()]);
    }
    let report = swarm.world_report();
    let summary = &report["summary"];
    assert_eq!(summary["formed"], Value::Bool(true), "{report}");
    assert_eq!(summary["pairs_formed"].as_u64(), Some(3));
    assert_eq!(report["left_out"], serde_json::json!([]));
    assert!(
        summary["releases"].as_u64() >= Some(1),
        "the 1-2 coupling was released: {summary}"
    );
    assert_eq!(summary["coupling_breaks"].as_u64(), Some(0), "{summary}");
    assert_eq!(summary["collisions"].as_u64(), Some(0), "{summary}");
}

#[test]
fn a_killed_coordinator_holds_the_clock_and_a_new_one_finishes() {
    let ids = mesh4_ids();
    let mut swarm = Swarm::new("recover-coordinator", "mesh4");
    swarm.start_all(&ids);
    swarm.status_until("a first pair", |s| s["pairs_formed"].as_u64() >= Some(1));
    swarm.kill("coordinator");

    // Every robot stops: the lock-step world holds its clock. At most the tick whose commands
    // were already made (free robots act on the last directive; members of an assembly send
    // zero once u* does not come) is stepped; after it the world re-sends one frame.
    let mut t = IceTransport::new(&IceConfig::for_swarm(&swarm.name)).expect("observer");
    t.subscribe(&names::world_poses(&swarm.name)).unwrap();
    let mut frames: Vec<(u64, Vec<[f64; 3]>)> = Vec::new();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(6) {
        if let Some(r) = t.recv(Duration::from_millis(100)).unwrap()
            && let Ok((h, Message::PoseFrame(PoseFrame { poses, .. }))) = decode(&r.bytes)
        {
            frames.push((h.tick, poses.iter().map(|p| p.to_array()).collect()));
        }
    }
    let mut ticks: Vec<u64> = frames.iter().map(|f| f.0).collect();
    ticks.dedup();
    assert!(
        frames.len() >= 10,
        "the world keeps asking: {} frames",
        frames.len()
    );
    assert!(
        ticks.len() <= 2,
        "no robot moves while no coordinator is alive: ticks {ticks:?}"
    );
    let held = frames.iter().filter(|f| f.0 == ticks[ticks.len() - 1]);
    assert!(held.clone().all(|f| f.1 == frames[frames.len() - 1].1));
    drop(t);

    // A new coordinator rebuilds C_conn from the poses and finishes the formation.
    swarm.start("coordinator 2", "coordinator", &[]);
    let report = swarm.world_report();
    assert_eq!(report["summary"]["formed"], Value::Bool(true), "{report}");
    assert_eq!(report["summary"]["pairs_formed"].as_u64(), Some(3));
    assert_eq!(report["summary"]["coupling_breaks"].as_u64(), Some(0));
}

#[test]
fn a_process_on_another_scenario_is_refused() {
    let ids = mesh4_ids();
    let mut swarm = Swarm::new("foreign-scenario", "mesh4");
    swarm.start_world();
    for id in &ids {
        swarm.start(&format!("agent {id}"), "agent", &["--id", &id.to_string()]);
    }
    // A coordinator started on another file: it refuses the world's frames and says why.
    let line4 = scenario_path("line4").display().to_string();
    swarm.start_on("coordinator", "coordinator", &line4, &[]);
    let o = swarm.wait_exit("coordinator");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("another scenario"), "{}", stderr(&o));
}

#[test]
fn garbage_and_stale_messages_on_the_bus_change_nothing() {
    let swarm_name = "garbage-bus";
    let _ = IceConfig::for_swarm(swarm_name).remove_all();
    let scenario = crate::util::shipped("mesh4");
    let hash = puzzleswarm::runtime::scenario_hash(&scenario);
    let expected: Value = {
        let o = puzzle(&["simulate", "--json"]);
        serde_json::from_str::<Value>(stdout(&o).trim()).unwrap()["final_poses"].clone()
    };
    let run = std::thread::spawn(move || {
        crate::util::puzzle_bounded(
            &[
                "run",
                "--lockstep",
                "--no-plot",
                "--json",
                "--swarm",
                swarm_name,
            ],
            PATIENCE,
        )
        .0
    });
    // Meanwhile: bytes that are no message, a pose frame with a NaN, and well-formed messages
    // of a tick long gone, on the topics the world, the coordinator and the agents read.
    let mut t = IceTransport::new(&IceConfig::for_swarm(swarm_name)).expect("injector");
    let old = Header {
        sender: 7,
        seq: 1,
        tick: 0,
    };
    let mut nan_poses: Vec<_> = scenario.robots.iter().map(|r| r.start).collect();
    nan_poses[1].x = f64::NAN;
    let nan_frame = encode(
        &Header { tick: 5, ..old },
        &PoseFrame {
            scenario_hash: hash,
            lockstep: true,
            poses: nan_poses,
            live: vec![true; 4],
            fallen: vec![false; 4],
        }
        .into(),
    );
    let command_topic = names::agent_command(swarm_name, scenario.robots[0].id);
    // Stale: full PWM for the tick before the newest frame, which the world has finished.
    t.subscribe(&names::world_poses(swarm_name)).unwrap();
    let mut newest_tick = 0;
    let (mut sent, mut stale_sent) = (0, 0);
    while !run.is_finished() {
        while let Ok(Some(r)) = t.recv(Duration::ZERO) {
            if let Ok((h, Message::PoseFrame(_))) = decode(&r.bytes) {
                newest_tick = newest_tick.max(h.tick);
            }
        }
        let _ = t.publish(&command_topic, b"\x00garbage\xff");
        let _ = t.publish(&names::world_poses(swarm_name), &nan_frame);
        let _ = t.publish(&names::coordinator_directive(swarm_name), b"PZ");
        sent += 3;
        if newest_tick >= 2 {
            let stale = Message::from(wire::Command {
                robot: scenario.robots[0].id,
                pwm: Pwm {
                    left: 255.0,
                    right: 255.0,
                },
            });
            let h = Header {
                tick: newest_tick - 1,
                ..old
            };
            let _ = t.publish(&command_topic, &encode(&h, &stale));
            stale_sent += 1;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(t);
    let o = run.join().expect("run thread");
    let _ = IceConfig::for_swarm(swarm_name).remove_all();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
    assert!(
        sent > 100 && stale_sent > 10,
        "the injector ran during the run ({sent} garbage, {stale_sent} stale messages)"
    );
    assert_eq!(v["formed"], Value::Bool(true));
    assert!(
        v["dropped"]["garbage"].as_u64() > Some(0) && v["dropped"]["stale"].as_u64() > Some(0),
        "the world counted what it dropped: {}",
        v["dropped"]
    );
    assert_eq!(
        v["final_poses"], expected,
        "nothing injected reached a motor: the run equals simulate bit for bit"
    );
}

#[test]
fn in_real_time_robots_stop_when_the_coordinator_dies_and_resume_with_a_new_one() {
    let ids = mesh4_ids();
    let mut swarm = Swarm::new("recover-realtime", "mesh4").in_real_time();
    swarm.start_all(&ids);
    swarm.status_until("a robot docking", |s| {
        s["robots"]
            .as_array()
            .is_some_and(|r| r.iter().any(|r| r["busy"] == Value::Bool(true)))
            && s["tick"].as_u64() > Some(100)
    });
    let mut t = IceTransport::new(&IceConfig::for_swarm(&swarm.name)).expect("observer");
    t.subscribe(&names::world_poses(&swarm.name)).unwrap();
    swarm.kill("coordinator");
    // The world's clock runs on; measured in its ticks (10 ms each), every robot has stopped
    // 200 ms after the kill: the agents stop their robots after 100 ms without a directive.
    let mut frames: Vec<(u64, Vec<[f64; 3]>)> = Vec::new();
    let start = Instant::now();
    while frames.last().is_none_or(|f| f.0 < frames[0].0 + 60) && start.elapsed() < PATIENCE {
        if let Some(r) = t.recv(Duration::from_millis(100)).unwrap()
            && let Ok((h, Message::PoseFrame(PoseFrame { poses, .. }))) = decode(&r.bytes)
        {
            frames.push((h.tick, poses.iter().map(|p| p.to_array()).collect()));
        }
    }
    drop(t);
    let first = frames[0].0;
    let after: Vec<_> = frames.iter().filter(|f| f.0 >= first + 20).collect();
    assert!(
        after.len() >= 10,
        "the world kept its clock: {} frames",
        frames.len()
    );
    assert!(
        after.iter().all(|f| f.1 == after[0].1),
        "every robot still 200 ms after the coordinator died"
    );

    swarm.start("coordinator 2", "coordinator", &[]);
    let report = swarm.world_report();
    assert_eq!(report["summary"]["formed"], Value::Bool(true), "{report}");
    assert_eq!(report["clock"], Value::String("real-time".into()));
}

#[test]
fn processes_that_poll_before_blocking_end_as_simulate_does() {
    let ids = mesh4_ids();
    let mut swarm = Swarm::new("spinning", "mesh4");
    swarm.start_world();
    swarm.start("coordinator", "coordinator", &["--spin-us", "200"]);
    for id in &ids {
        let id = id.to_string();
        swarm.start(
            &format!("agent {id}"),
            "agent",
            &["--id", &id, "--spin-us", "200"],
        );
    }
    let report = swarm.world_report();
    let expected: Value = {
        let o = puzzle(&["simulate", "--json"]);
        serde_json::from_str::<Value>(stdout(&o).trim()).unwrap()["final_poses"].clone()
    };
    assert_eq!(report["summary"]["formed"], Value::Bool(true), "{report}");
    assert_eq!(report["summary"]["final_poses"], expected);

    // A poll longer than a tick is refused, naming the flag.
    swarm.start("agent x", "agent", &["--id", "1", "--spin-us", "20000"]);
    let o = swarm.wait_exit("agent x");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--spin-us"), "{}", stderr(&o));
}

/// The node monitors (one per iceoryx2 node, two per process) and the `/dev/shm` segments under
/// a swarm's root.
fn ice_files(swarm: &str) -> (usize, usize) {
    fn walk(dir: &std::path::Path, monitors: &mut usize) {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, monitors);
            } else if path.extension().is_some_and(|e| e == "node_monitor") {
                *monitors += 1;
            }
        }
    }
    let config = IceConfig::for_swarm(swarm);
    let mut monitors = 0;
    walk(&config.root, &mut monitors);
    let prefix = config.file_prefix().expect("prefix");
    let segments = std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .count();
    (monitors, segments)
}

/// A process killed by a signal leaves its files; `puzzle clean` removes them and never a live
/// process's, and once no process is left, nothing of the swarm stays.
#[test]
fn clean_removes_a_killed_process_s_files_and_keeps_a_live_one_s() {
    let mut swarm = Swarm::new("clean-killed", "mesh4");
    let clean = || {
        let o = puzzle(&["clean", "--swarm", "clean-killed"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        stdout(&o)
    };
    swarm.start("agent 1", "agent", &["--id", "1"]);
    swarm.start("agent 2", "agent", &["--id", "2"]);
    let start = Instant::now();
    while ice_files("clean-killed").0 < 4 {
        assert!(start.elapsed() < PATIENCE, "the agents never came up");
        std::thread::sleep(Duration::from_millis(50));
    }
    swarm.kill("agent 1");
    assert_eq!(ice_files("clean-killed").0, 4, "SIGKILL leaves the files");
    let said = clean();
    assert!(said.contains("removed 2 dead"), "{said}");
    assert_eq!(
        ice_files("clean-killed").0,
        2,
        "the live agent's nodes stay"
    );
    let mut t = IceTransport::new(&IceConfig::for_swarm("clean-killed")).expect("transport");
    assert_eq!(
        t.alive().expect("alive"),
        vec![names::alive_agent(
            "clean-killed",
            puzzle_shared::RobotId(2)
        )],
        "the live agent is still alive"
    );
    drop(t);
    swarm.kill("agent 2");
    let said = clean();
    assert!(said.contains("none alive"), "{said}");
    assert_eq!(
        ice_files("clean-killed"),
        (0, 0),
        "nothing of the swarm is left"
    );
    assert!(!IceConfig::for_swarm("clean-killed").root.exists());
}
