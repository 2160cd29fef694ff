//! Real robots, emulated: `puzzle emulate` stands in for the PuzzleBots (TCP clients speaking
//! the firmware's protocol from 127.0.0.x) and the tracker (NatNet over UDP), and the swarm
//! runs on them with real processes. What reached the motors is judged on the emulator's
//! timeline, in its own clock: every PWM each robot applied, the losses it staged and the
//! emergency stop as it saw it.

use crate::util::{bounded_output, puzzle_bounded, scenario_path, spawn_puzzle, stderr, stdout};
use puzzle_transport::ice::IceConfig;
use serde_json::Value;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// Every wait here ends by then: longer means hung.
pub(crate) const PATIENCE: Duration = Duration::from_secs(240);

pub(crate) fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

pub(crate) fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// The shipped hardware file of mesh4 with ports of this test's own and robots at
/// 127.0.0.<first>.. (so tests running at once do not meet).
pub(crate) fn hardware_file(dir: &std::path::Path, first: u8) -> String {
    let text = std::fs::read_to_string(
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/hardware/mesh4.toml"),
    )
    .expect("shipped hardware file")
    .replace("127.0.0.1:1511", &format!("127.0.0.1:{}", free_udp_port()))
    .replace("127.0.0.1:8080", &format!("127.0.0.1:{}", free_tcp_port()));
    let text = (1..=4u8).fold(text, |t, k| {
        t.replace(&format!("127.0.0.10{k}"), &format!("127.0.0.{}", first + k))
    });
    let p = dir.join("hw.toml");
    std::fs::write(&p, text).expect("write the hardware file");
    p.display().to_string()
}

/// A running `puzzle` process, killed and reaped if the test ends first.
pub(crate) struct Running(Option<Child>);

impl Running {
    pub(crate) fn start(args: &[&str]) -> Self {
        Self(Some(spawn_puzzle(args)))
    }

    /// SIGTERM (the emulator flushes its timeline and reports), then its output.
    pub(crate) fn terminate(mut self, label: &str) -> std::process::Output {
        let c = self.0.take().expect("running");
        let _ = Command::new("kill")
            .args(["-TERM", &c.id().to_string()])
            .status();
        bounded_output(c, label, PATIENCE)
    }

    fn wait(mut self, label: &str) -> std::process::Output {
        bounded_output(self.0.take().expect("running"), label, PATIENCE)
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The swarm's iceoryx2 files go however the test ends.
pub(crate) struct SwarmFiles(pub(crate) String);

impl Drop for SwarmFiles {
    fn drop(&mut self) {
        let _ = IceConfig::for_swarm(&self.0).remove_all();
    }
}

/// One applied PWM or event of the emulator's timeline.
#[derive(Debug, Clone)]
struct Entry {
    t_us: u64,
    robot: Option<u64>,
    pwm: Option<(i64, i64)>,
    event: Option<String>,
}

fn timeline(path: &std::path::Path) -> Vec<Entry> {
    std::fs::read_to_string(path)
        .expect("the emulator wrote its timeline")
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l).expect("a JSON line");
            Entry {
                t_us: v["t_us"].as_u64().expect("t_us"),
                robot: v["robot"].as_u64(),
                pwm: v["left"].as_i64().zip(v["right"].as_i64()),
                event: v["event"].as_str().map(str::to_string),
            }
        })
        .collect()
}

fn applied(tl: &[Entry], robot: u64) -> Vec<(u64, (i64, i64))> {
    tl.iter()
        .filter(|e| e.robot == Some(robot))
        .filter_map(|e| e.pwm.map(|p| (e.t_us, p)))
        .collect()
}

fn event_at(tl: &[Entry], event: &str, robot: Option<u64>) -> u64 {
    tl.iter()
        .find(|e| e.event.as_deref() == Some(event) && (robot.is_none() || e.robot == robot))
        .unwrap_or_else(|| panic!("no {event} in the timeline"))
        .t_us
}

