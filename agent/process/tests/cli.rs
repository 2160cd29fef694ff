//! The lean `puzzle-agent` binary refuses bad input as `puzzle agent` does: exit 2 with a message
//! naming what is wrong.

use std::process::{Command, Output};

fn agent(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_puzzle-agent"))
        .args(args)
        .output()
        .expect("puzzle-agent runs")
}

fn mesh4() -> String {
    format!("{}/../../scenarios/mesh4.toml", env!("CARGO_MANIFEST_DIR"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn a_robot_the_scenario_lacks_is_refused() {
    let o = agent(&[&mesh4(), "--id", "99", "--swarm", "lean-refuse"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--id") && stderr(&o).contains("99"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_missing_file_a_bad_flag_and_a_bad_swarm_exit_two() {
    let o = agent(&["/nonexistent/scenario.toml", "--id", "1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("/nonexistent/scenario.toml"),
        "{}",
        stderr(&o)
    );
    let o = agent(&[&mesh4(), "--id", "1", "--no-such-flag"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = agent(&[&mesh4(), "--id", "1", "--swarm", "no spaces"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--swarm"), "{}", stderr(&o));
    let o = agent(&[&mesh4(), "--id", "1", "--spin-us", "20000"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--spin-us"), "{}", stderr(&o));
}

#[test]
fn help_exits_zero() {
    let o = agent(&["--help"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("--id"));
}
