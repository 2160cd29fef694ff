//! The runtime loops of the separate processes — world, coordinator, agent — over any
//! [`Transport`]. Each loop is the only code of its process that touches the transport and the
//! clock; the tick's work is done by [`crate::roles`], exactly as in the in-process closed loop.
//!
//! Lock-step protocol, tick k:
//! 1. world → all: `PoseFrame(k)`;
//! 2. coordinator → agents: `Directive(k)` (tasks, assemblies, C_conn, formed);
//! 3. each agent → coordinator and followers: `UHat(k)` (a follower first waits for its leader's);
//! 4. coordinator → agents: `UStar(k)` (u* of every assembly's QP);
//! 5. each agent → world: `Command(k)` (wheel PWM); the world steps once it has every command
//!    (a missing one within the timeout counts as a miss and drives zero PWM, as a robot's
//!    firmware watchdog would).
//!
//! Everyone re-sends its last message of the current tick when it sees the tick's frame again,
//! so a message lost while subscriptions were still being discovered costs a retry, not a
//! deadlock. Messages of other ticks, from another scenario (hash) or undecodable are dropped and
//! counted.

use crate::roles::{AgentRole, CoordinatorRole, WorldRole, assembly_members};
use crate::sim::Summary;
use puzzle_shared::{Pose, Scenario, Task};
use puzzle_transport::codec::{Header, Message, decode, encode};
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

/// Counters of what a loop dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Dropped {
    /// Undecodable bytes.
    pub garbage: u64,
    /// Messages of another tick (late duplicates, or stale after a restart).
    pub stale: u64,
    /// Messages of another scenario.
    pub foreign: u64,
}

/// Settings shared by the loops.
#[derive(Debug, Clone)]
pub struct LoopSettings {
    pub swarm: String,
    /// How long a lock-step wait lasts before it counts as a miss.
    pub tick_timeout: Duration,
    /// How often a waiting process re-sends its last message.
    pub resend_every: Duration,
    /// How long an agent or coordinator waits for the first pose frame (the world may start later).
    pub startup_patience: Duration,
}

impl Default for LoopSettings {
    fn default() -> Self {
        Self {
            swarm: "default".into(),
            tick_timeout: Duration::from_secs(2),
            resend_every: Duration::from_millis(100),
            startup_patience: Duration::from_secs(120),
        }
    }
}

/// A transport with the process's identity: sequence numbers, decoding, drop counters.
struct Endpoint<'t> {
    t: &'t mut dyn Transport,
    sender: u32,
    seq: u64,
    dropped: Dropped,
}

