//! iceoryx2 backend: zero-copy shared memory between the processes of one host.
//!
//! # Layout
//!
//! Every [`IceTransport`] owns one iceoryx2 [`Node`] (named [`TRANSPORT_NODE_NAME`]) through
//! which it opens one publish-subscribe service per topic; the service name *is* the topic
//! string (≤ 255 ASCII characters). Ports are created lazily: a publisher on the first
//! [`Transport::publish`] of a topic, a subscriber on the first [`Transport::subscribe`].
//! All files live under [`IceConfig::root`] and every shared-memory segment carries a prefix
//! derived from that root ([`IceConfig::file_prefix`]), so two swarms (or two test runs) with
//! different roots share nothing — not even the flat `/dev/shm` namespace, which iceoryx2 names by
//! prefix and service hash only.
//!
//! # Payload: a byte slice sized to the message
//!
//! Topics carry `[u8]` slices (`publish_subscribe::<[u8]>()`), not a fixed 64 KiB frame: a
//! publisher's data segment holds a fixed number of sample slots, and with a fixed frame every
//! slot would be 64 KiB even for a 100-byte command. Instead each publisher's slot (slice
//! capacity) is its message length rounded up to a power of two, at least
//! [`MIN_SLICE_CAPACITY`] and at most [`MAX_MESSAGE_BYTES`]. When a longer message comes, the
//! publisher is replaced by one with the larger capacity (at most six times per topic:
//! 1 → 2 → … → 64 KiB; in practice a topic keeps one size). The element type is `u8`, whose
//! iceoryx2 type name is the same in every crate, so no `#[type_name]` is needed.
//!
//! The allocation strategy is `Static`. iceoryx2's dynamic strategies would grow the slots by
//! themselves, but (reading the 0.10 source) a dynamic publisher allocates per-slot reference
//! counters for all 255 possible segments up front (255 × samples × 8 bytes of heap: 35 MiB at
//! the worst-case sample count below), and with a reduced preallocation an exhausted pool grows
//! the *number* of slots past those counters (an index out of bounds) instead of failing.
//! `Static` fails cleanly with `OutOfMemory`.
//!
//! # Service settings (fixed by whoever creates a service first)
//!
//! Every service is opened or created by `open_topic` with the same settings: at most
//! [`MAX_PUBLISHERS`] publishers (room for restarted processes whose dead ports await cleanup),
//! [`MAX_SUBSCRIBERS`] subscribers — [`FEW_SUBSCRIBERS`] for a robot's own topics
//! ([`names::readers`]), since every publish walks all reader slots — and [`MAX_NODES`] nodes
//! (a broadcast topic read by ~300 processes; iceoryx2's default of 20 nodes per service would
//! be the first limit hit), a
//! subscriber buffer of [`SUBSCRIBER_BUFFER`] with safe overflow (a slow reader loses its oldest
//! messages, the publisher never blocks) and no history.
//!
//! # Shared-memory footprint
//!
//! iceoryx2 sizes a publisher for the worst case `max_subscribers × (buffer + borrowed) + loans`
//! = 512 × 34 + 1 = 17 409 slots: a 1.1 GiB data segment for 64 KiB slots (545 MiB for the
//! 32 KiB slot of a pose frame), and 18 KiB of queues per publisher-subscriber connection. Pages
//! are only backed when touched and the slot pool reuses the most recently freed slot first, so
//! resident memory follows the samples in flight; but the worst case assumes every subscriber
//! holds a *different* set of samples, while all subscribers of a topic queue the same stream,
//! safe overflow keeps only the newest [`SUBSCRIBER_BUFFER`] of it, and this transport copies a
//! sample out and releases it inside [`Transport::recv`]. The samples in flight are the newest 32
//! plus the few a subscriber is copying at that instant. Each publisher therefore preallocates
//! [`SAMPLES_PER_PUBLISHER`] = 128 slots (`override_sample_preallocation`), which bounds the
//! worst case instead of only the usual case. Measured on this machine (apparent size /
//! resident after the first message):
//!
//! | per topic | data segment | service | per connection |
//! |---|---|---|---|
//! | 100-byte messages (1 KiB slots) | 135 KiB / 8 KiB | 90 / 28 KiB | 1 / 4 KiB |
//! | 24 KiB pose frame (32 KiB slots) | 4.0 MiB / 32 KiB | 90 / 28 KiB | 1 / 4 KiB |
//! | 64 KiB messages | 8.0 MiB / 72 KiB | 90 / 28 KiB | 1 / 4 KiB |
//!
//! A reader that stops reading makes a publisher cycle through ~33 slots (about 1 MiB resident
//! for pose frames). If more than ~95 subscribers were stalled in the middle of a copy at once,
//! `publish` would fail with a `Backend` error (out of samples) instead of blocking; it succeeds
//! again once they resume.
//!
//! # Receiving: event wake-ups, not a polling loop
//!
//! Each topic also has an iceoryx2 *event* service of the same name (services are keyed by name
//! and messaging pattern, so they do not clash), opened by `open_topic_events` with one set of
//! settings. A publisher notifies it after every send; a subscriber owns a listener on it, and
//! all listeners of a transport are attached to one `WaitSet` (epoll). [`Transport::recv`] keeps
//! a queue of the topics that were notified and polls those round robin (a topic that delivered
//! goes to the back, so a busy topic cannot starve the others; one found empty leaves the
//! queue). When the queue is empty it blocks in the `WaitSet` until a notification or the
//! timeout. Every [`FALLBACK_POLL`] it also polls all subscribed topics, a safety net should a
//! notification ever be lost. A notification sent between a poll and the wait stays pending in
//! the listener, so it is not lost; a zero timeout collects pending notifications and polls once.
//!
//! Why not sleep-and-poll: measured here, a loop sleeping 500 µs cost 5 % of a core per idle
//! process (this VM's timer wake-ups alone), and a poll round over 300 subscribed topics costs
//! 150 µs warm and about 1 ms cold. With events an idle process with 3 topics uses no measurable
//! CPU (≤ 0.25 %), one with 300 topics ~1.5 % (the fallback rounds), and a ping-pong between two
//! threads (the ponger subscribed to 300 topics) has a round trip of 140–200 µs p50, 0.3–0.5 ms
//! p99. The price: one notification per publish and subscriber (publish + notify to 300
//! subscribers took 52 µs) and more file descriptors (see Limits).
//!
//! Order is kept per publisher, except around a capacity growth, where the last messages of the
//! old publisher may arrive after the first ones of its replacement.
//!
//! # Liveness
//!
//! [`Transport::declare_alive`] creates an extra node named [`LIVENESS_NODE_PREFIX`] + name (so
//! names may have up to 128 − 13 = 115 ASCII characters) that lives as long as the transport.
//! iceoryx2 tells alive from dead nodes by an OS file lock that the kernel drops with the process,
//! so a process killed by SIGKILL is seen dead at once. Before creating the node, the existing
//! nodes are listed: an alive holder of the name means [`TransportError::NameTaken`]; a dead one
//! has its stale resources removed. Two processes racing for the same name could both pass that
//! check, so the liveness node also *creates* (never opens) an event service named
//! [`LIVENESS_LOCK_PREFIX`] + name: creation is exclusive, the loser gets `NameTaken`, and the
//! service disappears with its holder (or with the cleanup of its dead holder).
//!
//! [`Transport::alive`] lists the nodes under the root, returns the names of the alive liveness
//! nodes and removes the stale resources of every dead node it meets (liveness or not), so the
//! files of a killed process vanish at the next listing anywhere in the swarm (the world's and
//! the coordinator's listing threads list all the time). In the test, a SIGKILLed child was
//! reported dead by the first listing after the kill and its name could be taken again at once.
//!
//! Listing reads and parses every node's details file, so it costs O(processes): about 100 µs
//! per node here; with 300 transports that each hold a name (600 nodes) a listing took
//! 55–70 ms, and `new` + `declare_alive` ~150 ms (two listings). The runtime loops call `alive()`
//! every tick, so for a caller that asks again within [`SCANNER_IDLE`] the listing runs on a
//! thread of its own (`Scanner`, which lists once before it answers), repeated every
//! max([`ALIVE_CACHE_MIN`], [`ALIVE_CACHE_FACTOR`] × the listing's duration); `alive()` then
//! answers at once from the newest listing. A name appears or disappears at most that late plus
//! one listing (100 ms in a small swarm, ~0.7 s with 600 nodes), the thread lists at most a
//! tenth of the time, and it ends after [`SCANNER_IDLE`] without an `alive()`. Before it, a world
//! or coordinator stalled its tick for the whole listing (13 ms with 64 agents) every 130 ms.
//! An occasional caller (an agent checking on the world) lists synchronously instead, so
//! hundreds of agents do not keep hundreds of listing threads.
//!
//! Neither `new` nor `declare_alive` lists the nodes as long as the name is free: the exclusive
//! lock service decides, and only when it exists already does `declare_alive` list (to tell a
//! live holder from a dead one, whose files it removes before trying again). 256 agents that
//! each listed all nodes twice while starting took 19 s to start; the listing threads of the
//! world and the coordinator remove dead processes' files as they go.
//!
//! # Limits
//!
//! - Ports of `ipc::Service` are `!Send`: an `IceTransport` stays on the thread that made it.
//! - Signal handling is disabled (`SignalHandlingMode::Disabled`): the process owns its signals.
//! - After a clean drop, iceoryx2 still keeps the (empty) `nodes/` and `services/` directories
//!   under the root and one 16-byte `<prefix>…global_mgmt` segment in `/dev/shm` per prefix.
//! - All processes of a swarm must use the same iceoryx2 version (0.10.0) and the same user.
//! - A killed process's files and segments stay until a transport of the same root lists the
//!   nodes (`alive`, or `declare_alive` of a name already held). Deleting only the root directory after killing a swarm orphans
//!   its `/dev/shm` segments for good: use [`IceConfig::remove_all`] once no process is left.
//! - File descriptors: iceoryx2 keeps one per mapping. Measured: 8 per subscribed topic, 10 per
//!   publishing topic (half of each for the wake-up events), 2 more per connected peer. A world
//!   that subscribes to 300 command topics needs ~3 000, above the common soft limit of 1 024:
//!   raise `ulimit -n` for such processes (it is 20 000 on this machine).

