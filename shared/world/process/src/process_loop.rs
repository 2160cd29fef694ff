//! The world process's loop: it owns the bodies and the clock. Each tick it publishes the pose
//! frame, collects the tick's commands and directive — [`LockStep`] waits for every live
//! agent, [`RealTime`] takes what came within the control period — and steps the bodies
//! ([`Bodies`]: simulated, or real robots).

use crate::bodies::Bodies;
use crate::role::WorldRole;
use crate::summary::{Summary, Trajectory};
use crate::tap::{Seen, Tap};
use puzzle_coordinator::StepReport;
use puzzle_process::loops::{
    Clock, Dropped, Endpoint, Event, Latency, LiveAgents, LoopError, LoopSettings, live_agents,
    robot_ids, scenario_hash,
};
use puzzle_shared::{Pwm, RobotId, Scenario, Step, StepKind, StepOutcome};
use puzzle_transport::wire::{
    Command, Directive, Header, Message, PoseFrame, StepRecord, WORLD_SENDER,
};
use puzzle_transport::{Transport, names};
use std::time::{Duration, Instant};

/// How many ticks' frame times the world keeps to time late commands by (160 ms at 100 Hz,
/// past the 100 ms a command stays fresh).
const SENT_KEPT: usize = 16;

/// How many times the world sends its last pose frame again once the sequence is over (see
/// [`WorldLoop::linger`]): with 1 % of datagrams lost, all of six are lost about once in 10¹².
const OVER_RESENDS: usize = 5;

/// What the world process reports when it stops.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WorldReport {
    pub summary: Summary,
    /// Poses sampled at 10 Hz, for pictures.
    #[serde(skip)]
    pub trajectory: Trajectory,
    pub clock: Clock,
    /// Commands of a live agent that did not come in time for their tick (lock-step: within the
    /// timeout; real time: before the tick's step).
    pub missed_commands: u64,
    /// The same per robot, by robot id (the robots behind a slow or lossy link stand out).
    pub missed_by_robot: std::collections::BTreeMap<RobotId, u64>,
    /// Real time: ticks the world itself started more than one period late.
    pub overruns: u64,
    /// Seconds from the world's start to its first tick: its own set-up, then waiting for the
    /// other processes to be ready.
    pub startup_s: f64,
    /// From a pose frame's publication to the world's receipt of a robot's command for it (one
    /// that came after its tick too: the first for its tick, newer than any before).
    pub latency_us: Latency,
    /// The same per robot, by robot id (an agent on another host against one on this host).
    pub latency_by_robot_us: std::collections::BTreeMap<RobotId, Latency>,
    /// Robots the goal was formed without at the end: their agent was lost.
    pub left_out: Vec<RobotId>,
    /// The goal formed without the robots in `left_out` (the whole goal when it is empty).
    pub formed_without_left_out: bool,
    pub dropped: Dropped,
    /// The run ended on an emergency stop (`puzzle stop`) or an interrupt.
    pub stopped: bool,
}

/// What the world knows of the coordinator's latest directive.
#[derive(Debug, Clone, Default)]
struct Progress {
    formed: bool,
    pairs: (u32, u32),
    left_out: Vec<RobotId>,
    /// The sequence is over (the run ends), and whether every step was done.
    over: bool,
    completed: bool,
    /// The steps finished so far.
    steps: Vec<StepRecord>,
}

/// The step reports of a run from what the coordinator's last directive said, as the closed
/// loop makes them: the finished steps, and the one still running reported as timed out. (A
/// failed step's reason stays with the coordinator, which logs it.)
fn step_reports(sequence: &[Step], seen: &Progress, sim_time_s: f64) -> Vec<StepReport> {
    let mut out: Vec<StepReport> = sequence
        .iter()
        .zip(&seen.steps)
        .map(|(st, r)| StepReport {
            step: r.kind,
            outcome: r.outcome,
            started_s: r.started_s,
            duration_s: r.duration_s,
            note: if r.outcome == StepOutcome::TimedOut {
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
            step: st.action.kind(),
            outcome: StepOutcome::TimedOut,
            started_s: (started_s * 1e6).round() / 1e6,
            duration_s: ((sim_time_s - started_s) * 1e6).round() / 1e6,
            note: format!("not done within {} s", st.time_limit_s),
        });
    }
    out
}

/// In real time, how long the world lets commands gather after one came before it takes the
/// next (see [`RealTime::collect`]).
const GATHER_COMMANDS: Duration = Duration::from_micros(500);

