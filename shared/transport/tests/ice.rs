//! The iceoryx2 backend: the conformance suite, and liveness across a real killed process.
//!
//! Every test uses its own root directory (and so its own shared-memory prefix) and removes it,
//! together with its `/dev/shm` segments, when it ends.

use puzzle_transport::conformance::run_all;
use puzzle_transport::ice::{IceConfig, IceTransport, SUBSCRIBER_BUFFER};
use puzzle_transport::{MAX_MESSAGE_BYTES, Transport, TransportError};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Env var that turns [`child_process_helper`] into a liveness holder: the root directory.
const CHILD_ROOT: &str = "PUZZLE_ICE_CHILD_ROOT";
/// Env var with the liveness name the child declares.
const CHILD_NAME: &str = "PUZZLE_ICE_CHILD_NAME";
/// Topic the child publishes on, so that it leaves a publisher and a service behind when killed.
const CHILD_TOPIC: &str = "puzzle/test/child/heartbeat";
/// Bound on every wait of these tests.
const PATIENCE: Duration = Duration::from_secs(20);

/// A fresh root directory; removes it and its shared-memory segments on drop.
struct Root {
    config: IceConfig,
}

impl Root {
    fn new(tag: &str) -> Root {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("puzzle-ice-{}-{tag}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        Root {
            config: IceConfig { root: dir },
        }
    }

    /// Regular files under the root (iceoryx2's directories do not count).
    fn files(&self) -> Vec<PathBuf> {
        fn walk(dir: &std::path::Path, out: &mut Vec<PathBuf>) {
            let Ok(entries) = std::fs::read_dir(dir) else {
                return;
            };
            for entry in entries.flatten() {
                let path = entry.path();
                if path.is_dir() {
                    walk(&path, out);
                } else {
                    out.push(path);
                }
            }
        }
        let mut out = Vec::new();
        walk(&self.config.root, &mut out);
        out.sort();
        out
    }

    /// Nodes (alive or dead) with files under the root: one monitor token each.
    fn node_count(&self) -> usize {
        self.files()
            .iter()
            .filter(|p| p.extension().is_some_and(|e| e == "node_monitor"))
            .count()
    }

    /// Bytes of shared memory this root's segments occupy.
    fn shm_bytes(&self) -> u64 {
        use std::os::unix::fs::MetadataExt;
        self.shm_segments()
            .iter()
            .filter_map(|s| std::fs::metadata(format!("/dev/shm/{s}")).ok())
            .map(|m| m.blocks() * 512)
            .sum()
    }

    /// This root's segments in `/dev/shm`.
    fn shm_segments(&self) -> Vec<String> {
        let prefix = self.config.file_prefix().expect("prefix");
        let mut out: Vec<String> = std::fs::read_dir("/dev/shm")
            .map(|entries| {
                entries
                    .flatten()
                    .filter_map(|e| e.file_name().into_string().ok())
                    .filter(|name| name.starts_with(&prefix))
                    .collect()
            })
            .unwrap_or_default();
        out.sort();
        out
    }
}

impl Drop for Root {
    fn drop(&mut self) {
        let _ = self.config.remove_all();
    }
}

/// A spawned child process: killed and reaped on drop, whatever happened.
struct ChildGuard(Child);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn transport(root: &Root) -> Box<dyn Transport> {
    Box::new(IceTransport::new(&root.config).expect("IceTransport::new"))
}

#[test]
fn ice_backend_conforms() {
    // Each check calls make(0), make(1), ...: a new root per check keeps the checks apart; the
    // previous check's endpoints are gone by then, so its root can be removed.
    let mut root: Option<Root> = None;
    let mut make = |k: usize| -> Box<dyn Transport> {
        if k == 0 || root.is_none() {
            root = None;
            root = Some(Root::new("conform"));
        }
        transport(root.as_ref().expect("root"))
    };
    let start = Instant::now();
    run_all(&mut make);
    eprintln!("ice conformance: {:?}", start.elapsed());
}

