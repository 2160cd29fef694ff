//! The emulators: the simulated bodies (`puzzle-world`, stepped as the world process steps
//! them) behind the real protocols, so that a hardware run needs no lab. Each robot is a TCP
//! client that connects to the base station from its own address and speaks the PuzzleBot
//! firmware byte for byte — it reads a request, applies it after a Wi-Fi-like one-way delay
//! (with jitter), and answers "%04d,%04d" after another; like the firmware it has no watchdog
//! and drives its last PWM until told otherwise. The tracker sends a NatNet frame of every
//! body each control period, with Gaussian noise on the poses, random dropouts and scheduled
//! losses (a lost body is reported not tracked, as Motive does).
//!
//! The emulator keeps a timeline in its own clock (JSON lines, µs since its start): every PWM
//! each robot applied, the losses it staged, and events its owner marks (the emergency stop as
//! the emulator saw it), so tests judge what reached the motors, when.

use crate::config::{HardwareConfig, UpAxis};
use crate::link::WheelPwm;
use crate::natnet::{body_at, encode_frame};
use crate::puzzlebot::{answer, parse_request};
use puzzle_shared::{Pose, Pwm, RobotId, Scenario};
use puzzle_world_process::WorldRole;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::io::Write;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// A robot the tracker loses from `from_s` (emulator seconds) until `until_s` (or for good).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loss {
    pub robot: RobotId,
    pub from_s: f64,
    pub until_s: Option<f64>,
}

/// How the emulators behave.
#[derive(Debug, Clone)]
pub struct EmulatorOptions {
    /// One-way Wi-Fi delay, mean and half-width of its uniform jitter, ms.
    pub delay_ms: f64,
    pub jitter_ms: f64,
    /// Standard deviation of the tracker's position noise, m, and heading noise, rad.
    pub noise_m: f64,
    pub noise_rad: f64,
    /// Chance that a body is missing from a frame.
    pub dropout: f64,
    pub losses: Vec<Loss>,
    pub seed: u64,
    /// Where the timeline goes (JSON lines).
    pub record: Option<std::path::PathBuf>,
}

impl Default for EmulatorOptions {
    fn default() -> Self {
        Self {
            delay_ms: 3.0,
            jitter_ms: 2.0,
            noise_m: 0.0003,
            noise_rad: 0.002,
            dropout: 0.01,
            losses: Vec::new(),
            seed: 1,
            record: None,
        }
    }
}

/// What the emulators counted.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct EmulatorReport {
    pub seconds: f64,
    pub frames_sent: u64,
    pub requests_applied: u64,
    /// Requests the emulated firmware could not read.
    pub garbage_requests: u64,
    pub connections: u64,
}

struct Shared {
    t0: Instant,
    applied: Mutex<Vec<WheelPwm>>,
    timeline: Mutex<Option<std::io::BufWriter<std::fs::File>>>,
    done: AtomicBool,
    frames: AtomicU64,
    requests: AtomicU64,
    garbage: AtomicU64,
    connections: AtomicU64,
}

impl Shared {
    fn now_us(&self) -> u64 {
        self.t0.elapsed().as_micros() as u64
    }

    fn record(&self, line: serde_json::Value) {
        if let Some(w) = self.timeline.lock().expect("timeline lock").as_mut() {
            let _ = writeln!(w, "{line}");
        }
    }
}

/// The running emulators.
pub struct Emulator {
    rt: tokio::runtime::Runtime,
    shared: Arc<Shared>,
    physics: Option<std::thread::JoinHandle<()>>,
}

impl Emulator {
    /// Starts the robots (connecting to the hardware file's base station) and the tracker
    /// (sending to its tracker address); the bodies start at the scenario's starts.
    pub fn start(
        s: &Scenario,
        hw: &HardwareConfig,
        opts: &EmulatorOptions,
    ) -> std::io::Result<Self> {
        let timeline = match &opts.record {
            Some(p) => Some(std::io::BufWriter::new(std::fs::File::create(p)?)),
            None => None,
        };
        let n = s.robots.len();
        let shared = Arc::new(Shared {
            t0: Instant::now(),
            applied: Mutex::new(vec![WheelPwm::BRAKE; n]),
            timeline: Mutex::new(timeline),
            done: AtomicBool::new(false),
            frames: AtomicU64::new(0),
            requests: AtomicU64::new(0),
            garbage: AtomicU64::new(0),
            connections: AtomicU64::new(0),
        });
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("emulated-robots")
            .enable_all()
            .build()?;
        let base = reachable(hw.link.listen);
        for (k, r) in hw.robots.iter().enumerate() {
            let wifi = Wifi {
                delay_ms: opts.delay_ms,
                jitter_ms: opts.jitter_ms,
                rng: ChaCha8Rng::seed_from_u64(opts.seed.wrapping_add(k as u64)),
            };
            rt.spawn(robot(k, r.id, r.address, base, Arc::clone(&shared), wifi));
        }
        let to = match hw.tracker.multicast {
            Some(group) => SocketAddr::new(IpAddr::V4(group), hw.tracker.listen.port()),
            None => reachable(hw.tracker.listen),
        };
        let physics = Physics::new(s, hw, opts, to)?;
        let sh = Arc::clone(&shared);
        let physics = std::thread::Builder::new()
            .name("emulated-world".into())
            .spawn(move || physics.run(&sh))?;
        Ok(Self {
            rt,
            shared,
            physics: Some(physics),
        })
    }

