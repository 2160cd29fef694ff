//! The swarm as separate OS processes: `puzzle run` over iceoryx2 and over zenoh (loopback).

use crate::util::{
    bounded_output, puzzle, puzzle_bounded, scenario_path, spawn_puzzle, stderr, stdout,
};
use puzzle_transport::ice::IceConfig;
use serde_json::Value;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);

fn simulate_final_poses() -> Value {
    let o = puzzle(&["simulate", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    serde_json::from_str::<Value>(stdout(&o).trim()).unwrap()["final_poses"].clone()
}

fn check_run(transport: &str) {
    let (o, pid) = puzzle_bounded(
        &[
            "run",
            "--lockstep",
            "--no-plot",
            "--transport",
            transport,
            "--json",
        ],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
    assert_eq!(v["formed"], Value::Bool(true));
    assert_eq!(
        v["processes"].as_u64(),
        Some(6),
        "world, coordinator and four agents"
    );
    assert_eq!(v["coupling_breaks"].as_u64(), Some(0));
    assert_eq!(
        v["missed_commands"].as_u64(),
        Some(0),
        "lock-step: every agent answered every tick"
    );
    // Lock-step processes compute exactly what the in-process closed loop computes.
    assert_eq!(v["final_poses"], simulate_final_poses());
    // Nothing is left behind: no process of this swarm, no shared-memory root.
    let swarm = format!("run{pid}");
    let leftovers = std::process::Command::new("pgrep")
        .args(["-f", &format!("--swarm {swarm}")])
        .output();
    if let Ok(p) = leftovers {
        assert!(
            String::from_utf8_lossy(&p.stdout).trim().is_empty(),
            "processes of {swarm} still running"
        );
    }
    assert!(
        !IceConfig::for_swarm(&swarm).root.exists(),
        "stale iceoryx2 files of {swarm}"
    );
}

#[test]
fn run_forms_mesh4_over_iceoryx2() {
    check_run("iceoryx2");
}

#[test]
fn run_told_to_stop_stops_every_process_and_leaves_no_files() {
    let child = spawn_puzzle(&["run", "--no-plot"]);
    let pid = child.id();
    let swarm = format!("run{pid}");
    // Stopped once the swarm is up (its shared-memory root made, the robots on their way).
    let root = IceConfig::for_swarm(&swarm).root;
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while !root.exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(2));
    let sent = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(sent.success());
    let o = bounded_output(child, "puzzle run, stopped", LIMIT);
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(stderr(&o).contains("interrupted"), "{}", stderr(&o));
    let leftovers = std::process::Command::new("pgrep")
        .args(["-f", &format!("--swarm {swarm}")])
        .output()
        .expect("pgrep runs");
    assert!(
        String::from_utf8_lossy(&leftovers.stdout).trim().is_empty(),
        "processes of {swarm} still running"
    );
    assert!(!root.exists(), "stale iceoryx2 files of {swarm}");
}

#[test]
fn run_forms_mesh4_over_zenoh_on_loopback() {
    check_run("zenoh");
}

/// A goal whose pairs stall on the way (the formation experiment's 9-cell polyomino with a
/// pilot, seed 1, from crowded starts): `run --json` lists the stalls the coordinator re-planned,
/// as `simulate --json` does, and the summary line says how many.
#[test]
fn run_reports_the_stalls_of_simulate() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().display().to_string();
    let o = puzzle(&[
        "experiment",
        "formation",
        "--shapes",
        "polyomino",
        "--sizes",
        "9",
        "--seeds",
        "1",
        "--scenarios-only",
        "--out",
        &out,
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let scenario = stdout(&o).trim().to_string();
    let o = puzzle(&["simulate", &scenario, "--json"]);
    let expected: Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let stalls = expected["stalls"].as_array().expect("stalls");
    assert!(!stalls.is_empty(), "this goal stalls in simulate");
    let run = |json: bool| {
        let mut args = vec!["run", scenario.as_str(), "--lockstep", "--no-plot"];
        if json {
            args.push("--json");
        }
        let (o, _) = puzzle_bounded(&args, LIMIT);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        stdout(&o)
    };
    let v: Value = serde_json::from_str(run(true).trim()).expect("one JSON object");
    assert_eq!(v["stalls"], expected["stalls"]);
    assert_eq!(v["final_poses"], expected["final_poses"]);
    let text = run(false);
    assert!(
        text.contains(&format!("stalls           {} (last at", stalls.len())),
        "{text}"
    );
}

#[test]
fn an_agent_for_a_robot_the_scenario_lacks_is_refused() {
    let path = scenario_path("mesh4").display().to_string();
    let (o, _) = puzzle_bounded(
        &["agent", &path, "--id", "99", "--swarm", "refuse"],
        Duration::from_secs(60),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--id") && stderr(&o).contains("99"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn run_in_real_time_forms_mesh4_and_draws_it() {
    let dir = tempfile::tempdir().unwrap();
    let picture = dir.path().join("run.svg").display().to_string();
    let file = dir.path().join("run.mcap");
    let record = file.display().to_string();
    let (o, _) = puzzle_bounded(
        &["run", "--json", "--plot", &picture, "--record", &record],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
    assert_eq!(v["formed"], Value::Bool(true));
    assert_eq!(v["clock"], Value::String("real-time".into()));
    assert_eq!(v["processes"].as_u64(), Some(6));
    // Every tick's commands were timed from the frame to the world's receipt.
    let latency = &v["latency_us"];
    assert!(latency["samples"].as_u64() > Some(1000), "{latency}");
    assert!(
        latency["p50"].as_u64() <= latency["p99"].as_u64(),
        "{latency}"
    );
    // Robots that stand still rest in real time too: the directive lists them, their agents
    // are not woken and send no command (the world drives their last one again).
    let by_topic = crate::record::messages_by_topic(&file);
    let ticks = v["ticks"].as_u64().unwrap();
    let resting: u64 = by_topic["/directive"]
        .iter()
        .map(|(_, d)| d["resting"].as_array().unwrap().len() as u64)
        .sum();
    assert!(resting > 0, "no robot ever rested");
    let commands = by_topic["/command"].len() as u64;
    assert!(
        commands + resting <= 4 * (ticks + 1),
        "{commands} commands and {resting} resting robot-ticks in {ticks} ticks"
    );
    let svg = std::fs::read_to_string(&picture).expect("the picture is written");
    assert!(
        svg.starts_with("<svg") || svg.starts_with("<?xml"),
        "an SVG picture"
    );
}
