//! `puzzle bench transport`: the pose → û → u* → PWM round trip of one tick between an agent and
//! the world + coordinator side, over the in-memory bus (two threads), iceoryx2 and zenoh on
//! loopback (two processes: this one and an agent side it starts). The messages are the real
//! encodings of one tick of an N-robot swarm. It takes plain options ([`BenchOptions`]).

use crate::input::{Failure, io};
use crate::procs::{TransportKind, TransportOptions, free_loopback_port, make_transport};
use crate::runtime::Latency;
use puzzle_shared::{Pose, Pwm, RobotId, RobotIndex, Twist};
use puzzle_transport::codec::{decode, encode};
use puzzle_transport::memory::MemoryBus;
use puzzle_transport::wire::{
    COORDINATOR_SENDER, Command, Header, Message, PoseFrame, UHat, UStar, WORLD_SENDER,
};
use puzzle_transport::{Transport, TransportError, names};
use std::time::{Duration, Instant};

/// The last tick: tells the agent side to leave.
const STOP: u64 = u64::MAX;
/// The robot the agent side plays.
const ROBOT: RobotId = RobotId(1);

/// What one transport measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TransportResult {
    pub transport: String,
    pub robots: usize,
    pub round_trips: u64,
    /// Round trips that did not complete within a second.
    pub lost: u64,
    /// One round trip: frame sent → command received, microseconds.
    pub round_trip_us: Latency,
    /// Messages (four per round trip) per second of the whole run.
    pub messages_per_s: f64,
    /// Bytes of the pose frame.
    pub frame_bytes: usize,
    /// How long each receive polled before it blocked (both sides), microseconds.
    pub spin_us: u64,
}

fn header(tick: u64, sender: u32) -> Header {
    Header {
        sender,
        seq: tick,
        tick,
    }
}

fn frame(tick: u64, robots: usize) -> Vec<u8> {
    let poses = (0..robots)
        .map(|k| Pose::new(0.05 * k as f64, 0.01 * k as f64, 0.001 * k as f64))
        .collect();
    encode(
        &header(tick, WORLD_SENDER),
        &PoseFrame {
            scenario_hash: 1,
            lockstep: true,
            poses,
            live: vec![true; robots],
            fallen: vec![false; robots],
        }
        .into(),
    )
}

/// Waits for a message of `tick` on `topic`; None after `timeout`.
fn wait(
    t: &mut dyn Transport,
    topic: &str,
    tick: u64,
    timeout: Duration,
    spin: Duration,
) -> Result<Option<Message>, TransportError> {
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(None);
        }
        if let Some(r) = t.recv_spinning(spin, left)?
            && r.topic == topic
            && let Ok((h, m)) = decode(&r.bytes)
            && h.tick == tick
        {
            return Ok(Some(m));
        }
    }
}

/// The agent side: answers every frame with û and every u* with a command, until told to stop
/// or nothing comes for `idle`; each receive polls for `spin` before it blocks.
pub fn agent_side(
    t: &mut dyn Transport,
    swarm: &str,
    idle: Duration,
    spin: Duration,
) -> Result<(), TransportError> {
    let (poses, ustar) = (names::world_poses(swarm), names::agent_ustar(swarm, ROBOT));
    let (uhat, command) = (
        names::agent_uhat(swarm, ROBOT),
        names::agent_command(swarm, ROBOT),
    );
    t.subscribe(&poses)?;
    t.subscribe(&ustar)?;
    t.declare_alive(&names::alive_agent(swarm, ROBOT))?;
    loop {
        let Some(r) = t.recv_spinning(spin, idle)? else {
            return Ok(());
        };
        let Ok((h, _)) = decode(&r.bytes) else {
            continue;
        };
        if h.tick == STOP {
            return Ok(());
        }
        if r.topic == poses {
            let u = Twist {
                v: 0.05,
                omega: 0.1,
            };
            let m = Message::from(UHat {
                robot: ROBOT,
                u,
                target: u,
                blocked_by: Vec::new(),
            });
            t.publish(&uhat, &encode(&header(h.tick, ROBOT.0), &m))?;
        } else if r.topic == ustar {
            let m = Message::from(Command {
                robot: ROBOT,
                pwm: Pwm {
                    left: 120.0,
                    right: 140.0,
                },
            });
            t.publish(&command, &encode(&header(h.tick, ROBOT.0), &m))?;
        }
    }
}

