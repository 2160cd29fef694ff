//! Moving among many: a sampled dynamic window (Fox, Burgard, Thrun 1997) over the robot's own
//! feasibility polygon, for free robots that drive to a point through a crowd (making room,
//! `Clear`; spreading out, `Goto`).
//!
//! Why not ORCA (`dodgy_2d`): ORCA picks a holonomic velocity, and these robots are unicycles
//! whose feasible (v, ω) is the polygon O-A-B-A′ with a dead band below it — no turning in place,
//! no creeping. Starts as crowded as 1 cm between bodies leave no holonomic velocity a unicycle
//! could follow. Sampling (v, ω) inside the polygon and rolling the exact unicycle arc forward
//! for a horizon keeps every candidate feasible by construction; the others' poses are those of
//! this tick (an agent sees no one's velocity), so the window treats them as still for the
//! horizon and re-plans every tick.

use crate::dock::{MoverBody, Obstacle};
use puzzle_shared::{Pose, Vec2, wrap_angle};

/// Tuning of the window. Distances in metres, times in seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AvoidParams {
    /// How far ahead each candidate is rolled out (1.0).
    pub horizon: f64,
    /// Time step of the roll-out, at whose poses the clearance is checked (0.1).
    pub step: f64,
    /// Clearance kept between bounding circles (0.004).
    pub margin: f64,
    /// Obstacles farther than this from the robot are ignored (0.3).
    pub near: f64,
    /// The window takes over only while some obstacle's bounding circle is closer than this to
    /// the robot's (0.04) and the goal farther than `open_goal`: elsewhere plain pursuit steers
    /// better (it settles on the goal, where a window's one-second arcs overshoot).
    pub crowded: f64,
    /// Once steering, the window keeps steering until every obstacle is `crowded + release`
    /// away (0.02): with one threshold, a robot at it alternates tick by tick between the
    /// window (which backs away) and pursuit (which drives back in) and never leaves.
    pub release: f64,
    /// Within this of its goal the robot is left to plain pursuit, crowded or not (0.08).
    pub open_goal: f64,
}

impl Default for AvoidParams {
    fn default() -> Self {
        Self {
            horizon: 1.0,
            step: 0.1,
            margin: 0.004,
            near: 0.3,
            crowded: 0.04,
            release: 0.02,
            open_goal: 0.08,
        }
    }
}

/// The pose after driving (v, ω) for `t` from `p` (exact arc).
pub fn roll(p: &Pose, v: f64, w: f64, t: f64) -> Pose {
    let (sin0, cos0) = p.theta.sin_cos();
    let q = roll_position(p, sin0, cos0, v, w, t);
    let theta = if w.abs() < 1e-9 {
        p.theta
    } else {
        wrap_angle(p.theta + w * t)
    };
    Pose::new(q.x, q.y, theta)
}

/// Where [`roll`] ends, given the sine and cosine of `p`'s heading: the window rolls hundreds
/// of arcs from one pose each tick, so it takes them once.
fn roll_position(p: &Pose, sin0: f64, cos0: f64, v: f64, w: f64, t: f64) -> Vec2 {
    if w.abs() < 1e-9 {
        return Vec2::new(p.x + v * t * cos0, p.y + v * t * sin0);
    }
    let (sin1, cos1) = (p.theta + w * t).sin_cos();
    Vec2::new(p.x + v / w * (sin1 - sin0), p.y - v / w * (cos1 - cos0))
}

/// The straight speeds the window samples, slowest and fastest: from the slowest the wheels
/// turn at (the dead band); a pilot crosses a crowd at its slowest, a non-pilot up to twice the
/// speed of its sharpest turn.
fn speed_range(prof: &puzzle_shared::RobotProfile) -> (f64, f64) {
    let v_min = (prof.k_v * prof.m_min).max(0.2 * prof.a_v);
    let v_max = prof
        .v_max
        .min(prof.b_v)
        .min(2.0 * prof.a_v.max(v_min))
        .min(v_min.max(0.1));
    (v_min, v_max)
}

/// The five straight speeds the window samples, evenly across [`speed_range`] (each is tried
/// forward and in reverse).
fn sampled_speeds(prof: &puzzle_shared::RobotProfile) -> [f64; 5] {
    let (v_min, v_max) = speed_range(prof);
    std::array::from_fn(|k| v_min + (v_max - v_min) * k as f64 / 4.0)
}

