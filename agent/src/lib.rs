//! One robot's control: what an agent process computes for its robot every tick.
//!
//! - [`dock`]: the default single-pair alignment law, a staged docking manoeuvre that converges.
//! - [`paper`]: the paper's eq. 2 with θ_bias, selectable per scenario for comparison.
//! - [`mimic`] and [`connection_bias`]: Alg. 3's leader mimic and connection bias.
//! - [`pwm`]: the §V mapping of u* to wheel PWM under M_min/M_max.
//!
//! [`Agent::target_command`] turns the coordinator's task and the current poses into û; a free
//! robot then makes û feasible itself ([`Agent::free_command`]), a member of an assembly applies the
//! coordinator's u* from the assembly QP. [`Agent::wheels`] maps the command to PWM. Pure functions
//! of their inputs: the runtime loop owns the transport and the clock.

pub mod avoid;
pub mod dock;
pub mod paper;
pub mod pwm;

use dock::{DockParams, DockState, MoverBody, Obstacle, Phase};
use puzzle_shared::kinematics::pinv_apply;
use puzzle_shared::{AlignLaw, ConnPair, Pose, RobotKind, RobotProfile, Task, Vec2};
use pwm::PwmWeights;

/// Control settings of one agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentSettings {
    pub law: AlignLaw,
    /// Weight of the connection bias in Alg. 3 (û = (1 − k) û + k u_bias).
    pub k_bias: f64,
    /// θ_bias of eq. 2, radians.
    pub theta_bias: f64,
    /// Gain of the connection bias, 1/s: m/s of correction per metre of contact error.
    pub bias_gain: f64,
    pub dock: DockParams,
}

impl Default for AgentSettings {
    fn default() -> Self {
        Self {
            law: AlignLaw::Staged,
            k_bias: 0.1,
            theta_bias: 0.35,
            bias_gain: 1.0,
            dock: DockParams::default(),
        }
    }
}

/// What an agent sees in one tick: every robot's pose and profile (scenario order), the members
/// of its own assembly (itself included) and C_conn.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    pub poses: &'a [Pose],
    pub profiles: &'a [RobotProfile],
    pub assembly: &'a [usize],
    pub conn: &'a [ConnPair],
}

/// One robot's agent state.
#[derive(Debug, Clone)]
pub struct Agent {
    pub index: usize,
    pub profile: RobotProfile,
    pub settings: AgentSettings,
    dock: Option<(usize, DockState)>,
    goto: dock::GotoState,
    blocked_by: Vec<usize>,
}

impl Agent {
    pub fn new(index: usize, profile: RobotProfile, settings: AgentSettings) -> Self {
        Self {
            index,
            profile,
            settings,
            dock: None,
            goto: dock::GotoState::default(),
            blocked_by: Vec::new(),
        }
    }

    /// Robots that block both corridors of the current docking task (empty when not blocked).
    pub fn blocked_by(&self) -> &[usize] {
        &self.blocked_by
    }

    /// Phase of the current docking task, if any.
    pub fn dock_phase(&self) -> Option<Phase> {
        self.dock.map(|(_, s)| s.phase)
    }

