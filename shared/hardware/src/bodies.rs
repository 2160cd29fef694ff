//! The bodies the world process steps on hardware: poses from the tracker's [`PoseBoard`],
//! commands out through the robots' [`RobotLink`]. A robot is available to the plan while the
//! tracker sees it and its link is connected; the pose frame marks the others not alive, so
//! the coordinator re-plans without them and takes them back when they return.

use crate::config::HardwareConfig;
use crate::link::{BaseStation, LinkStats, RobotLink, TRACKER_WATCHDOG};
use crate::puzzlebot::PuzzleBot;
use crate::tracker::{PoseBoard, TrackerStats, start_natnet};
use puzzle_process::loops::Latency;
use puzzle_shared::{Pose, Pwm, RobotId, Scenario};
use puzzle_world_process::{Bodies, BodyCounts};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How long the exit waits for every connected robot to confirm its brake.
const BRAKE_PATIENCE: Duration = Duration::from_millis(500);

/// Why the hardware could not be started.
#[derive(Debug, thiserror::Error)]
pub enum HardwareError {
    #[error("cannot start the network runtime: {0}")]
    Runtime(std::io::Error),
    #[error("base station cannot listen on {addr}: {source}")]
    Link {
        addr: std::net::SocketAddr,
        source: std::io::Error,
    },
    #[error("cannot receive the tracker on {addr}: {source}")]
    Tracker {
        addr: std::net::SocketAddr,
        source: std::io::Error,
    },
}

/// What a hardware run counted, for its report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HardwareReport {
    pub link: LinkStats,
    pub tracker: TrackerStats,
    /// Tracker frame received → the PWM of the command that answers it written to the robot.
    pub frame_to_wire_us: Latency,
}

/// Real robots behind a tracker and their links.
pub struct HardwareBodies {
    /// Runs the base station's and the tracker's tasks; it goes last, after the brakes.
    _runtime: tokio::runtime::Runtime,
    link: Arc<dyn RobotLink + Sync>,
    board: Arc<PoseBoard>,
    tracker: Arc<Mutex<TrackerStats>>,
    ids: Vec<RobotId>,
    /// A robot never seen yet is published at its scenario start.
    starts: Vec<Pose>,
    /// When the poses of the newest frame came from the tracker (for the latency).
    frame_seen: Mutex<Vec<Option<Instant>>>,
    interrupted: Arc<AtomicBool>,
    released_once: bool,
}

impl HardwareBodies {
    /// Starts the base station and the tracker's receiver, and brakes every robot on SIGINT
    /// and SIGTERM (the run then ends).
    pub fn start(s: &Scenario, hw: &HardwareConfig) -> Result<Self, HardwareError> {
        let Started {
            runtime: rt,
            board,
            link,
            tracker,
            interrupted,
        } = start_hardware(hw, "hardware")?;
        Ok(Self {
            _runtime: rt,
            link,
            board,
            tracker,
            ids: s.robots.iter().map(|r| r.id).collect(),
            starts: s.robots.iter().map(|r| r.start).collect(),
            frame_seen: Mutex::new(vec![None; s.robots.len()]),
            interrupted,
            released_once: false,
        })
    }