/// The world + coordinator side: `round_trips` timed round trips after the agent side answers.
pub fn measure(
    t: &mut dyn Transport,
    swarm: &str,
    transport: &str,
    robots: usize,
    round_trips: u64,
    spin: Duration,
) -> Result<TransportResult, TransportError> {
    let (poses, ustar) = (names::world_poses(swarm), names::agent_ustar(swarm, ROBOT));
    let (uhat, command) = (
        names::agent_uhat(swarm, ROBOT),
        names::agent_command(swarm, ROBOT),
    );
    t.subscribe(&uhat)?;
    t.subscribe(&command)?;
    t.declare_alive(&names::alive_world(swarm))?;
    // Until the agent side answers: its subscriptions may take a while to be discovered.
    let warmup = Instant::now();
    loop {
        t.publish(&poses, &frame(0, robots))?;
        if wait(t, &uhat, 0, Duration::from_millis(100), spin)?.is_some() {
            break;
        }
        if warmup.elapsed() > Duration::from_secs(30) {
            return Err(TransportError::Backend {
                backend: "bench",
                message: "the agent side did not answer within 30 s".into(),
            });
        }
    }
    let ustar_msg = Message::from(UStar {
        commands: vec![(
            RobotIndex(0),
            Twist {
                v: 0.05,
                omega: 0.1,
            },
        )],
    });
    let frames: Vec<Vec<u8>> = (1..=round_trips).map(|k| frame(k, robots)).collect();
    let frame_bytes = frames.first().map(|f| f.len()).unwrap_or(0);
    let mut times = Vec::with_capacity(round_trips as usize);
    let mut lost = 0;
    let started = Instant::now();
    for (k, bytes) in (1..=round_trips).zip(&frames) {
        let t0 = Instant::now();
        t.publish(&poses, bytes)?;
        if wait(t, &uhat, k, Duration::from_secs(1), spin)?.is_none() {
            lost += 1;
            continue;
        }
        t.publish(&ustar, &encode(&header(k, COORDINATOR_SENDER), &ustar_msg))?;
        if wait(t, &command, k, Duration::from_secs(1), spin)?.is_none() {
            lost += 1;
            continue;
        }
        times.push(t0.elapsed().as_micros() as u64);
    }
    let elapsed = started.elapsed().as_secs_f64();
    let done = times.len() as f64;
    for _ in 0..3 {
        t.publish(&poses, &frame(STOP, 1))?;
    }
    Ok(TransportResult {
        transport: transport.into(),
        robots,
        round_trips,
        lost,
        round_trip_us: Latency::of(times),
        messages_per_s: 4.0 * done / elapsed.max(1e-9),
        frame_bytes,
        spin_us: spin.as_micros() as u64,
    })
}

/// Both sides over the in-memory bus, on two threads.
pub fn memory(
    robots: usize,
    round_trips: u64,
    spin: Duration,
) -> Result<TransportResult, TransportError> {
    let bus = MemoryBus::new();
    let mut agent = bus.endpoint();
    let mut world = bus.endpoint();
    std::thread::scope(|s| {
        let a = s.spawn(move || agent_side(&mut agent, "bench", Duration::from_secs(5), spin));
        let r = measure(&mut world, "bench", "memory", robots, round_trips, spin);
        let _ = a.join();
        r
    })
}

/// A transport `bench` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchTransport {
    /// The in-memory bus, two threads.
    Memory,
    /// A process transport: this process and an agent side it starts.
    Process(TransportKind),
}

impl BenchTransport {
    /// Every transport, in the order of the table.
    pub const ALL: [BenchTransport; 3] = [
        BenchTransport::Memory,
        BenchTransport::Process(TransportKind::Iceoryx2),
        BenchTransport::Process(TransportKind::Zenoh),
    ];

    fn name(self) -> &'static str {
        match self {
            BenchTransport::Memory => "memory",
            BenchTransport::Process(k) => k.name(),
        }
    }
}

/// What `bench` is asked.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// The transports to measure, in order.
    pub transports: Vec<BenchTransport>,
    /// Robots in the pose frame.
    pub robots: usize,
    pub round_trips: u64,
    /// One JSON array instead of a table.
    pub json: bool,
    /// How long every receive polls before it blocks, µs.
    pub spin_us: u64,
    /// Be the agent side (of the one transport in `transports`), on this swarm, connecting to
    /// these zenoh endpoints.
    pub agent_side: bool,
    pub swarm: String,
    pub connect: Vec<String>,
}

fn bench_failure(e: TransportError) -> Failure {
    Failure::failed(format!("bench: {e}"))
}

