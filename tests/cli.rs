//! The `puzzle` command as a user meets it: output contracts, exit codes, bad input.

use crate::util::{puzzle, scenario_path, stderr, stdout, write};
use serde_json::Value;

fn mesh4_text() -> String {
    std::fs::read_to_string(scenario_path("mesh4")).unwrap()
}

#[test]
fn plan_json_follows_the_contract() {
    let path = scenario_path("mesh4").display().to_string();
    let o = puzzle(&["plan", &path, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
    let assignment = v["assignment"].as_array().unwrap();
    let mut robots: Vec<u64> = assignment
        .iter()
        .map(|a| a["robot"].as_u64().unwrap())
        .collect();
    let mut slots: Vec<u64> = assignment
        .iter()
        .map(|a| a["slot"].as_u64().unwrap())
        .collect();
    robots.sort();
    slots.sort();
    assert_eq!(robots, vec![1, 2, 3, 4], "robot ids as in the scenario");
    assert_eq!(slots, vec![0, 1, 2, 3], "a permutation of the goal slots");
    let pairs = v["pairs"].as_array().unwrap();
    assert_eq!(pairs.len(), 3, "a spanning tree of four slots");
    for p in pairs {
        assert!(p["a"]["point"].as_u64().unwrap() < 8 && p["b"]["point"].as_u64().unwrap() < 8);
        assert!((p["slot_distance"].as_f64().unwrap() - 0.05).abs() < 1e-9);
    }
    assert!((v["mst_weight"].as_f64().unwrap() - 0.15).abs() < 1e-9);
    assert!(v["assignment_cost"].as_f64().unwrap() > 0.0);
}

/// A plan with a pilot beyond the root says which pair is the pilot's unit (a non-pilot docks to
/// the pilot wherever it stands), in the table and the JSON; mesh4's lone pilot is the root.
#[test]
fn plan_names_the_unit_pairs_that_carry_pilots_in() {
    let unit_pairs = |name: &str| {
        let path = scenario_path(name).display().to_string();
        let o = puzzle(&["plan", &path, "--json"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
        let units: Vec<usize> = v["unit_pairs"]
            .as_array()
            .expect("unit_pairs")
            .iter()
            .map(|k| k.as_u64().expect("a pair index") as usize)
            .collect();
        (v, units, stdout(&puzzle(&["plan", &path])))
    };
    let (_, units, table) = unit_pairs("mesh4");
    assert!(units.is_empty() && !table.contains("unit"), "{table}");
    assert!(table.contains("goal: 2 × 2 mesh"), "{table}");
    // mesh3x3: two pilots, the root one and one carried in by a neighbour.
    let (v, units, table) = unit_pairs("mesh3x3");
    assert_eq!(units.len(), 1, "{v}");
    let pair = &v["pairs"][units[0]];
    let kinds = std::fs::read_to_string(scenario_path("mesh3x3")).expect("the scenario");
    let pilot = |id: u64| {
        let robot = kinds
            .split("[[robot]]")
            .nth(id as usize)
            .expect("the robot");
        robot.contains("kind = \"pilot\"")
    };
    let (a, b) = (pair["a"]["robot"].as_u64(), pair["b"]["robot"].as_u64());
    let (a, b) = (a.expect("a robot"), b.expect("a robot"));
    assert!(
        pilot(a) != pilot(b),
        "a unit is a pilot and a non-pilot: {pair}"
    );
    let line = table
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{}:", units[0])))
        .expect("the unit's line");
    assert!(
        line.contains("unit: made where the pilot stands"),
        "{table}"
    );
}

#[test]
fn simulate_json_follows_the_contract_and_exits_zero_when_formed() {
    let o = puzzle(&["simulate", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
    assert_eq!(v["formed"], Value::Bool(true));
    assert_eq!(v["pairs_formed"], v["pairs_goal"]);
    assert_eq!(v["coupling_breaks"].as_u64(), Some(0));
    assert!(v["ticks"].as_u64().unwrap() > 0 && v["sim_time_s"].as_f64().unwrap() > 0.0);
    assert!(v["collisions"].as_u64().is_some());
    let poses = v["final_poses"].as_array().unwrap();
    assert_eq!(poses.len(), 4);
    assert!(poses.iter().all(|p| p.as_array().unwrap().len() == 3));
}

#[test]
fn simulate_exits_one_when_the_time_runs_out() {
    let dir = tempfile::tempdir().unwrap();
    let text = mesh4_text().replace("time_limit_s = 300.0", "time_limit_s = 2.0");
    let path = write(dir.path(), "short.toml", &text);
    let o = puzzle(&["simulate", &path, "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(v["formed"], Value::Bool(false));
}

#[test]
fn simulate_without_json_shows_progress_and_a_summary_and_writes_pictures() {
    let dir = tempfile::tempdir().unwrap();
    for ext in ["svg", "png"] {
        let pic = dir.path().join(format!("run.{ext}"));
        let o = puzzle(&["simulate", "--plot", pic.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert!(stderr(&o).contains("pairs formed"), "progress on stderr");
        assert!(
            stdout(&o).contains("FORMED") && stdout(&o).contains("collisions"),
            "{}",
            stdout(&o)
        );
        let bytes = std::fs::read(&pic).unwrap();
        match ext {
            "svg" => assert!(String::from_utf8_lossy(&bytes).starts_with("<svg")),
            _ => assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n"),
        }
    }
}

/// Each bad scenario: exit 2, an error that names the file and the field, no panic.
#[test]
fn bad_scenarios_are_refused_with_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let ok = mesh4_text();
    let cases: Vec<(&str, String, &str)> = vec![
        ("malformed.toml", "[goal\nlayout = ".to_string(), "malformed.toml"),
        ("kind.toml", ok.replacen("kind = \"pilot\"", "kind = \"hovercraft\"", 1), "robot[2].kind"),
        ("dup.toml", ok.replacen("id = 2", "id = 1", 1), "robot[1].id"),
        ("count.toml", ok.replacen("cols = 2", "cols = 3", 1), "6 slots"),
        ("nan.toml", ok.replacen("start = [0.00, 0.20, 0.6]", "start = [nan, 0.20, 0.6]", 1), "robot[0].start"),
        ("inf.toml", ok.replacen("start = [0.00, 0.20, 0.6]", "start = [0.0, inf, 0.6]", 1), "robot[0].start"),
        ("overlap.toml", ok.replacen("start = [0.22, 0.24, -2.2]", "start = [0.01, 0.21, -2.2]", 1), "overlapping"),
        (
            "isolated.toml",
            ok.replacen("layout = \"mesh\"\nrows = 2\ncols = 2", "layout = \"poses\"\nposes = [[0.0, 0.0, 0.0], [-0.05, 0.0, 0.0], [-0.1, 0.0, 0.0], [-0.5, 0.0, 0.0]]", 1),
            "no connection pair",
        ),
        ("unknown_field.toml", ok.replacen("[world]", "[world]\ngravity = 9.81", 1), "gravity"),
        ("bad_rate.toml", ok.replacen("[world]", "[world]\ncontrol_rate_hz = -5.0", 1), "world.control_rate_hz"),
    ];
    for (name, text, expect) in cases {
        assert_ne!(text, ok, "{name}: the mutation must change the file");
        let path = write(dir.path(), name, &text);
        for cmd in ["plan", "simulate"] {
            let o = puzzle(&[cmd, &path, "--json"]);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{cmd} {name}: {err}");
            assert!(
                err.contains(name),
                "{cmd} {name}: the error names the file: {err}"
            );
            assert!(
                err.contains(expect),
                "{cmd} {name}: expected {expect:?} in: {err}"
            );
            assert!(!err.contains("panicked"), "{cmd} {name}: {err}");
            assert!(stdout(&o).is_empty(), "{cmd} {name}: no partial output");
        }
    }
}

#[test]
fn missing_file_bad_flag_and_bad_picture_name_exit_two() {
    let o = puzzle(&["simulate", "/nonexistent/scenario.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/scenario.toml"));
    let o = puzzle(&["simulate", "--no-such-flag"]);
    assert_eq!(o.status.code(), Some(2));
    let o = puzzle(&["simulate", "--plot", "picture.gif"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--plot"), "{}", stderr(&o));
}

#[test]
fn generate_prints_a_scenario_that_plans() {
    let dir = tempfile::tempdir().unwrap();
    let o = puzzle(&[
        "generate", "--rows", "3", "--cols", "4", "--pilots", "2", "--seed", "9",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let path = write(dir.path(), "m12.toml", &stdout(&o));
    let plan = puzzle(&["plan", &path, "--json"]);
    assert_eq!(plan.status.code(), Some(0), "{}", stderr(&plan));
    let v: Value = serde_json::from_str(stdout(&plan).trim()).unwrap();
    assert_eq!(v["assignment"].as_array().unwrap().len(), 12);
    assert_eq!(v["pairs"].as_array().unwrap().len(), 11);
    let again = puzzle(&[
        "generate", "--rows", "3", "--cols", "4", "--pilots", "2", "--seed", "9",
    ]);
    assert_eq!(stdout(&again), stdout(&o), "the same seed, the same file");
    for bad in [
        vec!["generate", "--pilots", "5"],
        vec!["generate", "--rows", "0"],
        vec!["generate", "--rate", "0"],
    ] {
        let o = puzzle(&bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        assert!(stderr(&o).contains(bad[1]), "{bad:?}: {}", stderr(&o));
    }
}

#[test]
fn status_without_a_swarm_says_so() {
    let o = puzzle(&["status", "--swarm", "nobody-here", "--wait", "0.3"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("no coordinator answered on swarm nobody-here"),
        "{}",
        stderr(&o)
    );
    let _ = puzzle_transport::ice::IceConfig::for_swarm("nobody-here").remove_all();
}

#[test]
fn bench_spins_on_both_sides_when_asked_and_refuses_a_long_spin() {
    let (o, _) = crate::util::puzzle_bounded(
        &[
            "bench",
            "--transport",
            "iceoryx2",
            "--round-trips",
            "30",
            "--spin-us",
            "50",
            "--json",
        ],
        std::time::Duration::from_secs(120),
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON array");
    let r = &v[0];
    assert_eq!(r["transport"], "iceoryx2");
    assert_eq!(r["spin_us"].as_u64(), Some(50), "{r}");
    assert_eq!(r["lost"].as_u64(), Some(0), "{r}");
    assert_eq!(r["round_trip_us"]["samples"].as_u64(), Some(30), "{r}");

    let (o, _) = crate::util::puzzle_bounded(
        &["bench", "--spin-us", "200000"],
        std::time::Duration::from_secs(60),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--spin-us"), "{}", stderr(&o));
}

#[test]
fn bench_transport_completes_every_round_trip_on_each_backend() {
    let (o, _) = crate::util::puzzle_bounded(
        &["bench", "--round-trips", "50", "--robots", "9", "--json"],
        std::time::Duration::from_secs(120),
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON array");
    let names: Vec<&str> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["transport"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["memory", "iceoryx2", "zenoh"]);
    for r in v.as_array().unwrap() {
        assert_eq!(r["lost"].as_u64(), Some(0), "{r}");
        assert_eq!(r["round_trip_us"]["samples"].as_u64(), Some(50), "{r}");
        assert_eq!(r["spin_us"].as_u64(), Some(0), "{r}");
        assert!(r["messages_per_s"].as_f64() > Some(0.0), "{r}");
        // A pose frame of nine robots: header, hash, flag, 9 poses, 9 liveness and 9 fallen
        // bytes.
        assert_eq!(
            r["frame_bytes"].as_u64(),
            Some(24 + 8 + 1 + 4 + 9 * 24 + 4 + 9 + 4 + 9),
            "{r}"
        );
    }
}

/// A bridge, an agent or a coordinator given what cannot work: exit 2 and a message naming the
/// flag, before anything opens.
#[test]
fn a_bridge_agent_or_coordinator_with_bad_flags_is_refused_naming_the_flag() {
    let mesh4 = scenario_path("mesh4").display().to_string();
    for (args, flag) in [
        (vec!["bridge", "--listen", "not an endpoint"], "--listen"),
        (vec!["bridge", "--discovery-ms", "0"], "--discovery-ms"),
        (vec!["bridge", "--swarm", "a/b"], "--swarm"),
        (
            vec!["agent", &mesh4, "--id", "1", "--host-name", "a/b"],
            "--host-name",
        ),
        (
            vec![
                "coordinator",
                &mesh4,
                "--stalls",
                "/no/such/dir/stalls.json",
            ],
            "--stalls /no/such/dir/stalls.json",
        ),
    ] {
        let o = puzzle(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(flag), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{args:?}: {}", stderr(&o));
    }
}
