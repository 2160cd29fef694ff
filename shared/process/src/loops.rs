//! What the role loops share: the [`Endpoint`] (a transport with the process's identity:
//! sequence numbers, decoding, the scenario check, drop counters), the events and waits, which
//! agents are alive, the loop settings and the scenario hash. Only the role loops use it.

use puzzle_shared::{Pose, RobotId, Scenario, Task};
use puzzle_transport::codec::{decode, encode};
use puzzle_transport::wire::{Header, Message, PoseFrame};
use puzzle_transport::{Transport, TransportError, names};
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
    /// Messages on a topic not theirs (robot 2's command on robot 3's topic, or robot 3's on
    /// robot 2's): what a peer allowed one topic could otherwise say for another robot.
    pub misrouted: u64,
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
    /// How long an agent keeps waiting for a world that was running and is no longer alive
    /// before it leaves. A host cut off by a partition sees the world go (its zenoh lease runs
    /// out) exactly as if it had died, and sees it again once the link is back: an agent that
    /// left could not rejoin.
    pub world_return: Duration,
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
            world_return: Duration::from_secs(60),
        }
    }
}

/// A pose frame as received.
#[derive(Debug, Clone)]
pub struct Frame {
    pub tick: u64,
    pub lockstep: bool,
    pub poses: Vec<Pose>,
    pub live: Vec<bool>,
    pub fallen: Vec<bool>,
    pub at: Instant,
}

/// What a wait ended with.
// A message is moved once per wait and matched in place by the loops: boxing it would cost an
// allocation per message to save a copy of a few hundred bytes.
#[allow(clippy::large_enum_variant)]
pub enum Waited {
    Got(Message),
    /// A newer frame came first (kept in [`Endpoint::pending`]).
    Preempted,
    TimedOut,
}

/// One received item.
pub enum Event {
    Frame(Frame),
    Msg(Header, Message),
}

/// A transport with the process's identity: sequence numbers, decoding, the scenario check,
/// drop counters and a frame that arrived while something else was awaited.
pub struct Endpoint<'t> {
    pub t: &'t mut dyn Transport,
    pub sender: u32,
    pub seq: u64,
    pub hash: u64,
    pub dropped: Dropped,
    pub pending: Option<Frame>,
    /// When this process last checked that the world is alive, and how long it waits between
    /// checks (kept across waits: see [`await_event`]).
    pub world_checked: Instant,
    pub world_check_every: Duration,
    /// How long a world that is no longer alive may stay away before [`await_event`] gives up
    /// on it (zero: at the first check that misses it), and since when it is away.
    pub world_return: Duration,
    pub world_away_since: Option<Instant>,
    /// When the world is due to end by its time limit, as far as this process can tell: past
    /// it, a world that is not alive has ended, and is not waited for as if cut off.
    pub world_ends_at: Option<Instant>,
    /// How long each receive polls before it blocks.
    pub spin: Duration,
}

impl<'t> Endpoint<'t> {
    pub fn new(t: &'t mut dyn Transport, sender: u32, hash: u64, spin: Duration) -> Self {
        Self {
            t,
            sender,
            seq: 0,
            hash,
            dropped: Dropped::default(),
            pending: None,
            world_checked: Instant::now(),
            world_check_every: WORLD_CHECK_MIN,
            world_return: Duration::ZERO,
            world_away_since: None,
            world_ends_at: None,
            spin,
        }
    }

    /// Whether the world is due to have ended by `now` (its time limit, [`Self::world_ends_at`]).
    pub fn past_world_end(&self, now: Instant) -> bool {
        self.world_ends_at.is_some_and(|t| now >= t)
    }

    /// How long this process waits between two checks that the world is alive: spaced by what
    /// a check costs, but every [`WORLD_CHECK_MIN`] once the world is due to have ended (so that
    /// hundreds of agents leave with it, not seconds later).
    pub fn check_every(&self) -> Duration {
        if self.past_world_end(Instant::now()) {
            WORLD_CHECK_MIN
        } else {
            self.world_check_every
        }
    }

