//! A recording opened and checked: its metadata (the scenario it ran, who recorded it), its
//! channels with their message counts, and its messages by tick. Every defect — no file, not
//! MCAP, corrupt, not a PuzzleSwarm recording, another format version, a scenario that does not
//! load — is bad input naming the file and what is wrong.

use super::json::Kind;
use super::{FORMAT, FORMAT_VERSION, METADATA_NAME, SUMMARY_NAME};
use crate::input::Failure;
use mcap::records::Record;
use puzzle_process::loops::scenario_hash;
use puzzle_shared::{RobotId, Scenario};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelStat {
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub messages: u64,
}

/// One recorded message of a kind the replay compares.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recorded {
    pub kind: Kind,
    pub robot: Option<RobotId>,
    pub json: Vec<u8>,
}

/// A recording, read whole.
#[derive(Debug, Clone)]
pub struct Recording {
    pub path: PathBuf,
    /// The `puzzleswarm` metadata record.
    pub meta: BTreeMap<String, String>,
    pub scenario: Scenario,
    /// The run's summary (JSON), when the recording was finished.
    pub summary: Option<serde_json::Value>,
    pub channels: Vec<ChannelStat>,
    /// Every message of a known kind, by tick, in the order written.
    pub ticks: BTreeMap<u64, Vec<Recorded>>,
}

/// The fields of a message that say which tick and robot it is of (integers: read exactly).
#[derive(Deserialize)]
struct Key {
    tick: u64,
    robot: Option<u32>,
}

impl Recording {
    /// Reads and checks the recording at `path`.
    pub fn open(path: &Path) -> Result<Self, Failure> {
        let at = |what: String| Failure::bad_input(format!("{}: {what}", path.display()));
        let buf = std::fs::read(path).map_err(|e| at(format!("cannot read: {e}")))?;
        if !buf.starts_with(mcap::MAGIC) {
            return Err(at("not an MCAP file (no MCAP magic at its start)".into()));
        }
        let mut raw = Raw::default();
        let records =
            mcap::read::ChunkFlattener::new(&buf).map_err(|e| at(format!("corrupt MCAP: {e}")))?;
        for (k, record) in records.enumerate() {
            let record = record.map_err(|e| at(format!("corrupt MCAP (record {}): {e}", k + 1)))?;
            raw.take(record).map_err(at)?;
        }
        let meta = raw.metadata.remove(METADATA_NAME).ok_or_else(|| {
            at(format!(
                "not a PuzzleSwarm recording (it has no `{METADATA_NAME}` metadata record)"
            ))
        })?;
        let scenario = check_meta(&meta).map_err(at)?;
        let summary = raw
            .metadata
            .get(SUMMARY_NAME)
            .and_then(|m| m.get("summary"))
            .and_then(|t| serde_json::from_str(t).ok());
        let mut channels: Vec<ChannelStat> = raw.channels.into_values().collect();
        channels.sort_by(|a, b| a.topic.cmp(&b.topic));
        Ok(Self {
            path: path.to_path_buf(),
            meta,
            scenario,
            summary,
            channels,
            ticks: raw.ticks,
        })
    }

    /// A metadata field ("" when absent).
    pub fn field(&self, key: &str) -> &str {
        self.meta.get(key).map_or("", String::as_str)
    }

    /// The last tick with a message, if any.
    pub fn last_tick(&self) -> Option<u64> {
        self.ticks.keys().next_back().copied()
    }

    /// Ticks with a pose frame.
    pub fn pose_frames(&self) -> u64 {
        self.channels
            .iter()
            .find(|c| c.topic == Kind::PoseFrame.topic())
            .map_or(0, |c| c.messages)
    }
}

/// What the records say, gathered as they are read.
#[derive(Default)]
struct Raw {
    schemas: HashMap<u16, (String, String)>,
    /// Channel id → its stat (and the kind its topic names).
    channels: HashMap<u16, ChannelStat>,
    kinds: HashMap<u16, Kind>,
    metadata: HashMap<String, BTreeMap<String, String>>,
    ticks: BTreeMap<u64, Vec<Recorded>>,
}

impl Raw {
    fn take(&mut self, record: Record<'_>) -> Result<(), String> {
        match record {
            Record::Schema { header, .. } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                let (schema_name, schema_encoding) =
                    self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                if let Some(k) = Kind::from_topic(&c.topic) {
                    self.kinds.insert(c.id, k);
                }
                self.channels.entry(c.id).or_insert(ChannelStat {
                    topic: c.topic,
                    schema_name,
                    schema_encoding,
                    message_encoding: c.message_encoding,
                    messages: 0,
                });
            }
            Record::Message { header, data } => {
                let stat = self.channels.get_mut(&header.channel_id).ok_or_else(|| {
                    format!(
                        "corrupt MCAP: message {} of unknown channel {}",
                        header.sequence, header.channel_id
                    )
                })?;
                stat.messages += 1;
                if let Some(&kind) = self.kinds.get(&header.channel_id) {
                    let key: Key = serde_json::from_slice(&data).map_err(|e| {
                        format!(
                            "message {} on {}: not a {} of this format: {e}",
                            header.sequence,
                            kind.topic(),
                            kind.name()
                        )
                    })?;
                    self.ticks.entry(key.tick).or_default().push(Recorded {
                        kind,
                        robot: key.robot.map(RobotId),
                        json: data.into_owned(),
                    });
                }
            }
            Record::Metadata(m) => {
                self.metadata.insert(m.name, m.metadata);
            }
            _ => {}
        }
        Ok(())
    }
}

/// The recording's format and scenario, checked: its version is this build's, and the scenario
/// loads and hashes as it did when recorded.
fn check_meta(meta: &BTreeMap<String, String>) -> Result<Scenario, String> {
    let field = |k: &str| meta.get(k).map_or("", String::as_str);
    if field("format") != FORMAT {
        return Err(format!(
            "not a PuzzleSwarm recording (metadata format {:?})",
            field("format")
        ));
    }
    if field("format_version") != FORMAT_VERSION.to_string() {
        return Err(format!(
            "recording format version {} (recorded by puzzle {}); this puzzle {} reads version {FORMAT_VERSION}",
            field("format_version"),
            field("puzzle_version"),
            env!("CARGO_PKG_VERSION"),
        ));
    }
    let name = format!("the recorded scenario {:?}", field("scenario_name"));
    let s = Scenario::from_toml(field("scenario_toml"), &name).map_err(|e| e.to_string())?;
    let hash = format!("{:016x}", scenario_hash(&s));
    if hash != field("scenario_hash") {
        return Err(format!(
            "the recorded scenario hashes to {hash} here, {} when it was recorded (recorded by puzzle {}, another build)",
            field("scenario_hash"),
            field("puzzle_version")
        ));
    }
    Ok(s)
}
