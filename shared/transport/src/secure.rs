//! Who may say what across hosts: the roles a swarm's certificates name, the roster that says
//! which roles each host's bridge speaks for, the zenoh access control generated from them, and
//! the watch that counts what zenoh refused.
//!
//! # Trust
//!
//! A swarm has one certificate authority (`puzzle certs`); every zenoh session of the swarm
//! speaks TLS with mutual authentication, so a peer without a certificate of that CA gets no
//! link at all. A certificate's common name is its role ([`Role::common_name`]). zenoh's access
//! control matches the remote end of every link by that name: each session of the swarm lets a
//! remote peer **put** only on the keys of its role and **declare liveliness tokens** only on its
//! role's names ([`access_control`]), on ingress; and puts on egress only what its own role may.
//! Reading (subscribing, liveliness queries) is open to every role of the roster: the swarm's
//! data is not secret to its members, only who writes it is controlled.
//!
//! A bridge speaks for every process of its host, so its rights are the union of the roles the
//! roster lists for that host: `bridge-base` (world, coordinator, agents 1 and 2) may put poses,
//! directives and the commands of robots 1 and 2, never robot 3's.
//!
//! zenoh checks keys, not payloads: robot 2's agent could put a command *for robot 3* on its own
//! command topic. The receiving loops therefore drop a message whose robot differs from its
//! topic's ([`crate::names::matches_topic`]).

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, PoisonError};

/// A role a certificate names (its common name).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// The world process: poses.
    World,
    /// The coordinator: directives, status, every u*.
    Coordinator,
    /// The agent of one robot (by its scenario id): that robot's command, û and lead.
    Agent(u32),
    /// The bridge of a host (by its label): the rights of every role of that host.
    Bridge(String),
    /// `puzzle status` and `puzzle stop`: reads, and the emergency stop everyone may send.
    Observer,
}

impl Role {
    /// The certificate's common name: `world`, `coordinator`, `agent-3`, `bridge-base`,
    /// `observer`.
    pub fn common_name(&self) -> String {
        match self {
            Role::World => "world".into(),
            Role::Coordinator => "coordinator".into(),
            Role::Agent(k) => format!("agent-{k}"),
            Role::Bridge(h) => format!("bridge-{h}"),
            Role::Observer => "observer".into(),
        }
    }

    /// The role a common name names, if any (the inverse of [`Role::common_name`]).
    pub fn from_common_name(cn: &str) -> Option<Role> {
        match cn {
            "world" => Some(Role::World),
            "coordinator" => Some(Role::Coordinator),
            "observer" => Some(Role::Observer),
            _ => {
                if let Some(k) = cn.strip_prefix("agent-") {
                    k.parse().ok().map(Role::Agent)
                } else {
                    cn.strip_prefix("bridge-")
                        .filter(|h| crate::names::valid_swarm(h))
                        .map(|h| Role::Bridge(h.to_string()))
                }
            }
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.common_name())
    }
}

/// The swarm's roster (`swarm.toml` beside the certificates): its robots, and for each host
/// with a bridge the roles that run there. Every session reads it to know every certificate's
/// rights.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Roster {
    /// The robots' scenario ids.
    pub robots: Vec<u32>,
    /// Host label → the common names of the roles on it (`world`, `coordinator`, `agent-K`,
    /// `observer`).
    #[serde(default)]
    pub hosts: BTreeMap<String, Vec<String>>,
}

/// The roster's file name in a certificate directory.
pub const ROSTER_FILE: &str = "swarm.toml";

/// The CA's certificate's file name in a certificate directory.
pub const CA_FILE: &str = "ca.pem";

