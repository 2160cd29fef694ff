//! One swarm across real network hosts: three Linux network namespaces, each with its own
//! address on a veth link to a switch (a fourth namespace holding a Linux bridge) and its own
//! `/dev/shm` (a private tmpfs in a mount namespace of its own, so iceoryx2 on one host cannot
//! see another host's files). The base host runs the world, the coordinator, agents 1 and 2 and a
//! `puzzle bridge`; the first companion agent 3 and a bridge; the second agent 4 alone, speaking
//! zenoh directly. Namespaces are made and removed by the test (a Drop guard, however it ends);
//! without the rights (not root) the test says why and returns.

use crate::relay::{Impair, Relay};
use crate::util::{Proc, puzzle, scenario_path, shipped, status_robot, stderr, stdout};
use puzzleswarm::record::read::Recording;
use serde_json::Value;
use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Every wait of these tests ends here at the latest; a test that needs longer has hung.
const PATIENCE: Duration = Duration::from_secs(300);

/// The hosts' addresses on the switch, base first; the fourth is the intruder's.
const ADDRESSES: [&str; 4] = ["10.77.0.1", "10.77.0.2", "10.77.0.3", "10.77.0.4"];

/// The hosts' labels, as their agents give them (`--host-name`) and `puzzle status` shows them.
const LABELS: [&str; 3] = ["base", "companion-1", "companion-2"];

/// The intruder's host (with [`Hosts::up`]'s `intruder`).
const INTRUDER: usize = 3;

/// One network host: its namespace, its address, and the process that holds its mount
/// namespace (every process of the host enters that one, so they share one `/dev/shm`).
struct Host {
    ns: String,
    address: &'static str,
    holder: Child,
    holder_pid: u32,
}

/// The hosts of one test and everything started on them, torn down on drop: every process
/// killed and reaped, every host's dead iceoryx2 nodes removed, every namespace (and with it
/// every veth link) deleted.
struct Hosts {
    tag: String,
    swarm: String,
    /// Namespaces made so far (the switch first), deleted in reverse.
    made: Vec<String>,
    hosts: Vec<Host>,
    procs: Vec<(String, Proc)>,
    /// What each process that ended by itself logged, by label.
    ended: Vec<(String, String)>,
    /// The swarm's certificate directory when its zenoh sessions speak TLS.
    tls: Option<std::path::PathBuf>,
}

/// Runs `ip` with `args`; its error output on failure.
fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("ip {args:?}: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

/// The namespaces whose name starts with `tag`.
fn namespaces_of(tag: &str) -> Vec<String> {
    let o = Command::new("ip").args(["netns", "list"]).output();
    o.map(|o| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .filter(|n| n.starts_with(tag))
            .map(str::to_string)
            .collect()
    })
    .unwrap_or_default()
}

impl Hosts {
    /// Three hosts on one switch (and a fourth, the intruder's, with `intruder`), or why they
    /// cannot be made here (the test then returns). `letter` tells the tests of one run apart;
    /// the pid, runs apart.
    fn up(letter: char, intruder: bool) -> Result<Hosts, String> {
        let tag = format!("pz{}{letter}", std::process::id() % 100_000);
        let mut net = Hosts {
            swarm: format!("hosts-{tag}"),
            tag: tag.clone(),
            made: Vec::new(),
            hosts: Vec::new(),
            procs: Vec::new(),
            ended: Vec::new(),
            tls: None,
        };
        let switch = format!("{tag}s");
        // The first namespace decides whether this test has the rights at all.
        ip(&["netns", "add", &switch]).map_err(|e| format!("cannot make namespaces: {e}"))?;
        net.made.push(switch.clone());
        // Past it, a failure is the test's: it panics, and the guard removes what was made.
        let must = |r: Result<(), String>| r.unwrap_or_else(|e| panic!("{e}"));
        must(ip(&["-n", &switch, "link", "add", "br0", "type", "bridge"]));
        must(ip(&["-n", &switch, "link", "set", "br0", "up"]));
        let count = if intruder { 4 } else { 3 };
        for (i, address) in ADDRESSES.iter().enumerate().take(count) {
            let ns = format!("{tag}h{i}");
            must(ip(&["netns", "add", &ns]));
            net.made.push(ns.clone());
            let port = format!("{ns}p");
            must(ip(&[
                "link", "add", &ns, "netns", &ns, "type", "veth", "peer", "name", &port, "netns",
                &switch,
            ]));
            must(ip(&[
                "-n", &switch, "link", "set", &port, "master", "br0", "up",
            ]));
            must(ip(&[
                "-n",
                &ns,
                "addr",
                "add",
                &format!("{address}/24"),
                "dev",
                &ns,
            ]));
            must(ip(&["-n", &ns, "link", "set", &ns, "up"]));
            must(ip(&["-n", &ns, "link", "set", "lo", "up"]));
            // A mount of its own is the other right a host needs.
            let host = Self::hold(&ns, address)?;
            net.hosts.push(host);
        }
        Ok(net)
    }

