//! The arguments of `puzzle`: one `Args` struct per subcommand, a `ValueEnum` for every closed
//! set of words. Nothing here runs anything: `main` parses them and hands them to
//! `commands::run_cli`, which turns them into the plain options of the modules that do
//! the work. Exit codes: 0 done (formed; with a behaviour sequence, every step done), 1 not done
//! within the time limit, 2 bad input.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

pub use crate::input::DEFAULT_SCENARIO;

#[derive(Parser, Debug)]
#[command(
    name = "puzzle",
    version,
    about = "PuzzleSwarm: couple a swarm of robots into a goal configuration"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Dry-run Alg. 2: the slot assignment and the goal pairs in execution order.
    Plan(PlanArgs),
    /// Run the closed loop headless in one process until the goal forms or time runs out.
    Simulate(SimulateArgs),
    /// Start a whole local swarm: the world, the coordinator and one agent process per robot.
    Run(RunArgs),
    /// The world process: bodies, pose stream and the lock-step clock.
    World(WorldArgs),
    /// The coordinator process: assignment, pair schedule and the assembly QPs.
    Coordinator(CoordinatorArgs),
    /// One agent process: the control of one robot.
    Agent(AgentArgs),
    /// Ask a running swarm how it is doing (read off the bus from its coordinator).
    Status(StatusArgs),
    /// The bridge of this host: its iceoryx2 processes' topics and liveness to and from the
    /// swarm's zenoh peers on other hosts (one per host).
    Bridge(BridgeArgs),
    /// Emergency stop: the world brakes every robot and ends the run (from any host).
    Stop(StopArgs),
    /// Emulate a hardware file's robots and tracker: the simulated bodies behind the PuzzleBot
    /// firmware's TCP protocol and a NatNet stream, for `world --hardware` without a lab.
    Emulate(EmulateArgs),
    /// Calibrate one real robot's motors (§VI-A): hold a grid of PWM pairs, average (v, ω)
    /// from the tracker and fit k_v, k_ω, M_min and the feasibility polygon's corners.
    Calibrate(CalibrateArgs),
    /// Remove what killed processes left of a swarm's iceoryx2 files on this host (never a live
    /// process's).
    Clean(CleanArgs),
    /// Print a scenario file: a line or mesh goal and seeded random starts (for scale runs).
    Generate(GenerateArgs),
    /// Measure the pose → û → u* → PWM round trip of one tick over each transport.
    Bench(BenchArgs),
    /// Run one of the paper's experiments and write its table and plots.
    #[command(subcommand)]
    Experiment(ExperimentKind),
    /// Print what a recording (`--record FILE.mcap`) holds: the run, its summary, its channels.
    Inspect(InspectArgs),
    /// Re-run a recording's scenario from its start and compare every tick with the recording.
    Replay(ReplayArgs),
    /// Make a swarm's certificate authority and one key and certificate per role (world,
    /// coordinator, observer, each robot's agent, each host's bridge), for zenoh over TLS.
    Certs(CertsArgs),
    /// Put messages on a swarm's topic as a stranger would, with any certificate and no access
    /// control of its own (tests of the swarm's defences).
    #[command(hide = true)]
    Inject(InjectArgs),
}

#[derive(Args, Debug)]
pub struct CertsArgs {
    /// Directory to write the files to (made if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The robots' ids, as the scenario gives them: 1-4, or 1,2,3,4.
    #[arg(long, value_name = "IDS")]
    pub robots: String,
    /// A host with a bridge and the roles that run on it (its bridge may speak for those
    /// only): LABEL=ROLE,…, a role being world, coordinator, observer or a robot id. Once per
    /// host, e.g. --host base=world,coordinator,1,2 --host companion-1=3.
    #[arg(long, value_name = "LABEL=ROLES")]
    pub host: Vec<String>,
    /// Replace the files of an earlier set (every certificate of the old CA stops working).
    #[arg(long)]
    pub force: bool,
}