/// The nine turn rates the window samples at speed `v`, evenly across the polygon's limits.
fn sampled_turns(prof: &puzzle_shared::RobotProfile, v: f64) -> impl Iterator<Item = f64> {
    let lim = prof.omega_limit(v);
    (0..9).map(move |j| lim * (j as f64 / 4.0 - 1.0))
}

/// The window's score of a safe arc: its progress toward the goal, its clearance (counted up to
/// [`CLEAR_COUNTED`]) and a little against turning.
fn arc_score(progress: f64, clear: f64, w: f64) -> f64 {
    progress + 0.3 * clear.clamp(-0.02, CLEAR_COUNTED) - 0.002 * w.abs()
}

/// The most clearance along an arc the window's score counts, metres: beyond it one arc is as
/// clear as another.
const CLEAR_COUNTED: f64 = 0.03;

/// The best command toward `goal` that keeps the robot's bounding circle clear of every
/// obstacle's over the horizon (an obstacle already closer may only get farther), or `None`
/// when the robot is not crowded or is close to its goal (plain pursuit will do). Stands still
/// when no candidate is safe. `engaged`: the window steered last tick (it then lets go only
/// past `crowded + release`).
pub fn window_command(
    me: &MoverBody<'_>,
    goal: Vec2,
    obstacles: &[Obstacle<'_>],
    params: &AvoidParams,
    engaged: bool,
) -> Option<[f64; 2]> {
    let p = me.pose;
    let r = me.profile.body.circumradius();
    let near: Vec<(Vec2, f64, f64)> = obstacles
        .iter()
        .filter_map(|o| {
            let start = o.pose.distance(&p);
            (start < params.near).then(|| {
                let keep = r + o.radius + params.margin;
                (o.pose.position(), keep, start)
            })
        })
        .collect();
    let d_goal = (goal - p.position()).norm();
    let within = params.crowded + if engaged { params.release } else { 0.0 };
    let crowded = near
        .iter()
        .any(|&(c, keep, _)| (c - p.position()).norm() - keep < within);
    if !crowded || d_goal < params.open_goal {
        return None;
    }
    let prof = me.profile;
    let mut best: Option<(f64, [f64; 2])> = None;
    let steps = (params.horizon / params.step).round().max(1.0) as usize;
    let (sin0, cos0) = p.theta.sin_cos();
    // An arc at `speed` ends within speed × horizon of the robot (its chord is no longer than
    // it), so an obstacle farther than that plus its keep plus the clearance the score counts
    // (`CLEAR_COUNTED`) can neither make the arc unsafe nor change its score: it is left out of
    // that speed's arcs, which changes no choice (the 1 mm more is for rounding). In a crowd
    // the disc of `near` holds some 60 bodies, and this was most of an agent's time.
    // The same holds at each step for the distance travelled by then, so with the bodies
    // nearest (by gap) first a step looks at bodies only until the first out of its reach.
    let mut near = near;
    near.sort_by(|a, b| (a.2 - a.1).total_cmp(&(b.2 - b.1)));
    let out_of_reach =
        |keep: f64, start: f64, travel: f64| start - keep - travel > CLEAR_COUNTED + 0.001;
    let mut reach = Vec::with_capacity(near.len());
    for speed in sampled_speeds(prof) {
        let horizon = speed.abs() * params.step * steps as f64;
        reach.clear();
        reach.extend(
            near.iter()
                .take_while(|&&(_, keep, start)| !out_of_reach(keep, start, horizon)),
        );
        for sign in [1.0, -1.0] {
            let v = sign * speed;
            for w in sampled_turns(prof, v) {
                let mut clear = f64::INFINITY;
                let mut safe = true;
                for s in 1..=steps {
                    let t = params.step * s as f64;
                    let q = roll_position(&p, sin0, cos0, v, w, t);
                    let travel = speed.abs() * t;
                    for &(c, keep, start) in &reach {
                        if out_of_reach(keep, start, travel) {
                            break;
                        }
                        let d = (q - c).norm();
                        if d < keep.min(start) - 1e-6 {
                            safe = false;
                            break;
                        }
                        clear = clear.min(d - keep);
                    }
                    if !safe {
                        break;
                    }
                }
                if !safe {
                    continue;
                }
                let end = roll_position(&p, sin0, cos0, v, w, params.horizon);
                let score = arc_score(d_goal - (goal - end).norm(), clear, w);
                if best.is_none_or(|(b, _)| score > b) {
                    best = Some((score, [v, w]));
                }
            }
        }
    }
    Some(best.map_or([0.0, 0.0], |(_, u)| u))
}

/// Gap below which a mover may not close in on a body it is not docking with, metres.
pub const GUARD_GAP: f64 = 0.003;
/// How far ahead a mover's command is rolled out to see whether it would, seconds: a little
/// more than the noise and the mimic's one-tick lag can carry a body in.
pub const GUARD_HORIZON: f64 = 0.08;

/// Keeps a mover (its rigid assembly's bodies `movers`, whose twist `u` is that of the point
/// `steered`: the leader's centre, or a pushed assembly's pivot) from pressing into a body it
/// does not dock with. The world, like a real body, refuses to interpenetrate: a command that closes
/// such a gap below [`GUARD_GAP`] within [`GUARD_HORIZON`] moves nothing and only grinds
/// (a free robot pushed in place, a collision counted every time the contact starts again).
/// Such a command is replaced by turning on the spot where that keeps clear (a pushed assembly
/// turns about its pivot; a lone robot's polygon has no turn in place, so its command then
/// comes out as standing still), else by standing still; the laws' own stuck watch then backs
/// the mover out. A command that keeps or opens
/// the gap passes as it is, also within it (sliding past, backing away).
pub fn guard(
    u: [f64; 2],
    steered: &Pose,
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
) -> [f64; 2] {
    Guard::new(steered, movers, obstacles).check(u)
}

/// [`guard`] for a lone robot driving to a point (`Clear`, `Goto`): where `u` would press a body
/// and nothing else was asked, the same arc backwards, or mirrored, or both — the first that
/// keeps clear — rather than standing still. The dynamic window keeps bounding circles apart
/// and the guard the bodies themselves; two squares turned against each other can satisfy the
/// one and not the other, and a robot between them would stand there for good (a lone robot
/// has no stuck watch; a docking mover's backs it out).
pub fn guard_or_escape(
    u: [f64; 2],
    steered: &Pose,
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
) -> [f64; 2] {
    let guard = Guard::new(steered, movers, obstacles);
    let g = guard.check(u);
    if g == u || u == [0.0, 0.0] {
        return g;
    }
    [[-u[0], u[1]], [u[0], -u[1]], [-u[0], -u[1]]]
        .into_iter()
        .find(|&alt| guard.keeps_clear(alt, 1.0))
        .unwrap_or(g)
}

/// A lone robot that stands still for want of a safe arc, close beside another body: straight
/// ahead or straight back at `speed`, whichever opens the gap to the bodies near it more, where
/// the guard lets it; `None` where neither opens it. Two squares side by side and a few degrees
/// from parallel can each hold the other: every arc of the one swings a corner into the other,
/// the dynamic window keeps their bounding circles (which overlap) from closing, and the robot
/// whose goal lies the way the gap closes stood there for good beside a pushed pair that could
/// not move either (polyomino16-seed2 with pilots: 230 s). Driving straight the way the gap
/// opens is the one way out.
pub fn unwedge(
    steered: &Pose,
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
    speed: f64,
) -> Option<[f64; 2]> {
    let guard = Guard::new(steered, movers, obstacles);
    if guard.outlines.is_empty() {
        return None;
    }
    [speed, -speed]
        .into_iter()
        .map(|v| (v, guard.gap(&roll(&guard.leader, v, 0.0, GUARD_HORIZON))))
        .filter(|&(v, g)| g > guard.now + 1e-5 && guard.keeps_clear([v, 0.0], 1.0))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(v, _)| [v, 0.0])
}