    /// The process that holds a host's mount namespace with its own tmpfs on `/dev/shm`; it
    /// prints its pid once the mount is there.
    fn hold(ns: &str, address: &'static str) -> Result<Host, String> {
        let mut holder = Command::new("ip")
            .args(["netns", "exec", ns, "unshare", "--mount", "--propagation", "private"])
            .args(["sh", "-c"])
            .arg("mount -t tmpfs -o size=512m,mode=1777 tmpfs /dev/shm && echo $$ && exec sleep 3600")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start unshare: {e}"))?;
        let mut line = String::new();
        let _ = BufReader::new(holder.stdout.take().expect("piped")).read_line(&mut line);
        let Ok(holder_pid) = line.trim().parse::<u32>() else {
            let mut why = String::new();
            if let Some(mut e) = holder.stderr.take() {
                let _ = e.read_to_string(&mut why);
            }
            let _ = holder.kill();
            let _ = holder.wait();
            return Err(format!(
                "cannot give {ns} a /dev/shm of its own: {}",
                why.trim()
            ));
        };
        Ok(Host {
            ns: ns.to_string(),
            address,
            holder,
            holder_pid,
        })
    }

    /// A command run on host `h` (in its network and mount namespaces).
    fn on(&self, h: usize, args: &[String]) -> Command {
        let mut c = Command::new("nsenter");
        c.args([
            "-t",
            &self.hosts[h].holder_pid.to_string(),
            "-m",
            "-n",
            "--",
        ])
        .arg(env!("CARGO_BIN_EXE_puzzle"))
        .args(args);
        c
    }

    /// Starts `puzzle args…` on host `h`, its output read as it comes.
    fn start(&mut self, h: usize, label: &str, args: &[String]) {
        let p = Proc::start(self.on(h, args));
        self.procs.push((label.to_string(), p));
    }

    fn take(&mut self, label: &str) -> Proc {
        let k = self
            .procs
            .iter()
            .position(|(l, _)| l == label)
            .unwrap_or_else(|| panic!("no process {label}"));
        self.procs.remove(k).1
    }

    /// Host `h`'s address and `port` as a zenoh endpoint (tls/ with certificates).
    fn locator(&self, h: usize, port: u16) -> String {
        let scheme = if self.tls.is_some() { "tls" } else { "tcp" };
        format!("{scheme}/{}:{port}", self.hosts[h].address)
    }

    fn endpoint(&self, h: usize) -> String {
        self.locator(h, 7447)
    }

    /// `--tls DIR` when the swarm has certificates, and a bridge's `--host-name`.
    fn tls_flags(&self, bridge_of: Option<usize>) -> Vec<String> {
        let Some(dir) = &self.tls else {
            return Vec::new();
        };
        let mut f = vec!["--tls".to_string(), dir.display().to_string()];
        if let Some(h) = bridge_of {
            f.extend(["--host-name".to_string(), LABELS[h].to_string()]);
        }
        f
    }

    /// The whole swarm: bridges on the base and the first companion, then the world (with
    /// `world_flags`), the coordinator and the agents.
    fn start_swarm(&mut self, world_flags: &[&str]) {
        let agent4 = self.zenoh_flags(2, 7447);
        self.start_swarm_with(world_flags, &[], agent4);
    }

    /// [`Hosts::start_swarm`] with more endpoints for the base bridge to listen on and agent
    /// 4's zenoh flags.
    fn start_swarm_with(
        &mut self,
        world_flags: &[&str],
        base_listen: &[String],
        agent4: Vec<String>,
    ) {
        let scenario = scenario_path("mesh4").display().to_string();
        let swarm = ["--swarm".to_string(), self.swarm.clone()];
        let args = |v: &[&str]| -> Vec<String> {
            let mut a: Vec<String> = v.iter().map(|s| s.to_string()).collect();
            a.extend(swarm.iter().cloned());
            a
        };
        let (base, companion) = (self.endpoint(0), self.endpoint(1));
        let mut bridge = args(&["bridge", "--listen", &base, "--json"]);
        for l in base_listen {
            bridge.extend(["--listen".to_string(), l.clone()]);
        }
        bridge.extend(self.tls_flags(Some(0)));
        self.start(0, "bridge 0", &bridge);
        let mut bridge = args(&[
            "bridge",
            "--listen",
            &companion,
            "--connect",
            &base,
            "--json",
        ]);
        bridge.extend(self.tls_flags(Some(1)));
        self.start(1, "bridge 1", &bridge);
        let mut world = args(&["world", &scenario, "--json"]);
        world.extend(world_flags.iter().map(|s| s.to_string()));
        self.start(0, "world", &world);
        self.start(0, "coordinator", &args(&["coordinator", &scenario]));
        for (host, id) in [(0, "1"), (0, "2"), (1, "3")] {
            let agent = ["agent", &scenario, "--id", id, "--host-name", LABELS[host]];
            self.start(host, &format!("agent {id}"), &args(&agent));
        }
        let mut agent = args(&["agent", &scenario, "--id", "4", "--host-name", LABELS[2]]);
        agent.extend(agent4);
        self.start(2, "agent 4", &agent);
    }

    /// How a process on host `h` without iceoryx2 joins: zenoh, listening on its own address
    /// (port 0: any free one) and connecting to the base host's bridge.
    fn zenoh_flags(&self, h: usize, port: u16) -> Vec<String> {
        ["--transport", "zenoh", "--listen"]
            .iter()
            .map(|s| s.to_string())
            .chain([self.locator(h, port), "--connect".into(), self.endpoint(0)])
            .chain(self.tls_flags(None))
            .collect()
    }

