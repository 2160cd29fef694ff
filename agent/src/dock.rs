//! The default single-pair alignment law: a staged docking manoeuvre that converges.
//!
//! What changed from eq. 2, and why (measured: README's table, `tests/formation.rs`): eq. 2 steers the connection point
//! along the line of sight, so the relative heading on arrival is uncontrolled and the pair
//! rarely couples (0–22 %). This law instead regulates the robot's *pose* relative to its
//! partner: the goal is T = partner pose ∘ (goal relative pose), the pose at which the two
//! connection points coincide. A unicycle can only arrive at T along its own heading axis, so:
//!
//! 1. **Corridor choice.** The robot may arrive driving forward (coming from behind T) or in
//!    reverse (coming from in front). Each corridor is swept with the mover's whole assembly
//!    against every other body; a corridor is usable if the swept bodies never penetrate another
//!    body, and its staging distance is the first distance beyond which they stay at least
//!    `clearance` clear of all bodies. The cheaper usable corridor wins; the choice is kept for
//!    the task (hysteresis: the sign of v never flips on its own).
//! 2. **Approach.** Outside the corridor the robot drives to the corridor's entry (staging distance
//!    plus `entry_extra` out), in the corridor's direction of travel, by pure pursuit; a
//!    waypoint around any body whose disc the straight path would cross keeps it clear of others.
//! 3. **Final approach.** On the docking axis the robot tracks the axis line with a law whose
//!    curvature stays bounded (ω = −2ζω_n ψ − ω_n² e / v, the linearised lateral error dynamics
//!    ë + 2ζω_n ė + ω_n² e = 0 for either sign of v), at cruise speed to the staging distance,
//!    then creeps. The target is offset `standoff` outward along the docking side's normal so a
//!    side-by-side approach slides past its partner without rubbing it. It keeps creeping until
//!    the coupling captures (the task ends), rather than stopping at a tolerance.
//! 4. **Retry.** Misaligned close to contact, past the target, or not progressing: back off along
//!    the axis to the staging distance and try the final approach again.

use crate::way::{self, WayState};
use puzzle_shared::geometry::{penetration, polygon_distance};
use puzzle_shared::goal::coincident_points;
use puzzle_shared::{Pose, RobotProfile, Vec2, wrap_angle};
use std::f64::consts::PI;

/// Tuning of the staged docking law. Distances in metres, speeds in m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DockParams {
    /// Shortest staging distance from the target along the docking axis (0.07).
    pub min_stage: f64,
    /// Extra distance beyond staging where the corridor starts (0.08).
    pub entry_extra: f64,
    /// Clearance kept between staging and entry poses and other bodies (0.01).
    pub clearance: f64,
    /// Least clear room beyond the staging distance for a usable corridor (0.03).
    pub min_room: f64,
    /// Extra radius around other bodies that approach paths avoid (0.015).
    pub avoid_margin: f64,
    /// Cruise speed (0.06): the approach, and the final approach up to the staging distance.
    pub v_cruise: f64,
    /// Speed of the final approach inside the staging distance, until the coupling captures
    /// (0.045).
    pub v_creep: f64,
    /// Speed on the way to the corridor while the entry is farther than `transit_from` and the
    /// robot heads for it (0.1): with many robots most of a dock is this trip.
    pub v_transit: f64,
    /// How far from the corridor's entry (or rejoin point) the transit speed applies (0.25).
    pub transit_from: f64,
    /// How far behind the corridor entry a robot that is level with it goes to rejoin the axis (0.08).
    pub rejoin_extra: f64,
    /// Along a corridor farther than this from the goal (0.011), no knob may come within
    /// `catch_radius` of a hole; closer in, the goal's own pairs are within reach.
    pub catch_free_from: f64,
    /// How near a knob may come to a hole along a corridor before it counts as catching (0.006:
    /// beyond the world's capture radius of 0.004).
    pub catch_radius: f64,
    /// Guidance field onto the docking axis: largest approach angle, radians (1.4).
    pub approach_angle: f64,
    /// Lateral offset from the docking axis at which the guidance field's approach angle is half
    /// of `approach_angle` (0.05).
    pub approach_width: f64,
    /// Natural frequency ω_n of the axis-tracking law, rad/s (4.0).
    pub omega_n: f64,
    /// Damping ratio ζ of the axis-tracking law (1.0: critically damped).
    pub zeta: f64,
    /// Lateral offset of the target away from the partner's side (0.0015).
    pub standoff: f64,
    /// A retry backs off this far beyond the staging distance before approaching again (0.04).
    pub backoff_extra: f64,
    /// Largest offset from the docking axis, metres, inside the staging distance before the final
    /// approach backs off and retries (0.003): from there on a side-by-side approach slides along
    /// its partner, so the alignment must already be good enough to latch.
    pub max_lateral_error: f64,
    /// Largest heading error off the docking axis, radians, inside the staging distance before the
    /// final approach backs off and retries (5°).
    pub max_heading_error: f64,
    /// A leader that moved less than this in 100 ticks of the approach is pressed against
    /// something (0.002; less for a slow assembly).
    pub stuck_move: f64,
    /// The final approach starts at least this far beyond the staging distance (0.01): the
    /// axis-tracking law's run-up to reach it aligned.
    pub run_up: f64,
    /// Largest heading error off the docking axis, radians, with which the final approach may
    /// start (0.9).
    pub entry_heading_error: f64,
    /// A mover backing up to a point on its approach keeps backing when the way clears and the
    /// guidance field takes over, turning toward the field's heading, until that heading is
    /// within [`FORWARD_WITHIN`] (false: the field always drives forward).
    pub reverse_onto_field: bool,
}

