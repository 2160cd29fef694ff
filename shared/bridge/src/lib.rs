//! `puzzle bridge`: one per host, it joins the host's iceoryx2 processes to the swarm's zenoh
//! peers, so a swarm spans hosts while each process keeps the one transport it opened
//! (`Transport` stays the seam; no role knows the bridge is there).
//!
//! # What goes where
//!
//! - **Data, host → network**: every topic of the swarm that a process of this host publishes
//!   gets a zenoh publisher here (destination: other sessions only). Only while zenoh reports a
//!   matching subscriber elsewhere does the bridge subscribe to the topic on iceoryx2 and put
//!   what it reads; a topic nobody elsewhere reads costs this host nothing.
//! - **Data, network → host**: every topic that a process of this host subscribes to gets a zenoh
//!   subscriber here (origin: other sessions only), whose samples the writer thread publishes on
//!   iceoryx2. zenoh sends a peer only what it subscribes to, so the network carries only topics
//!   some host reads.
//! - **Liveness, host → network**: every liveness name a process of this host holds on iceoryx2
//!   becomes a zenoh liveliness token of this bridge's session; it goes when the name goes.
//! - **Liveness, network → host**: every token elsewhere becomes a liveness name this bridge
//!   holds on iceoryx2 (an iceoryx2 node named for it); a token withdrawn, or gone with its
//!   session (a host that vanishes: at most the zenoh lease later), takes the name away.
//!
//! # Never back where it came from
//!
//! The bridge counts only *other* processes' ports and names: a port's or node's id carries the
//! pid of the process that made it, and the bridge leaves out its own
//! ([`IceTransport::interest`], [`IceTransport::alive_elsewhere`]), so what it writes on iceoryx2
//! never looks like local interest or a local name to export. Its zenoh side takes only other
//! sessions' samples and puts only to other sessions (`Locality::Remote`), and its liveliness
//! subscriber skips the tokens it declared itself. Should a topic have publishers on two hosts,
//! the reader drops every message of the writer's own publishers (their ids are shared between
//! the two threads, [`IceTransport::ignore_publishers`]): counted as `echoes`, zero in practice.
//!
//! # Threads
//!
//! iceoryx2 ports may not leave the thread that made them and its receive blocks in epoll, so the
//! bridge has one thread per direction: the **reader** (the caller's thread) blocks on the
//! host's topics and puts to zenoh, and every `discovery` period lists who uses what; the
//! **writer** blocks on a channel fed by zenoh's callbacks and publishes on iceoryx2. zenoh's
//! callbacks run on zenoh's own tokio runtime; the bridge adds no thread per topic.

use puzzle_transport::ice::{IceConfig, IceTransport, Interest, PublisherSet};
use puzzle_transport::secure::{Refusals, refusals};
use puzzle_transport::zenoh_backend::{ZenohConfig, close_session, open_session};
use puzzle_transport::{Received, Transport, TransportError, names};
use std::collections::{BTreeSet, HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};
use zenoh::Session;
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::matching::{MatchingListener, MatchingStatus};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, Sample, SampleKind};

/// How often the bridge lists this host's topics and names by default.
pub const DEFAULT_DISCOVERY: Duration = Duration::from_millis(50);

/// What a bridge is told.
#[derive(Debug, Clone)]
pub struct BridgeOptions {
    /// The swarm whose topics and names it forwards.
    pub swarm: String,
    /// Its zenoh session (peer mode, explicit endpoints).
    pub zenoh: ZenohConfig,
    /// How often it lists who uses which topic and which names are held on this host.
    pub discovery: Duration,
}