/// In lock-step, how long the world lets commands gather after one came while others are still
/// missing (see [`LockStep::collect`]); the tick ends at most this much after its last command.
const GATHER_LOCKSTEP: Duration = Duration::from_micros(200);

/// What has come for the tick being collected.
struct TickInbox {
    tick: u64,
    /// The tick's pose frame, as sent (lock-step sends it again while it waits).
    frame: Message,
    sent: Instant,
    /// The tick's command of each robot.
    pwm: Vec<Option<Pwm>>,
    /// This tick's directive: in lock-step the world steps only once it has it, so a release it
    /// carries acts on this tick, as in `simulate`.
    directive_seen: bool,
    /// The robots the tick's directive lists as resting: their agents send nothing.
    resting: Vec<bool>,
    live: LiveAgents,
}

impl TickInbox {
    /// Whether robot `k`'s command is still awaited: its agent is alive, it has not come, and
    /// the robot does not rest.
    fn awaits(&self, k: usize) -> bool {
        self.live[k] && self.pwm[k].is_none() && !self.resting[k]
    }
}

/// The world process's state between ticks.
struct WorldLoop<'a, 't, 'b> {
    s: &'a Scenario,
    cfg: &'a LoopSettings,
    ep: Endpoint<'t>,
    world: &'b mut dyn Bodies,
    ids: Vec<RobotId>,
    frames: String,
    missed: u64,
    /// The same per robot (by index).
    robot_missed: Vec<u64>,
    overruns: u64,
    latency: Vec<u64>,
    /// The same samples per robot (by index).
    robot_latency: Vec<Vec<u64>>,
    seen: Progress,
    /// The newest command of each robot and its tick (real time reuses it while it is fresh).
    newest: Vec<Option<(u64, Pwm)>>,
    /// When the frames of the last [`SENT_KEPT`] ticks were sent: a command that comes after its
    /// tick (real time, over a slow link) is timed from its own frame too.
    sent_at: std::collections::VecDeque<(u64, Instant)>,
    /// Since when no coordinator has been alive (lock-step holds its clock meanwhile).
    coordinator_gone: Option<Instant>,
    trajectory: Trajectory,
    /// With a tap: what came since it was last handed the messages (None: no tap).
    tapped: Option<Vec<(Header, Message)>>,
    handed: Seen,
    /// An emergency stop came (the bodies are braked; the run ends after this tick).
    stopped: bool,
}

/// The world process over the simulated bodies: owns them and the clock.
pub fn run_world(
    s: &Scenario,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
    progress: impl FnMut(u64, u32, u32),
) -> Result<WorldReport, LoopError> {
    run_world_on(s, t, cfg, &mut WorldRole::new(s), progress, None)
}

/// The world process over any bodies (real robots: `puzzle world --hardware`), handing every
/// message of the swarm the world sees to `tap` when there is one (its pose frames, and with a
/// tap it also listens to every agent's û and u* and the coordinator's status). Real robots
/// run in real time only: their clock cannot be held.
pub fn run_world_on(
    s: &Scenario,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
    bodies: &mut dyn Bodies,
    mut progress: impl FnMut(u64, u32, u32),
    mut tap: Option<&mut dyn Tap>,
) -> Result<WorldReport, LoopError> {
    let started_at = Instant::now();
    let mut w = WorldLoop::new(s, t, cfg, bodies, tap.is_some())?;
    w.await_quorum()?;
    let startup = started_at.elapsed();
    let max_ticks = s.max_ticks();
    let sample_every = (s.world.control_rate_hz / 10.0).round().max(1.0) as u64;
    let mut real_time = RealTime::new(s.dt());
    let mut silent_since: Option<Instant> = None;
    let mut tick = 0u64;
    while tick <= max_ticks {
        if tick.is_multiple_of(sample_every) {
            w.sample(tick);
        }
        let mut inbox = w.begin_tick(tick)?;
        match cfg.clock {
            Clock::LockStep => LockStep::collect(&mut w, &mut inbox)?,
            Clock::RealTime => real_time.collect(&mut w, &mut inbox)?,
        }
        if let Some(tap) = tap.as_deref_mut() {
            w.hand_over(tap, tick);
        }
        if w.seen.over
            || w.stopped
            || w.world.interrupted()
            || w.coordinator_gone
                .is_some_and(|t| t.elapsed() > cfg.startup_patience)
        {
            if w.seen.over && cfg.clock == Clock::RealTime {
                w.linger(tick, &inbox.frame, real_time.period)?;
            }
            break;
        }
        if cfg.clock == Clock::RealTime {
            real_time.after_tick(&mut w, &inbox);
        }
        if inbox.live.live.iter().all(|l| !l) {
            silent_since.get_or_insert_with(Instant::now);
        } else {
            silent_since = None;
        }
        if silent_since.is_some_and(|t| t.elapsed() > cfg.startup_patience) {
            break; // nobody to drive: give up rather than tick through the time limit
        }
        w.step(&inbox);
        tick += 1;
        if tick.is_multiple_of(s.world.control_rate_hz.round().max(1.0) as u64) {
            progress(tick, w.seen.pairs.0, w.seen.pairs.1);
        }
    }
    Ok(w.report(tick, startup))
}

