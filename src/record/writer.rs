//! [`Recorder`]: the `--record FILE.mcap` of `simulate` and of the world process. The loop
//! hands it each message (the world's loop its one copy of what came, `simulate` what it built
//! for the tap), passed on in batches through a bounded queue; a thread of its own turns them
//! into JSON and writes the MCAP file, so the loop's tick pays only for that copy. The queue blocks when full rather than drop: a recording that lost messages could not
//! be replayed.

use super::{Channel, Encoder, FORMAT, FORMAT_VERSION, METADATA_NAME, SUMMARY_NAME};
use crate::input::Failure;
use mcap::records::{MessageHeader, Metadata};
use puzzle_process::loops::scenario_hash;
use puzzle_shared::Scenario;
use puzzle_transport::wire::{Header, Message};
use puzzle_world_process::Tap;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

/// Messages handed to the writer at once: one hand-over (and one wake-up of the writer) per
/// batch rather than per message.
const BATCH: usize = 256;
/// Batches the loop may get ahead of the writer before it waits.
const QUEUE: usize = 64;

/// Who made a recording, as its metadata says.
#[derive(Debug, Clone, Copy)]
pub struct RecordingInfo {
    /// `simulate` or `world`.
    pub source: &'static str,
    /// `lock-step` or `real-time`.
    pub clock: &'static str,
}

enum Item {
    Batch(Vec<(Header, Message)>),
    /// The run's summary (JSON), written as a metadata record before the file is closed.
    Summary(String),
}

/// What a finished recording holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Written {
    pub messages: u64,
    pub bytes: u64,
}

/// Records a run to an MCAP file: a [`Tap`] for the world's loop and for `simulate`.
pub struct Recorder {
    tx: Option<SyncSender<Item>>,
    worker: Option<JoinHandle<Result<u64, String>>>,
    path: PathBuf,
    batch: Vec<(Header, Message)>,
}

type McapWriter = mcap::Writer<BufWriter<File>>;

/// The metadata that makes the file a recording of `s`: the scenario itself (TOML), its seed
/// and hash, who recorded it and the versions, so `puzzle replay` can re-run it.
fn metadata(s: &Scenario, info: RecordingInfo) -> Metadata {
    let ids: Vec<u32> = s.robots.iter().map(|r| r.id.0).collect();
    let entries = [
        ("format", FORMAT.to_string()),
        ("format_version", FORMAT_VERSION.to_string()),
        ("puzzle_version", env!("CARGO_PKG_VERSION").to_string()),
        ("wire_version", puzzle_transport::codec::VERSION.to_string()),
        ("source", info.source.to_string()),
        ("clock", info.clock.to_string()),
        ("scenario_name", s.name.clone()),
        ("scenario_toml", s.to_toml()),
        ("scenario_hash", format!("{:016x}", scenario_hash(s))),
        ("seed", s.world.seed.to_string()),
        (
            "robot_ids",
            serde_json::to_string(&ids).expect("ids serialise"),
        ),
        ("control_rate_hz", s.world.control_rate_hz.to_string()),
    ];
    Metadata {
        name: METADATA_NAME.into(),
        metadata: entries.map(|(k, v)| (k.to_string(), v)).into(),
    }
}