    pub fn send(&mut self, topic: &str, tick: u64, msg: &Message) -> Result<(), TransportError> {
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
    pub fn next(&mut self, deadline: Instant) -> Result<Option<Event>, LoopError> {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let Some(r) = self.t.recv_spinning(self.spin, left)? else {
                return Ok(None);
            };
            let at = Instant::now();
            match decode(&r.bytes) {
                Ok((_, m)) if !names::matches_topic(&r.topic, &m) => self.dropped.misrouted += 1,
                Ok((
                    h,
                    Message::PoseFrame(PoseFrame {
                        scenario_hash,
                        lockstep,
                        poses,
                        live,
                        fallen,
                    }),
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
                    match &m {
                        Message::Directive(d) => self.check(d.scenario_hash)?,
                        Message::AgentSight(d) => self.check(d.scenario_hash)?,
                        _ => {}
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

/// Every robot's id, scenario order: `robot_ids(s)[k]` is the id of the robot at index k.
pub fn robot_ids(s: &Scenario) -> Vec<RobotId> {
    s.robots.iter().map(|r| r.id).collect()
}

/// Which robots (scenario order) have a live agent, and whether a coordinator is alive.
pub fn live_agents(
    t: &mut dyn Transport,
    swarm: &str,
    ids: &[RobotId],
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
pub struct LiveAgents {
    pub live: Vec<bool>,
    pub coordinator: bool,
    pub read: Instant,
}

impl LiveAgents {
    pub fn new(
        t: &mut dyn Transport,
        swarm: &str,
        ids: &[RobotId],
    ) -> Result<Self, TransportError> {
        let (live, coordinator) = live_agents(t, swarm, ids)?;
        Ok(Self {
            live,
            coordinator,
            read: Instant::now(),
        })
    }

    pub fn refresh(
        &mut self,
        t: &mut dyn Transport,
        swarm: &str,
        ids: &[RobotId],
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
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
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

/// Waits for the pose frame of a tick after `after` (or, in lock-step, a re-sent frame of `after`
/// itself, which asks for the last message again). Returns None when the world stays silent for
/// `patience`, or soon after a world that was running stops being alive. `waiting` is called
/// every few seconds while nothing comes.
pub fn next_frame(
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

/// How long an agent that has had a sight waits for its next one: in effect until the world
/// goes (a year; a resting robot gets none for as long as it stands still).
pub const RESTING_PATIENCE: Duration = Duration::from_secs(365 * 24 * 3600);

/// How long a wait lasts before a process checks that the world is alive, and the shortest
/// time between two checks.
pub const WORLD_CHECK_MIN: Duration = Duration::from_millis(200);

/// The waiting both loops share: events until `take` accepts one, or `patience` passes, or —
/// once the world has been running (`watchers` is the number of processes that watch it like
/// this one) — once it has not been alive for the endpoint's `world_return` (zero: soon after
/// it stops being alive; checked every 200 ms or, with hundreds of watchers, less often).
/// `waiting` is called every few seconds while nothing is taken.
pub fn await_event<T>(
    ep: &mut Endpoint<'_>,
    world_name: &str,
    watchers: Option<u32>,
    patience: Duration,
    mut waiting: impl FnMut(Duration),
    mut take: impl FnMut(&mut Endpoint<'_>, Event) -> Option<T>,
) -> Result<Option<T>, LoopError> {
    let begun = Instant::now();
    let deadline = begun + patience;
    // A check looks up the world's name (with iceoryx2 tens of µs; a transport that must list
    // every node instead took 55 ms for 500 nodes, and seconds with 256 agents listing at once),
    // and `watchers` processes check alike: together they spend at most a tenth of one core on
    // it, however slow the ticks get (and at least 200 ms pass between two checks of one
    // process). The interval lasts across waits: reset each wait, 256 agents checked at once on
    // every slow tick, which made every tick slow.
    let mut said = Instant::now();
    while Instant::now() < deadline {
        // A world that was running and is no longer alive will not start another tick.
        if let Some(watchers) = watchers
            && begun.elapsed() > WORLD_CHECK_MIN
            && ep.world_checked.elapsed() > ep.check_every()
            && world_gone(ep, world_name, watchers)?
        {
            return Ok(None);
        }
        if said.elapsed() > Duration::from_secs(5) {
            waiting(begun.elapsed());
            said = Instant::now();
        }
        // Block until a message or the next of these checks: no wake-ups in between (with
        // hundreds of agents on one host, timer wake-ups are a cost of their own).
        let mut until = deadline.min(said + Duration::from_secs(5));
        if watchers.is_some() {
            until = until.min((ep.world_checked + ep.check_every()).max(begun + WORLD_CHECK_MIN));
        }
        if let Some(ev) = ep.next(until)?
            && let Some(t) = take(ep, ev)
        {
            // What the world's ticks bring is news of the world, whether or not its name is
            // listed again yet.
            if let Some(since) = ep.world_away_since.take() {
                world_back(since);
            }
            return Ok(Some(t));
        }
    }
    Ok(None)
}

/// Checks that the world is alive; true when it is gone for good (away for longer than
/// [`Endpoint::world_return`]), saying when it goes away and when it is back.
fn world_gone(ep: &mut Endpoint<'_>, world_name: &str, watchers: u32) -> Result<bool, LoopError> {
    let start = Instant::now();
    let world_alive = ep.t.is_alive(world_name)?;
    ep.world_checked = Instant::now();
    // From this check's cost, not the dearest ever: one slow check on a busy host (the end of
    // a run, when hundreds of processes leave at once) would otherwise space every later one
    // out by seconds.
    ep.world_check_every = WORLD_CHECK_MIN.max(start.elapsed() * 10 * watchers.max(1));
    let was_away = ep.world_away_since;
    let ended = !world_alive && ep.past_world_end(ep.world_checked);
    let gone = world_gone_for_good(
        &mut ep.world_away_since,
        world_alive,
        ep.world_checked,
        ep.world_return,
    ) || ended;
    match (was_away, ep.world_away_since) {
        (None, Some(_)) if !gone => tracing::warn!(
            waits_s = ep.world_return.as_secs(),
            "the world is not alive; waiting for it to come back (a partition heals)"
        ),
        (Some(since), None) => world_back(since),
        _ => {}
    }
    Ok(gone)
}

fn world_back(away_since: Instant) {
    tracing::warn!(
        away_s = away_since.elapsed().as_secs_f64(),
        "the world is alive again"
    );
}

/// Whether a world found `alive` (or not) by a check at `now` is gone for good: not alive for
/// longer than `patience` since `away_since`, which this keeps (None while it is alive). With no
/// patience the first check that misses it is the end.
pub fn world_gone_for_good(
    away_since: &mut Option<Instant>,
    alive: bool,
    now: Instant,
    patience: Duration,
) -> bool {
    if alive {
        *away_since = None;
        return false;
    }
    let since = *away_since.get_or_insert(now);
    now.duration_since(since) >= patience
}

/// Waits until `deadline` for a message of `tick` that `want` accepts, keeping other messages of
/// the tick (or later) in `inbox`. A newer frame or directive ends the wait
/// ([`Waited::Preempted`]).
pub fn wait_for(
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
                if h.tick == tick && tick_orders(&m) {
                    // The tick's directive again: someone misses what this process already
                    // sent for it (a follower that subscribed to its leader this tick).
                    for (topic, msg) in resend {
                        ep.send(topic, tick, msg)?;
                    }
                    continue;
                }
                if h.tick > tick && tick_orders(&m) {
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
pub type Sent = Vec<(String, Message)>;

/// Whether the coordinator waits for a robot's û this tick: a member of an assembly (its QP
/// needs every member's) or a mover (only a `Dock` task reports robots in the way).
pub fn coordinator_reads_uhat(task: &Task, member: bool) -> bool {
    member || matches!(task, Task::Dock { .. })
}

/// The coordinator's orders of a tick: its directive or an agent's sight of it.
fn tick_orders(m: &Message) -> bool {
    matches!(m, Message::Directive { .. } | Message::AgentSight { .. })
}

/// Waits for an agent's sight of a tick after `after` (or a re-sent one of `after` itself, which
/// asks for the last messages again), with when it came. None when no first sight comes for
/// `patience`, or once a world that was running has not been alive for the endpoint's
/// `world_return`. After the first sight no patience runs out while the world is alive: a
/// robot that rests gets no sight for as long as it stands still, minutes in a long formation.
/// Other messages go to `inbox`.
pub fn next_sight(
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
        matches!(m, Message::AgentSight { .. }) && after.is_none_or(|a| h.tick > a)
    }) {
        let (h, m) = inbox.remove(k);
        return Ok(Some((h.tick, Instant::now(), m)));
    }
    await_event(
        ep,
        world_name,
        after.map(|_| watchers),
        if after.is_some() {
            RESTING_PATIENCE
        } else {
            patience
        },
        waiting,
        |ep, ev| match ev {
            Event::Msg(h, m @ Message::AgentSight { .. }) if newer(&h) => {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_world_away_is_gone_for_good_only_after_its_patience() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let patience = Duration::from_secs(1);
        let mut away = None;
        assert!(!world_gone_for_good(&mut away, true, at(0), patience));
        assert_eq!(away, None);
        // Away: it may come back until the patience has passed since the first miss.
        assert!(!world_gone_for_good(&mut away, false, at(200), patience));
        assert_eq!(away, Some(at(200)));
        assert!(!world_gone_for_good(&mut away, false, at(1100), patience));
        // Back: the next absence counts from its own start.
        assert!(!world_gone_for_good(&mut away, true, at(1150), patience));
        assert_eq!(away, None);
        assert!(!world_gone_for_good(&mut away, false, at(1400), patience));
        assert!(!world_gone_for_good(&mut away, false, at(2399), patience));
        assert!(world_gone_for_good(&mut away, false, at(2400), patience));
    }

    #[test]
    fn without_patience_the_first_miss_is_the_end() {
        let mut away = None;
        let now = Instant::now();
        assert!(!world_gone_for_good(&mut away, true, now, Duration::ZERO));
        assert!(world_gone_for_good(&mut away, false, now, Duration::ZERO));
    }
}