impl<'a, 't, 'b> WorldLoop<'a, 't, 'b> {
    /// Counts the commands of live agents that did not come for the tick, in all and per robot.
    fn count_missed(&mut self, inbox: &TickInbox) {
        // A resting robot sends nothing by design (one that rests before its agent ever sent a
        // command stands still).
        for k in (0..self.ids.len()).filter(|&k| inbox.awaits(k)) {
            self.missed += 1;
            self.robot_missed[k] += 1;
        }
    }

    fn new(
        s: &'a Scenario,
        t: &'t mut dyn Transport,
        cfg: &'a LoopSettings,
        world: &'b mut dyn Bodies,
        tapping: bool,
    ) -> Result<Self, LoopError> {
        let ids = robot_ids(s);
        t.declare_alive(&names::alive_world(&cfg.swarm))?;
        for &id in &ids {
            t.subscribe(&names::agent_command(&cfg.swarm, id))?;
            if tapping {
                t.subscribe(&names::agent_uhat(&cfg.swarm, id))?;
                t.subscribe(&names::agent_lead(&cfg.swarm, id))?;
                t.subscribe(&names::agent_ustar(&cfg.swarm, id))?;
            }
        }
        t.subscribe(&names::coordinator_directive(&cfg.swarm))?;
        if tapping {
            t.subscribe(&names::coordinator_status(&cfg.swarm))?;
        }
        t.subscribe(&names::emergency_stop(&cfg.swarm))?;
        t.advertise(&names::world_poses(&cfg.swarm), 0)?;
        let n = ids.len();
        Ok(Self {
            s,
            cfg,
            ep: Endpoint::new(t, WORLD_SENDER, scenario_hash(s), cfg.spin),
            world,
            ids,
            frames: names::world_poses(&cfg.swarm),
            missed: 0,
            robot_missed: vec![0; s.robots.len()],
            overruns: 0,
            latency: Vec::new(),
            robot_latency: vec![Vec::new(); s.robots.len()],
            seen: Progress::default(),
            newest: vec![None; n],
            sent_at: std::collections::VecDeque::with_capacity(SENT_KEPT),
            coordinator_gone: None,
            trajectory: Trajectory::default(),
            tapped: tapping.then(Vec::new),
            handed: Seen::default(),
            stopped: false,
        })
    }

    /// Hands the tap what came since the last time, and forgets re-sends older than `tick`.
    fn hand_over(&mut self, tap: &mut dyn Tap, tick: u64) {
        if let Some(tapped) = self.tapped.as_mut() {
            for (h, m) in tapped.drain(..) {
                tap.message(h, m);
            }
        }
        self.handed.advance(tick);
    }

    /// Keeps a message for the tap, the first time it comes.
    fn keep(&mut self, h: &Header, m: &Message) {
        if let Some(tapped) = self.tapped.as_mut()
            && self.handed.first(h, m)
        {
            tapped.push((*h, m.clone()));
        }
    }

