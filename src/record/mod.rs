//! Recording a swarm's messages to MCAP, reading them back, replaying a recording and serving
//! them live to Foxglove.
//!
//! - [`json`]: the recording's JSON form of each wire message, one channel and JSON schema per
//!   kind, and the exact comparison of two messages ([`json::first_difference`]).
//! - [`scene`]: `foxglove.SceneUpdate` entities (bodies, knobs, pairs, targets) for Foxglove's
//!   3D panel.
//! - [`Encoder`]: a tick's wire messages into the entries of every channel, the scene included;
//!   the recorder and the live view share it.
//! - [`writer`]: [`Recorder`], a [`Tap`](puzzle_world_process::Tap) that hands the messages to
//!   a thread of its own which encodes and writes them, so the control loop only hands them on.
//! - [`read`]: a recording opened and checked ([`Recording`]); [`replay`]: the scenario re-run
//!   from its start and compared with the recording tick by tick.
//!
//! Nothing here is in the control core: the core crates never see MCAP or a file.

pub mod json;
pub mod read;
pub mod replay;
pub mod scene;
pub mod writer;

pub use read::Recording;
pub use writer::{Recorder, RecordingInfo};

use json::{Entry, Kind};
use puzzle_shared::{Pose, RobotId, Scenario};
use puzzle_transport::wire::{Header, Message};
use scene::SceneSetup;

/// The metadata record that makes an MCAP file a PuzzleSwarm recording, and its format.
pub const METADATA_NAME: &str = "puzzleswarm";
/// The metadata record with the run's summary, written as the recording ends.
pub const SUMMARY_NAME: &str = "puzzleswarm.summary";
pub const FORMAT: &str = "puzzleswarm-record";
/// The recording format's version: a reader refuses any other. 1: the first.
pub const FORMAT_VERSION: u32 = 1;

/// A channel of a recording: one per message kind, and the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    Msg(Kind),
    Scene,
}

impl Channel {
    pub fn topic(self) -> &'static str {
        match self {
            Channel::Msg(k) => k.topic(),
            Channel::Scene => scene::TOPIC,
        }
    }

    pub fn schema_name(self) -> &'static str {
        match self {
            Channel::Msg(k) => k.schema_name(),
            Channel::Scene => scene::SCHEMA_NAME,
        }
    }

    pub fn schema(self) -> serde_json::Value {
        match self {
            Channel::Msg(k) => k.schema(),
            Channel::Scene => scene::schema(),
        }
    }

    /// Every channel, in the order a live view advertises them.
    pub fn all() -> Vec<Channel> {
        Kind::ALL
            .into_iter()
            .map(Channel::Msg)
            .chain([Channel::Scene])
            .collect()
    }
}

/// One message for a channel, at simulated time `log_time_ns`.
#[derive(Debug, Clone)]
pub struct Out {
    pub channel: Channel,
    pub log_time_ns: u64,
    pub json: Vec<u8>,
}

/// Turns the wire messages of a run into the entries of every channel; the scene is drawn
/// every `scene_every` ticks (10 Hz) when the tick's directive comes, from that tick's frame.
pub struct Encoder {
    ids: Vec<RobotId>,
    dt: f64,
    setup: SceneSetup,
    scene_every: u64,
    /// The newest pose frame's tick and poses.
    frame: Option<(u64, Vec<Pose>)>,
}

impl Encoder {
    pub fn new(s: &Scenario) -> Self {
        Self {
            ids: s.robots.iter().map(|r| r.id).collect(),
            dt: s.dt(),
            setup: SceneSetup::new(s),
            scene_every: (s.world.control_rate_hz / 10.0).round().max(1.0) as u64,
            frame: None,
        }
    }

    /// Simulated time of `tick`, nanoseconds (the recording's log time).
    pub fn log_time_ns(&self, tick: u64) -> u64 {
        (tick as f64 * self.dt * 1e9).round() as u64
    }

    /// The entries of one message (the scene follows a directive on a scene tick).
    pub fn encode(&mut self, header: &Header, msg: &Message) -> Vec<Out> {
        let log_time_ns = self.log_time_ns(header.tick);
        let mut out: Vec<Out> = json::entries(header, msg, &self.ids, self.dt)
            .into_iter()
            .map(|Entry { kind, json, .. }| Out {
                channel: Channel::Msg(kind),
                log_time_ns,
                json,
            })
            .collect();
        match msg {
            Message::PoseFrame(f) => self.frame = Some((header.tick, f.poses.clone())),
            Message::Directive(d) if header.tick.is_multiple_of(self.scene_every) => {
                if let Some((_, poses)) = self.frame.as_ref().filter(|f| f.0 == header.tick) {
                    out.push(Out {
                        channel: Channel::Scene,
                        log_time_ns,
                        json: scene::scene_update(&self.setup, log_time_ns, poses, d),
                    });
                }
            }
            _ => {}
        }
        out
    }
}