/// One test's emulated lab: its directory, hardware file, swarm (files removed at the end) and
/// timeline.
struct Lab {
    _dir: tempfile::TempDir,
    hw: String,
    swarm: String,
    _files: SwarmFiles,
    record: std::path::PathBuf,
    mesh4: String,
}

impl Lab {
    fn new(name: &str, first_octet: u8) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let hw = hardware_file(dir.path(), first_octet);
        let swarm = format!("{name}{}", std::process::id());
        let record = dir.path().join("timeline.jsonl");
        Self {
            hw,
            _files: SwarmFiles(swarm.clone()),
            swarm,
            record,
            _dir: dir,
            mesh4: scenario_path("mesh4").display().to_string(),
        }
    }

    /// `puzzle emulate` of mesh4 with a timeline, and `more` flags.
    fn emulate(&self, more: &[&str]) -> Running {
        let record = self.record.display().to_string();
        let mut args = vec![
            "emulate",
            &self.mesh4,
            "--hardware",
            &self.hw,
            "--swarm",
            &self.swarm,
            "--record",
            &record,
        ];
        args.extend_from_slice(more);
        Running::start(&args)
    }

    /// `puzzle run` of mesh4 on the hardware file's robots.
    fn run_args(&self) -> Vec<&str> {
        vec![
            "run",
            &self.mesh4,
            "--hardware",
            &self.hw,
            "--swarm",
            &self.swarm,
            "--json",
            "--no-plot",
        ]
    }
}

#[test]
fn mesh4_forms_through_the_emulators_and_every_robot_brakes_when_the_world_ends() {
    let lab = Lab::new("hwform", 110);
    let emulator = lab.emulate(&[]);
    let (o, _) = puzzle_bounded(&lab.run_args(), PATIENCE);
    let emulated = emulator.terminate("puzzle emulate");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
    assert_eq!(v["formed"], Value::Bool(true), "{v}");
    assert_eq!(v["clock"], "real-time");
    let link = &v["hardware"]["link"];
    // On a loaded machine an emulated robot may answer too late and be dropped: every drop
    // must have been taken back (the robot connected again), and nothing it sent was garbage.
    let count = |k: &str| link[k].as_u64().unwrap_or_else(|| panic!("{k} in {link}"));
    assert_eq!(count("connections"), 4 + count("dropped"), "{link}");
    assert_eq!(count("garbage"), 0, "{link}");
    assert_eq!(count("mismatched"), 0, "{link}");
    let latency = &v["hardware"]["frame_to_wire_us"];
    eprintln!("tracker frame → PWM on the wire through the emulators: {latency}");
    assert!(latency["samples"].as_u64().unwrap() > 1000, "{latency}");
    let e: Value = serde_json::from_str(stdout(&emulated).trim()).expect("emulator report");
    assert!(e["frames_sent"].as_u64().unwrap() > 1000, "{e}");
    let tl = timeline(&lab.record);
    let mut drove = 0;
    for robot in 1..=4 {
        let a = applied(&tl, robot);
        drove += usize::from(a.iter().any(|(_, p)| *p != (0, 0)));
        assert_eq!(
            a.last().map(|(_, p)| *p),
            Some((0, 0)),
            "robot {robot} was left driving when the world ended"
        );
    }
    // The pilot holds the root slot and never moves; the three others dock to it.
    assert_eq!(drove, 3, "robots that drove");
}

