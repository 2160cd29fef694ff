//! One agent process's loop: its robot's control, tick by tick. For each sight it computes
//! û (after its leader's, when it follows one), sends it where it is read, waits for its u*
//! while it is a member of an assembly, and sends its wheel command to the world.

use crate::role::AgentRole;
use puzzle_process::loops::{
    Dropped, Endpoint, LoopError, LoopSettings, Sent, Waited, coordinator_reads_uhat, next_sight,
    robot_ids, scenario_hash, wait_for,
};
use puzzle_shared::{RobotId, RobotIndex, Scenario, Task, Twist};
use puzzle_transport::wire::{AgentSight, Command, Header, Message, UHat, UStar};
use puzzle_transport::{Transport, names};
use std::time::{Duration, Instant};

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

/// The tick's sight as an agent acts on it (its content is in the role, [`AgentRole::see`]).
struct Tick {
    tick: u64,
    lockstep: bool,
    /// When it came (real time: the tick's command is due one period later).
    at: Instant,
}

/// What an agent does with a sight.
enum Next {
    /// Wait for the next sight.
    Wait,
    /// Stop: the sequence is over.
    Exit(AgentExit),
}

/// The agent process's state between sights.
struct AgentLoop<'a, 't> {
    cfg: &'a LoopSettings,
    ep: Endpoint<'t>,
    role: AgentRole,
    ids: Vec<RobotId>,
    index: usize,
    id: RobotId,
    uhat_topic: String,
    lead_topic: String,
    command_topic: String,
    period: Duration,
    /// The world's last tick (the scenario's time limit).
    last_tick: u64,
    /// The newest tick a sight came for (acted on or not: a newer sight pre-empts a wait), which
    /// also tells that the world is running.
    seen: Option<u64>,
    /// The last tick worked on and what was sent for it.
    last: Option<(u64, Sent)>,
    /// Messages that arrive early (for the tick being worked on) are kept here.
    inbox: Vec<(Header, Message)>,
}

/// One agent process: its robot's control, tick by tick. An agent reads only its own sights of
/// the ticks (which carry the poses its task needs), u* while it is a member of an assembly, and the û
/// of a leader it follows: one wake-up per tick for a free robot. A robot whose agent stops
/// commanding is stopped by the world's command watchdog.
pub fn run_agent(
    s: &Scenario,
    index: usize,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
) -> Result<(AgentExit, Dropped), LoopError> {
    let mut a = AgentLoop::new(s, index, t, cfg)?;
    let world = names::alive_world(&cfg.swarm);
    loop {
        // The world's liveness is checked while waiting, so a long patience only means that a
        // coordinator may be restarted at leisure.
        let seen = a.seen;
        let Some((tick, at, sight)) = next_sight(
            &mut a.ep,
            &world,
            a.ids.len() as u32,
            seen,
            cfg.startup_patience,
            &mut a.inbox,
            |for_| waiting(a.id, &cfg.swarm, seen.is_some(), for_),
        )?
        else {
            // Past the world's time limit the world ends by itself: the sequence was not done
            // in its time.
            let exit = if a.ep.past_world_end(Instant::now()) {
                AgentExit::Failed
            } else {
                AgentExit::Silent
            };
            return Ok((exit, a.ep.dropped));
        };
        // The world ends after its last tick (the time limit), due this many periods after this
        // sight: an agent that finds it gone after then leaves at once, rather than wait for it
        // as for a world cut off by a partition (in real time, an agent can miss the last
        // tick's sight; in lock-step every agent acts on it).
        let left = a.last_tick.saturating_sub(tick);
        a.ep.world_ends_at = Some(at + a.period.mul_f64(left as f64));
        a.seen = Some(tick);
        if let Next::Exit(exit) = a.on_sight(tick, at, sight)? {
            return Ok((exit, a.ep.dropped));
        }
    }
}

/// Says that an agent has had no sight for `for_`: before its first, it waits for the world and
/// the coordinator; after it, its robot rests (a debug note: that is how a still robot spends a
/// long formation).
fn waiting(id: RobotId, swarm: &str, started: bool, for_: Duration) {
    let waited_s = for_.as_secs();
    if started {
        tracing::debug!(robot = %id, swarm, waited_s, "agent resting: no sight, its robot stands still");
    } else {
        tracing::info!(robot = %id, swarm, waited_s, "agent waiting for the world and the coordinator");
    }
}

impl<'a, 't> AgentLoop<'a, 't> {
    fn new(
        s: &Scenario,
        index: usize,
        t: &'t mut dyn Transport,
        cfg: &'a LoopSettings,
    ) -> Result<Self, LoopError> {
        let ids = robot_ids(s);
        let id = ids[index];
        // Alive means ready: subscriptions first, so the world's start waits for them.
        t.subscribe(&names::agent_sight(&cfg.swarm, id))?;
        t.subscribe(&names::agent_ustar(&cfg.swarm, id))?;
        // Ready to publish before the first tick (a leader's lead topic is opened when it first
        // leads).
        t.advertise(&names::agent_command(&cfg.swarm, id), 0)?;
        t.advertise(&names::agent_uhat(&cfg.swarm, id), 0)?;
        t.declare_alive(&names::alive_agent(&cfg.swarm, id))?;
        // A leader's û is read only while following it: its lead topic is subscribed when a
        // Follow task first names it (lock-step re-sends cover the tick that subscription may
        // miss), so N agents hold O(N) subscriptions, not N².
        let mut ep = Endpoint::new(t, id.0, scenario_hash(s), cfg.spin);
        // A world that goes away may be behind a partition: the agent waits for it to come back
        // rather than leave (the world's command watchdog has stopped its robot meanwhile).
        ep.world_return = cfg.world_return;
        Ok(Self {
            cfg,
            ep,
            role: AgentRole::new(s, index),
            ids,
            index,
            id,
            uhat_topic: names::agent_uhat(&cfg.swarm, id),
            lead_topic: names::agent_lead(&cfg.swarm, id),
            command_topic: names::agent_command(&cfg.swarm, id),
            period: Duration::from_secs_f64(s.dt()),
            last_tick: s.max_ticks(),
            seen: None,
            last: None,
            inbox: Vec::new(),
        })
    }