    /// `puzzle status --json` run on host `h` (with `extra` flags) until `want` holds of it, or
    /// what the last one said when no coordinator answered three times running (the swarm
    /// ended first; one miss can be a loaded machine).
    fn status_until(
        &self,
        h: usize,
        extra: &[String],
        want: impl Fn(&Value) -> bool,
    ) -> Result<Value, String> {
        let mut args = vec![
            "status".to_string(),
            "--json".into(),
            "--wait".into(),
            "5".into(),
        ];
        args.extend(["--swarm".to_string(), self.swarm.clone()]);
        args.extend(extra.iter().cloned());
        let start = Instant::now();
        let (mut last, mut misses) = (String::new(), 0);
        while start.elapsed() < PATIENCE {
            let o = self
                .on(h, &args)
                .stdin(Stdio::null())
                .output()
                .expect("status runs");
            if o.status.code() != Some(0) {
                misses += 1;
                if misses == 3 {
                    return Err(format!("{last}; then: {}", stderr(&o)));
                }
                continue;
            }
            misses = 0;
            let v: Value = serde_json::from_str(stdout(&o).trim()).expect("status prints JSON");
            if want(&v) {
                return Ok(v);
            }
            last = v.to_string();
            std::thread::sleep(Duration::from_millis(200));
        }
        Err(format!("not within {PATIENCE:?}: {last}"))
    }

    /// Takes host `h`'s link down: no goodbye goes over the wire, only zenoh's lease can tell.
    fn cut(&self, h: usize) {
        let ns = &self.hosts[h].ns;
        ip(&["-n", ns, "link", "set", ns, "down"]).unwrap_or_else(|e| panic!("{e}"));
    }

    /// Brings host `h`'s link back up after [`Hosts::cut`]: its zenoh sessions find the others
    /// again by their connect retry, as after a cable plugged back in.
    fn heal(&self, h: usize) {
        let ns = &self.hosts[h].ns;
        ip(&["-n", ns, "link", "set", ns, "up"]).unwrap_or_else(|e| panic!("{e}"));
    }

    /// The world's JSON report once it ends (it must end with exit 0: formed).
    fn world_report(&mut self) -> Value {
        let o = self.take("world").output("world", PATIENCE);
        if o.status.code() != Some(0) {
            panic!(
                "the world ended with {}: {}\n{}",
                o.status,
                stderr(&o),
                self.postmortem()
            );
        }
        serde_json::from_str(stdout(&o).trim()).expect("the world prints one JSON object")
    }

    /// Which of the other processes had already ended, how, and the end of what each logged: a
    /// failed run then names the process that went first (a bridge that died takes every
    /// name of the hosts beyond it with it).
    fn postmortem(&mut self) -> String {
        // Every state is read before any process is killed: the rest may end because one did.
        let mut lines = Vec::new();
        for (label, p) in &mut self.procs {
            let state = match p.child.try_wait() {
                Ok(Some(status)) => format!("had ended: {status}"),
                Ok(None) => "still running".to_string(),
                Err(e) => format!("unknown: {e}"),
            };
            lines.push(format!("{label}: {state}"));
        }
        let ended: Vec<String> = std::mem::take(&mut self.procs)
            .into_iter()
            .map(|(label, mut p)| {
                let _ = p.child.kill();
                let o = p.output(&label, PATIENCE);
                let log = stderr(&o);
                let lines: Vec<&str> = log.lines().collect();
                let tail = lines[lines.len().saturating_sub(15)..].join("\n");
                format!("--- {label} ({}), its last lines:\n{tail}", o.status)
            })
            .collect();
        format!("{}\n{}", lines.join("\n"), ended.join("\n"))
    }

    /// Every agent and the coordinator end by themselves once the world has ended.
    fn wait_for_the_rest(&mut self) {
        for label in ["coordinator", "agent 1", "agent 2", "agent 3", "agent 4"] {
            let o = self.take(label).output(label, PATIENCE);
            assert_eq!(o.status.code(), Some(0), "{label}: {}", stderr(&o));
            self.ended.push((label.to_string(), stderr(&o)));
        }
    }

    /// Stops both bridges with SIGTERM and returns what each reported (and, as `log`, what it
    /// logged).
    fn stop_bridges(&mut self) -> Vec<Value> {
        let mut stats = Vec::new();
        for label in ["bridge 0", "bridge 1"] {
            let p = self.take(label);
            let pid = p.child.id().to_string();
            let _ = Command::new("kill").args(["-TERM", &pid]).status();
            let o = p.output(label, PATIENCE);
            assert_eq!(o.status.code(), Some(0), "{label}: {}", stderr(&o));
            let mut s: Value =
                serde_json::from_str(stdout(&o).trim()).expect("the bridge prints JSON");
            // What it logged, for the tests that read it.
            s["log"] = Value::String(stderr(&o));
            stats.push(s);
        }
        stats
    }

    /// Removes the hosts (the guard's teardown, at once) and checks that nothing of them is left.
    fn finish(self) {
        let tag = self.tag.clone();
        drop(self);
        torn_down(&tag);
    }

    /// The swarm's iceoryx2 directory on host `h`, seen from outside its mount namespace.
    fn ice_root(&self, h: usize) -> std::path::PathBuf {
        std::path::PathBuf::from(format!(
            "/proc/{}/root/dev/shm/puzzleswarm-iox2/{}",
            self.hosts[h].holder_pid, self.swarm
        ))
    }