/// What a bridge did, for its report.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct BridgeStats {
    /// Messages read on iceoryx2 and put to zenoh.
    pub to_zenoh: u64,
    /// Mean time from an iceoryx2 receive returning to the zenoh put returning, µs.
    pub to_zenoh_mean_us: f64,
    /// Messages taken from zenoh and published on iceoryx2.
    pub to_ice: u64,
    /// Mean time from zenoh's callback to the iceoryx2 publish returning, µs.
    pub to_ice_mean_us: f64,
    /// Messages of the bridge's own writer its reader dropped (see the module documentation).
    pub echoes: u64,
    /// Liveness names of this host declared as tokens, and tokens elsewhere taken up as names
    /// here, over the bridge's life.
    pub exported: u64,
    pub imported: u64,
    /// Topics with a zenoh subscriber (read here) and a zenoh publisher (written here), at the end.
    pub topics_in: usize,
    pub topics_out: usize,
    /// Discovery rounds and their mean duration, µs.
    pub discoveries: u64,
    pub discovery_mean_us: f64,
    /// CPU time of the bridge's process (user + system) over its life, ms.
    pub cpu_ms: f64,
    /// Every topic it read on iceoryx2 at some time (someone elsewhere read it then), sorted.
    pub read: Vec<String>,
    /// What zenoh refused to peers on the way in (with --tls): messages their certificate's
    /// role may not send, and links without a certificate of the swarm's CA.
    #[serde(flatten)]
    pub refusals: Refusals,
}

/// Counters both threads and zenoh's callbacks add to.
#[derive(Default)]
struct Counters {
    to_zenoh: AtomicU64,
    to_zenoh_ns: AtomicU64,
    to_ice: AtomicU64,
    to_ice_ns: AtomicU64,
    discoveries: AtomicU64,
    discovery_ns: AtomicU64,
    exported: AtomicU64,
    imported: AtomicU64,
}

fn mean_us(total_ns: &AtomicU64, n: &AtomicU64) -> f64 {
    let n = n.load(Ordering::Relaxed);
    if n == 0 {
        0.0
    } else {
        total_ns.load(Ordering::Relaxed) as f64 / n as f64 / 1000.0
    }
}

fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// What the writer thread is handed.
enum ToIce {
    /// A message from elsewhere, and when zenoh handed it over.
    Message(Received, Instant),
    /// A liveness name elsewhere came (true) or went (false).
    Alive(String, bool),
}

/// A topic this host publishes: its zenoh publisher and whether anyone elsewhere reads it.
struct Outbound {
    /// Declared first so it drops first: a listener undeclared after its publisher is an error
    /// in zenoh's log.
    _listener: MatchingListener<()>,
    publisher: Publisher<'static>,
    matched: Arc<AtomicBool>,
}

/// The reader's side: this host's topics and names towards zenoh.
struct Reader {
    ice: IceTransport,
    session: Session,
    swarm_root: String,
    alive_root: String,
    to_ice: Sender<ToIce>,
    /// zenoh subscribers of the topics this host reads.
    inbound: HashMap<String, Subscriber<()>>,
    /// zenoh publishers of the topics this host writes.
    outbound: HashMap<String, Outbound>,
    /// Topics subscribed on iceoryx2 (those of `outbound` someone elsewhere reads), and every
    /// topic that ever was.
    reading: HashSet<String>,
    ever_read: BTreeSet<String>,
    /// Tokens of this host's names, and their names for the liveliness callback to skip.
    tokens: HashMap<String, LivelinessToken>,
    exported: Arc<Mutex<HashSet<String>>>,
    counters: Arc<Counters>,
}

fn backend(message: String) -> TransportError {
    TransportError::Backend {
        backend: "bridge",
        message,
    }
}

impl Reader {
    /// Puts a message read on iceoryx2 to zenoh.
    fn forward(&self, m: Received, read_at: Instant) {
        let Some(out) = self.outbound.get(&m.topic) else {
            return;
        };
        if let Err(e) = out.publisher.put(m.bytes).wait() {
            tracing::warn!(topic = %m.topic, "bridge: put failed: {e}");
            return;
        }
        self.counters.to_zenoh.fetch_add(1, Ordering::Relaxed);
        self.counters
            .to_zenoh_ns
            .fetch_add(nanos(read_at.elapsed()), Ordering::Relaxed);
    }

    /// One round of discovery: the zenoh side follows who uses which topic and which names are
    /// held on this host.
    fn discover(&mut self) -> Result<(), TransportError> {
        let start = Instant::now();
        let interest = self.ice.interest(&self.swarm_root)?;
        self.follow_readers(&interest)?;
        self.follow_writers(&interest)?;
        self.follow_names()?;
        self.counters.discoveries.fetch_add(1, Ordering::Relaxed);
        self.counters
            .discovery_ns
            .fetch_add(nanos(start.elapsed()), Ordering::Relaxed);
        Ok(())
    }

