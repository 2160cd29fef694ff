//! The robots' motor links: a [`Firmware`] says how one robot's firmware is spoken to (the
//! PuzzleBot's in [`crate::puzzlebot`]), and the [`BaseStation`] serves every robot's TCP
//! connection with it — one tokio task per connection — behind the [`RobotLink`] the world's
//! bodies drive. The base station enforces what the firmware lacks (it has no feedback and no
//! command watchdog: it drives its last PWM until told otherwise):
//!
//! - a robot whose agent has sent nothing for [`COMMAND_WATCHDOG`] brakes;
//! - a robot the tracker has not seen for [`TRACKER_WATCHDOG`] brakes;
//! - every robot brakes on the emergency stop, and on exit (the bodies' `Drop`);
//! - one request at a time is on the wire: the firmware reads text without a terminator, so two
//!   requests sent back to back could run together into one bad number;
//! - an answer that does not parse, comes late or never, or a dropped connection is logged and
//!   counted ([`LinkStats`]) and changes nothing that is sent; a robot that connects again is
//!   served again (its newer connection replaces the old one).

use crate::tracker::PoseBoard;
use puzzle_shared::Pwm;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Notify;

/// A robot whose agent has sent nothing for this long brakes.
pub const COMMAND_WATCHDOG: Duration = Duration::from_millis(100);
/// A robot the tracker has not seen for this long brakes (and is not available to the plan).
pub const TRACKER_WATCHDOG: Duration = Duration::from_millis(200);
/// An answer that has not come by then is late (counted; the link keeps waiting for it).
pub const LATE_AFTER: Duration = Duration::from_millis(50);
/// A robot that has not answered by then is dropped: it has to connect again.
pub const DROP_AFTER: Duration = Duration::from_millis(300);
/// What a robot is told is sent again this often even when nothing changed, so that a brake
/// reaches a robot that missed it.
pub const RESEND_EVERY: Duration = Duration::from_millis(100);
/// How often each connection checks its watchdogs between commands.
const CHECK_EVERY: Duration = Duration::from_millis(5);

/// Wheel PWM as the firmware takes it: integers, counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct WheelPwm {
    pub left: i32,
    pub right: i32,
}

impl WheelPwm {
    /// Both wheels zero: the firmware brakes.
    pub const BRAKE: WheelPwm = WheelPwm { left: 0, right: 0 };

    /// The nearest integers within ±`max` (a non-finite value drives nothing).
    pub fn from_pwm(p: Pwm, max: i32) -> Self {
        let wheel = |m: f64| {
            if m.is_finite() {
                (m.round() as i32).clamp(-max, max)
            } else {
                0
            }
        };
        WheelPwm {
            left: wheel(p.left),
            right: wheel(p.right),
        }
    }
}

/// An answer that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BadAnswer {
    #[error("malformed answer {0:?}")]
    Malformed(Vec<u8>),
}

/// How one firmware is spoken to over a byte stream: one request, one answer of fixed length.
pub trait Firmware: Send + Sync + 'static {
    /// The bytes asking the robot to drive `pwm`.
    fn request(&self, pwm: WheelPwm) -> Vec<u8>;
    /// The length of every answer, bytes.
    fn answer_len(&self) -> usize;
    /// The PWM the robot says it applied.
    fn parse_answer(&self, bytes: &[u8]) -> Result<WheelPwm, BadAnswer>;
    /// The largest |PWM| it takes.
    fn max_pwm(&self) -> i32;
}

/// What the world's bodies ask of the robots' links (robots by scenario index).
pub trait RobotLink: Send {
    /// The agent's command, as it comes; `pose_at` is when the tracker frame it answers came
    /// (for the latency measurement).
    fn command(&self, robot: usize, pwm: Pwm, pose_at: Option<Instant>);
    /// The robot's agent has sent nothing fresh: brake now.
    fn silent(&self, robot: usize);
    /// The robot is connected now.
    fn connected(&self, robot: usize) -> bool;
    /// Every robot brakes now and stays braked.
    fn emergency_stop(&self);
    /// Brakes every robot and waits until each connected one has answered its brake, for at
    /// most `patience`; returns the robots (indices) that did not confirm.
    fn brake_all(&self, patience: Duration) -> Vec<usize>;
    fn stats(&self) -> LinkStats;
    /// Tracker frame → PWM on the wire, µs, for every command sent.
    fn latencies_us(&self) -> Vec<u64>;
}