/// The bodies of `obstacles` within `gap` of any of the bodies `movers` (indices, scenario
/// order).
pub fn bodies_within(movers: &[MoverBody<'_>], obstacles: &[Obstacle<'_>], gap: f64) -> Vec<usize> {
    let mine: Vec<(Pose, f64, Vec<Vec2>)> = movers
        .iter()
        .map(|m| {
            let r = m.profile.body.circumradius();
            (m.pose, r, m.profile.body.outline_world(&m.pose))
        })
        .collect();
    obstacles
        .iter()
        .filter(|o| {
            mine.iter().any(|(p, r, outline)| {
                o.pose.distance(p) < r + o.radius + gap
                    && puzzle_shared::geometry::polygon_distance(
                        outline,
                        &o.profile.body.outline_world(&o.pose),
                    ) < gap
            })
        })
        .map(|o| o.index)
        .collect()
}

/// Whether robot `me`'s body is within [`GUARD_GAP`] of another's (touching it, or as good as).
pub fn touches(me: &MoverBody<'_>, obstacles: &[Obstacle<'_>]) -> bool {
    let r = me.profile.body.circumradius() + GUARD_GAP;
    let mine = me.profile.body.outline_world(&me.pose);
    obstacles.iter().any(|o| {
        o.pose.distance(&me.pose) < r + o.radius
            && puzzle_shared::geometry::polygon_distance(
                &mine,
                &o.profile.body.outline_world(&o.pose),
            ) < GUARD_GAP
    })
}