#[test]
fn dropped_transports_leave_no_files_and_messages_may_grow() {
    let root = Root::new("drop");
    {
        let mut a = IceTransport::new(&root.config).expect("new a");
        let mut b = IceTransport::new(&root.config).expect("new b");
        a.declare_alive("puzzle/test/alive/a").expect("declare a");
        a.subscribe("puzzle/test/grow").expect("subscribe");
        // Growing messages make the publisher grow its capacity; every size must get through.
        for len in [1usize, 1000, 1025, 5000, 40_000, 65_536, 3] {
            let bytes: Vec<u8> = (0..len).map(|i| (i % 251) as u8).collect();
            let deadline = Instant::now() + PATIENCE;
            let got = loop {
                assert!(Instant::now() < deadline, "no message of {len} bytes");
                b.publish("puzzle/test/grow", &bytes).expect("publish");
                if let Some(m) = a.recv(Duration::from_millis(20)).expect("recv")
                    && m.bytes.len() == len
                {
                    break m;
                }
            };
            assert_eq!(got.bytes, bytes);
            while a.recv(Duration::from_millis(20)).expect("recv").is_some() {}
        }
        // An empty message is a message.
        b.publish("puzzle/test/grow", b"").expect("publish empty");
        let m = a
            .recv(Duration::from_secs(2))
            .expect("recv")
            .expect("empty message");
        assert!(m.bytes.is_empty());
        // Names iceoryx2 cannot carry are refused, not panicked on.
        assert!(matches!(
            a.publish("", b"x"),
            Err(TransportError::InvalidName { .. })
        ));
        assert!(matches!(
            a.declare_alive(&"x".repeat(200)),
            Err(TransportError::InvalidName { .. })
        ));
        assert!(matches!(
            a.subscribe("puzzle/ünïcode"),
            Err(TransportError::InvalidName { .. })
        ));
        assert_eq!(
            b.alive().expect("alive"),
            vec!["puzzle/test/alive/a".to_string()]
        );
        assert!(!root.files().is_empty());
    }
    let left = root.files();
    assert!(left.is_empty(), "files left after drop: {left:?}");
    let shm = root.shm_segments();
    assert!(
        shm.iter().all(|s| s.ends_with(".global_mgmt")),
        "shared memory left after drop: {shm:?}"
    );
}

#[test]
fn shared_memory_stays_small() {
    let root = Root::new("shm");
    let mut a = IceTransport::new(&root.config).expect("new a");
    let mut b = IceTransport::new(&root.config).expect("new b");
    let base = root.shm_bytes();
    let mut step = |topic: &str, len: usize| -> u64 {
        b.subscribe(topic).expect("subscribe");
        let before = root.shm_bytes();
        let bytes = vec![5u8; len];
        wait_for("delivery", || {
            a.publish(topic, &bytes).expect("publish");
            b.recv(Duration::from_millis(20)).expect("recv").is_some()
        });
        let used = root.shm_bytes() - before;
        eprintln!(
            "{len}-byte messages on {topic}: {} KiB of shared memory",
            used / 1024
        );
        used
    };
    let small = step("puzzle/test/small", 100);
    let poses = step("puzzle/test/poses", 24 * 1024);
    let max = step("puzzle/test/max", MAX_MESSAGE_BYTES);
    eprintln!("two idle transports: {} KiB", base / 1024);
    assert!(small < 1 << 20, "a small topic takes {small} bytes");
    assert!(poses < 6 << 20, "a pose topic takes {poses} bytes");
    assert!(max < 12 << 20, "a 64 KiB topic takes {max} bytes");

    // A reader that stalls: the publisher never blocks nor fails, the reader keeps the newest
    // SUBSCRIBER_BUFFER messages in order, and memory stays bounded by what is in flight.
    let topic = "puzzle/test/stalled";
    b.subscribe(topic).expect("subscribe");
    wait_for("delivery", || {
        a.publish(topic, &[0xff; 24 * 1024]).expect("publish");
        b.recv(Duration::from_millis(20)).expect("recv").is_some()
    });
    while b.recv(Duration::from_millis(20)).expect("recv").is_some() {}
    let before = root.shm_bytes();
    let frame = |k: u32| -> Vec<u8> {
        let mut bytes = vec![0u8; 24 * 1024];
        bytes[..4].copy_from_slice(&k.to_le_bytes());
        bytes
    };
    for k in 0..1000u32 {
        a.publish(topic, &frame(k))
            .expect("publish to a stalled reader");
    }
    let grown = root.shm_bytes() - before;
    eprintln!(
        "1000 frames to a stalled reader: +{} KiB of shared memory",
        grown / 1024
    );
    assert!(
        grown < 3 << 20,
        "a stalled reader made memory grow by {grown} bytes"
    );
    let mut got = Vec::new();
    while let Some(m) = b.recv(Duration::from_millis(50)).expect("recv") {
        got.push(u32::from_le_bytes([
            m.bytes[0], m.bytes[1], m.bytes[2], m.bytes[3],
        ]));
    }
    let newest: Vec<u32> = (1000 - SUBSCRIBER_BUFFER as u32..1000).collect();
    assert_eq!(
        got, newest,
        "a stalled reader keeps the newest messages, in order"
    );
}

