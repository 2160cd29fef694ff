//! `puzzle calibrate` against `puzzle emulate`, both real processes: the fit must give back
//! the motor model the emulated robot runs on (its scenario profile), and bad input must end
//! with 2 and a message naming what is wrong, the robot braked.

use crate::hardware::{PATIENCE, Running, SwarmFiles, free_udp_port, hardware_file};
use crate::util::{puzzle_bounded, scenario_path, stderr, stdout};
use puzzle_shared::Scenario;

/// mesh4 with its robots far apart, so that robot 1 can drive its holds without meeting one.
fn spread_mesh4(dir: &std::path::Path) -> String {
    let text = std::fs::read_to_string(scenario_path("mesh4"))
        .expect("mesh4")
        .replace("[0.00, 0.20, 0.6]", "[0.0, 0.0, 0.6]")
        .replace("[0.22, 0.24, -2.2]", "[2.0, 0.0, -2.2]")
        .replace("[0.12, 0.02, 0.3]", "[0.0, 2.0, 0.3]")
        .replace("[-0.12, -0.04, 1.9]", "[-2.0, 0.0, 1.9]");
    let p = dir.join("mesh4-spread.toml");
    std::fs::write(&p, text).expect("write the scenario");
    p.display().to_string()
}

/// `puzzle emulate` of `scenario` on `hw` in a swarm of this test's own (its files go with
/// the second value), with `more` flags.
fn emulate(scenario: &str, hw: &str, swarm: &str, more: &[&str]) -> (Running, SwarmFiles) {
    let swarm = format!("{swarm}{}", std::process::id());
    let mut args = vec!["emulate", scenario, "--hardware", hw, "--swarm", &swarm];
    args.extend_from_slice(more);
    (Running::start(&args), SwarmFiles(swarm.clone()))
}

/// The number after `name = ` in the calibration's snippet.
fn field(out: &str, name: &str) -> f64 {
    out.lines()
        .find_map(|l| l.strip_prefix(&format!("{name} = ")))
        .unwrap_or_else(|| panic!("no {name} in {out}"))
        .trim()
        .parse()
        .unwrap_or_else(|e| panic!("{name}: {e} in {out}"))
}

#[test]
fn calibrate_recovers_the_emulated_robots_motor_model() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = spread_mesh4(dir.path());
    let hw = hardware_file(dir.path(), 140);
    let record = dir.path().join("timeline.jsonl");
    let (emulator, _files) = emulate(
        &scenario,
        &hw,
        "calib",
        &["--record", &record.display().to_string()],
    );
    let (o, _) = puzzle_bounded(
        &[
            "calibrate",
            &hw,
            "--robot",
            "1",
            "--grid",
            "40,100,140",
            "--hold",
            "1.2",
            "--brake",
            "0.3",
        ],
        PATIENCE,
    );
    emulator.terminate("puzzle emulate");
    let (out, err) = (stdout(&o), stderr(&o));
    assert_eq!(o.status.code(), Some(0), "{err}");
    eprintln!("{err}{out}");
    assert_eq!(err.matches("hold ").count(), 18, "one line per hold: {err}");
    let s = Scenario::load(std::path::Path::new(&scenario)).expect("the scenario loads");
    let profile = s.profile(0);
    let (k_v, k_omega) = (field(&out, "k_v"), field(&out, "k_omega"));
    eprintln!(
        "k_v {k_v} (emulated {}), k_omega {k_omega} (emulated {})",
        profile.k_v, profile.k_omega
    );
    assert!(
        (k_v / profile.k_v - 1.0).abs() < 0.05,
        "k_v {k_v} vs {}",
        profile.k_v
    );
    assert!(
        (k_omega / profile.k_omega - 1.0).abs() < 0.05,
        "k_omega {k_omega} vs {}",
        profile.k_omega
    );
    // The grid brackets the dead band: 40 moves nothing, 100 does.
    let m_min = field(&out, "m_min");
    assert!(m_min >= profile.m_min && m_min <= 100.0, "m_min {m_min}");
    assert!(out.contains("M_min = 100 (above 40"), "{out}");
    // What reached robot 1's motors last was the brake, and it drove before that.
    let applied: Vec<(i64, i64)> = std::fs::read_to_string(&record)
        .expect("the emulator wrote its timeline")
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("a JSON line"))
        .filter(|v| v["robot"] == 1)
        .filter_map(|v| v["left"].as_i64().zip(v["right"].as_i64()))
        .collect();
    assert!(
        applied.contains(&(140, 100)),
        "the hold 140,100 reached the robot"
    );
    assert_eq!(applied.last(), Some(&(0, 0)), "robot 1 was left driving");
}

#[test]
fn calibrate_refuses_bad_input_naming_what_and_where() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = spread_mesh4(dir.path());
    let hw = hardware_file(dir.path(), 150);
    let run = |args: &[&str]| {
        let mut all = vec!["calibrate", hw.as_str()];
        all.extend_from_slice(args);
        let (o, _) = puzzle_bounded(&all, PATIENCE);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{e}");
        e
    };
    let e = run(&["--robot", "9"]);
    assert!(
        e.contains(&hw) && e.contains("no [[robot]] with id 9") && e.contains("1, 2, 3, 4"),
        "{e}"
    );
    let e = run(&["--robot", "1", "--grid", "0,300"]);
    assert!(e.contains("--grid") && e.contains("300"), "{e}");
    // Nothing emulated: the robot never connects.
    let e = run(&["--robot", "2", "--patience", "1"]);
    assert!(
        e.contains("robot 2 (127.0.0.152) did not connect") && e.contains(&hw),
        "{e}"
    );
    // The robots connect, but the emulated tracker streams to another port: silent.
    let elsewhere = dir.path().join("elsewhere.toml");
    let text = std::fs::read_to_string(&hw).unwrap();
    let listen = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("listen = \"127.0.0.1:"))
        .and_then(|l| l.split('"').next())
        .expect("the tracker's port")
        .to_string();
    std::fs::write(
        &elsewhere,
        text.replacen(&listen, &free_udp_port().to_string(), 1),
    )
    .unwrap();
    let (emulator, _files) = emulate(&scenario, &elsewhere.display().to_string(), "calibbad", &[]);
    let e = run(&["--robot", "1", "--patience", "2"]);
    emulator.terminate("puzzle emulate");
    assert!(
        e.contains("tracker is silent")
            && e.contains("tracker.listen")
            && e.contains("rigid body 1"),
        "{e}"
    );
}