/// The smallest of signed `gaps`, zero where bodies touch or overlap (infinite for none).
fn smallest(gaps: &[f64]) -> f64 {
    gaps.iter().copied().fold(f64::INFINITY, f64::min).max(0.0)
}

/// The contact guard's view of one tick (see [`guard`]): the mover's bodies relative to the
/// steered point, the outlines of the bodies near enough to matter and the gap to them now,
/// gathered once for every command tried against them.
pub struct Guard<'a> {
    leader: Pose,
    movers: &'a [MoverBody<'a>],
    rel: Vec<Pose>,
    outlines: Vec<Vec<Vec2>>,
    /// The smallest gap to all of them now (zero where they touch or overlap).
    now: f64,
    /// The gap to each of them now, negative by the depth where bodies overlap.
    now_each: Vec<f64>,
}

impl<'a> Guard<'a> {
    /// The guard for the assembly `movers`, whose twist is that of the point `steered`.
    pub fn new(steered: &Pose, movers: &'a [MoverBody<'a>], obstacles: &[Obstacle<'_>]) -> Self {
        let leader = *steered;
        let rel: Vec<Pose> = movers.iter().map(|m| leader.relative(&m.pose)).collect();
        let reach = movers
            .iter()
            .map(|m| leader.distance(&m.pose) + m.profile.body.circumradius())
            .fold(0.0, f64::max);
        let outlines: Vec<Vec<Vec2>> = obstacles
            .iter()
            .filter(|o| o.pose.distance(&leader) < reach + o.radius + 0.05)
            .map(|o| o.profile.body.outline_world(&o.pose))
            .collect();
        let mut guard = Self {
            leader,
            movers,
            rel,
            outlines,
            now: f64::INFINITY,
            now_each: Vec::new(),
        };
        if !guard.outlines.is_empty() {
            guard.now_each = guard.gaps(&leader);
            guard.now = smallest(&guard.now_each);
        }
        guard
    }