impl<'t> Endpoint<'t> {
    fn new(t: &'t mut dyn Transport, sender: u32) -> Self {
        Self {
            t,
            sender,
            seq: 0,
            dropped: Dropped::default(),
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

    /// The next decodable message within `timeout`.
    fn next(
        &mut self,
        timeout: Duration,
    ) -> Result<Option<(String, Header, Message)>, TransportError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let Some(r) = self.t.recv(left)? else {
                return Ok(None);
            };
            match decode(&r.bytes) {
                Ok((h, m)) => return Ok(Some((r.topic, h, m))),
                Err(_) => self.dropped.garbage += 1,
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }
}

fn robot_ids(s: &Scenario) -> Vec<u32> {
    s.robots.iter().map(|r| r.id.0).collect()
}

/// Which robots (scenario order) have a live agent.
fn live_agents(
    t: &mut dyn Transport,
    swarm: &str,
    ids: &[u32],
) -> Result<Vec<bool>, TransportError> {
    let alive = t.alive()?;
    Ok(ids
        .iter()
        .map(|&id| {
            alive
                .iter()
                .any(|a| names::agent_of_alive(swarm, a) == Some(id))
        })
        .collect())
}

/// Which robots have a live agent, re-read from the transport at most every 100 ms while a
/// lock-step wait lasts.
struct LiveAgents {
    live: Vec<bool>,
    read: Instant,
}

impl LiveAgents {
    fn new(t: &mut dyn Transport, swarm: &str, ids: &[u32]) -> Result<Self, TransportError> {
        Ok(Self {
            live: live_agents(t, swarm, ids)?,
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
            self.live = live_agents(t, swarm, ids)?;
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

/// What the world process reports when it stops.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WorldReport {
    pub summary: Summary,
    /// Poses sampled at 10 Hz, for pictures.
    #[serde(skip)]
    pub trajectory: crate::sim::Trajectory,
    /// Lock-step waits for a command that timed out.
    pub missed_commands: u64,
    pub dropped: Dropped,
}

/// The world process: owns the bodies and the clock of a lock-step run.
pub fn run_world(
    s: &Scenario,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
    mut progress: impl FnMut(u64, u32, u32),
) -> Result<WorldReport, TransportError> {
    let hash = scenario_hash(s);
    let ids = robot_ids(s);
    let n = ids.len();
    t.declare_alive(&names::alive_world(&cfg.swarm))?;
    for &id in &ids {
        t.subscribe(&names::agent_command(&cfg.swarm, id))?;
    }
    t.subscribe(&names::coordinator_directive(&cfg.swarm))?;
    let mut ep = Endpoint::new(t, u32::MAX);
    let mut world = WorldRole::new(s);
    let frames = names::world_poses(&cfg.swarm);
    let max_ticks = s.max_ticks();
    let mut missed = 0;
    let (mut formed, mut pairs) = (false, (0, 0));
    let mut tick = 0u64;
    // A lock-step run starts when every agent and the coordinator are there (or the patience
    // runs out; then it starts with whoever came).
    let coordinator = names::alive_coordinator(&cfg.swarm);
    let start_wait = Instant::now();
    while start_wait.elapsed() < cfg.startup_patience {
        let all_agents = live_agents(&mut *ep.t, &cfg.swarm, &ids)?
            .iter()
            .all(|l| *l);
        if all_agents && ep.t.alive()?.contains(&coordinator) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut trajectory = crate::sim::Trajectory::default();
    let mut silent_since: Option<Instant> = None;
    let sample_every = (s.world.control_rate_hz / 10.0).round().max(1.0) as u64;
    while tick <= max_ticks {
        if tick.is_multiple_of(sample_every) {
            trajectory.times.push(tick as f64 * s.dt());
            trajectory.poses.push(world.poses());
        }
        let frame = Message::PoseFrame {
            scenario_hash: hash,
            poses: world.poses(),
        };
        ep.send(&frames, tick, &frame)?;
        let mut pwm: Vec<Option<Pwm>> = vec![None; n];
        let started = Instant::now();
        let mut last_send = Instant::now();
        // Wait only for robots whose agent is alive: a dead agent's robot gets zero PWM at once.
        let mut live = LiveAgents::new(&mut *ep.t, &cfg.swarm, &ids)?;
        while (0..n).any(|k| live[k] && pwm[k].is_none()) && !formed {
            if started.elapsed() > cfg.tick_timeout {
                missed += (0..n).filter(|&k| live[k] && pwm[k].is_none()).count() as u64;
                break;
            }
            live.refresh(&mut *ep.t, &cfg.swarm, &ids)?;
            if last_send.elapsed() > cfg.resend_every {
                ep.send(&frames, tick, &frame)?;
                last_send = Instant::now();
            }
            let Some((_, h, m)) = ep.next(Duration::from_millis(10))? else {
                continue;
            };
            match m {
                Message::Command { robot, pwm: p } if h.tick == tick => {
                    match ids.iter().position(|&i| i == robot) {
                        Some(k) => {
                            pwm[k] = Some(Pwm {
                                left: p[0],
                                right: p[1],
                            })
                        }
                        None => ep.dropped.foreign += 1,
                    }
                }
                Message::Directive {
                    scenario_hash,
                    formed: f,
                    pairs_done,
                    pairs_goal,
                    ..
                } if h.tick == tick => {
                    if scenario_hash != hash {
                        ep.dropped.foreign += 1;
                        continue;
                    }
                    pairs = (pairs_done, pairs_goal);
                    formed = f;
                }
                _ => ep.dropped.stale += 1,
            }
        }
        if formed {
            break;
        }
        if live.live.iter().all(|l| !l) {
            silent_since.get_or_insert_with(Instant::now);
        } else {
            silent_since = None;
        }
        if silent_since.is_some_and(|t| t.elapsed() > cfg.startup_patience) {
            break; // nobody to drive: give up rather than tick through the time limit
        }
        let pwm: Vec<Pwm> = pwm.into_iter().map(|p| p.unwrap_or_default()).collect();
        world.step(&pwm);
        tick += 1;
        if tick.is_multiple_of(s.world.control_rate_hz.round().max(1.0) as u64) {
            progress(tick, pairs.0, pairs.1);
        }
    }
    trajectory.times.push(tick as f64 * s.dt());
    trajectory.poses.push(world.poses());
    let stats = world.world.stats();
    let summary = Summary {
        formed,
        sim_time_s: (tick as f64 * s.dt() * 1e6).round() / 1e6,
        ticks: tick,
        pairs_formed: pairs.0 as usize,
        pairs_goal: pairs.1 as usize,
        coupling_breaks: stats.breaks,
        collisions: stats.collisions,
        final_poses: world.poses().iter().map(|p| p.to_array()).collect(),
    };
    Ok(WorldReport {
        summary,
        trajectory,
        missed_commands: missed,
        dropped: ep.dropped,
    })
}

/// Waits for the pose frame of a tick after `after` (or a re-sent frame of `after` itself, which
/// asks for the last message again). Returns None when the world stays silent for `patience`, or
/// soon after a world that was running stops being alive.
fn next_frame(
    ep: &mut Endpoint<'_>,
    world_name: &str,
    hash: u64,
    after: Option<u64>,
    patience: Duration,
    mut other: impl FnMut(&mut Endpoint<'_>, Header, Message),
) -> Result<Option<(u64, Vec<Pose>)>, TransportError> {
    let deadline = Instant::now() + patience;
    let mut checked = Instant::now();
    while Instant::now() < deadline {
        // A world that was running and is no longer alive will not send another frame.
        if after.is_some() && checked.elapsed() > Duration::from_millis(200) {
            checked = Instant::now();
            if !ep.t.alive()?.iter().any(|n| n == world_name) {
                return Ok(None);
            }
        }
        let Some((_, h, m)) = ep.next(Duration::from_millis(20))? else {
            continue;
        };
        match m {
            Message::PoseFrame {
                scenario_hash,
                poses,
            } => {
                if scenario_hash != hash {
                    ep.dropped.foreign += 1;
                } else if after.is_none_or(|a| h.tick >= a) {
                    return Ok(Some((h.tick, poses)));
                } else {
                    ep.dropped.stale += 1;
                }
            }
            m => other(ep, h, m),
        }
    }
    Ok(None)
}

/// The coordinator process: Alg. 3 and one QP per assembly per tick.
pub fn run_coordinator(
    s: &Scenario,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
) -> Result<Dropped, TransportError> {
    let hash = scenario_hash(s);
    let ids = robot_ids(s);
    let n = ids.len();
    t.declare_alive(&names::alive_coordinator(&cfg.swarm))?;
    t.subscribe(&names::world_poses(&cfg.swarm))?;
    for &id in &ids {
        t.subscribe(&names::agent_uhat(&cfg.swarm, id))?;
    }
    let mut ep = Endpoint::new(t, u32::MAX - 1);
    let mut role = CoordinatorRole::new(s).map_err(|e| TransportError::Backend {
        backend: "coordinator",
        message: e.to_string(),
    })?;
    let directive_topic = names::coordinator_directive(&cfg.swarm);
    let ustar_topic = names::coordinator_ustar(&cfg.swarm);
    let mut blocked: Vec<(usize, Vec<usize>)> = Vec::new();
    let mut last: Option<(u64, Message, Option<Message>)> = None;
    let patience = cfg.tick_timeout * 5;
    loop {
        let wait = if last.is_none() {
            cfg.startup_patience
        } else {
            patience
        };
        let Some((tick, poses)) = next_frame(
            &mut ep,
            &names::alive_world(&cfg.swarm),
            hash,
            last.as_ref().map(|l| l.0),
            wait,
            |ep, _, _| ep.dropped.stale += 1,
        )?
        else {
            return Ok(ep.dropped); // the world is gone
        };
        if let Some((lt, d, u)) = &last
            && *lt == tick
        {
            // The world asks again: re-send what this tick produced.
            let (d, u) = (d.clone(), u.clone());
            ep.send(&directive_topic, tick, &d)?;
            if let Some(u) = u {
                ep.send(&ustar_topic, tick, &u)?;
            }
            continue;
        }
        let d = role.directive(&poses, tick, &blocked);
        let formed = role.schedule.is_formed();
        let msg = Message::Directive {
            scenario_hash: hash,
            formed,
            pairs_done: role.schedule.pairs_done() as u32,
            pairs_goal: role.schedule.plan().pairs.len() as u32,
            tasks: d.tasks.clone(),
            assemblies: d
                .assemblies
                .iter()
                .map(|a| a.iter().map(|&r| r as u32).collect())
                .collect(),
            conn: d.conn.clone(),
        };
        ep.send(&directive_topic, tick, &msg)?;
        if formed {
            last = Some((tick, msg, None));
            continue;
        }
        // Collect every agent's û of this tick.
        let mut u_hat: Vec<Option<[f64; 2]>> = vec![None; n];
        let mut reported: Vec<(usize, Vec<usize>)> = Vec::new();
        let started = Instant::now();
        let mut last_send = Instant::now();
        // Wait only for live agents: a dead agent's robot holds (û = 0) instead of stalling every tick.
        let mut live = LiveAgents::new(&mut *ep.t, &cfg.swarm, &ids)?;
        while (0..n).any(|k| live[k] && u_hat[k].is_none()) && started.elapsed() < cfg.tick_timeout
        {
            if last_send.elapsed() > cfg.resend_every {
                ep.send(&directive_topic, tick, &msg)?;
                last_send = Instant::now();
            }
            live.refresh(&mut *ep.t, &cfg.swarm, &ids)?;
            let Some((_, h, m)) = ep.next(Duration::from_millis(10))? else {
                continue;
            };
            match m {
                Message::UHat {
                    robot,
                    u,
                    blocked_by,
                    ..
                } if h.tick == tick => {
                    if let Some(k) = ids.iter().position(|&i| i == robot) {
                        u_hat[k] = Some(u);
                        if !blocked_by.is_empty() {
                            reported.push((k, blocked_by.iter().map(|&b| b as usize).collect()));
                        }
                    }
                }
                _ => ep.dropped.stale += 1,
            }
        }
        reported.sort_by_key(|r| r.0);
        blocked = reported;
        let u_hat: Vec<[f64; 2]> = u_hat.into_iter().map(|u| u.unwrap_or([0.0; 2])).collect();
        let commands = role
            .solve(&d.assemblies, &d.conn, &poses, &u_hat)
            .into_iter()
            .map(|(r, u)| (r as u32, u))
            .collect();
        let ustar = Message::UStar { commands };
        ep.send(&ustar_topic, tick, &ustar)?;
        last = Some((tick, msg, Some(ustar)));
    }
}

/// Why an agent process stopped.
#[derive(Debug, PartialEq, Eq)]
pub enum AgentExit {
    /// The goal formed.
    Formed,
    /// The world and coordinator went silent.
    Silent,
}

/// One agent process: its robot's control, tick by tick.
pub fn run_agent(
    s: &Scenario,
    index: usize,
    t: &mut dyn Transport,
    cfg: &LoopSettings,
) -> Result<(AgentExit, Dropped), TransportError> {
    let hash = scenario_hash(s);
    let ids = robot_ids(s);
    let id = ids[index];
    t.declare_alive(&names::alive_agent(&cfg.swarm, id))?;
    t.subscribe(&names::world_poses(&cfg.swarm))?;
    t.subscribe(&names::coordinator_directive(&cfg.swarm))?;
    t.subscribe(&names::coordinator_ustar(&cfg.swarm))?;
    for &other in &ids {
        if other != id {
            t.subscribe(&names::agent_uhat(&cfg.swarm, other))?;
        }
    }
    let mut ep = Endpoint::new(t, id);
    let mut role = AgentRole::new(s, index);
    let uhat_topic = names::agent_uhat(&cfg.swarm, id);
    let command_topic = names::agent_command(&cfg.swarm, id);
    let mut last: Option<(u64, Vec<(String, Message)>)> = None;
    // Messages that arrive early (for the tick being worked on) are kept here.
    let mut inbox: Vec<(Header, Message)> = Vec::new();
    loop {
        let wait = if last.is_none() {
            cfg.startup_patience
        } else {
            cfg.tick_timeout * 5
        };
        let Some((tick, poses)) = next_frame(
            &mut ep,
            &names::alive_world(&cfg.swarm),
            hash,
            last.as_ref().map(|l| l.0),
            wait,
            |_, h, m| inbox.push((h, m)),
        )?
        else {
            return Ok((AgentExit::Silent, ep.dropped));
        };
        if let Some((lt, sent)) = &last
            && *lt == tick
        {
            for (topic, m) in sent.clone() {
                ep.send(&topic, tick, &m)?;
            }
            continue;
        }
        inbox.retain(|(h, _)| h.tick == tick);
        // The directive of this tick.
        let Some(Message::Directive {
            formed,
            tasks,
            assemblies,
            conn,
            ..
        }) = wait_for(
            &mut ep,
            &mut inbox,
            tick,
            cfg,
            |m| matches!(m, Message::Directive { scenario_hash, .. } if *scenario_hash == hash),
        )?
        else {
            continue; // the coordinator did not answer: wait for the next frame
        };
        if formed {
            return Ok((AgentExit::Formed, ep.dropped));
        }
        let assemblies: Vec<Vec<usize>> = assemblies
            .iter()
            .map(|a| a.iter().map(|&r| r as usize).collect())
            .collect();
        let task = tasks.get(index).copied().unwrap_or(Task::Idle);
        let target = role.target(&task, &poses, &assemblies, &conn);
        let leader_target = match task {
            Task::Follow { leader } => {
                let lid = ids[leader];
                match wait_for(
                    &mut ep,
                    &mut inbox,
                    tick,
                    cfg,
                    |m| matches!(m, Message::UHat { robot, .. } if *robot == lid),
                )? {
                    Some(Message::UHat { target, .. }) => Some(target),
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
        ep.send(&uhat_topic, tick, &uhat)?;
        let mut sent = vec![(uhat_topic.clone(), uhat)];
        let u_star = if assembly_members(&assemblies, index).len() > 1 {
            match wait_for(&mut ep, &mut inbox, tick, cfg, |m| {
                matches!(m, Message::UStar { .. })
            })? {
                Some(Message::UStar { commands }) => {
                    commands.iter().find(|c| c.0 as usize == index).map(|c| c.1)
                }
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

/// Waits for a message of `tick` that `want` accepts, keeping other messages of the tick.
fn wait_for(
    ep: &mut Endpoint<'_>,
    inbox: &mut Vec<(Header, Message)>,
    tick: u64,
    cfg: &LoopSettings,
    want: impl Fn(&Message) -> bool,
) -> Result<Option<Message>, TransportError> {
    if let Some(k) = inbox.iter().position(|(h, m)| h.tick == tick && want(m)) {
        return Ok(Some(inbox.remove(k).1));
    }
    let started = Instant::now();
    while started.elapsed() < cfg.tick_timeout {
        let Some((_, h, m)) = ep.next(Duration::from_millis(10))? else {
            continue;
        };
        if h.tick == tick && want(&m) {
            return Ok(Some(m));
        }
        if h.tick >= tick {
            inbox.push((h, m));
        } else {
            ep.dropped.stale += 1;
        }
    }
    Ok(None)
}
