//! One conformance suite for every backend: the behaviour the runtime loops rely on.
//!
//! `make(k)` must return the k-th endpoint of one fresh, isolated swarm (for zenoh: endpoint 0
//! listens, the others connect to it). Discovery is asynchronous on real transports, so every
//! check waits (boundedly) for what must eventually happen and fails with a message when it does
//! not. Each check panics on failure, so a backend's test calls [`run_all`] and is done.

use crate::{MAX_MESSAGE_BYTES, Transport, TransportError};
use std::time::{Duration, Instant};

/// How long a check waits for something that must eventually happen.
pub const PATIENCE: Duration = Duration::from_secs(10);

/// Runs every check with fresh endpoints from `make`.
pub fn run_all(make: &mut dyn FnMut(usize) -> Box<dyn Transport>) {
    delivers_to_subscribers_only(make);
    advertised_topics_reach_later_subscribers(make);
    keeps_order_of_one_publisher(make);
    refuses_oversized_messages(make);
    recv_times_out_when_quiet(make);
    liveness_follows_the_holder(make);
    refuses_a_taken_name(make);
}

/// Publishes `bytes` until `rx` receives it on `topic` (discovery may drop the first ones).
fn deliver(tx: &mut dyn Transport, rx: &mut dyn Transport, topic: &str, bytes: &[u8]) {
    let start = Instant::now();
    while start.elapsed() < PATIENCE {
        tx.publish(topic, bytes).expect("publish");
        if let Some(m) = rx.recv(Duration::from_millis(50)).expect("recv") {
            assert_eq!(m.topic, topic);
            assert_eq!(m.bytes, bytes);
            return;
        }
    }
    panic!("no message on {topic} within {PATIENCE:?}");
}

fn drain(t: &mut dyn Transport) {
    while t.recv(Duration::from_millis(100)).expect("recv").is_some() {}
}

/// A subscriber receives what is published on its topic (subscribing twice does no harm) and
/// nothing from a topic it never subscribed.
///
/// # Panics
///
/// If a backend call fails, or delivery does not happen so.
pub fn delivers_to_subscribers_only(make: &mut dyn FnMut(usize) -> Box<dyn Transport>) {
    let mut a = make(0);
    let mut b = make(1);
    a.subscribe("puzzle/test/a").unwrap();
    a.subscribe("puzzle/test/a").unwrap(); // idempotent
    deliver(b.as_mut(), a.as_mut(), "puzzle/test/a", b"hello");
    drain(a.as_mut());
    b.publish("puzzle/test/not-subscribed", b"nobody").unwrap();
    if let Some(m) = a.recv(Duration::from_millis(300)).unwrap() {
        assert_ne!(
            m.topic, "puzzle/test/not-subscribed",
            "delivered a topic that was never subscribed"
        );
    }
}

/// A topic advertised before anyone subscribes (as every process does before it is alive)
/// still reaches a subscriber that comes later, and a message larger than the advertised size
/// still goes out.
///
/// # Panics
///
/// If a backend call fails, or delivery does not happen so.
pub fn advertised_topics_reach_later_subscribers(
    make: &mut dyn FnMut(usize) -> Box<dyn Transport>,
) {
    let mut a = make(0);
    let mut b = make(1);
    b.advertise("puzzle/test/early", 16).unwrap();
    b.advertise("puzzle/test/early", 16).unwrap(); // idempotent
    a.subscribe("puzzle/test/early").unwrap();
    deliver(b.as_mut(), a.as_mut(), "puzzle/test/early", b"small");
    drain(a.as_mut());
    let big = vec![7u8; 5000];
    deliver(b.as_mut(), a.as_mut(), "puzzle/test/early", &big);
}

