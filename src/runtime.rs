//! The runtime loops of the separate processes — world, coordinator, agent — over any
//! [`Transport`]. Each loop is the only code of its process that touches the transport and the
//! clock; the tick's work is done by [`crate::roles`], exactly as in the in-process closed loop.
//!
//! Protocol, tick k:
//! 1. world → coordinator: `PoseFrame(k)` (poses, which agents are alive, the mode of time);
//! 2. coordinator → agents and world: `Directive(k)` (the frame's poses and mode of time, tasks,
//!    assemblies, C_conn, formed, robots left out) — an agent needs nothing else to act;
//! 3. each agent → coordinator and followers: `UHat(k)` (a follower first waits for its leader's);
//! 4. coordinator → each member of an assembly: `UStar(k)` (its u* of the assembly's QP);
//! 5. each agent → world: `Command(k)` (wheel PWM).
//!
//! Modes of time (the world chooses; frames and directives say which):
//! - **lock-step**: the world steps once it has the command of every live agent (one missing
//!   after the timeout counts as a miss and drives zero PWM) and holds its clock while no
//!   coordinator is alive. Deterministic: the same scenario gives `simulate`'s result bit for bit.
//!   The world re-sends the tick's frame while it waits and the coordinator re-sends the tick's
//!   directive (then, and while û are missing); whoever sees its tick's message again re-sends
//!   its own, so a message lost while subscriptions were still being discovered costs a retry,
//!   not a deadlock.
//! - **real-time**: the world steps every control period on the wall clock with the commands that
//!   came for the tick. A robot whose newest command is older than `stale_after` gets zero PWM
//!   (the firmware's command watchdog): with the coordinator gone, agents get no directive and
//!   send nothing, so every robot stops. A newer frame (coordinator) or directive (agent)
//!   pre-empts whatever was still awaited.
//!
//! Messages of other ticks or undecodable are dropped and counted; a frame or directive of
//! another scenario (hash) stops the process with [`LoopError::ForeignScenario`].

use crate::roles::{AgentRole, CoordinatorRole, WorldRole, assembly_members};
use crate::sim::Summary;
use puzzle_coordinator::{Outcome, StepReport};
use puzzle_shared::Step;
use puzzle_shared::{Pose, RobotKind, Scenario, Task};
use puzzle_transport::codec::{Header, Message, RobotStatus, decode, encode};
use puzzle_transport::{Transport, TransportError, names};
use puzzle_world::Pwm;
use std::time::{Duration, Instant};

/// A stable hash of a scenario, carried in frames and directives: processes started on different
/// scenario files refuse each other's messages (FNV-1a over its canonical JSON).
pub fn scenario_hash(s: &Scenario) -> u64 {
    let text = serde_json::to_string(s).expect("a scenario serialises");
    text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Why a process loop stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Another process of the swarm runs a different scenario.
    #[error(
        "the swarm runs another scenario (its hash {theirs:016x}, this process's {ours:016x}): \
         start every process of a swarm on the same scenario file"
    )]
    ForeignScenario { ours: u64, theirs: u64 },
    /// The scenario cannot be planned.
    #[error("{0}")]
    Plan(String),
}

/// Counters of what a loop dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Dropped {
    /// Undecodable bytes (including non-finite numbers).
    pub garbage: u64,
    /// Messages of another tick (late duplicates, or stale after a restart).
    pub stale: u64,
    /// Messages about a robot the scenario lacks.
    pub foreign: u64,
}

/// How the world's clock runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    /// Tick k → k+1 once every live agent has answered tick k.
    LockStep,
    /// One tick per control period on the wall clock.
    RealTime,
}

/// Settings shared by the loops.
#[derive(Debug, Clone)]
pub struct LoopSettings {
    pub swarm: String,
    /// The world's mode of time (the other processes follow the frames).
    pub clock: Clock,
    /// How long a lock-step wait lasts before it counts as a miss.
    pub tick_timeout: Duration,
    /// How long each receive polls before it blocks (zero: blocks at once; see
    /// `Transport::recv_spinning`).
    pub spin: Duration,
    /// How often a waiting lock-step process re-sends its last message.
    pub resend_every: Duration,
    /// How long an agent or the coordinator waits for the world's first frame, and the world
    /// for a coordinator when none is alive.
    pub startup_patience: Duration,
    /// How long the world waits at the start for the missing processes while none of them
    /// appears (every arrival restarts the wait): then it starts with whoever came.
    pub quorum_patience: Duration,
    /// Real time: a command older than this no longer drives its robot (the world stops it).
    pub stale_after: Duration,
    /// How often the coordinator publishes the swarm's status.
    pub status_every: Duration,
}

/// Lock-step ticks that wait up to [`WARM_UP_TIMEOUT`] rather than the tick timeout: a process's
/// first messages to each peer set up the shared memory between them, which with 256 agents on
/// two cores took the coordinator more than 2 s for the first two ticks.
pub const WARM_UP_TICKS: u64 = 10;
/// How long a lock-step tick of the warm-up waits for a live process.
pub const WARM_UP_TIMEOUT: Duration = Duration::from_secs(30);

impl LoopSettings {
    /// How long lock-step tick `tick` waits for a live process before it counts a miss.
    pub fn tick_timeout_at(&self, tick: u64) -> Duration {
        if tick < WARM_UP_TICKS {
            self.tick_timeout.max(WARM_UP_TIMEOUT)
        } else {
            self.tick_timeout
        }
    }
}

impl Default for LoopSettings {
    fn default() -> Self {
        Self {
            swarm: "default".into(),
            clock: Clock::LockStep,
            tick_timeout: Duration::from_secs(2),
            spin: Duration::ZERO,
            resend_every: Duration::from_millis(100),
            startup_patience: Duration::from_secs(600),
            quorum_patience: Duration::from_secs(60),
            stale_after: Duration::from_millis(100),
            status_every: Duration::from_millis(200),
        }
    }
}