use crate::{MAX_MESSAGE_BYTES, Received, Transport, TransportError, names};
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{
    AllocationStrategy, BackpressureStrategy, CallbackProgression, Config, FileName, LogLevel,
    Node, NodeBuilder, NodeName, NodeState, SemanticString, ServiceName, SignalHandlingMode,
    WaitSet, WaitSetBuilder, WaitSetGuard, ipc,
};
use iceoryx2::service::Service as _;
use iceoryx2::service::builder::event::EventCreateError;
use iceoryx2::service::messaging_pattern::MessagingPattern as Pattern;
use iceoryx2::service::port_factory::{PortFactory, event, publish_subscribe};
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern;
use std::collections::{HashMap, HashSet, VecDeque};
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

const BACKEND: &str = "iceoryx2";

/// Most publishers of one topic (restarted processes leave dead ports until they are cleaned).
pub const MAX_PUBLISHERS: usize = 8;
/// Most subscribers of one topic (a broadcast topic is read by every process of a swarm).
pub const MAX_SUBSCRIBERS: usize = 512;
/// Most subscribers of a topic with [`names::Readers::Few`] (one reader, observers, and the
/// dead ports of restarted readers until they are cleaned). Every publish and notification walks
/// all of a service's reader slots in shared memory, so a 512-slot per-robot topic cost its agent
/// ~20 µs per publish with 256 agents on two cores; 16 slots make it negligible.
pub const FEW_SUBSCRIBERS: usize = 16;
/// Most nodes (processes) that may open one topic.
pub const MAX_NODES: usize = 512;
/// Messages a subscriber queues per publisher; on overflow the oldest is dropped.
pub const SUBSCRIBER_BUFFER: usize = 32;
/// Samples a subscriber may hold at once (this transport holds one, only while copying it).
pub const SUBSCRIBER_MAX_BORROWED: usize = 2;
/// Samples preallocated per publisher (see the module documentation).
pub const SAMPLES_PER_PUBLISHER: usize = 4 * SUBSCRIBER_BUFFER;
/// Smallest slice capacity of a publisher, bytes.
pub const MIN_SLICE_CAPACITY: usize = 1024;
/// Longest blocking wait of [`Transport::recv`] between two polls of its subscribers.
pub const FALLBACK_POLL: Duration = Duration::from_millis(100);
/// Node-name prefix that marks a liveness node; the rest of the node name is the liveness name.
pub const LIVENESS_NODE_PREFIX: &str = "puzzle-alive:";
/// Name of the node every transport uses for its topics.
pub const TRANSPORT_NODE_NAME: &str = "puzzle-transport";
/// Service-name prefix of the event service that makes a liveness name exclusive.
pub const LIVENESS_LOCK_PREFIX: &str = "puzzle-liveness-lock/";
/// Default parent directory of the per-swarm roots, in memory (tmpfs). iceoryx2 writes and
/// `fsync`s a file for every node, service and port it creates; on a disk-backed `/tmp` each
/// `fsync` is a disk flush, and 256 agents starting up (or a directive publisher connecting to
/// 256 readers) took tens of seconds.
pub const DEFAULT_BASE: &str = "/dev/shm/puzzleswarm-iox2";
/// Where the per-swarm roots go on a host without `/dev/shm`.
pub const FALLBACK_BASE: &str = "/tmp/puzzleswarm-iox2";
/// Shortest time [`Transport::alive`] reuses its last node scan (see [`IceTransport`]).
pub const ALIVE_CACHE_MIN: Duration = Duration::from_millis(100);
/// [`Transport::alive`] reuses its last scan for at least this many times the scan's duration.
pub const ALIVE_CACHE_FACTOR: u32 = 10;
/// The listing thread of [`Transport::alive`] ends when not asked for this long (an agent asks
/// only while it waits long for the world; hundreds of idle listers would cost whole cores).
pub const SCANNER_IDLE: Duration = Duration::from_secs(1);
/// Where POSIX shared memory appears as files (Linux).
const SHM_DIR: &str = "/dev/shm";
/// How long `declare_alive` waits for another cleaner of a dead holder of the same name.
const STALE_CLEANUP_TIMEOUT: Duration = Duration::from_millis(500);