    /// A zenoh subscriber for every topic a process of this host reads, none for the others.
    fn follow_readers(&mut self, interest: &[Interest]) -> Result<(), TransportError> {
        let read = topics_where(interest, |i| i.subscribers > 0);
        self.inbound.retain(|t, _| read.contains(t.as_str()));
        for topic in read {
            if self.inbound.contains_key(topic) {
                continue;
            }
            let tx = self.to_ice.clone();
            let subscriber = self
                .session
                .declare_subscriber(topic.to_string())
                .allowed_origin(Locality::Remote)
                .callback(move |sample: Sample| {
                    let m = Received {
                        topic: sample.key_expr().as_str().to_string(),
                        bytes: sample.payload().to_bytes().into_owned(),
                    };
                    // Disconnected: the bridge is closing.
                    let _ = tx.send(ToIce::Message(m, Instant::now()));
                })
                .wait()
                .map_err(|e| backend(format!("declare subscriber {topic}: {e}")))?;
            self.inbound.insert(topic.to_string(), subscriber);
        }
        Ok(())
    }

    /// A zenoh publisher for every topic a process of this host writes, and an iceoryx2
    /// subscription while someone elsewhere reads it.
    fn follow_writers(&mut self, interest: &[Interest]) -> Result<(), TransportError> {
        let written = topics_where(interest, |i| i.publishers > 0);
        self.outbound.retain(|t, _| written.contains(t.as_str()));
        for topic in written {
            if self.outbound.contains_key(topic) {
                continue;
            }
            let publisher = self
                .session
                .declare_publisher(topic.to_string())
                .allowed_destination(Locality::Remote)
                .congestion_control(CongestionControl::Drop)
                .express(true)
                .wait()
                .map_err(|e| backend(format!("declare publisher {topic}: {e}")))?;
            let matched = Arc::new(AtomicBool::new(false));
            let flag = Arc::clone(&matched);
            let listener = publisher
                .matching_listener()
                .callback(move |s: MatchingStatus| flag.store(s.matching(), Ordering::SeqCst))
                .wait()
                .map_err(|e| backend(format!("matching listener {topic}: {e}")))?;
            // The listener reports changes; the status now is asked once.
            let now = publisher
                .matching_status()
                .wait()
                .map_err(|e| backend(format!("matching status {topic}: {e}")))?;
            matched.fetch_or(now.matching(), Ordering::SeqCst);
            self.outbound.insert(
                topic.to_string(),
                Outbound {
                    publisher,
                    matched,
                    _listener: listener,
                },
            );
        }
        let wanted: Vec<(String, bool)> = self
            .outbound
            .iter()
            .map(|(t, o)| (t.clone(), o.matched.load(Ordering::SeqCst)))
            .collect();
        for (topic, matched) in wanted {
            if matched && !self.reading.contains(&topic) {
                self.ice.subscribe(&topic)?;
                self.ever_read.insert(topic.clone());
                self.reading.insert(topic);
            } else if !matched && self.reading.remove(&topic) {
                self.ice.unsubscribe(&topic);
            }
        }
        let outbound = &self.outbound;
        let ice = &mut self.ice;
        self.reading.retain(|t| {
            let keep = outbound.contains_key(t);
            if !keep {
                ice.unsubscribe(t);
            }
            keep
        });
        Ok(())
    }