    /// A run starts when every agent and the coordinator are there, or when none of the missing
    /// has appeared for `quorum_patience` (then it starts with whoever came).
    fn await_quorum(&mut self) -> Result<(), LoopError> {
        let (cfg, ids) = (self.cfg, &self.ids);
        let n = ids.len();
        let mut arrived = Instant::now();
        let mut present = 0;
        let mut said = Instant::now() - Duration::from_secs(60);
        while arrived.elapsed() < cfg.quorum_patience && !self.world.interrupted() {
            let (live, has_coordinator) = live_agents(&mut *self.ep.t, &cfg.swarm, ids)?;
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
        Ok(())
    }

    /// Records the poses of `tick` for the picture.
    fn sample(&mut self, tick: u64) {
        self.trajectory.times.push(tick as f64 * self.s.dt());
        self.trajectory.poses.push(self.world.poses());
    }

    /// The sequence is over: the last tick's pose frame again, [`OVER_RESENDS`] times a period
    /// apart, before the world ends. Each makes the coordinator send that tick's sights again,
    /// the ones that tell every agent the run is over; an agent behind a lossy link that lost
    /// the one sight took the silent world for one cut off by a partition, waited a minute for
    /// it to come back and then left with a failure (one run of the 1 %-loss hosts test).
    fn linger(&mut self, tick: u64, frame: &Message, period: Duration) -> Result<(), LoopError> {
        for _ in 0..OVER_RESENDS {
            std::thread::sleep(period);
            self.ep.send(&self.frames, tick, frame)?;
        }
        Ok(())
    }

    /// Publishes the tick's pose frame, with which agents are alive now (and whose robots the
    /// bodies can drive: a robot the tracker lost is not available, as if its agent were gone).
    fn begin_tick(&mut self, tick: u64) -> Result<TickInbox, LoopError> {
        let mut live = LiveAgents::new(&mut *self.ep.t, &self.cfg.swarm, &self.ids)?;
        for (l, a) in live.live.iter_mut().zip(self.world.available()) {
            *l &= a;
        }
        let frame = Message::from(PoseFrame {
            scenario_hash: self.ep.hash,
            lockstep: self.cfg.clock == Clock::LockStep,
            poses: self.world.poses(),
            live: live.live.clone(),
            fallen: self.world.fallen(),
        });
        self.ep.send(&self.frames, tick, &frame)?;
        let header = Header {
            sender: WORLD_SENDER,
            seq: self.ep.seq,
            tick,
        };
        self.keep(&header, &frame);
        let sent = Instant::now();
        if self.sent_at.len() == SENT_KEPT {
            self.sent_at.pop_front();
        }
        self.sent_at.push_back((tick, sent));
        Ok(TickInbox {
            tick,
            frame,
            sent,
            pwm: vec![None; self.ids.len()],
            directive_seen: false,
            resting: vec![false; self.ids.len()],
            live,
        })
    }

    /// Takes one received item; true when it was a command of one of the scenario's robots.
    fn on_event(&mut self, inbox: &mut TickInbox, ev: Event) -> bool {
        if let Event::Msg(h, m) = &ev {
            self.keep(h, m);
        }
        match ev {
            Event::Msg(h, Message::Command(c)) => self.on_command(inbox, &h, c),
            Event::Msg(h, Message::Directive(d)) if h.tick == inbox.tick => {
                self.on_directive(inbox, d);
                false
            }
            // Subscribed only for the tap.
            Event::Msg(_, Message::UHat(_) | Message::UStar(_) | Message::Status(_))
                if self.tapped.is_some() =>
            {
                false
            }
            Event::Msg(_, Message::Stop(_)) => {
                if !self.stopped {
                    tracing::warn!("emergency stop: every robot brakes, the run ends");
                    self.world.emergency_stop();
                    self.stopped = true;
                }
                false
            }
            _ => {
                self.ep.dropped.stale += 1;
                false
            }
        }
    }

    /// A robot's command: this tick's drives the step; any not newer than this tick is kept as
    /// the robot's newest (real time reuses it while it is fresh).
    fn on_command(&mut self, inbox: &mut TickInbox, h: &Header, c: Command) -> bool {
        let Some(k) = self.ids.iter().position(|&i| i == c.robot) else {
            self.ep.dropped.foreign += 1;
            return false;
        };
        let p = c.pwm;
        let tick = inbox.tick;
        if h.tick == tick {
            if inbox.pwm[k].is_none() {
                let us = inbox.sent.elapsed().as_micros() as u64;
                self.latency.push(us);
                self.robot_latency[k].push(us);
            }
            inbox.pwm[k] = Some(p);
            if !self.stopped {
                self.world.command(k, tick, p);
            }
        } else {
            self.ep.dropped.stale += 1;
            // Late, but the first for its tick and newer than any before: timed from its own
            // frame (the step already counted it missed).
            let first = h.tick < tick && self.newest[k].is_none_or(|(t, _)| h.tick > t);
            if first && let Some((_, at)) = self.sent_at.iter().find(|(t, _)| *t == h.tick) {
                let us = at.elapsed().as_micros() as u64;
                self.latency.push(us);
                self.robot_latency[k].push(us);
            }
        }
        if h.tick <= tick && self.newest[k].is_none_or(|(t, _)| h.tick >= t) {
            self.newest[k] = Some((h.tick, p));
        }
        true
    }

    /// The tick's directive: the coordinator's decoupling acts before this tick's step, as in
    /// `simulate` (a directive sent again releases nothing more), and its progress is kept.
    fn on_directive(&mut self, inbox: &mut TickInbox, directive: Directive) {
        let Directive {
            formed,
            pairs_done,
            pairs_goal,
            left_out,
            release,
            resting,
            over,
            completed,
            steps,
            ..
        } = directive;
        inbox.directive_seen = true;
        let n = self.ids.len();
        let robots: Vec<usize> = release.iter().map(|r| r.get()).filter(|&r| r < n).collect();
        if !robots.is_empty() {
            self.world.release(&robots);
        }
        // A resting robot's agent is not woken: its last command is its command of this tick,
        // as in `simulate`.
        for k in resting.iter().map(|r| r.get()).filter(|&k| k < n) {
            inbox.resting[k] = true;
            if let (None, Some((_, p))) = (inbox.pwm[k], self.newest[k]) {
                inbox.pwm[k] = Some(p);
                self.newest[k] = Some((inbox.tick, p));
                if !self.stopped {
                    self.world.command(k, inbox.tick, p);
                }
            }
        }
        self.seen = Progress {
            formed,
            pairs: (pairs_done, pairs_goal),
            left_out,
            over,
            completed,
            steps,
        };
    }

    /// Steps the bodies: a robot without this tick's command keeps a fresh one (real time), else
    /// stops.
    fn step(&mut self, inbox: &TickInbox) {
        let stale_ticks = (self.cfg.stale_after.as_secs_f64() / self.s.dt()).floor() as u64;
        let reuse = self.cfg.clock == Clock::RealTime;
        let pwm: Vec<Option<Pwm>> = (0..self.ids.len())
            .map(|k| {
                inbox.pwm[k].or(match self.newest[k] {
                    Some((t, p)) if reuse && inbox.tick.saturating_sub(t) <= stale_ticks => Some(p),
                    _ => None,
                })
            })
            .collect();
        self.world.step(&pwm);
    }

    /// The report after `ticks` ticks.
    fn report(mut self, ticks: u64, startup: Duration) -> WorldReport {
        let s = self.s;
        self.sample(ticks);
        let stats = self.world.counts();
        let sim_time_s = (ticks as f64 * s.dt() * 1e6).round() / 1e6;
        let steps = step_reports(&s.sequence(), &self.seen, sim_time_s);
        let summary = Summary {
            formed: steps
                .iter()
                .any(|r| r.step == StepKind::Form && r.outcome == StepOutcome::Done),
            sim_time_s,
            ticks,
            pairs_formed: self.seen.pairs.0 as usize,
            pairs_goal: self.seen.pairs.1 as usize,
            coupling_breaks: stats.breaks,
            releases: stats.releases,
            collisions: stats.collisions,
            falls: stats.falls,
            latched_pairs: stats.latched,
            final_poses: self.world.poses().iter().map(|p| p.to_array()).collect(),
            stalls: Vec::new(),
            completed: self.seen.over && self.seen.completed,
            steps,
        };
        WorldReport {
            summary,
            trajectory: self.trajectory,
            clock: self.cfg.clock,
            missed_commands: self.missed,
            missed_by_robot: self.ids.iter().copied().zip(self.robot_missed).collect(),
            overruns: self.overruns,
            startup_s: (startup.as_secs_f64() * 1e3).round() / 1e3,
            latency_us: Latency::of(self.latency),
            latency_by_robot_us: self
                .ids
                .iter()
                .copied()
                .zip(self.robot_latency.into_iter().map(Latency::of))
                .collect(),
            formed_without_left_out: self.seen.formed,
            left_out: self.seen.left_out,
            dropped: self.ep.dropped,
            stopped: self.stopped || self.world.interrupted(),
        }
    }
}

/// Lock-step: the world steps once every live agent has sent its command for the tick and the
/// coordinator its directive; it holds its clock while no coordinator is alive.
struct LockStep;

impl LockStep {
    fn collect(w: &mut WorldLoop<'_, '_, '_>, inbox: &mut TickInbox) -> Result<(), LoopError> {
        let (cfg, n, tick) = (w.cfg, w.ids.len(), inbox.tick);
        let mut started = Instant::now();
        let mut last_send = Instant::now();
        loop {
            let waiting = (0..n).any(|k| inbox.awaits(k))
                || (inbox.live.coordinator && !inbox.directive_seen);
            if !waiting || w.seen.over {
                return Ok(());
            }
            // The clock holds while no coordinator is alive: a new one takes over the tick.
            if inbox.live.coordinator {
                w.coordinator_gone = None;
            } else {
                started = Instant::now();
                let since = *w.coordinator_gone.get_or_insert_with(Instant::now);
                if since.elapsed() > cfg.startup_patience {
                    return Ok(());
                }
            }
            if started.elapsed() > cfg.tick_timeout_at(tick) {
                let late: Vec<u32> = (0..n)
                    .filter(|&k| inbox.awaits(k))
                    .map(|k| w.ids[k].0)
                    .collect();
                tracing::warn!(
                    tick,
                    robots = ?late,
                    directive = inbox.directive_seen,
                    "lock-step tick timed out: these robots drive zero this tick"
                );
                w.count_missed(inbox);
                return Ok(());
            }
            inbox.live.refresh(&mut *w.ep.t, &cfg.swarm, &w.ids)?;
            if last_send.elapsed() > cfg.resend_every {
                w.ep.send(&w.frames, tick, &inbox.frame)?;
                last_send = Instant::now();
            }
            if let Some(ev) = w.ep.next(Instant::now() + Duration::from_millis(10))?
                && w.on_event(inbox, ev)
                && (0..n).any(|k| inbox.awaits(k))
            {
                // As in real time: let the other agents' commands gather, then take all that
                // came without blocking, rather than wake once per robot (with 256 agents on
                // two cores those wake-ups were a third of the world's time).
                std::thread::sleep(GATHER_LOCKSTEP);
                while let Some(ev) = w.ep.next(Instant::now())? {
                    w.on_event(inbox, ev);
                }
            }
        }
    }
}

/// Real time: the world steps every control period on the wall clock with the commands that
/// came for the tick, and restarts its clock when it falls more than a period behind.
struct RealTime {
    t0: Instant,
    period: Duration,
}

impl RealTime {
    fn new(dt: f64) -> Self {
        Self {
            t0: Instant::now(),
            period: Duration::from_secs_f64(dt),
        }
    }