/// The parent of the per-swarm roots on this host: [`DEFAULT_BASE`], or [`FALLBACK_BASE`] where
/// there is no `/dev/shm`.
fn base() -> &'static str {
    if std::path::Path::new(SHM_DIR).is_dir() {
        DEFAULT_BASE
    } else {
        FALLBACK_BASE
    }
}

/// What [`IceConfig::remove_dead`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cleaned {
    /// Dead nodes whose files were removed.
    pub removed: usize,
    /// Live nodes left alone.
    pub alive: usize,
}

/// Where a swarm's iceoryx2 files live.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IceConfig {
    /// The iceoryx2 root path (an absolute directory; a trailing '/' is added if missing).
    pub root: PathBuf,
}

impl IceConfig {
    /// The default root of `swarm`: `/dev/shm/puzzleswarm-iox2/<swarm>/` ([`DEFAULT_BASE`]),
    /// or under [`FALLBACK_BASE`] where there is no `/dev/shm`.
    pub fn for_swarm(swarm: &str) -> IceConfig {
        IceConfig {
            root: PathBuf::from(format!("{}/{swarm}/", base())),
        }
    }

    /// The swarms that have a root under this host's base directory, sorted.
    pub fn local_swarms() -> Result<Vec<String>, TransportError> {
        let entries = match std::fs::read_dir(base()) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(backend(format!("list {}: {e}", base()))),
        };
        let mut swarms: Vec<String> = entries
            .flatten()
            .filter(|e| e.path().is_dir())
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .collect();
        swarms.sort();
        Ok(swarms)
    }

    /// The root as iceoryx2 sees it: absolute, UTF-8, ending with '/'.
    pub fn root_string(&self) -> Result<String, TransportError> {
        let absolute = std::path::absolute(&self.root)
            .map_err(|e| backend(format!("root path {:?}: {e}", self.root)))?;
        let mut root = absolute
            .to_str()
            .ok_or_else(|| backend(format!("root path {:?} is not UTF-8", self.root)))?
            .to_string();
        if !root.ends_with('/') {
            root.push('/');
        }
        Ok(root)
    }

    /// The prefix of every file and shared-memory segment of this root: `pz` + a 64-bit FNV-1a
    /// hash of [`IceConfig::root_string`] in hex + `_`. Stable across builds and processes.
    pub fn file_prefix(&self) -> Result<String, TransportError> {
        let root = self.root_string()?;
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        for byte in root.bytes() {
            hash ^= u64::from(byte);
            hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
        Ok(format!("pz{hash:016x}_"))
    }

    /// Removes the root directory and every `/dev/shm` segment carrying this root's prefix:
    /// what a swarm leaves behind when its processes were killed and nobody cleaned up after
    /// them (removing only the directory would orphan the segments, since the cleanup of dead
    /// nodes needs their files). Call it only when no process uses the root any more.
    pub fn remove_all(&self) -> Result<(), TransportError> {
        let root = self.root_string()?;
        let prefix = self.file_prefix()?;
        match std::fs::remove_dir_all(&root) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(backend(format!("remove {root}: {e}"))),
        }
        let entries = match std::fs::read_dir(SHM_DIR) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(backend(format!("list {SHM_DIR}: {e}"))),
        };
        for entry in entries.flatten() {
            if entry
                .file_name()
                .to_str()
                .is_some_and(|n| n.starts_with(&prefix))
            {
                std::fs::remove_file(entry.path())
                    .map_err(|e| backend(format!("remove {:?}: {e}", entry.path())))?;
            }
        }
        Ok(())
    }

    /// Removes what dead processes left under this root (a process killed by a signal cannot
    /// clean up after itself): the files of every dead node, never a live node's; and, when no
    /// node is left alive, the whole root and its `/dev/shm` segments ([`IceConfig::remove_all`]).
    /// Returns how many dead nodes it removed and how many live ones it left.
    pub fn remove_dead(&self) -> Result<Cleaned, TransportError> {
        if !std::path::Path::new(&self.root_string()?).exists() {
            return Ok(Cleaned::default());
        }
        let listing = list_nodes(&self.iceoryx2()?, None)?;
        let cleaned = Cleaned {
            removed: listing.removed,
            alive: listing.live_nodes,
        };
        if cleaned.alive == 0 && !self.in_use()? {
            self.remove_all()?;
        }
        Ok(cleaned)
    }

    /// Whether a live process still has a node under this root (an observer, a `puzzle status`,
    /// a process of the swarm that has not exited yet): then [`IceConfig::remove_all`] must wait.
    pub fn in_use(&self) -> Result<bool, TransportError> {
        if !std::path::Path::new(&self.root_string()?).exists() {
            return Ok(false);
        }
        let config = self.iceoryx2()?;
        let mut alive = false;
        Node::<Service>::list(&config, |state| {
            alive |= matches!(state, NodeState::Alive(_));
            if alive {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        })
        .map_err(|e| backend(format!("list nodes: {e:?}")))?;
        Ok(alive)
    }

    /// The iceoryx2 configuration: defaults with this root and prefix.
    fn iceoryx2(&self) -> Result<Config, TransportError> {
        quiet_iceoryx2();
        let root = self.root_string()?;
        std::fs::create_dir_all(&root).map_err(|e| backend(format!("create {root}: {e}")))?;
        let mut config = Config::default();
        let path = iceoryx2::prelude::Path::new(root.as_bytes())
            .map_err(|e| backend(format!("root path {root:?}: {e:?}")))?;
        config.global.set_root_path(&path);
        let prefix = self.file_prefix()?;
        config.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|e| backend(format!("file prefix {prefix:?}: {e:?}")))?;
        // A node lists every node of the root to clean the dead ones when it is created (kept:
        // that is how `new` cleans up after killed processes) and again when it is dropped
        // (turned off: with hundreds of nodes that made every exit cost tens of milliseconds, and
        // `alive`, `declare_alive` and `new` clean up anyway).
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        Ok(config)
    }
}

/// iceoryx2's own log level, set once per process: errors only unless `IOX2_LOG_LEVEL` says
/// otherwise. At its default (info) every warning about a dead process's ports printed a dump
/// of iceoryx2's internals of about 4 KB into every process's log; [`scan`] logs one line of its
/// own per dead process instead.
fn quiet_iceoryx2() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Error));
}

type Service = ipc::Service;
type TopicService = publish_subscribe::PortFactory<Service, [u8], ()>;
type TopicPublisher = Publisher<Service, [u8], ()>;
type TopicSubscriber = Subscriber<Service, [u8], ()>;
type TopicEvents = event::PortFactory<Service>;