/// A pose frame as received.
#[derive(Debug, Clone)]
struct Frame {
    tick: u64,
    lockstep: bool,
    poses: Vec<Pose>,
    live: Vec<bool>,
    fallen: Vec<bool>,
    at: Instant,
}

/// What a wait ended with.
enum Waited {
    Got(Message),
    /// A newer frame came first (kept in [`Endpoint::pending`]).
    Preempted,
    TimedOut,
}

/// One received item.
enum Event {
    Frame(Frame),
    Msg(Header, Message),
}

/// A transport with the process's identity: sequence numbers, decoding, the scenario check,
/// drop counters and a frame that arrived while something else was awaited.
struct Endpoint<'t> {
    t: &'t mut dyn Transport,
    sender: u32,
    seq: u64,
    hash: u64,
    dropped: Dropped,
    pending: Option<Frame>,
    /// When this process last checked that the world is alive, and how long it waits between
    /// checks (kept across waits: see [`await_event`]).
    world_checked: Instant,
    world_check_every: Duration,
    /// How long each receive polls before it blocks.
    spin: Duration,
}

impl<'t> Endpoint<'t> {
    fn new(t: &'t mut dyn Transport, sender: u32, hash: u64, spin: Duration) -> Self {
        Self {
            t,
            sender,
            seq: 0,
            hash,
            dropped: Dropped::default(),
            pending: None,
            world_checked: Instant::now(),
            world_check_every: WORLD_CHECK_MIN,
            spin,
        }
    }

    fn send(&mut self, topic: &str, tick: u64, msg: &Message) -> Result<(), TransportError> {
        self.seq += 1;
        self.t.publish(
            topic,
            &encode(
                &Header {
                    sender: self.sender,
                    seq: self.seq,
                    tick,
                },
                msg,
            ),
        )
    }

    /// The next decodable message before `deadline` (None when it passes).
    fn next(&mut self, deadline: Instant) -> Result<Option<Event>, LoopError> {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let Some(r) = self.t.recv_spinning(self.spin, left)? else {
                return Ok(None);
            };
            let at = Instant::now();
            match decode(&r.bytes) {
                Ok((
                    h,
                    Message::PoseFrame {
                        scenario_hash,
                        lockstep,
                        poses,
                        live,
                        fallen,
                    },
                )) => {
                    self.check(scenario_hash)?;
                    return Ok(Some(Event::Frame(Frame {
                        tick: h.tick,
                        lockstep,
                        poses,
                        live,
                        fallen,
                        at,
                    })));
                }
                Ok((h, m)) => {
                    if let Message::Directive { scenario_hash, .. } = &m {
                        self.check(*scenario_hash)?;
                    }
                    return Ok(Some(Event::Msg(h, m)));
                }
                Err(_) => self.dropped.garbage += 1,
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }

    fn check(&self, theirs: u64) -> Result<(), LoopError> {
        if theirs == self.hash {
            Ok(())
        } else {
            Err(LoopError::ForeignScenario {
                ours: self.hash,
                theirs,
            })
        }
    }
}

fn robot_ids(s: &Scenario) -> Vec<u32> {
    s.robots.iter().map(|r| r.id.0).collect()
}

/// Which robots (scenario order) have a live agent, and whether a coordinator is alive.
fn live_agents(
    t: &mut dyn Transport,
    swarm: &str,
    ids: &[u32],
) -> Result<(Vec<bool>, bool), TransportError> {
    let alive = t.alive()?;
    let coordinator = names::alive_coordinator(swarm);
    let mut live = vec![false; ids.len()];
    let mut has_coordinator = false;
    for name in &alive {
        if let Some(id) = names::agent_of_alive(swarm, name)
            && let Some(k) = ids.iter().position(|&i| i == id)
        {
            live[k] = true;
        }
        has_coordinator |= *name == coordinator;
    }
    Ok((live, has_coordinator))
}

/// Which robots have a live agent (and whether the coordinator is alive), re-read from the
/// transport at most every 100 ms while a wait lasts.
struct LiveAgents {
    live: Vec<bool>,
    coordinator: bool,
    read: Instant,
}

impl LiveAgents {
    fn new(t: &mut dyn Transport, swarm: &str, ids: &[u32]) -> Result<Self, TransportError> {
        let (live, coordinator) = live_agents(t, swarm, ids)?;
        Ok(Self {
            live,
            coordinator,
            read: Instant::now(),
        })
    }

    fn refresh(
        &mut self,
        t: &mut dyn Transport,
        swarm: &str,
        ids: &[u32],
    ) -> Result<(), TransportError> {
        if self.read.elapsed() > Duration::from_millis(100) {
            (self.live, self.coordinator) = live_agents(t, swarm, ids)?;
            self.read = Instant::now();
        }
        Ok(())
    }
}

impl std::ops::Index<usize> for LiveAgents {
    type Output = bool;
    fn index(&self, k: usize) -> &bool {
        &self.live[k]
    }
}

/// Percentiles of a set of durations, microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Latency {
    pub p50: u64,
    pub p99: u64,
    pub max: u64,
    pub samples: u64,
}

impl Latency {
    pub fn of(mut us: Vec<u64>) -> Self {
        if us.is_empty() {
            return Self::default();
        }
        us.sort_unstable();
        let at = |q: f64| us[((us.len() - 1) as f64 * q).round() as usize];
        Self {
            p50: at(0.5),
            p99: at(0.99),
            max: us[us.len() - 1],
            samples: us.len() as u64,
        }
    }
}

/// What the world process reports when it stops.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WorldReport {
    pub summary: Summary,
    /// Poses sampled at 10 Hz, for pictures.
    #[serde(skip)]
    pub trajectory: crate::sim::Trajectory,
    pub clock: Clock,
    /// Commands of a live agent that did not come in time for their tick (lock-step: within the
    /// timeout; real time: before the tick's step).
    pub missed_commands: u64,
    /// Real time: ticks the world itself started more than one period late.
    pub overruns: u64,
    /// Seconds from the world's start to its first tick: its own set-up, then waiting for the
    /// other processes to be ready.
    pub startup_s: f64,
    /// From a pose frame's publication to the world's receipt of a robot's command for it.
    pub latency_us: Latency,
    /// Robots (ids) the goal was formed without at the end: their agent was lost.
    pub left_out: Vec<u32>,
    /// The goal formed without the robots in `left_out` (the whole goal when it is empty).
    pub formed_without_left_out: bool,
    pub dropped: Dropped,
}

