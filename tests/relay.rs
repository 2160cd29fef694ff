//! A link with delay and loss between two UDP peers, for the tests of a swarm across hosts:
//! this kernel has no netem, so the test puts this relay in the link. Every datagram either way
//! is held `delay` and, while loss is on, dropped with probability `loss` by a seeded generator.
//! zenoh over UDP sends each batch of messages as one datagram, so what is lost is whole
//! messages, as on a lossy radio link (a TCP stream cut short mid-message would end the session
//! instead).

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What one direction of the relay did.
#[derive(Debug, Clone, Copy, Default)]
pub struct Counts {
    pub passed: u64,
    pub dropped: u64,
}

/// The delay and loss of a [`Relay`].
#[derive(Debug, Clone, Copy)]
pub struct Impair {
    pub delay: Duration,
    pub loss: f64,
    pub seed: u64,
}

/// A running relay: one thread per direction.
pub struct Relay {
    stop: Arc<AtomicBool>,
    lossy: Arc<AtomicBool>,
    threads: Vec<JoinHandle<Counts>>,
}

impl Relay {
    /// Starts the relay in network namespace `netns` (a name under /run/netns): it takes
    /// datagrams from one peer on `listen` and sends them on to `to`, and the answers back.
    /// Loss is off until [`Relay::lose`].
    pub fn start(netns: &str, listen: SocketAddr, to: SocketAddr, impair: Impair) -> Relay {
        let (down, up) = sockets_in(netns, listen, to);
        let stop = Arc::new(AtomicBool::new(false));
        let lossy = Arc::new(AtomicBool::new(false));
        let peer = Arc::new(Mutex::new(None));
        let out = Way {
            from: down.try_clone().expect("socket clones"),
            to: up.try_clone().expect("socket clones"),
            peer: Arc::clone(&peer),
            learn: true,
        };
        let back = Way {
            from: up,
            to: down,
            peer,
            learn: false,
        };
        let threads = [
            (out, impair.seed),
            (back, impair.seed ^ 0x9e37_79b9_7f4a_7c15),
        ]
        .into_iter()
        .map(|(way, seed)| {
            let (stop, lossy) = (Arc::clone(&stop), Arc::clone(&lossy));
            let impair = Impair { seed, ..impair };
            std::thread::spawn(move || way.run(impair, &stop, &lossy))
        })
        .collect();
        Relay {
            stop,
            lossy,
            threads,
        }
    }

    /// From now on, datagrams are lost.
    pub fn lose(&self) {
        self.lossy.store(true, Ordering::Relaxed);
    }

    /// Stops both directions: what each did, outward (to `to`) first.
    pub fn finish(mut self) -> [Counts; 2] {
        self.stop.store(true, Ordering::Relaxed);
        let mut counts = std::mem::take(&mut self.threads)
            .into_iter()
            .map(|t| t.join().expect("relay runs"));
        [
            counts.next().unwrap_or_default(),
            counts.next().unwrap_or_default(),
        ]
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// The two sockets, made in `netns` by a thread of their own (a socket stays in the namespace
/// it was made in; the thread that entered it ends with it).
fn sockets_in(netns: &str, listen: SocketAddr, to: SocketAddr) -> (UdpSocket, UdpSocket) {
    let path = format!("/run/netns/{netns}");
    std::thread::spawn(move || {
        let ns = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        // SAFETY: setns on a file descriptor that stays open for the call; it moves only this
        // thread into the network namespace.
        let r = unsafe { libc::setns(ns.as_raw_fd(), libc::CLONE_NEWNET) };
        assert_eq!(r, 0, "setns {path}: {}", std::io::Error::last_os_error());
        let down = UdpSocket::bind(listen).unwrap_or_else(|e| panic!("bind {listen}: {e}"));
        let up = UdpSocket::bind("0.0.0.0:0").expect("an upstream socket");
        up.connect(to)
            .unwrap_or_else(|e| panic!("connect {to}: {e}"));
        for s in [&down, &up] {
            s.set_read_timeout(Some(Duration::from_millis(1)))
                .expect("read timeout");
        }
        (down, up)
    })
    .join()
    .expect("the relay's sockets")
}

/// One direction: from `from` to `to` (outward, `to` is connected) or back to the peer that
/// last sent outward (`learn` on the outward way).
struct Way {
    from: UdpSocket,
    to: UdpSocket,
    peer: Arc<Mutex<Option<SocketAddr>>>,
    learn: bool,
}

impl Way {
    fn run(self, impair: Impair, stop: &AtomicBool, lossy: &AtomicBool) -> Counts {
        let mut rng = impair.seed.max(1);
        let mut held: VecDeque<(Instant, Vec<u8>)> = VecDeque::new();
        let mut counts = Counts::default();
        let mut buf = vec![0u8; 65_536];
        while !stop.load(Ordering::Relaxed) {
            if let Ok((n, from)) = self.from.recv_from(&mut buf) {
                if self.learn {
                    *self.peer.lock().expect("peer") = Some(from);
                }
                if lossy.load(Ordering::Relaxed) && uniform(&mut rng) < impair.loss {
                    counts.dropped += 1;
                } else {
                    held.push_back((Instant::now() + impair.delay, buf[..n].to_vec()));
                }
            }
            // The delay is the same for every datagram: the queue stays in order.
            while held.front().is_some_and(|(due, _)| *due <= Instant::now()) {
                let (_, bytes) = held.pop_front().expect("a datagram");
                let sent = if self.learn {
                    self.to.send(&bytes)
                } else {
                    let peer = *self.peer.lock().expect("peer");
                    peer.map_or(Ok(0), |p| self.to.send_to(&bytes, p))
                };
                if sent.is_ok() {
                    counts.passed += 1;
                }
            }
        }
        counts
    }
}

/// A uniform draw in [0, 1) from xorshift64*.
fn uniform(state: &mut u64) -> f64 {
    *state ^= *state >> 12;
    *state ^= *state << 25;
    *state ^= *state >> 27;
    (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
}