    /// Notes an event in the timeline, in the emulator's clock.
    pub fn mark(&self, event: &str) {
        let t = self.shared.now_us();
        self.shared
            .record(serde_json::json!({"t_us": t, "event": event}));
    }

    /// Runs until SIGINT or SIGTERM, or for `seconds`.
    pub fn run_until_signal(&self, seconds: Option<f64>) {
        self.rt.block_on(async {
            use tokio::signal::unix::{SignalKind, signal};
            let limit = tokio::time::sleep(Duration::from_secs_f64(seconds.unwrap_or(3.0e7)));
            match (
                signal(SignalKind::interrupt()),
                signal(SignalKind::terminate()),
            ) {
                (Ok(mut int), Ok(mut term)) => tokio::select! {
                    _ = int.recv() => {}
                    _ = term.recv() => {}
                    () = limit => {}
                },
                _ => limit.await,
            }
        });
    }

    /// Stops everything and flushes the timeline.
    pub fn finish(mut self) -> EmulatorReport {
        self.shared.done.store(true, Ordering::SeqCst);
        if let Some(p) = self.physics.take() {
            let _ = p.join();
        }
        if let Some(w) = self.shared.timeline.lock().expect("timeline lock").as_mut() {
            let _ = w.flush();
        }
        let sh = &self.shared;
        EmulatorReport {
            seconds: sh.t0.elapsed().as_secs_f64(),
            frames_sent: sh.frames.load(Ordering::SeqCst),
            requests_applied: sh.requests.load(Ordering::SeqCst),
            garbage_requests: sh.garbage.load(Ordering::SeqCst),
            connections: sh.connections.load(Ordering::SeqCst),
        }
    }

    /// Whether the emulators were told to stop.
    pub fn done(&self) -> bool {
        self.shared.done.load(Ordering::SeqCst)
    }
}

/// An address the emulators can reach a listener on: its own, or loopback for 0.0.0.0.
fn reachable(a: SocketAddr) -> SocketAddr {
    if a.ip().is_unspecified() {
        SocketAddr::new(IpAddr::from([127, 0, 0, 1]), a.port())
    } else {
        a
    }
}

/// One way over the emulated Wi-Fi.
struct Wifi {
    delay_ms: f64,
    jitter_ms: f64,
    rng: ChaCha8Rng,
}

impl Wifi {
    async fn trip(&mut self) {
        let j = if self.jitter_ms > 0.0 {
            self.rng.random_range(-self.jitter_ms..=self.jitter_ms)
        } else {
            0.0
        };
        let ms = (self.delay_ms + j).max(0.0);
        if ms > 0.0 {
            tokio::time::sleep(Duration::from_secs_f64(ms / 1e3)).await;
        }
    }
}