impl Roster {
    /// Checks that every robot id is unique, every host label valid, and every role a host
    /// lists one of the swarm's (no bridge behind a bridge, no robot the roster lacks).
    pub fn check(&self) -> Result<(), String> {
        if self.robots.is_empty() {
            return Err("robots: no robot".into());
        }
        let ids: BTreeSet<u32> = self.robots.iter().copied().collect();
        if ids.len() != self.robots.len() {
            return Err("robots: an id appears twice".into());
        }
        for (host, roles) in &self.hosts {
            if !crate::names::valid_swarm(host) {
                return Err(format!(
                    "hosts: {host:?} is not a valid host label (letters, digits, - and _)"
                ));
            }
            for cn in roles {
                match Role::from_common_name(cn) {
                    Some(Role::Agent(k)) if !ids.contains(&k) => {
                        return Err(format!("hosts.{host}: {cn}: the swarm has no robot {k}"));
                    }
                    Some(Role::Bridge(_)) | None => {
                        return Err(format!(
                            "hosts.{host}: {cn:?} is not a role (world, coordinator, observer, agent-ID)"
                        ));
                    }
                    Some(_) => {}
                }
            }
        }
        Ok(())
    }

    /// Every role with a certificate: world, coordinator, observer, one agent per robot, one
    /// bridge per host.
    pub fn roles(&self) -> Vec<Role> {
        let mut roles = vec![Role::World, Role::Coordinator, Role::Observer];
        roles.extend(self.robots.iter().map(|&k| Role::Agent(k)));
        roles.extend(self.hosts.keys().map(|h| Role::Bridge(h.clone())));
        roles
    }

    /// The roles a bridge speaks for (none for a host the roster lacks); any other role
    /// speaks for itself.
    fn speaks_for(&self, role: &Role) -> Vec<Role> {
        match role {
            Role::Bridge(h) => self
                .hosts
                .get(h)
                .map(|cns| {
                    cns.iter()
                        .filter_map(|cn| Role::from_common_name(cn))
                        .collect()
                })
                .unwrap_or_default(),
            r => vec![r.clone()],
        }
    }

    /// The keys of `swarm` that `role` may put on (a bridge: those of its host's roles; the
    /// emergency stop is everyone's and not listed).
    pub fn puts(&self, swarm: &str, role: &Role) -> BTreeSet<String> {
        use crate::names as n;
        let mut keys = BTreeSet::new();
        for r in self.speaks_for(role) {
            match r {
                Role::World => {
                    keys.insert(n::world_poses(swarm));
                }
                Role::Coordinator => {
                    keys.insert(n::coordinator_directive(swarm));
                    keys.insert(n::coordinator_status(swarm));
                    keys.insert(format!("puzzle/{swarm}/agent/*/ustar"));
                    keys.insert(format!("puzzle/{swarm}/agent/*/sight"));
                }
                Role::Agent(k) => {
                    let k = puzzle_shared::RobotId(k);
                    keys.insert(n::agent_command(swarm, k));
                    keys.insert(n::agent_uhat(swarm, k));
                    keys.insert(n::agent_lead(swarm, k));
                }
                Role::Observer | Role::Bridge(_) => {}
            }
        }
        keys
    }

    /// The liveness names of `swarm` that `role` may hold (as zenoh liveliness tokens).
    pub fn names(&self, swarm: &str, role: &Role) -> BTreeSet<String> {
        use crate::names as n;
        let mut keys = BTreeSet::new();
        for r in self.speaks_for(role) {
            match r {
                Role::World => {
                    keys.insert(n::alive_world(swarm));
                }
                Role::Coordinator => {
                    keys.insert(n::alive_coordinator(swarm));
                }
                Role::Agent(k) => {
                    keys.insert(n::alive_agent(swarm, puzzle_shared::RobotId(k)));
                    keys.insert(format!("puzzle/{swarm}/alive/host/{k}/*"));
                }
                Role::Observer | Role::Bridge(_) => {}
            }
        }
        keys
    }

    /// Reads a roster file.
    pub fn load(path: &Path) -> Result<Roster, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read the roster: {e}", path.display()))?;
        let roster: Roster =
            toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        roster
            .check()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(roster)
    }
}

/// One zenoh access-control rule as zenoh's configuration spells it.
fn rule(id: &str, messages: &[&str], flows: &[&str], keys: &BTreeSet<String>) -> serde_json::Value {
    serde_json::json!({
        "id": id,
        "messages": messages,
        "flows": flows,
        "permission": "allow",
        "key_exprs": keys,
    })
}

