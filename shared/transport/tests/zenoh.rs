//! The zenoh backend on loopback: the conformance suite, and liveness across a real SIGKILL.
//!
//! Only loopback addresses are used, multicast scouting is off, and every check gets a fresh
//! free port, so these tests neither see nor disturb anything else on the host or the network.

use puzzle_transport::Transport;
use puzzle_transport::conformance::run_all;
use puzzle_transport::zenoh_backend::{ZenohConfig, ZenohTransport};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Set (to the parent's listen endpoint) only in the child process of
/// [`killed_peer_token_disappears`].
const CHILD_CONNECT_ENV: &str = "PUZZLE_ZENOH_TEST_CHILD_CONNECT";
/// The liveness name the child declares.
const CHILD_NAME_ENV: &str = "PUZZLE_ZENOH_TEST_CHILD_NAME";
/// The test function that acts as the child.
const CHILD_TEST: &str = "child_holds_a_token_until_killed";
/// How long an orphaned child lives at most, should the parent itself die without killing it.
const CHILD_MAX_LIFE: Duration = Duration::from_secs(60);
/// The child's lease, ms: far longer than [`TOKEN_GONE_WAIT`], so only the closed link can end
/// its token within the wait.
const CHILD_LEASE_MS: u64 = 3_600_000;
/// How long the parent waits for the killed child's token to go.
const TOKEN_GONE_WAIT: Duration = Duration::from_secs(30);

/// A port that was free a moment ago on 127.0.0.1.
fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0");
    listener.local_addr().expect("local addr").port()
}

fn listener(port: u16) -> ZenohConfig {
    ZenohConfig {
        listen: vec![format!("tcp/127.0.0.1:{port}")],
        ..ZenohConfig::default()
    }
}

fn connector(port: u16) -> ZenohConfig {
    ZenohConfig {
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        ..ZenohConfig::default()
    }
}

#[test]
fn zenoh_backend_conforms() {
    // Every check starts with make(0): a new listener on a new port makes a new, isolated swarm.
    let mut port = 0;
    let mut opens = Vec::new();
    let mut make = |k: usize| -> Box<dyn Transport> {
        if k == 0 {
            port = free_port();
        }
        let config = if k == 0 {
            listener(port)
        } else {
            connector(port)
        };
        let t = Instant::now();
        let transport = ZenohTransport::new(&config).expect("open zenoh session");
        opens.push(t.elapsed());
        Box::new(transport)
    };
    let start = Instant::now();
    run_all(&mut make);
    let total = start.elapsed();
    let slowest = opens.iter().max().copied().unwrap_or_default();
    println!(
        "zenoh conformance: {total:?} for {} sessions (slowest open {slowest:?}): {opens:?}",
        opens.len()
    );
}

/// Publishes on `topic` from `tx` until `rx` receives it, for at most `limit`.
fn delivered(tx: &mut dyn Transport, rx: &mut dyn Transport, topic: &str, limit: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        tx.publish(topic, b"ping").expect("publish");
        if rx.recv(Duration::from_millis(20)).expect("recv").is_some() {
            return true;
        }
    }
    false
}

