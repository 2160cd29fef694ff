//! `puzzle certs` and zenoh over TLS on loopback (no namespaces, no root): which peer's
//! messages arrive, with the swarm's access control on the receiving side, and what the
//! command line refuses.

use crate::util::{puzzle, stderr};
use puzzle_transport::Transport;
use puzzle_transport::secure::{Role, TlsConfig};
use puzzle_transport::zenoh_backend::{ZenohConfig, ZenohTransport};
use std::path::Path;
use std::time::{Duration, Instant};

const SWARM: &str = "tlsloop";

fn certs(dir: &Path) {
    let d = dir.display().to_string();
    let o = puzzle(&[
        "certs",
        "--out",
        &d,
        "--robots",
        "1-3",
        "--host",
        "base=world,1",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr").port()
}

/// A session listening on `port` as `role`, with the swarm's access control.
fn world(dir: &Path, port: u16) -> ZenohTransport {
    ZenohTransport::new(&ZenohConfig {
        listen: vec![format!("tls/127.0.0.1:{port}")],
        tls: Some(TlsConfig::for_role(dir, SWARM, &Role::World).expect("the world's files")),
        ..ZenohConfig::default()
    })
    .expect("the world's session")
}

/// A session connecting to `port` with the files of `cn` in `dir` and no access control of its
/// own (`None`: plain TCP).
fn stranger(tls: Option<(&Path, &str)>, port: u16) -> ZenohTransport {
    let scheme = if tls.is_some() { "tls" } else { "tcp" };
    ZenohTransport::new(&ZenohConfig {
        connect: vec![format!("{scheme}/127.0.0.1:{port}")],
        tls: tls.map(|(d, cn)| TlsConfig::files(d, cn).expect("files")),
        ..ZenohConfig::default()
    })
    .expect("a session")
}

/// Puts on each topic every 20 ms for `for_` and returns the topics the world received.
fn delivered(
    world: &mut ZenohTransport,
    from: &mut ZenohTransport,
    topics: &[String],
    for_: Duration,
) -> Vec<String> {
    let mut got = Vec::new();
    let end = Instant::now() + for_;
    while Instant::now() < end {
        for t in topics {
            from.publish(t, b"x").expect("publish");
        }
        while let Some(m) = world.recv(Duration::from_millis(20)).expect("recv") {
            if !got.contains(&m.topic) {
                got.push(m.topic);
            }
        }
    }
    got.sort();
    got
}

#[test]
fn over_tls_only_the_right_certificate_puts_a_robot_s_command() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (swarm, foreign) = (dir.path().join("swarm"), dir.path().join("foreign"));
    certs(&swarm);
    certs(&foreign);
    let port = free_port();
    let mut w = world(&swarm, port);
    let topic = |k: u32| format!("puzzle/{SWARM}/agent/{k}/command");
    let topics = [topic(2), topic(3)];
    for t in &topics {
        w.subscribe(t).expect("subscribe");
    }
    let wait = Duration::from_millis(1500);
    // Agent 2's certificate: its own robot's command arrives, robot 3's never does.
    let mut agent2 = stranger(Some((&swarm, "agent-2")), port);
    assert_eq!(
        delivered(&mut w, &mut agent2, &topics, wait),
        vec![topic(2)]
    );
    drop(agent2);
    // The bridge of the host with robot 1 only: neither.
    let mut bridge = stranger(Some((&swarm, "bridge-base")), port);
    assert!(delivered(&mut w, &mut bridge, &topics, wait).is_empty());
    drop(bridge);
    // Another CA's agent 2, and no TLS at all: no link, nothing.
    let mut forged = stranger(Some((&foreign, "agent-2")), port);
    assert!(delivered(&mut w, &mut forged, &topics, wait).is_empty());
    drop(forged);
    let mut plain = stranger(None, port);
    assert!(delivered(&mut w, &mut plain, &topics, wait).is_empty());
}

#[test]
fn certificates_and_their_options_refuse_bad_input() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("c");
    let d = out.display().to_string();
    for args in [
        vec!["certs", "--out", &d, "--robots", ""],
        vec![
            "certs",
            "--out",
            &d,
            "--robots",
            "1-2",
            "--host",
            "base=world,7",
        ],
        vec!["certs", "--out", &d, "--robots", "1-2", "--host", "nolabel"],
    ] {
        let o = puzzle(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("--robots") || stderr(&o).contains("--host"),
            "{}",
            stderr(&o)
        );
    }
    assert!(!out.exists(), "nothing written");
    certs(&out);
    let again = puzzle(&["certs", "--out", &d, "--robots", "1-3"]);
    assert_eq!(again.status.code(), Some(2));
    assert!(
        stderr(&again).contains("already exist"),
        "{}",
        stderr(&again)
    );
    let mesh4 = crate::util::scenario_path("mesh4").display().to_string();
    let missing = dir.path().join("none").display().to_string();
    for (args, says) in [
        // No such directory, and one without the role's files (robot 4 has none).
        (
            vec![
                "agent",
                &mesh4,
                "--id",
                "1",
                "--transport",
                "zenoh",
                "--tls",
                &missing,
            ],
            "ca.pem: no such file",
        ),
        (
            vec![
                "agent",
                &mesh4,
                "--id",
                "4",
                "--transport",
                "zenoh",
                "--tls",
                &d,
            ],
            "agent-4.pem: no such file",
        ),
        // A plain endpoint next to certificates.
        (
            vec![
                "coordinator",
                &mesh4,
                "--transport",
                "zenoh",
                "--tls",
                &d,
                "--listen",
                "tcp/127.0.0.1:0",
            ],
            "tls/",
        ),
        // Certificates for iceoryx2.
        (vec!["coordinator", &mesh4, "--tls", &d], "zenoh"),
        // A bridge that does not say which host it is, or names one the roster lacks.
        (
            vec!["bridge", "--tls", &d, "--listen", "tls/127.0.0.1:0"],
            "--host-name",
        ),
        (
            vec![
                "bridge",
                "--tls",
                &d,
                "--host-name",
                "elsewhere",
                "--listen",
                "tls/127.0.0.1:0",
            ],
            "elsewhere",
        ),
    ] {
        let o = puzzle(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
}