impl Recorder {
    /// Creates `path` and starts the writer; a file that cannot be created is bad input.
    pub fn create(path: &Path, s: &Scenario, info: RecordingInfo) -> Result<Self, Failure> {
        let fail = |e: &dyn std::fmt::Display| {
            Failure::bad_input(format!("{}: --record: cannot write: {e}", path.display()))
        };
        crate::observe::check_record_path(path)?;
        let file = File::create(path).map_err(|e| fail(&e))?;
        // No compression: the crate's zstd and lz4 build C code, and the JSON of a tick is
        // written as it comes (chunks of 1 MiB keep the index small).
        let options = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .chunk_size(Some(1 << 20));
        let mut w = options.create(BufWriter::new(file)).map_err(|e| fail(&e))?;
        w.write_metadata(&metadata(s, info)).map_err(|e| fail(&e))?;
        let (tx, rx) = sync_channel(QUEUE);
        let encoder = Encoder::new(s);
        let worker = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_all(w, encoder, rx))
            .map_err(|e| fail(&e))?;
        Ok(Self {
            tx: Some(tx),
            worker: Some(worker),
            path: path.to_path_buf(),
            batch: Vec::with_capacity(BATCH),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the run's summary, closes the file and says what it holds.
    pub fn finish(mut self, summary: String) -> Result<Written, Failure> {
        self.hand_batch();
        if let Some(tx) = self.tx.as_ref() {
            let _ = tx.send(Item::Summary(summary));
        }
        self.tx = None;
        let done = self.worker.take().map(|w| w.join());
        let fail = |e: String| Failure::failed(format!("{}: recording: {e}", self.path.display()));
        let messages = match done {
            Some(Ok(Ok(n))) => n,
            Some(Ok(Err(e))) => return Err(fail(e)),
            Some(Err(_)) => return Err(fail("the writer thread panicked".into())),
            None => 0,
        };
        let bytes = std::fs::metadata(&self.path).map_or(0, |m| m.len());
        Ok(Written { messages, bytes })
    }
}

impl Recorder {
    /// Hands the messages gathered so far to the writer.
    fn hand_batch(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        if let Some(tx) = &self.tx
            && tx.send(Item::Batch(batch)).is_err()
        {
            // The writer stopped on an error, which `finish` reports.
            self.tx = None;
        }
    }
}

impl Drop for Recorder {
    /// A recorder dropped without `finish` (the run failed) still closes its file.
    fn drop(&mut self) {
        self.hand_batch();
        self.tx = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

impl Tap for Recorder {
    fn message(&mut self, header: Header, msg: Message) {
        self.batch.push((header, msg));
        if self.batch.len() >= BATCH {
            self.hand_batch();
        }
    }
}

/// The writer thread: every item until the loop hangs up, then the summary section.
fn write_all(mut w: McapWriter, mut encoder: Encoder, rx: Receiver<Item>) -> Result<u64, String> {
    let mut channels: HashMap<Channel, u16> = HashMap::new();
    let mut sequence: HashMap<Channel, u32> = HashMap::new();
    let mut messages = 0u64;
    for item in rx {
        match item {
            Item::Batch(batch) => {
                for out in batch.iter().flat_map(|(h, m)| encoder.encode(h, m)) {
                    let id = match channels.get(&out.channel) {
                        Some(&id) => id,
                        None => {
                            let id = add_channel(&mut w, out.channel).map_err(|e| e.to_string())?;
                            channels.insert(out.channel, id);
                            id
                        }
                    };
                    let seq = sequence.entry(out.channel).or_insert(0);
                    *seq += 1;
                    let header = MessageHeader {
                        channel_id: id,
                        sequence: *seq,
                        log_time: out.log_time_ns,
                        publish_time: out.log_time_ns,
                    };
                    w.write_to_known_channel(&header, &out.json)
                        .map_err(|e| e.to_string())?;
                    messages += 1;
                }
            }
            Item::Summary(text) => {
                let summary = Metadata {
                    name: SUMMARY_NAME.into(),
                    metadata: BTreeMap::from([("summary".to_string(), text)]),
                };
                w.write_metadata(&summary).map_err(|e| e.to_string())?;
            }
        }
    }
    w.finish().map_err(|e| e.to_string())?;
    Ok(messages)
}

/// The channel of one message kind (or the scene) with its JSON schema.
fn add_channel(w: &mut McapWriter, c: Channel) -> mcap::McapResult<u16> {
    let schema = serde_json::to_vec(&c.schema()).expect("a schema serialises");
    let schema_id = w.add_schema(c.schema_name(), "jsonschema", &schema)?;
    w.add_channel(schema_id, c.topic(), "json", &BTreeMap::new())
}