    /// When tick `tick` steps.
    fn step_at(&self, tick: u64) -> Instant {
        self.t0 + self.period.mul_f64((tick + 1) as f64)
    }

    fn collect(
        &self,
        w: &mut WorldLoop<'_, '_, '_>,
        inbox: &mut TickInbox,
    ) -> Result<(), LoopError> {
        let n = w.ids.len();
        let step_at = self.step_at(inbox.tick);
        // Messages taken after the period ended, while taking what had come.
        let mut drained: Option<usize> = None;
        // Commands were let gather and are being taken without blocking.
        let mut gathered = false;
        loop {
            if Instant::now() >= step_at && drained.is_none() {
                // The period is over: what has already come still counts (the world may have
                // been busy when it came), then the world steps.
                drained = Some(0);
            }
            let deadline = if drained.is_some() || gathered {
                Instant::now()
            } else {
                step_at
            };
            let Some(ev) = w.ep.next(deadline)? else {
                if drained.is_some() {
                    return Ok(());
                }
                gathered = false; // all that gathered is taken: block for the next
                continue;
            };
            if let Some(d) = drained.as_mut() {
                *d += 1;
                if *d > 4 * n {
                    return Ok(()); // a flood of messages does not hold the clock
                }
            }
            if w.on_event(inbox, ev) && drained.is_none() && !gathered {
                // Let the other agents' commands gather, then take all that came without
                // blocking: one wake-up per robot and tick was most of the world's time with 64
                // agents. Latency is measured as taken, so up to this much late.
                let left = step_at.saturating_duration_since(Instant::now());
                std::thread::sleep(GATHER_COMMANDS.min(left));
                gathered = true;
            }
        }
    }

    /// Counts the tick's missing commands, and restarts the clock from now when the world fell
    /// more than a period behind rather than step the missed ticks back to back.
    fn after_tick(&mut self, w: &mut WorldLoop<'_, '_, '_>, inbox: &TickInbox) {
        w.count_missed(inbox);
        if Instant::now() > self.step_at(inbox.tick) + self.period {
            w.overruns += 1;
            self.t0 = Instant::now() - self.period.mul_f64((inbox.tick + 1) as f64);
        }
    }
}