impl Default for DockParams {
    fn default() -> Self {
        Self {
            min_stage: 0.07,
            entry_extra: 0.08,
            clearance: 0.01,
            min_room: 0.03,
            avoid_margin: 0.015,
            v_cruise: 0.06,
            v_transit: 0.1,
            transit_from: 0.25,
            v_creep: 0.045,
            approach_angle: 1.4,
            approach_width: 0.05,
            catch_free_from: 0.011,
            catch_radius: 0.006,
            rejoin_extra: 0.08,
            omega_n: 4.0,
            zeta: 1.0,
            standoff: 0.0015,
            backoff_extra: 0.04,
            max_lateral_error: 0.003,
            max_heading_error: 5f64.to_radians(),
            stuck_move: 0.002,
            run_up: 0.01,
            entry_heading_error: 0.9,
            reverse_onto_field: false,
        }
    }
}

/// A body the mover must keep clear of.
#[derive(Debug, Clone, Copy)]
pub struct Obstacle<'a> {
    /// The robot's index (scenario order), so an obstruction can be reported.
    pub index: usize,
    /// Where the body stands this tick.
    pub pose: Pose,
    /// The robot's profile, for its body outline and connection points.
    pub profile: &'a RobotProfile,
    /// Part of an assembly of three or more this tick, which a way is planned round
    /// ([`crate::way`]); a free robot or a pair is left to the dynamic window and the detour.
    pub wall: bool,
    /// The body's circumradius (its profile's body's, [`crate::View::radii`]).
    pub radius: f64,
}

impl<'a> Obstacle<'a> {
    /// An obstacle of `profile`'s body at `pose`.
    pub fn new(index: usize, pose: Pose, profile: &'a RobotProfile, wall: bool) -> Self {
        Self {
            index,
            pose,
            profile,
            wall,
            radius: profile.body.circumradius(),
        }
    }
}

/// The mover's bodies: the leader first, then the rest of its assembly, with their poses.
#[derive(Debug, Clone, Copy)]
pub struct MoverBody<'a> {
    /// Where the body stands this tick.
    pub pose: Pose,
    /// The robot's profile: its body for the sweeps, its polygon and wheels for the leader's
    /// command.
    pub profile: &'a RobotProfile,
}

/// Phase of the docking manoeuvre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Driving to the corridor's entry (or a rejoin point behind it) and onto the docking axis.
    Approach,
    /// On the docking axis, tracking it at cruise speed to the staging distance, then creeping
    /// until the coupling captures.
    Final,
    /// Misaligned close in, past the target or stalled: straight back out along the axis to
    /// `backoff_extra` beyond the staging distance, then the final approach again.
    Backoff,
    /// Stuck against a body during the approach: drive straight back out for a moment.
    Unstick,
}

/// Memory of one docking task, kept across ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DockState {
    /// +1: arrive driving forward; −1: arrive in reverse.
    pub dir: f64,
    /// Staging distance of the chosen corridor, metres from the target along the axis.
    pub stage: f64,
    /// Clear room of the chosen corridor beyond the staging distance, metres: the entry and the
    /// rejoin point sit no farther out than it allows.
    pub room: f64,
    /// Where in the manoeuvre the robot is.
    pub phase: Phase,
    /// Progress watchdog of the final approach and the back-off: the best along-axis position so
    /// far, metres (negative before the target).
    pub best_along: f64,
    /// Ticks since `best_along` last improved (in `Unstick`: ticks spent backing out).
    pub stall_ticks: u32,
    /// Approach: heading for a point behind the corridor entry before joining the axis.
    pub rejoin: bool,
    /// Stall watchdog of the approach: where the robot was when it last moved `stuck_move`, metres.
    pub anchor_pos: [f64; 2],
    /// Ticks the robot has stayed within `stuck_move` of `anchor_pos`.
    pub still_ticks: u32,
    /// Direction of the last approach command (+1 / −1 along the travel heading).
    pub last_sign: f64,
    /// Sign of the last commanded v (along the robot's heading).
    pub last_v_sign: f64,
    /// The dynamic window steered the last approach tick (see [`crate::avoid::window_command`]).
    pub windowed: bool,
    /// The way round assemblies to the corridor's entry (see [`crate::way`]).
    pub way: WayState,
    /// How far the point the last approach tick steered for (the entry, the rejoin point or a
    /// detour's corner) was, metres (zero outside the approach).
    pub to_go: f64,
    /// Approach ticks the contact guard has held the mover's command back since it last let a
    /// command through as it was (see `Agent`'s report of the bodies in the way).
    pub guard_held: u32,
    /// How far ahead of the leader's centre the steered point lies, metres (negative: behind):
    /// a pushed assembly's pivot ([`crate::carried_pivot`]), 0 for any other mover. The leader's
    /// body stands this far behind the steered pose the law is given.
    pub pivot: f64,
}

impl DockState {
    /// A manoeuvre starting now from pose `me`, arriving driving forward (`dir` +1) or in
    /// reverse (−1), with staging distance `stage` and clear `room` beyond it.
    pub fn new(dir: f64, stage: f64, room: f64, me: &Pose) -> Self {
        Self {
            dir,
            stage,
            room,
            phase: Phase::Approach,
            best_along: f64::NEG_INFINITY,
            stall_ticks: 0,
            rejoin: false,
            anchor_pos: [me.x, me.y],
            still_ticks: 0,
            last_sign: 1.0,
            last_v_sign: 1.0,
            windowed: false,
            way: WayState::default(),
            to_go: 0.0,
            guard_held: 0,
            pivot: 0.0,
        }
    }
}

