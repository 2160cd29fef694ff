//! The subcommands of real robots: the world's hardware bodies (`puzzle world --hardware`),
//! the emulators (`puzzle emulate`) and the emergency stop (`puzzle stop`). They take plain
//! options; the hardware itself is `puzzle-hardware`'s.

use crate::input::{Failure, io, load_scenario};
use crate::procs::{TransportOptions, make_transport};
use puzzle_hardware::emulate::{Emulator, EmulatorOptions};
use puzzle_hardware::{HardwareBodies, HardwareConfig};
use puzzle_shared::Scenario;
use puzzle_transport::codec::{decode, encode};
use puzzle_transport::names;
use puzzle_transport::wire::{Header, Message, STOP_SENDER, Stop};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long the hardware world waits for every robot to be tracked and connected before it
/// starts without the missing ones (they join when they come).
const ROBOT_PATIENCE: Duration = Duration::from_secs(10);
/// A tracked start farther than this from the scenario's is reported: the plan is made from
/// the scenario's starts.
const START_TOLERANCE_M: f64 = 0.05;

/// A hardware file that cannot be read or does not fit the scenario is bad input.
pub fn load_hardware(path: &Path, s: &Scenario) -> Result<HardwareConfig, Failure> {
    HardwareConfig::load(path, s).map_err(|e| Failure::bad_input(e.to_string()))
}

/// The world's hardware bodies: the base station and the tracker started, every robot waited
/// for (at most [`ROBOT_PATIENCE`]), tracked starts far from the scenario's reported.
pub fn start_bodies(
    s: &Scenario,
    path: &Path,
    err: &mut dyn Write,
) -> Result<HardwareBodies, Failure> {
    let hw = load_hardware(path, s)?;
    let bodies = HardwareBodies::start(s, &hw).map_err(|e| Failure::failed(e.to_string()))?;
    let _ = writeln!(
        err,
        "hardware: base station on {}, NatNet {}.{} on {}: waiting for {} robots",
        hw.link.listen,
        hw.tracker.version.0,
        hw.tracker.version.1,
        hw.tracker.listen,
        s.robots.len()
    );
    let missing = bodies.await_robots(ROBOT_PATIENCE);
    if !missing.is_empty() {
        let ids: Vec<String> = missing.iter().map(|r| r.to_string()).collect();
        let _ = writeln!(
            err,
            "hardware: robots {} are not tracked and connected yet: the plan starts without them",
            ids.join(", ")
        );
    }
    for (r, tracked) in s.robots.iter().zip(bodies.tracked_poses()) {
        if let Some(p) = tracked
            && ((p.x - r.start.x).powi(2) + (p.y - r.start.y).powi(2)).sqrt() > START_TOLERANCE_M
        {
            let _ = writeln!(
                err,
                "hardware: robot {} is tracked at [{:.3}, {:.3}, {:.2}], {:.0} mm from its start in the scenario (the plan assumes the scenario's)",
                r.id,
                p.x,
                p.y,
                p.theta,
                1e3 * ((p.x - r.start.x).powi(2) + (p.y - r.start.y).powi(2)).sqrt()
            );
        }
    }
    Ok(bodies)
}

/// `puzzle emulate`'s options.
#[derive(Debug, Clone)]
pub struct EmulateOptions {
    pub scenario: Option<PathBuf>,
    pub hardware: PathBuf,
    /// Where `puzzle stop` is watched for (the timeline marks it).
    pub transport: TransportOptions,
    pub emulator: EmulatorOptions,
    /// Stop after this long (None: on SIGINT or SIGTERM).
    pub seconds: Option<f64>,
}

/// `puzzle emulate`: the robots and the tracker of a hardware file, emulated, until a signal
/// (or `seconds`); prints what they counted as one JSON object.
pub fn cmd_emulate(
    a: &EmulateOptions,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    let s = load_scenario(a.scenario.as_deref())?;
    let hw = load_hardware(&a.hardware, &s)?;
    let emulator = Arc::new(
        Emulator::start(&s, &hw, &a.emulator)
            .map_err(|e| Failure::failed(format!("cannot start the emulators: {e}")))?,
    );
    let _ = writeln!(
        err,
        "emulating {} robots of {}: firmware clients to {}, NatNet {}.{} to {}",
        s.robots.len(),
        s.name,
        hw.link.listen,
        hw.tracker.version.0,
        hw.tracker.version.1,
        hw.tracker.listen
    );
    let over = Arc::new(AtomicBool::new(false));
    let watcher = watch_stops(
        a.transport.clone(),
        Arc::clone(&emulator),
        Arc::clone(&over),
    );
    emulator.run_until_signal(a.seconds);
    over.store(true, Ordering::SeqCst);
    let _ = watcher.join();
    let emulator = Arc::try_unwrap(emulator)
        .map_err(|_| Failure::failed("the stop watcher still holds the emulators"))?;
    let report = emulator.finish();
    writeln!(
        out,
        "{}",
        serde_json::to_string(&report).expect("report serialises")
    )
    .map_err(io)?;
    Ok(0)
}

/// Watches the swarm's stop topic and marks each stop in the emulator's timeline.
fn watch_stops(
    t: TransportOptions,
    emulator: Arc<Emulator>,
    over: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut tr = match make_transport(&t) {
            Ok(tr) => tr,
            Err(e) => {
                tracing::warn!("emulator: cannot watch for stops: {}", e.message);
                return;
            }
        };
        if let Err(e) = tr.subscribe(&names::emergency_stop(&t.swarm)) {
            tracing::warn!("emulator: cannot watch for stops: {e}");
            return;
        }
        let mut marked = false;
        while !over.load(Ordering::SeqCst) {
            if let Ok(Some(r)) = tr.recv(Duration::from_millis(20))
                && matches!(decode(&r.bytes), Ok((_, Message::Stop(_))))
                && !marked
            {
                emulator.mark("stop");
                marked = true;
            }
        }
    })
}

/// `puzzle stop`: the emergency stop, sent on the swarm's transport every 10 ms for `repeat`
/// (a zenoh session that has just opened may not reach its peers at once).
pub fn cmd_stop(
    t: &TransportOptions,
    repeat: Duration,
    out: &mut dyn Write,
) -> Result<i32, Failure> {
    let mut tr = make_transport(t)?;
    let topic = names::emergency_stop(&t.swarm);
    let until = Instant::now() + repeat;
    let mut seq = 0;
    while seq == 0 || Instant::now() < until {
        seq += 1;
        let header = Header {
            sender: STOP_SENDER,
            seq,
            tick: 0,
        };
        tr.publish(&topic, &encode(&header, &Message::Stop(Stop)))
            .map_err(Failure::from)?;
        std::thread::sleep(Duration::from_millis(10));
    }
    writeln!(
        out,
        "emergency stop sent to swarm {} ({}, {seq} times)",
        t.swarm,
        t.kind.name()
    )
    .map_err(io)?;
    Ok(0)
}
