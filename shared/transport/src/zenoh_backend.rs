//! zenoh backend: one zenoh peer session per process, across hosts.
//!
//! # Topology
//!
//! Every [`ZenohTransport`] opens a zenoh session in **peer** mode with the endpoints of its
//! [`ZenohConfig`] and nothing else: multicast scouting is off by default, so nothing is found by
//! accident and nothing listens on an interface that was not named. A process joins a swarm by
//! connecting to a listener (`tcp/<host>:<port>`); a process on another host joins the same way,
//! by connecting to a listener it can reach — nothing on this host changes.
//!
//! **Peers do not relay.** A peer exchanges data and tokens only over its own links: two
//! processes that both connect to a hub and listen on nothing do not hear each other (measured:
//! no data and no tokens between them, while the hub sees both). When every process must reach
//! every other, give each one a listen endpoint as well (`tcp/127.0.0.1:0` on one host,
//! `tcp/0.0.0.0:0` across hosts; port 0 picks a free port): zenoh's gossip then tells every peer
//! the others' locators and they link directly into a full mesh, which keeps working when the
//! hub goes away (the `connectors_that_listen_form_a_mesh` test).
//!
//! **Open time.** A peer with connect endpoints waits in `open` until the first links are up and
//! their declarations arrived (so the tokens and subscribers that already exist are known when
//! [`ZenohTransport::new`] returns), at most `scouting/delay` = 500 ms. Measured: 0.2–6 ms
//! usually, but about a third of the opens take the full 500 ms (zenoh logs "Scouting delay
//! elapsed before start conditions are met"; it looks like a race in zenoh's start-condition
//! bookkeeping). This costs at most half a second once per process and is left as is.
//!
//! Failure detection is tuned for a control loop: the lease (`transport/link/tx/lease`, default
//! 2000 ms here against zenoh's 10 s) bounds how long a hung or silently partitioned peer looks
//! alive, and the connect retry (`connect/retry`, 100 ms doubling up to 500 ms against zenoh's
//! 1 s → 4 s) bounds how long a restarted listener stays unreached. A process that dies closes
//! its TCP links, so its liveliness tokens vanish for the others within milliseconds.
//!
//! # Choices
//!
//! - **Synchronous API only** ([`zenoh::Wait`]): callers need no tokio runtime. zenoh runs its
//!   own runtime threads; it panics when opened inside a tokio `current_thread` runtime, which
//!   this crate never creates.
//! - **Publish**: one publisher per key, declared on first use, with
//!   [`CongestionControl::Drop`] and `express(true)` (no batching, lowest latency). `Block` was
//!   tried first and measured to hang: with a peer killed by SIGKILL while the swarm ran, a
//!   world blocked for good inside `put` (an unbounded futex wait) and the whole lock-step swarm
//!   stalled. A control message is worth its tick only, and the lock-step protocol re-sends what
//!   a tick is missing, so a message dropped on a congested link costs a retry, never a stall.
//!   Messages above [`MAX_MESSAGE_BYTES`] are refused.
//! - **Receive**: every subscriber (one per key, idempotent, its handle kept — dropping it would
//!   undeclare it) pushes into **one shared bounded inbox** from its callback, and
//!   [`Transport::recv`] blocks on that inbox. Compared with polling a FIFO handler per
//!   subscriber in short sleep steps, this wakes the caller the moment a message arrives, costs
//!   nothing while idle, and serves topics in arrival order (fair by construction). Order per
//!   publisher and key is kept (zenoh delivers a link's samples in order, one callback at a time).
//! - **A full inbox drops the new message** (counted by [`ZenohTransport::dropped`]) instead of
//!   blocking zenoh's receive thread: a blocked receive thread also stalls liveliness and
//!   keep-alive processing, so a slow reader would end up declared dead by its peers. The inbox
//!   holds [`INBOX_CAPACITY`] messages, seconds of traffic for a loop that reads every tick.
//! - **Liveness**: [`Transport::declare_alive`] declares a liveliness token on the name and keeps
//!   it. [`Transport::alive`] reads a set maintained by one liveliness subscriber on
//!   [`ALIVE_ROOT`] with `history(true)`: tokens that exist when the transport opens arrive as
//!   `Put`s, new ones as `Put`, undeclared ones and those of closed or lease-expired sessions as
//!   `Delete`. This is event-driven and answers every call at once, where a
//!   `liveliness().get()` per call would cost a network round trip (and, towards an unresponsive
//!   peer, the whole query timeout) on every call of a loop. The own tokens are added to the
//!   answer explicitly, so they are listed even before zenoh echoes them.
//! - **Name check**: before declaring, the name is looked up in that set and then queried with
//!   `liveliness().get(name)` (bounded by [`NAME_CHECK_TIMEOUT`]); a token held by another
//!   session gives [`TransportError::NameTaken`]. Declaring a name this transport already holds
//!   again succeeds (idempotent). In peer mode zenoh answers the query from the session's own
//!   routing tables (measured: ~10 µs, no network round trip), so it knows what the set knows;
//!   it is kept as a second source that does not depend on the subscriber's callbacks.
//! - **Drop** closes the session: the links close, so the peers drop this process's
//!   subscriptions and tokens at once.
//!
//! # Limits
//!
//! - The name check is not a lock: two processes that declare the same name within the same few
//!   milliseconds (before either token has propagated) can both succeed. zenoh liveliness has no
//!   consensus; the runtime starts each role once, so this only guards against mistakes.
//! - The alive set is keyed by name: if two sessions ever held the same name, the first `Delete`
//!   would remove it although the other still holds it.
//! - Liveness names must lie under `puzzle/` (the subscriber's root); topics and names must be
//!   plain zenoh keys (no wildcards `*`, `$*`, no `?` or `#`, no empty chunks).
//! - Delivery is best effort, as the trait says: subscribers that appear later miss earlier
//!   messages, and a receiver whose inbox is full loses new ones.

