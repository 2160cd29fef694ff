//! The closed loop in one process: world → coordinator → agents → QP → PWM → world, tick by tick,
//! through the same library functions that the separate processes call.

use puzzle_agent::{Agent, AgentSettings, View, mimic};
use puzzle_coordinator::qp::{Member, PairConstraint, QpOutcome, QpSettings, solve_assembly};
use puzzle_coordinator::{Plan, PlanError, PlanOptions, Schedule, ScheduleSettings, plan};
use puzzle_shared::{Pose, RobotKind, RobotProfile, Scenario, Task};
use puzzle_world::{Pwm, World, WorldConfig};
use serde::Serialize;

/// Alg. 2 on a scenario's start poses: the first pilot is the root (it cannot move on its own),
/// and the goal's reserved pilot slots, if any, take the pilots.
pub fn plan_scenario(scenario: &Scenario) -> Result<Plan, PlanError> {
    let starts: Vec<Pose> = scenario.robots.iter().map(|r| r.start).collect();
    let pilots: Vec<bool> = scenario
        .robots
        .iter()
        .map(|r| r.kind == RobotKind::Pilot)
        .collect();
    let options = PlanOptions {
        root_robot: pilots.iter().position(|p| *p),
        pilot_slots: scenario.pilot_slots.clone(),
        pilots,
    };
    plan(&scenario.goal, &starts, &scenario.profile(0).body, &options)
}

/// The summary `puzzle simulate` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub formed: bool,
    pub sim_time_s: f64,
    pub ticks: u64,
    pub pairs_formed: usize,
    pub pairs_goal: usize,
    pub coupling_breaks: u64,
    pub collisions: u64,
    pub final_poses: Vec<[f64; 3]>,
}

/// Progress of a running simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub tick: u64,
    pub sim_time_s: f64,
    pub pairs_formed: usize,
    pub pairs_goal: usize,
}

/// One robot's motion, sampled for pictures.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    /// Sample times, seconds.
    pub times: Vec<f64>,
    /// `poses[k][r]`: robot r at sample k.
    pub poses: Vec<Vec<Pose>>,
}

/// A closed-loop simulation of one scenario.
pub struct Simulation {
    scenario: Scenario,
    profiles: Vec<RobotProfile>,
    world: World,
    schedule: Schedule,
    agents: Vec<Agent>,
    qp: QpSettings,
    tick: u64,
    trajectory: Trajectory,
    /// Record a trajectory sample every this many ticks (0: never).
    sample_every: u64,
    /// Movers whose corridors were blocked this tick, and by whom (reported to the next update).
    blocked: Vec<(usize, Vec<usize>)>,
}

impl Simulation {
    /// Plans the scenario (Alg. 2 on the start poses) and builds the world.
    pub fn new(scenario: &Scenario) -> Result<Self, PlanError> {
        let profiles: Vec<RobotProfile> = (0..scenario.robots.len())
            .map(|k| scenario.profile(k))
            .collect();
        let starts: Vec<Pose> = scenario.robots.iter().map(|r| r.start).collect();
        let body = profiles[0].body.clone();
        let plan: Plan = plan_scenario(scenario)?;
        let kinds = scenario.robots.iter().map(|r| r.kind).collect();
        let schedule = Schedule::new(
            scenario.goal.clone(),
            plan,
            kinds,
            body,
            ScheduleSettings::default(),
        );
        let world_cfg = WorldConfig {
            noise: scenario.world.noise,
            noise_level: scenario.world.noise_level,
            seed: scenario.world.seed,
            ..WorldConfig::default()
        };
        let world = World::new(starts, profiles.clone(), world_cfg);
        let settings = AgentSettings {
            law: scenario.control.law,
            k_bias: scenario.control.k_bias,
            theta_bias: scenario.control.theta_bias,
            ..AgentSettings::default()
        };
        let agents = profiles
            .iter()
            .enumerate()
            .map(|(k, p)| Agent::new(k, p.clone(), settings))
            .collect();
        let sample_every = (scenario.world.control_rate_hz / 10.0).round().max(1.0) as u64;
        Ok(Self {
            scenario: scenario.clone(),
            profiles,
            world,
            schedule,
            agents,
            qp: QpSettings::default(),
            tick: 0,
            trajectory: Trajectory::default(),
            sample_every,
            blocked: Vec::new(),
        })
    }