/// What every role may do towards every other: declare subscribers and ask liveliness (reading
/// is open to the swarm's members).
const READS: [&str; 5] = [
    "declare_subscriber",
    "declare_liveliness_subscriber",
    "liveliness_query",
    "query",
    "reply",
];

/// zenoh's `access_control` section for a session of `swarm` held by `own`: default deny; every
/// role of the roster may read; on ingress each may put and hold tokens only on its own keys
/// ([`Roster::puts`], [`Roster::names`]) and everyone may put the emergency stop; on egress this
/// session puts and declares only what its own role may. A peer whose certificate names no role
/// of the roster gets nothing through (zenoh applies the default to it).
pub fn access_control(swarm: &str, roster: &Roster, own: &Role) -> serde_json::Value {
    let roles = roster.roles();
    let everyone: Vec<String> = roles.iter().map(Role::common_name).collect();
    let all = BTreeSet::from(["**".to_string()]);
    let stop = BTreeSet::from([crate::names::emergency_stop(swarm)]);
    let mut rules = vec![
        rule("read", &READS, &["ingress", "egress"], &all),
        rule("stop", &["put"], &["ingress", "egress"], &stop),
    ];
    let mut shared = vec!["read".to_string(), "stop".to_string()];
    let (own_puts, own_names) = (roster.puts(swarm, own), roster.names(swarm, own));
    // zenoh refuses a rule without keys, so a role without any gets none.
    if !own_puts.is_empty() {
        rules.push(rule("own-puts", &["put"], &["egress"], &own_puts));
        shared.push("own-puts".into());
    }
    if !own_names.is_empty() {
        rules.push(rule(
            "own-names",
            &["liveliness_token"],
            &["egress"],
            &own_names,
        ));
        shared.push("own-names".into());
    }
    let mut policies = vec![serde_json::json!({
        "id": "everyone", "rules": shared, "subjects": everyone,
    })];
    for role in &roles {
        let cn = role.common_name();
        let mut theirs = Vec::new();
        let puts = roster.puts(swarm, role);
        if !puts.is_empty() {
            rules.push(rule(&format!("puts-{cn}"), &["put"], &["ingress"], &puts));
            theirs.push(format!("puts-{cn}"));
        }
        let names = roster.names(swarm, role);
        if !names.is_empty() {
            let id = format!("names-{cn}");
            rules.push(rule(&id, &["liveliness_token"], &["ingress"], &names));
            theirs.push(id);
        }
        if !theirs.is_empty() {
            policies.push(serde_json::json!({ "id": cn, "rules": theirs, "subjects": [cn] }));
        }
    }
    let subjects: Vec<serde_json::Value> = everyone
        .iter()
        .map(|cn| serde_json::json!({ "id": cn, "cert_common_names": [cn] }))
        .collect();
    serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// A session's TLS files and the access control it enforces.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsConfig {
    /// The swarm's CA certificate (PEM): peers must present a certificate it signed.
    pub ca: PathBuf,
    /// This session's certificate (PEM), used both to listen and to connect.
    pub cert: PathBuf,
    /// Its private key (PEM).
    pub key: PathBuf,
    /// zenoh's `access_control` section ([`access_control`]); None: no access control (a test
    /// peer that plays an intruder).
    pub access_control: Option<String>,
}

impl TlsConfig {
    /// The files of `role` in the certificate directory `dir` (`ca.pem`, `<cn>.pem`,
    /// `<cn>.key`, `swarm.toml`) and the access control of `role` in `swarm`; the error names
    /// the file that is missing or wrong.
    pub fn for_role(dir: &Path, swarm: &str, role: &Role) -> Result<TlsConfig, String> {
        let mut c = Self::files(dir, &role.common_name())?;
        let roster = Roster::load(&dir.join(ROSTER_FILE))?;
        if let Role::Bridge(h) = role
            && !roster.hosts.contains_key(h)
        {
            return Err(format!(
                "{}: no host {h:?} (the roster's hosts: {})",
                dir.join(ROSTER_FILE).display(),
                roster.hosts.keys().cloned().collect::<Vec<_>>().join(", ")
            ));
        }
        c.access_control = Some(access_control(swarm, &roster, role).to_string());
        Ok(c)
    }