/// A usable corridor into a target and its staging distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corridor {
    /// +1: arrive driving forward (the corridor lies behind the target); −1: arrive in reverse.
    pub dir: f64,
    /// Staging distance, metres from the target along the axis: from here out the swept bodies
    /// keep `clearance` from every other body.
    pub stage: f64,
    /// Clear length of the corridor beyond the staging distance, metres.
    pub room: f64,
    /// What the corridor costs the leader, metres: its distance to the entry, plus the staging
    /// distance, plus up to 0.1 when it travels the other way now.
    pub cost: f64,
}

/// Result of checking both corridors into a target.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CorridorSearch {
    /// Usable corridors, cheaper first.
    pub usable: Vec<Corridor>,
    /// Robots that made a corridor unusable (in its way, or crowding its staging room).
    pub obstructions: Vec<usize>,
}

/// Checks both corridors into `target`.
pub fn corridors(
    target: &Pose,
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
    params: &DockParams,
) -> CorridorSearch {
    let leader = movers[0].pose;
    // Each mover body's pose relative to the leader stays fixed (a rigid assembly).
    let rel: Vec<Pose> = movers.iter().map(|m| leader.relative(&m.pose)).collect();
    let h = target.heading();
    let mut out = Vec::new();
    let mut obstructions: Vec<usize> = Vec::new();
    for dir in [1.0, -1.0] {
        // Arriving with direction of travel dir·h, the corridor lies at T − dir·s·h. Walk it
        // outward: up to the staging distance the swept bodies may slide flush past others but
        // never penetrate or catch; from the staging distance on they keep `clearance`, for as
        // much room as the approach can use.
        let mut stage: Option<f64> = None;
        let mut room = 0.0;
        let step = 0.003;
        let wanted_room = params.entry_extra + params.rejoin_extra + 0.02;
        let mut s = 0.003;
        let mut usable = true;
        while s <= params.min_stage + 0.25 {
            let lp = Pose::new(
                target.x - dir * s * h.x,
                target.y - dir * s * h.y,
                target.theta,
            );
            let mut min_gap = f64::INFINITY;
            let mut blocked = false;
            let mut crowding: Vec<usize> = Vec::new();
            for (m, r) in movers.iter().zip(&rel) {
                let pose = lp.compose(r);
                let outline = m.profile.body.outline_world(&pose);
                for o in obstacles {
                    if o.pose.distance(&pose) > 0.3 {
                        continue;
                    }
                    let oo = o.profile.body.outline_world(&o.pose);
                    let gap = polygon_distance(&outline, &oo);
                    if penetration(&outline, &oo).is_some_and(|d| d > 2e-4) {
                        blocked = true;
                        crowding.push(o.index);
                    } else if gap < params.clearance {
                        crowding.push(o.index);
                    }
                    min_gap = min_gap.min(gap);
                    // Knobs catch wherever a knob meets a hole: a corridor that slides past a
                    // body at a pose where the two would couple would latch there, short of the
                    // goal (for example through the slot of a robot still to come).
                    if s >= params.catch_free_from
                        && !coincident_points(&m.profile.body, &pose, &o.pose, params.catch_radius)
                            .is_empty()
                    {
                        blocked = true;
                        crowding.push(o.index);
                    }
                }
            }
            let last_crowding = crowding;
            match stage {
                None if blocked => {
                    usable = false;
                    obstructions.extend(&last_crowding);
                    break;
                }
                None => {
                    if s >= params.min_stage && min_gap >= params.clearance {
                        stage = Some(s);
                    }
                }
                Some(_) => {
                    if blocked || min_gap < params.clearance {
                        if room < params.min_room {
                            obstructions.extend(&last_crowding);
                        }
                        break;
                    }
                    room += step;
                    if room >= wanted_room {
                        break;
                    }
                }
            }
            s += step;
        }
        let Some(stage) = stage.filter(|_| usable && room >= params.min_room) else {
            continue;
        };
        let entry = Vec2::new(target.x, target.y)
            - h * (dir * (stage + params.entry_extra.min(0.5 * room)));
        // Cost: distance to the entry, plus a turn-around penalty when the robot travels the
        // other way now, plus the staging distance itself.
        let travel = leader.heading() * dir;
        let to_entry = entry - leader.position();
        let facing = if to_entry.norm() > 1e-9 {
            travel.dot(&to_entry.normalize())
        } else {
            1.0
        };
        let cost = to_entry.norm() + stage + 0.05 * (1.0 - facing);
        out.push(Corridor {
            dir,
            stage,
            room,
            cost,
        });
    }
    out.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    obstructions.sort_unstable();
    obstructions.dedup();
    CorridorSearch {
        usable: out,
        obstructions,
    }
}