    /// `puzzle clean --swarm` on every host: what dead processes left goes.
    fn clean(&self) -> Vec<String> {
        let args = vec!["clean".to_string(), "--swarm".into(), self.swarm.clone()];
        (0..self.hosts.len())
            .map(|h| match self.on(h, &args).stdin(Stdio::null()).output() {
                Ok(o) => String::from_utf8_lossy(&o.stdout).into_owned(),
                Err(e) => format!("cannot run puzzle clean: {e}"),
            })
            .collect()
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for (_, p) in &mut self.procs {
            let _ = p.child.kill();
            let _ = p.child.wait();
        }
        if !self.hosts.is_empty() {
            let _ = self.clean();
        }
        for h in &mut self.hosts {
            let _ = h.holder.kill();
            let _ = h.holder.wait();
        }
        for ns in self.made.iter().rev() {
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

/// The hosts, or None after saying why this machine cannot make them.
fn hosts_or_skip(letter: char) -> Option<Hosts> {
    hosts_or_skip_with(letter, false)
}

/// The same with the intruder's fourth host when `intruder`.
fn hosts_or_skip_with(letter: char, intruder: bool) -> Option<Hosts> {
    match Hosts::up(letter, intruder) {
        Ok(h) => Some(h),
        Err(why) => {
            eprintln!("skipped: separate network hosts need root (CI runs as root): {why}");
            None
        }
    }
}

fn simulate_final_poses() -> Value {
    let mesh4 = scenario_path("mesh4").display().to_string();
    let o = puzzle(&["simulate", &mesh4, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    serde_json::from_str::<Value>(stdout(&o).trim()).expect("JSON")["final_poses"].clone()
}

/// What the run must leave true once its world has ended: each host's iceoryx2 files stayed on
/// that host, every other process ended by itself, and both bridges forwarded both ways
/// without an echo. Returns what the bridges reported.
fn check_hosts_and_bridges(net: &mut Hosts) -> Vec<Value> {
    // The base host's shared memory is its own: the swarm's iceoryx2 files exist in its
    // namespace, not on the machine's own /dev/shm, and not on the host without iceoryx2.
    assert!(
        net.ice_root(0).join("nodes").is_dir(),
        "the base host's iceoryx2 files"
    );
    let machine = std::path::PathBuf::from(format!("/dev/shm/puzzleswarm-iox2/{}", net.swarm));
    assert!(
        !machine.exists(),
        "iceoryx2 files leaked onto the machine's /dev/shm"
    );
    assert!(
        !net.ice_root(2).exists(),
        "the zenoh-only host has no iceoryx2 files"
    );
    net.wait_for_the_rest();
    let stats = net.stop_bridges();
    for (h, s) in stats.iter().enumerate() {
        for field in ["to_zenoh", "to_ice", "exported", "imported"] {
            assert!(
                s[field].as_u64().unwrap_or(0) > 0,
                "bridge {h}: no {field}: {s}"
            );
        }
        assert_eq!(s["echoes"].as_u64(), Some(0), "bridge {h}: {s}");
    }
    // Each bridge read on iceoryx2 only what another host reads: the base bridge the sights of
    // the agents elsewhere, never its own agents' sights, commands or û (the world and the
    // coordinator are on its host), nor the directive (only the world reads it); the
    // companion's its agent's command, never the sight its own writer publishes.
    let topic = |t: &str| Value::String(format!("puzzle/{}/{t}", net.swarm));
    let read = |h: usize| stats[h]["read"].as_array().cloned().unwrap_or_default();
    for remote in ["agent/3/sight", "agent/4/sight"] {
        assert!(
            read(0).contains(&topic(remote)),
            "base did not read {remote}: {}",
            stats[0]
        );
    }
    for local in [
        "agent/1/command",
        "agent/2/command",
        "agent/1/uhat",
        "agent/2/uhat",
        "agent/1/sight",
        "agent/2/sight",
        "coordinator/directive",
    ] {
        assert!(
            !read(0).contains(&topic(local)),
            "base read {local}: {}",
            stats[0]
        );
    }
    assert!(read(1).contains(&topic("agent/3/command")), "{}", stats[1]);
    assert!(!read(1).contains(&topic("agent/3/sight")), "{}", stats[1]);
    for (h, out) in net.clean().iter().enumerate().take(LABELS.len()) {
        assert!(
            !net.ice_root(h).exists(),
            "host {h} keeps iceoryx2 files: {out}"
        );
    }
    stats
}

fn torn_down(tag: &str) {
    assert_eq!(namespaces_of(tag), Vec::<String>::new(), "namespaces left");
}

#[test]
fn three_hosts_form_mesh4_in_lock_step_as_simulate_does() {
    let Some(mut net) = hosts_or_skip('l') else {
        return;
    };
    net.start_swarm(&["--lockstep"]);
    let v = net.world_report();
    assert_eq!(v["summary"]["formed"], Value::Bool(true), "{v}");
    assert_eq!(v["missed_commands"].as_u64(), Some(0), "lock-step: {v}");
    assert_eq!(v["summary"]["coupling_breaks"].as_u64(), Some(0));
    // Bit for bit what one process computes: the hosts change nothing of the run.
    assert_eq!(v["summary"]["final_poses"], simulate_final_poses());
    for id in ["1", "2", "3", "4"] {
        assert!(
            v["latency_by_robot_us"][id]["samples"].as_u64() > Some(0),
            "robot {id} answered: {v}"
        );
    }
    check_hosts_and_bridges(&mut net);
    net.finish();
}

#[test]
fn three_hosts_form_mesh4_in_real_time() {
    let Some(mut net) = hosts_or_skip('r') else {
        return;
    };
    net.start_swarm(&[]);
    // From the companion with a bridge (iceoryx2) and from the one without (zenoh), the same
    // swarm, each robot on its host.
    let want = [
        ("1", "base"),
        ("2", "base"),
        ("3", "companion-1"),
        ("4", "companion-2"),
    ];
    for (h, extra) in [(1, Vec::new()), (2, net.zenoh_flags(2, 0))] {
        let status = net.status_until(h, &extra, every_host);
        let status =
            status.unwrap_or_else(|e| panic!("no status with every host from host {h}: {e}"));
        let robots = status["robots"].as_array().expect("robots");
        for (robot, (id, label)) in robots.iter().zip(want) {
            assert_eq!(robot["id"].to_string(), id, "{status}");
            assert_eq!(robot["host"], Value::String(label.into()), "{status}");
        }
    }
    let v = net.world_report();
    assert_eq!(v["summary"]["formed"], Value::Bool(true), "{v}");
    assert_eq!(v["clock"], Value::String("real-time".into()), "{v}");
    eprintln!(
        "real time across hosts: latency by robot {} (1, 2: base host; 3: bridged; 4: zenoh)",
        v["latency_by_robot_us"]
    );
    check_hosts_and_bridges(&mut net);
    net.finish();
}

/// The real-time swarm of three hosts with certificates: zenoh over TLS between the hosts (mutual
/// certificates, each role's access control), and `puzzle status` on the zenoh-only companion
/// with the observer's certificate.
#[test]
fn three_hosts_with_certificates_form_mesh4_in_real_time() {
    let Some(mut net) = hosts_or_skip('s') else {
        return;
    };
    let dir = tempfile::tempdir().expect("a temporary directory");
    make_certs(dir.path());
    net.tls = Some(dir.path().to_path_buf());
    net.start_swarm(&[]);
    let status = net
        .status_until(2, &net.zenoh_flags(2, 0), every_host)
        .unwrap_or_else(|e| panic!("no status over TLS with every host from companion-2: {e}"));
    assert_eq!(
        status_robot(&status, 4)["host"],
        Value::String(LABELS[2].into()),
        "{status}"
    );
    assert_eq!(
        status_robot(&status, 3)["host"],
        Value::String(LABELS[1].into()),
        "{status}"
    );
    let v = net.world_report();
    assert_eq!(v["summary"]["formed"], Value::Bool(true), "{v}");
    assert_eq!(v["clock"], Value::String("real-time".into()), "{v}");
    assert_eq!(v["summary"]["coupling_breaks"].as_u64(), Some(0), "{v}");
    eprintln!(
        "real time across hosts over TLS: latency by robot {}, missed commands {} \
         (1, 2: base host; 3: bridged; 4: zenoh)",
        v["latency_by_robot_us"], v["missed_commands"]
    );
    check_hosts_and_bridges(&mut net);
    net.finish();
}

/// Whether a status shows robot `id`'s agent alive.
fn alive(status: &Value, id: u64) -> bool {
    status_robot(status, id)["alive"] == Value::Bool(true)
}

/// Whether a status shows all four robots, each with the host its agent is on.
fn every_host(v: &Value) -> bool {
    let robots = v["robots"].as_array().cloned().unwrap_or_default();
    robots.len() == 4 && robots.iter().all(|r| r["host"].is_string())
}

#[test]
fn a_host_that_vanishes_takes_its_agent_s_liveness_with_it() {
    let Some(mut net) = hosts_or_skip('v') else {
        return;
    };
    net.start_swarm(&[]);
    let all_alive = |v: &Value| (1..=4).all(|id| alive(v, id));
    net.status_until(0, &[], all_alive)
        .unwrap_or_else(|e| panic!("every agent alive on the base host: {e}"));
    net.cut(1);
    // Everywhere, the robot behind the cut link is not alive once the lease has run out; the
    // others are.
    for (h, extra) in [(0, Vec::new()), (2, net.zenoh_flags(2, 0))] {
        let v = net
            .status_until(h, &extra, |v| !alive(v, 3))
            .unwrap_or_else(|e| panic!("robot 3 still alive from host {h}: {e}"));
        for id in [1, 2, 4] {
            assert!(alive(&v, id), "robot {id} from host {h}: {v}");
        }
    }
    net.finish();
}

/// `puzzle certs` for mesh4's hosts into `dir`: the base host's bridge speaks for the world,
/// the coordinator and agents 1 and 2, the first companion's for agent 3.
fn make_certs(dir: &std::path::Path) {
    let d = dir.display().to_string();
    let o = puzzle(&[
        "certs",
        "--out",
        &d,
        "--robots",
        "1-4",
        "--host",
        "base=world,coordinator,1,2",
        "--host",
        "companion-1=3",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

impl Hosts {
    /// `puzzle inject` on the intruder's host, towards the base host's bridge: as `identity`
    /// from certificate directory `tls` (None: plain TCP, no certificate), on `topic`.
    fn inject_args(
        &self,
        tls: Option<(&std::path::Path, &str)>,
        topic: &str,
        extra: &[&str],
    ) -> Vec<String> {
        let scheme = if tls.is_some() { "tls" } else { "tcp" };
        let mut a: Vec<String> = ["inject", "--transport", "zenoh", "--swarm", &self.swarm]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.extend([
            "--listen".into(),
            format!("{scheme}/{}:0", self.hosts[INTRUDER].address),
            "--connect".into(),
            format!("{scheme}/{}:7447", self.hosts[0].address),
            "--topic".into(),
            topic.into(),
        ]);
        if let Some((dir, cn)) = tls {
            a.extend([
                "--tls".into(),
                dir.display().to_string(),
                "--as".into(),
                cn.into(),
            ]);
        }
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    }

    /// What an injector reported once it ended.
    fn injected(&mut self, label: &str) -> Value {
        let o = self.take(label).output(label, PATIENCE);
        assert_eq!(o.status.code(), Some(0), "{label}: {}", stderr(&o));
        serde_json::from_str(stdout(&o).trim()).expect("inject prints JSON")
    }
}

#[test]
fn three_hosts_with_certificates_form_mesh4_in_lock_step_and_refuse_an_intruder() {
    let Some(mut net) = hosts_or_skip_with('t', true) else {
        return;
    };
    let dir = tempfile::tempdir().expect("a temporary directory");
    let (swarm_certs, foreign) = (dir.path().join("swarm"), dir.path().join("foreign"));
    make_certs(&swarm_certs);
    // Another CA's certificates, with the same names: a name alone is not trust.
    make_certs(&foreign);
    net.tls = Some(swarm_certs.clone());
    let long = PATIENCE.as_millis().to_string();
    // Holding agent 2's certificate: commands for robot 3 on robot 3's topic (zenoh's access
    // control must stop them), robot 3's commands on its own topic (the world must drop them),
    // and garbage on its own topic (the codec must refuse it). Each follows the frames' ticks.
    let agent2 = Some((swarm_certs.as_path(), "agent-2"));
    for (label, topic, extra) in [
        ("robot 3's topic", "agent/3/command", vec!["--robot", "3"]),
        (
            "robot 3 on 2's topic",
            "agent/2/command",
            vec!["--robot", "3"],
        ),
        (
            "garbage",
            "agent/2/command",
            vec!["--robot", "2", "--garbage"],
        ),
    ] {
        let mut extra = extra;
        extra.extend(["--for-ms", long.as_str()]);
        let args = net.inject_args(agent2, topic, &extra);
        net.start(INTRUDER, label, &args);
    }
    net.start_swarm(&["--lockstep"]);
    // Without a certificate, and with one of another CA: no link, so no frame is ever seen.
    let strangers = [
        (
            "plain TCP",
            net.inject_args(
                None,
                "agent/3/command",
                &["--robot", "3", "--for-ms", "3000"],
            ),
        ),
        (
            "foreign CA",
            net.inject_args(
                Some((foreign.as_path(), "agent-2")),
                "agent/3/command",
                &["--robot", "3", "--for-ms", "3000"],
            ),
        ),
    ];
    for (label, args) in strangers {
        net.start(INTRUDER, label, &args);
        let v = net.injected(label);
        assert_eq!(v["frames"].as_u64(), Some(0), "{label} saw the swarm: {v}");
    }
    let v = net.world_report();
    assert_eq!(v["summary"]["formed"], Value::Bool(true), "{v}");
    assert_eq!(v["missed_commands"].as_u64(), Some(0), "lock-step: {v}");
    // Bit for bit what one process computes: nothing the intruder sent moved a robot.
    assert_eq!(v["summary"]["final_poses"], simulate_final_poses(), "{v}");
    assert!(
        v["dropped"]["garbage"].as_u64() > Some(0),
        "garbage counted: {v}"
    );
    assert!(
        v["dropped"]["misrouted"].as_u64() > Some(0),
        "robot 3's command on 2's topic: {v}"
    );
    for label in ["robot 3's topic", "robot 3 on 2's topic", "garbage"] {
        let i = net.injected(label);
        // With a certificate of the swarm it reads the frames (reading is open to members)
        // and puts on every tick.
        assert!(
            i["frames"].as_u64() > Some(0) && i["published"].as_u64() > Some(0),
            "{label}: {i}"
        );
    }
    let stats = check_hosts_and_bridges(&mut net);
    let log = stats[0]["log"].as_str().unwrap_or_default().to_string();
    eprintln!("base bridge with an intruder: {}", stats[0]);
    // The denial is logged, naming the peer's certificate and the key.
    let denial = log
        .lines()
        .find(|l| l.contains("access control: peer") && l.contains("agent/3/command"))
        .unwrap_or_else(|| panic!("no denial logged: {log}"));
    assert!(denial.contains("agent-2"), "{denial}");
    assert!(
        stats[0]["denied"].as_u64() > Some(0),
        "access control counted: {}",
        stats[0]
    );
    assert!(
        stats[0]["refused_links"].as_u64() > Some(0),
        "refused links counted: {}",
        stats[0]
    );
    net.finish();
}

/// A robot's pose in a recorded pose frame, and whether the frame marks its agent alive.
fn recorded_pose(json: &[u8], id: u32) -> ([f64; 2], bool) {
    let v: Value = serde_json::from_slice(json).expect("a recorded frame is JSON");
    let r = status_robot(&v, u64::from(id));
    let f = |k: &str| r[k].as_f64().expect("a number");
    ([f("x"), f("y")], r["live"] == Value::Bool(true))
}

/// What the world's recording says of robot `id` around a cut: the tick of its last command
/// before the world stopped hearing from it, then its poses from there until its agent is heard
/// again (robot `id` is cut off somewhere between the ticks of `window`).
struct Silence {
    last_command: u64,
    next_command: u64,
    /// (tick, position, alive) of every frame from `last_command` to `next_command`.
    frames: Vec<(u64, [f64; 2], bool)>,
}

fn silence_of(rec: &Recording, id: u32, window: (u64, u64)) -> Silence {
    use puzzleswarm::record::json::Kind;
    let commands: Vec<u64> = rec
        .ticks
        .iter()
        .filter(|(_, ms)| {
            ms.iter()
                .any(|m| m.kind == Kind::Command && m.robot.map(|r| r.0) == Some(id))
        })
        .map(|(t, _)| *t)
        .collect();
    let last_command = commands
        .iter()
        .copied()
        .filter(|&t| t <= window.1)
        .max()
        .unwrap_or_else(|| panic!("robot {id} never commanded before tick {}", window.1));
    assert!(
        last_command >= window.0,
        "robot {id}'s commands stopped at tick {last_command}, before the cut (tick {} or later)",
        window.0
    );
    let next_command = commands
        .iter()
        .copied()
        .find(|&t| t > last_command)
        .unwrap_or_else(|| panic!("robot {id} was never heard again after tick {last_command}"));
    let frames = rec
        .ticks
        .range(last_command..=next_command)
        .filter_map(|(t, ms)| {
            let f = ms.iter().find(|m| m.kind == Kind::PoseFrame)?;
            let (p, alive) = recorded_pose(&f.json, id);
            Some((*t, p, alive))
        })
        .collect();
    Silence {
        last_command,
        next_command,
        frames,
    }
}

/// Ticks the world's command watchdog lets a robot's last command drive it: 100 ms at the
/// scenario's 100 Hz, one more for the tick it came in, one for the frame that shows the step.
const WATCHDOG_TICKS: u64 = 12;

/// Robot `id` stopped within the watchdog after its last command and stood still until its
/// agent was heard again; returns how far it went after its last command, metres.
fn check_stopped(s: &Silence, id: u32, v_max: f64) -> f64 {
    let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let at_last = s.frames.first().expect("the last command's frame").1;
    let stopped_at = s.last_command + WATCHDOG_TICKS;
    let stopped = s
        .frames
        .iter()
        .find(|f| f.0 >= stopped_at)
        .unwrap_or_else(|| panic!("robot {id}: no frame {WATCHDOG_TICKS} ticks after its last"))
        .1;
    let coasted = dist(at_last, stopped);
    // At most 100 ms of its top speed, and a tick of it more.
    assert!(
        coasted <= v_max * 0.11,
        "robot {id} went {coasted} m after its last command (tick {})",
        s.last_command
    );
    for (t, p, _) in s
        .frames
        .iter()
        .filter(|f| f.0 > stopped_at && f.0 < s.next_command)
    {
        assert!(
            dist(*p, stopped) < 1e-6,
            "robot {id} moved at tick {t}, {} ticks after its last command",
            t - s.last_command
        );
    }
    coasted
}

/// The coordinator's tick in a status.
fn tick_of(status: &Value) -> u64 {
    status["tick"]
        .as_u64()
        .unwrap_or_else(|| panic!("no tick in {status}"))
}

fn left_out(status: &Value) -> Vec<u64> {
    let l = status["left_out"].as_array().cloned().unwrap_or_default();
    l.iter().filter_map(Value::as_u64).collect()
}

/// Partition and heal in real time: the second companion's link goes down while its robot
/// drives and comes back once the others have formed the goal without it. The world's
/// recording shows the robot stopped by the command watchdog; the coordinator's status, the
/// reduced goal formed; the world's report, the whole goal formed with nothing restarted.
#[test]
fn a_partition_stops_the_robots_behind_it_the_rest_forms_and_after_the_heal_all_of_it() {
    let Some(mut net) = hosts_or_skip('p') else {
        return;
    };
    let dir = tempfile::tempdir().expect("a temporary directory");
    let record = dir.path().join("partition.mcap");
    net.start_swarm(&["--record", &record.display().to_string()]);
    // The second companion is cut off while its robot 4 still drives to its first pair
    // (mesh4's robot 4 docks in its first 4 s).
    let before = net
        .status_until(0, &[], |v| {
            (1..=4).all(|id| alive(v, id)) && tick_of(v) >= 100
        })
        .unwrap_or_else(|e| panic!("every agent alive: {e}"));
    net.cut(2);
    let cut = Instant::now();
    let just_after = net
        .status_until(0, &[], |_| true)
        .expect("status after the cut");
    // The base host's coordinator plans the goal without robot 4, and robots 1, 2 and 3 form
    // what is left of it.
    let reduced = net
        .status_until(0, &[], |v| {
            !alive(v, 4) && left_out(v) == [4] && v["formed_without_left_out"] == Value::Bool(true)
        })
        .unwrap_or_else(|e| panic!("the goal without robot 4: {e}"));
    let reduced_after = cut.elapsed();
    assert_eq!(reduced["formed"], Value::Bool(false), "{reduced}");
    net.heal(2);
    let healed = Instant::now();
    let back = net
        .status_until(0, &[], |v| {
            (1..=4).all(|id| alive(v, id)) && left_out(v).is_empty()
        })
        .unwrap_or_else(|e| panic!("robot 4 back: {e}"));
    let back_after = healed.elapsed();
    let v = net.world_report();
    let formed_after = healed.elapsed();
    assert_eq!(v["summary"]["formed"], Value::Bool(true), "{v}");
    assert_eq!(v["summary"]["coupling_breaks"].as_u64(), Some(0), "{v}");
    assert_eq!(v["clock"], Value::String("real-time".into()), "{v}");
    let rec = Recording::open(&record).unwrap_or_else(|e| panic!("{}", e.message));
    let s = shipped("mesh4");
    let window = (tick_of(&before), tick_of(&just_after));
    let silence = silence_of(&rec, 4, window);
    // Nothing of its agent reached the world while the link was down.
    assert!(
        silence.next_command > tick_of(&reduced),
        "robot 4 commanded at tick {} during the partition",
        silence.next_command
    );
    let coasted = check_stopped(&silence, 4, s.profile(3).v_max);
    // Robot 4 was driving when its link went down: its stop is the watchdog's doing.
    assert!(coasted > 0.0, "robot 4 stood still at the cut");
    let marked = silence.frames.iter().find(|f| !f.2).map(|f| f.0);
    let marked = marked.unwrap_or_else(|| panic!("robot 4 never marked not alive"));
    eprintln!(
        "partition: status ticks {} before and {} after the cut; robot 4's last command at tick \
         {}, {:.1} mm coasted, marked not alive at tick {marked}, heard again at tick {}; the \
         goal without it formed {:.1} s after the cut (tick {}); after the heal it was alive in \
         {:.1} s (tick {}), the whole goal formed in {:.1} s; missed commands {}",
        window.0,
        window.1,
        silence.last_command,
        coasted * 1e3,
        silence.next_command,
        reduced_after.as_secs_f64(),
        tick_of(&reduced),
        back_after.as_secs_f64(),
        tick_of(&back),
        formed_after.as_secs_f64(),
        v["missed_commands"]
    );
    // Every agent ended with the goal formed (exit 0); the one behind the cut saw the world go,
    // waited for it rather than leave, and saw it again.
    check_hosts_and_bridges(&mut net);
    let log = &net
        .ended
        .iter()
        .find(|(l, _)| l == "agent 4")
        .expect("ended")
        .1;
    let went = log.find("the world is not alive");
    let back = log.find("the world is alive again");
    assert!(went.is_some() && back > went, "agent 4: {log}");
    net.finish();
}

/// A link with 5 ms of delay each way and 1 % loss (whole datagrams) between the zenoh-only
/// companion and the base: agent 4 speaks zenoh over UDP to a relay on its own host, which
/// holds and drops datagrams and passes the rest to the base bridge's UDP endpoint. The swarm
/// forms mesh4 in real time all the same, and the world reports robot 4's missed commands.
/// Loss starts once agent 4 is alive everywhere: zenoh does not send a lost declaration (a
/// subscription, a liveliness token) again over UDP, so a session that lost one at its start
/// would never carry that topic.
#[test]
fn a_link_with_delay_and_loss_still_forms_mesh4_in_real_time_and_its_misses_are_reported() {
    let Some(mut net) = hosts_or_skip('d') else {
        return;
    };
    let base_udp: std::net::SocketAddr = format!("{}:7448", net.hosts[0].address)
        .parse()
        .expect("an address");
    let near: std::net::SocketAddr = "127.0.0.1:7470".parse().expect("an address");
    let impair = Impair {
        delay: Duration::from_millis(5),
        loss: 0.01,
        seed: 7,
    };
    let relay = Relay::start(&net.hosts[2].ns, near, base_udp, impair);
    // Agent 4 listens on its host's loopback only: no peer can reach it but through the relay.
    let agent4 = ["--transport", "zenoh", "--listen", "udp/127.0.0.1:7460"]
        .iter()
        .map(|s| s.to_string())
        .chain(["--connect".to_string(), format!("udp/{near}")])
        .collect();
    net.start_swarm_with(&[], &[format!("udp/{base_udp}")], agent4);
    net.status_until(0, &[], |v| alive(v, 4))
        .unwrap_or_else(|e| panic!("agent 4 never alive through the relay: {e}"));
    relay.lose();
    let v = net.world_report();
    let [out, back] = relay.finish();
    eprintln!(
        "5 ms and 1 % loss: relay out {out:?}, back {back:?}; missed by robot {}; latency by robot {}",
        v["missed_by_robot"], v["latency_by_robot_us"]
    );
    assert_eq!(v["summary"]["formed"], Value::Bool(true), "{v}");
    assert_eq!(v["clock"], Value::String("real-time".into()), "{v}");
    // Both ways went through the relay and lost some.
    for (way, c) in [("out", out), ("back", back)] {
        assert!(c.passed > 100 && c.dropped > 0, "{way}: {c:?}");
    }
    // Robot 4 drove to its slot (from (-0.12, -0.04), scenarios/mesh4.toml) on what came over
    // the link.
    let end = &v["summary"]["final_poses"][3];
    let (x, y) = (end[0].as_f64().expect("x"), end[1].as_f64().expect("y"));
    assert!((x + 0.12).hypot(y + 0.04) > 0.1, "robot 4 never moved: {v}");
    // Two legs of 5 ms lie between a frame and robot 4's command for it.
    let p50 = v["latency_by_robot_us"]["4"]["p50"]
        .as_u64()
        .expect("robot 4's latency");
    assert!(
        p50 >= 10_000,
        "robot 4's commands came sooner than the link allows: {v}"
    );
    let missed = |id: &str| v["missed_by_robot"][id].as_u64().expect("misses by robot");
    assert!(
        missed("4") > 0,
        "the lost and late commands of robot 4 are not counted: {v}"
    );
    assert_eq!(
        v["missed_commands"].as_u64(),
        Some(["1", "2", "3", "4"].iter().map(|id| missed(id)).sum()),
        "{v}"
    );
    net.wait_for_the_rest();
    net.finish();
}