    /// Waits until every robot is tracked and connected, for at most `patience`; returns the
    /// ones that are not.
    pub fn await_robots(&self, patience: Duration) -> Vec<RobotId> {
        let deadline = Instant::now() + patience;
        loop {
            let missing: Vec<RobotId> = self
                .available()
                .iter()
                .zip(&self.ids)
                .filter(|(a, _)| !**a)
                .map(|(_, id)| *id)
                .collect();
            if missing.is_empty() || Instant::now() >= deadline || self.interrupted() {
                return missing;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Each robot's tracked pose now (None: never seen).
    pub fn tracked_poses(&self) -> Vec<Option<Pose>> {
        self.board.snapshot().into_iter().map(|(p, _)| p).collect()
    }

    pub fn report(&self) -> HardwareReport {
        HardwareReport {
            link: self.link.stats(),
            tracker: *self.tracker.lock().expect("stats lock"),
            frame_to_wire_us: Latency::of(self.link.latencies_us()),
        }
    }
}

/// The parts of a hardware run, started.
pub(crate) struct Started {
    pub runtime: tokio::runtime::Runtime,
    pub board: Arc<PoseBoard>,
    pub link: Arc<dyn RobotLink + Sync>,
    pub tracker: Arc<Mutex<TrackerStats>>,
    /// Set by SIGINT or SIGTERM, which brake every robot.
    pub interrupted: Arc<AtomicBool>,
}

/// Starts, on a runtime of one worker thread named `thread`, the base station for every
/// robot of `hw`, the tracker's receiver and the brake on a signal (the world's bodies and
/// the calibration rig share it).
pub(crate) fn start_hardware(hw: &HardwareConfig, thread: &str) -> Result<Started, HardwareError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name(thread)
        .enable_all()
        .build()
        .map_err(HardwareError::Runtime)?;
    let board = Arc::new(PoseBoard::new(hw.robots.len()));
    let addresses = hw.robots.iter().map(|r| r.address).collect();
    let link = BaseStation::start(
        rt.handle(),
        hw.link.listen,
        addresses,
        PuzzleBot,
        Arc::clone(&board),
    )
    .map_err(|source| HardwareError::Link {
        addr: hw.link.listen,
        source,
    })?;
    let link: Arc<dyn RobotLink + Sync> = Arc::new(link);
    let bodies = hw.robots.iter().map(|r| r.rigid_body).collect();
    let tracker =
        start_natnet(rt.handle(), &hw.tracker, bodies, Arc::clone(&board)).map_err(|source| {
            HardwareError::Tracker {
                addr: hw.tracker.listen,
                source,
            }
        })?;
    let interrupted = Arc::new(AtomicBool::new(false));
    rt.spawn(brake_on_signal(Arc::clone(&link), Arc::clone(&interrupted)));
    Ok(Started {
        runtime: rt,
        board,
        link,
        tracker,
        interrupted,
    })
}

/// SIGINT or SIGTERM: every robot brakes, and the run is asked to end.
async fn brake_on_signal(link: Arc<dyn RobotLink + Sync>, interrupted: Arc<AtomicBool>) {
    use tokio::signal::unix::{SignalKind, signal};
    let (Ok(mut int), Ok(mut term)) = (
        signal(SignalKind::interrupt()),
        signal(SignalKind::terminate()),
    ) else {
        tracing::error!("cannot catch SIGINT and SIGTERM: an interrupt will not brake");
        return;
    };
    tokio::select! {
        _ = int.recv() => {}
        _ = term.recv() => {}
    }
    link.emergency_stop();
    interrupted.store(true, Ordering::SeqCst);
    tracing::warn!("interrupted: every robot brakes, the run ends");
}

impl Bodies for HardwareBodies {
    fn poses(&self) -> Vec<Pose> {
        let snap = self.board.snapshot();
        *self.frame_seen.lock().expect("frame lock") = snap.iter().map(|(_, at)| *at).collect();
        snap.iter()
            .zip(&self.starts)
            .map(|((p, _), start)| p.unwrap_or(*start))
            .collect()
    }

    fn fallen(&self) -> Vec<bool> {
        vec![false; self.ids.len()]
    }

    fn available(&self) -> Vec<bool> {
        let now = Instant::now();
        (0..self.ids.len())
            .map(|k| {
                self.board
                    .seen(k)
                    .is_some_and(|t| now.saturating_duration_since(t) <= TRACKER_WATCHDOG)
                    && self.link.connected(k)
            })
            .collect()
    }

    fn command(&mut self, robot: usize, _tick: u64, pwm: Pwm) {
        let seen = self.frame_seen.lock().expect("frame lock")[robot];
        self.link.command(robot, pwm, seen);
    }

    fn release(&mut self, robots: &[usize]) {
        if !self.released_once {
            let ids: Vec<String> = robots.iter().map(|&k| self.ids[k].to_string()).collect();
            tracing::warn!(
                robots = %ids.join(" "),
                "the coordinator asked to decouple robots: these robots have no release mechanism, nothing is done"
            );
            self.released_once = true;
        }
    }

    fn step(&mut self, pwm: &[Option<Pwm>]) {
        for (k, p) in pwm.iter().enumerate() {
            if p.is_none() {
                self.link.silent(k);
            }
        }
    }

    fn emergency_stop(&mut self) {
        self.link.emergency_stop();
    }

    fn interrupted(&self) -> bool {
        self.interrupted.load(Ordering::SeqCst)
    }

    fn counts(&self) -> BodyCounts {
        BodyCounts::default()
    }
}

impl Drop for HardwareBodies {
    /// Every robot brakes before the process ends (and the runtime with its sockets goes).
    fn drop(&mut self) {
        let unconfirmed = self.link.brake_all(BRAKE_PATIENCE);
        for k in unconfirmed {
            tracing::error!(robot = %self.ids[k], "robot did not confirm its brake before exit");
        }
    }
}