    /// The CA certificate and the files of common name `cn` in `dir`, without access control.
    pub fn files(dir: &Path, cn: &str) -> Result<TlsConfig, String> {
        let existing = |name: String| {
            let p = dir.join(&name);
            if p.is_file() {
                Ok(p)
            } else {
                Err(format!(
                    "{}: no such file (--tls {}: the swarm's certificates, from `puzzle certs`)",
                    p.display(),
                    dir.display()
                ))
            }
        };
        Ok(TlsConfig {
            ca: existing(CA_FILE.into())?,
            cert: existing(format!("{cn}.pem"))?,
            key: existing(format!("{cn}.key"))?,
            access_control: None,
        })
    }
}

/// What zenoh refused in this process, as [`AclWatch`] saw it in zenoh's log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Refusals {
    /// Messages of a remote peer that its certificate's role may not send (puts, tokens),
    /// dropped on arrival by zenoh's access control.
    pub denied: u64,
    /// Incoming links whose TLS handshake failed (no certificate, one of another CA, not TLS),
    /// and peers whose certificate of the swarm's CA names no role of the roster (linked, but
    /// nothing they send gets through).
    pub refused_links: u64,
}

static DENIED: AtomicU64 = AtomicU64::new(0);
static REFUSED: AtomicU64 = AtomicU64::new(0);

/// What zenoh refused in this process so far (zero unless [`AclWatch`] is installed).
pub fn refusals() -> Refusals {
    Refusals {
        denied: DENIED.load(Ordering::Relaxed),
        refused_links: REFUSED.load(Ordering::Relaxed),
    }
}

/// The log targets [`AclWatch`] reads: zenoh's access control (which reports denials at trace
/// level only) and its TLS listener (which reports failed handshakes as warnings).
pub const WATCHED_TARGETS: [&str; 2] = [
    "zenoh::net::routing::interceptor::access_control",
    "zenoh_link_tls",
];

/// A `tracing` layer that counts zenoh's refusals ([`refusals`]) and logs the first denial of
/// each peer and key as a warning naming both. zenoh gives no other way to see them: its access
/// control drops a message with a trace line and no counter (without its `stats` feature).
/// Install it with a filter that passes [`WATCHED_TARGETS`] at trace level (its events for
/// allowed messages cost a formatted line each, about a microsecond).
#[derive(Default)]
pub struct AclWatch {
    /// zenoh id → the subject (certificate name) it was first denied as; (peer, what, key)
    /// already logged.
    subjects: Mutex<HashMap<String, String>>,
    logged: Mutex<BTreeSet<(String, String)>>,
}

/// One decision in zenoh's access-control log: `ZID on SUBJECT is [un]authorized to WHAT on
/// KEY`, or `Using cached result: ZID is [un]authorized to WHAT on KEY`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Decision {
    /// The remote peer's zenoh id.
    pub zid: String,
    /// The subject it matched (its certificate name among others), when the line names it.
    pub subject: Option<String>,
    /// What was asked, e.g. `Put (ingress)`.
    pub what: String,
    /// The key expression.
    pub key: String,
    /// Allowed (true) or denied.
    pub allowed: bool,
    /// Decided from the cache of a key: a message was there. Otherwise either a message or the
    /// cache being filled (see [`AclWatch`]).
    pub cached: bool,
}