/// One opened topic. Fields drop in order: ports before their services.
struct Topic {
    subscriber: Option<TopicSubscriber>,
    /// The publisher, its slice capacity (bytes), and the notifier that wakes the subscribers.
    publisher: Option<(TopicPublisher, usize, Notifier<Service>)>,
    events: TopicEvents,
    service: TopicService,
}

/// One listener per subscribed topic (in subscription order), all attached to one `WaitSet`.
struct Wakeups {
    /// SAFETY: the guards borrow `waitset` and `listeners` with a lifetime extended to
    /// `'static`. This is sound because (1) both live in `Rc` allocations that never move and
    /// are never mutated through the `Rc`s, (2) a guard never leaves this struct, and (3) the
    /// guards are dropped before the `Rc`s they borrow from: `clear` and `Drop` drop them first,
    /// and they are declared first, so field drop order agrees.
    guards: Vec<WaitSetGuard<'static, 'static, Service>>,
    listeners: Vec<Rc<Listener<Service>>>,
    waitset: Rc<WaitSet<Service>>,
}

impl Wakeups {
    fn new() -> Result<Self, TransportError> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Service>()
            .map_err(|e| backend(format!("create wait set: {e:?}")))?;
        Ok(Wakeups {
            guards: Vec::new(),
            listeners: Vec::new(),
            waitset: Rc::new(waitset),
        })
    }

    fn attach(&mut self, listener: Listener<Service>, topic: &str) -> Result<(), TransportError> {
        let listener = Rc::new(listener);
        let waitset = Rc::clone(&self.waitset);
        let guard = waitset
            .attach_notification(listener.as_ref())
            .map_err(|e| backend(format!("wait for {topic:?}: {e:?}")))?;
        // SAFETY: see `guards`; the referents stay alive in `self.waitset` and `self.listeners`.
        let guard = unsafe {
            std::mem::transmute::<
                WaitSetGuard<'_, '_, Service>,
                WaitSetGuard<'static, 'static, Service>,
            >(guard)
        };
        self.guards.push(guard);
        self.listeners.push(listener);
        Ok(())
    }

    /// Blocks until a listener is notified or `timeout` passes (zero: does not block), consumes
    /// the pending notifications of the listeners that fired, so the next wait blocks again, and
    /// returns their indices.
    fn wait(&self, timeout: Duration) -> Result<Vec<usize>, TransportError> {
        let mut fired = Vec::new();
        if self.guards.is_empty() {
            std::thread::sleep(timeout);
            return Ok(fired);
        }
        self.waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if let Some(index) = self.guards.iter().position(|g| id.has_event_from(g)) {
                        fired.push(index);
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| backend(format!("wait: {e:?}")))?;
        for &index in &fired {
            if let Some(listener) = self.listeners.get(index) {
                listener
                    .try_wait(|_| {})
                    .map_err(|e| backend(format!("consume notifications: {e:?}")))?;
            }
        }
        Ok(fired)
    }

    fn clear(&mut self) {
        self.guards.clear();
        self.listeners.clear();
    }
}

impl Drop for Wakeups {
    fn drop(&mut self) {
        self.clear();
    }
}

/// A held liveness name. Fields drop in order: the lock service before its node.
struct Liveness {
    _lock: event::PortFactory<Service>,
    _node: Node<Service>,
}

/// The iceoryx2 transport of one process (see the module documentation). `alive()` answers
/// from a background listing at most max([`ALIVE_CACHE_MIN`], [`ALIVE_CACHE_FACTOR`] × its
/// duration) old.
pub struct IceTransport {
    wakeups: Wakeups,
    topics: HashMap<String, Topic>,
    /// Subscribed topics in subscription order; topic `i` owns listener `i` of `wakeups`.
    subscribed: Vec<String>,
    /// Subscribed topics that may hold messages (notified, or not yet found empty), in polling
    /// order; `queued[i]` tells whether topic `i` is in it.
    ready: VecDeque<usize>,
    queued: Vec<bool>,
    /// When every subscriber is polled again, notified or not (the safety net).
    full_poll_at: Instant,
    /// Messages that only that safety net found (no notification had marked their topic).
    fallback_deliveries: u64,
    liveness: HashMap<String, Liveness>,
    /// Where this transport enters the ids of the publishers it creates (a bridge's writer).
    registry: Option<PublisherSet>,
    /// Messages from these publishers are dropped on receipt (a bridge's reader: what its own
    /// writer published must not go back where it came from), and how many were.
    ignored: Option<PublisherSet>,
    ignored_count: u64,
    /// The topics [`IceTransport::interest`] last listed: the service directory's modification
    /// time then, when, and the topics.
    listed: Option<(Option<std::time::SystemTime>, Instant, Vec<String>)>,
    /// The background listing `alive` answers from, started once it is asked twice within
    /// [`SCANNER_IDLE`].
    scanner: Option<Scanner>,
    /// When `alive` was last asked.
    asked: Option<Instant>,
    node: Node<Service>,
    config: Config,
}

fn backend(message: String) -> TransportError {
    TransportError::Backend {
        backend: BACKEND,
        message,
    }
}

fn invalid(name: &str, reason: impl Into<String>) -> TransportError {
    TransportError::InvalidName {
        name: name.to_string(),
        reason: reason.into(),
    }
}

/// Checks what iceoryx2 accepts in names: non-empty, printable ASCII, at most `max` bytes.
fn check_name(name: &str, what: &str, max: usize) -> Result<(), TransportError> {
    if name.is_empty() {
        return Err(invalid(name, format!("empty {what}")));
    }
    if !name.bytes().all(|b| b.is_ascii_graphic() || b == b' ') {
        return Err(invalid(name, format!("{what} must be printable ASCII")));
    }
    if name.len() > max {
        return Err(invalid(name, format!("{what} longer than {max} bytes")));
    }
    Ok(())
}

/// The liveness name a node carries, if it is a liveness node.
fn liveness_name(view: &impl NodeView) -> Option<&str> {
    view.details()
        .as_ref()?
        .name()
        .as_str()
        .strip_prefix(LIVENESS_NODE_PREFIX)
}