    /// The gap between the mover's bodies, with the steered point at `at`, and each body near
    /// it; negative by the depth where they would overlap. (A gap clamped at zero cannot tell
    /// sliding along a body it touches from pressing into it.)
    fn gaps(&self, at: &Pose) -> Vec<f64> {
        let mine: Vec<Vec<Vec2>> = self
            .movers
            .iter()
            .zip(&self.rel)
            .map(|(m, r)| m.profile.body.outline_world(&at.compose(r)))
            .collect();
        self.outlines
            .iter()
            .map(|o| {
                mine.iter()
                    .map(|m| puzzle_shared::geometry::signed_distance(m, o))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    /// The smallest gap between the mover's bodies, with the steered point at `at`, and the
    /// bodies near it.
    fn gap(&self, at: &Pose) -> f64 {
        smallest(&self.gaps(at))
    }

    /// Whether `u`, rolled out `ahead` times as far as [`GUARD_HORIZON`] (as `ahead` times the
    /// command for that time: the same arc), keeps every gap it closes at least [`GUARD_GAP`].
    pub fn keeps_clear(&self, u: [f64; 2], ahead: f64) -> bool {
        if self.outlines.is_empty() {
            return true;
        }
        let (v, w) = (ahead * u[0], ahead * u[1]);
        ![0.5, 1.0].iter().any(|f| {
            let after = self.gaps(&roll(&self.leader, v, w, GUARD_HORIZON * f));
            after
                .iter()
                .zip(&self.now_each)
                .any(|(&g, &now)| g < GUARD_GAP && g < now - 1e-5)
        })
    }

    /// `u` where it keeps clear; else turning on the spot where that does; else standing still.
    pub fn check(&self, u: [f64; 2]) -> [f64; 2] {
        if self.keeps_clear(u, 1.0) {
            u
        } else if u[1] != 0.0 && self.keeps_clear([0.0, u[1]], 1.0) {
            [0.0, u[1]]
        } else {
            [0.0, 0.0]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use puzzle_shared::RobotProfile;

    /// The window as first written: every near body at every step of every arc, each roll-out
    /// from the pose alone. The window's pruning must choose exactly as this does.
    fn window_reference(
        me: &MoverBody<'_>,
        goal: Vec2,
        obstacles: &[Obstacle<'_>],
        params: &AvoidParams,
        engaged: bool,
    ) -> Option<[f64; 2]> {
        let p = me.pose;
        let r = me.profile.body.circumradius();
        let near: Vec<(Vec2, f64, f64)> = obstacles
            .iter()
            .filter(|o| o.pose.distance(&p) < params.near)
            .map(|o| {
                let keep = r + o.profile.body.circumradius() + params.margin;
                (o.pose.position(), keep, o.pose.distance(&p))
            })
            .collect();
        let within = params.crowded + if engaged { params.release } else { 0.0 };
        let crowded = near
            .iter()
            .any(|&(c, keep, _)| (c - p.position()).norm() - keep < within);
        if !crowded || (goal - p.position()).norm() < params.open_goal {
            return None;
        }
        let prof = me.profile;
        let d0 = (goal - p.position()).norm();
        let mut best: Option<(f64, [f64; 2])> = None;
        let steps = (params.horizon / params.step).round().max(1.0) as usize;
        for speed in sampled_speeds(prof) {
            for sign in [1.0, -1.0] {
                let v = sign * speed;
                for w in sampled_turns(prof, v) {
                    let mut clear = f64::INFINITY;
                    let mut safe = true;
                    for s in 1..=steps {
                        let q = roll(&p, v, w, params.step * s as f64).position();
                        for &(c, keep, start) in &near {
                            let d = (q - c).norm();
                            if d < keep.min(start) - 1e-6 {
                                safe = false;
                                break;
                            }
                            clear = clear.min(d - keep);
                        }
                        if !safe {
                            break;
                        }
                    }
                    if !safe {
                        continue;
                    }
                    let end = roll(&p, v, w, params.horizon).position();
                    let score = arc_score(d0 - (goal - end).norm(), clear, w);
                    if best.is_none_or(|(b, _)| score > b) {
                        best = Some((score, [v, w]));
                    }
                }
            }
        }
        Some(best.map_or([0.0, 0.0], |(_, u)| u))
    }

    proptest! {
        /// In random crowds (a few to 60 bodies within 0.1 to 0.4 m, any headings, pilots among
        /// them), the window with its pruning gives the very command of the plain one.
        #[test]
        fn the_pruned_window_chooses_as_the_plain_one(
            spread in 0.1f64..0.4,
            others in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -3.2f64..3.2, any::<bool>()), 1..60),
            me_pilot in any::<bool>(),
            heading in -3.2f64..3.2,
            goal in (-1.0f64..1.0, -1.0f64..1.0),
            engaged in any::<bool>(),
        ) {
            let (np, pilot) = (RobotProfile::non_pilot(), RobotProfile::pilot());
            let me = MoverBody {
                pose: Pose::new(0.0, 0.0, heading),
                profile: if me_pilot { &pilot } else { &np },
            };
            let obstacles: Vec<Obstacle<'_>> = others
                .iter()
                .enumerate()
                .map(|(k, &(x, y, t, is_pilot))| {
                    let pose = Pose::new(spread * x, spread * y, t);
                    Obstacle::new(k, pose, if is_pilot { &pilot } else { &np }, false)
                })
                .collect();
            let goal = Vec2::new(goal.0, goal.1);
            let params = AvoidParams::default();
            prop_assert_eq!(
                window_command(&me, goal, &obstacles, &params, engaged),
                window_reference(&me, goal, &obstacles, &params, engaged)
            );
        }
    }

    #[test]
    fn a_boxed_in_robot_backs_out_the_only_open_way() {
        let np = RobotProfile::non_pilot();
        let me = MoverBody {
            pose: Pose::new(0.0, 0.0, 0.0),
            profile: &np,
        };
        // Neighbours 1 cm (between bounding circles) ahead, left and right; behind is open.
        let gap = 2.0 * np.body.circumradius() + 0.01;
        let others: Vec<Pose> = [(gap, 0.0), (0.0, gap), (0.0, -gap)]
            .iter()
            .map(|&(x, y)| Pose::new(x, y, 0.0))
            .collect();
        let obstacles: Vec<Obstacle<'_>> = others
            .iter()
            .enumerate()
            .map(|(k, p)| Obstacle::new(k, *p, &np, false))
            .collect();
        let u = window_command(
            &me,
            Vec2::new(-0.5, 0.0),
            &obstacles,
            &AvoidParams::default(),
            false,
        )
        .expect("obstacles are near");
        assert!(u[0] < 0.0, "reverses out: {u:?}");
        assert!(np.is_feasible(u[0], u[1], 1e-9));
        // Toward the robot ahead: no safe command drives into it.
        let u = window_command(
            &me,
            Vec2::new(0.5, 0.0),
            &obstacles,
            &AvoidParams::default(),
            false,
        )
        .unwrap();
        let q = roll(&me.pose, u[0], u[1], 1.0);
        assert!(q.distance(&others[0]) >= gap - 0.01 - 1e-9);
    }

    #[test]
    fn the_window_lets_go_only_well_clear_of_the_crowd() {
        let np = RobotProfile::non_pilot();
        let me = MoverBody {
            pose: Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            profile: &np,
        };
        let params = AvoidParams::default();
        // A neighbour whose bounding circle is 1 cm beyond the window's threshold, the goal
        // away to the side.
        let keep = 2.0 * np.body.circumradius() + params.margin;
        let other = Pose::new(0.0, keep + params.crowded + 0.01, 0.0);
        let obstacles = [Obstacle::new(1, other, &np, false)];
        let goal = Vec2::new(0.3, 0.0);
        // Not steering yet: plain pursuit will do there.
        assert!(window_command(&me, goal, &obstacles, &params, false).is_none());
        // Steering since last tick: it keeps steering (with one threshold, a robot at it
        // alternates between the two every tick and stays where it is).
        assert!(window_command(&me, goal, &obstacles, &params, true).is_some());
        // Past the release distance too, it lets go.
        let far = [Obstacle {
            pose: Pose::new(0.0, keep + params.crowded + params.release + 0.01, 0.0),
            ..obstacles[0]
        }];
        assert!(window_command(&me, goal, &far, &params, true).is_none());
    }

    #[test]
    fn an_arc_rolls_out_exactly() {
        let p = Pose::new(0.0, 0.0, 0.0);
        let q = roll(&p, 0.1, 1.0, std::f64::consts::PI);
        // Half a circle of radius 0.1: 0.2 m to the left, heading reversed.
        assert!((q.x).abs() < 1e-9 && (q.y - 0.2).abs() < 1e-9);
        assert!((q.theta.abs() - std::f64::consts::PI).abs() < 1e-9);
    }

    #[test]
    fn the_guard_stops_a_push_into_a_body_and_lets_it_back_away() {
        let np = RobotProfile::non_pilot();
        let pilot = RobotProfile::pilot();
        let me = MoverBody {
            pose: Pose::new(0.0, 0.0, 0.0),
            profile: &pilot,
        };
        // A body 2 mm ahead of the pilot's front face.
        let ahead = Pose::new(np.body.side + 0.002, 0.0, 0.0);
        let obstacles = [Obstacle::new(1, ahead, &np, false)];
        // The pilot's slowest straight speed would close the gap within the horizon.
        let v = pilot.k_v * pilot.m_min;
        assert_eq!(guard([v, 0.0], &me.pose, &[me], &obstacles), [0.0, 0.0]);
        // Backing away, or with nothing near, the command passes as it is.
        assert_eq!(guard([-v, 0.0], &me.pose, &[me], &obstacles), [-v, 0.0]);
        assert_eq!(guard([v, 0.0], &me.pose, &[me], &[]), [v, 0.0]);
        // Driving past it, well clear to the side, passes too.
        let beside = [Obstacle::new(
            1,
            Pose::new(0.0, np.body.side + 0.02, 0.0),
            &np,
            false,
        )];
        assert_eq!(guard([v, 0.0], &me.pose, &[me], &beside), [v, 0.0]);
        // A lone robot pressed from ahead backs away instead of standing still.
        let np_me = MoverBody {
            pose: Pose::new(0.0, 0.0, 0.0),
            profile: &np,
        };
        let w = 0.5;
        assert_eq!(
            guard_or_escape([np.a_v, w], &np_me.pose, &[np_me], &obstacles),
            [-np.a_v, w]
        );
        assert_eq!(
            guard_or_escape([-np.a_v, w], &np_me.pose, &[np_me], &obstacles),
            [-np.a_v, w]
        );
    }
}