pub use crate::secure::TlsConfig;
use crate::{Received, Transport, TransportError};
use std::collections::{BTreeSet, HashMap};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;
use zenoh::key_expr::KeyExpr;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

/// The key expression under which [`ZenohTransport::alive`] watches liveliness tokens; every
/// liveness name must match it.
pub const ALIVE_ROOT: &str = "puzzle/**";

/// How long [`Transport::declare_alive`] waits for other sessions to report a token on the name.
pub const NAME_CHECK_TIMEOUT: Duration = Duration::from_millis(300);

/// Messages the shared inbox holds before new ones are dropped (at most
/// `INBOX_CAPACITY × MAX_MESSAGE_BYTES` bytes, 64 MiB; typically far less).
pub const INBOX_CAPACITY: usize = 1024;

const BACKEND: &str = "zenoh";

/// How long opening a session may take (normally ≤ 0.5 s, the scouting delay).
pub const OPEN_TIMEOUT: Duration = Duration::from_secs(20);

/// How long closing a session may take before the process leaves without it.
pub const CLOSE_TIMEOUT: Duration = Duration::from_secs(3);

/// Runs `f` on its own thread and returns its result, or `None` if it has not returned within
/// `limit` (the thread is then left to finish or die with the process). zenoh's blocking calls
/// have no timeout of their own; a process must never hang in one.
fn within<T: Send + 'static>(limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> Option<T> {
    let (tx, rx) = std::sync::mpsc::sync_channel(1);
    let spawned = std::thread::Builder::new()
        .name("zenoh-call".into())
        .spawn(move || {
            let _ = tx.send(f());
        });
    match spawned {
        Ok(_) => rx.recv_timeout(limit).ok(),
        Err(_) => None,
    }
}

/// Where a [`ZenohTransport`] listens and connects, and how fast it notices failures.
///
/// Endpoints are zenoh locators such as `"tcp/127.0.0.1:7447"` (`"tcp/0.0.0.0:7447"` to accept
/// other hosts, port 0 for any free port). The session always runs in peer mode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ZenohConfig {
    /// Endpoints this process accepts links on. Empty: it listens nowhere and only connects.
    pub listen: Vec<String>,
    /// Endpoints this process connects to (retried in the background until they answer).
    pub connect: Vec<String>,
    /// Find peers by UDP multicast scouting (off by default: explicit endpoints only; many WiFi
    /// and container networks block multicast anyway).
    pub multicast_scouting: bool,
    /// Lease announced to peers, ms: a peer that hears nothing from this process for this long
    /// (a hung process, a silent partition) closes the link and drops its tokens.
    pub lease_ms: u64,
    /// TLS with mutual certificates and access control (every endpoint then `tls/…`); None:
    /// plain TCP, for one host's loopback and closed networks.
    pub tls: Option<TlsConfig>,
}