/// What the links counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LinkStats {
    /// Requests written.
    pub requests: u64,
    /// Answers that parsed.
    pub answers: u64,
    /// Answers that came after [`LATE_AFTER`].
    pub late: u64,
    /// Answers that did not parse, and bytes a robot sent unasked.
    pub garbage: u64,
    /// Answers that parsed but named another PWM than the one sent.
    pub mismatched: u64,
    /// Connections lost: closed by the robot, broken, or dropped for not answering.
    pub dropped: u64,
    /// Connections accepted from a robot, the first included.
    pub connections: u64,
    /// Connections from an address no robot has (closed at once).
    pub unknown_peers: u64,
    /// Times a robot was braked because its agent was silent, the tracker lost it, or on the
    /// emergency stop.
    pub brakes_silent: u64,
    pub brakes_lost: u64,
    pub brakes_stop: u64,
}

/// Why a robot is braked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Brake {
    Stop,
    Lost,
    Silent,
}

/// What a robot should drive now: brake on the emergency stop, when the tracker lost it for
/// [`TRACKER_WATCHDOG`], or when its newest command is older than [`COMMAND_WATCHDOG`] (or
/// none came); its command otherwise.
pub fn decide(
    now: Instant,
    command: Option<(Instant, WheelPwm)>,
    seen: Option<Instant>,
    stopped: bool,
) -> Result<WheelPwm, Brake> {
    if stopped {
        return Err(Brake::Stop);
    }
    if seen.is_none_or(|t| now.saturating_duration_since(t) > TRACKER_WATCHDOG) {
        return Err(Brake::Lost);
    }
    match command {
        Some((at, pwm)) if now.saturating_duration_since(at) <= COMMAND_WATCHDOG => Ok(pwm),
        _ => Err(Brake::Silent),
    }
}

/// The newest command of a robot.
#[derive(Debug, Clone, Copy)]
struct Newest {
    pwm: WheelPwm,
    at: Instant,
    /// Counts commands, so each goes on the wire once even when equal to the last.
    seq: u64,
    pose_at: Option<Instant>,
}

#[derive(Debug, Default)]
struct Slot {
    newest: Option<Newest>,
    /// Counts connections: a task serving an older one stops.
    generation: u64,
    connected: bool,
    /// What the robot last said it applied.
    applied: Option<WheelPwm>,
}

struct Shared<F> {
    firmware: F,
    robots: Vec<IpAddr>,
    slots: Vec<Mutex<Slot>>,
    wake: Vec<Notify>,
    stopped: AtomicBool,
    board: Arc<PoseBoard>,
    stats: Mutex<LinkStats>,
    latency_us: Mutex<Vec<u64>>,
}

impl<F> Shared<F> {
    fn count(&self, f: impl FnOnce(&mut LinkStats)) {
        f(&mut self.stats.lock().expect("stats lock"));
    }

    fn slot(&self, k: usize) -> std::sync::MutexGuard<'_, Slot> {
        self.slots[k].lock().expect("slot lock")
    }
}

/// The base station: listens for the robots, one task per connection.
pub struct BaseStation<F: Firmware> {
    shared: Arc<Shared<F>>,
    local: SocketAddr,
}

impl<F: Firmware> BaseStation<F> {
    /// Listens on `listen` (on the runtime of `rt`); `robots[k]` is robot k's address.
    pub fn start(
        rt: &tokio::runtime::Handle,
        listen: SocketAddr,
        robots: Vec<IpAddr>,
        firmware: F,
        board: Arc<PoseBoard>,
    ) -> std::io::Result<Self> {
        let std_listener = std::net::TcpListener::bind(listen)?;
        std_listener.set_nonblocking(true)?;
        let local = std_listener.local_addr()?;
        let n = robots.len();
        let shared = Arc::new(Shared {
            firmware,
            robots,
            slots: (0..n).map(|_| Mutex::default()).collect(),
            wake: (0..n).map(|_| Notify::new()).collect(),
            stopped: AtomicBool::new(false),
            board,
            stats: Mutex::default(),
            latency_us: Mutex::default(),
        });
        let _guard = rt.enter();
        let listener = TcpListener::from_std(std_listener)?;
        rt.spawn(accept(listener, Arc::clone(&shared)));
        Ok(Self { shared, local })
    }

    /// Where it listens.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }
}

impl<F: Firmware> RobotLink for BaseStation<F> {
    fn command(&self, robot: usize, pwm: Pwm, pose_at: Option<Instant>) {
        let pwm = WheelPwm::from_pwm(pwm, self.shared.firmware.max_pwm());
        {
            let mut s = self.shared.slot(robot);
            let seq = s.newest.map_or(1, |n| n.seq + 1);
            s.newest = Some(Newest {
                pwm,
                at: Instant::now(),
                seq,
                pose_at,
            });
        }
        self.shared.wake[robot].notify_one();
    }

