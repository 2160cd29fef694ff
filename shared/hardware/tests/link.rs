//! The base station against scripted robots over real TCP on loopback: each test robot
//! connects from an address of its own (127.0.0.x) and reads the firmware's requests byte for
//! byte, answering as told — on time, late, with garbage, or not at all.

use puzzle_hardware::link::{BaseStation, LinkStats, RobotLink, WheelPwm};
use puzzle_hardware::puzzlebot::{PuzzleBot, answer, parse_request};
use puzzle_hardware::tracker::PoseBoard;
use puzzle_shared::{Pose, Pwm};
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

/// Any wait of these tests ends here: a robot that hears nothing for this long has hung.
const PATIENCE: Duration = Duration::from_secs(10);

/// A base station for robots at 127.0.0.<octet>, with a tracker that sees each robot while
/// its flag is set.
struct Bench {
    rt: tokio::runtime::Runtime,
    link: BaseStation<PuzzleBot>,
    tracked: Vec<Arc<AtomicBool>>,
}

impl Bench {
    fn new(octets: &[u8]) -> Self {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("runtime");
        let board = Arc::new(PoseBoard::new(octets.len()));
        let robots = octets
            .iter()
            .map(|&o| IpAddr::from([127, 0, 0, o]))
            .collect();
        let link = BaseStation::start(
            rt.handle(),
            "127.0.0.1:0".parse().unwrap(),
            robots,
            PuzzleBot,
            Arc::clone(&board),
        )
        .expect("base station listens");
        let tracked: Vec<Arc<AtomicBool>> = octets
            .iter()
            .map(|_| Arc::new(AtomicBool::new(true)))
            .collect();
        let flags = tracked.clone();
        rt.spawn(async move {
            loop {
                for (k, f) in flags.iter().enumerate() {
                    if f.load(Ordering::SeqCst) {
                        board.update(k, Pose::new(0.0, 0.0, 0.0), Instant::now());
                    }
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        });
        Self { rt, link, tracked }
    }

    fn robot(&self, octet: u8) -> Robot {
        let base = self.link.local_addr();
        let stream = self.rt.block_on(async move {
            let s = TcpSocket::new_v4().unwrap();
            s.bind(SocketAddr::new(IpAddr::from([127, 0, 0, octet]), 0))
                .expect("bind a robot's address");
            s.connect(base).await.expect("connect to the base station")
        });
        Robot { stream }
    }

    fn stats(&self) -> LinkStats {
        self.link.stats()
    }

    /// Waits until `what` holds of the stats.
    fn until(&self, what: impl Fn(&LinkStats) -> bool) -> LinkStats {
        let t0 = Instant::now();
        loop {
            let s = self.stats();
            if what(&s) {
                return s;
            }
            assert!(t0.elapsed() < PATIENCE, "stats never came: {s:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

struct Robot {
    stream: TcpStream,
}

impl Robot {
    /// The next request's bytes (one read: the base station sends one request at a time).
    fn request(&mut self, b: &Bench) -> Vec<u8> {
        b.rt.block_on(async {
            let mut buf = [0u8; 64];
            let n = tokio::time::timeout(PATIENCE, self.stream.read(&mut buf))
                .await
                .expect("a request comes")
                .expect("read");
            buf[..n].to_vec()
        })
    }

    /// Bytes that come within `wait`, if any.
    fn maybe_request(&mut self, b: &Bench, wait: Duration) -> Option<Vec<u8>> {
        b.rt.block_on(async {
            let mut buf = [0u8; 64];
            match tokio::time::timeout(wait, self.stream.read(&mut buf)).await {
                Ok(Ok(n)) => Some(buf[..n].to_vec()),
                _ => None,
            }
        })
    }

    fn send(&mut self, b: &Bench, bytes: &[u8]) {
        b.rt.block_on(self.stream.write_all(bytes)).expect("write");
    }

    /// Reads a request, applies it and answers as the firmware does; returns it.
    fn serve(&mut self, b: &Bench) -> WheelPwm {
        let req = self.request(b);
        let p = parse_request(&req).unwrap_or_else(|| panic!("a request: {req:?}"));
        self.send(b, &answer(p));
        p
    }

    /// Serves requests until one equals `want`; returns when it came.
    fn serve_until(&mut self, b: &Bench, want: WheelPwm) -> Instant {
        let t0 = Instant::now();
        loop {
            if self.serve(b) == want {
                return Instant::now();
            }
            assert!(t0.elapsed() < PATIENCE, "never received {want:?}");
        }
    }
}

fn pwm(left: f64, right: f64) -> Pwm {
    Pwm { left, right }
}

const GO: WheelPwm = WheelPwm {
    left: 100,
    right: -35,
};

#[test]
fn requests_and_answers_are_the_firmware_s_bytes() {
    let b = Bench::new(&[11]);
    let mut r = b.robot(11);
    assert_eq!(
        r.request(&b),
        b"0,0",
        "a robot is braked until its agent speaks"
    );
    r.send(&b, b"0000,0000");
    b.link.command(0, pwm(100.4, -35.2), None);
    assert_eq!(r.request(&b), b"100,-35", "rounded integers, no terminator");
    r.send(&b, b"0100,-035");
    b.link.command(0, pwm(900.0, -251.0), None);
    assert_eq!(r.request(&b), b"250,-250", "clamped to the firmware's ±250");
    r.send(&b, b"0250,-250");
    let s = b.until(|s| s.answers == 3);
    assert_eq!((s.garbage, s.late, s.dropped, s.mismatched), (0, 0, 0, 0));
    assert_eq!(s.connections, 1);
    assert!(b.link.connected(0));
}

#[test]
fn a_late_answer_is_counted_and_nothing_is_sent_over_it() {
    let b = Bench::new(&[12]);
    let mut r = b.robot(12);
    r.serve(&b);
    b.link.command(0, pwm(100.0, -35.0), None);
    assert_eq!(r.request(&b), b"100,-35");
    b.link.command(0, pwm(120.0, 120.0), None);
    // The robot holds its answer past the late mark: nothing more may come meanwhile, or the
    // firmware would read two requests as one.
    assert_eq!(r.maybe_request(&b, Duration::from_millis(80)), None);
    r.send(&b, b"0100,-035");
    assert_eq!(
        r.request(&b),
        b"120,120",
        "the next request follows the late answer"
    );
    r.send(&b, b"0120,0120");
    let s = b.until(|s| s.answers == 3);
    assert_eq!((s.late, s.dropped), (1, 0));
}

#[test]
fn garbage_answers_are_counted_and_change_nothing_sent() {
    let b = Bench::new(&[13]);
    let mut r = b.robot(13);
    r.serve(&b);
    b.link.command(0, pwm(100.0, -35.0), None);
    assert_eq!(r.request(&b), b"100,-35");
    r.send(&b, b"0250,02x0");
    b.until(|s| s.garbage == 1);
    b.link.command(0, pwm(60.0, 60.0), None);
    // (The watchdog's brake may come first on a slow machine.)
    r.serve_until(
        &b,
        WheelPwm {
            left: 60,
            right: 60,
        },
    );
    let s = b.until(|s| s.answers >= 2);
    assert_eq!((s.garbage, s.dropped), (1, 0));
}

#[test]
fn a_silent_robot_is_dropped_and_taken_back_when_it_connects_again() {
    let b = Bench::new(&[14]);
    let mut r = b.robot(14);
    r.serve(&b);
    b.link.command(0, pwm(80.0, 80.0), None);
    assert_eq!(r.request(&b), b"80,80");
    // No answer at all: the connection is dropped.
    let s = b.until(|s| s.dropped == 1);
    assert!(!b.link.connected(0));
    assert_eq!(s.late, 0, "never answered, so never late");
    drop(r);
    let mut again = b.robot(14);
    b.until(|s| s.connections == 2);
    assert!(b.link.connected(0));
    b.link.command(0, pwm(70.0, 70.0), None);
    again.serve_until(
        &b,
        WheelPwm {
            left: 70,
            right: 70,
        },
    );
    // A robot that closes its end is dropped too.
    drop(again);
    b.until(|s| s.dropped == 2);
}

#[test]
fn a_peer_at_no_robot_s_address_is_refused() {
    let b = Bench::new(&[15]);
    let mut stranger = b.robot(99);
    let got = stranger.maybe_request(&b, PATIENCE);
    assert_eq!(got, Some(Vec::new()), "closed without a request");
    b.until(|s| s.unknown_peers == 1);
}

#[test]
fn the_watchdog_brakes_a_robot_whose_agent_is_silent_for_100_ms() {
    let b = Bench::new(&[16]);
    let mut r = b.robot(16);
    r.serve(&b);
    let commanded = Instant::now();
    b.link.command(0, pwm(100.0, -35.0), None);
    assert_eq!(r.serve(&b), GO);
    let braked = r.serve_until(&b, WheelPwm::BRAKE);
    assert!(
        braked.duration_since(commanded) >= Duration::from_millis(100),
        "braked after {:?}, before the watchdog's 100 ms",
        braked.duration_since(commanded)
    );
    let s = b.until(|s| s.brakes_silent >= 1);
    assert_eq!(s.brakes_lost, 0);
    // A fresh command drives again.
    b.link.command(0, pwm(100.0, -35.0), None);
    r.serve_until(&b, GO);
}

#[test]
fn a_robot_the_tracker_lost_for_200_ms_brakes_though_its_agent_speaks() {
    let b = Bench::new(&[17]);
    let mut r = b.robot(17);
    r.serve(&b);
    b.link.command(0, pwm(100.0, -35.0), None);
    r.serve_until(&b, GO);
    let lost = Instant::now();
    b.tracked[0].store(false, Ordering::SeqCst);
    // The agent keeps commanding; the brake comes anyway, no sooner than 200 ms.
    let feeder = {
        let stop = Arc::new(AtomicBool::new(false));
        let s2 = Arc::clone(&stop);
        let link = &b.link;
        std::thread::scope(|sc| {
            sc.spawn(|| {
                while !s2.load(Ordering::SeqCst) {
                    link.command(0, pwm(100.0, -35.0), None);
                    std::thread::sleep(Duration::from_millis(10));
                }
            });
            let braked = r.serve_until(&b, WheelPwm::BRAKE);
            stop.store(true, Ordering::SeqCst);
            braked
        })
    };
    assert!(feeder.duration_since(lost) >= Duration::from_millis(190));
    let s = b.until(|s| s.brakes_lost == 1);
    assert_eq!(s.brakes_silent, 0, "{s:?}");
}

#[test]
fn the_emergency_stop_brakes_every_robot_and_holds() {
    let b = Bench::new(&[18, 19]);
    let mut r1 = b.robot(18);
    let mut r2 = b.robot(19);
    r1.serve(&b);
    r2.serve(&b);
    b.link.command(0, pwm(100.0, -35.0), None);
    b.link.command(1, pwm(100.0, -35.0), None);
    r1.serve_until(&b, GO);
    r2.serve_until(&b, GO);
    b.link.emergency_stop();
    r1.serve_until(&b, WheelPwm::BRAKE);
    r2.serve_until(&b, WheelPwm::BRAKE);
    // Commands after the stop are not sent: what is resent is the brake.
    b.link.command(0, pwm(100.0, -35.0), None);
    assert_eq!(r1.serve(&b), WheelPwm::BRAKE);
    assert!(b.link.brake_all(Duration::from_secs(1)).is_empty());
    assert!(b.stats().brakes_stop >= 2);
}
