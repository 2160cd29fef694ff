//! The closed loop in one process: world → coordinator → agents → QP → PWM → world, tick by tick,
//! through the same library functions that the separate processes call.

use puzzle_agent_process::AgentRole;
use puzzle_coordinator::{Plan, PlanError};
use puzzle_coordinator_process::{CoordinatorRole, Cut};
use puzzle_process::loops::{robot_ids, scenario_hash};
use puzzle_shared::{RobotId, RobotIndex, Scenario, StepKind, Task, Twist};
use puzzle_transport::wire::{
    AgentSight, COORDINATOR_SENDER, Command, Header, Message, PoseFrame, UHat, UStar, WORLD_SENDER,
};
use puzzle_world::{Pwm, World};
use puzzle_world_process::{Tap, WorldRole};

pub use puzzle_coordinator_process::plan_scenario;
pub use puzzle_world_process::{Summary, Trajectory};

/// Progress of a running simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub tick: u64,
    pub sim_time_s: f64,
    pub pairs_formed: usize,
    pub pairs_goal: usize,
    /// The step being run (`None` once the sequence is over).
    pub step: Option<StepKind>,
}

/// A closed-loop simulation of one scenario.
pub struct Simulation {
    scenario: Scenario,
    world: WorldRole,
    coordinator: CoordinatorRole,
    agents: Vec<AgentRole>,
    /// Every robot's command of the last tick (a resting robot's is driven again).
    last_pwm: Vec<Pwm>,
    tick: u64,
    trajectory: Trajectory,
    /// Record a trajectory sample every this many ticks (0: never).
    sample_every: u64,
    /// Movers whose corridors were blocked this tick, and by whom (reported to the next update).
    blocked: Vec<(usize, Vec<usize>)>,
    /// The robots' ids and the scenario's hash, for the messages a tap is handed.
    ids: Vec<RobotId>,
    hash: u64,
}

impl Simulation {
    /// Plans the scenario (Alg. 2 on the start poses) and builds the world.
    pub fn new(scenario: &Scenario) -> Result<Self, PlanError> {
        let coordinator = CoordinatorRole::new(scenario)?;
        let agents = (0..scenario.robots.len())
            .map(|k| AgentRole::new(scenario, k))
            .collect();
        let sample_every = (scenario.world.control_rate_hz / 10.0).round().max(1.0) as u64;
        Ok(Self {
            scenario: scenario.clone(),
            world: WorldRole::new(scenario),
            coordinator,
            agents,
            last_pwm: vec![Pwm::default(); scenario.robots.len()],
            tick: 0,
            trajectory: Trajectory::default(),
            sample_every,
            blocked: Vec::new(),
            ids: robot_ids(scenario),
            hash: scenario_hash(scenario),
        })
    }

    pub fn plan(&self) -> &Plan {
        self.coordinator.schedule.plan()
    }

    pub fn world(&self) -> &World {
        &self.world.world
    }

    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    fn record(&mut self) {
        if self.sample_every > 0 && self.tick.is_multiple_of(self.sample_every) {
            self.trajectory
                .times
                .push(self.tick as f64 * self.scenario.dt());
            self.trajectory.poses.push(self.world.poses());
        }
    }

    /// One control tick. Returns whether the sequence is over (checked on the poses before
    /// acting).
    pub fn step(&mut self) -> bool {
        self.step_tapped(None)
    }