    fn silent(&self, robot: usize) {
        if self.shared.slot(robot).newest.take().is_some() {
            self.shared.wake[robot].notify_one();
        }
    }

    fn connected(&self, robot: usize) -> bool {
        self.shared.slot(robot).connected
    }

    fn emergency_stop(&self) {
        self.shared.stopped.store(true, Ordering::SeqCst);
        for w in &self.shared.wake {
            w.notify_one();
        }
    }

    fn brake_all(&self, patience: Duration) -> Vec<usize> {
        self.emergency_stop();
        let deadline = Instant::now() + patience;
        loop {
            let unconfirmed: Vec<usize> = (0..self.shared.slots.len())
                .filter(|&k| {
                    let s = self.shared.slot(k);
                    s.connected && s.applied != Some(WheelPwm::BRAKE)
                })
                .collect();
            if unconfirmed.is_empty() || Instant::now() >= deadline {
                return unconfirmed;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn stats(&self) -> LinkStats {
        *self.shared.stats.lock().expect("stats lock")
    }

    fn latencies_us(&self) -> Vec<u64> {
        self.shared.latency_us.lock().expect("latency lock").clone()
    }
}

/// Accepts the robots' connections: a peer is the robot with its address; anyone else is
/// closed at once.
async fn accept<F: Firmware>(listener: TcpListener, shared: Arc<Shared<F>>) {
    loop {
        let (stream, peer) = match listener.accept().await {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!("base station: accept failed: {e}");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let Some(k) = shared.robots.iter().position(|a| *a == peer.ip()) else {
            tracing::warn!(%peer, "base station: a connection from no robot's address, closed");
            shared.count(|c| c.unknown_peers += 1);
            continue;
        };
        let generation = {
            let mut s = shared.slot(k);
            s.generation += 1;
            s.connected = true;
            s.applied = None;
            s.generation
        };
        shared.count(|c| c.connections += 1);
        tracing::info!(robot = k, %peer, "robot connected");
        tokio::spawn(serve(stream, k, generation, Arc::clone(&shared)));
    }
}

/// Why a connection ended.
#[derive(Debug)]
enum Ended {
    /// A newer connection of the same robot took over.
    Replaced,
    Dropped(String),
}

/// Serves one robot's connection until it drops or a newer one replaces it.
async fn serve<F: Firmware>(
    mut stream: TcpStream,
    k: usize,
    generation: u64,
    shared: Arc<Shared<F>>,
) {
    let _ = stream.set_nodelay(true);
    let ended = drive(&mut stream, k, generation, &shared).await;
    let current = {
        let mut s = shared.slot(k);
        let current = s.generation == generation;
        if current {
            s.connected = false;
        }
        current
    };
    if let Ended::Dropped(why) = ended {
        shared.count(|c| c.dropped += 1);
        if current {
            tracing::error!(
                robot = k,
                "robot link dropped ({why}): it can no longer be braked until it connects again"
            );
        }
    }
}

/// The connection's loop: wakes on a new command, the emergency stop or every
/// [`CHECK_EVERY`], decides what the robot should drive and sends it when it is new or has not
/// been sent for [`RESEND_EVERY`].
async fn drive<F: Firmware>(
    stream: &mut TcpStream,
    k: usize,
    generation: u64,
    shared: &Shared<F>,
) -> Ended {
    let mut sent: Option<(WheelPwm, u64, Instant)> = None;
    // A robot starts braked, for want of a command: that is not a watchdog's brake.
    let mut braked: Option<Brake> = Some(Brake::Silent);
    loop {
        tokio::select! {
            () = shared.wake[k].notified() => {}
            () = tokio::time::sleep(CHECK_EVERY) => {}
        }
        let now = Instant::now();
        let (newest, current) = {
            let s = shared.slot(k);
            (s.newest, s.generation == generation)
        };
        if !current {
            return Ended::Replaced;
        }
        let seen = shared.board.seen(k);
        let decision = decide(
            now,
            newest.map(|n| (n.at, n.pwm)),
            seen,
            shared.stopped.load(Ordering::SeqCst),
        );
        note_brake(shared, k, &mut braked, decision.err());
        let pwm = decision.unwrap_or(WheelPwm::BRAKE);
        let seq = if decision.is_ok() {
            newest.map_or(0, |n| n.seq)
        } else {
            0
        };
        let due = sent.is_none_or(|(p, q, at)| {
            p != pwm || q != seq || now.duration_since(at) >= RESEND_EVERY
        });
        if !due {
            continue;
        }
        let fresh = sent.is_none_or(|(_, q, _)| q != seq) && decision.is_ok();
        if let Err(e) = exchange(stream, k, pwm, shared).await {
            return Ended::Dropped(e);
        }
        if fresh && let Some(at) = newest.and_then(|n| n.pose_at) {
            let us = now.saturating_duration_since(at).as_micros() as u64;
            shared.latency_us.lock().expect("latency lock").push(us);
        }
        sent = Some((pwm, seq, now));
    }
}

/// Counts and logs a robot's change of braking state.
fn note_brake<F>(shared: &Shared<F>, k: usize, braked: &mut Option<Brake>, now: Option<Brake>) {
    if *braked == now {
        return;
    }
    match now {
        Some(Brake::Stop) => shared.count(|c| c.brakes_stop += 1),
        Some(Brake::Lost) => {
            tracing::warn!(robot = k, "tracker lost the robot: braked");
            shared.count(|c| c.brakes_lost += 1);
        }
        Some(Brake::Silent) => shared.count(|c| c.brakes_silent += 1),
        None => {}
    }
    *braked = now;
}

/// One request and its answer. Bytes the robot sent unasked are dropped first; an answer that
/// does not parse or comes late is counted; no answer by [`DROP_AFTER`] drops the connection.
async fn exchange<F: Firmware>(
    stream: &mut TcpStream,
    k: usize,
    pwm: WheelPwm,
    shared: &Shared<F>,
) -> Result<(), String> {
    let mut junk = [0u8; 256];
    loop {
        match stream.try_read(&mut junk) {
            Ok(0) => return Err("closed by the robot".into()),
            Ok(n) => {
                tracing::warn!(robot = k, bytes = n, "robot sent bytes unasked: dropped");
                shared.count(|c| c.garbage += 1);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
            Err(e) => return Err(e.to_string()),
        }
    }
    let sent_at = Instant::now();
    stream
        .write_all(&shared.firmware.request(pwm))
        .await
        .map_err(|e| e.to_string())?;
    shared.count(|c| c.requests += 1);
    let mut answer = vec![0u8; shared.firmware.answer_len()];
    let mut got = 0;
    while got < answer.len() {
        let left = (sent_at + DROP_AFTER).saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, stream.read(&mut answer[got..])).await {
            Err(_) => return Err(format!("no answer within {DROP_AFTER:?}")),
            Ok(Ok(0)) => return Err("closed by the robot".into()),
            Ok(Ok(n)) => got += n,
            Ok(Err(e)) => return Err(e.to_string()),
        }
    }
    if sent_at.elapsed() > LATE_AFTER {
        tracing::warn!(robot = k, after = ?sent_at.elapsed(), "robot answered late");
        shared.count(|c| c.late += 1);
    }
    match shared.firmware.parse_answer(&answer) {
        Ok(applied) => {
            shared.count(|c| {
                c.answers += 1;
                c.mismatched += u64::from(applied != pwm);
            });
            shared.slot(k).applied = Some(applied);
        }
        Err(e) => {
            tracing::warn!(robot = k, "{e}: ignored");
            shared.count(|c| c.garbage += 1);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decide_brakes_on_stop_loss_and_silence() {
        let t0 = Instant::now();
        let go = WheelPwm {
            left: 100,
            right: 90,
        };
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        assert_eq!(decide(at(50), Some((t0, go)), Some(t0), false), Ok(go));
        assert_eq!(decide(at(100), Some((t0, go)), Some(t0), false), Ok(go));
        assert_eq!(
            decide(at(101), Some((t0, go)), Some(at(100)), false),
            Err(Brake::Silent)
        );
        assert_eq!(decide(at(10), None, Some(t0), false), Err(Brake::Silent));
        assert_eq!(
            decide(at(201), Some((at(200), go)), Some(t0), false),
            Err(Brake::Lost)
        );
        assert_eq!(decide(at(1), Some((t0, go)), None, false), Err(Brake::Lost));
        assert_eq!(
            decide(at(1), Some((t0, go)), Some(t0), true),
            Err(Brake::Stop)
        );
    }

    #[test]
    fn pwm_is_rounded_and_clamped() {
        let w = |l: f64, r: f64| WheelPwm::from_pwm(Pwm { left: l, right: r }, 250);
        assert_eq!(
            w(100.4, -99.6),
            WheelPwm {
                left: 100,
                right: -100
            }
        );
        assert_eq!(
            w(900.0, -251.0),
            WheelPwm {
                left: 250,
                right: -250
            }
        );
        assert_eq!(w(f64::NAN, f64::INFINITY), WheelPwm::BRAKE);
    }
}