#[derive(Args, Debug)]
pub struct InjectArgs {
    /// Where to reach the swarm (zenoh; --tls DIR for the certificate directory).
    #[command(flatten)]
    pub transport: TransportArgs,
    /// The common name whose key and certificate to present (from --tls DIR).
    #[arg(long = "as", value_name = "CN")]
    pub identity: Option<String>,
    /// The topic under puzzle/<swarm>/, e.g. agent/3/command.
    #[arg(long)]
    pub topic: String,
    /// Put a command for this robot (full speed, spinning) on every pose frame's tick.
    #[arg(long)]
    pub robot: u32,
    /// Put bytes that are no message instead.
    #[arg(long)]
    pub garbage: bool,
    /// How long to keep putting, ms.
    #[arg(long, default_value_t = 3000)]
    pub for_ms: u64,
}

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// The recording (.mcap).
    pub file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The recording (.mcap).
    pub file: PathBuf,
    /// Stop at this simulated time, seconds (default: the recording's end).
    #[arg(long, value_name = "T")]
    pub until: Option<f64>,
    /// Draw the swarm as replayed up to where the replay stopped (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Write the run as replayed as an animated SVG (plays in a browser, looping).
    #[arg(long, value_name = "FILE.svg")]
    pub animate: Option<PathBuf>,
}

/// What watches a run besides its summary: a recording and a live view.
#[derive(Args, Debug, Clone)]
pub struct ObserveArgs {
    /// Record every message of the swarm (pose frames, directives, û, u*, commands, status) and
    /// Foxglove scene entities to this MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Serve the running swarm to Foxglove over its WebSocket protocol, on this port (8765
    /// without one; `--view=PORT` before a scenario file).
    #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "8765")]
    pub view: Option<u16>,
    /// The address the live view listens on.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1")]
    pub view_address: std::net::IpAddr,
}

#[derive(Subcommand, Debug)]
pub enum ExperimentKind {
    /// Gap crossing (§VII-C, Fig. 7): coupled line and mesh assemblies drive across gaps to a
    /// platform 6 mm higher; writes trials.csv, max_gap.csv and fig7.svg.
    Gap(GapArgs),
    /// Formation at scale: lines, meshes, rings and random polyominoes of 4–256 robots from
    /// crowded random starts, one pilot in eight at random slots; writes runs.csv, table.md and
    /// formation.svg.
    Formation(FormationArgs),
}

#[derive(Args, Debug)]
pub struct FormationArgs {
    /// Goal shapes, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [ShapeArg::Line, ShapeArg::Mesh, ShapeArg::Ring, ShapeArg::Polyomino])]
    pub shapes: Vec<ShapeArg>,
    /// Numbers of robots, comma-separated (a ring takes the perimeter nearest each).
    #[arg(long, value_delimiter = ',', default_value = "4,9,16,36,64,144,256")]
    pub sizes: Vec<usize>,
    /// Seeds per shape and size (seed, seed + 1, …).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// One pilot in this many robots, at random slots (0: no pilots).
    #[arg(long, default_value_t = 8)]
    pub pilot_every: usize,
    /// Simulated seconds allowed per run: this many per robot, at least 300.
    #[arg(long, default_value_t = 8.0)]
    pub seconds_per_robot: f64,
    /// Runs at once (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// The single-pair alignment law (staged, or the paper's eq. 2).
    #[arg(long, value_enum, default_value_t = LawArg::Staged)]
    pub law: LawArg,
    /// Directory for runs.csv, table.md and formation.svg, and every run's scenario in
    /// scenarios/ (created if missing).
    #[arg(long, default_value = "formation-experiment")]
    pub out: PathBuf,
    /// Print the per-size rows as one JSON array instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Only write every case's scenario to OUT/scenarios/ and stop, running none (to run them
    /// elsewhere, e.g. as processes with `puzzle run`).
    #[arg(long)]
    pub scenarios_only: bool,
}