#[test]
fn a_blocked_recv_wakes_when_another_thread_publishes() {
    // Without wake-ups a blocked recv would only notice at its fallback poll (100 ms).
    const STOP: u8 = 0xff;
    let root = Root::new("wake");
    let config = root.config.clone();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let ponger = std::thread::spawn(move || {
        let mut t = IceTransport::new(&config).expect("ponger: new");
        t.subscribe("puzzle/test/ping").expect("ponger: subscribe");
        ready_tx.send(()).expect("ponger: ready");
        let start = Instant::now();
        while start.elapsed() < PATIENCE {
            if let Some(m) = t.recv(Duration::from_secs(1)).expect("ponger: recv") {
                if m.bytes == [STOP] {
                    return;
                }
                t.publish("puzzle/test/pong", &m.bytes)
                    .expect("ponger: publish");
            }
        }
    });
    let mut t = IceTransport::new(&root.config).expect("new");
    t.subscribe("puzzle/test/pong").expect("subscribe");
    ready_rx.recv_timeout(PATIENCE).expect("ponger ready");
    // Discovery: ping until the first pong comes back.
    wait_for("first pong", || {
        t.publish("puzzle/test/ping", &[0]).expect("publish");
        t.recv(Duration::from_millis(200)).expect("recv").is_some()
    });
    while t.recv(Duration::from_millis(50)).expect("recv").is_some() {}
    let fallback_before = t.fallback_deliveries();
    let mut rtts = Vec::new();
    for k in 1..40u8 {
        let start = Instant::now();
        t.publish("puzzle/test/ping", &[k]).expect("publish");
        let m = t.recv(Duration::from_secs(2)).expect("recv").expect("pong");
        assert_eq!(m.bytes, [k]);
        rtts.push(start.elapsed());
    }
    t.publish("puzzle/test/ping", &[STOP])
        .expect("publish stop");
    ponger.join().expect("ponger");
    rtts.sort();
    let median = rtts[rtts.len() / 2];
    eprintln!(
        "ping-pong round trip: median {median:?}, max {:?}",
        rtts[rtts.len() - 1]
    );
    // Woken by the ponger's notifications, not found by the periodic poll of every subscriber
    // (a poll that runs just as a pong lands may take one now and then; without wake-ups it
    // would take every one).
    let trips = rtts.len() as u64;
    let fallback = t.fallback_deliveries() - fallback_before;
    assert!(
        fallback * 10 <= trips,
        "{fallback} of {trips} pongs were found only by the fallback poll"
    );
}