/// Twenty messages of one publisher on one topic, 2 ms apart, all arrive, in the order sent.
///
/// # Panics
///
/// If a backend call fails, or a message is lost or reordered.
pub fn keeps_order_of_one_publisher(make: &mut dyn FnMut(usize) -> Box<dyn Transport>) {
    let mut a = make(0);
    let mut b = make(1);
    a.subscribe("puzzle/test/seq").unwrap();
    deliver(b.as_mut(), a.as_mut(), "puzzle/test/seq", &[0xff]);
    drain(a.as_mut());
    for k in 0u8..20 {
        b.publish("puzzle/test/seq", &[k]).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut got = Vec::new();
    let start = Instant::now();
    while got.len() < 20 && start.elapsed() < PATIENCE {
        if let Some(m) = a.recv(Duration::from_millis(100)).unwrap() {
            got.push(m.bytes[0]);
        }
    }
    assert_eq!(
        got,
        (0u8..20).collect::<Vec<_>>(),
        "messages lost or reordered"
    );
}

/// A message one byte over [`MAX_MESSAGE_BYTES`] is refused with
/// [`TransportError::TooLarge`]; one of exactly that size is delivered.
///
/// # Panics
///
/// If the oversized message is not refused, or the largest one is not delivered.
pub fn refuses_oversized_messages(make: &mut dyn FnMut(usize) -> Box<dyn Transport>) {
    let mut a = make(0);
    let big = vec![0u8; MAX_MESSAGE_BYTES + 1];
    assert!(matches!(
        a.publish("puzzle/test/big", &big),
        Err(TransportError::TooLarge { .. })
    ));
    let limit = vec![7u8; MAX_MESSAGE_BYTES];
    let mut b = make(1);
    b.subscribe("puzzle/test/big").unwrap();
    deliver(a.as_mut(), b.as_mut(), "puzzle/test/big", &limit);
}

/// `recv` on a quiet topic returns nothing, and only after (most of) its timeout.
///
/// # Panics
///
/// If a backend call fails, a message arrives, or `recv` returns early.
pub fn recv_times_out_when_quiet(make: &mut dyn FnMut(usize) -> Box<dyn Transport>) {
    let mut a = make(0);
    a.subscribe("puzzle/test/quiet").unwrap();
    let t = Instant::now();
    assert!(a.recv(Duration::from_millis(200)).unwrap().is_none());
    assert!(
        t.elapsed() >= Duration::from_millis(150),
        "recv returned early without a message"
    );
}

/// Waits until `name` is listed alive (or not) as `want`, and then asks `is_alive` as well:
/// the two must agree.
fn wait_alive(t: &mut dyn Transport, name: &str, want: bool) {
    let start = Instant::now();
    while start.elapsed() < PATIENCE {
        if t.alive().expect("alive").iter().any(|n| n == name) == want {
            assert_eq!(
                t.is_alive(name).expect("is_alive"),
                want,
                "is_alive({name}) disagrees with the listing"
            );
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("{name} alive should be {want} within {PATIENCE:?}");
}

/// A declared name is listed alive, by its holder and by others, until the holder is dropped.
///
/// # Panics
///
/// If declaring fails, or the name is not listed, or still listed, in time.
pub fn liveness_follows_the_holder(make: &mut dyn FnMut(usize) -> Box<dyn Transport>) {
    let mut a = make(0);
    let mut b = make(1);
    b.declare_alive("puzzle/test/alive/b").unwrap();
    wait_alive(b.as_mut(), "puzzle/test/alive/b", true);
    wait_alive(a.as_mut(), "puzzle/test/alive/b", true);
    drop(b);
    wait_alive(a.as_mut(), "puzzle/test/alive/b", false);
}

/// Declaring a name another endpoint holds fails with [`TransportError::NameTaken`], and the
/// first holder keeps it.
///
/// # Panics
///
/// If the second declaration is not refused, or the first holder loses the name.
pub fn refuses_a_taken_name(make: &mut dyn FnMut(usize) -> Box<dyn Transport>) {
    let mut a = make(0);
    let mut b = make(1);
    a.declare_alive("puzzle/test/alive/robot-1").unwrap();
    wait_alive(b.as_mut(), "puzzle/test/alive/robot-1", true);
    assert!(matches!(
        b.declare_alive("puzzle/test/alive/robot-1"),
        Err(TransportError::NameTaken { .. })
    ));
    // The first holder keeps it.
    wait_alive(b.as_mut(), "puzzle/test/alive/robot-1", true);
}
