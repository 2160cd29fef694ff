//! The coordinator process's loop: Alg. 3 and one QP per assembly per tick. For each pose frame
//! it publishes the directive (and, every `status_every`, the swarm's status), collects the û it
//! acts on and sends each member of an assembly its u*.

use crate::role::CoordinatorRole;
use puzzle_coordinator::Decision;
use puzzle_coordinator::schedule::Stall;
use puzzle_process::loops::{
    Dropped, Endpoint, Event, Frame, LiveAgents, LoopError, LoopSettings, Sent,
    coordinator_reads_uhat, next_frame, robot_ids, scenario_hash,
};
use puzzle_shared::{RobotId, RobotKind, Scenario, Sight, StepKind, StepOutcome, Twist};
use puzzle_transport::wire::{
    AgentSight, COORDINATOR_SENDER, Message, RobotStatus, Status, UHat, UStar,
};
use puzzle_transport::{Transport, names};
use std::time::{Duration, Instant};

/// The coordinator process's state between frames.
struct CoordinatorLoop<'a, 't> {
    s: &'a Scenario,
    cfg: &'a LoopSettings,
    ep: Endpoint<'t>,
    role: CoordinatorRole,
    ids: Vec<RobotId>,
    directive_topic: String,
    status_topic: String,
    /// Each robot's sight and u* topic, built once.
    sight_topics: Vec<String>,
    ustar_topics: Vec<String>,
    period: Duration,
    /// The movers that reported robots in their way last tick.
    blocked: Vec<(usize, Vec<usize>)>,
    /// The last tick's directive and the sights and u* messages sent for it.
    last: Option<(u64, Message, Sent)>,
    last_status: Instant,
    live_before: Option<Vec<bool>>,
    /// Steps already logged as having ended the sequence (by start time).
    logged_ends: Vec<u64>,
    last_step: Option<StepKind>,
}

/// The coordinator process: Alg. 3 and one QP per assembly per tick.
/// `stalled` is told every pair that stalled so far whenever another one does (to keep them:
/// the process's only other record of them is its log).
pub fn run_coordinator(
    s: &Scenario,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
    stalled: &mut dyn FnMut(&[Stall]),
) -> Result<Dropped, LoopError> {
    let mut c = CoordinatorLoop::new(s, t, cfg)?;
    let world = names::alive_world(&cfg.swarm);
    loop {
        let wait = if c.last.is_none() {
            cfg.startup_patience
        } else {
            cfg.tick_timeout * 5
        };
        let Some(frame) = next_frame(
            &mut c.ep,
            &world,
            c.last.as_ref().map(|l| l.0),
            wait,
            |for_| tracing::info!(swarm = %cfg.swarm, waited_s = for_.as_secs(), "coordinator waiting for the world"),
            |ep, _, _| ep.dropped.stale += 1,
        )?
        else {
            return Ok(c.ep.dropped); // the world is gone
        };
        c.on_frame(frame, stalled)?;
    }
}

impl<'a, 't> CoordinatorLoop<'a, 't> {
    fn new(
        s: &'a Scenario,
        t: &'t mut dyn Transport,
        cfg: &'a LoopSettings,
    ) -> Result<Self, LoopError> {
        let ids = robot_ids(s);
        // Alive means ready: subscriptions first, so the world's start waits for them.
        t.subscribe(&names::world_poses(&cfg.swarm))?;
        for &id in &ids {
            t.subscribe(&names::agent_uhat(&cfg.swarm, id))?;
        }
        let directive_topic = names::coordinator_directive(&cfg.swarm);
        let status_topic = names::coordinator_status(&cfg.swarm);
        let sight_topics: Vec<String> = ids
            .iter()
            .map(|&id| names::agent_sight(&cfg.swarm, id))
            .collect();
        let ustar_topics: Vec<String> = ids
            .iter()
            .map(|&id| names::agent_ustar(&cfg.swarm, id))
            .collect();
        // Every topic this process publishes on, ready before the first tick: with 256 agents
        // on two cores, opening the robots' topics at their first sight made the first tick
        // take seconds.
        for topic in [&directive_topic, &status_topic]
            .into_iter()
            .chain(&sight_topics)
            .chain(&ustar_topics)
        {
            t.advertise(topic, 0)?;
        }
        t.declare_alive(&names::alive_coordinator(&cfg.swarm))?;
        // The plan is a function of the scenario (Alg. 2 on its start poses), so a restarted
        // coordinator makes the same assignment; C_conn, and so every pair already done, comes
        // from the poses of each frame (Alg. 1), never from memory.
        let role = CoordinatorRole::new(s).map_err(|e| LoopError::Plan(e.to_string()))?;
        Ok(Self {
            s,
            cfg,
            ep: Endpoint::new(t, COORDINATOR_SENDER, scenario_hash(s), cfg.spin),
            role,
            sight_topics,
            ustar_topics,
            ids,
            directive_topic,
            status_topic,
            period: Duration::from_secs_f64(s.dt()),
            blocked: Vec::new(),
            last: None,
            last_status: Instant::now() - cfg.status_every,
            live_before: None,
            logged_ends: Vec::new(),
            last_step: None,
        })
    }