    /// A token for every liveness name another process of this host holds, none for the others.
    fn follow_names(&mut self) -> Result<(), TransportError> {
        let held: BTreeSet<String> = self
            .ice
            .alive_elsewhere()?
            .into_iter()
            .filter(|n| n.starts_with(&self.alive_root))
            .collect();
        let gone: Vec<String> = self
            .tokens
            .keys()
            .filter(|n| !held.contains(*n))
            .cloned()
            .collect();
        for name in gone {
            self.tokens.remove(&name);
            lock(&self.exported).remove(&name);
        }
        for name in held {
            if self.tokens.contains_key(&name) {
                continue;
            }
            // Entered before the token exists, so its echo in the liveliness callback is skipped.
            lock(&self.exported).insert(name.clone());
            let token = self
                .session
                .liveliness()
                .declare_token(name.clone())
                .wait()
                .map_err(|e| backend(format!("declare token {name}: {e}")))?;
            self.tokens.insert(name, token);
            self.counters.exported.fetch_add(1, Ordering::Relaxed);
        }
        Ok(())
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The writer thread: publishes what zenoh hands over on iceoryx2 and holds the names of
/// processes elsewhere, until `stop` or the channel closes.
fn write_to_ice(
    ice: &mut IceTransport,
    from_zenoh: &Receiver<ToIce>,
    counters: &Counters,
    stop: &AtomicBool,
) {
    loop {
        match from_zenoh.recv_timeout(Duration::from_millis(100)) {
            Ok(ToIce::Message(m, at)) => {
                if let Err(e) = ice.publish(&m.topic, &m.bytes) {
                    tracing::warn!(topic = %m.topic, "bridge: publish failed: {e}");
                    continue;
                }
                counters.to_ice.fetch_add(1, Ordering::Relaxed);
                counters
                    .to_ice_ns
                    .fetch_add(nanos(at.elapsed()), Ordering::Relaxed);
            }
            Ok(ToIce::Alive(name, true)) => match ice.declare_alive(&name) {
                Ok(()) => {
                    counters.imported.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => {
                    tracing::warn!(%name, "bridge: cannot hold a remote process's name here: {e}");
                }
            },
            Ok(ToIce::Alive(name, false)) => {
                ice.withdraw_alive(&name);
            }
            Err(RecvTimeoutError::Timeout) if !stop.load(Ordering::SeqCst) => {}
            Err(_) => return,
        }
    }
}

/// Runs the bridge of this host for `o.swarm` until `stop` is set; returns what it did.
pub fn run_bridge(o: &BridgeOptions, stop: &AtomicBool) -> Result<BridgeStats, TransportError> {
    let ice_config = IceConfig::for_swarm(&o.swarm);
    let session = open_session(&o.zenoh)?;
    let counters = Arc::new(Counters::default());
    let writers: PublisherSet = Arc::default();
    let (to_ice, from_zenoh) = std::sync::mpsc::channel();
    let exported: Arc<Mutex<HashSet<String>>> = Arc::default();
    let writer_done = Arc::new(AtomicBool::new(false));
    let writer = {
        let (config, writers, counters, done) = (
            ice_config.clone(),
            Arc::clone(&writers),
            Arc::clone(&counters),
            Arc::clone(&writer_done),
        );
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
        let handle = std::thread::Builder::new()
            .name("bridge-writer".into())
            .spawn(move || {
                let mut ice = match IceTransport::new(&config) {
                    Ok(ice) => ice,
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                ice.register_publishers(writers);
                let _ = ready_tx.send(Ok(()));
                write_to_ice(&mut ice, &from_zenoh, &counters, &done);
            })
            .map_err(|e| backend(format!("start the writer thread: {e}")))?;
        ready_rx
            .recv()
            .map_err(|_| backend("the writer thread ended at once".into()))??;
        handle
    };
    let watch = watch_remote_names(&session, &o.swarm, &exported, &to_ice)?;
    let mut reader = Reader {
        ice: IceTransport::new(&ice_config)?,
        session: session.clone(),
        swarm_root: names::swarm_root(&o.swarm),
        alive_root: names::alive_root(&o.swarm),
        to_ice,
        inbound: HashMap::new(),
        outbound: HashMap::new(),
        reading: HashSet::new(),
        ever_read: BTreeSet::new(),
        tokens: HashMap::new(),
        exported,
        counters: Arc::clone(&counters),
    };
    reader.ice.ignore_publishers(writers);
    let result = read_loop(&mut reader, o.discovery, stop);
    let mut stats = BridgeStats {
        to_zenoh: counters.to_zenoh.load(Ordering::Relaxed),
        to_zenoh_mean_us: mean_us(&counters.to_zenoh_ns, &counters.to_zenoh),
        to_ice: counters.to_ice.load(Ordering::Relaxed),
        to_ice_mean_us: mean_us(&counters.to_ice_ns, &counters.to_ice),
        echoes: reader.ice.ignored(),
        exported: counters.exported.load(Ordering::Relaxed),
        imported: counters.imported.load(Ordering::Relaxed),
        topics_in: reader.inbound.len(),
        topics_out: reader.outbound.len(),
        discoveries: counters.discoveries.load(Ordering::Relaxed),
        discovery_mean_us: mean_us(&counters.discovery_ns, &counters.discoveries),
        cpu_ms: process_cpu_ms(),
        read: reader.ever_read.iter().cloned().collect(),
        refusals: Refusals::default(),
    };
    drop(watch);
    drop(reader);
    writer_done.store(true, Ordering::SeqCst);
    let _ = writer.join();
    if !close_session(&session) {
        tracing::warn!("bridge: the zenoh session did not close in time");
    }
    stats.cpu_ms = process_cpu_ms();
    stats.refusals = refusals();
    result.map(|()| stats)
}

/// The reader's loop: discovery every `period`, and in between whatever this host publishes
/// that someone elsewhere reads, put to zenoh as it comes.
fn read_loop(r: &mut Reader, period: Duration, stop: &AtomicBool) -> Result<(), TransportError> {
    let mut next = Instant::now();
    while !stop.load(Ordering::SeqCst) {
        if Instant::now() >= next {
            r.discover()?;
            next = Instant::now() + period;
        }
        let wait = next.saturating_duration_since(Instant::now());
        if let Some(m) = r.ice.recv(wait)? {
            r.forward(m, Instant::now());
        }
    }
    Ok(())
}

/// The liveliness subscriber that hands every token elsewhere to the writer as a name to hold
/// (and its withdrawal as one to give up), skipping this bridge's own tokens.
fn watch_remote_names(
    session: &Session,
    swarm: &str,
    exported: &Arc<Mutex<HashSet<String>>>,
    to_ice: &Sender<ToIce>,
) -> Result<Subscriber<()>, TransportError> {
    let key = format!("{}**", names::alive_root(swarm));
    let (exported, tx) = (Arc::clone(exported), to_ice.clone());
    let held = Mutex::new(HashSet::<String>::new());
    session
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .callback(move |sample: Sample| {
            let name = sample.key_expr().as_str().to_string();
            if lock(&exported).contains(&name) {
                return;
            }
            let alive = sample.kind() == SampleKind::Put;
            let mut held = lock(&held);
            let changed = if alive {
                held.insert(name.clone())
            } else {
                held.remove(&name)
            };
            if changed {
                let _ = tx.send(ToIce::Alive(name, alive));
            }
        })
        .wait()
        .map_err(|e| backend(format!("declare liveliness subscriber {key}: {e}")))
}

/// This process's CPU time so far (user + system), ms; 0 where `/proc` cannot tell.
pub fn process_cpu_ms() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the command's closing parenthesis: utime and stime are the 12th and 13th.
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
        return 0.0;
    };
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // The kernel's USER_HZ is 100 on Linux.
    (ticks(11) + ticks(12)) * 10.0
}

/// Sets `stop` on SIGINT or SIGTERM (a thread with a small tokio runtime waits for them).
pub fn stop_on_signal(stop: Arc<AtomicBool>) -> Result<(), TransportError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| backend(format!("signal runtime: {e}")))?;
    std::thread::Builder::new()
        .name("bridge-signals".into())
        .spawn(move || {
            rt.block_on(async {
                use tokio::signal::unix::{SignalKind, signal};
                if let (Ok(mut int), Ok(mut term)) = (
                    signal(SignalKind::interrupt()),
                    signal(SignalKind::terminate()),
                ) {
                    tokio::select! {
                        _ = int.recv() => {}
                        _ = term.recv() => {}
                    }
                    stop.store(true, Ordering::SeqCst);
                }
            });
        })
        .map_err(|e| backend(format!("start the signal thread: {e}")))?;
    Ok(())
}

/// The topics of `interest` that `used` picks (read or written on this host).
fn topics_where(interest: &[Interest], used: impl Fn(&Interest) -> bool) -> HashSet<&str> {
    interest
        .iter()
        .filter(|i| used(i))
        .map(|i| i.topic.as_str())
        .collect()
}
