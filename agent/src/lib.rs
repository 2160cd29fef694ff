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
pub mod way;

use dock::{DockParams, DockState, MoverBody, Obstacle, Phase};
use puzzle_shared::kinematics::pinv_apply;
use puzzle_shared::{AlignLaw, ConnPair, Pose, RobotKind, RobotProfile, Task, Vec2, components};
use pwm::PwmWeights;

/// Control settings of one agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentSettings {
    /// The single-pair alignment law of a `Dock` task: the staged docking law ([`dock`], the
    /// default) or the paper's eq. 2 ([`paper`]).
    pub law: AlignLaw,
    /// Weight of the connection bias in Alg. 3 (û = (1 − k) û + k u_bias).
    pub k_bias: f64,
    /// θ_bias of eq. 2, radians.
    pub theta_bias: f64,
    /// Gain of the connection bias, 1/s: m/s of correction per metre of contact error.
    pub bias_gain: f64,
    /// Tuning of the staged docking law; an assembly that carries a pilot runs it slower.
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

/// Every profile's body circumradius, in order: a [`View`]'s `radii`.
pub fn radii(profiles: &[RobotProfile]) -> Vec<f64> {
    profiles.iter().map(|p| p.body.circumradius()).collect()
}

/// What an agent sees in one tick: the poses and profiles of the robots it sees (indexed in
/// scenario order), the members of its own assembly (itself included) and C_conn among them.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// Every robot's pose this tick, scenario order (only those it sees are read).
    pub poses: &'a [Pose],
    /// Every robot's profile, scenario order.
    pub profiles: &'a [RobotProfile],
    /// Every robot's circumradius, scenario order ([`radii`] of `profiles`): the bodies near a
    /// mover are sized every tick, and a read of each robot's profile was a cache miss each
    /// (a fifth of a crowded 256-robot tick).
    pub radii: &'a [f64],
    /// The robots of this agent's assembly it sees, itself included (just itself when it is
    /// free): a `Dock` task moves them as one body, and sees them all.
    pub assembly: &'a [usize],
    /// C_conn of this tick: the connected point pairs, which the connection bias pulls together.
    pub conn: &'a [ConnPair],
    /// The robots it sees, when that is part of the swarm (a [`puzzle_shared::Sight`]); `None`:
    /// every robot, their assemblies from `conn`.
    pub sees: Option<Sees<'a>>,
}

/// The part of the swarm an agent sees, and the assemblies of what it sees.
#[derive(Debug, Clone, Copy)]
pub struct Sees<'a> {
    /// The other robots it sees, ascending.
    pub others: &'a [usize],
    /// `assembly[k]` for each robot k it sees: the smallest index of k's assembly (k when free).
    pub assembly: &'a [usize],
    /// `wall[k]` for each robot k it sees: k's assembly has three robots or more.
    pub wall: &'a [bool],
}

impl View<'_> {
    /// The other robots the agent of `me` sees, ascending.
    fn others(&self, me: usize) -> std::borrow::Cow<'_, [usize]> {
        use std::borrow::Cow;
        match &self.sees {
            Some(s) => Cow::Borrowed(s.others),
            None => Cow::Owned((0..self.poses.len()).filter(|&k| k != me).collect()),
        }
    }

    /// The assemblies of the robots it sees: (`assembly`, `wall`) as in [`Sees`].
    fn groups(&self) -> (std::borrow::Cow<'_, [usize]>, std::borrow::Cow<'_, [bool]>) {
        use std::borrow::Cow;
        if let Some(s) = &self.sees {
            return (Cow::Borrowed(s.assembly), Cow::Borrowed(s.wall));
        }
        let comp = components(self.poses.len(), self.conn);
        let mut size = vec![0usize; comp.len()];
        for &c in &comp {
            size[c] += 1;
        }
        let wall = comp.iter().map(|&c| size[c] >= 3).collect();
        (Cow::Owned(comp), Cow::Owned(wall))
    }
}