/// Processes that only connect to a hub do not reach each other in peer mode (the hub does not
/// relay between peers), but processes that also listen (port 0: any free port) are linked
/// directly by gossip, so they keep talking when the hub goes away.
#[test]
fn connectors_that_listen_form_a_mesh() {
    let port = free_port();
    let hub = ZenohTransport::new(&listener(port)).expect("open hub");
    let spoke = ZenohConfig {
        listen: vec!["tcp/127.0.0.1:0".into()],
        ..connector(port)
    };
    let mut a = ZenohTransport::new(&spoke).expect("open a");
    let mut b = ZenohTransport::new(&spoke).expect("open b");
    b.subscribe("puzzle/test/mesh").unwrap();
    a.declare_alive("puzzle/test/alive/a").unwrap();
    let start = Instant::now();
    assert!(
        delivered(&mut a, &mut b, "puzzle/test/mesh", Duration::from_secs(10)),
        "a -> b failed"
    );
    println!("mesh: a -> b after {:?}", start.elapsed());
    let name = "puzzle/test/alive/a";
    assert!(
        wait_for(&mut b, name, true, Duration::from_secs(10)).is_some(),
        "b never saw a"
    );
    drop(hub);
    while b.recv(Duration::ZERO).unwrap().is_some() {}
    assert!(
        delivered(&mut a, &mut b, "puzzle/test/mesh", Duration::from_secs(10)),
        "a -> b lost with the hub"
    );
    // a's token must survive the hub: give a wrong removal time to show up, then check.
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        b.alive().unwrap().iter().any(|n| n == name),
        "a's token lost with the hub"
    );
}

/// Kills and reaps the child when dropped, so no test outcome leaves a process behind.
struct ChildGuard(Child);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Polls `alive()` until `name`'s presence is `want`, for at most `limit`; the time it took.
fn wait_for(t: &mut ZenohTransport, name: &str, want: bool, limit: Duration) -> Option<Duration> {
    let start = Instant::now();
    while start.elapsed() < limit {
        if t.alive().expect("alive").iter().any(|n| n == name) == want {
            return Some(start.elapsed());
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    None
}

#[test]
fn killed_peer_token_disappears() {
    let port = free_port();
    let mut parent = ZenohTransport::new(&listener(port)).expect("open listening session");
    let name = format!("puzzle/test-kill-{}/alive/child", std::process::id());

    let exe = std::env::current_exe().expect("current test binary");
    let child = Command::new(exe)
        .args(["--exact", CHILD_TEST, "--nocapture"])
        .env(CHILD_CONNECT_ENV, format!("tcp/127.0.0.1:{port}"))
        .env(CHILD_NAME_ENV, &name)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn child test process");
    let mut child = ChildGuard(child);

    // Wait for the child's token, failing early if the child dies on its own.
    let start = Instant::now();
    let mut seen = false;
    while !seen && start.elapsed() < Duration::from_secs(20) {
        if let Some(status) = child.0.try_wait().expect("try_wait child") {
            panic!("child exited early with {status}");
        }
        seen = wait_for(&mut parent, &name, true, Duration::from_millis(50)).is_some();
    }
    assert!(seen, "child token {name} not seen within 20 s");
    println!("child token seen {:?} after spawn", start.elapsed());

    let killed = Instant::now();
    child.0.kill().expect("SIGKILL child");
    child.0.wait().expect("reap child");
    let reaped = killed.elapsed();
    let gone = wait_for(&mut parent, &name, false, TOKEN_GONE_WAIT);
    let gone = gone.map(|d| d + reaped);
    println!("child token gone {gone:?} after SIGKILL (reaped after {reaped:?})");
    // The child announces a lease far longer than this wait: the closed TCP link, not the
    // lease, ended the token.
    assert!(
        gone.is_some(),
        "killed child's token still alive {TOKEN_GONE_WAIT:?} after SIGKILL (lease {CHILD_LEASE_MS} ms)"
    );
}

/// The child of [`killed_peer_token_disappears`]; without its environment variable (in every
/// ordinary run) it does nothing and passes.
#[test]
fn child_holds_a_token_until_killed() {
    let Ok(endpoint) = std::env::var(CHILD_CONNECT_ENV) else {
        return;
    };
    let name = std::env::var(CHILD_NAME_ENV).expect("child needs a liveness name");
    let config = ZenohConfig {
        connect: vec![endpoint],
        lease_ms: CHILD_LEASE_MS,
        ..ZenohConfig::default()
    };
    let mut transport = ZenohTransport::new(&config).expect("child: open zenoh session");
    transport
        .declare_alive(&name)
        .expect("child: declare alive");
    std::thread::sleep(CHILD_MAX_LIFE);
}