/// Polls `puzzle status` until `what` holds of it.
fn status_until(swarm: &str, what: impl Fn(&Value) -> bool) -> Value {
    let t0 = Instant::now();
    loop {
        let (o, _) = puzzle_bounded(
            &["status", "--swarm", swarm, "--json", "--wait", "2"],
            PATIENCE,
        );
        if let Ok(v) = serde_json::from_str::<Value>(stdout(&o).trim())
            && what(&v)
        {
            return v;
        }
        assert!(
            t0.elapsed() < PATIENCE,
            "status never said so: {}",
            stdout(&o)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn a_robot_the_tracker_loses_brakes_the_swarm_replans_and_the_stop_brakes_every_robot() {
    let lab = Lab::new("hwstop", 120);
    let swarm = lab.swarm.clone();
    // Robot 2 is lost for good 4 s into the emulation.
    let emulator = lab.emulate(&["--lose", "2@4"]);
    let run = Running::start(&lab.run_args());
    let replanned = status_until(&swarm, |v| {
        v["left_out"]
            .as_array()
            .is_some_and(|l| l.contains(&Value::from(2)))
    });
    let robot2 = &replanned["robots"][1];
    assert_eq!(robot2["id"], 2);
    assert_eq!(robot2["alive"], false, "{replanned}");
    // The others carry on: wait until some robot drives, then stop everything.
    std::thread::sleep(Duration::from_millis(500));
    let (o, _) = puzzle_bounded(&["stop", "--swarm", &swarm], PATIENCE);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let ran = run.wait("puzzle run");
    assert_eq!(
        ran.status.code(),
        Some(1),
        "the stop ends the run unformed: {}",
        stderr(&ran)
    );
    std::thread::sleep(Duration::from_millis(300));
    emulator.terminate("puzzle emulate");
    let tl = timeline(&lab.record);

    // Lost: robot 2 brakes and stays braked while lost.
    let lost = event_at(&tl, "lost", Some(2));
    let a2: Vec<_> = applied(&tl, 2)
        .into_iter()
        .filter(|(t, _)| *t >= lost)
        .collect();
    let brake = a2
        .iter()
        .position(|(_, p)| *p == (0, 0))
        .expect("robot 2 braked after the tracker lost it");
    assert!(
        a2[brake..].iter().all(|(_, p)| *p == (0, 0)),
        "robot 2 drove again while lost: {:?}",
        &a2[brake..]
    );

    // Stop: every robot brakes within 100 ms of the stop as the emulator saw it, and stays.
    let stop = event_at(&tl, "stop", None);
    let mut moving = 0;
    for robot in 1..=4 {
        let a = applied(&tl, robot);
        let before = a.iter().rev().find(|(t, _)| *t < stop).map(|(_, p)| *p);
        if before.is_some_and(|p| p != (0, 0)) {
            moving += 1;
        }
        let after: Vec<_> = a.iter().filter(|(t, _)| *t >= stop).collect();
        let braked_at = match before {
            Some(p) if p != (0, 0) => after
                .iter()
                .find(|(_, p)| *p == (0, 0))
                .map(|(t, _)| *t)
                .unwrap_or_else(|| panic!("robot {robot} never braked after the stop")),
            _ => stop,
        };
        let ms = (braked_at - stop) as f64 / 1e3;
        eprintln!("robot {robot}: braked {ms:.1} ms after the stop");
        assert!(ms < 100.0, "robot {robot} braked {ms:.1} ms after the stop");
        assert!(
            after.iter().all(|(t, p)| *t < braked_at || *p == (0, 0)),
            "robot {robot} drove after its brake: {after:?}"
        );
    }
    assert!(
        moving >= 1,
        "no robot was driving when the stop came: nothing was tested"
    );
}

#[test]
fn a_bad_hardware_file_is_bad_input_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let hw = hardware_file(dir.path(), 130);
    let text = std::fs::read_to_string(&hw).unwrap();
    std::fs::write(
        &hw,
        text.replacen("address = \"127.0.0.131\"", "address = \"robot-one\"", 1),
    )
    .unwrap();
    let mesh4 = scenario_path("mesh4").display().to_string();
    for args in [
        vec![
            "world",
            mesh4.as_str(),
            "--hardware",
            hw.as_str(),
            "--swarm",
            "hwbad",
        ],
        vec![
            "emulate",
            mesh4.as_str(),
            "--hardware",
            hw.as_str(),
            "--seconds",
            "1",
        ],
    ] {
        let (o, _) = puzzle_bounded(&args, PATIENCE);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains(&hw) && e.contains("robot[0] (id 1).address"),
            "{e}"
        );
        assert!(!e.contains("panicked"), "{e}");
    }
}