#[derive(Args, Debug)]
pub struct GapArgs {
    /// Seeded trials per configuration and gap (3; 5 with --physics, as the paper).
    #[arg(long)]
    pub trials: Option<u32>,
    /// Run in the physical world (rigid bodies on wheels, breakable couplings); each trial's
    /// maximum gap is found by bisection over the gaps.
    #[arg(long)]
    pub physics: bool,
    /// With --physics: the moment one connection pair holds before its coupling breaks, N·m
    /// (the value fitted in docs/gap-experiment.md when not given).
    #[arg(long)]
    pub hold_moment: Option<f64>,
    /// With --physics: the couplings' play, degrees, the tilt a pair allows about either
    /// horizontal axis before the knobs bear (the value fitted in docs/gap-experiment.md when
    /// not given).
    #[arg(long)]
    pub play_deg: Option<f64>,
    /// With --physics: solver iterations a substep (16 when not given; more converge a loaded
    /// chain of couplings closer to its play, docs/gap-experiment.md).
    #[arg(long)]
    pub solver_iterations: Option<usize>,
    /// Seed of the sweep (every trial's noise seed derives from it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Directory for the CSV files and the figure (created if missing).
    #[arg(long, default_value = "gap-experiment")]
    pub out: PathBuf,
    /// Numbers of robots, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,6,8,9")]
    pub robots: Vec<usize>,
    /// Layouts, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [LayoutArg::Line, LayoutArg::Mesh])]
    pub layouts: Vec<LayoutArg>,
    /// Pilot placements, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [PilotsArg::None, PilotsArg::Front, PilotsArg::Back, PilotsArg::Both])]
    pub pilots: Vec<PilotsArg>,
    /// Gap lengths, millimetres: MIN:MAX:STEP.
    #[arg(long, default_value = "10:105:5")]
    pub gaps_mm: String,
    /// Print the maximum-gap table as one JSON array instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// all, memory (two threads), iceoryx2 or zenoh (two processes on loopback).
    #[arg(long, value_enum, default_value_t = BenchTransportArg::All)]
    pub transport: BenchTransportArg,
    /// Robots in the pose frame (its size).
    #[arg(long, default_value_t = 4)]
    pub robots: usize,
    /// Timed round trips per transport.
    #[arg(long, default_value_t = 10_000)]
    pub round_trips: u64,
    /// Print one JSON array instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Poll for up to this many µs before each receive blocks, on both sides (0: block at once).
    /// Saves the kernel's wake-up of a blocked process at the price of a busy core.
    #[arg(long, default_value_t = 0)]
    pub spin_us: u64,
    /// Be the agent side of the benchmark (the benchmark starts it itself).
    #[arg(long, hide = true)]
    pub agent_side: bool,
    #[arg(long, hide = true, default_value = "bench")]
    pub swarm: String,
    #[arg(long, hide = true)]
    pub connect: Vec<String>,
}

#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Goal layout.
    #[arg(long, value_enum, default_value_t = LayoutArg::Mesh)]
    pub layout: LayoutArg,
    /// Mesh rows (across the heading).
    #[arg(long, default_value_t = 2)]
    pub rows: usize,
    /// Mesh columns (along the heading); for a line, its length.
    #[arg(long, default_value_t = 2)]
    pub cols: usize,
    /// How many of the robots are pilots (the first ones).
    #[arg(long, default_value_t = 1)]
    pub pilots: usize,
    /// Seed of the start poses and of the actuation noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulated seconds before the run gives up (default: 60 s per robot, at least 300 s).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Control rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
}