/// One emulated robot: connects from its own address, is served, connects again when dropped.
async fn robot(
    k: usize,
    id: RobotId,
    address: IpAddr,
    base: SocketAddr,
    shared: Arc<Shared>,
    mut wifi: Wifi,
) {
    while !shared.done.load(Ordering::SeqCst) {
        let socket = match address {
            IpAddr::V4(_) => tokio::net::TcpSocket::new_v4(),
            IpAddr::V6(_) => tokio::net::TcpSocket::new_v6(),
        };
        let stream = match socket.and_then(|s| s.bind(SocketAddr::new(address, 0)).map(|()| s)) {
            Ok(s) => s.connect(base).await,
            Err(e) => Err(e),
        };
        match stream {
            Ok(stream) => {
                let _ = stream.set_nodelay(true);
                shared.connections.fetch_add(1, Ordering::SeqCst);
                firmware(stream, k, id, &shared, &mut wifi).await;
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}

/// The firmware's loop: read a request, apply it, answer what was applied.
async fn firmware(
    mut stream: tokio::net::TcpStream,
    k: usize,
    id: RobotId,
    shared: &Shared,
    wifi: &mut Wifi,
) {
    let mut buf = [0u8; 64];
    loop {
        let n = match stream.read(&mut buf).await {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        wifi.trip().await;
        let applied = match parse_request(&buf[..n]) {
            Some(p) => {
                shared.applied.lock().expect("applied lock")[k] = p;
                shared.requests.fetch_add(1, Ordering::SeqCst);
                shared.record(serde_json::json!({
                    "t_us": shared.now_us(), "robot": id.0, "left": p.left, "right": p.right,
                }));
                p
            }
            None => {
                shared.garbage.fetch_add(1, Ordering::SeqCst);
                shared.record(serde_json::json!({
                    "t_us": shared.now_us(), "robot": id.0, "event": "garbage request",
                }));
                shared.applied.lock().expect("applied lock")[k]
            }
        };
        wifi.trip().await;
        if stream.write_all(&answer(applied)).await.is_err() {
            return;
        }
    }
}

/// The simulated bodies and the tracker that watches them.
struct Physics {
    world: WorldRole,
    dt: f64,
    ids: Vec<RobotId>,
    bodies: Vec<i32>,
    version: (u8, u8),
    up: UpAxis,
    socket: std::net::UdpSocket,
    to: SocketAddr,
    opts: EmulatorOptions,
    rng: ChaCha8Rng,
}

impl Physics {
    fn new(
        s: &Scenario,
        hw: &HardwareConfig,
        opts: &EmulatorOptions,
        to: SocketAddr,
    ) -> std::io::Result<Self> {
        let local = if to.ip().is_loopback() {
            "127.0.0.1:0"
        } else {
            "0.0.0.0:0"
        };
        Ok(Self {
            world: WorldRole::new(s),
            dt: s.dt(),
            ids: s.robots.iter().map(|r| r.id).collect(),
            bodies: hw.robots.iter().map(|r| r.rigid_body).collect(),
            version: hw.tracker.version,
            up: hw.tracker.up,
            socket: std::net::UdpSocket::bind(local)?,
            to,
            opts: opts.clone(),
            rng: ChaCha8Rng::seed_from_u64(opts.seed ^ 0x7ac4e5),
        })
    }

    /// Steps the bodies every control period on the wall clock under the PWM each robot
    /// applied, and sends the tracker's frame of them.
    fn run(mut self, shared: &Shared) {
        let period = Duration::from_secs_f64(self.dt);
        let mut next = Instant::now();
        let mut lost = vec![false; self.ids.len()];
        let mut frame = 0i32;
        while !shared.done.load(Ordering::SeqCst) {
            let pwm: Vec<Pwm> = shared
                .applied
                .lock()
                .expect("applied lock")
                .iter()
                .map(|p| Pwm {
                    left: f64::from(p.left),
                    right: f64::from(p.right),
                })
                .collect();
            self.world.step(&pwm);
            let t = shared.t0.elapsed().as_secs_f64();
            self.note_losses(shared, t, &mut lost);
            frame = frame.wrapping_add(1);
            let bodies = self.frame_bodies(&lost);
            let bytes = encode_frame(self.version, frame, &bodies);
            if self.socket.send_to(&bytes, self.to).is_ok() {
                shared.frames.fetch_add(1, Ordering::SeqCst);
            }
            next += period;
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            } else if now - next > period {
                next = now; // fell behind: carry on from now rather than step in a burst
            }
        }
    }

    /// Records when a scheduled loss starts or ends.
    fn note_losses(&self, shared: &Shared, t: f64, lost: &mut [bool]) {
        for (k, id) in self.ids.iter().enumerate() {
            let now = self
                .opts
                .losses
                .iter()
                .any(|l| l.robot == *id && t >= l.from_s && l.until_s.is_none_or(|u| t < u));
            if now != lost[k] {
                let event = if now { "lost" } else { "found" };
                shared.record(serde_json::json!({
                    "t_us": shared.now_us(), "robot": id.0, "event": event,
                }));
                lost[k] = now;
            }
        }
    }

    /// Every body as the tracker sees it: with noise, not tracked while lost or dropped out.
    fn frame_bodies(&mut self, lost: &[bool]) -> Vec<crate::natnet::RigidBody> {
        let pos = Normal::new(0.0, self.opts.noise_m.max(0.0)).expect("finite deviation");
        let head = Normal::new(0.0, self.opts.noise_rad.max(0.0)).expect("finite deviation");
        let poses = self.world.poses();
        (0..poses.len())
            .map(|k| {
                let p = poses[k];
                let noisy = Pose::new(
                    p.x + pos.sample(&mut self.rng),
                    p.y + pos.sample(&mut self.rng),
                    p.theta + head.sample(&mut self.rng),
                );
                let dropped = self.rng.random_bool(self.opts.dropout.clamp(0.0, 1.0));
                body_at(self.bodies[k], noisy, self.up, !lost[k] && !dropped)
            })
            .collect()
    }
}