    /// One pose frame: the tick's directive, status, û and u*.
    fn on_frame(
        &mut self,
        frame: Frame,
        stalled: &mut dyn FnMut(&[Stall]),
    ) -> Result<(), LoopError> {
        let (tick, n) = (frame.tick, self.ids.len());
        if let Some((lt, d, u)) = &self.last
            && *lt == tick
        {
            // The world asks again: re-send what this tick produced.
            let (d, u) = (d.clone(), u.clone());
            self.ep.send(&self.directive_topic, tick, &d)?;
            for (topic, m) in u {
                self.ep.send(&topic, tick, &m)?;
            }
            return Ok(());
        }
        if frame.poses.len() != n || frame.live.len() != n {
            self.ep.dropped.foreign += 1;
            return Ok(());
        }
        self.log_liveness(&frame);
        let fallen = if frame.fallen.len() == n {
            frame.fallen.clone()
        } else {
            vec![false; n]
        };
        let stalls_before = self.role.schedule.stalls().len();
        let decision = self
            .role
            .directive(&frame.poses, tick, &self.blocked, &frame.live, &fallen);
        for st in &self.role.schedule.stalls()[stalls_before..] {
            tracing::info!(tick = st.tick, pair = st.pair, mover = st.mover, reason = st.reason, why = st.why, swapped_with = ?st.swapped_with, "pair stalled; re-planned");
        }
        if self.role.schedule.stalls().len() > stalls_before {
            // Before the directive goes out, so in lock-step the world cannot end the run
            // before the stall is kept.
            stalled(self.role.schedule.stalls());
        }
        self.log_steps(tick);
        let cut = self.role.cut(tick, &frame.poses, &decision, &frame.live);
        let msg = self.directive_message(&frame, &decision, &cut.resting);
        self.ep.send(&self.directive_topic, tick, &msg)?;
        let mut sent = self.send_sights(&frame, cut.sights, &cut.resting)?;
        let over = self.role.sequence.is_over();
        if self.last_status.elapsed() >= self.cfg.status_every || over {
            self.publish_status(&frame, &decision, tick)?;
        }
        if over {
            self.last = Some((tick, msg, sent));
            return Ok(());
        }
        let Some(u_hat) = self.collect_uhat(&frame, &decision, &cut.resting, &msg, &sent)? else {
            self.last = Some((tick, msg, sent));
            return Ok(());
        };
        // Each member's u* on its own topic: only members of assemblies wake for it.
        let d = &decision.directive;
        for (r, u) in self.role.solve(
            &d.assemblies,
            &d.conn,
            &frame.poses,
            &u_hat,
            &d.tasks,
            &cut.resting,
        ) {
            let topic = self.ustar_topics[r.get()].clone();
            let ustar = Message::from(UStar {
                commands: vec![(r, u)],
            });
            self.ep.send(&topic, tick, &ustar)?;
            sent.push((topic, ustar));
        }
        self.last = Some((tick, msg, sent));
        Ok(())
    }

