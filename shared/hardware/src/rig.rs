//! One robot on the bench for `puzzle calibrate`: the hardware file's base station and the
//! tracker's receiver, as the world starts them. Every robot of the file is served, so that
//! the others, if on, stay connected and braked (no command comes for them) rather than
//! knock again and again. [`Rig::hold`] drives
//! one PWM pair for a while and returns the poses the tracker reported after the transient;
//! the link's watchdogs stay in force (a robot the tracker loses brakes), SIGINT and SIGTERM
//! brake it, and so does dropping the rig.

use crate::config::{HardwareConfig, RobotHardware};
use crate::link::{RobotLink, WheelPwm};
use crate::tracker::{PoseBoard, TrackerStats};
use puzzle_shared::{Pose, Pwm};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The command is sent again this often, well inside the link's command watchdog (each one
/// goes on the wire: more often would only queue requests).
const RESEND: Duration = Duration::from_millis(20);
/// The tracker's board is read this often, so that a 100 Hz stream loses few frames.
const POLL: Duration = Duration::from_millis(4);
/// The tracker silent this long during a hold ends the calibration (the link has braked the
/// robot long before, at its tracker watchdog).
const SILENCE: Duration = Duration::from_secs(1);
/// How long the end waits for the robot to confirm its brake.
const BRAKE_PATIENCE: Duration = Duration::from_millis(500);

/// Why the rig could not go on; each names what and where.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The runtime, the base station or the tracker's receiver did not start.
    #[error(transparent)]
    Start(#[from] crate::bodies::HardwareError),
    #[error(
        "robot {id} ({address}) did not connect to the base station on {listen} within {secs} s: is it on, and is link.listen the address its firmware connects to?"
    )]
    NotConnected {
        id: u32,
        address: std::net::IpAddr,
        listen: SocketAddr,
        secs: u64,
    },
    #[error(
        "the tracker is silent: no frame with rigid body {rigid_body} came to {listen} (tracker.listen) within {secs:.1} s ({frames} frames decoded, {garbage} datagrams not NatNet {major}.{minor})"
    )]
    TrackerSilent {
        rigid_body: i32,
        listen: SocketAddr,
        secs: f64,
        frames: u64,
        garbage: u64,
        major: u8,
        minor: u8,
    },
    #[error("robot {id}'s link dropped during a hold")]
    Dropped { id: u32 },
    #[error("interrupted: the robot braked")]
    Interrupted,
}

/// One robot's link and tracker.
pub struct Rig {
    link: Arc<dyn RobotLink + Sync>,
    board: Arc<PoseBoard>,
    tracker: Arc<Mutex<TrackerStats>>,
    hw: HardwareConfig,
    robot: RobotHardware,
    /// The robot's index in the file (its slot on the board and the link).
    k: usize,
    interrupted: Arc<AtomicBool>,
    /// Runs the link's and the tracker's tasks: the last field, so it goes after the brake.
    _runtime: tokio::runtime::Runtime,
}

impl Rig {
    /// Starts the base station and the tracker's receiver, then waits up to `patience` for
    /// robot `k` of the file to connect and to be tracked.
    pub fn start(hw: &HardwareConfig, k: usize, patience: Duration) -> Result<Self, RigError> {
        let robot = &hw.robots[k];
        let crate::bodies::Started {
            runtime: rt,
            board,
            link,
            tracker,
            interrupted,
        } = crate::bodies::start_hardware(hw, "calibrate")?;
        let rig = Self {
            link,
            board,
            tracker,
            hw: hw.clone(),
            robot: robot.clone(),
            k,
            interrupted,
            _runtime: rt,
        };
        rig.await_robot(patience)?;
        Ok(rig)
    }

    fn await_robot(&self, patience: Duration) -> Result<(), RigError> {
        let t0 = Instant::now();
        while !(self.link.connected(self.k) && self.board.seen(self.k).is_some()) {
            self.check_interrupt()?;
            if t0.elapsed() >= patience {
                return Err(if self.link.connected(self.k) {
                    self.silent(patience)
                } else {
                    RigError::NotConnected {
                        id: self.robot.id.0,
                        address: self.robot.address,
                        listen: self.hw.link.listen,
                        secs: patience.as_secs(),
                    }
                });
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    fn silent(&self, for_: Duration) -> RigError {
        let stats = *self.tracker.lock().expect("stats lock");
        RigError::TrackerSilent {
            rigid_body: self.robot.rigid_body,
            listen: self.hw.tracker.listen,
            secs: for_.as_secs_f64(),
            frames: stats.frames,
            garbage: stats.garbage,
            major: self.hw.tracker.version.0,
            minor: self.hw.tracker.version.1,
        }
    }

    fn check_interrupt(&self) -> Result<(), RigError> {
        if self.interrupted.load(Ordering::SeqCst) {
            Err(RigError::Interrupted)
        } else {
            Ok(())
        }
    }

    /// Drives `pwm` for `hold`, then brakes for `brake`; returns the tracked poses from
    /// `settle` into the hold on, as (seconds since the hold began, pose).
    pub fn hold(
        &self,
        pwm: WheelPwm,
        hold: Duration,
        settle: Duration,
        brake: Duration,
    ) -> Result<Vec<(f64, Pose)>, RigError> {
        let t0 = Instant::now();
        let mut samples = Vec::new();
        let mut last: Option<Instant> = None;
        let command = Pwm {
            left: f64::from(pwm.left),
            right: f64::from(pwm.right),
        };
        let mut sent: Option<Instant> = None;
        while t0.elapsed() < hold {
            self.check_interrupt()?;
            if sent.is_none_or(|at| at.elapsed() >= RESEND) {
                self.link.command(self.k, command, None);
                sent = Some(Instant::now());
            }
            if !self.link.connected(self.k) {
                return Err(RigError::Dropped {
                    id: self.robot.id.0,
                });
            }
            let (pose, at) = self.board.snapshot()[self.k];
            if let (Some(pose), Some(at)) = (pose, at) {
                if at.saturating_duration_since(t0) >= settle && last != Some(at) {
                    samples.push((at.duration_since(t0).as_secs_f64(), pose));
                }
                last = Some(at);
            }
            if last.is_none_or(|at| at.elapsed() > SILENCE) {
                return Err(self.silent(SILENCE));
            }
            std::thread::sleep(POLL);
        }
        let t1 = Instant::now();
        while t1.elapsed() < brake {
            self.check_interrupt()?;
            self.link.command(self.k, Pwm::default(), None);
            std::thread::sleep(RESEND);
        }
        Ok(samples)
    }
}

impl Drop for Rig {
    /// The robot brakes before the rig goes, however the calibration ended.
    fn drop(&mut self) {
        if !self.link.brake_all(BRAKE_PATIENCE).is_empty() {
            tracing::error!(robot = %self.robot.id, "robot did not confirm its brake before exit");
        }
    }
}
