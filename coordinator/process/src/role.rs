//! The coordinator's part of a tick: the behaviour sequence's directive and u* of eq. 6 for
//! every assembly, and Alg. 2 on a scenario's start poses.

use puzzle_coordinator::qp::{Member, PairConstraint, QpOutcome, QpSettings, solve_assembly};
use puzzle_coordinator::{
    Decision, Plan, PlanError, PlanOptions, Schedule, ScheduleSettings, Sequence, SequenceSetup,
    plan, sight,
};
use puzzle_shared::{
    ConnPair, Pose, RobotId, RobotIndex, RobotKind, RobotProfile, Scenario, Sight, Task, Twist,
};
use puzzle_transport::wire::{Directive, StepRecord};
use puzzle_world::WorldConfig;

/// Alg. 2 on a scenario's start poses: the goal is placed where the robots are not, rooted at
/// a pilot if there is one (it cannot move on its own), and the goal's reserved pilot slots, if
/// any, take the pilots.
pub fn plan_scenario(scenario: &Scenario) -> Result<Plan, PlanError> {
    let starts: Vec<Pose> = scenario.robots.iter().map(|r| r.start).collect();
    let pilots: Vec<bool> = scenario
        .robots
        .iter()
        .map(|r| r.kind == RobotKind::Pilot)
        .collect();
    let options = PlanOptions {
        root_robot: None,
        pilot_slots: scenario.pilot_slots.clone(),
        pilots,
        place_clear: true,
    };
    plan(&scenario.goal, &starts, &scenario.profile(0).body, &options)
}

/// The coordinator process's part: the behaviour sequence (Alg. 3's schedule for `form`) and
/// one QP per assembly.
pub struct CoordinatorRole {
    pub schedule: Schedule,
    pub sequence: Sequence,
    profiles: Vec<RobotProfile>,
    qp: QpSettings,
    /// The last tick's sights and live agents, which tell who rests ([`sight::resting`]).
    last_sights: Vec<Sight>,
    live_before: Vec<bool>,
    /// The world's last tick (the scenario's time limit): nobody rests on it, so every agent
    /// acts on it and knows the run is over.
    last_tick: u64,
}

/// A tick's sights and who rests, as [`CoordinatorRole::cut`] returns them.
pub struct Cut {
    /// Every robot's sight, scenario order (a resting robot's is not sent).
    pub sights: Vec<Sight>,
    /// `resting[r]`: robot r's agent is not woken this tick; the world drives its last command.
    pub resting: Vec<bool>,
}

impl CoordinatorRole {
    pub fn new(scenario: &Scenario) -> Result<Self, PlanError> {
        let plan = plan_scenario(scenario)?;
        let kinds: Vec<RobotKind> = scenario.robots.iter().map(|r| r.kind).collect();
        let mut settings = ScheduleSettings::default();
        // Staging sends waiting robots to lane entries past the goal's footprint: on a flat
        // floor only (with platforms, that ground may be a gap).
        if !scenario.terrain.is_flat() {
            settings.stage_out = 0.0;
        }
        let sequence = Sequence::new(
            scenario.sequence(),
            SequenceSetup {
                kinds: kinds.clone(),
                body: scenario.profile(0).body,
                terrain: scenario.terrain.clone(),
                wheel_base: WorldConfig::default().wheel_base,
                rate_hz: scenario.world.control_rate_hz,
                epsilon_conn: settings.epsilon_conn,
            },
        );
        let schedule = Schedule::new(
            scenario.goal.clone(),
            plan,
            kinds,
            scenario.profile(0).body,
            settings,
        );
        Ok(Self {
            schedule,
            sequence,
            profiles: scenario.profiles(),
            qp: QpSettings::default(),
            last_sights: Vec::new(),
            live_before: Vec::new(),
            last_tick: scenario.max_ticks(),
        })
    }

    /// The sequence's step on this tick's poses (Alg. 3 while forming); `blocked` is what the
    /// agents reported last tick, `live` which robots have a live agent, `fallen` which robots
    /// the world reports in a gap.
    pub fn directive(
        &mut self,
        poses: &[Pose],
        tick: u64,
        blocked: &[(usize, Vec<usize>)],
        live: &[bool],
        fallen: &[bool],
    ) -> Decision {
        self.sequence
            .update(&mut self.schedule, poses, tick, blocked, live, fallen)
    }

