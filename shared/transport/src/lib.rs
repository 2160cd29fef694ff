//! How PuzzleSwarm processes talk.
//!
//! - [`names`] builds every topic and liveness name; no other module spells one.
//! - [`wire`] holds the messages, grouped by who sends them to whom, with typed robot ids and
//!   indices, twists and wheel PWM.
//! - [`codec`] is the versioned binary encoding of every [`wire::Message`]: one `encode`, one
//!   `decode`, and a decoder that rejects garbage (bad magic, unknown version or kind, truncation,
//!   trailing bytes, non-finite numbers) with an error instead of a crash.
//! - [`Transport`] is the one small trait the runtime loops use: publish bytes on a topic,
//!   subscribe, receive with a timeout, declare liveness and list who is alive.
//! - Backends: [`memory`] (in one process, for tests), [`ice`] (iceoryx2 shared memory, one host)
//!   and [`zenoh_backend`] (zenoh sessions, across hosts).
//!
//! The control core never sees this crate: it stays free of iceoryx2, zenoh and any I/O.

pub mod codec;
pub mod conformance;
pub mod ice;
pub mod memory;
pub mod names;
pub mod secure;
pub mod wire;
pub mod zenoh_backend;

use std::time::Duration;

/// Largest encoded message a transport must carry, bytes (a pose frame of 1024 robots is 24 KiB).
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024;

/// A message received on a subscribed topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Received {
    /// The topic it arrived on.
    pub topic: String,
    /// The message as published (a [`codec`] encoding, for the loops' topics).
    pub bytes: Vec<u8>,
}

/// Why a transport operation failed.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The message is larger than [`MAX_MESSAGE_BYTES`].
    #[error("message of {len} bytes exceeds the {max}-byte limit")]
    TooLarge {
        /// The message's size, bytes.
        len: usize,
        /// The limit, bytes ([`MAX_MESSAGE_BYTES`]).
        max: usize,
    },
    /// A topic or liveness name the backend cannot use.
    #[error("invalid name {name:?}: {reason}")]
    InvalidName {
        /// The name as given.
        name: String,
        /// What the backend objects to.
        reason: String,
    },
    /// Another process already holds this liveness name.
    #[error("{name} is already alive in another process")]
    NameTaken {
        /// The liveness name.
        name: String,
    },
    /// The backend failed (setup, I/O, peer).
    #[error("{backend}: {message}")]
    Backend {
        /// Which backend: `iceoryx2` or `zenoh`.
        backend: &'static str,
        /// What failed, as the backend reported it.
        message: String,
    },
}

/// Refuses a message larger than [`MAX_MESSAGE_BYTES`]; every backend's `publish` starts here.
pub fn check_size(bytes: &[u8]) -> Result<(), TransportError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(TransportError::TooLarge {
            len: bytes.len(),
            max: MAX_MESSAGE_BYTES,
        });
    }
    Ok(())
}

/// The transport the runtime loops use. One instance per process; not shared between threads.
pub trait Transport {
    /// Publishes `bytes` on `topic`. Delivery is best effort: subscribers that are not there yet
    /// miss it.
    fn publish(&mut self, topic: &str, bytes: &[u8]) -> Result<(), TransportError>;

    /// Readies this process to publish messages of up to `max_len` bytes on `topic` (idempotent;
    /// larger ones still go out). Publishing is ready without it; it moves the cost of a first
    /// publish (with iceoryx2: opening the service and creating the publisher, about a
    /// millisecond each, and far more on a host busy with hundreds of processes) out of the
    /// control loop into start-up. Transports with nothing to set up do nothing.
    fn advertise(&mut self, topic: &str, max_len: usize) -> Result<(), TransportError> {
        let _ = (topic, max_len);
        Ok(())
    }

    /// Starts receiving `topic` (idempotent).
    fn subscribe(&mut self, topic: &str) -> Result<(), TransportError>;

    /// The next message on any subscribed topic, waiting up to `timeout` (zero: just poll).
    fn recv(&mut self, timeout: Duration) -> Result<Option<Received>, TransportError>;

    /// [`Transport::recv`], polling without blocking for up to `spin` first. A blocked thread
    /// is woken by the kernel, which on this kind of virtual machine takes tens of µs per hop;
    /// spinning saves that at the price of a busy core while it spins, so it suits a process
    /// with a core of its own, not hundreds of agents on one host.
    fn recv_spinning(
        &mut self,
        spin: Duration,
        timeout: Duration,
    ) -> Result<Option<Received>, TransportError> {
        let start = std::time::Instant::now();
        while start.elapsed() < spin.min(timeout) {
            if let Some(m) = self.recv(Duration::ZERO)? {
                return Ok(Some(m));
            }
            std::hint::spin_loop();
        }
        self.recv(timeout.saturating_sub(start.elapsed()))
    }

    /// Declares this process alive under `name` until it is dropped or dies. Fails with
    /// [`TransportError::NameTaken`] if a live process already holds the name.
    fn declare_alive(&mut self, name: &str) -> Result<(), TransportError>;

    /// Every liveness name currently held by a live process (this one included), sorted.
    fn alive(&mut self) -> Result<Vec<String>, TransportError>;

    /// Whether a live process holds `name`, as [`Transport::alive`] would list it. A transport
    /// that can look up one name without listing them all does (with iceoryx2 a listing reads
    /// every node's files: hundreds of agents listing at once took seconds each).
    fn is_alive(&mut self, name: &str) -> Result<bool, TransportError> {
        Ok(self.alive()?.iter().any(|n| n == name))
    }
}