/// One tick of the staged law for the leader. `target` is the goal pose T; `side_normal` the
/// world-frame outward normal of the leader's docking point. Returns û = [v, ω] (feasible for the
/// leader's polygon) and updates `state`.
pub fn staged_command(
    state: &mut DockState,
    target: &Pose,
    side_normal: Vec2,
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
    params: &DockParams,
) -> [f64; 2] {
    let me = movers[0].pose;
    let profile = movers[0].profile;
    let dir = state.dir;
    state.to_go = 0.0;
    let h = target.heading();
    let travel_axis = h * dir;
    let aim = aim_point(target, side_normal, travel_axis, profile, obstacles, params);
    let lateral_axis = Vec2::new(-travel_axis.y, travel_axis.x);
    let d = me.position() - aim;
    let along = d.dot(&travel_axis); // negative before the target
    let lateral = d.dot(&lateral_axis);
    let travel_heading = wrap_angle(me.theta + if dir < 0.0 { PI } else { 0.0 });
    let psi = wrap_angle(travel_heading - travel_axis.y.atan2(travel_axis.x));

    // The entry and the rejoin point sit as far out as the corridor's clear room allows.
    let entry_dist = state.stage + params.entry_extra.min(0.5 * state.room);
    let rejoin_dist = state.stage + (params.entry_extra + params.rejoin_extra).min(state.room);
    let in_corridor = along >= -(rejoin_dist + 0.03)
        && along <= 0.03
        && lateral.abs() <= 0.02 + 0.1 * (-along).max(0.0)
        && psi.abs() < 1.2;

    watch_stuck(state, &me, params);

    advance_phase(state, along, lateral, psi, in_corridor, params);

    let (v_travel, omega) = match state.phase {
        Phase::Unstick => unstick_command(state, movers, obstacles, dir),
        Phase::Final | Phase::Backoff => {
            let backing = state.phase == Phase::Backoff;
            let speed = if backing {
                params.v_cruise * 0.6
            } else if along < -state.stage {
                params.v_cruise
            } else {
                params.v_creep
            };
            if backing {
                // Straight back out along the way in: steering now would swing the body into
                // the neighbour it is close to.
                (-speed, 0.0)
            } else {
                let w = -2.0 * params.zeta * params.omega_n * psi
                    - params.omega_n * params.omega_n * lateral / speed;
                (speed, w)
            }
        }
        Phase::Approach => {
            let frame = AxisFrame {
                aim,
                travel_axis,
                along,
                lateral,
                travel_heading,
                entry_dist,
                rejoin_dist,
            };
            match approach_command(state, &frame, movers, obstacles, params) {
                Ok(u) => u,
                Err(u) => return u,
            }
        }
    };
    let (v, w) = profile.clamp_keep_speed(v_travel * dir, omega);
    if v != 0.0 && state.phase != Phase::Unstick {
        state.last_v_sign = v.signum();
    }
    [v, w]
}
/// A robot that commands motion but has not moved is pressed against something: the world
/// (like a real body) refuses to interpenetrate. Back straight out of it for a moment.
fn watch_stuck(state: &mut DockState, me: &Pose, params: &DockParams) {
    let moved = (me.position() - Vec2::new(state.anchor_pos[0], state.anchor_pos[1])).norm();
    if moved > params.stuck_move {
        state.anchor_pos = [me.x, me.y];
        state.still_ticks = 0;
    } else {
        state.still_ticks += 1;
    }
    if state.phase == Phase::Approach && state.still_ticks > 100 {
        state.phase = Phase::Unstick;
        state.still_ticks = 0;
        state.stall_ticks = 0;
    }
    if state.phase == Phase::Unstick {
        state.stall_ticks += 1;
        if state.stall_ticks > 60 {
            state.phase = Phase::Approach;
            state.rejoin = true;
            state.still_ticks = 0;
            state.stall_ticks = 0;
        }
    }
}

/// The phase transitions of the staged law (module docs): onto the final approach once on the
/// axis behind the staging pose, back off when misaligned close in or stalled, and back.
fn advance_phase(
    state: &mut DockState,
    along: f64,
    lateral: f64,
    psi: f64,
    in_corridor: bool,
    params: &DockParams,
) {
    match state.phase {
        Phase::Approach
            if in_corridor
                && lateral.abs() < 0.012
                && psi.abs() < params.entry_heading_error
                && along < -(state.stage + params.run_up) =>
        {
            state.phase = Phase::Final;
            state.best_along = along;
            state.stall_ticks = 0;
        }
        Phase::Final => {
            // Past the staging pose the alignment must already be good enough to latch: from
            // there on a side-by-side approach slides along its partner.
            let close = along > -state.stage;
            let misaligned =
                lateral.abs() > params.max_lateral_error || psi.abs() > params.max_heading_error;
            if along > state.best_along + 1e-4 {
                state.best_along = along;
                state.stall_ticks = 0;
            } else {
                state.stall_ticks += 1;
            }
            if !in_corridor || (close && misaligned) || along > 0.015 || state.stall_ticks > 300 {
                state.phase = if in_corridor {
                    Phase::Backoff
                } else {
                    Phase::Approach
                };
                state.best_along = along;
                state.stall_ticks = 0;
            }
        }
        Phase::Backoff => {
            if along < state.best_along - 1e-4 {
                state.best_along = along;
                state.stall_ticks = 0;
            } else {
                state.stall_ticks += 1;
            }
            if along <= -(state.stage + params.backoff_extra)
                || !in_corridor
                || state.stall_ticks > 100
            {
                state.phase = if in_corridor && state.stall_ticks <= 100 {
                    Phase::Final
                } else {
                    Phase::Approach
                };
                state.rejoin = state.phase == Phase::Approach;
                state.best_along = along;
                state.stall_ticks = 0;
            }
        }
        Phase::Approach | Phase::Unstick => {}
    }
}

/// Where the docking axis runs, seen from the leader: the point aimed at, the direction of
/// travel along the axis, the leader's offsets along it (negative before the target) and across
/// it, its travel heading, and how far out the corridor's entry and rejoin points sit.
struct AxisFrame {
    aim: Vec2,
    travel_axis: Vec2,
    along: f64,
    lateral: f64,
    travel_heading: f64,
    entry_dist: f64,
    rejoin_dist: f64,
}