/// What the world knows of the coordinator's latest directive.
#[derive(Debug, Clone, Default)]
struct Progress {
    formed: bool,
    pairs: (u32, u32),
    left_out: Vec<u32>,
    /// The sequence is over (the run ends), and whether every step was done.
    over: bool,
    completed: bool,
    /// The steps finished so far: outcome code, start, duration.
    steps: Vec<(u8, f64, f64)>,
}

/// The step reports of a run from what the coordinator's last directive said, as the closed
/// loop makes them: the finished steps, and the one still running reported as timed out. (A
/// failed step's reason stays with the coordinator, which logs it.)
fn step_reports(sequence: &[Step], seen: &Progress, sim_time_s: f64) -> Vec<StepReport> {
    let mut out: Vec<StepReport> = sequence
        .iter()
        .zip(&seen.steps)
        .map(|(st, &(code, started_s, duration_s))| StepReport {
            step: st.action.name(),
            outcome: match code {
                0 => Outcome::Done,
                1 => Outcome::TimedOut,
                _ => Outcome::Failed,
            },
            started_s,
            duration_s,
            note: if code == 1 {
                format!("not done within {} s", st.time_limit_s)
            } else {
                String::new()
            },
        })
        .collect();
    if !seen.over
        && let Some(st) = sequence.get(out.len())
    {
        let started_s = out.last().map_or(0.0, |r| r.started_s + r.duration_s);
        out.push(StepReport {
            step: st.action.name(),
            outcome: Outcome::TimedOut,
            started_s: (started_s * 1e6).round() / 1e6,
            duration_s: ((sim_time_s - started_s) * 1e6).round() / 1e6,
            note: format!("not done within {} s", st.time_limit_s),
        });
    }
    out
}

