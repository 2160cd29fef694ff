//! Helpers shared by the integration tests.

#![allow(dead_code)]

use puzzle_shared::Scenario;
use puzzle_shared::scenario::random_starts;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Path of a shipped scenario file.
pub fn scenario_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"))
}

pub fn shipped(name: &str) -> Scenario {
    Scenario::load(&scenario_path(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// Every scenario file shipped in `scenarios/`.
pub fn shipped_names() -> Vec<String> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("scenarios/ exists")
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            e.path()
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .filter(|_| e.path().extension().is_some_and(|x| x == "toml"))
        })
        .collect();
    names.sort();
    names
}

/// A shipped scenario with seeded random non-overlapping, unaligned starts: robots scattered in a
/// 0.6 m square, at least 0.2 m apart, headings uniform.
pub fn random_variant(base: &Scenario, seed: u64) -> Scenario {
    let starts =
        random_starts(base.robots.len(), seed, 0.3, 0.2).expect("the square holds the robots");
    base.with_starts(&starts, seed)
}

/// How long any one `puzzle` command of the tests may run: a command still running after this
/// has hung (the slowest, a whole simulation in a debug build, takes well under a minute).
pub const COMMAND_PATIENCE: std::time::Duration = std::time::Duration::from_secs(300);

/// Runs the `puzzle` binary with `args` (no stdin) and returns its output; a run that outlives
/// [`COMMAND_PATIENCE`] is killed and fails the test.
pub fn puzzle(args: &[&str]) -> Output {
    puzzle_bounded(args, COMMAND_PATIENCE).0
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Writes `text` to `name` in `dir` and returns the path as a string.
pub fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write temp file");
    p.display().to_string()
}

/// Starts `puzzle` with `args`: no stdin, stdout and stderr piped for the caller to read.
pub fn spawn_puzzle<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_puzzle"))
        .args(args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("puzzle starts")
}

/// Runs `puzzle` with `args` and a watchdog: a run that outlives `limit` is killed, reaped and
/// fails the test. Returns the output and the child's pid.
pub fn puzzle_bounded(args: &[&str], limit: std::time::Duration) -> (Output, u32) {
    let child = spawn_puzzle(args);
    let pid = child.id();
    (
        bounded_output(child, &format!("puzzle {args:?}"), limit),
        pid,
    )
}

/// A child's output once it exits; a child that outlives `limit` is killed, reaped and fails
/// the test.
pub fn bounded_output(
    mut c: std::process::Child,
    label: &str,
    limit: std::time::Duration,
) -> Output {
    use std::io::Read;
    let mut out = c.stdout.take();
    let mut err = c.stderr.take();
    let reader = std::thread::spawn(move || {
        let mut o = Vec::new();
        if let Some(s) = out.as_mut() {
            let _ = s.read_to_end(&mut o);
        }
        o
    });
    let err_reader = std::thread::spawn(move || {
        let mut e = Vec::new();
        if let Some(s) = err.as_mut() {
            let _ = s.read_to_end(&mut e);
        }
        e
    });
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(s) = c.try_wait().expect("try_wait") {
            break s;
        }
        if start.elapsed() > limit {
            let _ = c.kill();
            let _ = c.wait();
            panic!("{label} still running after {limit:?}: killed");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    Output {
        status,
        stdout: reader.join().expect("stdout reader"),
        stderr: err_reader.join().expect("stderr reader"),
    }
}

/// A started process and the threads that read its stdout and stderr as they come, so that a
/// chatty process never blocks on a full pipe while nobody waits for it.
pub struct Proc {
    pub child: std::process::Child,
    out: std::thread::JoinHandle<Vec<u8>>,
    err: std::thread::JoinHandle<Vec<u8>>,
}

impl Proc {
    /// Starts `c` with no stdin and its output piped to the reading threads.
    pub fn start(mut c: Command) -> Proc {
        use std::process::Stdio;
        let mut child = c
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{c:?} does not start: {e}"));
        let drain = |mut pipe: Box<dyn std::io::Read + Send>| {
            std::thread::spawn(move || {
                let mut bytes = Vec::new();
                let _ = pipe.read_to_end(&mut bytes);
                bytes
            })
        };
        let out = drain(Box::new(child.stdout.take().expect("stdout is piped")));
        let err = drain(Box::new(child.stderr.take().expect("stderr is piped")));
        Proc { child, out, err }
    }

    /// Its output once it exits by itself; one that outlives `patience` is killed, reaped and
    /// fails the test.
    pub fn output(mut self, label: &str, patience: std::time::Duration) -> Output {
        let start = std::time::Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                break s;
            }
            if start.elapsed() > patience {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!("{label} still running after {patience:?}: killed");
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        };
        Output {
            status,
            stdout: self.out.join().expect("stdout reader"),
            stderr: self.err.join().expect("stderr reader"),
        }
    }
}

/// Robot `id`'s entry in a `puzzle status --json` object.
pub fn status_robot(status: &serde_json::Value, id: u64) -> &serde_json::Value {
    status["robots"]
        .as_array()
        .and_then(|rs| rs.iter().find(|r| r["id"].as_u64() == Some(id)))
        .unwrap_or_else(|| panic!("no robot {id} in {status}"))
}