    /// The directive on the wire for `decision` (the one [`CoordinatorRole::directive`] just
    /// returned): the process loop sends it, and `puzzle simulate` records the same message.
    pub fn directive_message(
        &self,
        scenario_hash: u64,
        lockstep: bool,
        poses: &[Pose],
        decision: &Decision,
        ids: &[RobotId],
        resting: &[bool],
    ) -> Directive {
        let d = &decision.directive;
        let (schedule, sequence) = (&self.schedule, &self.sequence);
        Directive {
            scenario_hash,
            lockstep,
            poses: poses.to_vec(),
            formed: schedule.is_formed(),
            pairs_done: schedule.pairs_done() as u32,
            pairs_goal: schedule.plan().pairs.len() as u32,
            tasks: d.tasks.clone(),
            assemblies: d
                .assemblies
                .iter()
                .map(|a| a.iter().map(|&r| RobotIndex::of(r)).collect())
                .collect(),
            conn: d.conn.clone(),
            left_out: schedule.left_out().iter().map(|&r| ids[r]).collect(),
            release: decision
                .release
                .iter()
                .map(|&r| RobotIndex::of(r))
                .collect(),
            resting: (0..resting.len())
                .filter(|&r| resting[r])
                .map(RobotIndex::of)
                .collect(),
            over: sequence.is_over(),
            completed: sequence.is_complete(),
            steps: sequence
                .reports()
                .iter()
                .map(|r| StepRecord {
                    kind: r.step,
                    outcome: r.outcome,
                    started_s: r.started_s,
                    duration_s: r.duration_s,
                })
                .collect(),
        }
    }

    /// Every robot's share of `decision` (the one [`CoordinatorRole::directive`] just returned)
    /// at `poses`, scenario order, and which robots rest this tick (`live`: which agents are
    /// alive); remembered for the next tick's comparison. Nobody rests once the sequence is
    /// over, nor on the world's last tick: every agent must see that.
    pub fn cut(&mut self, tick: u64, poses: &[Pose], decision: &Decision, live: &[bool]) -> Cut {
        let sights = sight::sights(&decision.directive, poses, sight::SIGHT_RANGE);
        let resting = if self.sequence.is_over() || tick >= self.last_tick {
            vec![false; sights.len()]
        } else {
            sight::resting(
                &decision.directive,
                &sights,
                &self.last_sights,
                live,
                &self.live_before,
            )
        };
        self.last_sights.clone_from(&sights);
        self.live_before = live.to_vec();
        Cut { sights, resting }
    }

    /// u* of eq. 6 for every member of every assembly that does not rest, given each robot's û
    /// (scenario order).
    pub fn solve(
        &self,
        assemblies: &[Vec<usize>],
        conn: &[ConnPair],
        poses: &[Pose],
        u_hat: &[Twist],
        tasks: &[Task],
        resting: &[bool],
    ) -> Vec<(RobotIndex, Twist)> {
        let mut out = Vec::new();
        // A resting assembly's QP would solve last tick's problem again: its members drive
        // their last commands.
        for members in assemblies
            .iter()
            .filter(|a| !a.iter().all(|&r| resting.get(r) == Some(&true)))
        {
            let indices = members.iter().map(|&r| RobotIndex::of(r));
            if let Some(u) = self.pushed(members, u_hat, tasks) {
                out.extend(indices.zip(u));
                continue;
            }
            let commands = self
                .solve_one(members, poses, u_hat, conn)
                .commands(members.len());
            out.extend(indices.zip(commands.into_iter().map(Twist::from_array)));
        }
        out
    }

    /// A pilot carried to its slot (or out of another's way): a pilot and a non-pilot never roll
    /// together (the pilot's slowest speed is above the non-pilot's fastest), so while the
    /// non-pilot docks the two, the pilot's wheels stand still and the non-pilot pushes, its û
    /// made feasible (the agent's push command already keeps the coupling within its play). The
    /// eq. 6 QP would instead hold the pusher to what the pilot's polygon allows.
    fn pushed(&self, members: &[usize], u_hat: &[Twist], tasks: &[Task]) -> Option<Vec<Twist>> {
        let [a, b] = members[..] else {
            return None;
        };
        let (pilot, pusher) = match (self.profiles[a].kind, self.profiles[b].kind) {
            (RobotKind::Pilot, RobotKind::NonPilot) => (0, b),
            (RobotKind::NonPilot, RobotKind::Pilot) => (1, a),
            _ => return None,
        };
        // Docking, or moving out of another's way (then straight, at the pusher's top speed).
        if !matches!(
            tasks.get(pusher),
            Some(Task::Dock { .. } | Task::Clear { .. })
        ) {
            return None;
        }
        let (v, w) = self.profiles[pusher].clamp_keep_speed(u_hat[pusher].v, u_hat[pusher].omega);
        let mut u = vec![Twist { v, omega: w }; 2];
        // Pushing (within the push speed): the pilot's wheels stand still. Driving (the pusher
        // at its top speed, straight): the pilot just above its dead band.
        let p = &self.profiles[members[pilot]];
        u[pilot] = if v.abs() > puzzle_agent::CARRY_SPEED + 1e-9 && w == 0.0 {
            Twist {
                v: v.signum() * p.k_v * p.m_min * 1.02,
                omega: 0.0,
            }
        } else {
            Twist::ZERO
        };
        Some(u)
    }

    fn solve_one(
        &self,
        members: &[usize],
        poses: &[Pose],
        u_hat: &[Twist],
        conn: &[ConnPair],
    ) -> QpOutcome {
        if members.iter().all(|&r| u_hat[r] == Twist::ZERO) {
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
                u_hat: u_hat[r].to_array(),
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
}