    /// û for this tick before leader mimic: the alignment law while docking, zero otherwise.
    /// A pilot that is not coupled to anything holds still whatever it is asked (§VII-B).
    pub fn target_command(&mut self, task: &Task, view: &View<'_>) -> [f64; 2] {
        let me = view.poses[self.index];
        match *task {
            Task::Steer { u } => {
                self.dock = None;
                self.blocked_by.clear();
                return u;
            }
            Task::Release { speed } => {
                self.dock = None;
                self.blocked_by.clear();
                // Straight, so every knob leaves its hole along its axis; made feasible for the
                // kind (a pilot cannot go slower than its dead band allows).
                let (v, w) = self.profile.clamp_keep_speed(speed, 0.0);
                return [v, w];
            }
            Task::Clear { goal } | Task::Goto { goal } => {
                self.dock = None;
                self.blocked_by.clear();
                return self.goto_command(Vec2::new(goal[0], goal[1]), view);
            }
            _ => {}
        }
        self.goto = dock::GotoState::default();
        let Task::Dock {
            pair,
            partner,
            my_point,
            partner_point,
            relative,
            approach,
        } = *task
        else {
            self.dock = None;
            self.blocked_by.clear();
            return [0.0, 0.0];
        };
        if self.profile.kind == RobotKind::Pilot && view.assembly.len() < 2 {
            return [0.0, 0.0];
        }
        let partner_pose = view.poses[partner];
        match self.settings.law {
            AlignLaw::Paper => paper::eq2_command(
                &me,
                &self.profile,
                my_point,
                &partner_pose,
                &view.profiles[partner],
                partner_point,
                self.settings.theta_bias,
            ),
            AlignLaw::Staged => {
                let dock = StagedDock {
                    pair,
                    partner,
                    my_point,
                    target: partner_pose.compose(&relative),
                    approach,
                };
                self.staged_command(&dock, view)
            }
        }
    }

    /// To `goal` (Clear, Goto): among others (a crowd) by the dynamic window, in the open by
    /// pure pursuit, never slower than the dead band lets a wheel turn.
    fn goto_command(&mut self, goal: Vec2, view: &View<'_>) -> [f64; 2] {
        let obstacles: Vec<Obstacle<'_>> = (0..view.poses.len())
            .filter(|&k| k != self.index)
            .map(|k| Obstacle {
                index: k,
                pose: view.poses[k],
                profile: &view.profiles[k],
            })
            .collect();
        let body = MoverBody {
            pose: view.poses[self.index],
            profile: &self.profile,
        };
        if let Some(u) =
            avoid::window_command(&body, goal, &obstacles, &avoid::AvoidParams::default())
        {
            return u;
        }
        let [v, w] = dock::goto_command(
            &mut self.goto,
            &body,
            goal,
            &obstacles,
            0.02,
            &self.settings.dock,
        );
        // A wheel below M_min does not turn (§V): a slower approach would stall short of
        // the goal. This matters for a pilot, whose slowest straight speed is 0.144 m/s.
        let v_min = self.profile.k_v * self.profile.m_min;
        if v != 0.0 && v.abs() < v_min {
            let (v, w) = self.profile.clamp_keep_speed(v.signum() * v_min, w);
            return [v, w];
        }
        [v, w]
    }

    /// The staged docking law for a `Dock` task: the corridor is chosen when the pair starts
    /// (the coordinator's lane, where it chose one), then followed tick by tick.
    fn staged_command(&mut self, d: &StagedDock, view: &View<'_>) -> [f64; 2] {
        let me = view.poses[self.index];
        let movers: Vec<MoverBody<'_>> = std::iter::once(self.index)
            .chain(view.assembly.iter().copied().filter(|&m| m != self.index))
            .map(|m| MoverBody {
                pose: view.poses[m],
                profile: &view.profiles[m],
            })
            .collect();
        let obstacles: Vec<Obstacle<'_>> = (0..view.poses.len())
            .filter(|k| !view.assembly.contains(k) && *k != self.index)
            .map(|k| Obstacle {
                index: k,
                pose: view.poses[k],
                profile: &view.profiles[k],
            })
            .collect();
        let params = self.settings.dock;
        self.blocked_by.clear();
        if self.dock.is_none_or(|(p, _)| p != d.pair) {
            let search = dock::corridors(&d.target, &movers, &obstacles, &params);
            let best = search
                .usable
                .iter()
                .find(|c| d.approach == 0 || c.dir == f64::from(d.approach))
                .copied();
            let Some(best) = best else {
                // Both corridors blocked: stand still and tell the coordinator who is in the
                // way; it tries another pair or moves the obstruction aside.
                self.dock = None;
                self.blocked_by = search.obstructions;
                if self.blocked_by.is_empty() {
                    self.blocked_by.push(d.partner);
                }
                return [0.0, 0.0];
            };
            self.dock = Some((
                d.pair,
                DockState {
                    dir: best.dir,
                    stage: best.stage,
                    room: best.room,
                    phase: Phase::Approach,
                    best_along: f64::NEG_INFINITY,
                    stall_ticks: 0,
                    rejoin: false,
                    anchor_pos: [me.x, me.y],
                    still_ticks: 0,
                    last_sign: 1.0,
                    last_v_sign: 1.0,
                },
            ));
        }
        let (_, state) = self.dock.as_mut().expect("docking state was just set");
        let normal = me.rotate(self.profile.body.points[d.my_point].normal());
        dock::staged_command(state, &d.target, normal, &movers, &obstacles, &params)
    }