impl Default for ZenohConfig {
    /// No listen endpoint, no connect endpoint, multicast scouting off, lease 2000 ms.
    fn default() -> Self {
        Self {
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            lease_ms: 2000,
            tls: None,
        }
    }
}

impl ZenohConfig {
    /// Whether zenoh accepts this configuration (endpoints that parse, say); the error names
    /// the setting it refuses.
    pub fn check(&self) -> Result<(), TransportError> {
        self.to_zenoh().map(|_| ())
    }

    /// The zenoh configuration this maps to.
    fn to_zenoh(&self) -> Result<zenoh::Config, TransportError> {
        let mut c = zenoh::Config::default();
        let mut set = |key: &str, value: String| {
            c.insert_json5(key, &value)
                .map_err(|e| backend(format!("config {key} = {value}: {e}")))
        };
        set("mode", r#""peer""#.to_string())?;
        set("listen/endpoints", json_strings(&self.listen))?;
        set("connect/endpoints", json_strings(&self.connect))?;
        set(
            "scouting/multicast/enabled",
            self.multicast_scouting.to_string(),
        )?;
        set("transport/link/tx/lease", self.lease_ms.to_string())?;
        // `retry` is unset by default, so its fields cannot be set one by one ("unknown key").
        set(
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2 }".to_string(),
        )?;
        self.check_endpoints()?;
        if let Some(tls) = &self.tls {
            let one = |p: &std::path::Path| json_string(&p.display().to_string());
            set("transport/link/tls/root_ca_certificate", one(&tls.ca))?;
            for side in ["listen", "connect"] {
                set(
                    &format!("transport/link/tls/{side}_certificate"),
                    one(&tls.cert),
                )?;
                set(
                    &format!("transport/link/tls/{side}_private_key"),
                    one(&tls.key),
                )?;
            }
            set("transport/link/tls/enable_mtls", "true".into())?;
            // A certificate names a role, not a host: peers are trusted by the CA and the
            // role's rights, whatever address they answer on.
            set("transport/link/tls/verify_name_on_connect", "false".into())?;
            if let Some(acl) = &tls.access_control {
                set("access_control", acl.clone())?;
            }
        }
        Ok(c)
    }

    /// With TLS every endpoint must be `tls/…` (a plain one would let any peer in); without
    /// it none may be (it would need certificates).
    fn check_endpoints(&self) -> Result<(), TransportError> {
        for e in self.listen.iter().chain(&self.connect) {
            match (&self.tls, e.starts_with("tls/")) {
                (Some(_), false) => {
                    return Err(backend(format!(
                        "endpoint {e}: with certificates every endpoint is tls/ADDRESS:PORT"
                    )));
                }
                (None, true) => {
                    return Err(backend(format!(
                        "endpoint {e}: a tls/ endpoint needs the swarm's certificates (--tls DIR)"
                    )));
                }
                _ => {}
            }
        }
        Ok(())
    }
}

/// A JSON array of strings.
fn json_strings(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| json_string(s)).collect();
    format!("[{}]", quoted.join(", "))
}

/// A JSON string.
fn json_string(s: &str) -> String {
    let mut q = String::with_capacity(s.len() + 2);
    q.push('"');
    for ch in s.chars() {
        match ch {
            '"' => q.push_str("\\\""),
            '\\' => q.push_str("\\\\"),
            c if c.is_control() => q.push_str(&format!("\\u{:04x}", c as u32)),
            c => q.push(c),
        }
    }
    q.push('"');
    q
}

fn backend(message: impl Into<String>) -> TransportError {
    TransportError::Backend {
        backend: BACKEND,
        message: message.into(),
    }
}

/// A plain zenoh key (no wildcards, canonical), or [`TransportError::InvalidName`].
fn plain_key(name: &str) -> Result<KeyExpr<'static>, TransportError> {
    let invalid = |reason: String| TransportError::InvalidName {
        name: name.to_string(),
        reason,
    };
    if let Some(c) = name.chars().find(|c| matches!(c, '*' | '$' | '?' | '#')) {
        return Err(invalid(format!(
            "{c:?} is reserved in zenoh keys (wildcards and selectors)"
        )));
    }
    KeyExpr::try_from(name.to_string()).map_err(|e| invalid(e.to_string()))
}

