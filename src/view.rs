//! `--view [PORT]`: the running swarm served live to Foxglove over its WebSocket protocol
//! (`foxglove.websocket.v1`), on loopback unless told otherwise. The subset served: the
//! `serverInfo` and `advertise` operations (the recording's channels, JSON with JSON schemas),
//! the client's `subscribe` and `unsubscribe`, and `messageData` binary frames.
//!
//! The loop hands each message to a bounded queue without waiting ([`View`] is a [`Tap`]); a
//! thread of its own encodes and sends them. A full queue drops the message, and a client whose
//! socket cannot take more loses frames too, so a slow view never slows the control loop.

use crate::input::Failure;
use crate::record::{Channel, Encoder};
use puzzle_shared::Scenario;
use puzzle_transport::wire::{Header, Message};
use puzzle_world_process::Tap;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{WebSocket, http::HeaderValue};

/// The WebSocket subprotocol of Foxglove's live connection.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Foxglove's usual port.
pub const DEFAULT_PORT: u16 = 8765;

/// Messages the view may fall behind by before it drops them (a few ticks of a large swarm).
const QUEUE: usize = 4096;
/// Bytes a client's socket may hold unsent before its frames are dropped.
const CLIENT_BUFFER: usize = 4 << 20;

/// A live view being served.
pub struct View {
    tx: Option<SyncSender<(Header, Message)>>,
    worker: Option<JoinHandle<()>>,
    /// Where it listens.
    pub addr: SocketAddr,
    /// Messages dropped because the view was behind.
    pub dropped: Arc<AtomicU64>,
}

impl View {
    /// Listens on `addr` and starts serving `s`'s channels; an address that cannot be bound
    /// is bad input.
    pub fn start(addr: SocketAddr, s: &Scenario) -> Result<Self, Failure> {
        let listener = TcpListener::bind(addr)
            .and_then(|l| l.set_nonblocking(true).map(|()| l))
            .map_err(|e| Failure::bad_input(format!("--view: cannot listen on {addr}: {e}")))?;
        let addr = listener.local_addr().unwrap_or(addr);
        let (tx, rx) = sync_channel(QUEUE);
        let encoder = Encoder::new(s);
        let name = s.name.clone();
        let worker = std::thread::Builder::new()
            .name("view".into())
            .spawn(move || serve(listener, encoder, rx, &name))
            .map_err(|e| Failure::failed(format!("--view: cannot start: {e}")))?;
        Ok(Self {
            tx: Some(tx),
            worker: Some(worker),
            addr,
            dropped: Arc::default(),
        })
    }
}

impl Tap for View {
    fn message(&mut self, header: Header, msg: Message) {
        if let Some(tx) = &self.tx {
            match tx.try_send((header, msg)) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(TrySendError::Disconnected(_)) => self.tx = None,
            }
        }
    }
}

