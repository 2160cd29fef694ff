//! `puzzle-agent`: one agent process on its own, for a robot's companion computer. The same
//! process as `puzzle agent` (the same loop, messages and exit codes: 0 the sequence was done,
//! 1 not done or the world stopped, 2 bad input), in a binary without the simulator, the
//! planner, pictures or experiments.

use clap::{Parser, ValueEnum};
use puzzle_process::{Failure, TlsOptions, TransportKind, TransportOptions};
use puzzle_shared::Scenario;
use puzzle_transport::secure::Role;
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "puzzle-agent",
    version,
    about = "PuzzleSwarm: the agent process of one robot (the control of one robot)"
)]
struct Args {
    /// Scenario file (TOML); every process of a swarm reads the same one.
    scenario: PathBuf,
    /// The robot this agent drives (its id in the scenario).
    #[arg(long)]
    id: u32,
    /// iceoryx2 (shared memory, this host) or zenoh (TCP, across hosts).
    #[arg(long, value_enum, default_value_t = Transport::Iceoryx2)]
    transport: Transport,
    /// Name of the swarm; processes of different swarms ignore each other.
    #[arg(long, default_value = "default")]
    swarm: String,
    /// zenoh: endpoints to listen on, e.g. tcp/0.0.0.0:7447.
    #[arg(long)]
    listen: Vec<String>,
    /// zenoh: endpoints to connect to.
    #[arg(long)]
    connect: Vec<String>,
    /// zenoh: find peers by multicast scouting as well (off: explicit endpoints only).
    #[arg(long)]
    multicast: bool,
    /// zenoh over TLS: the swarm's certificate directory (ca.pem, swarm.toml and this robot's
    /// agent-ID.pem and agent-ID.key); every endpoint is then tls/ADDRESS:PORT.
    #[arg(long, value_name = "DIR")]
    tls: Option<PathBuf>,
    /// Poll for up to this many µs before each receive blocks (0: block at once); for a
    /// companion computer with a core to spare.
    #[arg(long, default_value_t = 0, value_name = "US")]
    spin_us: u64,
    /// The host this agent runs on, as `puzzle status` shows it (a label: letters, digits, -
    /// and _).
    #[arg(long, value_name = "LABEL")]
    host_name: Option<String>,
}

#[derive(ValueEnum, Debug, Clone, Copy)]
enum Transport {
    Iceoryx2,
    Zenoh,
}

fn main() {
    let args = match Args::try_parse() {
        Ok(a) => a,
        Err(e) => {
            // Usage errors are bad input (2); --help and --version are not errors.
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            std::process::exit(code);
        }
    };
    puzzle_process::init_logging("warn,puzzle_agent_process=info,puzzle_transport=info");
    let code = match run(&args) {
        Ok(code) => code,
        Err(f) => {
            eprintln!("error: {}", f.message);
            f.code
        }
    };
    std::process::exit(code);
}

fn run(a: &Args) -> Result<i32, Failure> {
    let s = Scenario::load(&a.scenario)?;
    let transport = TransportOptions {
        kind: match a.transport {
            Transport::Iceoryx2 => TransportKind::Iceoryx2,
            Transport::Zenoh => TransportKind::Zenoh,
        },
        swarm: a.swarm.clone(),
        listen: a.listen.clone(),
        connect: a.connect.clone(),
        multicast: a.multicast,
        tls: a.tls.clone().map(|dir| TlsOptions {
            dir,
            role: Role::Agent(a.id),
        }),
    };
    puzzle_agent_process::agent_process(
        &s,
        &a.scenario.display().to_string(),
        a.id,
        &transport,
        a.spin_us,
        a.host_name.as_deref(),
        &mut std::io::stderr(),
    )
}