/// How a process reaches the others.
#[derive(Args, Debug, Clone)]
pub struct TransportArgs {
    /// iceoryx2 (shared memory, this host) or zenoh (TCP, across hosts).
    #[arg(long, value_enum, default_value_t = TransportArg::Iceoryx2)]
    pub transport: TransportArg,
    /// Name of the swarm; processes of different swarms ignore each other.
    #[arg(long, default_value = "default")]
    pub swarm: String,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Where a zenoh session listens and connects.
#[derive(Args, Debug, Clone)]
pub struct ZenohArgs {
    /// zenoh: endpoints to listen on, e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    pub listen: Vec<String>,
    /// zenoh: endpoints to connect to.
    #[arg(long)]
    pub connect: Vec<String>,
    /// zenoh: find peers by multicast scouting as well (off: explicit endpoints only).
    #[arg(long)]
    pub multicast: bool,
    /// zenoh over TLS with mutual certificates and access control: the swarm's certificate
    /// directory (`puzzle certs`; this process's role's key and certificate, ca.pem and
    /// swarm.toml). Every endpoint is then tls/ADDRESS:PORT.
    #[arg(long, value_name = "DIR")]
    pub tls: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ProcessArgs {
    #[command(flatten)]
    pub scenario: ScenarioArg,
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Poll for up to this many µs before each receive blocks (0: block at once). For a process
    /// with a core of its own, such as an agent on its robot's companion computer: it saves the
    /// kernel's wake-up on every message. Not for a host that runs many agents.
    #[arg(long, default_value_t = 0, value_name = "US")]
    pub spin_us: u64,
}

#[derive(Args, Debug)]
pub struct CoordinatorArgs {
    #[command(flatten)]
    pub process: ProcessArgs,
    /// Keep every pair that stalled (and was re-planned) in this file, as the JSON array of
    /// `simulate --json`'s `stalls`, written again at each new stall.
    #[arg(long, value_name = "FILE.json")]
    pub stalls: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct WorldArgs {
    #[command(flatten)]
    pub process: ProcessArgs,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write a picture of the trajectories (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Step only when every live agent has answered (deterministic, faster than real time)
    /// instead of on the wall clock at the scenario's control rate.
    #[arg(long, conflicts_with = "hardware")]
    pub lockstep: bool,
    #[command(flatten)]
    pub observe: ObserveArgs,
    /// Drive real robots instead of simulated bodies: the hardware file names the pose
    /// source and each robot's link (README, "Real robots").
    #[arg(long, value_name = "HW.toml")]
    pub hardware: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct StopArgs {
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Send the stop every 10 ms for this long, ms.
    #[arg(long, default_value_t = 500)]
    pub for_ms: u64,
}

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// The hardware file: its tracker, its base station and the robot's entry.
    #[arg(value_name = "HW.toml")]
    pub hardware: PathBuf,
    /// The robot's id in the hardware file.
    #[arg(long, value_name = "ID")]
    pub robot: u32,
    /// How long each PWM pair is held, s (its first 30 % is left out as the transient).
    #[arg(long, default_value_t = 4.0, value_name = "SECONDS")]
    pub hold: f64,
    /// How long the robot is braked between holds, s.
    #[arg(long, default_value_t = 1.0, value_name = "SECONDS")]
    pub brake: f64,
    /// PWM levels, comma-separated: every pair (left, right) of them but (0, 0) is held, each
    /// followed by its mirror (−left, −right), which drives the robot back.
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        default_value = "0,40,70,100,130,160",
        value_name = "PWM,…"
    )]
    pub grid: Vec<i32>,
    /// How long to wait for the robot to connect and be tracked, s.
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
    pub patience: f64,
}

#[derive(Args, Debug)]
pub struct EmulateArgs {
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// The hardware file whose robots and tracker to emulate.
    #[arg(long, value_name = "HW.toml")]
    pub hardware: PathBuf,
    /// Where `puzzle stop` is watched for (to mark it in the timeline).
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Write the timeline (JSON lines, µs of the emulator's clock): every PWM each robot
    /// applied, staged losses, stops seen.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// One-way Wi-Fi delay, ms.
    #[arg(long, default_value_t = 3.0)]
    pub delay_ms: f64,
    /// Half-width of the delay's uniform jitter, ms.
    #[arg(long, default_value_t = 2.0)]
    pub jitter_ms: f64,
    /// Standard deviation of the tracker's position noise, mm.
    #[arg(long, default_value_t = 0.3)]
    pub noise_mm: f64,
    /// Standard deviation of the tracker's heading noise, degrees.
    #[arg(long, default_value_t = 0.1)]
    pub noise_deg: f64,
    /// Chance that a body is missing from a tracker frame.
    #[arg(long, default_value_t = 0.01)]
    pub dropout: f64,
    /// The tracker loses robot ID from FROM seconds (until UNTIL): ID@FROM or ID@FROM-UNTIL.
    #[arg(long, value_name = "ID@FROM[-UNTIL]")]
    pub lose: Vec<String>,
    /// Seed of the delays, the noise and the dropouts.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many seconds (default: on SIGINT or SIGTERM).
    #[arg(long)]
    pub seconds: Option<f64>,
}

#[derive(Args, Debug)]
pub struct StatusArgs {
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// How long to wait for the coordinator's status, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub wait: f64,
}

#[derive(Args, Debug)]
pub struct BridgeArgs {
    /// Name of the swarm whose topics and liveness it forwards.
    #[arg(long, default_value = "default")]
    pub swarm: String,
    /// Its zenoh session: listen on this host's address (the other hosts connect to it) and
    /// connect to another host's bridge.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// This host's label in the swarm's roster (`puzzle certs --host LABEL=…`): with --tls, the
    /// bridge presents the certificate bridge-LABEL and may speak for that host's roles only.
    #[arg(long, value_name = "LABEL")]
    pub host_name: Option<String>,
    /// How often it lists this host's topics and liveness names, ms.
    #[arg(long, default_value_t = 50, value_name = "MS")]
    pub discovery_ms: u64,
    /// On SIGINT or SIGTERM, print what it forwarded as one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct CleanArgs {
    /// The swarm to clean (default: every swarm with files on this host).
    #[arg(long)]
    pub swarm: Option<String>,
}

#[derive(Args, Debug)]
pub struct AgentArgs {
    #[command(flatten)]
    pub process: ProcessArgs,
    /// The robot this agent drives (its id in the scenario).
    #[arg(long)]
    pub id: u32,
    /// The host this agent runs on, as `puzzle status` shows it (a label: letters, digits, -
    /// and _).
    #[arg(long, value_name = "LABEL")]
    pub host_name: Option<String>,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// iceoryx2 (shared memory) or zenoh (over loopback).
    #[arg(long, value_enum, default_value_t = TransportArg::Iceoryx2)]
    pub transport: TransportArg,
    /// Print one JSON object instead of progress and a summary.
    #[arg(long)]
    pub json: bool,
    /// Write the picture of the trajectories here (.svg or .png; default puzzle-run.svg in the
    /// system's temporary directory).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Do not write a picture.
    #[arg(long, conflicts_with = "plot")]
    pub no_plot: bool,
    /// Lock-step instead of real time: deterministic (the same result as `simulate`) and
    /// faster than real time.
    #[arg(long)]
    pub lockstep: bool,
    /// Name of the swarm (default: run<pid>).
    #[arg(long)]
    pub swarm: Option<String>,
    /// Replace the start poses with seeded random ones, as `simulate --random-starts` does.
    #[arg(long, value_name = "SEED", conflicts_with = "hardware")]
    pub random_starts: Option<u64>,
    /// The world process records and serves the view.
    #[command(flatten)]
    pub observe: ObserveArgs,
    /// The world drives real robots (or their emulators) named in this hardware file.
    #[arg(long, value_name = "HW.toml", conflicts_with = "lockstep")]
    pub hardware: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ScenarioArg {
    /// Scenario file (TOML). Without one, the built-in 2×2 mesh of four robots.
    pub scenario: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// Print one JSON object instead of progress and a summary.
    #[arg(long)]
    pub json: bool,
    /// Write a picture of the trajectories (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Replace the start poses with seeded random ones (0.6 m square, 0.2 m apart, any heading).
    #[arg(long, value_name = "SEED")]
    pub random_starts: Option<u64>,
    /// Override the scenario's alignment law.
    #[arg(long, value_enum)]
    pub law: Option<LawArg>,
    #[command(flatten)]
    pub observe: ObserveArgs,
}

/// How the processes of a swarm reach each other.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransportArg {
    /// Shared memory, this host.
    Iceoryx2,
    /// TCP, across hosts.
    Zenoh,
}

/// The transports `bench` measures.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchTransportArg {
    All,
    Memory,
    Iceoryx2,
    Zenoh,
}

/// The single-pair alignment law.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum LawArg {
    /// The staged docking law (the default).
    Staged,
    /// The paper's eq. 2.
    Paper,
}

/// A goal layout of `generate` and `experiment gap`.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayoutArg {
    Line,
    Mesh,
}

/// A goal shape of `experiment formation`.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShapeArg {
    Line,
    Mesh,
    Ring,
    Polyomino,
}

/// Where the pilots of `experiment gap` go.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PilotsArg {
    None,
    Front,
    Back,
    Both,
}