    /// [`Simulation::step`], handing `tap` the messages the separate processes would send for
    /// the tick: the pose frame, the directive, every robot's û, each member's u* and every
    /// command (all built only when there is a tap).
    pub fn step_tapped(&mut self, mut tap: Option<&mut (dyn Tap + '_)>) -> bool {
        self.record();
        let poses = self.world.poses();
        let n = poses.len();
        let decision = self.coordinator.directive(
            &poses,
            self.tick,
            &self.blocked,
            &vec![true; n],
            self.world.world.fallen(),
        );
        let cut = self
            .coordinator
            .cut(self.tick, &poses, &decision, &vec![true; n]);
        if let Some(tap) = tap.as_deref_mut() {
            self.hand_frame(tap, &poses, &decision, &cut);
        }
        if self.coordinator.sequence.is_over() {
            return true;
        }
        if !decision.release.is_empty() {
            let released = self.world.world.release(&decision.release);
            tracing::debug!(tick = self.tick, pairs = released.len(), "released");
        }
        // Agents: each sees its share of the directive (as the processes get it over the
        // wire); û from their own task; followers then mimic their leader's; bias last. A
        // resting robot's agent is not woken, and its last command is driven again.
        let rest = &cut.resting;
        for r in (0..n).filter(|&r| !rest[r]) {
            self.agents[r]
                .see(&cut.sights[r])
                .expect("the coordinator's sights name the swarm's robots");
        }
        let d = decision.directive;
        let targets: Vec<Twist> = (0..n)
            .map(|r| {
                if rest[r] {
                    Twist::ZERO
                } else {
                    self.agents[r].target()
                }
            })
            .collect();
        self.blocked = (0..n)
            .filter(|&r| !self.agents[r].agent.blocked_by().is_empty())
            .map(|r| (r, self.agents[r].agent.blocked_by().to_vec()))
            .collect();
        let u_hat: Vec<Twist> = (0..n)
            .map(|r| {
                let leader = match d.tasks[r] {
                    Task::Follow { leader } => Some(targets[leader]),
                    _ => None,
                };
                if rest[r] {
                    Twist::ZERO
                } else {
                    self.agents[r].finish(targets[r], leader)
                }
            })
            .collect();
        // Coordinator: one QP per assembly that does not rest; free robots project their own û.
        let mut u_star: Vec<Option<Twist>> = vec![None; n];
        for (r, u) in self
            .coordinator
            .solve(&d.assemblies, &d.conn, &poses, &u_hat, &d.tasks, rest)
        {
            u_star[r.get()] = Some(u);
        }
        let pwm: Vec<Pwm> = (0..n)
            .map(|r| {
                if rest[r] {
                    self.last_pwm[r]
                } else {
                    self.agents[r].wheels(u_hat[r], u_star[r])
                }
            })
            .collect();
        if let Some(tap) = tap {
            self.hand_actions(tap, rest, &targets, &u_hat, &u_star, &pwm);
        }
        self.last_pwm.clone_from(&pwm);
        let events = self.world.step(&pwm);
        for (a, b) in &events.collisions {
            tracing::debug!(tick = self.tick, a = %self.scenario.robots[*a].id, b = %self.scenario.robots[*b].id, "collision");
        }
        for c in &events.latched {
            tracing::trace!(tick = self.tick, a = %self.scenario.robots[c.a].id, b = %self.scenario.robots[c.b].id, "latched");
        }
        self.tick += 1;
        false
    }

    /// The header `sender` would put on this tick's message.
    fn header(&self, sender: u32) -> Header {
        Header {
            sender,
            seq: 0,
            tick: self.tick,
        }
    }

    /// The tick's pose frame, directive and sights, as the world and the coordinator send them.
    fn hand_frame(
        &self,
        tap: &mut dyn Tap,
        poses: &[puzzle_shared::Pose],
        decision: &puzzle_coordinator::Decision,
        cut: &Cut,
    ) {
        let frame = Message::from(PoseFrame {
            scenario_hash: self.hash,
            lockstep: true,
            poses: poses.to_vec(),
            live: vec![true; poses.len()],
            fallen: self.world.world.fallen().to_vec(),
        });
        tap.message(self.header(WORLD_SENDER), frame);
        let directive = self.coordinator.directive_message(
            self.hash,
            true,
            poses,
            decision,
            &self.ids,
            &cut.resting,
        );
        tap.message(self.header(COORDINATOR_SENDER), Message::from(directive));
        let sequence = &self.coordinator.sequence;
        let sent = cut.sights.iter().zip(&self.ids).zip(&cut.resting);
        for ((sight, &robot), _) in sent.filter(|(_, rest)| !**rest) {
            let m = AgentSight {
                robot,
                scenario_hash: self.hash,
                lockstep: true,
                over: sequence.is_over(),
                completed: sequence.is_complete(),
                sight: sight.clone(),
            };
            tap.message(self.header(COORDINATOR_SENDER), Message::from(m));
        }
    }

    /// The tick's û of every robot, u* of every member of an assembly and every command.
    fn hand_actions(
        &self,
        tap: &mut dyn Tap,
        rest: &[bool],
        targets: &[Twist],
        u_hat: &[Twist],
        u_star: &[Option<Twist>],
        pwm: &[Pwm],
    ) {
        let awake = || self.ids.iter().enumerate().filter(|(r, _)| !rest[*r]);
        for (r, &robot) in awake() {
            let blocked_by = self.agents[r].agent.blocked_by();
            let uhat = UHat {
                robot,
                u: u_hat[r],
                target: targets[r],
                blocked_by: blocked_by.iter().map(|&b| RobotIndex::of(b)).collect(),
            };
            tap.message(self.header(robot.0), Message::from(uhat));
        }
        for (r, u) in u_star.iter().enumerate() {
            if let Some(u) = *u {
                let ustar = UStar {
                    commands: vec![(RobotIndex::of(r), u)],
                };
                tap.message(self.header(COORDINATOR_SENDER), Message::from(ustar));
            }
        }
        for (r, &robot) in awake() {
            let cmd = Command { robot, pwm: pwm[r] };
            tap.message(self.header(robot.0), Message::from(cmd));
        }
    }

    /// Runs until formed or out of time, calling `progress` about once per simulated second.
    pub fn run(&mut self, progress: impl FnMut(&Progress)) -> Summary {
        self.run_tapped(progress, None)
    }

    /// [`Simulation::run`], handing `tap` every tick's messages.
    pub fn run_tapped(
        &mut self,
        mut progress: impl FnMut(&Progress),
        mut tap: Option<&mut dyn Tap>,
    ) -> Summary {
        let max_ticks = self.scenario.max_ticks();
        let per_second = self.scenario.world.control_rate_hz.round().max(1.0) as u64;
        while self.tick <= max_ticks {
            if self.step_tapped(tap.as_deref_mut()) {
                break;
            }
            if self.tick.is_multiple_of(per_second) {
                progress(&self.progress());
            }
        }
        self.record_final();
        self.summary()
    }

    /// Samples the poses now, as the trajectory's last point (a run does it as it ends).
    pub fn record_final(&mut self) {
        self.trajectory
            .times
            .push(self.tick as f64 * self.scenario.dt());
        self.trajectory.poses.push(self.world.poses());
    }

    pub fn progress(&self) -> Progress {
        Progress {
            tick: self.tick,
            sim_time_s: (self.tick as f64 * self.scenario.dt() * 1e6).round() / 1e6,
            pairs_formed: self.coordinator.schedule.pairs_done(),
            pairs_goal: self.coordinator.schedule.plan().pairs.len(),
            step: self.coordinator.sequence.current().map(|s| s.action.kind()),
        }
    }

    pub fn summary(&self) -> Summary {
        let stats = self.world.world.stats();
        let sequence = &self.coordinator.sequence;
        Summary {
            formed: sequence
                .reports()
                .iter()
                .any(|r| r.step == StepKind::Form && r.outcome == puzzle_shared::StepOutcome::Done),
            completed: sequence.is_complete(),
            steps: sequence.reports_at(self.tick),
            releases: stats.releases,
            falls: stats.falls,
            latched_pairs: self.world.world.couplings().len(),
            sim_time_s: (self.tick as f64 * self.scenario.dt() * 1e6).round() / 1e6,
            ticks: self.tick,
            pairs_formed: self.coordinator.schedule.pairs_done(),
            pairs_goal: self.coordinator.schedule.plan().pairs.len(),
            coupling_breaks: stats.breaks,
            collisions: stats.collisions,
            stalls: self.coordinator.schedule.stalls().to_vec(),
            final_poses: self
                .world
                .world
                .poses()
                .iter()
                .map(|p| p.to_array())
                .collect(),
        }
    }
}