    /// Each robot's sight of the tick on its own topic (an agent reads only what its task
    /// needs), but for the robots that rest. Returns what was sent.
    fn send_sights(
        &mut self,
        frame: &Frame,
        sights: Vec<Sight>,
        resting: &[bool],
    ) -> Result<Sent, LoopError> {
        let sequence = &self.role.sequence;
        let (over, completed) = (sequence.is_over(), sequence.is_complete());
        let mut sent = Vec::with_capacity(self.ids.len());
        for (k, sight) in sights.into_iter().enumerate() {
            if resting[k] {
                continue;
            }
            let topic = self.sight_topics[k].clone();
            let m = Message::from(AgentSight {
                robot: self.ids[k],
                scenario_hash: self.ep.hash,
                lockstep: frame.lockstep,
                over,
                completed,
                sight,
            });
            self.ep.send(&topic, frame.tick, &m)?;
            sent.push((topic, m));
        }
        Ok(sent)
    }

    /// Logs the agents lost and back since the last frame.
    fn log_liveness(&mut self, frame: &Frame) {
        if self.live_before.as_ref() == Some(&frame.live) {
            return;
        }
        for k in 0..self.ids.len() {
            let was = self.live_before.as_ref().is_none_or(|l| l[k]);
            if was != frame.live[k] {
                tracing::info!(
                    robot = %self.ids[k],
                    alive = frame.live[k],
                    tick = frame.tick,
                    "agent {}; re-planning",
                    if frame.live[k] { "back" } else { "lost" }
                );
            }
        }
        self.live_before = Some(frame.live.clone());
    }

    /// Logs a step that ended the sequence, and every change of step.
    fn log_steps(&mut self, tick: u64) {
        let sequence = &self.role.sequence;
        for r in sequence.reports() {
            if r.outcome != StepOutcome::Done && !self.logged_ends.contains(&r.started_s.to_bits())
            {
                self.logged_ends.push(r.started_s.to_bits());
                tracing::warn!(step = %r.step, outcome = ?r.outcome, note = %r.note, "step ended the sequence");
            }
        }
        let now_step = sequence.current().map(|st| st.action.kind());
        if now_step != self.last_step {
            tracing::info!(tick, from = ?self.last_step.map(StepKind::name), to = ?now_step.map(StepKind::name), "step");
            self.last_step = now_step;
        }
    }

    /// The directive answering `frame`.
    fn directive_message(&self, frame: &Frame, decision: &Decision, resting: &[bool]) -> Message {
        Message::from(self.role.directive_message(
            self.ep.hash,
            frame.lockstep,
            &frame.poses,
            decision,
            &self.ids,
            resting,
        ))
    }

    /// The swarm's status for `puzzle status`.
    fn publish_status(
        &mut self,
        frame: &Frame,
        decision: &Decision,
        tick: u64,
    ) -> Result<(), LoopError> {
        let (d, schedule, ids) = (&decision.directive, &self.role.schedule, &self.ids);
        let robots = (0..ids.len())
            .map(|r| RobotStatus {
                id: ids[r],
                pilot: self.s.robots[r].kind == RobotKind::Pilot,
                alive: frame.live[r],
                busy: schedule.busy()[r],
                assembly: d.assembly_of[r].map(|a| a as u32),
                pairs: d.conn.iter().filter(|c| c.a == r || c.b == r).count() as u32,
            })
            .collect();
        let status = Message::from(Status {
            formed: schedule.is_formed(),
            pairs_done: schedule.pairs_done() as u32,
            pairs_goal: schedule.plan().pairs.len() as u32,
            left_out: schedule.left_out().iter().map(|&r| ids[r]).collect(),
            robots,
        });
        self.ep.send(&self.status_topic, tick, &status)?;
        self.last_status = Instant::now();
        Ok(())
    }