/// The decision an access-control log line reports, if it reports one.
pub fn parse_decision(line: &str) -> Option<Decision> {
    let (cached, line) = match line.strip_prefix("Using cached result: ") {
        Some(rest) => (true, rest),
        None => (false, line),
    };
    let (who, rest, allowed) = match line.split_once(" is unauthorized to ") {
        Some((w, r)) => (w, r, false),
        None => {
            let (w, r) = line.split_once(" is authorized to ")?;
            (w, r, true)
        }
    };
    let (what, key) = rest.rsplit_once(" on ")?;
    let (zid, subject) = match who.split_once(" on ") {
        Some((z, s)) => (z, Some(s.to_string())),
        None => (who, None),
    };
    Some(Decision {
        zid: zid.to_string(),
        subject,
        what: what.to_string(),
        key: key.trim_matches('"').to_string(),
        allowed,
        cached,
    })
}

struct Message(String);

impl tracing::field::Visit for Message {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn fmt::Debug) {
        if field.name() == "message" {
            use std::fmt::Write;
            let _ = write!(self.0, "{value:?}");
        }
    }
}

thread_local! {
    /// Whether zenoh is filling a key's permission cache on this thread: it then decides every
    /// kind of message for the key at once (the last being a liveliness subscriber), with no
    /// message there, and those decisions are no denials.
    static FILLING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

impl AclWatch {
    /// Takes one line of zenoh's access control.
    fn line(&self, line: &str) {
        if line.contains("caching permissions for") {
            FILLING.set(true);
            return;
        }
        if line.contains("did not match any configured ACL subject") {
            // A certificate of the swarm's CA whose name is no role: everything it sends is
            // dropped (and zenoh logs no decision for it).
            REFUSED.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(
                target: "puzzle_transport::secure",
                "access control: a peer whose certificate names no role of the roster; nothing it sends gets through ({line})"
            );
            return;
        }
        let Some(d) = parse_decision(line) else {
            return;
        };
        // Only uncached lines name the subject (the certificate): remembered for the others.
        if let Some(subject) = &d.subject {
            lock(&self.subjects)
                .entry(d.zid.clone())
                .or_insert_with(|| subject.clone());
        }
        if !d.cached && FILLING.get() {
            if d.what.starts_with("Declare Liveliness Subscriber") {
                FILLING.set(false);
            }
            return;
        }
        FILLING.set(false);
        // Ingress only: egress denials are this session keeping to its own role.
        if !d.allowed && d.what.contains("ingress") {
            self.denied(d);
        }
    }

    fn denied(&self, d: Decision) {
        DENIED.fetch_add(1, Ordering::Relaxed);
        let subject = lock(&self.subjects)
            .get(&d.zid)
            .cloned()
            .unwrap_or_default();
        let first = lock(&self.logged).insert((d.zid.clone(), format!("{} {}", d.what, d.key)));
        if first {
            tracing::warn!(
                target: "puzzle_transport::secure",
                "access control: peer {} ({subject}) may not {} on {}; dropped (further ones counted, not logged)",
                d.zid, d.what, d.key
            );
        }
    }
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for AclWatch {
    fn on_event(&self, event: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
        let meta = event.metadata();
        let target = meta.target();
        let tls = target.starts_with(WATCHED_TARGETS[1]);
        if !tls && !target.starts_with(WATCHED_TARGETS[0]) {
            return;
        }
        let mut m = Message(String::new());
        event.record(&mut m);
        if !tls {
            self.line(&m.0);
        } else if *meta.level() == tracing::Level::WARN
            // zenoh's listener words every failed accept (handshakes included) this way.
            && m.0.contains("increase the system open file limit")
        {
            REFUSED.fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mesh4() -> Roster {
        Roster {
            robots: vec![1, 2, 3, 4],
            hosts: BTreeMap::from([
                (
                    "base".to_string(),
                    ["world", "coordinator", "agent-1", "agent-2"]
                        .map(String::from)
                        .to_vec(),
                ),
                ("companion-1".to_string(), vec!["agent-3".to_string()]),
            ]),
        }
    }

    #[test]
    fn common_names_round_trip() {
        for r in mesh4().roles() {
            assert_eq!(Role::from_common_name(&r.common_name()), Some(r.clone()));
        }
        for bad in ["agent-", "agent-x", "bridge-", "bridge-a/b", "root", ""] {
            assert_eq!(Role::from_common_name(bad), None, "{bad}");
        }
    }

    #[test]
    fn each_role_puts_only_its_own_keys() {
        let r = mesh4();
        let puts = |role: &Role| r.puts("lab", role);
        assert_eq!(
            puts(&Role::World),
            BTreeSet::from(["puzzle/lab/world/poses".to_string()])
        );
        let agent2 = puts(&Role::Agent(2));
        assert!(agent2.contains("puzzle/lab/agent/2/command"));
        assert!(agent2.contains("puzzle/lab/agent/2/uhat"));
        assert!(!agent2.iter().any(|k| k.contains("/3/")), "{agent2:?}");
        assert!(!agent2.contains("puzzle/lab/world/poses"));
        let coordinator = puts(&Role::Coordinator);
        assert!(coordinator.contains("puzzle/lab/coordinator/directive"));
        assert!(coordinator.contains("puzzle/lab/agent/*/ustar"));
        assert!(coordinator.contains("puzzle/lab/agent/*/sight"));
        assert!(!coordinator.iter().any(|k| k.ends_with("/command")));
        assert!(puts(&Role::Observer).is_empty());
    }

    #[test]
    fn a_bridge_puts_for_its_host_s_roles_only() {
        let r = mesh4();
        let base = r.puts("lab", &Role::Bridge("base".into()));
        for k in [
            "puzzle/lab/world/poses",
            "puzzle/lab/coordinator/directive",
            "puzzle/lab/agent/1/command",
            "puzzle/lab/agent/2/command",
        ] {
            assert!(base.contains(k), "{k}: {base:?}");
        }
        assert!(!base.contains("puzzle/lab/agent/3/command"));
        let companion = r.puts("lab", &Role::Bridge("companion-1".into()));
        assert!(companion.contains("puzzle/lab/agent/3/command"));
        assert!(!companion.contains("puzzle/lab/agent/2/command"));
        assert!(!companion.contains("puzzle/lab/world/poses"));
        assert!(r.puts("lab", &Role::Bridge("nowhere".into())).is_empty());
        assert!(
            r.names("lab", &Role::Bridge("companion-1".into()))
                .contains("puzzle/lab/alive/agent/3")
        );
    }

    /// The rules zenoh would apply to subject `cn` for `message` on ingress, by key.
    fn ingress_keys(acl: &serde_json::Value, cn: &str, message: &str) -> BTreeSet<String> {
        let rules = acl["rules"].as_array().unwrap();
        let mut keys = BTreeSet::new();
        for p in acl["policies"].as_array().unwrap() {
            if !p["subjects"].as_array().unwrap().iter().any(|s| s == cn) {
                continue;
            }
            for id in p["rules"].as_array().unwrap() {
                let r = rules.iter().find(|r| &r["id"] == id).unwrap();
                let has = |f: &str, v: &str| r[f].as_array().unwrap().iter().any(|x| x == v);
                if has("messages", message) && has("flows", "ingress") {
                    for k in r["key_exprs"].as_array().unwrap() {
                        keys.insert(k.as_str().unwrap().to_string());
                    }
                }
            }
        }
        keys
    }

    #[test]
    fn the_access_control_lets_each_name_put_only_its_keys() {
        let r = mesh4();
        let acl = access_control("lab", &r, &Role::Bridge("base".into()));
        assert_eq!(acl["default_permission"], "deny");
        let agent2 = ingress_keys(&acl, "agent-2", "put");
        assert!(agent2.contains("puzzle/lab/agent/2/command"));
        assert!(agent2.contains("puzzle/lab/stop"));
        assert!(!agent2.contains("puzzle/lab/agent/3/command"));
        let world = ingress_keys(&acl, "world", "put");
        assert!(world.contains("puzzle/lab/world/poses"));
        assert!(!ingress_keys(&acl, "agent-3", "put").contains("puzzle/lab/world/poses"));
        let companion = ingress_keys(&acl, "bridge-companion-1", "put");
        assert!(companion.contains("puzzle/lab/agent/3/command"));
        assert!(!companion.contains("puzzle/lab/agent/1/command"));
        assert!(
            ingress_keys(&acl, "agent-2", "liveliness_token").contains("puzzle/lab/alive/agent/2")
        );
        assert!(
            !ingress_keys(&acl, "agent-2", "liveliness_token")
                .contains("puzzle/lab/alive/coordinator")
        );
        // A name the roster lacks is no subject at all: the default (deny) applies to it.
        assert!(ingress_keys(&acl, "agent-9", "put").is_empty());
        assert!(ingress_keys(&acl, "agent-9", "declare_subscriber").is_empty());
        // Everyone may read.
        assert!(ingress_keys(&acl, "observer", "declare_subscriber").contains("**"));
    }

    #[test]
    fn zenoh_accepts_the_generated_access_control() {
        let r = mesh4();
        for own in r.roles() {
            let mut c = zenoh::Config::default();
            let acl = access_control("lab", &r, &own).to_string();
            c.insert_json5("access_control", &acl)
                .unwrap_or_else(|e| panic!("{own}: {e}"));
        }
    }

    #[test]
    fn rosters_are_checked() {
        assert!(mesh4().check().is_ok());
        let mut r = mesh4();
        r.hosts.insert("c2".into(), vec!["agent-9".into()]);
        assert!(r.check().unwrap_err().contains("no robot 9"));
        let mut r = mesh4();
        r.hosts.insert("c2".into(), vec!["bridge-base".into()]);
        assert!(r.check().is_err());
        let mut r = mesh4();
        r.hosts.insert("a b".into(), vec![]);
        assert!(r.check().is_err());
        assert!(Roster::default().check().is_err());
        let text = toml::to_string(&mesh4()).unwrap();
        assert_eq!(toml::from_str::<Roster>(&text).unwrap(), mesh4());
    }

    #[test]
    fn decisions_parse_from_zenoh_s_lines() {
        let d = parse_decision(
            "a1b2 on CertCommonName(agent-2)+a1b2 is unauthorized to Put (ingress) on puzzle/lab/agent/3/command",
        )
        .unwrap();
        assert_eq!(d.zid, "a1b2");
        assert_eq!(d.subject.as_deref(), Some("CertCommonName(agent-2)+a1b2"));
        assert_eq!(d.what, "Put (ingress)");
        assert_eq!(d.key, "puzzle/lab/agent/3/command");
        assert!(!d.allowed && !d.cached);
        let cached = parse_decision(
            "Using cached result: a1b2 is unauthorized to Put (ingress) on puzzle/lab/x",
        )
        .unwrap();
        assert_eq!((cached.zid.as_str(), cached.subject), ("a1b2", None));
        assert!(cached.cached && !cached.allowed);
        let allowed = parse_decision("a1b2 on s is authorized to Put (ingress) on k").unwrap();
        assert!(allowed.allowed);
        assert!(parse_decision("ACL (ingress): caching permissions for `k` ...").is_none());
    }

    #[test]
    fn filling_a_cache_is_no_denial_but_a_cached_one_is() {
        let w = AclWatch::default();
        let before = refusals().denied;
        w.line("ACL (ingress): caching permissions for `puzzle/t/agent/3/command` ...");
        w.line("z on s is unauthorized to Put (ingress) on puzzle/t/agent/3/command");
        w.line("z on s is authorized to Declare Liveliness Subscriber (ingress) on puzzle/t/agent/3/command");
        // No other test of this binary counts (none installs the layer).
        let filled = refusals().denied;
        w.line(
            "Using cached result: z is unauthorized to Put (ingress) on puzzle/t/agent/3/command",
        );
        w.line(
            "Using cached result: z is unauthorized to Put (egress) on puzzle/t/agent/3/command",
        );
        let after = refusals().denied;
        assert_eq!((filled, after), (before, before + 1));
        assert!(!FILLING.get());
    }
}