    pub fn plan(&self) -> &Plan {
        self.schedule.plan()
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    fn record(&mut self) {
        if self.sample_every > 0 && self.tick.is_multiple_of(self.sample_every) {
            self.trajectory
                .times
                .push(self.tick as f64 * self.scenario.dt());
            self.trajectory.poses.push(self.world.poses().to_vec());
        }
    }

    /// One control tick. Returns whether the goal is formed (checked on the poses before acting).
    pub fn step(&mut self) -> bool {
        self.record();
        let poses = self.world.poses().to_vec();
        let n = poses.len();
        let directive = self.schedule.update(&poses, self.tick, &self.blocked);
        if self.schedule.is_formed() {
            return true;
        }
        let solo: Vec<Vec<usize>> = (0..n).map(|r| vec![r]).collect();
        let assembly_of = |r: usize| -> &[usize] {
            match directive.assembly_of[r] {
                Some(g) => &directive.assemblies[g],
                None => &solo[r],
            }
        };
        // Agents: û from their own task; followers mimic their leader.
        let view_of = |r: usize| View {
            poses: &poses,
            profiles: &self.profiles,
            assembly: assembly_of(r),
            conn: &directive.conn,
        };
        let mut u_hat: Vec<[f64; 2]> = (0..n)
            .map(|r| self.agents[r].target_command(&directive.tasks[r], &view_of(r)))
            .collect();
        self.blocked = (0..n)
            .filter(|&r| !self.agents[r].blocked_by().is_empty())
            .map(|r| (r, self.agents[r].blocked_by().to_vec()))
            .collect();
        for r in 0..n {
            if let Task::Follow { leader } = directive.tasks[r] {
                u_hat[r] = mimic(&poses[leader], u_hat[leader], &poses[r]);
            }
        }
        for (r, u) in u_hat.iter_mut().enumerate() {
            *u = self.agents[r].blend_bias(*u, &view_of(r));
        }
        // Coordinator: one QP per assembly; free robots project their own û.
        let mut u = vec![[0.0; 2]; n];
        for r in 0..n {
            if directive.assembly_of[r].is_none() {
                u[r] = self.agents[r].free_command(u_hat[r]);
            }
        }
        for members in &directive.assemblies {
            let out = self.solve(members, &poses, &u_hat, &directive.conn);
            for (k, &r) in members.iter().enumerate() {
                u[r] = out.commands(members.len())[k];
            }
        }
        let pwm: Vec<Pwm> = (0..n)
            .map(|r| {
                let (left, right) = self.agents[r].wheels(u[r]);
                Pwm { left, right }
            })
            .collect();
        let events = self.world.step(&pwm, self.scenario.dt());
        for (a, b) in &events.collisions {
            tracing::debug!(tick = self.tick, a = %self.scenario.robots[*a].id, b = %self.scenario.robots[*b].id, "collision");
        }
        for c in &events.latched {
            tracing::trace!(tick = self.tick, a = %self.scenario.robots[c.a].id, b = %self.scenario.robots[c.b].id, "latched");
        }
        self.tick += 1;
        false
    }

    fn solve(
        &self,
        members: &[usize],
        poses: &[Pose],
        u_hat: &[[f64; 2]],
        conn: &[puzzle_shared::ConnPair],
    ) -> QpOutcome {
        if members.iter().all(|&r| u_hat[r] == [0.0, 0.0]) {
            return QpOutcome::Solved {
                u: vec![[0.0; 2]; members.len()],
                iterations: 0,
            };
        }
        let qp_members: Vec<Member<'_>> = members
            .iter()
            .map(|&r| Member {
                pose: poses[r],
                profile: &self.profiles[r],
                u_hat: u_hat[r],
            })
            .collect();
        let index = |r: usize| members.iter().position(|&m| m == r);
        let pairs: Vec<PairConstraint> = conn
            .iter()
            .filter_map(|c| {
                Some(PairConstraint {
                    i: index(c.a)?,
                    point_i: c.point_a,
                    j: index(c.b)?,
                    point_j: c.point_b,
                })
            })
            .collect();
        solve_assembly(&qp_members, &pairs, &self.qp)
    }

    /// Runs until formed or out of time, calling `progress` about once per simulated second.
    pub fn run(&mut self, mut progress: impl FnMut(&Progress)) -> Summary {
        let max_ticks = self.scenario.max_ticks();
        let per_second = self.scenario.world.control_rate_hz.round().max(1.0) as u64;
        let mut formed = false;
        while self.tick <= max_ticks {
            if self.step() {
                formed = true;
                break;
            }
            if self.tick.is_multiple_of(per_second) {
                progress(&self.progress());
            }
        }
        self.record_final();
        self.summary(formed)
    }

    fn record_final(&mut self) {
        self.trajectory
            .times
            .push(self.tick as f64 * self.scenario.dt());
        self.trajectory.poses.push(self.world.poses().to_vec());
    }

    pub fn progress(&self) -> Progress {
        Progress {
            tick: self.tick,
            sim_time_s: (self.tick as f64 * self.scenario.dt() * 1e6).round() / 1e6,
            pairs_formed: self.schedule.pairs_done(),
            pairs_goal: self.schedule.plan().pairs.len(),
        }
    }

    pub fn summary(&self, formed: bool) -> Summary {
        let stats = self.world.stats();
        Summary {
            formed,
            sim_time_s: (self.tick as f64 * self.scenario.dt() * 1e6).round() / 1e6,
            ticks: self.tick,
            pairs_formed: self.schedule.pairs_done(),
            pairs_goal: self.schedule.plan().pairs.len(),
            coupling_breaks: stats.breaks,
            collisions: stats.collisions,
            final_poses: self.world.poses().iter().map(|p| p.to_array()).collect(),
        }
    }
}