/// The approach phase: to the corridor's entry (or a rejoin point behind it) by the dynamic
/// window in a crowd, by pursuit around bodies, or onto the axis by a guidance field. Returns
/// (v along the travel direction, ω), or `Err` with the window's command as it is.
fn approach_command(
    state: &mut DockState,
    f: &AxisFrame,
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
    params: &DockParams,
) -> Result<(f64, f64), [f64; 2]> {
    let me = movers[0].pose;
    let profile = movers[0].profile;
    // A robot level with or past the staging pose first heads for a rejoin point well
    // behind it (by pure pursuit, around other bodies), so it joins the axis from behind
    // instead of orbiting the entry: a unicycle orbits any point inside its turning circle.
    if f.along > -(state.stage + 0.01) {
        state.rejoin = true;
    } else if f.along < -(f.rejoin_dist - 0.02) {
        state.rejoin = false;
    }
    let entry = f.aim - f.travel_axis * f.entry_dist;
    let rejoin_point = f.aim - f.travel_axis * f.rejoin_dist;
    let target_point = if state.rejoin { rejoin_point } else { entry };
    // Every mover goes round the assemblies in the way, if any, by a planned path's farthest
    // point in sight, a pushed pair too: it follows a path's corners slowly, but steered only
    // round the first body in the way it pressed against an assembly between it and its slot
    // for good (a tug in mesh36-seed1 with pilots, ten minutes).
    let via = way::next_point(
        &mut state.way,
        me.position(),
        target_point,
        &walls(movers, obstacles, params),
    );
    // A lone robot in a crowd picks its way out by the dynamic window.
    let crowd = (movers.len() == 1)
        .then(|| {
            crate::avoid::window_command(
                &movers[0],
                via,
                obstacles,
                &crate::avoid::AvoidParams::default(),
                state.windowed,
            )
        })
        .flatten();
    state.windowed = crowd.is_some();
    if let Some([v, w]) = crowd {
        if v != 0.0 {
            state.last_v_sign = v.signum();
        }
        return Err([v, w]);
    }
    let detour = waypoint(me.position(), via, movers, obstacles, params, state.pivot);
    state.to_go = (detour - me.position()).norm();
    let pursuing = state.rejoin || detour != target_point;
    let heading_wanted = if pursuing {
        let to = detour - me.position();
        to.y.atan2(to.x)
    } else {
        // Behind the entry with a clear way: a guidance field onto the axis line,
        // χ = χ_axis − χ∞ (2/π) atan(k e), which converges onto the line from any offset.
        let chi_axis = f.travel_axis.y.atan2(f.travel_axis.x);
        chi_axis - params.approach_angle * (2.0 / PI) * (f.lateral / params.approach_width).atan()
    };
    let err = wrap_angle(heading_wanted - f.travel_heading);
    // Pursuing a point (rejoin point or detour) the robot may back up to it rather than
    // turn round in a tight spot, with hysteresis on the choice; on the guidance field
    // it travels in the corridor's direction (a pushed assembly first turns toward it while
    // still backing: `DockParams::reverse_onto_field`).
    let far = (target_point - me.position()).norm() > params.transit_from;
    let transit = |(v, w): (f64, f64)| {
        if far && v.abs() == params.v_cruise {
            (v.signum() * params.v_transit, w)
        } else {
            (v, w)
        }
    };
    if pursuing {
        Ok(transit(pursue(&mut state.last_sign, err, profile, params)))
    } else {
        let speed = if err.abs() > 0.3 {
            profile.a_v
        } else {
            params.v_cruise
        };
        if params.reverse_onto_field && state.last_sign < 0.0 && err.abs() >= FORWARD_WITHIN {
            // Still backing, as the pursuit chose: turn toward the field's heading while
            // backing, so the field and the pursuit agree on the direction of travel (the
            // pursuit's own hysteresis) until the heading is near enough to drive forward.
            return Ok((-speed, 4.0 * err));
        }
        state.last_sign = 1.0;
        Ok((speed, 4.0 * err))
    }
}