    /// One sight: the tick's û, u* and command.
    fn on_sight(&mut self, tick: u64, at: Instant, msg: Message) -> Result<Next, LoopError> {
        if let Some((lt, sent)) = &self.last
            && *lt == tick
        {
            // The same tick's sight again: the world or the coordinator asks again.
            for (topic, m) in sent.clone() {
                self.ep.send(&topic, tick, &m)?;
            }
            return Ok(Next::Wait);
        }
        self.inbox.retain(|(h, _)| h.tick >= tick);
        let Message::AgentSight(AgentSight {
            robot,
            lockstep,
            over,
            completed,
            sight,
            ..
        }) = msg
        else {
            return Ok(Next::Wait);
        };
        if over {
            return Ok(Next::Exit(if completed {
                AgentExit::Completed
            } else {
                AgentExit::Failed
            }));
        }
        if robot != self.id || self.role.see(&sight).is_err() {
            // Another robot's sight, or indices past the swarm: nothing of it is acted on.
            self.ep.dropped.foreign += 1;
            return Ok(Next::Wait);
        }
        self.act(&Tick { tick, lockstep, at })
    }

    /// û, u* and the wheel command for the tick `d`.
    fn act(&mut self, d: &Tick) -> Result<Next, LoopError> {
        let deadline = if d.lockstep {
            Instant::now() + self.cfg.tick_timeout_at(d.tick)
        } else {
            d.at + self.period
        };
        let task = self.role.task();
        let target = self.role.target();
        let leader_target = match task {
            Task::Follow { leader } if leader < self.ids.len() => {
                match self.leader_target(d.tick, self.ids[leader], deadline)? {
                    Some(t) => t,
                    None => return Ok(Next::Wait), // pre-empted
                }
            }
            _ => None,
        };
        let u = self.role.finish(target, leader_target);
        let member = self.role.member();
        let mut sent = self.send_uhat(d, &task, member, u, target)?;
        let u_star = if member {
            match wait_for(
                &mut self.ep,
                &mut self.inbox,
                d.tick,
                deadline,
                &sent,
                |m| matches!(m, Message::UStar { .. }),
            )? {
                Waited::Got(Message::UStar(UStar { commands })) => commands
                    .iter()
                    .find(|c| c.0.get() == self.index)
                    .map(|c| c.1),
                Waited::Preempted => return Ok(Next::Wait),
                // No u*: a member of an assembly stops rather than act alone.
                _ => Some(Twist::ZERO),
            }
        } else {
            None
        };
        let cmd = Message::from(Command {
            robot: self.id,
            pwm: self.role.wheels(u, u_star),
        });
        self.ep.send(&self.command_topic, d.tick, &cmd)?;
        sent.push((self.command_topic.clone(), cmd));
        self.last = Some((d.tick, sent));
        Ok(Next::Wait)
    }

    /// The own target of the leader `lid` this tick (subscribing to its lead topic first); None
    /// inside when it did not come in time, None outside when a newer sight pre-empted it.
    fn leader_target(
        &mut self,
        tick: u64,
        lid: RobotId,
        deadline: Instant,
    ) -> Result<Option<Option<Twist>>, LoopError> {
        self.ep
            .t
            .subscribe(&names::agent_lead(&self.cfg.swarm, lid))?;
        Ok(
            match wait_for(
                &mut self.ep,
                &mut self.inbox,
                tick,
                deadline,
                &Vec::new(),
                |m| matches!(m, Message::UHat(u) if u.robot == lid),
            )? {
                Waited::Got(Message::UHat(u)) => Some(Some(u.target)),
                Waited::Preempted => None,
                _ => Some(None),
            },
        )
    }

    /// Sends û where it is read: the coordinator reads it only where it acts on it (an
    /// assembly's QP, eq. 6, and a mover's report of who blocks it), so other robots spare it a
    /// message a tick; followers read it on the lead topic. Returns what was sent.
    fn send_uhat(
        &mut self,
        d: &Tick,
        task: &Task,
        member: bool,
        u: Twist,
        target: Twist,
    ) -> Result<Sent, LoopError> {
        let blocked_by = self
            .role
            .agent
            .blocked_by()
            .iter()
            .map(|&b| RobotIndex::of(b))
            .collect();
        let uhat = Message::from(UHat {
            robot: self.id,
            u,
            target,
            blocked_by,
        });
        let mut sent = Vec::new();
        if coordinator_reads_uhat(task, member) {
            self.ep.send(&self.uhat_topic, d.tick, &uhat)?;
            sent.push((self.uhat_topic.clone(), uhat.clone()));
        }
        if self.role.leads() {
            self.ep.send(&self.lead_topic, d.tick, &uhat)?;
            sent.push((self.lead_topic.clone(), uhat));
        }
        Ok(sent)
    }
}