/// Opens a peer session with `config`, bounded by [`OPEN_TIMEOUT`] (what
/// [`ZenohTransport::new`] does first; a bridge uses the session itself).
pub fn open_session(config: &ZenohConfig) -> Result<Session, TransportError> {
    let zconfig = config.to_zenoh()?;
    within(OPEN_TIMEOUT, move || zenoh::open(zconfig).wait())
        .ok_or_else(|| {
            backend(format!(
                "open session: no answer within {} s",
                OPEN_TIMEOUT.as_secs()
            ))
        })?
        .map_err(|e| backend(format!("open session: {e}")))
}

/// Closes `session`, giving up after [`CLOSE_TIMEOUT`] (the links close with the process
/// anyway); whether it closed in time.
pub fn close_session(session: &Session) -> bool {
    let session = session.clone();
    within(CLOSE_TIMEOUT, move || session.close().wait()).is_some()
}

/// A [`crate::Transport`] over one zenoh peer session. See the module documentation.
pub struct ZenohTransport {
    session: Session,
    publishers: HashMap<String, Publisher<'static>>,
    /// Subscribers by key; kept because dropping a handle undeclares it.
    subscribers: HashMap<String, Subscriber<()>>,
    /// Given to every subscriber's callback.
    inbox_tx: SyncSender<Received>,
    inbox: Receiver<Received>,
    dropped: Arc<AtomicU64>,
    /// Tokens this transport holds, by name.
    tokens: HashMap<String, LivelinessToken>,
    /// Names with a live token anywhere, maintained by `_alive_watch`.
    alive: Arc<Mutex<BTreeSet<String>>>,
    _alive_watch: Subscriber<()>,
}

impl ZenohTransport {
    /// Opens a peer session with `config` (a few ms on loopback). Connect endpoints that do not
    /// answer yet are retried in the background.
    pub fn new(config: &ZenohConfig) -> Result<Self, TransportError> {
        let session = open_session(config)?;
        let alive = Arc::new(Mutex::new(BTreeSet::new()));
        let watch_set = Arc::clone(&alive);
        let alive_watch = session
            .liveliness()
            .declare_subscriber(ALIVE_ROOT)
            .history(true)
            .callback(move |sample: Sample| {
                let mut set = watch_set.lock().unwrap_or_else(PoisonError::into_inner);
                let name = sample.key_expr().as_str();
                match sample.kind() {
                    SampleKind::Put => {
                        set.insert(name.to_string());
                    }
                    SampleKind::Delete => {
                        set.remove(name);
                    }
                }
            })
            .wait()
            .map_err(|e| {
                backend(format!(
                    "declare liveliness subscriber on {ALIVE_ROOT}: {e}"
                ))
            })?;
        let (inbox_tx, inbox) = std::sync::mpsc::sync_channel(INBOX_CAPACITY);
        Ok(Self {
            session,
            publishers: HashMap::new(),
            subscribers: HashMap::new(),
            inbox_tx,
            inbox,
            dropped: Arc::new(AtomicU64::new(0)),
            tokens: HashMap::new(),
            alive,
            _alive_watch: alive_watch,
        })
    }