/// The point aimed at: T backed off `standoff` from the partner along the side normal, and from
/// every other body the goal pose sits flush against, so the last centimetres of a corner
/// docking slide past the side neighbour without rubbing it. A body that only touches the goal
/// pose corner to corner (diagonally, in a lattice) is passed only when it lies on the side the
/// mover arrives from, and is then kept off sideways; otherwise it is never beside the mover and
/// moves the aim nowhere. (Classifying a diagonal by its larger offset, as before, broke the
/// exact tie by rounding: a diagonal behind the goal could cancel the partner's standoff, and the
/// mover slid along its partner with no clearance at all.)
fn aim_point(
    target: &Pose,
    side_normal: Vec2,
    travel_axis: Vec2,
    profile: &RobotProfile,
    obstacles: &[Obstacle<'_>],
    params: &DockParams,
) -> Vec2 {
    let mut aim = target.position() - side_normal * params.standoff;
    let outline = profile.body.outline_world(target);
    let arrive_from = target.inverse_transform_point(target.position() - travel_axis);
    for o in obstacles {
        if o.pose.distance(target) > 2.0 * o.radius + 0.005 {
            continue;
        }
        let oo = o.profile.body.outline_world(&o.pose);
        if polygon_distance(&outline, &oo) > 1e-3 {
            continue;
        }
        // The neighbour's offset in the target frame, and the target-frame axis away from it.
        let d = target.inverse_transform_point(o.pose.position());
        let tie = 0.005;
        let axis = if d.x.abs() > d.y.abs() + tie {
            Vec2::new(-d.x.signum(), 0.0)
        } else if d.y.abs() > d.x.abs() + tie || d.x * arrive_from.x > 0.0 {
            Vec2::new(0.0, -d.y.signum())
        } else {
            continue;
        };
        let n = target.rotate(axis);
        if n.dot(&side_normal) > -0.5 {
            aim += n * params.standoff;
        }
    }
    aim
}

/// Stuck against a body during the approach: straight out the way it came if that is free,
/// else straight on, else wait. Returns (v along the travel direction, ω). Free means that no
/// body of the mover (the leader's where it stands, `pivot` behind the steered pose), moved
/// 2 cm that way, overlaps another: probing the steered pose alone, a pushed pair's pusher,
/// which stands behind it, backed into the goal's assembly.
fn unstick_command(
    state: &DockState,
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
    dir: f64,
) -> (f64, f64) {
    let steered = movers[0].pose;
    let leader = where_it_stands(&steered, state.pivot);
    let free = |sign: f64| {
        let (dx, dy) = (
            sign * UNSTICK_PROBE * steered.theta.cos(),
            sign * UNSTICK_PROBE * steered.theta.sin(),
        );
        movers.iter().enumerate().all(|(k, m)| {
            let at = if k == 0 { leader } else { m.pose };
            let probe = Pose::new(at.x + dx, at.y + dy, at.theta);
            let outline = m.profile.body.outline_world(&probe);
            obstacles.iter().all(|o| {
                o.pose.distance(&probe) > 0.1
                    || penetration(&outline, &o.profile.body.outline_world(&o.pose))
                        .is_none_or(|d| d < 1e-4)
            })
        })
    };
    let back = -state.last_v_sign;
    let actual = if free(back) {
        back
    } else if free(-back) {
        -back
    } else {
        0.0
    };
    // Along the travel direction: the caller multiplies by dir.
    (actual * dir * movers[0].profile.a_v, 0.0)
}

/// Where a leader stands whose law steers the point `pivot` ahead of it, posed at `steered`
/// ([`DockState::pivot`]); a leader steered by its own centre, exactly `steered`.
fn where_it_stands(steered: &Pose, pivot: f64) -> Pose {
    if pivot == 0.0 {
        *steered
    } else {
        steered.compose(&Pose::new(-pivot, 0.0, 0.0))
    }
}

/// How far a stuck mover's way out must be free, metres ([`unstick_command`]).
const UNSTICK_PROBE: f64 = 0.02;

/// A pursuit driving forward backs up instead once its point lies more than this far off its
/// heading, radians ([`pursue`]).
pub const REVERSE_BEYOND: f64 = 2.0;
/// A pursuit backing up drives forward again once its point lies within this of its heading,
/// radians ([`pursue`]; also the guidance field under [`DockParams::reverse_onto_field`]).
pub const FORWARD_WITHIN: f64 = 1.1;

/// Steering toward a point `err` radians off the heading: forward, or backing up to it when it
/// lies behind (hysteresis on `sign`, +1 forward / −1 reverse); slow where the turn is sharp.
/// Returns (v along the heading, ω).
fn pursue(sign: &mut f64, err: f64, profile: &RobotProfile, params: &DockParams) -> (f64, f64) {
    if *sign > 0.0 && err.abs() > REVERSE_BEYOND {
        *sign = -1.0;
    } else if *sign < 0.0 && err.abs() < FORWARD_WITHIN {
        *sign = 1.0;
    }
    let steer = if *sign > 0.0 {
        err
    } else {
        wrap_angle(err - PI)
    };
    let speed = if steer.abs() > 0.3 {
        profile.a_v
    } else {
        params.v_cruise
    };
    (*sign * speed, 4.0 * steer)
}

/// Memory of a go-to manoeuvre (the `Clear` task: moving out of another robot's way).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GotoState {
    /// +1 forward, −1 reverse, chosen with hysteresis.
    pub sign: f64,
    /// The dynamic window steered last tick (see [`crate::avoid::window_command`]).
    pub windowed: bool,
    /// The way round assemblies to the goal (see [`crate::way`]).
    pub way: WayState,
    /// Ticks in a row the robot has stood still short of its goal.
    pub still: u32,
    /// Driving straight out of a wedge (see [`crate::avoid::unwedge`]): the speed along the
    /// heading (ahead or back), and the ticks left.
    pub unwedge: Option<(f64, u32)>,
}