impl Drop for View {
    /// The run is over: the server closes its connections and stops.
    fn drop(&mut self) {
        self.tx = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// One connected client and what it subscribed to (channel id → subscription id).
struct Client {
    ws: WebSocket<TcpStream>,
    subscriptions: HashMap<u32, u32>,
    open: bool,
}

/// The server's thread: accepts clients, answers their operations and sends them every
/// message of the channels they subscribed to, until the loop hangs up.
fn serve(listener: TcpListener, mut encoder: Encoder, rx: Receiver<(Header, Message)>, name: &str) {
    let channels = Channel::all();
    let hello = [server_info(name), advertise(&channels)];
    let mut clients: Vec<Client> = Vec::new();
    loop {
        while let Ok((stream, _)) = listener.accept() {
            if let Some(c) = welcome(stream, &hello) {
                clients.push(c);
            }
        }
        for c in &mut clients {
            c.read_operations();
        }
        clients.retain(|c| c.open);
        let first = match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(m) => m,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        // Whatever else has come is sent in the same round.
        for (h, m) in std::iter::once(first).chain(rx.try_iter().take(QUEUE)) {
            for out in encoder.encode(&h, &m) {
                let id = channels.iter().position(|&c| c == out.channel).unwrap_or(0) as u32 + 1;
                for c in &mut clients {
                    c.send(id, out.log_time_ns, &out.json);
                }
            }
        }
        for c in &mut clients {
            c.flush();
        }
    }
    for mut c in clients {
        let _ = c.ws.close(None);
        let _ = c.ws.flush();
    }
}

fn server_info(name: &str) -> String {
    json!({
        "op": "serverInfo",
        "name": format!("puzzleswarm: {name}"),
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": format!("{}", std::process::id()),
    })
    .to_string()
}

fn advertise(channels: &[Channel]) -> String {
    let list: Vec<Value> = channels
        .iter()
        .enumerate()
        .map(|(k, c)| {
            json!({
                "id": k + 1,
                "topic": c.topic(),
                "encoding": "json",
                "schemaName": c.schema_name(),
                "schema": c.schema().to_string(),
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    json!({"op": "advertise", "channels": list}).to_string()
}

/// The WebSocket handshake (agreeing on Foxglove's subprotocol), then the server's info and its
/// channels. A client that fails the handshake within a second is turned away.
fn welcome(stream: TcpStream, hello: &[String]) -> Option<Client> {
    stream.set_nonblocking(false).ok()?;
    stream.set_read_timeout(Some(Duration::from_secs(1))).ok()?;
    let agree = |req: &Request, mut resp: Response| -> Result<Response, ErrorResponse> {
        let asked = req
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.split(',').any(|p| p.trim() == SUBPROTOCOL));
        if asked {
            resp.headers_mut().insert(
                "Sec-WebSocket-Protocol",
                HeaderValue::from_static(SUBPROTOCOL),
            );
        }
        Ok(resp)
    };
    let config = WebSocketConfig {
        max_write_buffer_size: CLIENT_BUFFER,
        ..WebSocketConfig::default()
    };
    let mut ws = tungstenite::accept_hdr_with_config(stream, agree, Some(config)).ok()?;
    for text in hello {
        ws.send(tungstenite::Message::Text(text.clone())).ok()?;
    }
    ws.get_ref().set_nonblocking(true).ok()?;
    Some(Client {
        ws,
        subscriptions: HashMap::new(),
        open: true,
    })
}

impl Client {
    /// Takes the client's `subscribe` and `unsubscribe` operations that have come.
    fn read_operations(&mut self) {
        loop {
            match self.ws.read() {
                Ok(tungstenite::Message::Text(t)) => self.operation(&t),
                Ok(tungstenite::Message::Close(_)) => {
                    self.open = false;
                    return;
                }
                Ok(_) => {}
                Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    return;
                }
                Err(_) => {
                    self.open = false;
                    return;
                }
            }
        }
    }

    fn operation(&mut self, text: &str) {
        let Ok(op) = serde_json::from_str::<Value>(text) else {
            return;
        };
        match op["op"].as_str() {
            Some("subscribe") => {
                for s in op["subscriptions"].as_array().into_iter().flatten() {
                    if let (Some(id), Some(channel)) = (s["id"].as_u64(), s["channelId"].as_u64()) {
                        self.subscriptions.insert(channel as u32, id as u32);
                    }
                }
            }
            Some("unsubscribe") => {
                for id in op["subscriptionIds"].as_array().into_iter().flatten() {
                    self.subscriptions
                        .retain(|_, s| Some(*s as u64) != id.as_u64());
                }
            }
            _ => {}
        }
    }

    /// One `messageData` frame, if the client subscribed to the channel: opcode 1, the
    /// subscription id, the log time (ns), the JSON. Dropped when the client is behind.
    fn send(&mut self, channel: u32, log_time_ns: u64, json: &[u8]) {
        let Some(&sub) = self.subscriptions.get(&channel) else {
            return;
        };
        let mut frame = Vec::with_capacity(13 + json.len());
        frame.push(1u8);
        frame.extend_from_slice(&sub.to_le_bytes());
        frame.extend_from_slice(&log_time_ns.to_le_bytes());
        frame.extend_from_slice(json);
        match self.ws.write(tungstenite::Message::Binary(frame)) {
            Ok(()) | Err(tungstenite::Error::WriteBufferFull(_)) => {}
            Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(_) => self.open = false,
        }
    }

    fn flush(&mut self) {
        match self.ws.flush() {
            Ok(()) => {}
            Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(_) => self.open = false,
        }
    }
}