/// Not a test on its own: with [`CHILD_ROOT`] and [`CHILD_NAME`] set, this is the child process
/// of [`killed_process_is_seen_dead_and_its_name_can_be_reused`]. It declares the name, publishes
/// a heartbeat and sleeps until it is killed (at most [`PATIENCE`] × 3).
#[test]
fn child_process_helper() {
    let (Ok(root), Ok(name)) = (std::env::var(CHILD_ROOT), std::env::var(CHILD_NAME)) else {
        return;
    };
    let mut t = IceTransport::new(&IceConfig { root: root.into() }).expect("child: new");
    t.declare_alive(&name).expect("child: declare_alive");
    t.subscribe(CHILD_TOPIC).expect("child: subscribe");
    let start = Instant::now();
    while start.elapsed() < PATIENCE * 3 {
        t.publish(CHILD_TOPIC, b"beat").expect("child: publish");
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("child: was not killed within {:?}", PATIENCE * 3);
}

/// This test binary again as [`child_process_helper`]: a process that holds `name` under
/// `root` and beats on [`CHILD_TOPIC`] until it is killed.
fn spawn_child(root: &Root, name: &str) -> ChildGuard {
    let exe = std::env::current_exe().expect("current_exe");
    let child = Command::new(exe)
        .args([
            "--exact",
            "child_process_helper",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ROOT, &root.config.root)
        .env(CHILD_NAME, name)
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn child");
    ChildGuard(child)
}

fn wait_for(what: &str, mut done: impl FnMut() -> bool) -> Duration {
    let start = Instant::now();
    while !done() {
        assert!(
            start.elapsed() < PATIENCE,
            "{what}: not within {PATIENCE:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    start.elapsed()
}

#[test]
fn killed_process_is_seen_dead_and_its_name_can_be_reused() {
    let root = Root::new("killed");
    let name = "puzzle/test/alive/agent/17";
    let mut parent = IceTransport::new(&root.config).expect("new");
    parent.subscribe(CHILD_TOPIC).expect("subscribe");

    let mut child = spawn_child(&root, name);

    let took = wait_for("child alive", || {
        if let Ok(Some(status)) = child.0.try_wait() {
            panic!("child exited early: {status}");
        }
        parent.alive().expect("alive").iter().any(|n| n == name)
    });
    eprintln!("child seen alive after {took:?}");
    wait_for("child heartbeat", || {
        parent
            .recv(Duration::from_millis(50))
            .expect("recv")
            .is_some()
    });
    assert!(
        matches!(
            parent.declare_alive(name),
            Err(TransportError::NameTaken { .. })
        ),
        "a live child's name must be refused"
    );
    assert_eq!(
        root.node_count(),
        3,
        "one parent node, two child nodes: {:#?}",
        root.files()
    );

    child.0.kill().expect("kill child");
    let status = child.0.wait().expect("reap child");
    assert!(!status.success(), "child was killed: {status}");
    let killed = Instant::now();

    let took = wait_for("child dead", || {
        !parent.alive().expect("alive").iter().any(|n| n == name)
    });
    eprintln!("killed child seen dead after {took:?}");
    parent
        .declare_alive(name)
        .expect("the dead child's name is free again");
    assert_eq!(parent.alive().expect("alive"), vec![name.to_string()]);
    eprintln!("name taken over {:?} after the kill", killed.elapsed());

    // The child's node files are gone: only the parent's two nodes are left.
    assert_eq!(root.node_count(), 2, "nodes left: {:#?}", root.files());
    // A new publisher on the dead child's topic (a restarted child, say) reaches the parent.
    while parent.recv(Duration::ZERO).expect("recv").is_some() {}
    let mut other = IceTransport::new(&root.config).expect("new other");
    wait_for("new publisher", || {
        other.publish(CHILD_TOPIC, b"again").expect("publish");
        parent
            .recv(Duration::from_millis(20))
            .expect("recv")
            .is_some()
    });
}

/// What a bridge asks of the transport: another process's ports and names are told from this
/// process's own, its own writer's messages are dropped on receipt, a topic can be left and a
/// name given up.
#[test]
fn a_bridge_tells_other_processes_from_its_own() {
    let root = Root::new("bridge");
    let name = "puzzle/test/alive/agent/23";
    let (mut reader, mut writer, mut local) = (
        IceTransport::new(&root.config).expect("reader"),
        IceTransport::new(&root.config).expect("writer"),
        IceTransport::new(&root.config).expect("another of this process"),
    );
    let own = puzzle_transport::ice::PublisherSet::default();
    writer.register_publishers(own.clone());
    reader.ignore_publishers(own);
    let topic = "puzzle/test/bridged";
    reader.subscribe(topic).expect("subscribe");
    writer.publish(topic, b"from elsewhere").expect("publish");
    local.publish(topic, b"from here").expect("publish");
    let mut got = Vec::new();
    wait_for("the local message", || {
        while let Some(m) = reader.recv(Duration::from_millis(20)).expect("recv") {
            got.push(m.bytes);
        }
        !got.is_empty()
    });
    assert_eq!(
        got,
        vec![b"from here".to_vec()],
        "the writer's message comes back"
    );
    assert_eq!(reader.ignored(), 1);
    // Ports and names of this process do not count; a child's do.
    writer
        .declare_alive("puzzle/test/alive/agent/99")
        .expect("own name");
    let counts = reader.interest("puzzle/test/").expect("interest");
    assert!(
        counts
            .iter()
            .all(|i| i.publishers == 0 && i.subscribers == 0),
        "{counts:?}"
    );
    let mut child = spawn_child(&root, name);
    wait_for("the child's name", || {
        reader.alive_elsewhere().expect("alive") == vec![name.to_string()]
    });
    wait_for("the child's ports", || {
        let counts = reader.interest("puzzle/test/").expect("interest");
        counts
            .iter()
            .any(|i| i.topic == CHILD_TOPIC && i.publishers == 1 && i.subscribers == 1)
    });
    // Left, a topic delivers nothing more, and the others still do.
    reader.subscribe(CHILD_TOPIC).expect("subscribe");
    reader.unsubscribe(topic);
    local.publish(topic, b"after").expect("publish");
    wait_for("a heartbeat", || {
        reader
            .recv(Duration::from_millis(50))
            .expect("recv")
            .is_some_and(|m| m.topic == CHILD_TOPIC)
    });
    // The child keeps beating: watch a while rather than until silence.
    let until = Instant::now() + Duration::from_millis(300);
    while Instant::now() < until {
        if let Some(m) = reader.recv(Duration::from_millis(20)).expect("recv") {
            assert_eq!(m.topic, CHILD_TOPIC, "a left topic delivered");
        }
    }
    assert!(writer.withdraw_alive("puzzle/test/alive/agent/99"));
    assert!(!writer.withdraw_alive("puzzle/test/alive/agent/99"));
    child.0.kill().expect("kill child");
    child.0.wait().expect("reap child");
}
