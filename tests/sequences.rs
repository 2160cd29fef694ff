//! Behaviour sequences: the shipped combined sequence end to end in `simulate` and as separate
//! processes (lock-step: the same run bit for bit), each step's completion test (done, failed,
//! out of time), a decouple that leaves nothing latched, bad sequences refused, and the gap
//! experiment's files.

use crate::util::{puzzle, scenario_path, stderr, stdout, write};
use serde_json::Value;

fn sequence4_text() -> String {
    std::fs::read_to_string(scenario_path("sequence4")).expect("sequence4.toml")
}

fn simulate_json(path: &str) -> (Option<i32>, Value, String) {
    let o = puzzle(&["simulate", path, "--json"]);
    let v = serde_json::from_str(stdout(&o).trim()).unwrap_or(Value::Null);
    (o.status.code(), v, stderr(&o))
}

fn outcomes(v: &Value) -> Vec<(String, String)> {
    v["steps"]
        .as_array()
        .expect("steps")
        .iter()
        .map(|s| {
            (
                s["step"].as_str().unwrap().to_string(),
                s["outcome"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

fn pair(a: &str, b: &str) -> (String, String) {
    (a.to_string(), b.to_string())
}

#[test]
fn sequence4_forms_crosses_decouples_and_goes_with_nothing_left_latched() {
    let path = scenario_path("sequence4").display().to_string();
    let (code, v, err) = simulate_json(&path);
    assert_eq!(code, Some(0), "{err}\n{v}");
    assert_eq!(v["completed"], Value::Bool(true), "{v}");
    assert_eq!(
        outcomes(&v),
        vec![
            pair("form", "done"),
            pair("cross", "done"),
            pair("decouple", "done"),
            pair("go", "done")
        ]
    );
    assert_eq!(v["falls"].as_u64(), Some(0));
    assert_eq!(
        v["coupling_breaks"].as_u64(),
        Some(0),
        "a release is not a break"
    );
    assert!(
        v["releases"].as_u64().unwrap() >= 3,
        "the mesh's pairs were released: {v}"
    );
    assert_eq!(
        v["latched_pairs"].as_u64(),
        Some(0),
        "nothing latched at the end"
    );
    // Every robot ends on the far platform (x ≥ 0.44 m), near its own goal.
    let goals = [[0.75, 0.45], [1.05, 0.40], [1.15, 0.10], [0.75, -0.25]];
    for (p, g) in v["final_poses"].as_array().unwrap().iter().zip(goals) {
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        assert!(x > 0.44, "{p} is not on the far platform");
        assert!(
            ((x - g[0]).powi(2) + (y - g[1]).powi(2)).sqrt() < 0.03,
            "{p} vs {g:?}"
        );
    }
    // The human-readable summary lists every step.
    let o = puzzle(&["simulate", &path]);
    let text = stdout(&o);
    assert!(text.contains("SEQUENCE DONE"), "{text}");
    for step in ["form", "cross", "decouple", "go"] {
        assert!(text.contains(step), "{text}");
    }
}

#[test]
fn a_drive_step_brings_the_assembly_to_its_target() {
    let dir = tempfile::tempdir().unwrap();
    let mesh4 = std::fs::read_to_string(scenario_path("mesh4")).unwrap();
    let text = format!(
        "{mesh4}\n[[step]]\ndo = \"form\"\n\n[[step]]\ndo = \"drive\"\nto = [0.35, 0.15]\ntime_limit_s = 30.0\n"
    );
    let path = write(dir.path(), "drive.toml", &text);
    let (code, v, err) = simulate_json(&path);
    assert_eq!(code, Some(0), "{err}\n{v}");
    assert_eq!(
        outcomes(&v),
        vec![pair("form", "done"), pair("drive", "done")]
    );
    let poses = v["final_poses"].as_array().unwrap();
    let (cx, cy) = poses.iter().fold((0.0, 0.0), |(x, y), p| {
        (
            x + p[0].as_f64().unwrap() / 4.0,
            y + p[1].as_f64().unwrap() / 4.0,
        )
    });
    // Within 2 cm, or passing within 4 cm (an assembly turns on a wide circle).
    assert!(
        ((cx - 0.35f64).powi(2) + (cy - 0.15f64).powi(2)).sqrt() < 0.04,
        "centre ({cx}, {cy})"
    );
    assert_eq!(
        v["coupling_breaks"].as_u64(),
        Some(0),
        "the pairs were kept"
    );
    assert_eq!(
        v["latched_pairs"].as_u64(),
        Some(8),
        "a 2×2 mesh keeps its eight pairs latched"
    );
}

#[test]
fn a_cross_that_stops_short_of_the_far_platform_fails_and_the_rest_does_not_run() {
    let dir = tempfile::tempdir().unwrap();
    // The target just past the gap: the centre reaches it with the back robots still over it.
    let text = sequence4_text().replace("to = [0.80, 0.14]", "to = [0.45, 0.14]");
    let path = write(dir.path(), "short.toml", &text);
    let (code, v, err) = simulate_json(&path);
    assert_eq!(code, Some(1), "{err}\n{v}");
    assert_eq!(v["completed"], Value::Bool(false));
    assert_eq!(
        outcomes(&v),
        vec![pair("form", "done"), pair("cross", "failed")]
    );
    assert!(!v["steps"][1]["note"].as_str().unwrap().is_empty());
}

#[test]
fn a_step_out_of_time_is_reported_and_ends_the_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let text = sequence4_text().replace(
        "do = \"decouple\"\ntime_limit_s = 20.0",
        "do = \"decouple\"\ntime_limit_s = 0.05",
    );
    let path = write(dir.path(), "hurry.toml", &text);
    let (code, v, err) = simulate_json(&path);
    assert_eq!(code, Some(1), "{err}\n{v}");
    assert_eq!(
        outcomes(&v),
        vec![
            pair("form", "done"),
            pair("cross", "done"),
            pair("decouple", "timed_out")
        ]
    );
}

#[test]
fn bad_sequences_and_terrain_are_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            sequence4_text().replace("do = \"go\"", "do = \"jump\""),
            "step[3].do: unknown step \"jump\"",
        ),
        (
            sequence4_text().replace("to = [0.80, 0.14]", "to = [0.42, 0.14]"),
            "step[1].to: (0.42, 0.14) is not on a world.platform",
        ),
        (
            sequence4_text().replace("start = [0.00, 0.20, 0.6]", "start = [0.42, 0.20, 0.6]"),
            "robot[0].start: robot 1 starts over a gap",
        ),
        (
            sequence4_text().replace("x = [0.44, 1.4]", "x = [0.30, 1.4]"),
            "world.platform[1]: overlaps world.platform[0]",
        ),
        (
            sequence4_text().replace("[[step]]\ndo = \"form\"\ntime_limit_s = 300.0\n", ""),
            "step[0].do: \"cross\" needs the assembly",
        ),
        (
            sequence4_text().replace("[[step]]\ndo = \"decouple\"\ntime_limit_s = 20.0\n", ""),
            "\"go\" moves robots one by one",
        ),
    ];
    for (k, (text, want)) in cases.iter().enumerate() {
        let path = write(dir.path(), &format!("bad{k}.toml"), text);
        let o = puzzle(&["simulate", &path]);
        assert_eq!(o.status.code(), Some(2), "case {k}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "case {k}: {}", stderr(&o));
    }
}

#[test]
fn sequence4_as_separate_processes_in_lock_step_is_the_closed_loop() {
    let path = scenario_path("sequence4").display().to_string();
    let (_, simulated, _) = simulate_json(&path);
    let (o, _) = crate::util::puzzle_bounded(
        &["run", &path, "--lockstep", "--json", "--no-plot"],
        crate::util::COMMAND_PATIENCE,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
    assert_eq!(v["processes"].as_u64(), Some(6));
    assert_eq!(v["completed"], Value::Bool(true), "{v}");
    assert_eq!(
        v["steps"], simulated["steps"],
        "the same steps at the same ticks"
    );
    assert_eq!(v["final_poses"], simulated["final_poses"], "bit for bit");
    assert_eq!(v["releases"], simulated["releases"]);
    assert_eq!(v["latched_pairs"].as_u64(), Some(0));
}

/// `puzzle experiment gap ARGS --json --out OUT`, which must succeed: its JSON rows.
fn gap_rows(out: &std::path::Path, args: &[&str]) -> Value {
    let out = out.display().to_string();
    let mut all = vec!["experiment", "gap"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--json", "--out", &out]);
    let o = puzzle(&all);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    serde_json::from_str(stdout(&o).trim()).expect("JSON rows")
}

#[test]
fn the_gap_experiment_writes_its_table_and_figure_and_repeats_from_its_seed() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let out = dir.path().join(name);
        let args = [
            "--trials",
            "2",
            "--robots",
            "1,2,4",
            "--gaps-mm",
            "10:40:10",
            "--seed",
            "5",
        ];
        let rows = gap_rows(&out, &args);
        (out, rows)
    };
    let (a, rows) = run("a");
    // line and mesh × (1 robot: none, front; 2 and 4: all four placements) = 2 × 10 rows.
    assert_eq!(rows.as_array().unwrap().len(), 20, "{rows}");
    let trials = std::fs::read_to_string(a.join("trials.csv")).unwrap();
    assert_eq!(
        trials.lines().count(),
        1 + 20 * 4 * 2,
        "header + configs × gaps × trials"
    );
    assert!(trials.starts_with("layout,robots,pilots,gap_mm,trial,seed,crossed,fell"));
    let svg = std::fs::read_to_string(a.join("fig7.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("(d) mesh"), "{svg}");
    let max = std::fs::read_to_string(a.join("max_gap.csv")).unwrap();
    assert_eq!(max.lines().count(), 21);
    // Every trial's gap is crossed by all robots or not; a lone non-pilot never gets up the
    // 6 mm step, and a gap longer than every robot's reach is crossed by none.
    for row in rows.as_array().unwrap() {
        let mean = row["mean_mm"].as_f64().unwrap();
        assert!((0.0..=40.0).contains(&mean), "{row}");
        if row["robots"] == 1 && row["pilots"] == "none" {
            assert_eq!(mean, 0.0, "{row}");
        }
    }
    let (b, rows_again) = run("b");
    assert_eq!(rows, rows_again, "same seed, same result");
    assert_eq!(
        trials,
        std::fs::read_to_string(b.join("trials.csv")).unwrap()
    );
    // Bad ranges are bad input.
    let o = puzzle(&[
        "experiment",
        "gap",
        "--gaps-mm",
        "40:10:5",
        "--out",
        &dir.path().display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--gaps-mm"), "{}", stderr(&o));
}

#[test]
fn the_physical_gap_experiment_bisects_each_trial_and_repeats_from_its_seed() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let out = dir.path().join(name);
        let args = [
            "--physics",
            "--trials",
            "2",
            "--robots",
            "1",
            "--layouts",
            "line",
            "--gaps-mm",
            "10:40:10",
        ];
        let rows = gap_rows(&out, &args);
        (
            std::fs::read_to_string(out.join("trials.csv")).unwrap(),
            rows,
        )
    };
    let (trials, rows) = run("a");
    // One robot: no pilot and a front pilot; a bisection over 4 gaps tries at most 3 of them.
    let rows = rows.as_array().unwrap().clone();
    assert_eq!(rows.len(), 2, "{rows:?}");
    let runs = trials.lines().count() - 1;
    assert!((2 * 2..=2 * 2 * 3).contains(&runs), "{trials}");
    // A lone non-pilot's caster meets the 6 mm step face; a lone pilot climbs onto it.
    assert_eq!(rows[0]["pilots"], "none");
    assert_eq!(rows[0]["max_mm"].as_f64(), Some(0.0), "{:?}", rows[0]);
    assert!(rows[1]["min_mm"].as_f64().unwrap() >= 10.0, "{:?}", rows[1]);
    let (again, _) = run("b");
    assert_eq!(trials, again, "same seed, same trials");
    // The holding limit, the play and the solver's iterations are physical parameters: only
    // with --physics, and in range.
    for args in [
        &["--hold-moment", "0.05"][..],
        &["--physics", "--hold-moment", "-1"][..],
        &["--physics", "--trials", "0"][..],
        &["--play-deg", "1"][..],
        &["--physics", "--play-deg", "-1"][..],
        &["--physics", "--play-deg", "90"][..],
        &["--solver-iterations", "4"][..],
        &["--physics", "--solver-iterations", "0"][..],
    ] {
        let mut all = vec!["experiment", "gap", "--robots", "1"];
        all.extend_from_slice(args);
        let out = dir.path().join("bad").display().to_string();
        all.extend_from_slice(&["--out", &out]);
        let o = puzzle(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn the_formation_experiment_writes_every_run_and_repeats_from_its_seed() {
    let dir = tempfile::tempdir().unwrap();
    // The sweep of these tests into `name`, with `last` as its last flag; its stdout.
    let sweep = |name: &str, last: &str| {
        let out = dir.path().join(name);
        let o = puzzle(&[
            "experiment",
            "formation",
            "--shapes",
            "line,mesh",
            "--sizes",
            "2,4",
            "--seeds",
            "1",
            "--pilot-every",
            "0",
            "--out",
            &out.display().to_string(),
            last,
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        (out, stdout(&o))
    };
    let run = |name: &str| {
        let (out, text) = sweep(name, "--json");
        let rows: Value = serde_json::from_str(text.trim()).expect("JSON rows");
        (out, rows)
    };
    let (a, rows) = run("a");
    assert_eq!(rows.as_array().unwrap().len(), 4, "{rows}");
    let csv = std::fs::read_to_string(a.join("runs.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 4,
        "header + one row per run:\n{csv}"
    );
    assert!(csv.starts_with("scenario,shape,robots,seed,pilots,success"));
    // Every run's scenario is written, and reads back as a scenario that plans.
    for line in csv.lines().skip(1) {
        let name = line.split(',').next().unwrap();
        let path = a.join("scenarios").join(format!("{name}.toml"));
        let o = puzzle(&["plan", &path.display().to_string()]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
    }
    let svg = std::fs::read_to_string(a.join("formation.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("success rate"),
        "{svg}"
    );
    assert!(
        std::fs::read_to_string(a.join("table.md"))
            .unwrap()
            .contains("| line | 2 |")
    );
    let (_, again) = run("b");
    assert_eq!(rows, again, "same seeds, same result");
    // --scenarios-only writes the same scenario files, prints their paths and runs none.
    let (only, listed) = sweep("only", "--scenarios-only");
    let printed: Vec<&str> = listed.lines().map(str::trim).collect();
    assert_eq!(printed.len(), 4, "one path per run:\n{listed}");
    for path in printed {
        let path = std::path::Path::new(path);
        let name = path.file_name().unwrap();
        assert_eq!(
            std::fs::read_to_string(path).unwrap(),
            std::fs::read_to_string(a.join("scenarios").join(name)).unwrap(),
            "{}",
            path.display()
        );
    }
    assert!(!only.join("runs.csv").exists(), "nothing was run");
    // Bad input names the flag, exit 2.
    let o = puzzle(&[
        "experiment",
        "formation",
        "--sizes",
        "1",
        "--out",
        &dir.path().display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--sizes"), "{}", stderr(&o));
}
