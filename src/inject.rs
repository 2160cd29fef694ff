//! `puzzle inject` (hidden): what a stranger on the network could try. It joins the swarm over
//! zenoh with whatever certificate it is given (or none) and **no access control of its own**
//! (an intruder does not restrain itself), follows the pose frames to learn the tick, and on
//! every tick puts a command for a robot (full speed, spinning: anything but what its agent
//! sends) or bytes that are no message, on any topic. The tests use it to check that the
//! swarm's receiving sides refuse it.

use crate::input::{Failure, io};
use puzzle_process::TransportOptions;
use puzzle_shared::{Pwm, RobotId};
use puzzle_transport::codec::{decode, encode};
use puzzle_transport::secure::TlsConfig;
use puzzle_transport::wire::{Command, Header, Message};
use puzzle_transport::zenoh_backend::{ZenohConfig, ZenohTransport};
use puzzle_transport::{Transport, names};
use std::io::Write;
use std::time::{Duration, Instant};

/// What `puzzle inject` is told.
#[derive(Debug, Clone)]
pub struct InjectOptions {
    /// zenoh endpoints; its `tls` directory holds the certificate named by `identity`.
    pub transport: TransportOptions,
    pub identity: Option<String>,
    /// Under `puzzle/<swarm>/`.
    pub topic: String,
    pub robot: u32,
    pub garbage: bool,
    pub for_ms: u64,
}

/// What it did: pose frames it saw (it can read the swarm), messages it put.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Injected {
    pub frames: u64,
    pub published: u64,
}

/// Bytes that start like a message and are none (the codec refuses them: wrong magic).
const GARBAGE: &[u8] = b"not a puzzleswarm message, but on an allowed topic";

/// How long without a pose frame means the world has ended.
const WORLD_GONE: Duration = Duration::from_secs(2);

/// The session of the options, with the identity's files and no access control.
fn session(o: &InjectOptions) -> Result<ZenohTransport, Failure> {
    let tls = match (&o.transport.tls, &o.identity) {
        (Some(t), Some(cn)) => Some(
            TlsConfig::files(&t.dir, cn).map_err(|e| Failure::bad_input(format!("--as: {e}")))?,
        ),
        (Some(_), None) => return Err(Failure::bad_input("--tls: give --as CN too")),
        (None, _) => None,
    };
    let cfg = ZenohConfig {
        listen: o.transport.listen.clone(),
        connect: o.transport.connect.clone(),
        multicast_scouting: o.transport.multicast,
        tls,
        ..ZenohConfig::default()
    };
    cfg.check()
        .map_err(|e| Failure::bad_input(format!("--listen / --connect: {e}")))?;
    Ok(ZenohTransport::new(&cfg)?)
}

/// `puzzle inject`: puts for `for_ms`, then prints what it did as one JSON object.
pub fn cmd_inject(o: &InjectOptions, out: &mut dyn Write) -> Result<i32, Failure> {
    puzzle_process::check_swarm(&o.transport.swarm)?;
    let swarm = &o.transport.swarm;
    let topic = format!(
        "{}{}",
        names::swarm_root(swarm),
        o.topic.trim_start_matches('/')
    );
    let mut t = session(o)?;
    t.subscribe(&names::world_poses(swarm))?;
    let (mut did, mut seq) = (Injected::default(), 0);
    let end = Instant::now() + Duration::from_millis(o.for_ms);
    let mut last_frame = Instant::now();
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        // Frames come every tick, or every 100 ms while a lock-step world waits: none for this
        // long after some came, and the world has ended.
        if did.frames > 0 && last_frame.elapsed() > WORLD_GONE {
            break;
        }
        let Some(m) = t.recv(left.min(Duration::from_millis(100)))? else {
            continue;
        };
        let Ok((h, Message::PoseFrame(_))) = decode(&m.bytes) else {
            continue;
        };
        did.frames += 1;
        last_frame = Instant::now();
        seq += 1;
        let bytes = if o.garbage {
            GARBAGE.to_vec()
        } else {
            let header = Header {
                sender: o.robot,
                seq,
                tick: h.tick,
            };
            let pwm = Pwm {
                left: 255.0,
                right: -255.0,
            };
            encode(
                &header,
                &Message::Command(Command {
                    robot: RobotId(o.robot),
                    pwm,
                }),
            )
        };
        t.publish(&topic, &bytes)?;
        did.published += 1;
    }
    writeln!(out, "{}", serde_json::to_string(&did).expect("serialises")).map_err(io)?;
    Ok(0)
}