    /// Collects the û of this tick that the coordinator acts on (a robot without one: û = 0),
    /// keeping the movers' reports of robots in their way. None when a newer frame came first.
    fn collect_uhat(
        &mut self,
        frame: &Frame,
        decision: &Decision,
        resting: &[bool],
        msg: &Message,
        sights: &Sent,
    ) -> Result<Option<Vec<Twist>>, LoopError> {
        let (cfg, tick, n) = (self.cfg, frame.tick, self.ids.len());
        let d = &decision.directive;
        let mut u_hat: Vec<Option<Twist>> = vec![None; n];
        let mut reported: Vec<(usize, Vec<usize>)> = Vec::new();
        let mut last_send = Instant::now();
        let deadline = if frame.lockstep {
            Instant::now() + cfg.tick_timeout_at(tick)
        } else {
            // Leave the agents of assemblies half a period to act on u*.
            frame.at + self.period / 2
        };
        // Which agents are alive is the frame's (the world's at the tick's start) until a wait
        // outlasts a resend interval; only then does the coordinator list the live agents
        // itself, and only in lock-step, where an agent that died mid-tick would otherwise hold
        // the tick for its whole timeout (in real time the wait ends at half a period anyway).
        // Listing every tick cost nothing in steady state, but the first listings of 258 nodes
        // took 70-80 ms each while 256 agents ran their first ticks, and every robot missed the
        // first four ticks at 30 Hz.
        let mut live: Option<LiveAgents> = None;
        let mut preempted = false;
        let reads: Vec<bool> = (0..n)
            .map(|k| !resting[k] && coordinator_reads_uhat(&d.tasks[k], d.assembly_of[k].is_some()))
            .collect();
        let awaited = |k: usize, live: &Option<LiveAgents>, u_hat: &[Option<Twist>]| {
            reads[k] && frame.live[k] && live.as_ref().is_none_or(|l| l[k]) && u_hat[k].is_none()
        };
        let begun = Instant::now();
        while (0..n).any(|k| awaited(k, &live, &u_hat)) && Instant::now() < deadline {
            if frame.lockstep && last_send.elapsed() > cfg.resend_every {
                // Every sight again, not only those of the robots awaited: a leader whose û
                // came sends it again to a follower that subscribed to it late.
                self.ep.send(&self.directive_topic, tick, msg)?;
                for (topic, m) in sights {
                    self.ep.send(topic, tick, m)?;
                }
                last_send = Instant::now();
            }
            match live.as_mut() {
                Some(l) => l.refresh(&mut *self.ep.t, &cfg.swarm, &self.ids)?,
                None if frame.lockstep && begun.elapsed() > cfg.resend_every => {
                    live = Some(LiveAgents::new(&mut *self.ep.t, &cfg.swarm, &self.ids)?);
                }
                None => {}
            }
            let until = deadline.min(Instant::now() + Duration::from_millis(10));
            let Some(ev) = self.ep.next(until)? else {
                continue;
            };
            match ev {
                Event::Frame(f) if f.tick > tick => {
                    self.ep.pending = Some(f);
                    preempted = true;
                    break;
                }
                Event::Msg(
                    h,
                    Message::UHat(UHat {
                        robot,
                        u,
                        blocked_by,
                        ..
                    }),
                ) if h.tick == tick => {
                    if let Some(k) = self.ids.iter().position(|&i| i == robot) {
                        u_hat[k] = Some(u);
                        if !blocked_by.is_empty() {
                            reported.push((k, blocked_by.iter().map(|b| b.get()).collect()));
                        }
                    } else {
                        self.ep.dropped.foreign += 1;
                    }
                }
                Event::Frame(_) => {}
                _ => self.ep.dropped.stale += 1,
            }
        }
        if frame.lockstep && !preempted && Instant::now() >= deadline {
            let late: Vec<u32> = (0..n)
                .filter(|&k| awaited(k, &live, &u_hat))
                .map(|k| self.ids[k].0)
                .collect();
            tracing::warn!(tick, robots = ?late, "lock-step û timed out: these robots count as û = 0");
        }
        reported.sort_by_key(|r| r.0);
        self.blocked = reported;
        if preempted {
            return Ok(None);
        }
        Ok(Some(
            u_hat
                .into_iter()
                .map(|u| u.unwrap_or(Twist::ZERO))
                .collect(),
        ))
    }
}