    /// Messages dropped so far because the inbox was full (the caller did not `recv` fast enough).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Whether a session other than this one holds a token on `name`.
    fn held_elsewhere(&self, name: &str) -> Result<bool, TransportError> {
        if self
            .alive
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .contains(name)
        {
            return Ok(true);
        }
        let replies = self
            .session
            .liveliness()
            .get(name)
            .timeout(NAME_CHECK_TIMEOUT)
            .wait()
            .map_err(|e| backend(format!("liveliness query {name}: {e}")))?;
        // The channel closes when every peer has answered or the timeout has passed; a timeout
        // arrives as an error reply, which only means "no more answers".
        while let Ok(reply) = replies.recv() {
            if reply.result().is_ok() {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

impl Transport for ZenohTransport {
    fn publish(&mut self, topic: &str, bytes: &[u8]) -> Result<(), TransportError> {
        crate::check_size(bytes)?;
        if !self.publishers.contains_key(topic) {
            let key = plain_key(topic)?;
            let publisher = self
                .session
                .declare_publisher(key)
                .congestion_control(CongestionControl::Drop)
                .express(true)
                .wait()
                .map_err(|e| backend(format!("declare publisher {topic}: {e}")))?;
            self.publishers.insert(topic.to_string(), publisher);
        }
        let publisher = self
            .publishers
            .get(topic)
            .ok_or_else(|| backend(format!("publisher {topic} vanished")))?;
        publisher
            .put(bytes.to_vec())
            .wait()
            .map_err(|e| backend(format!("put {topic}: {e}")))
    }

    fn subscribe(&mut self, topic: &str) -> Result<(), TransportError> {
        if self.subscribers.contains_key(topic) {
            return Ok(());
        }
        let key = plain_key(topic)?;
        let tx = self.inbox_tx.clone();
        let dropped = Arc::clone(&self.dropped);
        let subscriber = self
            .session
            .declare_subscriber(key)
            .callback(move |sample: Sample| {
                let m = Received {
                    topic: sample.key_expr().as_str().to_string(),
                    bytes: sample.payload().to_bytes().into_owned(),
                };
                match tx.try_send(m) {
                    Ok(()) => {}
                    // Full: drop rather than block zenoh's receive thread. Disconnected: the
                    // transport is being dropped.
                    Err(TrySendError::Full(_)) => {
                        dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(TrySendError::Disconnected(_)) => {}
                }
            })
            .wait()
            .map_err(|e| backend(format!("declare subscriber {topic}: {e}")))?;
        self.subscribers.insert(topic.to_string(), subscriber);
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received>, TransportError> {
        // `inbox_tx` lives in `self`, so the channel cannot disconnect while `self` exists.
        if timeout.is_zero() {
            return match self.inbox.try_recv() {
                Ok(m) => Ok(Some(m)),
                Err(TryRecvError::Empty) => Ok(None),
                Err(TryRecvError::Disconnected) => Err(backend("inbox disconnected")),
            };
        }
        match self.inbox.recv_timeout(timeout) {
            Ok(m) => Ok(Some(m)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(backend("inbox disconnected")),
        }
    }

    fn declare_alive(&mut self, name: &str) -> Result<(), TransportError> {
        let key = plain_key(name)?;
        if !name.starts_with("puzzle/") {
            return Err(TransportError::InvalidName {
                name: name.to_string(),
                reason: format!("liveness names must match {ALIVE_ROOT}"),
            });
        }
        if self.tokens.contains_key(name) {
            return Ok(());
        }
        if self.held_elsewhere(name)? {
            return Err(TransportError::NameTaken {
                name: name.to_string(),
            });
        }
        let token = self
            .session
            .liveliness()
            .declare_token(key)
            .wait()
            .map_err(|e| backend(format!("declare liveliness token {name}: {e}")))?;
        self.tokens.insert(name.to_string(), token);
        Ok(())
    }

    fn alive(&mut self) -> Result<Vec<String>, TransportError> {
        let mut names = self
            .alive
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone();
        names.extend(self.tokens.keys().cloned());
        Ok(names.into_iter().collect())
    }
}

impl Drop for ZenohTransport {
    /// Closes the session: the links close, and the peers drop this process's subscriptions and
    /// tokens at once. The handles dropped afterwards find the session closed and do nothing.
    fn drop(&mut self) {
        // Nothing to report to from a destructor; zenoh logs the failure itself. A close that
        // does not return is abandoned: the process is leaving, and its links close with it.
        if !close_session(&self.session) {
            tracing::warn!(
                "zenoh session did not close within {} s; leaving it to the OS",
                CLOSE_TIMEOUT.as_secs()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_maps_to_zenoh() {
        let cfg = ZenohConfig {
            listen: vec!["tcp/127.0.0.1:0".into()],
            connect: vec!["tcp/127.0.0.1:7447".into()],
            ..ZenohConfig::default()
        };
        assert!(cfg.to_zenoh().is_ok());
        let bad = ZenohConfig {
            listen: vec!["not an endpoint".into()],
            ..ZenohConfig::default()
        };
        assert!(matches!(
            bad.to_zenoh(),
            Err(TransportError::Backend {
                backend: "zenoh",
                ..
            })
        ));
    }

    #[test]
    fn json_strings_escapes() {
        assert_eq!(json_strings(&[]), "[]");
        assert_eq!(
            json_strings(&["a\"b\\c".into(), "d".into()]),
            r#"["a\"b\\c", "d"]"#
        );
    }

    #[test]
    fn plain_keys_only() {
        assert!(plain_key("puzzle/lab/world/poses").is_ok());
        for bad in [
            "puzzle/*/x",
            "puzzle/**",
            "puzzle//x",
            "puzzle/x/",
            "",
            "a?b",
            "a#b",
            "$*",
        ] {
            assert!(
                matches!(plain_key(bad), Err(TransportError::InvalidName { .. })),
                "{bad:?} accepted"
            );
        }
    }
}
