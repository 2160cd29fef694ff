//! Opening a process's transport from plain options, its loop settings, and the failure that
//! ends a process with its exit code (1: a run-time failure, 2: bad input).

use crate::loops::{LoopError, LoopSettings};
use puzzle_shared::ScenarioError;
use puzzle_transport::ice::{IceConfig, IceTransport};
use puzzle_transport::secure::{Role, TlsConfig};
use puzzle_transport::zenoh_backend::{ZenohConfig, ZenohTransport};
use puzzle_transport::{Transport, TransportError, names};
use std::time::Duration;

/// A failure that ends the command, with its exit code.
#[derive(Debug)]
pub struct Failure {
    pub code: i32,
    pub message: String,
}

impl Failure {
    /// Bad input: exit code 2.
    pub fn bad_input(message: impl Into<String>) -> Self {
        Self {
            code: 2,
            message: message.into(),
        }
    }

    /// A run-time failure: exit code 1.
    pub fn failed(message: impl Into<String>) -> Self {
        Self {
            code: 1,
            message: message.into(),
        }
    }
}

impl From<ScenarioError> for Failure {
    fn from(e: ScenarioError) -> Self {
        Failure::bad_input(e.to_string())
    }
}

impl From<TransportError> for Failure {
    /// A name another live process holds is bad input (a second agent for a robot, say).
    fn from(e: TransportError) -> Self {
        match e {
            TransportError::NameTaken { name } => Failure::bad_input(format!(
                "{name} is already held by a running process; refusing to start a second one"
            )),
            e => Failure::failed(format!("transport: {e}")),
        }
    }
}

impl From<LoopError> for Failure {
    fn from(e: LoopError) -> Self {
        match e {
            LoopError::Transport(e) => e.into(),
            e @ LoopError::ForeignScenario { .. } => Failure::bad_input(e.to_string()),
            LoopError::Plan(m) => Failure::bad_input(m),
        }
    }
}

/// Which transport a process uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransportKind {
    /// Shared memory, this host.
    Iceoryx2,
    /// TCP, across hosts.
    Zenoh,
}

impl TransportKind {
    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TransportKind::Iceoryx2 => "iceoryx2",
            TransportKind::Zenoh => "zenoh",
        }
    }
}

/// How a process reaches the others.
#[derive(Debug, Clone)]
pub struct TransportOptions {
    pub kind: TransportKind,
    /// Processes of different swarms ignore each other.
    pub swarm: String,
    /// zenoh: endpoints to listen on and to connect to.
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// zenoh: find peers by multicast scouting as well.
    pub multicast: bool,
    /// zenoh: TLS with the certificates of a directory, as this role (None: plain TCP).
    pub tls: Option<TlsOptions>,
}

/// A process's certificates: the swarm's certificate directory and the role it plays.
#[derive(Debug, Clone)]
pub struct TlsOptions {
    pub dir: std::path::PathBuf,
    pub role: Role,
}

/// The zenoh session these options ask for; bad input names the flag.
pub fn zenoh_config(a: &TransportOptions) -> Result<ZenohConfig, Failure> {
    let tls = match &a.tls {
        Some(t) => Some(
            TlsConfig::for_role(&t.dir, &a.swarm, &t.role)
                .map_err(|e| Failure::bad_input(format!("--tls: {e}")))?,
        ),
        None => None,
    };
    let cfg = ZenohConfig {
        listen: a.listen.clone(),
        connect: a.connect.clone(),
        multicast_scouting: a.multicast,
        tls,
        ..ZenohConfig::default()
    };
    cfg.check()
        .map_err(|e| Failure::bad_input(format!("--listen / --connect / --tls: {e}")))?;
    Ok(cfg)
}

/// Checks a swarm name given on the command line (`--swarm`).
pub fn check_swarm(swarm: &str) -> Result<(), Failure> {
    if names::valid_swarm(swarm) {
        Ok(())
    } else {
        Err(Failure::bad_input(format!(
            "--swarm: {swarm:?} is not a valid swarm name (letters, digits, - and _, at most 64)"
        )))
    }
}

/// Opens the transport the options ask for.
pub fn open_transport(a: &TransportOptions) -> Result<Box<dyn Transport>, Failure> {
    check_swarm(&a.swarm)?;
    if a.tls.is_some() && a.kind != TransportKind::Zenoh {
        return Err(Failure::bad_input(
            "--tls: certificates are for zenoh (--transport zenoh); iceoryx2 stays on this host",
        ));
    }
    Ok(match a.kind {
        TransportKind::Zenoh => Box::new(ZenohTransport::new(&zenoh_config(a)?)?),
        TransportKind::Iceoryx2 => Box::new(IceTransport::new(&IceConfig::for_swarm(&a.swarm))?),
    })
}

/// The longest poll before a receive blocks that a process may ask for, µs.
pub const MAX_SPIN_US: u64 = 10_000;

/// The loop settings of a process of `swarm` that polls `spin_us` before each receive blocks.
pub fn process_settings(swarm: &str, spin_us: u64) -> Result<LoopSettings, Failure> {
    if spin_us > MAX_SPIN_US {
        return Err(Failure::bad_input(format!(
            "--spin-us: {spin_us} µs; at most {MAX_SPIN_US} (a tick at 100 Hz is 10 000)"
        )));
    }
    Ok(LoopSettings {
        swarm: swarm.to_string(),
        spin: Duration::from_micros(spin_us),
        ..LoopSettings::default()
    })
}