/// `puzzle bench`.
pub fn cmd_bench(
    a: &BenchOptions,
    out: &mut dyn std::io::Write,
    err: &mut dyn std::io::Write,
) -> Result<i32, Failure> {
    if a.robots == 0 || a.robots > 2000 {
        return Err(Failure::bad_input(format!(
            "--robots: {} robots; between 1 and 2000 (a pose frame must fit in 64 KiB)",
            a.robots
        )));
    }
    if a.spin_us > 100_000 {
        return Err(Failure::bad_input(format!(
            "--spin-us: {} µs; at most 100000 (0.1 s)",
            a.spin_us
        )));
    }
    let spin = Duration::from_micros(a.spin_us);
    if a.agent_side {
        let Some(&BenchTransport::Process(kind)) = a.transports.first() else {
            return Err(Failure::bad_input(
                "--agent-side: needs --transport iceoryx2 or zenoh",
            ));
        };
        let mut t = make_transport(&TransportOptions {
            kind,
            swarm: a.swarm.clone(),
            listen: vec!["tcp/127.0.0.1:0".into()],
            connect: a.connect.clone(),
            multicast: false,
            tls: None,
        })?;
        agent_side(t.as_mut(), &a.swarm, Duration::from_secs(10), spin).map_err(bench_failure)?;
        return Ok(0);
    }
    let mut results = Vec::new();
    for &transport in &a.transports {
        if !a.json {
            let _ = writeln!(
                err,
                "{}: {} round trips of a {}-robot tick…",
                transport.name(),
                a.round_trips,
                a.robots
            );
        }
        results.push(match transport {
            BenchTransport::Memory => {
                memory(a.robots, a.round_trips, spin).map_err(bench_failure)?
            }
            BenchTransport::Process(kind) => two_processes(a, kind, spin)?,
        });
    }
    print_results(out, &results, a.json)
}

/// One process transport: this process is the world + coordinator side, a child process of the
/// same binary the agent side.
fn two_processes(
    a: &BenchOptions,
    kind: TransportKind,
    spin: Duration,
) -> Result<TransportResult, Failure> {
    let exe = std::env::current_exe()
        .map_err(|e| Failure::failed(format!("cannot find the puzzle binary: {e}")))?;
    let swarm = format!("bench{}{}", std::process::id(), kind.name());
    let mut listen = Vec::new();
    let mut child_args: Vec<String> = vec![
        "bench".into(),
        "--agent-side".into(),
        "--transport".into(),
        kind.name().into(),
        "--swarm".into(),
        swarm.clone(),
        "--spin-us".into(),
        a.spin_us.to_string(),
    ];
    if kind == TransportKind::Zenoh {
        let port = free_loopback_port()?;
        listen.push(format!("tcp/127.0.0.1:{port}"));
        child_args.extend(["--connect".into(), format!("tcp/127.0.0.1:{port}")]);
    }
    let mut t = make_transport(&TransportOptions {
        kind,
        swarm: swarm.clone(),
        listen,
        connect: Vec::new(),
        multicast: false,
        tls: None,
    })?;
    let mut child = std::process::Command::new(&exe)
        .args(&child_args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map_err(|e| Failure::failed(format!("cannot start the agent side: {e}")))?;
    let r = measure(
        t.as_mut(),
        &swarm,
        kind.name(),
        a.robots,
        a.round_trips,
        spin,
    );
    let _ = child.kill();
    let _ = child.wait();
    drop(t);
    if kind == TransportKind::Iceoryx2 {
        let _ = puzzle_transport::ice::IceConfig::for_swarm(&swarm).remove_all();
    }
    r.map_err(bench_failure)
}

/// The results as a table, or one JSON array.
fn print_results(
    out: &mut dyn std::io::Write,
    results: &[TransportResult],
    json: bool,
) -> Result<i32, Failure> {
    if json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(&results).expect("results serialise")
        )
        .map_err(io)?;
        return Ok(0);
    }
    writeln!(
        out,
        "transport   robots  frame B  round trips  lost  spin µs   p50 µs   p99 µs   max µs   messages/s"
    )
    .map_err(io)?;
    for r in results {
        writeln!(
            out,
            "{:<10}  {:>6}  {:>7}  {:>11}  {:>4}  {:>7}  {:>7}  {:>7}  {:>7}  {:>11.0}",
            r.transport,
            r.robots,
            r.frame_bytes,
            r.round_trips,
            r.lost,
            r.spin_us,
            r.round_trip_us.p50,
            r.round_trip_us.p99,
            r.round_trip_us.max,
            r.messages_per_s
        )
        .map_err(io)?;
    }
    Ok(0)
}