/// One robot's agent state.
#[derive(Debug, Clone)]
pub struct Agent {
    /// The robot's index in scenario order: its place in every list of a [`View`].
    pub index: usize,
    /// The robot's profile: its body, feasibility polygon and wheel model.
    pub profile: RobotProfile,
    /// The control settings the agent runs with.
    pub settings: AgentSettings,
    dock: Option<(usize, DockState)>,
    goto: dock::GotoState,
    /// The staged law's state on the way to a `Wait` pose (kept while the pose moves up).
    wait: Option<DockState>,
    blocked_by: Vec<usize>,
}

impl Agent {
    /// The agent of the robot at `index` (scenario order), with no task under way.
    pub fn new(index: usize, profile: RobotProfile, settings: AgentSettings) -> Self {
        Self {
            index,
            profile,
            settings,
            dock: None,
            goto: dock::GotoState::default(),
            wait: None,
            blocked_by: Vec::new(),
        }
    }

    /// Robots that block both corridors of the current docking task, or hold a moving
    /// assembly's approach back (see [`GUARD_HELD_REPORT`]); empty when not blocked.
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
            Task::Wait {
                goal,
                heading,
                approach,
            } if view.assembly.len() < 2 && self.profile.kind == RobotKind::NonPilot => {
                self.dock = None;
                self.blocked_by.clear();
                return self.wait_command(&Pose::new(goal[0], goal[1], heading), approach, view);
            }
            Task::Clear { goal } | Task::Goto { goal } | Task::Wait { goal, .. } => {
                self.dock = None;
                self.wait = None;
                self.blocked_by.clear();
                let goal = Vec2::new(goal[0], goal[1]);
                if view.assembly.len() > 1 {
                    return self.carried_clear_command(goal, view);
                }
                return self.goto_command(goal, view);
            }
            _ => {}
        }
        self.goto = dock::GotoState::default();
        self.wait = None;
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
    /// pure pursuit, never slower than the dead band lets a wheel turn, and never pressing into
    /// another body ([`avoid::guard`]).
    fn goto_command(&mut self, goal: Vec2, view: &View<'_>) -> [f64; 2] {
        // Reached only by a robot alone (an assembly clears by `carried_clear_command`).
        let (movers, obstacles) = self.bodies(view);
        let body = movers[0];
        // (The axis test first: it is a few products, the contact test every near outline.)
        if let Some(u) = along_heading(goal, &body, self.settings.dock.v_creep)
            && avoid::touches(&body, &obstacles)
        {
            return avoid::guard(u, &body.pose, &[body], &obstacles);
        }
        let walls = dock::walls(&[body], &obstacles, &self.settings.dock);
        let via = way::next_point(&mut self.goto.way, body.pose.position(), goal, &walls);
        let window = avoid::window_command(
            &body,
            via,
            &obstacles,
            &avoid::AvoidParams::default(),
            self.goto.windowed,
        );
        self.goto.windowed = window.is_some();
        let u = window.unwrap_or_else(|| {
            // A point of the way is passed, never stopped at.
            let tol = if via == goal { GOTO_WITHIN } else { 0.0 };
            pursue_to(
                &mut self.goto,
                &self.settings.dock,
                via,
                tol,
                &body,
                &obstacles,
            )
        });
        let u = avoid::guard_or_escape(u, &body.pose, &[body], &obstacles);
        self.unwedged(u, goal, &body, &obstacles)
    }

    /// A robot on its way that has stood still for [`UNWEDGE_AFTER`] ticks short of its goal
    /// drives straight out the way the gap to its neighbours opens, for up to
    /// [`UNWEDGE_TICKS`] while the guard lets it ([`avoid::unwedge`]); `u` otherwise.
    fn unwedged(
        &mut self,
        u: [f64; 2],
        goal: Vec2,
        body: &MoverBody<'_>,
        obstacles: &[Obstacle<'_>],
    ) -> [f64; 2] {
        let short = (goal - body.pose.position()).norm() > GOTO_WITHIN;
        if let Some((v, left)) = self.goto.unwedge {
            let g = avoid::guard([v, 0.0], &body.pose, std::slice::from_ref(body), obstacles);
            if left > 0 && g == [v, 0.0] && short {
                self.goto.unwedge = Some((v, left - 1));
                return g;
            }
            self.goto.unwedge = None;
        }
        self.goto.still = if u == [0.0, 0.0] && short {
            self.goto.still + 1
        } else {
            0
        };
        if self.goto.still >= UNWEDGE_AFTER {
            let speed = self.settings.dock.v_creep;
            if let Some(w) =
                avoid::unwedge(&body.pose, std::slice::from_ref(body), obstacles, speed)
            {
                self.goto.still = 0;
                self.goto.unwedge = Some((w[0], UNWEDGE_TICKS));
                return w;
            }
        }
        u
    }

    /// The bodies that move with this robot (itself first, then the rest of its assembly) and
    /// every other body.
    fn bodies<'v>(&self, view: &View<'v>) -> (Vec<MoverBody<'v>>, Vec<Obstacle<'v>>) {
        let movers = std::iter::once(self.index)
            .chain(view.assembly.iter().copied().filter(|&m| m != self.index))
            .map(|m| MoverBody {
                pose: view.poses[m],
                profile: &view.profiles[m],
            })
            .collect();
        let (_, wall) = view.groups();
        let obstacles = view
            .others(self.index)
            .iter()
            .copied()
            .filter(|k| !view.assembly.contains(k))
            .map(|k| Obstacle {
                index: k,
                pose: view.poses[k],
                profile: &view.profiles[k],
                wall: wall[k],
                radius: view.radii[k],
            })
            .collect();
        (movers, obstacles)
    }

    /// A non-pilot holding a pilot, moving the two out of another's way (`Clear`): straight
    /// along its own heading toward `goal`'s foot on that axis, at its top speed with the pilot
    /// just above its dead band (the coordinator drives the pilot so), the way a pushed pair
    /// covers ground fastest: it turns slowly. Stops within 1 cm of the foot, and short of
    /// pressing another body ([`avoid::guard`]).
    fn carried_clear_command(&self, goal: Vec2, view: &View<'_>) -> [f64; 2] {
        let (movers, obstacles) = self.bodies(view);
        if carried_gains(&movers).is_none() {
            return [0.0, 0.0];
        }
        let me = movers[0].pose;
        let ahead = (goal - me.position()).dot(&me.heading());
        if ahead.abs() < 0.01 {
            return [0.0, 0.0];
        }
        self.drive_straight(ahead.signum(), &me, &movers, &obstacles)
            .unwrap_or([0.0, 0.0])
    }

    /// A pushed pair driving (`sign` +1 forward, −1 reverse): this non-pilot at its top speed
    /// straight on, the pilot just above its dead band; `None` where that would press a body.
    /// The pilot rolls a little faster than its pusher, so the guard looks three times as far
    /// ahead as for a single body.
    fn drive_straight(
        &self,
        sign: f64,
        leader: &Pose,
        movers: &[MoverBody<'_>],
        obstacles: &[Obstacle<'_>],
    ) -> Option<[f64; 2]> {
        let (v, w) = self.profile.clamp_keep_speed(sign * self.profile.b_v, 0.0);
        avoid::Guard::new(leader, movers, obstacles)
            .keeps_clear([v, w], 3.0)
            .then_some([v, w])
    }

    /// To a `Wait` pose: the staged law's approach to it along its axis (`approach` +1 driving
    /// forward, −1 in reverse, as the dock that follows will arrive), stopping within
    /// [`WAIT_WITHIN`] of it, so the dock starts there on its axis and aligned (a unicycle whose
    /// polygon has no turn in place cannot align where it stands). Never pressing a body.
    fn wait_command(&mut self, at: &Pose, approach: i8, view: &View<'_>) -> [f64; 2] {
        let me = view.poses[self.index];
        let params = DockParams {
            standoff: 0.0,
            ..self.settings.dock
        };
        let dir = if approach < 0 { -1.0 } else { 1.0 };
        let (movers, obstacles) = self.bodies(view);
        let state = self
            .wait
            .get_or_insert_with(|| DockState::new(dir, params.min_stage, WAIT_ROOM, &me));
        if (at.position() - me.position()).norm() < WAIT_WITHIN {
            return [0.0, 0.0];
        }
        let u = dock::staged_command(state, at, at.heading(), &movers, &obstacles, &params);
        avoid::guard(u, &me, &movers, &obstacles)
    }

    /// The staged docking law for a `Dock` task: the corridor is chosen when the pair starts
    /// (the coordinator's lane, where it chose one), then followed tick by tick.
    fn staged_command(&mut self, d: &StagedDock, view: &View<'_>) -> [f64; 2] {
        let me = view.poses[self.index];
        let (movers, obstacles) = self.bodies(view);
        let params = carrying_params(&self.settings.dock, &movers);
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
            self.dock = Some((d.pair, DockState::new(best.dir, best.stage, best.room, &me)));
        }
        let (_, state) = self.dock.as_mut().expect("docking state was just set");
        let normal = me.rotate(self.profile.body.points[d.my_point].normal());
        // A pushed assembly turns about a point ahead of its leader (the pilot's braked wheels
        // hold it back): the law steers that point, a unicycle's axle, to where it will be when
        // the leader is at its goal pose. Steering the leader's own centre, which swings out
        // the other way whenever the assembly turns, would hunt about the lane.
        let pivot = Pose::new(carried_pivot(&movers).unwrap_or(0.0), 0.0, 0.0);
        let target = d.target.compose(&pivot);
        let mut steered = movers.clone();
        steered[0].pose = me.compose(&pivot);
        state.pivot = pivot.x;
        let u = dock::staged_command(state, &target, normal, &steered, &obstacles, &params);
        // On the way to the corridor no body may be pressed. From its entry on, the corridor
        // search has already made sure the bodies slide flush past the goal's neighbours (the
        // partner's assembly), but not past a robot that came into the corridor since, another
        // mover crossing it on its way: for such a one the mover stands still.
        let u = if state.phase == Phase::Approach {
            let g = avoid::guard(u, &steered[0].pose, &movers, &obstacles);
            if g != u {
                state.guard_held += 1;
            } else if u != [0.0, 0.0] {
                state.guard_held = 0;
            }
            g
        } else {
            let strangers = strangers_to(d.partner, &obstacles, view);
            if avoid::guard(u, &steered[0].pose, &movers, &strangers) == u {
                u
            } else {
                [0.0, 0.0]
            }
        };
        // An assembly the guard has held back on its way for GUARD_HELD_REPORT ticks names the
        // bodies in its way as blocking it, as for a blocked corridor, so that the coordinator
        // moves them: an idle unit parked across its way (which holds still until told to
        // move) held a unit behind it backing out and pressing in again for minutes
        // (mesh36-seed3 with pilots, the unit beside the root). A lone robot steers round
        // bodies by the dynamic window instead.
        if movers.len() > 1 && state.guard_held >= GUARD_HELD_REPORT {
            state.guard_held = 0;
            let strangers = strangers_to(d.partner, &obstacles, view);
            let in_the_way = avoid::bodies_within(&movers, &strangers, IN_THE_WAY_GAP);
            if !in_the_way.is_empty() {
                self.dock = None;
                self.blocked_by = in_the_way;
                return [0.0, 0.0];
            }
        }
        let far =
            (d.target.position() - me.position()).norm() > DRIVE_FROM || state.to_go > DRIVE_TO_GO;
        let aimed = far && state.phase == Phase::Approach && u[0] != 0.0;
        match carried_gains(&movers) {
            // Far out and heading straight for where the law steers: both drive.
            Some(g) if aimed && u[1].abs() < 4.0 * DRIVE_AIM => self
                .drive_straight(u[0].signum(), &me, &movers, &obstacles)
                .unwrap_or_else(|| push_command(u, g, &self.profile)),
            Some(g) => push_command(u, g, &self.profile),
            None => u,
        }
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

/// A goal straight ahead or behind on the robot's own axis (within [`ON_AXIS`]), for a robot
/// touching another: the schedule's order to back off a body length from a robot it let go
/// of, which it gives along the robot's heading. Driven straight at `speed` (at least what the
/// dead band lets a wheel turn), without turning: two robots latched flush side by side slide
/// past each other so, where pursuit steered around the neighbour's bounding circle, turned a
/// corner into it and stood so for good. `None` off the axis, farther than [`BACK_OFF_REACH`]
/// (the crowd's own avoidance steers longer ways), or within 1 cm of the goal. (Taken for
/// every short goal on the axis, touching or not, it stood robots spreading out still before a
/// guard that the dynamic window would have steered around: 16-robot goals with pilots formed
/// 22 of 32 instead of 25.)
fn along_heading(goal: Vec2, body: &MoverBody<'_>, speed: f64) -> Option<[f64; 2]> {
    let to = goal - body.pose.position();
    let h = body.pose.heading();
    let along = to.dot(&h);
    let lateral = h.x * to.y - h.y * to.x;
    if lateral.abs() > ON_AXIS || along.abs() < 0.01 || along.abs() > BACK_OFF_REACH {
        return None;
    }
    let v_min = body.profile.k_v * body.profile.m_min;
    let (v, w) = body
        .profile
        .clamp_keep_speed(along.signum() * speed.max(v_min), 0.0);
    Some([v, w])
}

/// How far off a robot's axis a goal may lie and still be driven to straight, metres.
const ON_AXIS: f64 = 0.01;
/// The longest way driven straight so, metres (a back-off is a body length, 0.05).
const BACK_OFF_REACH: f64 = 0.08;

/// A `Goto` or `Clear` ends this near its goal, metres.
const GOTO_WITHIN: f64 = 0.02;

/// Ticks a robot on its way stands still short of its goal before it tries driving straight
/// out of a wedge ([`Agent::unwedged`]).
const UNWEDGE_AFTER: u32 = 100;

/// Most ticks a robot drives straight out of a wedge (at creep speed, 4.5 cm).
const UNWEDGE_TICKS: u32 = 100;

/// Pure pursuit to `goal` (zero within `tol`), at least as fast as the dead band lets a wheel
/// turn.
fn pursue_to(
    state: &mut dock::GotoState,
    params: &DockParams,
    goal: Vec2,
    tol: f64,
    body: &MoverBody<'_>,
    obstacles: &[Obstacle<'_>],
) -> [f64; 2] {
    let [v, w] = dock::goto_command(state, body, goal, obstacles, tol, params);
    // A wheel below M_min does not turn (§V): a slower approach would stall short of
    // the goal. This matters for a pilot, whose slowest straight speed is 0.144 m/s.
    let v_min = body.profile.k_v * body.profile.m_min;
    if v != 0.0 && v.abs() < v_min {
        let (v, w) = body.profile.clamp_keep_speed(v.signum() * v_min, w);
        return [v, w];
    }
    [v, w]
}

/// The docking law's tuning for an assembly that holds a pilot. The slowest a pilot's wheels
/// turn (k_v · M_min = 0.144 m/s) is faster than a non-pilot can drive at all (0.11 m/s), so the
/// two can never roll together: the pilot's wheels stay below their dead band (stopped) and the
/// non-pilot pushes it ([`push_command`]). The law then plans for the assembly's own, slower
/// motion, and a slow approach is not taken for a stuck one.
fn carrying_params(params: &DockParams, movers: &[MoverBody<'_>]) -> DockParams {
    let Some([g_v, _]) = carried_gains(movers) else {
        return *params;
    };
    let v = CARRY_SPEED * g_v;
    DockParams {
        v_cruise: params.v_cruise.min(v),
        v_creep: params.v_creep.min(v),
        v_transit: params.v_transit.min(v),
        stuck_move: params.stuck_move * v / params.v_cruise,
        // The axis-tracking law's ω grows as its speed falls (ω_n² e / v): slowed as much, it
        // asks for turns the pushed assembly can make.
        omega_n: params.omega_n * v / params.v_cruise,
        // A pushed assembly answers its leader's turns slowly and slips: it starts the final
        // approach farther out and nearly aligned, so it reaches the staging pose aligned.
        run_up: params.run_up.max(CARRY_RUN_UP),
        entry_heading_error: params.entry_heading_error.min(CARRY_ENTRY_HEADING),
        // The feasibility polygon of §VI-A has no turn in place (its halves meet only at the
        // origin), and the push command saturates at ±(CARRY_SPEED, CARRY_TURN) either way, so
        // the guidance field's forward arc and the pursuit's backing arc are exact inverses of
        // each other. Where the straight way to the corridor's entry grazes a body, one 0.1 mm
        // step brings a detour (pursuit, in reverse) and the next takes it away (field,
        // forward): the pair alternated tick by tick and stood still for minutes
        // (mesh16-seed15 with pilots, 37 cm from its slot for 250 s). Backing on until the
        // field's heading is near keeps one direction of travel.
        reverse_onto_field: true,
        ..*params
    }
}

/// A pushed assembly's run-up to its staging pose, metres (see [`DockParams::run_up`]).
pub const CARRY_RUN_UP: f64 = 0.05;
/// A pushed assembly's largest heading error entering the final approach, radians.
pub const CARRY_ENTRY_HEADING: f64 = 0.15;

/// How fast a non-pilot pushes a pilot it holds, m/s: with [`CARRY_TURN`], the push moves its
/// contact with the pilot by less than the 0.05 m/s a coupling absorbs (the knob's play), and
/// keeps the pilot's own command below its dead band.
pub const CARRY_SPEED: f64 = 0.03;
/// How fast a non-pilot that pushes a pilot may turn, rad/s (see [`CARRY_SPEED`]).
pub const CARRY_TURN: f64 = 1.0;

/// A carried pilot's pair farther than this from its goal pose (metres), or than
/// [`DRIVE_TO_GO`] from the point its approach steers for, heading within `DRIVE_AIM` (radians)
/// of where the docking law steers, drives instead of being pushed: the non-pilot at its top
/// speed straight ahead and the pilot just above its dead band, their speeds close enough
/// (0.034 m/s apart) for the coupling's play. Neither can turn so (the pilot's slower wheel
/// would drop into the dead band, the non-pilot's polygon allows no turn at top speed), so it
/// aims first, pushed, and then drives.
pub const DRIVE_FROM: f64 = 0.2;
/// A pushed pair's approach drives (see [`DRIVE_FROM`]) while the point it steers for (the
/// corridor's entry, the rejoin point behind it, a detour's corner) is farther than this, metres,
/// even within [`DRIVE_FROM`] of its goal pose: the rejoin point alone lies 0.23 m out along the
/// lane, and pushed the whole way (1 cm/s) a unit's approaches round its slot took most of its
/// 60-130 s docks, where a lone robot docks in 10 s.
pub const DRIVE_TO_GO: f64 = 0.05;
/// How closely a carried pilot's pair must head where the docking law steers before it drives
/// (see [`DRIVE_FROM`]), radians: the law's approach turns at 4 rad/s per radian off, so the test
/// is |ω| < 4 · `DRIVE_AIM`.
pub const DRIVE_AIM: f64 = 0.05;

/// The bodies of `obstacles` outside `partner`'s assembly.
fn strangers_to<'a>(
    partner: usize,
    obstacles: &[Obstacle<'a>],
    view: &View<'_>,
) -> Vec<Obstacle<'a>> {
    let (assembly, _) = view.groups();
    obstacles
        .iter()
        .filter(|o| assembly[o.index] != assembly[partner])
        .copied()
        .collect()
}

/// Approach ticks a moving assembly's command may be held back by the contact guard before
/// it reports the bodies in its way as blocking it (2 s of the law's tries).
pub const GUARD_HELD_REPORT: u32 = 200;
/// A body nearer than this to a held-back assembly (metres, body to body) is in its way.
const IN_THE_WAY_GAP: f64 = 0.02;

/// A robot on its way to a `Wait` pose stops this near it, metres: a queue's place moves up a
/// few millimetres a tick behind the mover ahead, and chasing each step would never stop.
pub const WAIT_WITHIN: f64 = 0.01;

/// The clear room a `Wait` approach assumes past its staging distance, metres (the queue's
/// place keeps a body and a half from every other body).
const WAIT_ROOM: f64 = 0.06;

/// Weight of a pilot's (four geared) wheels against a non-pilot's in the skid-steer model of a
/// rigid assembly, and of sliding sideways against rolling: the world's own model.
const PILOT_WHEEL_WEIGHT: f64 = 2.0;
const LATERAL_WEIGHT: f64 = 1.0;
/// Distance between a robot's two drive wheels, metres.
const WHEEL_BASE: f64 = 0.04;

/// For a leader (a non-pilot, `movers[0]`) pushing an assembly whose pilots' wheels stand still:
/// how much of the leader's forward speed and of its turn rate the assembly takes on, by the
/// skid-steer model (the assembly's twist is the weighted least-squares compromise of every
/// wheel's rolling along its heading and not sliding across it). `None` when the assembly holds
/// no pilot or the leader is one.
pub fn carried_gains(movers: &[MoverBody<'_>]) -> Option<[f64; 2]> {
    let (x, _) = carried_response(movers)?;
    gains_of(&x, movers[0].pose.heading())
}

/// The assembly's speed along the leader's heading `h` and its turn rate, per unit of each, from
/// its skid-steer response `x`; `None` when either is too small to push by.
fn gains_of(x: &nalgebra::Matrix3x2<f64>, h: Vec2) -> Option<[f64; 2]> {
    let g_v = x[(0, 0)] * h.x + x[(1, 0)] * h.y;
    let g_w = x[(2, 1)];
    (g_v > 1e-3 && g_w > 1e-3).then_some([g_v, g_w])
}

/// Where on its heading axis a pushed assembly turns when its leader turns: the point a turn
/// of the leader leaves still, as a signed distance ahead of the leader's centre (metres).
/// `None` as for [`carried_gains`].
pub fn carried_pivot(movers: &[MoverBody<'_>]) -> Option<f64> {
    let (x, c) = carried_response(movers)?;
    let leader = movers[0].pose;
    gains_of(&x, leader.heading())?;
    let w = x[(2, 1)];
    // v_c + ω × (p − c) = 0 for the centre's velocity v_c under a unit turn.
    let p = c + Vec2::new(-x[(1, 1)] / w, x[(0, 1)] / w);
    Some((p - leader.position()).dot(&leader.heading()))
}

/// The skid-steer response of a pushed assembly: columns the twist (v_x, v_y, ω) of its
/// centroid (returned beside it) per unit of the leader's forward speed and of its turn rate.
fn carried_response(movers: &[MoverBody<'_>]) -> Option<(nalgebra::Matrix3x2<f64>, Vec2)> {
    let leader = movers.first()?;
    if movers.len() < 2
        || leader.profile.kind == RobotKind::Pilot
        || movers.iter().all(|m| m.profile.kind != RobotKind::Pilot)
    {
        return None;
    }
    let c = movers
        .iter()
        .fold(Vec2::zeros(), |a, m| a + m.pose.position())
        / movers.len() as f64;
    let half = WHEEL_BASE / 2.0;
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    // Right-hand sides for a unit forward speed and a unit turn rate of the leader.
    let mut atb = nalgebra::Matrix3x2::<f64>::zeros();
    for (k, m) in movers.iter().enumerate() {
        let w = if m.profile.kind == RobotKind::Pilot {
            PILOT_WHEEL_WEIGHT
        } else {
            1.0
        };
        let h = m.pose.heading();
        let nrm = Vec2::new(-h.y, h.x);
        for side in [1.0, -1.0] {
            let r = m.pose.position() + nrm * (side * half) - c;
            let perp = Vec2::new(-r.y, r.x);
            let roll = nalgebra::Vector3::new(h.x, h.y, h.dot(&perp));
            let slide = nalgebra::Vector3::new(nrm.x, nrm.y, nrm.dot(&perp));
            ata += roll * roll.transpose() * w + slide * slide.transpose() * (w * LATERAL_WEIGHT);
            if k == 0 {
                // Wheel speed v − side·ω·half for the leader's (v, ω); the others stand still.
                atb.column_mut(0).axpy(w, &roll, 1.0);
                atb.column_mut(1).axpy(-w * side * half, &roll, 1.0);
            }
        }
    }
    Some((ata.lu().solve(&atb)?, c))
}

/// The leader's command that makes a pushed assembly move as the docking law asked, `u` =
/// [v, ω] for the assembly: each part divided by the assembly's gain, within the push limits and
/// the leader's polygon.
pub fn push_command(u: [f64; 2], gains: [f64; 2], profile: &RobotProfile) -> [f64; 2] {
    let v = (u[0] / gains[0]).clamp(-CARRY_SPEED, CARRY_SPEED);
    let w = (u[1] / gains[1]).clamp(-CARRY_TURN, CARRY_TURN);
    let (v, w) = profile.clamp_keep_speed(v, w);
    [v, w]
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
