//! In-process backend: a bus shared by endpoints in one process (threads), for tests.

use crate::{Received, Transport, TransportError};
use std::collections::{BTreeSet, HashMap, VecDeque};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

#[derive(Default)]
struct Inner {
    /// Per endpoint: subscribed topics and the inbox.
    endpoints: HashMap<u64, (BTreeSet<String>, VecDeque<Received>)>,
    alive: HashMap<String, u64>,
    next_id: u64,
}

/// A bus that endpoints in the same process share.
#[derive(Clone, Default)]
pub struct MemoryBus {
    inner: Arc<(Mutex<Inner>, Condvar)>,
}

impl MemoryBus {
    /// An empty bus: no endpoints, no one alive.
    pub fn new() -> Self {
        Self::default()
    }

    /// A new endpoint on this bus (one per simulated process).
    ///
    /// # Panics
    ///
    /// If the bus is poisoned: a thread panicked while it held the bus's lock.
    pub fn endpoint(&self) -> MemoryTransport {
        let mut g = self.inner.0.lock().expect("memory bus poisoned");
        let id = g.next_id;
        g.next_id += 1;
        g.endpoints.insert(id, (BTreeSet::new(), VecDeque::new()));
        MemoryTransport {
            bus: self.clone(),
            id,
        }
    }
}

/// One endpoint of a [`MemoryBus`]. Dropping it ends its liveness, like a process exiting.
pub struct MemoryTransport {
    bus: MemoryBus,
    id: u64,
}

impl Transport for MemoryTransport {
    fn publish(&mut self, topic: &str, bytes: &[u8]) -> Result<(), TransportError> {
        crate::check_size(bytes)?;
        let (lock, cv) = &*self.bus.inner;
        let mut g = lock.lock().expect("memory bus poisoned");
        for (subs, inbox) in g.endpoints.values_mut() {
            if subs.contains(topic) {
                inbox.push_back(Received {
                    topic: topic.to_string(),
                    bytes: bytes.to_vec(),
                });
            }
        }
        cv.notify_all();
        Ok(())
    }

    fn subscribe(&mut self, topic: &str) -> Result<(), TransportError> {
        let mut g = self.bus.inner.0.lock().expect("memory bus poisoned");
        if let Some((subs, _)) = g.endpoints.get_mut(&self.id) {
            subs.insert(topic.to_string());
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received>, TransportError> {
        let deadline = Instant::now() + timeout;
        let (lock, cv) = &*self.bus.inner;
        let mut g = lock.lock().expect("memory bus poisoned");
        loop {
            if let Some(m) = g
                .endpoints
                .get_mut(&self.id)
                .and_then(|(_, inbox)| inbox.pop_front())
            {
                return Ok(Some(m));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            g = cv
                .wait_timeout(g, deadline - now)
                .expect("memory bus poisoned")
                .0;
        }
    }

    fn declare_alive(&mut self, name: &str) -> Result<(), TransportError> {
        let mut g = self.bus.inner.0.lock().expect("memory bus poisoned");
        match g.alive.get(name) {
            Some(&owner) if owner != self.id => Err(TransportError::NameTaken {
                name: name.to_string(),
            }),
            _ => {
                g.alive.insert(name.to_string(), self.id);
                Ok(())
            }
        }
    }

    fn alive(&mut self) -> Result<Vec<String>, TransportError> {
        let g = self.bus.inner.0.lock().expect("memory bus poisoned");
        let mut names: Vec<String> = g.alive.keys().cloned().collect();
        names.sort();
        Ok(names)
    }
}

impl Drop for MemoryTransport {
    fn drop(&mut self) {
        if let Ok(mut g) = self.bus.inner.0.lock() {
            g.endpoints.remove(&self.id);
            let id = self.id;
            g.alive.retain(|_, owner| *owner != id);
        }
    }
}