fn create_node(config: &Config, name: &str) -> Result<Node<Service>, TransportError> {
    let node_name =
        NodeName::new(name).map_err(|e| invalid(name, format!("not a node name: {e:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Service>()
        .map_err(|e| backend(format!("create node {name:?}: {e:?}")))
}

/// Opens or creates the service of `topic`. The only place that builds a topic service, so all
/// of them have the same settings whoever creates them first.
fn open_topic(node: &Node<Service>, topic: &str) -> Result<TopicService, TransportError> {
    check_name(topic, "topic", ServiceName::max_len())?;
    let name = ServiceName::new(topic)
        .map_err(|e| invalid(topic, format!("not a service name: {e:?}")))?;
    node.service_builder(&name)
        .publish_subscribe::<[u8]>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(max_subscribers(topic))
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .subscriber_max_borrowed_samples(SUBSCRIBER_MAX_BORROWED)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| backend(format!("open topic {topic:?}: {e:?}")))
}

/// Opens or creates the event service of `topic` that wakes its subscribers. The only place
/// that builds one.
fn open_topic_events(node: &Node<Service>, topic: &str) -> Result<TopicEvents, TransportError> {
    let name = ServiceName::new(topic)
        .map_err(|e| invalid(topic, format!("not a service name: {e:?}")))?;
    node.service_builder(&name)
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .max_listeners(max_subscribers(topic))
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| backend(format!("open events of topic {topic:?}: {e:?}")))
}

/// Lists the nodes under the root: returns the liveness names of the alive ones and removes
/// the stale resources of the dead ones. Dead holders of `waiting_for` are cleaned blocking
/// (bounded), so that name can be taken right after.
fn scan(config: &Config, waiting_for: Option<&str>) -> Result<Names, TransportError> {
    Ok(list_nodes(config, waiting_for)?.names)
}

/// The liveness names of one listing.
#[derive(Debug, Clone, Default)]
struct Names {
    /// Every name held by a live node, sorted, without duplicates.
    all: Vec<String>,
    /// Those of them held by nodes of this process (a bridge's stand-ins for remote processes).
    here: Vec<String>,
}

/// Whether a node was created by this process (its id carries the creator's pid).
fn created_here(id: &iceoryx2::identifiers::UniqueNodeId) -> bool {
    id.pid::<Service>()
        .is_ok_and(|pid| u32::try_from(pid.value()).is_ok_and(|p| p == std::process::id()))
}

/// What one listing of a root's nodes found.
struct Listing {
    /// The liveness names of the live nodes.
    names: Names,
    /// Live nodes of any kind.
    live_nodes: usize,
    /// Dead nodes whose files this listing removed.
    removed: usize,
}

/// Lists the nodes under `config`'s root, removing the files of every dead one (see [`scan`]).
fn list_nodes(config: &Config, waiting_for: Option<&str>) -> Result<Listing, TransportError> {
    let mut names = Names::default();
    let (mut live_nodes, mut removed_nodes) = (0, 0);
    Node::<Service>::list(config, |state| {
        match state {
            NodeState::Alive(view) => {
                live_nodes += 1;
                if let Some(name) = liveness_name(&view) {
                    names.all.push(name.to_string());
                    if created_here(view.id()) {
                        names.here.push(name.to_string());
                    }
                }
            }
            NodeState::Dead(view) => {
                let node = liveness_name(&view)
                    .unwrap_or(TRANSPORT_NODE_NAME)
                    .to_string();
                let holds_wanted = waiting_for.is_some() && Some(node.as_str()) == waiting_for;
                // Failures are ignored: another process may be cleaning the same node, and
                // the next scan tries again.
                let removed = if holds_wanted {
                    view.blocking_remove_stale_resources(STALE_CLEANUP_TIMEOUT)
                } else {
                    view.try_remove_stale_resources()
                };
                if removed.is_ok() {
                    removed_nodes += 1;
                    tracing::info!(node, "removed the files of a dead process's iceoryx2 node");
                }
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| backend(format!("list nodes: {e:?}")))?;
    names.all.sort();
    names.all.dedup();
    Ok(Listing {
        names,
        live_nodes,
        removed: removed_nodes,
    })
}

/// The node listing of `alive`, kept fresh by a thread of its own: a listing reads every node's
/// files (about 100 µs per node here, 13 ms with 64 agents), and the world and the coordinator,
/// which ask every tick, would stall their tick on it.
struct Scanner {
    last: Arc<Mutex<Result<Names, String>>>,
    /// When `alive` last asked: a thread nobody asks for [`SCANNER_IDLE`] ends.
    asked: Arc<Mutex<Instant>>,
    /// Dropping it stops the thread at once.
    stop: Option<mpsc::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Scanner {
    /// Starts the thread with a first listing done here, so the first answer is fresh.
    fn start(config: &Config) -> Result<Self, TransportError> {
        let last = Arc::new(Mutex::new(Ok(scan(config, None)?)));
        let (stop, stopped) = mpsc::channel::<()>();
        let asked = Arc::new(Mutex::new(Instant::now()));
        let (config, shared, asked_at) = (config.clone(), Arc::clone(&last), Arc::clone(&asked));
        let thread = std::thread::Builder::new()
            .name("iceoryx2-liveness".into())
            .spawn(move || {
                let mut took = Duration::ZERO;
                // Listing at most a tenth of the time keeps the thread's cost bounded however
                // many nodes there are; it ends when the transport drops its sender.
                while let Err(mpsc::RecvTimeoutError::Timeout) =
                    stopped.recv_timeout(ALIVE_CACHE_MIN.max(took * ALIVE_CACHE_FACTOR))
                {
                    if asked_at
                        .lock()
                        .map_or(true, |at| at.elapsed() > SCANNER_IDLE)
                    {
                        return;
                    }
                    let start = Instant::now();
                    let names = scan(&config, None).map_err(|e| e.to_string());
                    took = start.elapsed();
                    if let Ok(mut last) = shared.lock() {
                        *last = names;
                    }
                }
            })
            .map_err(|e| backend(format!("start the liveness thread: {e}")))?;
        Ok(Self {
            last,
            asked,
            stop: Some(stop),
            thread: Some(thread),
        })
    }

    /// Whether the thread still lists (it ends once nobody asks).
    fn running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    fn names(&self) -> Result<Names, TransportError> {
        if let Ok(mut at) = self.asked.lock() {
            *at = Instant::now();
        }
        match self.last.lock() {
            Ok(last) => last.clone().map_err(backend),
            Err(_) => Err(backend("the liveness thread panicked".into())),
        }
    }
}

impl Drop for Scanner {
    fn drop(&mut self) {
        self.stop.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Publisher ids shared between the transports of one process (see
/// [`IceTransport::register_publishers`]).
pub type PublisherSet = Arc<Mutex<HashSet<u128>>>;

fn register(registry: Option<&PublisherSet>, publisher: &TopicPublisher) {
    if let Some(set) = registry {
        set.lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .insert(publisher.id().value());
    }
}

fn contains(set: &PublisherSet, id: u128) -> bool {
    set.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .contains(&id)
}

/// Who uses a topic on this host, as [`IceTransport::interest`] finds it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Interest {
    /// The topic (its service name).
    pub topic: String,
    /// Publishers of other processes.
    pub publishers: usize,
    /// Subscribers of other processes.
    pub subscribers: usize,
}

/// Reader slots of the services of `topic`.
fn max_subscribers(topic: &str) -> usize {
    match names::readers(topic) {
        names::Readers::Few => FEW_SUBSCRIBERS,
        names::Readers::Many => MAX_SUBSCRIBERS,
    }
}

/// The slice capacity of a publisher that must carry `len` bytes.
fn capacity_for(len: usize) -> usize {
    len.max(MIN_SLICE_CAPACITY)
        .next_power_of_two()
        .min(MAX_MESSAGE_BYTES)
}

fn create_publisher(
    service: &TopicService,
    topic: &str,
    capacity: usize,
) -> Result<TopicPublisher, TransportError> {
    service
        .publisher_builder()
        .initial_max_slice_len(capacity)
        .allocation_strategy(AllocationStrategy::Static)
        .max_loaned_samples(1)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .override_sample_preallocation(|worst_case| worst_case.min(SAMPLES_PER_PUBLISHER))
        .create()
        .map_err(|e| backend(format!("create publisher on {topic:?}: {e:?}")))
}

impl IceTransport {
    /// Opens the transport of this process under `config.root` (created if missing). It does
    /// not list the other nodes (see the module documentation).
    pub fn new(config: &IceConfig) -> Result<Self, TransportError> {
        let mut config = config.iceoryx2()?;
        // No node of this transport lists the others when it is created (see the module
        // documentation): listing is left to `alive` and to `declare_alive` on a conflict.
        config.global.node.cleanup_dead_nodes_on_creation = false;
        let node = create_node(&config, TRANSPORT_NODE_NAME)?;
        Ok(IceTransport {
            wakeups: Wakeups::new()?,
            topics: HashMap::new(),
            subscribed: Vec::new(),
            ready: VecDeque::new(),
            queued: Vec::new(),
            full_poll_at: Instant::now(),
            fallback_deliveries: 0,
            liveness: HashMap::new(),
            registry: None,
            ignored: None,
            ignored_count: 0,
            listed: None,
            scanner: None,
            asked: None,
            node,
            config,
        })
    }

    /// How many received messages only the periodic poll of every subscriber ([`FALLBACK_POLL`])
    /// found, because no notification had woken the receiver for them: zero when wake-ups work.
    pub fn fallback_deliveries(&self) -> u64 {
        self.fallback_deliveries
    }

    /// The topic entry, opening its service on first use.
    fn topic(&mut self, topic: &str) -> Result<&mut Topic, TransportError> {
        if !self.topics.contains_key(topic) {
            let service = open_topic(&self.node, topic)?;
            let events = open_topic_events(&self.node, topic)?;
            self.topics.insert(
                topic.to_string(),
                Topic {
                    subscriber: None,
                    publisher: None,
                    events,
                    service,
                },
            );
        }
        self.topics
            .get_mut(topic)
            .ok_or_else(|| backend(format!("topic {topic:?} vanished")))
    }

    /// `topic`, with a publisher whose slices hold `len` bytes: the one there is, or a new one
    /// (and the topic's notifier, created once).
    fn ready_publisher(&mut self, topic: &str, len: usize) -> Result<&mut Topic, TransportError> {
        let registry = self.registry.clone();
        let entry = self.topic(topic)?;
        if matches!(&entry.publisher, Some((_, capacity, _)) if *capacity >= len) {
            return Ok(entry);
        }
        let capacity = capacity_for(len);
        let notifier = match entry.publisher.take() {
            // Keep the notifier; free the smaller publisher's slot first.
            Some((old, _, notifier)) => {
                drop(old);
                notifier
            }
            None => entry
                .events
                .notifier_builder()
                .create()
                .map_err(|e| backend(format!("create notifier on {topic:?}: {e:?}")))?,
        };
        let publisher = create_publisher(&entry.service, topic, capacity)?;
        register(registry.as_ref(), &publisher);
        entry.publisher = Some((publisher, capacity, notifier));
        Ok(entry)
    }

    /// Marks subscribed topic `index` as possibly holding messages.
    fn mark_ready(&mut self, index: usize) {
        if let Some(queued) = self.queued.get_mut(index)
            && !*queued
        {
            *queued = true;
            self.ready.push_back(index);
        }
    }

    /// Receives from the ready topics in turn: a topic that delivers goes to the back of the
    /// queue (round robin), one found empty leaves it. A receive failure is reported only when
    /// no ready topic had a message.
    fn poll_ready(&mut self) -> Result<Option<Received>, TransportError> {
        let mut failure = None;
        while let Some(index) = self.ready.pop_front() {
            let topic = &self.subscribed[index];
            let received = match self.topics.get(topic).and_then(|t| t.subscriber.as_ref()) {
                Some(subscriber) => subscriber.receive(),
                None => Ok(None),
            };
            match received {
                Ok(Some(sample)) => {
                    let from = sample.header().publisher_id().value();
                    let bytes = sample.payload().to_vec();
                    drop(sample); // give the sample back to its publisher at once
                    self.ready.push_back(index);
                    if self.ignored.as_ref().is_some_and(|set| contains(set, from)) {
                        self.ignored_count += 1;
                        continue;
                    }
                    return Ok(Some(Received {
                        topic: topic.clone(),
                        bytes,
                    }));
                }
                Ok(None) => self.queued[index] = false,
                Err(e) => {
                    self.queued[index] = false;
                    failure.get_or_insert_with(|| backend(format!("receive on {topic:?}: {e:?}")));
                }
            }
        }
        match failure {
            Some(e) => Err(e),
            None => Ok(None),
        }
    }

    /// Collects the notifications that arrive within `timeout` (zero: those already pending).
    fn collect(&mut self, timeout: Duration) -> Result<(), TransportError> {
        for index in self.wakeups.wait(timeout)? {
            self.mark_ready(index);
        }
        Ok(())
    }
}

/// What a bridge between this host and others needs beyond [`Transport`]: telling its own
/// messages from the host's, following who uses which topic, and holding and giving up names
/// for processes elsewhere.
impl IceTransport {
    /// Enters the id of every publisher this transport creates into `set` before its first
    /// message goes out (a bridge's writer: its reader drops them, [`Self::ignore_publishers`]).
    pub fn register_publishers(&mut self, set: PublisherSet) {
        self.registry = Some(set);
    }

    /// Drops, on receipt, every message whose publisher is in `set`.
    pub fn ignore_publishers(&mut self, set: PublisherSet) {
        self.ignored = Some(set);
    }

    /// Messages dropped so far because their publisher was in the ignored set.
    pub fn ignored(&self) -> u64 {
        self.ignored_count
    }

    /// Stops receiving `topic` (nothing if it is not subscribed): its subscriber and listener
    /// go, so its publishers no longer queue for this process or wake it.
    pub fn unsubscribe(&mut self, topic: &str) {
        let Some(index) = self.subscribed.iter().position(|t| t == topic) else {
            return;
        };
        // The guard before its listener (it borrows it), the subscriber last.
        self.wakeups.guards.remove(index);
        self.wakeups.listeners.remove(index);
        self.subscribed.remove(index);
        self.queued.remove(index);
        self.ready = self
            .ready
            .iter()
            .filter(|&&i| i != index)
            .map(|&i| if i > index { i - 1 } else { i })
            .collect();
        if let Some(entry) = self.topics.get_mut(topic) {
            entry.subscriber = None;
        }
    }

    /// Gives up a liveness name this transport holds ([`Transport::declare_alive`]); whether it
    /// held it.
    pub fn withdraw_alive(&mut self, name: &str) -> bool {
        self.liveness.remove(name).is_some()
    }

    /// The liveness names held by other processes on this host, sorted (what [`Transport::alive`]
    /// lists, without the names held by any transport of this process).
    pub fn alive_elsewhere(&mut self) -> Result<Vec<String>, TransportError> {
        let names = self.listing()?;
        Ok(names
            .all
            .into_iter()
            .filter(|n| !names.here.contains(n) && !self.liveness.contains_key(n))
            .collect())
    }

    /// Every topic under `prefix` with its publishers and subscribers of other processes on this
    /// host, sorted by topic. Opens each topic's service once (and keeps it). The services are
    /// listed again only when their directory changed (a service came or went) or
    /// [`RELIST_EVERY`] passed: a listing reads every service's files (12 ms with mesh4's 40
    /// services here), the ports of known topics are read from shared memory (µs).
    pub fn interest(&mut self, prefix: &str) -> Result<Vec<Interest>, TransportError> {
        let dir = self.config.global.service_dir();
        let modified = std::str::from_utf8(dir.as_bytes())
            .ok()
            .and_then(|d| std::fs::metadata(d).ok())
            .and_then(|m| m.modified().ok());
        let fresh = self.listed.as_ref().is_some_and(|(at, when, _)| {
            modified.is_some() && *at == modified && when.elapsed() < RELIST_EVERY
        });
        if !fresh {
            let topics = list_topics(&self.config, prefix)?;
            self.listed = Some((modified, Instant::now(), topics));
        }
        let topics = self
            .listed
            .as_ref()
            .map(|l| l.2.clone())
            .unwrap_or_default();
        let mut found = Vec::with_capacity(topics.len());
        for topic in topics {
            let config = self.topic(&topic)?.service.dynamic_config();
            let (mut publishers, mut subscribers) = (0, 0);
            config.list_publishers(|p| {
                publishers += usize::from(!created_here(&p.node_id));
                CallbackProgression::Continue
            });
            config.list_subscribers(|p| {
                subscribers += usize::from(!created_here(&p.node_id));
                CallbackProgression::Continue
            });
            found.push(Interest {
                topic,
                publishers,
                subscribers,
            });
        }
        Ok(found)
    }
}

/// How long [`IceTransport::interest`] trusts its last listing of the services at most.
pub const RELIST_EVERY: Duration = Duration::from_secs(2);

/// The publish-subscribe services under `prefix`, sorted.
fn list_topics(config: &Config, prefix: &str) -> Result<Vec<String>, TransportError> {
    let mut topics = Vec::new();
    Service::list(config, |details| {
        if matches!(
            details.static_details.messaging_pattern(),
            MessagingPattern::PublishSubscribe(_)
        ) {
            let name = details.static_details.name().to_string();
            if name.starts_with(prefix) {
                topics.push(name);
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| backend(format!("list services: {e:?}")))?;
    topics.sort();
    topics.dedup();
    Ok(topics)
}

impl Transport for IceTransport {
    fn publish(&mut self, topic: &str, bytes: &[u8]) -> Result<(), TransportError> {
        crate::check_size(bytes)?;
        let entry = self.ready_publisher(topic, bytes.len())?;
        let Some((publisher, _, notifier)) = &entry.publisher else {
            return Err(backend(format!("no publisher on {topic:?}")));
        };
        let sample = publisher
            .loan_slice_uninit(bytes.len())
            .map_err(|e| backend(format!("loan {} bytes on {topic:?}: {e:?}", bytes.len())))?;
        sample
            .write_from_slice(bytes)
            .send()
            .map_err(|e| backend(format!("send on {topic:?}: {e:?}")))?;
        // The message is out; a failed wake-up only delays a subscriber by up to FALLBACK_POLL.
        let _ = notifier.notify();
        Ok(())
    }

    fn advertise(&mut self, topic: &str, max_len: usize) -> Result<(), TransportError> {
        self.ready_publisher(topic, max_len.min(MAX_MESSAGE_BYTES))
            .map(|_| ())
    }

    fn subscribe(&mut self, topic: &str) -> Result<(), TransportError> {
        let entry = self.topic(topic)?;
        if entry.subscriber.is_some() {
            return Ok(());
        }
        // The listener first: a message sent after the subscriber exists must find it.
        let listener = entry
            .events
            .listener_builder()
            .create()
            .map_err(|e| backend(format!("create listener on {topic:?}: {e:?}")))?;
        let subscriber = entry
            .service
            .subscriber_builder()
            .create()
            .map_err(|e| backend(format!("create subscriber on {topic:?}: {e:?}")))?;
        entry.subscriber = Some(subscriber);
        if let Err(e) = self.wakeups.attach(listener, topic) {
            if let Some(entry) = self.topics.get_mut(topic) {
                entry.subscriber = None;
            }
            return Err(e);
        }
        self.subscribed.push(topic.to_string());
        self.queued.push(false);
        self.mark_ready(self.subscribed.len() - 1);
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received>, TransportError> {
        let start = Instant::now();
        self.collect(Duration::ZERO)?;
        loop {
            if let Some(message) = self.poll_ready()? {
                return Ok(Some(message));
            }
            let now = Instant::now();
            if now >= self.full_poll_at {
                self.full_poll_at = now + FALLBACK_POLL;
                for index in 0..self.subscribed.len() {
                    self.mark_ready(index);
                }
                if let Some(message) = self.poll_ready()? {
                    self.fallback_deliveries += 1;
                    return Ok(Some(message));
                }
            }
            let elapsed = start.elapsed();
            if elapsed >= timeout {
                return Ok(None);
            }
            let until_full_poll = self.full_poll_at.saturating_duration_since(Instant::now());
            self.collect((timeout - elapsed).min(until_full_poll))?;
        }
    }

    fn declare_alive(&mut self, name: &str) -> Result<(), TransportError> {
        if self.liveness.contains_key(name) {
            return Ok(());
        }
        check_name(
            name,
            "liveness name",
            NodeName::max_len() - LIVENESS_NODE_PREFIX.len(),
        )?;
        let lock_name = format!("{LIVENESS_LOCK_PREFIX}{name}");
        let service_name = ServiceName::new(&lock_name)
            .map_err(|e| invalid(name, format!("not a service name: {e:?}")))?;
        let taken = || TransportError::NameTaken {
            name: name.to_string(),
        };
        let mut listed = false;
        let (node, lock) = loop {
            let node = create_node(&self.config, &format!("{LIVENESS_NODE_PREFIX}{name}"))?;
            match node.service_builder(&service_name).event().create() {
                Ok(lock) => break (node, lock),
                Err(
                    EventCreateError::AlreadyExists
                    | EventCreateError::IsBeingCreatedByAnotherInstance,
                ) if !listed => {
                    // Held, or left by a dead holder: list (which removes a dead holder's
                    // files), and try once more unless the holder is alive.
                    drop(node);
                    listed = true;
                    if scan(&self.config, Some(name))?
                        .all
                        .iter()
                        .any(|n| n == name)
                    {
                        return Err(taken());
                    }
                }
                Err(
                    EventCreateError::AlreadyExists
                    | EventCreateError::IsBeingCreatedByAnotherInstance,
                ) => return Err(taken()),
                Err(e) => {
                    return Err(backend(format!(
                        "create liveness lock {lock_name:?}: {e:?}"
                    )));
                }
            }
        };
        self.liveness.insert(
            name.to_string(),
            Liveness {
                _lock: lock,
                _node: node,
            },
        );
        Ok(())
    }

    /// One name's liveness without listing every node: the holder's lock service is looked up
    /// by name and its nodes' states read (a node monitor each), microseconds however many
    /// nodes the host has.
    fn is_alive(&mut self, name: &str) -> Result<bool, TransportError> {
        if self.liveness.contains_key(name) {
            return Ok(true);
        }
        let lock_name = format!("{LIVENESS_LOCK_PREFIX}{name}");
        let Ok(service_name) = ServiceName::new(&lock_name) else {
            return Ok(false); // no process can hold a name that is not a service name
        };
        let details = Service::details(&service_name, &self.config, Pattern::Event)
            .map_err(|e| backend(format!("look up {lock_name:?}: {e:?}")))?;
        Ok(details.and_then(|d| d.dynamic_details).is_some_and(|d| {
            d.nodes
                .iter()
                .any(|n| matches!(n, NodeState::Alive(view) if liveness_name(view) == Some(name)))
        }))
    }

    fn alive(&mut self) -> Result<Vec<String>, TransportError> {
        let mut names = self.listing()?.all;
        // The caller's own names show at once, whatever the last listing saw.
        names.extend(self.liveness.keys().cloned());
        names.sort();
        names.dedup();
        Ok(names)
    }
}

impl IceTransport {
    /// The newest listing of the liveness names: from the listing thread for a caller that
    /// asks often, listed here for an occasional one.
    fn listing(&mut self) -> Result<Names, TransportError> {
        let asked_before = self.asked.replace(Instant::now());
        let names = if let Some(scanner) = self.scanner.as_ref().filter(|s| s.running()) {
            scanner.names()?
        } else if asked_before.is_some_and(|at| at.elapsed() < SCANNER_IDLE) {
            // Asked again soon: a caller that asks every tick gets the listing thread. The idle
            // one is joined first (its answer would be old).
            self.scanner = None;
            let scanner = Scanner::start(&self.config)?;
            let names = scanner.names()?;
            self.scanner = Some(scanner);
            names
        } else {
            // An occasional caller lists once itself: hundreds of agents that each check on the
            // world now and then must not each keep a thread listing every node.
            scan(&self.config, None)?
        };
        Ok(names)
    }
}

impl Drop for IceTransport {
    fn drop(&mut self) {
        // Wake-ups and ports before their services, then the liveness nodes; the transport node
        // drops last.
        self.wakeups.clear();
        self.ready.clear();
        self.subscribed.clear();
        self.topics.clear();
        self.scanner.take();
        self.liveness.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capacities_are_powers_of_two_within_limits() {
        assert_eq!(capacity_for(0), MIN_SLICE_CAPACITY);
        assert_eq!(capacity_for(1025), 2048);
        assert_eq!(capacity_for(24 * 1024), 32 * 1024);
        assert_eq!(capacity_for(MAX_MESSAGE_BYTES), MAX_MESSAGE_BYTES);
    }

    #[test]
    fn roots_get_distinct_stable_prefixes() {
        let a = IceConfig::for_swarm("a");
        let b = IceConfig {
            root: PathBuf::from("/dev/shm/puzzleswarm-iox2/b"),
        };
        assert_eq!(a.root_string().unwrap(), "/dev/shm/puzzleswarm-iox2/a/");
        assert_eq!(b.root_string().unwrap(), "/dev/shm/puzzleswarm-iox2/b/");
        assert_ne!(a.file_prefix().unwrap(), b.file_prefix().unwrap());
        assert_eq!(
            a.file_prefix().unwrap(),
            IceConfig::for_swarm("a").file_prefix().unwrap()
        );
    }

    /// The lock service alone makes a name taken: the case of two processes that both passed the
    /// node-list check.
    #[test]
    fn the_liveness_listing_follows_others_and_ends_when_not_asked() {
        let root = std::env::temp_dir().join(format!("puzzle-ice-scan-{}", std::process::id()));
        let config = IceConfig { root: root.clone() };
        let name = "puzzle/test/alive/other".to_string();
        let until = |what: &str, done: &mut dyn FnMut() -> bool| {
            let deadline = Instant::now() + Duration::from_secs(30);
            while !done() {
                assert!(Instant::now() < deadline, "{what}: not within 30 s");
                std::thread::sleep(Duration::from_millis(10));
            }
        };
        {
            let mut watcher = IceTransport::new(&config).unwrap();
            assert!(watcher.alive().unwrap().is_empty());
            assert!(
                watcher.scanner.is_none(),
                "one question lists synchronously"
            );
            assert!(watcher.alive().unwrap().is_empty());
            assert!(watcher.scanner.as_ref().is_some_and(Scanner::running));
            let mut other = IceTransport::new(&config).unwrap();
            other.declare_alive(&name).unwrap();
            // The listing thread sees another transport's name come and go by itself.
            until("the new name", &mut || {
                watcher.alive().unwrap().contains(&name)
            });
            drop(other);
            until("the name gone", &mut || {
                !watcher.alive().unwrap().contains(&name)
            });
            // Unasked, the thread ends; an occasional question lists synchronously, a repeated
            // one starts a new thread.
            until("the idle thread ending", &mut || {
                !watcher.scanner.as_ref().is_some_and(Scanner::running)
            });
            watcher.asked = None;
            assert!(watcher.alive().unwrap().is_empty());
            assert!(!watcher.scanner.as_ref().is_some_and(Scanner::running));
            assert!(watcher.alive().unwrap().is_empty());
            assert!(watcher.scanner.as_ref().is_some_and(Scanner::running));
        }
        config.remove_all().unwrap();
        assert!(!root.exists());
    }

    #[test]
    fn the_liveness_lock_decides_a_race() {
        let root = std::env::temp_dir().join(format!("puzzle-ice-unit-{}", std::process::id()));
        let config = IceConfig { root: root.clone() };
        let prefix = config.file_prefix().unwrap();
        {
            let mut t = IceTransport::new(&config).unwrap();
            let name = "puzzle/test/alive/raced";
            let rival = create_node(&t.config, "rival").unwrap();
            let lock = ServiceName::new(&format!("{LIVENESS_LOCK_PREFIX}{name}")).unwrap();
            let held = rival.service_builder(&lock).event().create().unwrap();
            assert!(matches!(
                t.declare_alive(name),
                Err(TransportError::NameTaken { .. })
            ));
            assert!(
                t.alive().unwrap().is_empty(),
                "the loser's node must be gone"
            );
            drop(held);
            drop(rival);
            t.declare_alive(name).unwrap();
            assert_eq!(t.alive().unwrap(), vec![name.to_string()]);
        }
        config.remove_all().unwrap();
        let left = std::fs::read_dir(SHM_DIR)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .count();
        assert_eq!(left, 0, "remove_all leaves no segment");
        assert!(!root.exists());
    }
}