/// Drives a free robot to `goal` (position only) around other bodies; zero once within `tol`.
pub fn goto_command(
    state: &mut GotoState,
    me: &MoverBody<'_>,
    goal: Vec2,
    obstacles: &[Obstacle<'_>],
    tol: f64,
    params: &DockParams,
) -> [f64; 2] {
    let p = me.pose.position();
    if (goal - p).norm() < tol {
        return [0.0, 0.0];
    }
    if state.sign == 0.0 {
        state.sign = 1.0;
    }
    let w = waypoint(p, goal, std::slice::from_ref(me), obstacles, params, 0.0);
    let to = w - p;
    let err = wrap_angle(to.y.atan2(to.x) - me.pose.theta);
    let (speed, steer) = pursue(&mut state.sign, err, me.profile, params);
    let (v, om) = me.profile.clamp_keep_speed(speed, steer);
    [v, om]
}

/// How far the mover's bodies reach from the leader's centre.
fn reach(movers: &[MoverBody<'_>]) -> f64 {
    let leader = movers[0].pose.position();
    movers
        .iter()
        .map(|m| (m.pose.position() - leader).norm() + m.profile.body.circumradius())
        .fold(0.0, f64::max)
}

/// The assemblies' bodies as the discs a way is planned round ([`crate::way`]): each wall
/// body's circle grown by the mover's reach and `avoid_margin`.
pub fn walls(
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
    params: &DockParams,
) -> Vec<way::Disc> {
    let reach = reach(movers);
    obstacles
        .iter()
        .filter(|o| o.wall)
        .map(|o| way::Disc {
            centre: o.pose.position(),
            radius: reach + o.radius + params.avoid_margin,
        })
        .collect()
}

/// Where an assembly inside the disc at `c` of radius `r` steers to leave it when the point
/// radially out of it lies abeam ([`ABEAM`]): a point straight ahead of or behind it on its own
/// axis, 2 cm past the disc's edge, on the side that leads out (toward `to` where its axis runs
/// nearly round the disc), if the guard lets it drive the whole way there; else `None`, and it
/// steers for the radial point. An assembly turns on a circle wider than the few centimetres to
/// the disc's edge, and steered for a point radially out abeam it turned forward and back about
/// the same spot: a tug pushing its pilot in a 64-robot mesh, 2.4 cm from such a point, stood
/// so for 50 s, three times over. (Leaving along its axis whatever the angle, pairs drove into
/// places they could not back out of.)
fn leave_along_axis(
    to: Vec2,
    (c, r): (Vec2, f64),
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
    params: &DockParams,
    pivot: f64,
) -> Option<Vec2> {
    let from = movers[0].pose.position();
    let away = (from - c).try_normalize(1e-9)?;
    let depth = r - (from - c).norm();
    let h = movers[0].pose.heading();
    let out = h.dot(&away);
    if out.abs() > ABEAM {
        // The way out lies near enough ahead or behind for the assembly to turn onto it.
        return None;
    }
    let sign = if out.abs() > TANGENTIAL {
        out.signum()
    } else if h.dot(&(to - from)) < 0.0 {
        -1.0
    } else {
        1.0
    };
    // The bodies where they stand (the leader's behind the steered point), clear of the guard
    // the whole way to the point: clear only for the guard's next instant, a pair drove 3 cm
    // toward a body it then had to back away from, and again, for ten minutes.
    let mut bodies = movers.to_vec();
    bodies[0].pose = where_it_stands(&movers[0].pose, pivot);
    let way = depth + 0.02;
    let ahead = way / (params.v_cruise * crate::avoid::GUARD_HORIZON);
    crate::avoid::Guard::new(&movers[0].pose, &bodies, obstacles)
        .keeps_clear([sign * params.v_cruise, 0.0], ahead)
        .then(|| from + h * (sign * way))
}

/// Below this cosine between an assembly's axis and the way out of a disc (more than 60°
/// off its axis), the point radially out lies too far to its side to turn onto, and it leaves
/// along its axis ([`leave_along_axis`]).
const ABEAM: f64 = 0.5;

/// Below this cosine between an assembly's axis and the way out of a disc, its axis runs
/// round the disc and either way along it leads out ([`leave_along_axis`]).
const TANGENTIAL: f64 = 0.2;

/// The next point to steer at on the way from `from` to `to`: `to` itself if the straight path is
/// clear of every obstacle's disc, otherwise a detour point beside the first disc in the way.
fn waypoint(
    from: Vec2,
    to: Vec2,
    movers: &[MoverBody<'_>],
    obstacles: &[Obstacle<'_>],
    params: &DockParams,
    pivot: f64,
) -> Vec2 {
    let reach = reach(movers);
    let mut first: Option<(f64, Vec2, f64)> = None;
    for o in obstacles {
        let r = reach + o.radius + params.avoid_margin;
        let c = o.pose.position();
        let seg = to - from;
        let t = if seg.norm_squared() > 0.0 {
            ((c - from).dot(&seg) / seg.norm_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let closest = from + seg * t;
        if (closest - c).norm() < r && first.is_none_or(|f| t < f.0) {
            first = Some((t, c, r));
        }
    }
    let Some((_, c, r)) = first else { return to };
    if (from - c).norm() < r {
        // Already inside the disc: leave it radially first (an assembly whose way out lies
        // abeam, along its axis, where it can).
        let away = from - c;
        let away = if away.norm() > 1e-9 {
            away.normalize()
        } else {
            Vec2::new(1.0, 0.0)
        };
        if movers.len() > 1
            && let Some(p) = leave_along_axis(to, (c, r), movers, obstacles, params, pivot)
        {
            return p;
        }
        return c + away * (r + 0.02);
    }
    let seg = (to - from).normalize();
    let perp = Vec2::new(-seg.y, seg.x);
    let cands = [c + perp * (r + 0.02), c - perp * (r + 0.02)];
    let len = |w: &Vec2| (w - from).norm() + (to - w).norm();
    if len(&cands[0]) <= len(&cands[1]) {
        cands[0]
    } else {
        cands[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The aim of a robot docking on its partner's right (partner at +y of the goal pose),
    /// arriving along `travel_axis`, among neighbours at `others` (goal frame), each nudged by
    /// `eps` the way rounding nudges a lattice.
    fn aim_among(others: &[(f64, f64)], travel_axis: Vec2, eps: f64) -> Vec2 {
        let np = RobotProfile::non_pilot();
        let poses: Vec<Pose> = std::iter::once((0.0, 0.05))
            .chain(others.iter().copied())
            .map(|(x, y)| Pose::new(x + eps, y - eps, 0.0))
            .collect();
        let obstacles: Vec<Obstacle<'_>> = poses
            .iter()
            .enumerate()
            .map(|(index, &pose)| Obstacle::new(index, pose, &np, true))
            .collect();
        let target = Pose::new(0.0, 0.0, 0.0);
        aim_point(
            &target,
            Vec2::new(0.0, 1.0),
            travel_axis,
            &np,
            &obstacles,
            &DockParams::default(),
        )
    }

    #[test]
    fn diagonal_neighbours_behind_the_goal_leave_the_partners_standoff_alone() {
        let s = DockParams::default().standoff;
        // Arriving in reverse from in front; a neighbour behind and both diagonals behind.
        let others = [(-0.05, 0.0), (-0.05, 0.05), (-0.05, -0.05)];
        for eps in [0.0, 1e-12, -1e-12] {
            let aim = aim_among(&others, Vec2::new(-1.0, 0.0), eps);
            assert!(
                (aim.y + s).abs() < 1e-9,
                "kept off the partner by {s}: {aim:?}"
            );
            assert!(
                (aim.x - s).abs() < 1e-9,
                "kept off the one behind by {s}: {aim:?}"
            );
        }
    }

    #[test]
    fn a_diagonal_neighbour_on_the_way_in_is_kept_off_sideways() {
        // Arriving forward from behind, past a diagonal neighbour behind on the right.
        let aim = aim_among(&[(-0.05, -0.05)], Vec2::new(1.0, 0.0), 0.0);
        assert!(
            aim.y.abs() < 1e-9,
            "between the partner and the diagonal: {aim:?}"
        );
        assert!(aim.x.abs() < 1e-9, "nothing ahead: {aim:?}");
    }

    /// The point a robot at the origin heading `theta` steers for toward (1, 0.3), alone or
    /// pushing a pilot 5 cm ahead, among non-pilot bodies at `others`.
    fn way_out(theta: f64, pushing: bool, others: &[(f64, f64)]) -> Vec2 {
        let (np, pilot) = (RobotProfile::non_pilot(), RobotProfile::pilot());
        let me = Pose::new(0.0, 0.0, theta);
        let mut movers = vec![MoverBody {
            pose: me,
            profile: &np,
        }];
        if pushing {
            let pose = me.compose(&Pose::new(0.05, 0.0, 0.0));
            movers.push(MoverBody {
                pose,
                profile: &pilot,
            });
        }
        let obstacles: Vec<Obstacle<'_>> = others
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| Obstacle::new(k + 2, Pose::new(x, y, 0.0), &np, true))
            .collect();
        let to = Vec2::new(1.0, 0.3);
        waypoint(
            Vec2::zeros(),
            to,
            &movers,
            &obstacles,
            &DockParams::default(),
            0.0,
        )
    }

    /// A body 11.5 cm to the right of the robot: inside the room a pushed pair keeps round it,
    /// and outside a lone robot's.
    const BESIDE: (f64, f64) = (0.0, -0.115);

    #[test]
    fn an_assembly_with_the_way_out_abeam_leaves_along_its_own_axis() {
        // Its axis runs round the body: along it toward where it is going, ahead or back.
        let p = way_out(0.0, true, &[BESIDE]);
        assert!(p.y.abs() < 1e-9 && p.x > 0.02, "straight ahead: {p:?}");
        let p = way_out(PI, true, &[BESIDE]);
        assert!(p.y.abs() < 1e-9 && p.x > 0.02, "straight back: {p:?}");
    }

    #[test]
    fn an_assembly_with_the_way_out_near_its_axis_leaves_radially() {
        // Heading 52° off the way out: it turns onto the radial point.
        let p = way_out(0.9, true, &[BESIDE]);
        assert!(p.x.abs() < 1e-9 && p.y > 0.0, "radially out: {p:?}");
    }

    #[test]
    fn an_assembly_whose_way_out_along_its_axis_is_blocked_leaves_radially() {
        // A body 2 mm in front of the pilot: the radial point, beyond the room's edge.
        let p = way_out(0.0, true, &[BESIDE, (0.102, 0.0)]);
        assert!(p.x.abs() < 1e-9 && p.y > 0.0, "radially out: {p:?}");
    }

    #[test]
    fn a_lone_robot_is_outside_that_room_and_leaves_its_own_radially() {
        // The same body is outside a lone robot's room: the way round it starts ahead.
        assert!(way_out(0.0, false, &[BESIDE]).x > 0.0);
        let p = way_out(0.0, false, &[(0.0, -0.06)]);
        assert!(p.x.abs() < 1e-9 && p.y > 0.0, "radially out: {p:?}");
    }

    /// One tick of a non-pilot at the origin pushing a pilot 5 cm ahead, stuck during its
    /// approach (it was driving forward), with a non-pilot body `gap` metres behind the pusher
    /// where one is given: the command along the pusher's heading.
    fn unstick_speed(behind: Option<f64>) -> f64 {
        let (np, pilot) = (RobotProfile::non_pilot(), RobotProfile::pilot());
        let me = Pose::new(0.0, 0.0, 0.0);
        let pilot_pose = Pose::new(0.05, 0.0, 0.0);
        let true_bodies = [
            MoverBody {
                pose: me,
                profile: &np,
            },
            MoverBody {
                pose: pilot_pose,
                profile: &pilot,
            },
        ];
        let pivot = crate::carried_pivot(&true_bodies).expect("a pushed pair");
        let mut steered = true_bodies;
        steered[0].pose = me.compose(&Pose::new(pivot, 0.0, 0.0));
        let obstacles: Vec<Obstacle<'_>> = behind
            .map(|gap| Obstacle::new(2, Pose::new(-0.05 - gap, 0.0, 0.0), &np, true))
            .into_iter()
            .collect();
        let mut state = DockState::new(1.0, 0.07, 0.1, &steered[0].pose);
        state.phase = Phase::Unstick;
        state.last_v_sign = 1.0;
        state.pivot = pivot;
        let target = Pose::new(1.0, 0.5, 0.0);
        let normal = Vec2::new(1.0, 0.0);
        let params = DockParams::default();
        staged_command(&mut state, &target, normal, &steered, &obstacles, &params)[0]
    }

    #[test]
    fn a_stuck_pusher_backs_out_only_where_its_own_body_is_free() {
        // Nothing behind: straight back the way it came.
        assert!(unstick_speed(None) < 0.0);
        // A body 5 mm behind the pusher, which stands behind the steered pivot: straight on.
        let v = unstick_speed(Some(0.005));
        assert!(v > 0.0, "away from the body behind: {v}");
    }
}