/// The world process: owns the bodies and the clock.
pub fn run_world(
    s: &Scenario,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
    mut progress: impl FnMut(u64, u32, u32),
) -> Result<WorldReport, LoopError> {
    let started_at = Instant::now();
    let hash = scenario_hash(s);
    let ids = robot_ids(s);
    let n = ids.len();
    t.declare_alive(&names::alive_world(&cfg.swarm))?;
    for &id in &ids {
        t.subscribe(&names::agent_command(&cfg.swarm, id))?;
    }
    t.subscribe(&names::coordinator_directive(&cfg.swarm))?;
    let mut ep = Endpoint::new(t, u32::MAX, hash, cfg.spin);
    let mut world = WorldRole::new(s);
    let frames = names::world_poses(&cfg.swarm);
    let max_ticks = s.max_ticks();
    let lockstep = cfg.clock == Clock::LockStep;
    let period = Duration::from_secs_f64(s.dt());
    let stale_ticks = (cfg.stale_after.as_secs_f64() / s.dt()).floor() as u64;
    let (mut missed, mut overruns) = (0u64, 0u64);
    let mut latency: Vec<u64> = Vec::new();
    let mut seen = Progress::default();
    // A run starts when every agent and the coordinator are there, or when none of the missing
    // has appeared for `quorum_patience` (then it starts with whoever came).
    let mut arrived = Instant::now();
    let mut present = 0;
    let mut said = Instant::now() - Duration::from_secs(60);
    while arrived.elapsed() < cfg.quorum_patience {
        let (live, has_coordinator) = live_agents(&mut *ep.t, &cfg.swarm, &ids)?;
        let now_present = live.iter().filter(|l| **l).count() + has_coordinator as usize;
        if now_present > present {
            present = now_present;
            arrived = Instant::now();
        }
        if present == n + 1 {
            break;
        }
        if said.elapsed() > Duration::from_secs(5) {
            let missing: Vec<String> = (0..n)
                .filter(|&k| !live[k])
                .map(|k| ids[k].to_string())
                .collect();
            tracing::info!(
                swarm = %cfg.swarm,
                agents = %missing.join(" "),
                coordinator = !has_coordinator,
                "world waiting for processes"
            );
            said = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let startup = started_at.elapsed();
    let mut trajectory = crate::sim::Trajectory::default();
    let mut silent_since: Option<Instant> = None;
    let sample_every = (s.world.control_rate_hz / 10.0).round().max(1.0) as u64;
    // The newest command of each robot and its tick (real time reuses it while it is fresh).
    let mut newest: Vec<Option<(u64, Pwm)>> = vec![None; n];
    let mut t0 = Instant::now();
    let mut coordinator_gone: Option<Instant> = None;
    let mut tick = 0u64;
    while tick <= max_ticks {
        if tick.is_multiple_of(sample_every) {
            trajectory.times.push(tick as f64 * s.dt());
            trajectory.poses.push(world.poses());
        }
        let mut live = LiveAgents::new(&mut *ep.t, &cfg.swarm, &ids)?;
        let frame = Message::PoseFrame {
            scenario_hash: hash,
            lockstep,
            poses: world.poses(),
            live: live.live.clone(),
            fallen: world.world.fallen().to_vec(),
        };
        ep.send(&frames, tick, &frame)?;
        let sent = Instant::now();
        let mut pwm: Vec<Option<Pwm>> = vec![None; n];
        // This tick's directive: in lock-step the world steps only once it has it, so a release
        // it carries acts on this tick, as in `simulate`.
        let mut directive_seen = false;
        let mut started = Instant::now();
        let mut last_send = Instant::now();
        let step_at = t0 + period.mul_f64((tick + 1) as f64);
        // Real time: messages taken after the period ended, while taking what had come.
        let mut drained: Option<usize> = None;
        // Real time: commands were let gather and are being taken without blocking.
        let mut gathered = false;
        loop {
            if lockstep {
                let waiting = (0..n).any(|k| live[k] && pwm[k].is_none())
                    || (live.coordinator && !directive_seen);
                if !waiting || seen.over {
                    break;
                }
                // The clock holds while no coordinator is alive: a new one takes over the tick.
                if live.coordinator {
                    coordinator_gone = None;
                } else {
                    started = Instant::now();
                    let since = *coordinator_gone.get_or_insert_with(Instant::now);
                    if since.elapsed() > cfg.startup_patience {
                        break;
                    }
                }
                if started.elapsed() > cfg.tick_timeout_at(tick) {
                    let late: Vec<u32> = (0..n)
                        .filter(|&k| live[k] && pwm[k].is_none())
                        .map(|k| ids[k])
                        .collect();
                    tracing::warn!(
                        tick,
                        robots = ?late,
                        directive = directive_seen,
                        "lock-step tick timed out: these robots drive zero this tick"
                    );
                    missed += late.len() as u64;
                    break;
                }
                live.refresh(&mut *ep.t, &cfg.swarm, &ids)?;
                if last_send.elapsed() > cfg.resend_every {
                    ep.send(&frames, tick, &frame)?;
                    last_send = Instant::now();
                }
            } else if Instant::now() >= step_at && drained.is_none() {
                // The period is over: what has already come still counts (the world may have
                // been busy when it came), then the world steps.
                drained = Some(0);
            }
            let deadline = if lockstep {
                Instant::now() + Duration::from_millis(10)
            } else if drained.is_some() || gathered {
                Instant::now()
            } else {
                step_at
            };
            let Some(ev) = ep.next(deadline)? else {
                if drained.is_some() {
                    break;
                }
                gathered = false; // all that gathered is taken: block for the next
                continue;
            };
            if let Some(d) = drained.as_mut() {
                *d += 1;
                if *d > 4 * n {
                    break; // a flood of messages does not hold the clock
                }
            }
            match ev {
                Event::Msg(h, Message::Command { robot, pwm: p }) => {
                    let Some(k) = ids.iter().position(|&i| i == robot) else {
                        ep.dropped.foreign += 1;
                        continue;
                    };
                    let p = Pwm {
                        left: p[0],
                        right: p[1],
                    };
                    if h.tick == tick {
                        if pwm[k].is_none() {
                            latency.push(sent.elapsed().as_micros() as u64);
                        }
                        pwm[k] = Some(p);
                    } else {
                        ep.dropped.stale += 1;
                    }
                    if h.tick <= tick && newest[k].is_none_or(|(t, _)| h.tick >= t) {
                        newest[k] = Some((h.tick, p));
                    }
                    if !lockstep && drained.is_none() && !gathered {
                        // Let the other agents' commands gather, then take all that came
                        // without blocking: one wake-up per robot and tick was most of the
                        // world's time with 64 agents. Latency is measured as taken, so up to
                        // this much late.
                        let left = step_at.saturating_duration_since(Instant::now());
                        std::thread::sleep(GATHER_COMMANDS.min(left));
                        gathered = true;
                    }
                }
                Event::Msg(
                    h,
                    Message::Directive {
                        formed,
                        pairs_done,
                        pairs_goal,
                        left_out,
                        release,
                        over,
                        completed,
                        steps,
                        ..
                    },
                ) if h.tick == tick => {
                    directive_seen = true;
                    // The coordinator's decoupling: before this tick's step, as in `simulate`
                    // (a directive sent again releases nothing more).
                    let robots: Vec<usize> = release
                        .iter()
                        .map(|&r| r as usize)
                        .filter(|&r| r < n)
                        .collect();
                    if !robots.is_empty() {
                        world.world.release(&robots);
                    }
                    seen = Progress {
                        formed,
                        pairs: (pairs_done, pairs_goal),
                        left_out,
                        over,
                        completed,
                        steps,
                    };
                }
                _ => ep.dropped.stale += 1,
            }
        }
        if seen.over || coordinator_gone.is_some_and(|t| t.elapsed() > cfg.startup_patience) {
            break;
        }
        if !lockstep {
            missed += (0..n).filter(|&k| live[k] && pwm[k].is_none()).count() as u64;
            if Instant::now() > step_at + period {
                // Fell behind by more than a period: start the clock again from now rather
                // than step the missed ticks back to back.
                overruns += 1;
                t0 = Instant::now() - period.mul_f64((tick + 1) as f64);
            }
        }
        if live.live.iter().all(|l| !l) {
            silent_since.get_or_insert_with(Instant::now);
        } else {
            silent_since = None;
        }
        if silent_since.is_some_and(|t| t.elapsed() > cfg.startup_patience) {
            break; // nobody to drive: give up rather than tick through the time limit
        }
        // A robot without this tick's command keeps a fresh one (real time), else stops.
        let pwm: Vec<Pwm> = (0..n)
            .map(|k| {
                pwm[k].unwrap_or_else(|| match newest[k] {
                    Some((t, p)) if !lockstep && tick.saturating_sub(t) <= stale_ticks => p,
                    _ => Pwm::default(),
                })
            })
            .collect();
        world.step(&pwm);
        tick += 1;
        if tick.is_multiple_of(s.world.control_rate_hz.round().max(1.0) as u64) {
            progress(tick, seen.pairs.0, seen.pairs.1);
        }
    }
    trajectory.times.push(tick as f64 * s.dt());
    trajectory.poses.push(world.poses());
    let stats = world.world.stats();
    let sim_time_s = (tick as f64 * s.dt() * 1e6).round() / 1e6;
    let steps = step_reports(&s.sequence(), &seen, sim_time_s);
    let summary = Summary {
        formed: steps
            .iter()
            .any(|r| r.step == "form" && r.outcome == Outcome::Done),
        sim_time_s,
        ticks: tick,
        pairs_formed: seen.pairs.0 as usize,
        pairs_goal: seen.pairs.1 as usize,
        coupling_breaks: stats.breaks,
        releases: stats.releases,
        collisions: stats.collisions,
        falls: stats.falls,
        latched_pairs: world.world.couplings().len(),
        final_poses: world.poses().iter().map(|p| p.to_array()).collect(),
        stalls: Vec::new(),
        completed: seen.over && seen.completed,
        steps,
    };
    Ok(WorldReport {
        summary,
        trajectory,
        clock: cfg.clock,
        missed_commands: missed,
        overruns,
        startup_s: (startup.as_secs_f64() * 1e3).round() / 1e3,
        latency_us: Latency::of(latency),
        formed_without_left_out: seen.formed,
        left_out: seen.left_out,
        dropped: ep.dropped,
    })
}

/// Waits for the pose frame of a tick after `after` (or, in lock-step, a re-sent frame of `after`
/// itself, which asks for the last message again). Returns None when the world stays silent for
/// `patience`, or soon after a world that was running stops being alive. `waiting` is called
/// every few seconds while nothing comes.
fn next_frame(
    ep: &mut Endpoint<'_>,
    world_name: &str,
    after: Option<u64>,
    patience: Duration,
    waiting: impl FnMut(Duration),
    mut other: impl FnMut(&mut Endpoint<'_>, Header, Message),
) -> Result<Option<Frame>, LoopError> {
    if let Some(f) = ep.pending.take()
        && after.is_none_or(|a| f.tick > a)
    {
        return Ok(Some(f));
    }
    await_event(
        ep,
        world_name,
        after.map(|_| 1),
        patience,
        waiting,
        |ep, ev| match ev {
            Event::Frame(f) if after.is_none_or(|a| f.tick >= a) => Some(f),
            Event::Frame(_) => {
                ep.dropped.stale += 1;
                None
            }
            Event::Msg(h, m) => {
                other(ep, h, m);
                None
            }
        },
    )
}

/// In real time, how long the world lets commands gather after one came before it takes the
/// next (see `run_world`).
const GATHER_COMMANDS: Duration = Duration::from_micros(500);

/// How long a wait lasts before a process checks that the world is alive, and the shortest
/// time between two checks.
const WORLD_CHECK_MIN: Duration = Duration::from_millis(200);

/// The waiting both loops share: events until `take` accepts one, or `patience` passes, or —
/// once the world has been running (`watchers` is the number of processes that watch it like
/// this one) — soon after it stops being alive (checked every 200 ms or, with hundreds of
/// watchers, less often). `waiting` is called every few seconds while nothing is taken.
fn await_event<T>(
    ep: &mut Endpoint<'_>,
    world_name: &str,
    watchers: Option<u32>,
    patience: Duration,
    mut waiting: impl FnMut(Duration),
    mut take: impl FnMut(&mut Endpoint<'_>, Event) -> Option<T>,
) -> Result<Option<T>, LoopError> {
    let begun = Instant::now();
    let deadline = begun + patience;
    // A check lists every node of the host's swarm (55 ms for 500 nodes), and `watchers`
    // processes check alike: together they spend at most a tenth of one core on it, however
    // slow the ticks get (and at least 200 ms pass between two checks of one process). The
    // interval lasts across waits: reset each wait, 256 agents listed at once on every slow
    // tick, which made every tick slow.
    let mut said = Instant::now();
    while Instant::now() < deadline {
        // A world that was running and is no longer alive will not start another tick.
        if let Some(watchers) = watchers
            && begun.elapsed() > WORLD_CHECK_MIN
            && ep.world_checked.elapsed() > ep.world_check_every
        {
            let start = Instant::now();
            let world_alive = ep.t.alive()?.iter().any(|n| n == world_name);
            ep.world_checked = Instant::now();
            ep.world_check_every = ep
                .world_check_every
                .max(start.elapsed() * 10 * watchers.max(1));
            if !world_alive {
                return Ok(None);
            }
        }
        if said.elapsed() > Duration::from_secs(5) {
            waiting(begun.elapsed());
            said = Instant::now();
        }
        // Block until a message or the next of these checks: no wake-ups in between (with
        // hundreds of agents on one host, timer wake-ups are a cost of their own).
        let mut until = deadline.min(said + Duration::from_secs(5));
        if watchers.is_some() {
            until =
                until.min((ep.world_checked + ep.world_check_every).max(begun + WORLD_CHECK_MIN));
        }
        if let Some(ev) = ep.next(until)?
            && let Some(t) = take(ep, ev)
        {
            return Ok(Some(t));
        }
    }
    Ok(None)
}

/// Waits until `deadline` for a message of `tick` that `want` accepts, keeping other messages of
/// the tick (or later) in `inbox`. A newer frame or directive ends the wait
/// ([`Waited::Preempted`]).
fn wait_for(
    ep: &mut Endpoint<'_>,
    inbox: &mut Vec<(Header, Message)>,
    tick: u64,
    deadline: Instant,
    resend: &Sent,
    want: impl Fn(&Message) -> bool,
) -> Result<Waited, LoopError> {
    if let Some(k) = inbox.iter().position(|(h, m)| h.tick == tick && want(m)) {
        return Ok(Waited::Got(inbox.remove(k).1));
    }
    loop {
        let Some(ev) = ep.next(deadline)? else {
            return Ok(Waited::TimedOut);
        };
        match ev {
            Event::Frame(f) if f.tick > tick => {
                ep.pending = Some(f);
                return Ok(Waited::Preempted);
            }
            Event::Frame(_) => {} // the same tick's frame again: nothing new
            Event::Msg(h, m) => {
                if h.tick == tick && want(&m) {
                    return Ok(Waited::Got(m));
                }
                if h.tick == tick && matches!(m, Message::Directive { .. }) {
                    // The tick's directive again: someone misses what this process already
                    // sent for it (a follower that subscribed to its leader this tick).
                    for (topic, msg) in resend {
                        ep.send(topic, tick, msg)?;
                    }
                    continue;
                }
                if h.tick > tick && matches!(m, Message::Directive { .. }) {
                    // The coordinator has moved on to a later tick: so has the world.
                    inbox.push((h, m));
                    return Ok(Waited::Preempted);
                }
                if h.tick >= tick {
                    inbox.push((h, m));
                } else {
                    ep.dropped.stale += 1;
                }
            }
        }
    }
}

/// Messages a process sent for a tick, as (topic, message), to send again when asked.
type Sent = Vec<(String, Message)>;

/// The coordinator process: Alg. 3 and one QP per assembly per tick.
pub fn run_coordinator(
    s: &Scenario,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
) -> Result<Dropped, LoopError> {
    let hash = scenario_hash(s);
    let ids = robot_ids(s);
    let n = ids.len();
    // Alive means ready: subscriptions first, so the world's start waits for them.
    t.subscribe(&names::world_poses(&cfg.swarm))?;
    for &id in &ids {
        t.subscribe(&names::agent_uhat(&cfg.swarm, id))?;
    }
    t.declare_alive(&names::alive_coordinator(&cfg.swarm))?;
    let mut ep = Endpoint::new(t, u32::MAX - 1, hash, cfg.spin);
    // The plan is a function of the scenario (Alg. 2 on its start poses), so a restarted
    // coordinator makes the same assignment; C_conn, and so every pair already done, comes from
    // the poses of each frame (Alg. 1), never from memory.
    let mut role = CoordinatorRole::new(s).map_err(|e| LoopError::Plan(e.to_string()))?;
    let directive_topic = names::coordinator_directive(&cfg.swarm);
    let status_topic = names::coordinator_status(&cfg.swarm);
    let period = Duration::from_secs_f64(s.dt());
    let mut blocked: Vec<(usize, Vec<usize>)> = Vec::new();
    // The last tick's directive and the u* messages sent for it.
    let mut last: Option<(u64, Message, Sent)> = None;
    let mut last_status = Instant::now() - cfg.status_every;
    let mut live_before: Option<Vec<bool>> = None;
    // Steps already logged as having ended the sequence (by start time).
    let mut logged_ends: Vec<u64> = Vec::new();
    let mut last_step: Option<&'static str> = None;
    loop {
        let wait = if last.is_none() {
            cfg.startup_patience
        } else {
            cfg.tick_timeout * 5
        };
        let Some(frame) = next_frame(
            &mut ep,
            &names::alive_world(&cfg.swarm),
            last.as_ref().map(|l| l.0),
            wait,
            |for_| tracing::info!(swarm = %cfg.swarm, waited_s = for_.as_secs(), "coordinator waiting for the world"),
            |ep, _, _| ep.dropped.stale += 1,
        )?
        else {
            return Ok(ep.dropped); // the world is gone
        };
        let tick = frame.tick;
        if let Some((lt, d, u)) = &last
            && *lt == tick
        {
            // The world asks again: re-send what this tick produced.
            let (d, u) = (d.clone(), u.clone());
            ep.send(&directive_topic, tick, &d)?;
            for (topic, m) in u {
                ep.send(&topic, tick, &m)?;
            }
            continue;
        }
        if frame.poses.len() != n || frame.live.len() != n {
            ep.dropped.foreign += 1;
            continue;
        }
        if live_before.as_ref() != Some(&frame.live) {
            for k in 0..n {
                let was = live_before.as_ref().is_none_or(|l| l[k]);
                if was != frame.live[k] {
                    tracing::info!(
                        robot = ids[k],
                        alive = frame.live[k],
                        tick,
                        "agent {}; re-planning",
                        if frame.live[k] { "back" } else { "lost" }
                    );
                }
            }
            live_before = Some(frame.live.clone());
        }
        let poses = &frame.poses;
        let fallen = if frame.fallen.len() == n {
            frame.fallen.clone()
        } else {
            vec![false; n]
        };
        let stalls_before = role.schedule.stalls().len();
        let decision = role.directive(poses, tick, &blocked, &frame.live, &fallen);
        for st in &role.schedule.stalls()[stalls_before..] {
            tracing::info!(tick = st.tick, pair = st.pair, mover = st.mover, reason = st.reason, swapped_with = ?st.swapped_with, "pair stalled; re-planned");
        }
        let d = decision.directive;
        let sequence = &role.sequence;
        for r in sequence.reports() {
            if r.outcome != Outcome::Done && !logged_ends.contains(&r.started_s.to_bits()) {
                logged_ends.push(r.started_s.to_bits());
                tracing::warn!(step = r.step, outcome = ?r.outcome, note = %r.note, "step ended the sequence");
            }
        }
        let now_step = sequence.current().map(|st| st.action.name());
        if now_step != last_step {
            tracing::info!(tick, from = ?last_step, to = ?now_step, "step");
            last_step = now_step;
        }
        let over = sequence.is_over();
        let schedule = &role.schedule;
        let formed = schedule.is_formed();
        let left_out: Vec<u32> = schedule.left_out().iter().map(|&r| ids[r]).collect();
        let msg = Message::Directive {
            scenario_hash: hash,
            lockstep: frame.lockstep,
            poses: frame.poses.clone(),
            formed,
            pairs_done: schedule.pairs_done() as u32,
            pairs_goal: schedule.plan().pairs.len() as u32,
            tasks: d.tasks.clone(),
            assemblies: d
                .assemblies
                .iter()
                .map(|a| a.iter().map(|&r| r as u32).collect())
                .collect(),
            conn: d.conn.clone(),
            left_out,
            release: decision.release.iter().map(|&r| r as u32).collect(),
            over,
            completed: sequence.is_complete(),
            steps: sequence
                .reports()
                .iter()
                .map(|r| {
                    let code = match r.outcome {
                        Outcome::Done => 0,
                        Outcome::TimedOut => 1,
                        Outcome::Failed => 2,
                    };
                    (code, r.started_s, r.duration_s)
                })
                .collect(),
        };
        ep.send(&directive_topic, tick, &msg)?;
        if last_status.elapsed() >= cfg.status_every || over {
            let robots = (0..n)
                .map(|r| RobotStatus {
                    id: ids[r],
                    pilot: s.robots[r].kind == RobotKind::Pilot,
                    alive: frame.live[r],
                    busy: schedule.busy()[r],
                    assembly: d.assembly_of[r].map(|a| a as u32),
                    pairs: d.conn.iter().filter(|c| c.a == r || c.b == r).count() as u32,
                })
                .collect();
            let status = Message::Status {
                formed,
                pairs_done: schedule.pairs_done() as u32,
                pairs_goal: schedule.plan().pairs.len() as u32,
                left_out: schedule.left_out().iter().map(|&r| ids[r]).collect(),
                robots,
            };
            ep.send(&status_topic, tick, &status)?;
            last_status = Instant::now();
        }
        if over {
            last = Some((tick, msg, Vec::new()));
            continue;
        }
        // Collect the û of this tick that the coordinator acts on (a robot without one: û = 0).
        let mut u_hat: Vec<Option<[f64; 2]>> = vec![None; n];
        let mut reported: Vec<(usize, Vec<usize>)> = Vec::new();
        let mut last_send = Instant::now();
        let deadline = if frame.lockstep {
            Instant::now() + cfg.tick_timeout_at(tick)
        } else {
            // Leave the agents of assemblies half a period to act on u*.
            frame.at + period / 2
        };
        let mut live = LiveAgents::new(&mut *ep.t, &cfg.swarm, &ids)?;
        let mut preempted = false;
        let reads: Vec<bool> = (0..n)
            .map(|k| coordinator_reads_uhat(&d.tasks[k], d.assembly_of[k].is_some()))
            .collect();
        while (0..n).any(|k| reads[k] && frame.live[k] && live[k] && u_hat[k].is_none())
            && Instant::now() < deadline
        {
            if frame.lockstep && last_send.elapsed() > cfg.resend_every {
                ep.send(&directive_topic, tick, &msg)?;
                last_send = Instant::now();
            }
            live.refresh(&mut *ep.t, &cfg.swarm, &ids)?;
            let Some(ev) = ep.next(deadline.min(Instant::now() + Duration::from_millis(10)))?
            else {
                continue;
            };
            match ev {
                Event::Frame(f) if f.tick > tick => {
                    ep.pending = Some(f);
                    preempted = true;
                    break;
                }
                Event::Msg(
                    h,
                    Message::UHat {
                        robot,
                        u,
                        blocked_by,
                        ..
                    },
                ) if h.tick == tick => {
                    if let Some(k) = ids.iter().position(|&i| i == robot) {
                        u_hat[k] = Some(u);
                        if !blocked_by.is_empty() {
                            reported.push((k, blocked_by.iter().map(|&b| b as usize).collect()));
                        }
                    } else {
                        ep.dropped.foreign += 1;
                    }
                }
                Event::Frame(_) => {}
                _ => ep.dropped.stale += 1,
            }
        }
        if frame.lockstep && !preempted && Instant::now() >= deadline {
            let late: Vec<u32> = (0..n)
                .filter(|&k| reads[k] && frame.live[k] && live[k] && u_hat[k].is_none())
                .map(|k| ids[k])
                .collect();
            tracing::warn!(tick, robots = ?late, "lock-step û timed out: these robots count as û = 0");
        }
        reported.sort_by_key(|r| r.0);
        blocked = reported;
        if preempted {
            last = Some((tick, msg, Vec::new()));
            continue;
        }
        let u_hat: Vec<[f64; 2]> = u_hat.into_iter().map(|u| u.unwrap_or([0.0; 2])).collect();
        // Each member's u* on its own topic: only members of assemblies wake for it.
        let mut sent = Vec::new();
        for (r, u) in role.solve(&d.assemblies, &d.conn, poses, &u_hat) {
            let topic = names::agent_ustar(&cfg.swarm, ids[r]);
            let ustar = Message::UStar {
                commands: vec![(r as u32, u)],
            };
            ep.send(&topic, tick, &ustar)?;
            sent.push((topic, ustar));
        }
        last = Some((tick, msg, sent));
    }
}

/// Whether the coordinator waits for a robot's û this tick: a member of an assembly (its QP
/// needs every member's) or a mover (only a `Dock` task reports robots in the way).
fn coordinator_reads_uhat(task: &Task, member: bool) -> bool {
    member || matches!(task, Task::Dock { .. })
}

/// Why an agent process stopped.
#[derive(Debug, PartialEq, Eq)]
pub enum AgentExit {
    /// The sequence is over and every step of it was done (without steps: the goal formed).
    Completed,
    /// The sequence is over but a step of it failed or ran out of time.
    Failed,
    /// The world went silent or away.
    Silent,
}

impl AgentExit {
    /// The process's exit code: 0 only when the sequence was done.
    pub fn code(&self) -> i32 {
        match self {
            AgentExit::Completed => 0,
            AgentExit::Failed | AgentExit::Silent => 1,
        }
    }
}

/// One agent process: its robot's control, tick by tick. An agent reads only the coordinator's
/// directives (which carry the tick's poses), u* while it is a member of an assembly, and the û
/// of a leader it follows: one wake-up per tick for a free robot. A robot whose agent stops
/// commanding is stopped by the world's command watchdog.
pub fn run_agent(
    s: &Scenario,
    index: usize,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
) -> Result<(AgentExit, Dropped), LoopError> {
    let hash = scenario_hash(s);
    let ids = robot_ids(s);
    let id = ids[index];
    // Alive means ready: subscriptions first, so the world's start waits for them.
    t.subscribe(&names::coordinator_directive(&cfg.swarm))?;
    t.subscribe(&names::agent_ustar(&cfg.swarm, id))?;
    t.declare_alive(&names::alive_agent(&cfg.swarm, id))?;
    // A leader's û is read only while following it: its lead topic is subscribed when a Follow
    // task first names it (lock-step re-sends cover the tick that subscription may miss), so N
    // agents hold O(N) subscriptions, not N².
    let mut ep = Endpoint::new(t, id, hash, cfg.spin);
    let mut role = AgentRole::new(s, index);
    let uhat_topic = names::agent_uhat(&cfg.swarm, id);
    let lead_topic = names::agent_lead(&cfg.swarm, id);
    let command_topic = names::agent_command(&cfg.swarm, id);
    let world_name = names::alive_world(&cfg.swarm);
    let period = Duration::from_secs_f64(s.dt());
    let mut last: Option<(u64, Sent)> = None;
    // Messages that arrive early (for the tick being worked on) are kept here.
    let mut inbox: Vec<(Header, Message)> = Vec::new();
    loop {
        // The world's liveness is checked while waiting, so a long patience only means that a
        // coordinator may be restarted at leisure.
        let patience = cfg.startup_patience;
        let Some((tick, at, directive)) = next_directive(
            &mut ep,
            &world_name,
            ids.len() as u32,
            last.as_ref().map(|l| l.0),
            patience,
            &mut inbox,
            |for_| tracing::info!(robot = id, swarm = %cfg.swarm, waited_s = for_.as_secs(), "agent waiting for the world and the coordinator"),
        )?
        else {
            return Ok((AgentExit::Silent, ep.dropped));
        };
        if let Some((lt, sent)) = &last
            && *lt == tick
        {
            // The same tick's directive again: the world or the coordinator asks again.
            for (topic, m) in sent.clone() {
                ep.send(&topic, tick, &m)?;
            }
            continue;
        }
        inbox.retain(|(h, _)| h.tick >= tick);
        let Message::Directive {
            lockstep,
            poses,
            tasks,
            assemblies,
            conn,
            over,
            completed,
            ..
        } = directive
        else {
            continue;
        };
        if over {
            let exit = if completed {
                AgentExit::Completed
            } else {
                AgentExit::Failed
            };
            return Ok((exit, ep.dropped));
        }
        if poses.len() != ids.len() {
            ep.dropped.foreign += 1;
            continue;
        }
        let deadline = if lockstep {
            Instant::now() + cfg.tick_timeout_at(tick)
        } else {
            at + period
        };
        let assemblies: Vec<Vec<usize>> = assemblies
            .iter()
            .map(|a| a.iter().map(|&r| r as usize).collect())
            .collect();
        let task = tasks.get(index).copied().unwrap_or(Task::Idle);
        let target = role.target(&task, &poses, &assemblies, &conn);
        let leader_target = match task {
            Task::Follow { leader } if leader < ids.len() => {
                let lid = ids[leader];
                ep.t.subscribe(&names::agent_lead(&cfg.swarm, lid))?;
                match wait_for(
                    &mut ep,
                    &mut inbox,
                    tick,
                    deadline,
                    &Vec::new(),
                    |m| matches!(m, Message::UHat { robot, .. } if *robot == lid),
                )? {
                    Waited::Got(Message::UHat { target, .. }) => Some(target),
                    Waited::Preempted => continue,
                    _ => None,
                }
            }
            _ => None,
        };
        let u = role.finish(&task, target, leader_target, &poses, &assemblies, &conn);
        let blocked_by = role.agent.blocked_by().iter().map(|&b| b as u32).collect();
        let uhat = Message::UHat {
            robot: id,
            u,
            target,
            blocked_by,
        };
        // The coordinator reads û only where it acts on it: an assembly's QP (eq. 6) and a
        // mover's report of who blocks it. Other robots spare it a message a tick.
        let member = assembly_members(&assemblies, index).len() > 1;
        let mut sent = Vec::new();
        if coordinator_reads_uhat(&task, member) {
            ep.send(&uhat_topic, tick, &uhat)?;
            sent.push((uhat_topic.clone(), uhat.clone()));
        }
        let leads = tasks
            .iter()
            .any(|t| matches!(t, Task::Follow { leader } if *leader == index));
        if leads {
            ep.send(&lead_topic, tick, &uhat)?;
            sent.push((lead_topic.clone(), uhat));
        }
        let u_star = if member {
            match wait_for(&mut ep, &mut inbox, tick, deadline, &sent, |m| {
                matches!(m, Message::UStar { .. })
            })? {
                Waited::Got(Message::UStar { commands }) => {
                    commands.iter().find(|c| c.0 as usize == index).map(|c| c.1)
                }
                Waited::Preempted => continue,
                // No u*: a member of an assembly stops rather than act alone.
                _ => Some([0.0, 0.0]),
            }
        } else {
            None
        };
        let pwm = role.wheels(u, u_star);
        let cmd = Message::Command {
            robot: id,
            pwm: [pwm.left, pwm.right],
        };
        ep.send(&command_topic, tick, &cmd)?;
        sent.push((command_topic.clone(), cmd));
        last = Some((tick, sent));
    }
}

/// Waits for the directive of a tick after `after` (or a re-sent one of `after` itself, which
/// asks for the last messages again), with when it came. None when nothing comes for `patience`,
/// or soon after a world that was running stops being alive. Other messages go to `inbox`.
fn next_directive(
    ep: &mut Endpoint<'_>,
    world_name: &str,
    watchers: u32,
    after: Option<u64>,
    patience: Duration,
    inbox: &mut Vec<(Header, Message)>,
    waiting: impl FnMut(Duration),
) -> Result<Option<(u64, Instant, Message)>, LoopError> {
    let newer = |h: &Header| after.is_none_or(|a| h.tick >= a);
    if let Some(k) = inbox.iter().position(|(h, m)| {
        matches!(m, Message::Directive { .. }) && after.is_none_or(|a| h.tick > a)
    }) {
        let (h, m) = inbox.remove(k);
        return Ok(Some((h.tick, Instant::now(), m)));
    }
    await_event(
        ep,
        world_name,
        after.map(|_| watchers),
        patience,
        waiting,
        |ep, ev| match ev {
            Event::Msg(h, m @ Message::Directive { .. }) if newer(&h) => {
                Some((h.tick, Instant::now(), m))
            }
            Event::Msg(h, m) if newer(&h) => {
                inbox.push((h, m));
                None
            }
            _ => {
                ep.dropped.stale += 1;
                None
            }
        },
    )
}