    /// Alg. 3's connection bias and blend: û ← (1 − k_bias) û + k_bias u_bias for a robot in an assembly.
    pub fn blend_bias(&self, u_hat: [f64; 2], view: &View<'_>) -> [f64; 2] {
        if view.assembly.len() < 2 || self.settings.k_bias == 0.0 {
            return u_hat;
        }
        let b = connection_bias(self.index, &self.profile, view, self.settings.bias_gain);
        let k = self.settings.k_bias;
        [
            (1.0 - k) * u_hat[0] + k * b[0],
            (1.0 - k) * u_hat[1] + k * b[1],
        ]
    }

    /// A free robot makes its own û feasible (no QP round trip for a robot in no assembly).
    pub fn free_command(&self, u_hat: [f64; 2]) -> [f64; 2] {
        let (v, w) = self.profile.clamp_keep_speed(u_hat[0], u_hat[1]);
        [v, w]
    }

    /// Wheel PWM (left, right) for command u by the §V least squares.
    pub fn wheels(&self, u: [f64; 2]) -> (f64, f64) {
        pwm::map_to_pwm(
            &self.profile,
            u[0],
            u[1],
            PwmWeights::for_profile(&self.profile),
        )
    }
}

/// Leader mimic (Alg. 3: û_j = û_i for a coupled, non-busy robot j). We transfer the leader's
/// twist rigidly: the follower takes the leader's ω and the component along its own heading of the
/// velocity its centre has when the leader moves with (v, ω). For a follower with the leader's
/// heading and ω = 0 this is exactly û_j = û_i; otherwise it is what a rigid assembly needs.
pub fn mimic(leader: &Pose, leader_u: [f64; 2], follower: &Pose) -> [f64; 2] {
    let r = follower.position() - leader.position();
    let vel = leader.heading() * leader_u[0] + Vec2::new(-r.y, r.x) * leader_u[1];
    [vel.dot(&follower.heading()), leader_u[1]]
}

/// Alg. 3's connection bias u_bias[i] = Σ_j J_i⁺ (p_j − p_i) over (i, j) ∈ C_conn.
/// Interpretation: p_j − p_i is taken between the two *connection points* of each connected
/// pair (the robot centres are a body length apart, so their difference would pull coupled robots
/// into each other); the heading row is zero. `gain` scales metres of error to m/s.
pub fn connection_bias(me: usize, profile: &RobotProfile, view: &View<'_>, gain: f64) -> [f64; 2] {
    let pose = view.poses[me];
    let mut sum = [0.0, 0.0];
    for c in view.conn {
        let Some((mine, partner, theirs)) = c.from_side(me) else {
            continue;
        };
        let ci = profile.body.point_world(&pose, mine);
        let cj = view.profiles[partner]
            .body
            .point_world(&view.poses[partner], theirs);
        let d = (cj - ci) * gain;
        let u = pinv_apply(pose.theta, nalgebra::Vector3::new(d.x, d.y, 0.0));
        sum[0] += u[0];
        sum[1] += u[1];
    }
    sum
}

/// A `Dock` task as the staged law needs it.
struct StagedDock {
    pair: usize,
    partner: usize,
    my_point: usize,
    /// The goal pose: the partner's pose composed with the goal's relative pose.
    target: Pose,
    approach: i8,
}
