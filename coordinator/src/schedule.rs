//! Alg. 3's bookkeeping as a pure state machine: poses in, tasks and assemblies out.
//!
//! State: `busy` per robot, C_goal (the plan's pairs, in order), C_exec (pairs being aligned)
//! and C_conn (connection pairs seen in the current poses, rebuilt every tick from the poses,
//! never remembered). Each tick:
//!
//! 1. C_conn ← every pair of connection points of two different robots within ε (knob facing
//!    hole); assemblies are the connected components of C_conn.
//! 2. A goal pair whose points are in C_conn is done, whether or not it was being executed:
//!    every newly touching pair counts, not only the tree edge being aligned. Its robots leave
//!    C_exec and become non-busy (Alg. 3's last loop). A done pair that falls apart is redone.
//! 3. Goal pairs start in C_goal order, every one that may (Alg. 3's "all non-busy pairs"), with
//!    changes from the paper measured in docs/formation.md: one side of a pair moves and the other
//!    holds still (the root's side never moves; a lone pilot docks only once a helper or a tug
//!    holds it, §VII-B); a pair waits for the pairs its slot would wall in (`Plan::after`, the build order
//!    of `crate::order`); an assembly anchors any number of pairs and moves in at most one; two
//!    movers' lanes never overlap; `max_parallel` caps the count.
//! 4. The mover gets a `Dock` task toward its goal pose relative to its partner; the other members
//!    of its assembly `Follow` it (leader mimic); idle robots make room, spread out of crowds or
//!    wait at their lane's entry, and the robots first and second in line queue in their own
//!    lanes behind the mover ahead (`Wait`); everyone else holds still. A mover that makes no
//!    progress is re-planned and the stall recorded; robots coupled by accident let go.

use crate::assignment::Plan;
use crate::connections::{Connections, components};
use puzzle_shared::geometry::point_segment_distance;
use puzzle_shared::{BodyGeometry, ConnPair, Goal, Pose, RobotKind, Task, Vec2};
use std::collections::HashSet;

/// How much farther a robot waiting in its lane keeps from the way of an assembly that docks
/// than from a single robot's, metres: a pushed pair turns slowly and swings wide of the
/// straight way (a 16-robot mesh: units ground for minutes against robots waiting 9 cm off it).
const ASSEMBLY_BERTH: f64 = 0.25;

/// How far from its goal pose a unit whose dock stopped short backs out before it tries again,
/// metres, and for how long at most (ticks).
const UNIT_BACK_OUT: f64 = 0.3;
const UNIT_BACK_OUT_TICKS: u64 = 600;
/// Bodies nearer a unit's non-pilot than this (metres) wedge it in ([`Schedule::back_out_unit`]).
const UNIT_WEDGED: f64 = 0.15;
/// How many times its pair has stopped before a wedged unit drives out of the wedge.
const UNIT_WEDGED_TRIES: u32 = 3;

/// How long a lone robot whose dock stopped short close in queues in its lane before its pair
/// starts again (ticks), and how close in (metres) ([`Schedule::requeue_lone`]).
const REQUEUE_TICKS: u64 = 800;
const REQUEUE_WITHIN: f64 = 0.15;

/// How far out along its approach a helper whose dock to a lone pilot made no progress backs
/// off from its goal pose beside the pilot (metres), for how long at most (ticks), and how near
/// the pilot the bodies are that the pilot drives away from ([`Schedule::back_off_helper`]).
const HELPER_BACK_OFF: f64 = 0.15;
const HELPER_BACK_OFF_TICKS: u64 = 600;
const HELPER_ROOM: f64 = 0.15;

/// Below this cosine between a robot's heading and the way away from a robot it lets go of,
/// the two stand side by side for backing off (see [`Schedule::back_off_goal`]).
const SIDE_BY_SIDE: f64 = 0.5;

/// How often soon-due slots are handed to robots that can get there (ticks), how much shorter
/// the new robot's way must be (metres), and what each body in a way adds to its length
/// (metres) ([`Schedule::hand_over_soon_slots`]).
const HAND_OVER_TICKS: u64 = 50;
const HAND_OVER_GAIN: f64 = 0.3;
const WAY_BODY_COST: f64 = 0.1;
/// Where a far free robot waits nearer its lane ([`Schedule::park_point`]): looked for every
/// `PARK_EVERY_TICKS`; from `PARK_FROM` off its lane's entry outward in `PARK_STEP`s; only
/// when it gains more than `PARK_MOVE`; `PARK_CLEAR` from every body (more than
/// `crowded_within`, so it is not sent spreading again) and `PARK_OFF_LANE` beyond a
/// body's half width off every unplaced slot's lane and off the footprint.
const PARK_EVERY_TICKS: u64 = 100;
const PARK_FROM: f64 = 0.2;
const PARK_STEP: f64 = 0.05;
const PARK_MOVE: f64 = 0.3;
const PARK_CLEAR: f64 = 0.1;
const PARK_OFF_LANE: f64 = 0.05;

/// Tuning of the schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduleSettings {
    /// ε of Alg. 3: two connection points closer than this are connected, metres (typical 0.002).
    pub epsilon_conn: f64,
    /// Pairs executed at the same time (`usize::MAX`: every pair that may start does, Alg. 3).
    pub max_parallel: usize,
    /// Two executing movers' lanes (the strip along each mover's heading axis through its slot,
    /// this much wider than a body on each side) may not overlap, metres (0.01): movers in
    /// neighbouring rows would slide flush past each other and catch.
    pub lane_margin: f64,
    /// Idle free robots inside the goal's footprint, grown by this much along the slots'
    /// heading axis and across it (metres), move out of it: the lanes run through there.
    pub keep_out: [f64; 2],
    /// An idle free robot with another's centre closer than this (0.09 m: bodies about 2 cm
    /// apart) steps `spread_step` (0.15 m) away from the goal's centre.
    pub crowded_within: f64,
    /// How far a crowded idle robot steps away from the goal's centre, metres (0.15).
    pub spread_step: f64,
    /// A robot whose pair is next in line waits `stage_out` (0.1 m) past the footprint's edge
    /// on its lane, when it is farther than `stage_far` (0.4 m) from there (0: no staging).
    pub stage_out: f64,
    /// A robot nearer than this to its waiting point stays where it is, metres (0.4).
    pub stage_far: f64,
    /// A robot next in line waits on its own lane as near its slot as the movers ahead of it
    /// and every body leave room for, down to this far from its slot (0.17 m: just past its
    /// corridor's entry), rather than past the footprint's edge (0: never).
    pub queue_from: f64,
    /// Robots this many places in line and nearer queue in their lanes (2; 1: only the next).
    pub queue_depth: usize,
    /// A free non-pilot farther than this from its lane's entry while its pair is soon due
    /// (`gather_places`) comes nearer ([`Schedule::park_point`]), metres (0.6; 0: it waits
    /// where it is): a 16 × 16 mesh's last docks started 1–2.7 m out, each 20–36 s on the build's
    /// critical path.
    pub gather_far: f64,
    /// Only robots whose pairs are this many places in line or nearer come nearer (8): with
    /// every robot gathered, those of a line stood packed round its two ends, in the way of
    /// the movers (64-robot lines took 370–466 s against 263–289).
    pub gather_places: usize,
    /// Ticks a pair may execute before it is abandoned and retried later.
    pub pair_timeout_ticks: u64,
    /// Ticks a mover may go without getting 5 mm closer to its goal pose before its pair is
    /// given up and re-planned (2 000: 20 s at 100 Hz).
    pub stall_ticks: u64,
    /// Grow the goal only from anchored assemblies (the root's, or any holding a pilot, which
    /// cannot move on its own anyway), so no free-floating second assembly forms that would later
    /// have to move as a whole (assemblies turn poorly: their wheels fight each other).
    pub grow_from_root: bool,
    /// Ticks a robot that was in another's way spends moving aside.
    pub clear_ticks: u64,
    /// How far a robot in the way moves aside, metres.
    pub clear_distance: f64,
}

impl Default for ScheduleSettings {
    fn default() -> Self {
        Self {
            epsilon_conn: 0.002,
            max_parallel: usize::MAX,
            lane_margin: 0.01,
            keep_out: crate::assignment::PLACEMENT_MARGIN,
            crowded_within: 0.09,
            spread_step: 0.15,
            stage_out: 0.1,
            stage_far: 0.4,
            queue_from: 0.17,
            queue_depth: 2,
            gather_far: 0.6,
            gather_places: 8,
            pair_timeout_ticks: 6_000,
            stall_ticks: 2_000,
            grow_from_root: true,
            clear_ticks: 1_500,
            clear_distance: 0.2,
        }
    }
}

/// How a robot next in line waits for its pair ([`Schedule::staging_point`]).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Waiting {
    /// At its lane's entry past the footprint, turned any way (`Task::Clear`).
    AtEntry,
    /// In its lane's queue, facing `heading`, to arrive by `approach` as its dock will
    /// (`Task::Wait`).
    Queued { heading: f64, approach: i8 },
}

/// A goal pair in C_exec.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exec {
    /// Index into the plan's pairs.
    pub pair: usize,
    /// The robot that docks: it drives to its goal pose relative to the anchor, and the rest of
    /// its assembly follows it.
    pub mover: usize,
    /// The robot of the pair's other side, which holds still (for a helper, the lone pilot).
    pub anchor: usize,
    /// The tick the pair started; `pair_timeout_ticks` count from it.
    pub started_tick: u64,
    /// Size of the mover's assembly when the pair started.
    pub mover_size: usize,
    /// Progress watchdog: the mover's smallest distance to its goal pose so far (metres, plus
    /// 5 cm per radian of heading error).
    pub best_error: f64,
    /// The tick `best_error` last shrank by 5 mm; `stall_ticks` count from it.
    pub best_tick: u64,
    /// The lane the mover arrives by (+1 forward, −1 reverse).
    pub approach: i8,
    /// Set when this is not the pair itself but its pilot's helper docking to the pilot first.
    pub helper: Option<Helper>,
    /// Set when the mover is a tug pushing the pair's pilot in (see [`Schedule::tugs`]): the
    /// pilot, and the tug's pose relative to it as they are coupled. The tug heads for that
    /// pose relative to the pilot's goal pose, by the pilot's lane.
    pub tugging: Option<(usize, Pose)>,
}

/// A pilot does not move on its own (§VII-B: its dead band and turning radius make fine
/// alignment impossible). Before a lone pilot's pair starts, the robot of a neighbouring slot
/// (or a tug) docks to it where it stands (`point` on the helper, `pilot_point`, the helper's
/// pose `relative` to the pilot's); the two then move as one assembly into the goal, the
/// non-pilot's wheels doing the fine work (the paper's pilots move only coupled).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Helper {
    /// The helper's connection point that meets the pilot.
    pub point: usize,
    /// The pilot's connection point that `point` meets.
    pub pilot_point: usize,
    /// The helper's goal pose relative to the pilot's, from their two slots in the goal (a
    /// tug's: a body length behind the pilot or in front of it).
    pub relative: Pose,
}

/// A pair that stopped without being done, and what the schedule did about it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Stall {
    /// Index into the pairs of the plan executed then.
    pub pair: usize,
    /// The pair's mover (see [`Exec::mover`]).
    pub mover: usize,
    /// The pair's anchor (see [`Exec::anchor`]).
    pub anchor: usize,
    /// The tick the pair stopped.
    pub tick: u64,
    /// `no progress` (the pose error did not shrink for `stall_ticks`), `timed out`,
    /// `blocked` (both corridors), `derailed` (coupled to something else on the way) or
    /// `idle` (nothing executed; see [`Stall::why`]).
    pub reason: &'static str,
    /// The robot that takes over the mover's slot, if one was swapped in.
    pub swapped_with: Option<usize>,
    /// The robots in the way (`blocked`), those standing where the mover was to end up (`no
    /// progress`, sent out of it); for `idle`, the robots letting go of another.
    pub blockers: Vec<usize>,
    /// For `idle` (no pair executed for `stall_ticks` while pairs remain, reported for the
    /// first pair the build order allows): why that pair could not start; empty otherwise.
    pub why: &'static str,
}

/// What the schedule decided for one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Directive {
    /// Each robot's task this tick, scenario order.
    pub tasks: Vec<Task>,
    /// Assemblies (two or more coupled robots), members in ascending order.
    pub assemblies: Vec<Vec<usize>>,
    /// `assembly_of[r]`: index into `assemblies`, or `None` for a free robot.
    pub assembly_of: Vec<Option<usize>>,
    /// C_conn.
    pub conn: Vec<ConnPair>,
}

/// Alg. 3's state.
#[derive(Debug, Clone)]
pub struct Schedule {
    goal: Goal,
    /// Alg. 2's plan for every robot.
    full_plan: Plan,
    /// The plan being executed: the full plan, or the full plan without the slots of robots
    /// whose agent is not alive (re-grown over what is left).
    plan: Plan,
    /// Which robots have a live agent (the last set `update` was given).
    live: Vec<bool>,
    /// Which robots' slots the executed plan keeps.
    in_goal: Vec<bool>,
    /// Why the last re-plan could not keep every live robot, if it could not.
    replan_note: Option<String>,
    kinds: Vec<RobotKind>,
    body: BodyGeometry,
    settings: ScheduleSettings,
    busy: Vec<bool>,
    exec: Vec<Exec>,
    done: Vec<bool>,
    /// Pairs abandoned after a timeout are retried only after every other ready pair.
    retries: Vec<u32>,
    /// A pair whose corridors were blocked does not restart before this tick.
    blocked_until: Vec<u64>,
    /// A pair whose mover made no progress and had no one to hand its slot to does not restart
    /// before this tick while another pair is executing: two movers in each other's way both
    /// stall, and restarting both at once repeats it for good (the 3 × 3 mesh's last two).
    yield_until: Vec<u64>,
    /// Robots moving out of another's way: goal and the tick they stop.
    clearing: Vec<Option<([f64; 2], u64)>>,
    /// `aside_until[r]`: robot `r`'s `clearing` goal takes it off a blocked mover's lane until
    /// this tick. Such an order outranks the crowd's spreading out and a way out of the
    /// footprint: a robot given those again every time they ran out was never free when the
    /// mover it blocked asked, and stood in one unit's lane for 260 s (a 16-robot polyomino).
    /// (A robot letting go of another keeps backing away.)
    aside_until: Vec<u64>,
    /// Pairs given up because their mover was blocked, until they may start again: their ways
    /// stay as reserved as an executing mover's, so robots queueing in other lanes do not
    /// stand in them meanwhile (a 16-robot ring's unit was blocked 89 times, each time by
    /// robots that had stepped aside and queued there again).
    held_ways: Vec<(Exec, u64)>,
    /// `waiting[r]`: robot `r`'s `clearing` goal is where it waits for its pair, next in line
    /// ([`Schedule::staging_point`]), and how; chosen anew every tick (a place in its lane's
    /// queue moves up behind the mover ahead).
    waiting: Vec<Option<Waiting>>,
    /// Half the length of a lane strip: the goal's extent plus room to line up, metres.
    lane_reach: f64,
    /// `pair_of_slot[s]`: the pair of the executed plan that places slot `s` (none: the root,
    /// or a slot the plan leaves out).
    pair_of_slot: Vec<Option<usize>>,
    /// `unit_partner[s]`: the slot that arrives together with slot `s` (a pilot's and its
    /// carrier's), if any.
    unit_partner: Vec<Option<usize>>,
    /// Every pair that stopped without being done.
    stalls: Vec<Stall>,
    /// `refusal[k]`: why pair `k` did not start on the last tick it was ready to be looked at
    /// (see [`Schedule::watch_idle`]).
    refusal: Vec<&'static str>,
    /// The last tick a pair executed (or every pair was done).
    active_tick: u64,
    /// `releasing[r]`: (the robot it caught, until when): misplaced robot `r` let go and backs
    /// away; its couplings are released (the world keeps them apart until they have
    /// separated), so C_conn leaves it out.
    releasing: Vec<Option<(usize, u64)>>,
    /// `tugs[r]`: robot `r` holds a lone pilot at a point their slots do not meet at in the goal
    /// (it docked to the pilot only to push it in, and lets go once the pilot is in): the pilot
    /// and `r`'s pose relative to it. Found from the tick's couplings, every tick.
    tugs: Vec<Option<(usize, Pose)>>,
    /// Every contact of the goal as (slot, point, slot, point), both ways round: whether a
    /// latched coupling is one the goal has, looked up per coupling per tick.
    goal_contacts: HashSet<(usize, usize, usize, usize)>,
}

impl Schedule {
    /// Alg. 3 at its start for `plan` (Alg. 2's, for `goal`) and robots of `kinds` (scenario
    /// order): every robot live and free, no pair counted done before the first update.
    pub fn new(
        goal: Goal,
        plan: Plan,
        kinds: Vec<RobotKind>,
        body: BodyGeometry,
        settings: ScheduleSettings,
    ) -> Self {
        let n = kinds.len();
        let p = plan.pairs.len();
        Self {
            goal,
            full_plan: plan.clone(),
            plan,
            live: vec![true; n],
            in_goal: vec![true; n],
            replan_note: None,
            kinds,
            body,
            settings,
            busy: vec![false; n],
            exec: Vec::new(),
            done: vec![false; p],
            retries: vec![0; p],
            blocked_until: vec![0; p],
            yield_until: vec![0; p],
            clearing: vec![None; n],
            aside_until: vec![0; n],
            held_ways: Vec::new(),
            waiting: vec![None; n],
            lane_reach: 0.0,
            pair_of_slot: Vec::new(),
            unit_partner: Vec::new(),
            stalls: Vec::new(),
            refusal: vec![""; p],
            active_tick: 0,
            releasing: vec![None; n],
            tugs: vec![None; n],
            goal_contacts: HashSet::new(),
        }
        .with_derived()
    }

    /// What follows from the goal and the executed plan alone.
    fn with_derived(mut self) -> Self {
        self.index_pairs();
        let c = crate::order::centre(&self.goal.poses);
        let extent = self
            .goal
            .poses
            .iter()
            .map(|p| (p.position() - c).norm())
            .fold(0.0, f64::max);
        self.lane_reach = 2.0 * extent + 0.3;
        self.goal_contacts = self
            .goal
            .all_contacts(&self.body)
            .iter()
            .flat_map(|g| {
                [
                    (g.a, g.point_a, g.b, g.point_b),
                    (g.b, g.point_b, g.a, g.point_a),
                ]
            })
            .collect();
        self
    }

    /// The plan being executed: the full plan, or the full plan re-grown without the slots of
    /// robots whose agent is lost.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// C_exec: the pairs being executed.
    pub fn executing(&self) -> &[Exec] {
        &self.exec
    }

    /// Alg. 3's busy flag per robot (scenario order): a robot of a pair in C_exec.
    pub fn busy(&self) -> &[bool] {
        &self.busy
    }

    /// Robots for the world to release: misplaced robots ([`Schedule::release_misplaced`]) and
    /// the robots of stray assemblies: couplings that formed by accident between robots off the
    /// goal (in a crowd, on the way), which would otherwise have to move as one. An assembly is
    /// stray when it holds neither the root, nor a pilot, nor a robot without a live agent, and
    /// is not moving in a pair.
    pub fn strays(&self, d: &Directive) -> Vec<usize> {
        let root = self.root_robot();
        // Misplaced robots letting go, until they have parted.
        let mut out: Vec<usize> = (0..self.releasing.len())
            .filter(|&r| self.releasing[r].is_some())
            .collect();
        for members in &d.assemblies {
            let keep = members.iter().any(|&r| {
                r == root
                    || self.kinds[r] == RobotKind::Pilot
                    || !self.live[r]
                    || self.exec.iter().any(|e| e.mover == r)
            });
            if !keep {
                out.extend(members.iter().copied());
            }
        }
        // A stray's robots are letting go as well (`release_strays`): each named once.
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Every pair that stopped without being done, in order.
    pub fn stalls(&self) -> &[Stall] {
        &self.stalls
    }

    /// Goal pairs whose points are connected.
    pub fn pairs_done(&self) -> usize {
        self.done.iter().filter(|d| **d).count()
    }

    /// Every pair of the executed plan is connected: the goal is formed, or the goal without
    /// the robots in [`Schedule::left_out`].
    pub fn is_formed(&self) -> bool {
        self.done.iter().all(|d| *d)
    }

    /// The whole goal is formed, with every robot.
    pub fn is_complete(&self) -> bool {
        self.is_formed() && self.in_goal.iter().all(|k| *k)
    }

    /// Robots the executed plan leaves out: their agent is lost, or their slot is cut off from
    /// the root by a lost robot's slot.
    pub fn left_out(&self) -> Vec<usize> {
        (0..self.in_goal.len())
            .filter(|&r| !self.in_goal[r])
            .collect()
    }

    /// Why the last re-plan left out more than the lost robots, if it did.
    pub fn replan_note(&self) -> Option<&str> {
        self.replan_note.as_deref()
    }

    /// The robot whose slot a plan without the lost robots grows from: the full plan's root if
    /// it is alive; else a live pilot (it cannot move on its own); else the live robot of the
    /// largest assembly.
    fn reduced_root(&self, comp: &[usize]) -> Option<usize> {
        let n = self.live.len();
        let full_root = self.full_plan.robot_of[self.full_plan.root_slot];
        if self.live[full_root] {
            return Some(full_root);
        }
        let live = (0..n).filter(|&r| self.live[r]);
        live.clone()
            .find(|&r| self.kinds[r] == RobotKind::Pilot)
            .or_else(|| live.max_by_key(|&r| (comp_size(comp, comp[r]), std::cmp::Reverse(r))))
    }

    /// Re-plans for the current live set: pairs executing stop (their robots are free again)
    /// and the goal pairs are re-grown over the slots that remain.
    fn replan(&mut self, comp: &[usize]) {
        let n = self.live.len();
        self.exec.clear();
        self.busy = vec![false; n];
        self.replan_note = None;
        let lost: Vec<bool> = self.live.iter().map(|l| !l).collect();
        if lost.iter().any(|l| *l) {
            let reduced = self.reduced_root(comp).map(|root| {
                self.full_plan
                    .without(&self.goal, &self.body, &lost, root)
                    .map_err(|e| e.to_string())
            });
            match reduced {
                Some(Ok((plan, kept))) => {
                    self.in_goal = vec![false; n];
                    for s in kept {
                        self.in_goal[plan.robot_of[s]] = true;
                    }
                    if (0..n).any(|r| self.live[r] && !self.in_goal[r]) {
                        self.replan_note = Some(
                            "a lost robot's slot cuts the rest of the goal in two; the part \
                             holding the root forms"
                                .into(),
                        );
                    }
                    self.plan = plan;
                }
                Some(Err(e)) => {
                    self.replan_note = Some(format!("no goal without the lost robots: {e}"));
                    self.in_goal = vec![false; n];
                    self.plan = Plan {
                        pairs: Vec::new(),
                        after: Vec::new(),
                        lanes: vec![[Vec::new(), Vec::new()]; n],
                        approach: vec![0; n],
                        unit_pair: Vec::new(),
                        ..self.full_plan.clone()
                    };
                }
                None => {
                    self.replan_note = Some("no robot is alive".into());
                    self.in_goal = vec![false; n];
                    self.plan = Plan {
                        pairs: Vec::new(),
                        after: Vec::new(),
                        lanes: vec![[Vec::new(), Vec::new()]; n],
                        approach: vec![0; n],
                        unit_pair: Vec::new(),
                        ..self.full_plan.clone()
                    };
                }
            }
        } else {
            self.plan = self.full_plan.clone();
            self.in_goal = vec![true; n];
        }
        self.index_pairs();
        let p = self.plan.pairs.len();
        self.done = vec![false; p];
        self.retries = vec![0; p];
        self.blocked_until = vec![0; p];
        self.yield_until = vec![0; p];
        self.refusal = vec![""; p];
        self.held_ways.clear();
    }

    /// The robots of goal pair `k` as (robot at slot_a, robot at slot_b).
    pub fn pair_robots(&self, k: usize) -> (usize, usize) {
        let p = &self.plan.pairs[k];
        (self.plan.robot_of[p.slot_a], self.plan.robot_of[p.slot_b])
    }

    /// The robot at the root slot, where the goal grows from.
    pub fn root_robot(&self) -> usize {
        self.plan.robot_of[self.plan.root_slot]
    }

    /// One tick of Alg. 3 on the current poses (scenario order). `blocked` lists the movers that
    /// found both corridors of their pair blocked last tick, with the robots in the way; `live`
    /// says which robots have a live agent (a change re-plans the goal without the lost ones,
    /// or with the ones that came back).
    pub fn update(
        &mut self,
        poses: &[Pose],
        tick: u64,
        blocked: &[(usize, Vec<usize>)],
        live: &[bool],
    ) -> Directive {
        let links = Connections::detect(poses, &self.body, self.settings.epsilon_conn);
        self.update_with(poses, &links, tick, blocked, live)
    }

    /// [`Schedule::update`] on the tick's C_conn, detected once by the caller from the same
    /// poses (the behaviour sequence hands the same couplings to whichever step runs).
    pub fn update_with(
        &mut self,
        poses: &[Pose],
        links: &Connections,
        tick: u64,
        blocked: &[(usize, Vec<usize>)],
        live: &[bool],
    ) -> Directive {
        let n = poses.len();
        // Robots letting go are left out of C_conn until they have parted (then the assemblies
        // are those of what is left).
        let mut conn = links.pairs.clone();
        self.part(poses, &mut conn, tick);
        let comp = if conn.len() == links.pairs.len() {
            links.comp.clone()
        } else {
            components(n, &conn)
        };
        if live.len() == n && live != self.live.as_slice() {
            self.live = live.to_vec();
            self.replan(&comp);
        }
        let root = self.root_robot();

        // A blocked mover gives up its pair for a while; free robots in its way move aside.
        for (mover, blockers) in blocked {
            let Some(pos) = self.exec.iter().position(|e| e.mover == *mover) else {
                continue;
            };
            let e = self.exec.remove(pos);
            self.busy[e.mover] = false;
            self.busy[e.anchor] = false;
            self.retries[e.pair] += 1;
            self.stalls.push(Stall {
                pair: e.pair,
                mover: e.mover,
                anchor: e.anchor,
                tick,
                reason: "blocked",
                swapped_with: None,
                blockers: blockers.clone(),
                why: "",
            });
            self.blocked_until[e.pair] = tick + 300;
            self.held_ways.push((e, tick + 300));
            let target = self.target_of(&e, poses);
            if e.helper.is_some() {
                self.drive_walled_pilot(e.anchor, blockers, poses, &comp, root, tick);
            }
            self.step_aside(blockers, &target, poses, &comp, root, tick);
        }
        self.held_ways.retain(|(_, until)| tick < *until);
        for (r, c) in self.clearing.iter_mut().enumerate() {
            if c.is_some_and(|(_, until)| tick >= until) || !self.live[r] {
                *c = None;
                self.waiting[r] = None;
            }
        }

        // Completion (and un-completion when a pair falls apart).
        for k in 0..self.plan.pairs.len() {
            let (ra, rb) = self.pair_robots(k);
            let p = self.plan.pairs[k];
            self.done[k] = conn.iter().any(|c| {
                (c.a == ra && c.point_a == p.point_a && c.b == rb && c.point_b == p.point_b)
                    || (c.a == rb && c.point_a == p.point_b && c.b == ra && c.point_b == p.point_a)
            });
        }
        self.tugs = self.find_tugs(poses, &comp, root);
        self.retire_pairs(poses, &comp, root, tick);
        self.release_misplaced(poses, &conn, &comp, root, tick);
        self.release_strays(poses, &comp, root, tick);
        self.hand_over_soon_slots(poses, &comp, root, tick);
        self.start_ready_pairs(poses, &comp, root, tick);
        self.watch_idle(tick);
        self.make_room(poses, &comp, root, tick);
        self.directive(&comp, conn)
    }

    /// Robots in the way of a mover bound for `target` make room. The mover's lane runs along
    /// its goal pose's heading axis: a free robot steps off it sideways (away from the axis),
    /// which also keeps it off the lanes of the slots beside it for the distance it moves.
    fn step_aside(
        &mut self,
        blockers: &[usize],
        target: &Pose,
        poses: &[Pose],
        comp: &[usize],
        root: usize,
        tick: u64,
    ) {
        let axis = target.heading();
        let across = Vec2::new(-axis.y, axis.x);
        let step = self.settings.clear_distance;
        for &b in blockers {
            let free = comp_size(comp, comp[b]) == 1 && self.live[b] && !self.busy[b] && b != root;
            // (A robot waiting in line steps aside too: its waiting point was in the way.)
            if free && tick >= self.aside_until[b] && self.releasing[b].is_none() {
                let goal = step_away(poses[b].position(), across, target.position(), step);
                let until = tick + self.settings.clear_ticks;
                self.clearing[b] = Some(([goal.x, goal.y], until));
                self.aside_until[b] = until;
                self.waiting[b] = None;
            }
            // A unit waiting for its turn (a pilot and the non-pilot holding it) drives
            // straight along its own heading, away from the mover's goal pose: it turns
            // slowly, and it may stand where only it can leave (beside another pilot).
            if let Some(c) = self.idle_unit_carrier(b, comp, root)
                && self.clearing[c].is_none()
            {
                let goal = step_away(
                    poses[c].position(),
                    poses[c].heading(),
                    target.position(),
                    step,
                );
                self.clearing[c] = Some(([goal.x, goal.y], tick + self.settings.clear_ticks));
            }
        }
    }

    /// The robots standing where pair `e`'s mover is to end up: off both sides' assemblies,
    /// nearer its goal pose than two body circumradii (their bodies may overlap the slot's).
    /// The contact guard holds a mover still short of such a one, in a phase where it reports
    /// no corridor blocked, so the pair only ever stalls (a 36-robot ring: an idle unit parked
    /// across the next slot held two movers 14 mm short of their slot, aligned, for 60 s, and
    /// each touch of the partner on the way counted as a collision).
    fn in_the_slot(&self, e: &Exec, target: &Pose, poses: &[Pose], comp: &[usize]) -> Vec<usize> {
        let reach = 2.0 * self.body.circumradius();
        (0..poses.len())
            .filter(|&r| comp[r] != comp[e.mover] && comp[r] != comp[e.anchor])
            .filter(|&r| (poses[r].position() - target.position()).norm() < reach)
            .collect()
    }

    /// The bodies within [`UNIT_WEDGED`] of a moving assembly's robots (a unit, a tug and its
    /// pilot), off both sides' assemblies: a pushed pair turns about a point ahead of it and
    /// reports a body blocked only within 2 cm, once the contact guard has held it 2 s, so an
    /// idle unit parked a few centimetres off held a unit 28 cm from the end of a 64-robot line,
    /// reporting nothing blocked, until the run's end (39 of 63 pairs). Named, the idle ones
    /// make room ([`Schedule::step_aside`]).
    fn crowding_assembly(&self, e: &Exec, poses: &[Pose], comp: &[usize]) -> Vec<usize> {
        let mine: Vec<usize> = (0..poses.len())
            .filter(|&r| comp[r] == comp[e.mover])
            .collect();
        if mine.len() < 2 {
            return Vec::new();
        }
        (0..poses.len())
            .filter(|&r| comp[r] != comp[e.mover] && comp[r] != comp[e.anchor])
            .filter(|&r| {
                mine.iter()
                    .any(|&m| poses[m].distance(&poses[r]) < UNIT_WEDGED)
            })
            .collect()
    }

    /// A lone pilot whose helper was blocked by a body that will not step aside (the root,
    /// another pilot, an assembly) drives straight along its own heading, away from those
    /// bodies: it cannot turn in place, and across its axis it cannot move at all, so the
    /// sideways step the other robots in the way take would leave it where it is. Two pilots
    /// side by side in a crowd, the face one's helper had to dock to against the other (the
    /// root), stayed so for 15 minutes (a 36-robot mesh, 3 of 35 pairs).
    fn drive_walled_pilot(
        &mut self,
        pilot: usize,
        blockers: &[usize],
        poses: &[Pose],
        comp: &[usize],
        root: usize,
        tick: u64,
    ) {
        if self.kinds[pilot] != RobotKind::Pilot
            || comp_size(comp, comp[pilot]) != 1
            || pilot == root
            || !self.live[pilot]
            || tick < self.aside_until[pilot]
        {
            return;
        }
        let fixed: Vec<Vec2> = blockers
            .iter()
            .filter(|&&b| {
                b != pilot
                    && (b == root
                        || self.kinds[b] == RobotKind::Pilot
                        || comp_size(comp, comp[b]) > 1)
            })
            .map(|&b| poses[b].position())
            .collect();
        if fixed.is_empty() {
            return;
        }
        let from = fixed.iter().sum::<Vec2>() / fixed.len() as f64;
        let (at, h) = (poses[pilot].position(), poses[pilot].heading());
        let goal = step_away(at, h, from, self.settings.clear_distance);
        let until = tick + self.settings.clear_ticks;
        self.clearing[pilot] = Some(([goal.x, goal.y], until));
        self.aside_until[pilot] = until;
        self.waiting[pilot] = None;
    }

    /// Pairs leave C_exec: done, or given up (derailed, no progress, timed out) and re-planned.
    fn retire_pairs(&mut self, poses: &[Pose], comp: &[usize], root: usize, tick: u64) {
        self.watch_progress(poses, tick);
        let mut stopped = Vec::new();
        let timeout = self.settings.pair_timeout_ticks;
        let stall_ticks = self.settings.stall_ticks;
        for e in std::mem::take(&mut self.exec) {
            let (finished, derailed) = if e.helper.is_some() {
                // A helper is done once it holds its pilot, and derailed when either of them
                // coupled to something else.
                let held = comp[e.mover] == comp[e.anchor];
                let size = comp_size(comp, comp[e.mover]);
                (
                    held && size == 2,
                    !held && (size != 1 || comp_size(comp, comp[e.anchor]) != 1),
                )
            } else {
                // The mover coupled to something other than its partner on the way: docking
                // cannot finish this pair any more, and driving on would drag the new assembly
                // along.
                (
                    self.done[e.pair],
                    comp[e.mover] == comp[e.anchor]
                        || comp_size(comp, comp[e.mover]) != e.mover_size,
                )
            };
            let reason = if finished {
                None
            } else if derailed {
                Some("derailed")
            } else if tick.saturating_sub(e.best_tick) > stall_ticks {
                Some("no progress")
            } else if tick.saturating_sub(e.started_tick) > timeout {
                Some("timed out")
            } else {
                self.exec.push(e);
                continue;
            };
            self.busy[e.mover] = false;
            self.busy[e.anchor] = false;
            if let Some(reason) = reason {
                self.retries[e.pair] += 1;
                stopped.push((e, reason));
            }
        }
        // A mover that stalled now does not take over another stalled slot: two stalls of one
        // tick would swap their robots and swap them back.
        let stalled: Vec<usize> = stopped.iter().map(|(e, _)| e.mover).collect();
        for (e, reason) in stopped {
            let blockers = if reason == "no progress" && e.helper.is_none() {
                let target = self.target_of(&e, poses);
                let mut in_the_way = self.in_the_slot(&e, &target, poses, comp);
                in_the_way.extend(self.crowding_assembly(&e, poses, comp));
                in_the_way.sort_unstable();
                in_the_way.dedup();
                self.step_aside(&in_the_way, &target, poses, comp, root, tick);
                in_the_way
            } else {
                Vec::new()
            };
            let swapped_with = if reason == "derailed" {
                None
            } else {
                self.swap_in_another(e.mover, poses, comp, root, &stalled)
            };
            if swapped_with.is_none() && reason == "no progress" {
                self.yield_until[e.pair] = tick + stall_ticks;
            }
            if swapped_with.is_none() && reason != "derailed" {
                self.back_out_unit(&e, poses, comp, root, tick);
                self.requeue_lone(&e, poses, comp, tick);
            }
            // (A helper's slot handed to another robot leaves the pilot where it stands, with
            // no room to hold it by: it backs off all the same.)
            if reason == "no progress" {
                self.back_off_helper(&e, poses, comp, root, tick);
            }
            self.stalls.push(Stall {
                pair: e.pair,
                mover: e.mover,
                anchor: e.anchor,
                tick,
                reason,
                swapped_with,
                blockers,
                why: "",
            });
        }
    }

    /// A unit (a pilot and the non-pilot pushing it) whose dock into the goal stopped short
    /// backs straight out along its lane to [`UNIT_BACK_OUT`] from its goal pose before the
    /// pair starts again: close in, a pushed pair cannot take out a lateral error of a few
    /// centimetres (it turns about its pilot's stopped wheels), and restarting where it stood
    /// hunted there for the rest of the run (a 16-robot polyomino: eleven stalls of one pair,
    /// 8–10 cm from its slot).
    fn back_out_unit(&mut self, e: &Exec, poses: &[Pose], comp: &[usize], root: usize, tick: u64) {
        if e.helper.is_some() || self.idle_unit_carrier(e.mover, comp, root) != Some(e.mover) {
            return;
        }
        let target = self.target_of(e, poses);
        let mut out =
            target.position() - target.heading() * (f64::from(e.approach) * UNIT_BACK_OUT);
        // Stopped a third time with bodies close beside it, it drives straight along its
        // heading away from them instead: a pushed pair turns about a point ahead of it, and
        // wedged 10 cm beside a line, turned 2 rad from its way, one made no progress 31 times
        // to the end of a 64-robot run; another, 15 cm from its slot beside the end of a line,
        // stood still 38 times, its way back to its lane running into the line. (From the
        // first stop on, a 16-robot ring did not form and other runs were slower.)
        let (at, h) = (poses[e.mover].position(), poses[e.mover].heading());
        if self.retries[e.pair] >= UNIT_WEDGED_TRIES {
            let near: Vec<Vec2> = (0..poses.len())
                .filter(|&r| comp[r] != comp[e.mover])
                .map(|r| poses[r].position())
                .filter(|p| (p - at).norm() < UNIT_WEDGED)
                .collect();
            if !near.is_empty() {
                let from = near.iter().sum::<Vec2>() / near.len() as f64;
                out = step_away(at, h, from, self.settings.clear_distance);
            }
        }
        self.clearing[e.mover] = Some(([out.x, out.y], tick + UNIT_BACK_OUT_TICKS));
        self.waiting[e.mover] = None;
        self.blocked_until[e.pair] = self.blocked_until[e.pair].max(tick + UNIT_BACK_OUT_TICKS);
    }

    /// A lone robot whose dock stopped short, within [`REQUEUE_WITHIN`] of its goal pose, with
    /// no one to take its slot waits [`REQUEUE_TICKS`] before its pair starts again, so it
    /// queues in its lane meanwhile (next in line, it goes to its lane's queue point, aligned
    /// on its slot's axis): with no other pair executing, the pair restarted on the next tick
    /// where it stood, and a robot 2 cm off its axis 9 cm short of a slot in a notch (4 cm of
    /// clear room to turn in) hunted there to the end of the run (a 36-robot polyomino, its
    /// last pair).
    fn requeue_lone(&mut self, e: &Exec, poses: &[Pose], comp: &[usize], tick: u64) {
        let near = poses[e.mover].distance(&self.target_of(e, poses)) < REQUEUE_WITHIN;
        if e.helper.is_some() || comp_size(comp, comp[e.mover]) != 1 || !near {
            return;
        }
        self.blocked_until[e.pair] = self.blocked_until[e.pair].max(tick + REQUEUE_TICKS);
    }

    /// A helper whose dock to its lone pilot made no progress backs off [`HELPER_BACK_OFF`] out
    /// along its approach before the pair starts again, and the pilot drives away from the
    /// still bodies near it ([`Schedule::drive_walled_pilot`]): restarted where it stood, a
    /// helper 9 cm behind its pilot and 1.3 rad off its axis, with the end of the goal's line
    /// 13 cm from the pilot, turned there for the last 180 s of a 16-robot run.
    fn back_off_helper(
        &mut self,
        e: &Exec,
        poses: &[Pose],
        comp: &[usize],
        root: usize,
        tick: u64,
    ) {
        let Some(h) = e.helper.as_ref() else {
            return;
        };
        if comp_size(comp, comp[e.mover]) != 1 || comp_size(comp, comp[e.anchor]) != 1 {
            return;
        }
        let pilot = poses[e.anchor];
        let target = pilot.compose(&h.relative);
        let out = target.position() - pilot.position();
        let back = target.position() + out / out.norm().max(1e-9) * HELPER_BACK_OFF;
        self.clearing[e.mover] = Some(([back.x, back.y], tick + HELPER_BACK_OFF_TICKS));
        self.waiting[e.mover] = None;
        self.blocked_until[e.pair] = self.blocked_until[e.pair].max(tick + HELPER_BACK_OFF_TICKS);
        // Still bodies beside the pilot, or in the room its helper lines up in: an assembly
        // 20 cm behind a pilot whose back the helper was to hold left the helper no room to
        // line up, and it made no progress 32 times to the end of a 64-robot run.
        let near: Vec<usize> = (0..poses.len())
            .filter(|&r| r != e.anchor && r != e.mover)
            .filter(|&r| {
                let at = poses[r].position();
                (at - pilot.position()).norm() < HELPER_ROOM || (at - back).norm() < HELPER_ROOM
            })
            .collect();
        self.drive_walled_pilot(e.anchor, &near, poses, comp, root, tick);
    }

    /// `anchored[c]`: assembly `c` (a component index) holds the root, a pilot, or a robot
    /// without a live agent, none of which moves.
    fn anchored(&self, comp: &[usize], root: usize) -> Vec<bool> {
        let n = comp.len();
        (0..n)
            .map(|c| {
                (0..n).any(|r| {
                    comp[r] == c
                        && (r == root || self.kinds[r] == RobotKind::Pilot || !self.live[r])
                })
            })
            .collect()
    }

    /// Starts every pair that may start (Alg. 3: all pairs whose robots are free), in C_goal
    /// order; pairs that timed out go after the others, and a pair that would move a whole
    /// assembly only when no single robot can move.
    fn start_ready_pairs(&mut self, poses: &[Pose], comp: &[usize], root: usize, tick: u64) {
        let n = poses.len();
        // Start ready pairs in C_goal order; pairs that timed out go after the others, and a pair
        // that would move a whole assembly only when no single robot can move.
        let anchored = self.anchored(comp, root);
        let placed = self.placed_slots();
        let mut order: Vec<(usize, bool)> = (0..self.plan.pairs.len())
            .flat_map(|k| [(k, false), (k, true)])
            .collect();
        order.sort_by_key(|&(k, assembly)| (assembly, self.retries[k]));
        for (k, assembly_ok) in order {
            if self.exec.len() >= self.settings.max_parallel {
                break;
            }
            if self.done[k] || self.running(k) {
                continue;
            }
            if let Some(why) = self.not_yet(k, comp, tick) {
                self.refusal[k] = why;
                continue;
            }
            let (ra, rb) = self.pair_robots(k);
            // A unit's own pair, made wherever its lone pilot stands; once the pilot is in the
            // goal's assembly already (it started there, or coupled there), an ordinary dock.
            let unit = self.plan.unit_pair.get(k).copied().unwrap_or(false);
            if unit && !(comp[ra] == comp[root] || comp[rb] == comp[root]) {
                match self.unit_dock(k, comp, tick) {
                    Some(exec) => self.exec.push(exec),
                    None => self.refusal[k] = "no contact for the unit's dock",
                }
                continue;
            }
            if self.settings.grow_from_root && !anchored[comp[ra]] && !anchored[comp[rb]] {
                self.refusal[k] = "neither side is anchored";
                continue;
            }
            // The side holding the root never moves (the goal grows around it); otherwise the
            // side that can.
            let chosen = if comp[ra] == comp[root] {
                Some((rb, ra))
            } else if comp[rb] == comp[root] {
                Some((ra, rb))
            } else {
                self.choose_mover(ra, rb, comp)
            };
            let Some((mover, anchor)) = chosen else {
                self.refusal[k] = "neither side may move";
                continue;
            };
            // An assembly is a still anchor (of any number of pairs) or the mover of exactly
            // one: a mover's side may be in no other pair, an anchor's side may not be moving.
            let in_use = |c: usize, movers: bool, anchors: bool| {
                self.exec
                    .iter()
                    .any(|e| (movers && comp[e.mover] == c) || (anchors && comp[e.anchor] == c))
            };
            if in_use(comp[mover], true, true) || in_use(comp[anchor], true, false) {
                self.refusal[k] = "an assembly of it is in another pair";
                continue;
            }
            if self.kinds[mover] == RobotKind::Pilot && comp_size(comp, comp[mover]) == 1 {
                match self.helper_for(k, mover, poses, comp, &placed, tick) {
                    Some(exec) => self.exec.push(exec),
                    None => self.refusal[k] = "no free non-pilot to carry its pilot",
                }
                continue;
            }
            if !assembly_ok && comp_size(comp, comp[mover]) > 1 {
                self.refusal[k] = "its mover is an assembly";
                continue;
            }
            // A pilot is carried: the non-pilot holding it leads (it pushes, the pilot's wheels
            // stand still).
            let mover = self.carrier_of(mover, comp).unwrap_or(mover);
            // Nor does a pilot lead a larger assembly: its dead band and turning radius allow no
            // fine alignment (§VII-B), and the eq. 6 QP then moves the assembly otherwise than its
            // û, which the contact guard rolled out (a pilot-led assembly ground against a
            // waiting robot 515 times in one 64-robot run). The pair waits for a re-plan.
            if self.kinds[mover] == RobotKind::Pilot {
                self.refusal[k] = "a pilot would lead its mover";
                continue;
            }
            // A tug pushes its pilot in by the pilot's lane, from the side it holds it on.
            let tugging = self.tugs[mover];
            let (lane, only) = match tugging {
                Some((pilot, rel)) => (
                    self.plan.slot_of[pilot],
                    Some(if rel.x < 0.0 { 1 } else { -1 }),
                ),
                None => (self.plan.slot_of[mover], None),
            };
            let Some(approach) = self.choose_lane(lane, &placed, only) else {
                self.refusal[k] = "no lane into its slot is open";
                continue;
            };
            self.clearing[mover] = None;
            self.waiting[mover] = None;
            self.exec.push(Exec {
                pair: k,
                mover,
                anchor,
                started_tick: tick,
                mover_size: comp_size(comp, comp[mover]),
                best_error: f64::INFINITY,
                best_tick: tick,
                approach,
                helper: None,
                tugging,
            });
        }
        // Alg. 3's busy: the robots of the pairs in C_exec (an anchor may serve several).
        self.busy = vec![false; n];
        for e in &self.exec {
            self.busy[e.mover] = true;
            self.busy[e.anchor] = true;
        }
    }

    /// Why pair `k` (not done, not running) may not start this tick whoever would move: held
    /// after a block or a stall, its two robots one assembly already, one of them letting go of
    /// another, or the build order's earlier pairs (those whose lanes its slot would obstruct)
    /// not done.
    fn not_yet(&self, k: usize, comp: &[usize], tick: u64) -> Option<&'static str> {
        let (ra, rb) = self.pair_robots(k);
        if tick < self.blocked_until[k] || (tick < self.yield_until[k] && !self.exec.is_empty()) {
            Some("held after a block or stall")
        } else if comp[ra] == comp[rb] {
            Some("its robots are one assembly already")
        } else if self.releasing[ra].is_some() || self.releasing[rb].is_some() {
            Some("a robot of it is letting go of another")
        } else if self.tugs[ra].is_some() || self.tugs[rb].is_some() {
            Some("a robot of it is pushing a pilot in")
        } else if !self.order_allows(k) {
            Some("earlier pairs of the build order are not done")
        } else {
            None
        }
    }

    /// Whether the build order lets pair `k` start: the pairs whose lanes its slot would
    /// obstruct are done.
    fn order_allows(&self, k: usize) -> bool {
        self.waits_for(k).iter().all(|&j| self.done[j])
    }

    /// The pairs pair `k` waits for: its `after`, and where a unit's slots stand in for one
    /// another there, the unit's other pair too. The build order keeps a unit's constraints on
    /// the pair that docks the unit into the goal, the one that waits for the unit's own pair;
    /// where the unit's first slot is placed already (two pilots that start coupled side by
    /// side), the unit's own pair docks into the goal itself, and it went unconstrained: a
    /// 2 × 4 mesh filled the slot behind the pilot's partner's slot while that pair was being
    /// re-planned, and walled it in.
    fn waits_for(&self, k: usize) -> Vec<usize> {
        let mut pairs = self.plan.after[k].clone();
        let own = self.plan.unit_pair.get(k).copied().unwrap_or(false);
        let into_goal = self.pair_of_slot[self.plan.pairs[k].slot_a];
        if let Some(j) = into_goal.filter(|&j| own && self.done[j]) {
            pairs.extend(self.plan.after[j].iter().filter(|&&i| i != k));
        }
        let units: Vec<usize> = pairs.iter().filter_map(|&j| self.unit_of(j)).collect();
        pairs.extend(units.into_iter().filter(|&u| u != k));
        pairs
    }

    /// The own pair of the unit whose first slot pair `j` places, if it places one.
    fn unit_of(&self, j: usize) -> Option<usize> {
        let partner = self.unit_partner[self.plan.pairs[j].slot_b]?;
        let u = self.pair_of_slot[partner]?;
        (u != j && self.plan.unit_pair.get(u).copied().unwrap_or(false)).then_some(u)
    }

    /// The progress guarantee's last line: while pairs remain and none has executed for
    /// `stall_ticks`, an `idle` stall names the first pair the build order allows and why it
    /// could not start (a swarm that stood still for minutes used to end with no reason at
    /// all: two robots letting go of each other again and again kept every pair after theirs
    /// waiting). Reported once per `stall_ticks` of standing still.
    fn watch_idle(&mut self, tick: u64) {
        if !self.exec.is_empty() || self.done.iter().all(|&d| d) {
            self.active_tick = tick;
            return;
        }
        if tick.saturating_sub(self.active_tick) <= self.settings.stall_ticks {
            return;
        }
        self.active_tick = tick;
        // (`Plan::after` is acyclic, so some pair not done has every pair it waits for done.)
        let Some(k) = (0..self.plan.pairs.len()).find(|&k| !self.done[k] && self.order_allows(k))
        else {
            return;
        };
        let (ra, rb) = self.pair_robots(k);
        let blockers = (0..self.releasing.len())
            .filter(|&r| self.releasing[r].is_some())
            .collect();
        self.stalls.push(Stall {
            pair: k,
            mover: ra,
            anchor: rb,
            tick,
            reason: "idle",
            swapped_with: None,
            blockers,
            why: self.refusal[k],
        });
    }

    /// This tick's tasks and assemblies (and C_conn).
    fn directive(&self, comp: &[usize], conn: Vec<ConnPair>) -> Directive {
        let n = comp.len();
        // Tasks.
        let mut groups: Vec<Vec<usize>> = Vec::new();
        let mut group_of_comp = vec![usize::MAX; n];
        let mut assembly_of = vec![None; n];
        for r in 0..n {
            if comp_size(comp, comp[r]) >= 2 {
                if group_of_comp[comp[r]] == usize::MAX {
                    group_of_comp[comp[r]] = groups.len();
                    groups.push(Vec::new());
                }
                groups[group_of_comp[comp[r]]].push(r);
                assembly_of[r] = Some(group_of_comp[comp[r]]);
            }
        }
        let mut tasks: Vec<Task> = (0..n)
            .map(|r| match (assembly_of[r], self.clearing[r]) {
                (Some(_), _) => Task::Hold,
                (None, Some((goal, _))) if !self.busy[r] => match self.waiting[r] {
                    Some(Waiting::Queued { heading, approach }) => Task::Wait {
                        goal,
                        heading,
                        approach,
                    },
                    _ => Task::Clear { goal },
                },
                (None, _) => Task::Idle,
            })
            .collect();
        // A unit moving out of the way: its non-pilot leads, its pilot follows. (Only a unit's:
        // a robot sent aside while free may have coupled since.)
        let root = self.root_robot();
        for (r, c) in self.clearing.iter().enumerate() {
            if let (Some((goal, _)), Some(g)) = (c, assembly_of[r])
                && self.idle_unit_carrier(r, comp, root) == Some(r)
            {
                tasks[r] = Task::Clear { goal: *goal };
                for &m in groups[g].iter().filter(|&&m| m != r) {
                    tasks[m] = Task::Follow { leader: r };
                }
            }
        }
        for e in &self.exec {
            if let Some(h) = e.helper {
                tasks[e.mover] = Task::Dock {
                    pair: e.pair,
                    partner: e.anchor,
                    my_point: h.point,
                    partner_point: h.pilot_point,
                    relative: h.relative,
                    approach: 0,
                };
                continue;
            }
            let p = self.plan.pairs[e.pair];
            let (ra, _) = self.pair_robots(e.pair);
            // The mover leads its assembly: its goal pose relative to the anchor's robot. (A
            // carrier or a tug leads its pilot; the pair's own points share their sides'
            // normals.)
            let (mover_point, anchor_point) = if comp[e.mover] == comp[ra] {
                (p.point_a, p.point_b)
            } else {
                (p.point_b, p.point_a)
            };
            let relative = self.relative_to_anchor(e);
            tasks[e.mover] = Task::Dock {
                pair: e.pair,
                partner: e.anchor,
                my_point: mover_point,
                partner_point: anchor_point,
                relative,
                approach: e.approach,
            };
            if let Some(g) = assembly_of[e.mover] {
                for &m in &groups[g] {
                    if m != e.mover {
                        tasks[m] = Task::Follow { leader: e.mover };
                    }
                }
            }
        }
        Directive {
            tasks,
            assemblies: groups,
            assembly_of,
            conn,
        }
    }

    /// The lane a mover into `slot` arrives by (with its unit's other slot, if any): one no
    /// placed slot obstructs, whose strip overlaps no executing mover's, the build order's own
    /// lane first. `None`: none now.
    fn choose_lane(&self, slot: usize, placed: &[bool], only: Option<i8>) -> Option<i8> {
        let half_body = self.body.side / 2.0;
        let half_w = half_body + self.settings.lane_margin;
        let strips = |s: usize, a: i8| -> Vec<Vec<puzzle_shared::Vec2>> {
            self.cells_of(s, placed)
                .into_iter()
                .map(|c| lane_strip(&self.goal.poses[c], a, self.lane_reach, half_body, half_w))
                .collect()
        };
        let busy: Vec<Vec<puzzle_shared::Vec2>> = self
            .exec
            .iter()
            .filter(|e| e.helper.is_none())
            .flat_map(|e| strips(self.lane_slot(e), e.approach))
            .collect();
        let planned = self.plan.approach.get(slot).copied().unwrap_or(1);
        let planned = if planned == 0 { 1 } else { planned };
        let cells = self.cells_of(slot, placed);
        [planned, -planned]
            .into_iter()
            .filter(|&a| only.is_none_or(|o| o == a))
            .find(|&a| {
                let k = usize::from(a < 0);
                let free = cells.iter().all(|&c| {
                    self.plan
                        .lanes
                        .get(c)
                        .is_none_or(|l| l[k].iter().all(|&t| !placed[t] || cells.contains(&t)))
                });
                free && strips(slot, a).iter().all(|mine| {
                    busy.iter().all(|b| {
                        puzzle_shared::geometry::penetration(mine, b).is_none_or(|d| d <= 1e-9)
                    })
                })
            })
    }

    /// A helper for the lone pilot `pilot` whose pair `k` is due: the free non-pilot of a
    /// neighbouring slot not placed yet, nearest the pilot, docking to it where it stands.
    fn helper_for(
        &self,
        k: usize,
        pilot: usize,
        poses: &[Pose],
        comp: &[usize],
        placed: &[bool],
        tick: u64,
    ) -> Option<Exec> {
        let p = self.plan.slot_of[pilot];
        let approach = f64::from(self.plan.approach.get(p).copied().unwrap_or(1));
        let helper = (0..self.goal.len())
            .filter(|&t| t != p && !placed[t])
            // Placed together with the pilot, the helper's slot must be one the build order
            // allows right after the pilot's.
            .filter(|&t| self.may_follow(t, k))
            // In line with the pilot, it must trail it along the pilot's lane: leading, it would
            // sweep through the pilot's slot past the neighbour the pilot docks to and catch on
            // it (a 36-robot mesh: a helper behind a pilot arriving in reverse beside the root
            // was held off by the root for the whole run, 2 of 35 pairs).
            .filter(|&t| self.goal.poses[p].relative(&self.goal.poses[t]).x * approach <= 0.0)
            .filter_map(|t| {
                let c = *self.goal.contacts_between(&self.body, t, p).first()?;
                let r = self.plan.robot_of[t];
                self.free_to_carry(r, comp).then_some((r, c))
            })
            .min_by(|a, b| {
                poses[a.0]
                    .distance(&poses[pilot])
                    .total_cmp(&poses[b.0].distance(&poses[pilot]))
            });
        // Beside the pilot, a helper cannot steer the two (pushed from its side, the pilot's
        // stopped wheels turn the pair toward it whatever the helper does): a tug pushes it in
        // from behind or in front instead, where one is free.
        let beside = |c: &puzzle_shared::goal::GoalContact| {
            let q = self.goal.poses[p].relative(&self.goal.poses[c.a]);
            q.y.abs() >= 0.25 * q.x.abs()
        };
        match helper {
            Some((r, c)) if !beside(&c) => {
                Some(self.dock_to_pilot(k, r, pilot, self.held_by(&c), tick))
            }
            side => self
                .tug_for(k, pilot, poses, comp, placed, tick)
                .or_else(|| {
                    side.map(|(r, c)| self.dock_to_pilot(k, r, pilot, self.held_by(&c), tick))
                }),
        }
    }

    /// Whether slot `t` may be placed together with the pilot of pair `k`: every pair the build
    /// order has `t`'s wait for is done, but `k`.
    fn may_follow(&self, t: usize, k: usize) -> bool {
        self.pair_of_slot[t]
            .is_some_and(|j| self.waits_for(j).iter().all(|&i| i == k || self.done[i]))
    }

    /// A tug for the lone `pilot` of pair `k`: the free non-pilot nearest the pilot's back (its
    /// lane is behind it: it arrives driving forward) or front, whose own slot is not placed
    /// yet, docking to it there. Once the pilot is in, the tug's coupling is none of the goal's
    /// and it lets go (`release_misplaced`).
    fn tug_for(
        &self,
        k: usize,
        pilot: usize,
        poses: &[Pose],
        comp: &[usize],
        placed: &[bool],
        tick: u64,
    ) -> Option<Exec> {
        let ps = self.plan.slot_of[pilot];
        let ahead = if self.plan.approach.get(ps).copied().unwrap_or(1) < 0 {
            1.0
        } else {
            -1.0
        };
        let rel = Pose::new(ahead * self.body.side, 0.0, 0.0);
        let (point, pilot_point, _) = *puzzle_shared::goal::coincident_points(
            &self.body,
            &rel,
            &Pose::new(0.0, 0.0, 0.0),
            puzzle_shared::goal::COINCIDENT_TOL,
        )
        .first()?;
        let at = poses[pilot].compose(&rel);
        // A robot whose own slot lies at that face would, pushing the pilot in, place its own
        // slot with it: only where the build order lets its pair follow the pilot's (as for a
        // helper). Otherwise its slot comes in ahead of the order, and a slot the order keeps
        // for later between two side neighbours is then entered through a gap one body wide.
        let own_slot_early = |r: usize| {
            let s = self.plan.slot_of[r];
            let q = self.goal.poses[ps].relative(&self.goal.poses[s]);
            let at_face = (q.position() - rel.position()).norm() < 0.01
                && puzzle_shared::wrap_angle(q.theta).abs() < 0.1;
            at_face && !self.may_follow(s, k)
        };
        let tug = (0..comp.len())
            .filter(|&r| {
                let unplaced = |&s: &usize| s < placed.len() && !placed[s];
                self.free_to_carry(r, comp)
                    && self.releasing[r].is_none()
                    && self.plan.slot_of.get(r).is_some_and(unplaced)
                    && !own_slot_early(r)
            })
            .min_by(|&a, &b| poses[a].distance(&at).total_cmp(&poses[b].distance(&at)))?;
        let helper = Helper {
            point,
            pilot_point,
            relative: rel,
        };
        Some(self.dock_to_pilot(k, tug, pilot, helper, tick))
    }

    /// Whether robot `r` may go and hold a lone pilot: a live non-pilot of the goal, alone and in
    /// no pair now.
    fn free_to_carry(&self, r: usize, comp: &[usize]) -> bool {
        self.kinds[r] == RobotKind::NonPilot && self.alone_and_idle(r, comp)
    }

    /// Whether robot `r` is live, in the executed goal, alone and in no pair now.
    fn alone_and_idle(&self, r: usize, comp: &[usize]) -> bool {
        self.live[r]
            && self.in_goal[r]
            && comp_size(comp, comp[r]) == 1
            && !self.exec.iter().any(|e| e.mover == r || e.anchor == r)
    }

    /// How a helper holds its pilot by the goal contact `c` between their slots (`c.a` the
    /// helper's, `c.b` the pilot's): as the goal has the two.
    fn held_by(&self, c: &puzzle_shared::goal::GoalContact) -> Helper {
        Helper {
            point: c.point_a,
            pilot_point: c.point_b,
            relative: self.goal.poses[c.b].relative(&self.goal.poses[c.a]),
        }
    }

    /// Robot `mover` docking to the lone `pilot` where it stands (pair `k` of the plan), to hold
    /// it as `helper` says.
    fn dock_to_pilot(
        &self,
        k: usize,
        mover: usize,
        pilot: usize,
        helper: Helper,
        tick: u64,
    ) -> Exec {
        Exec {
            pair: k,
            mover,
            anchor: pilot,
            started_tick: tick,
            mover_size: 1,
            best_error: f64::INFINITY,
            best_tick: tick,
            approach: 0,
            tugging: None,
            helper: Some(helper),
        }
    }

    fn index_pairs(&mut self) {
        self.pair_of_slot = vec![None; self.goal.len()];
        self.unit_partner = vec![None; self.goal.len()];
        for (k, p) in self.plan.pairs.iter().enumerate() {
            self.pair_of_slot[p.slot_b] = Some(k);
            if self.plan.unit_pair.get(k).copied().unwrap_or(false) {
                self.unit_partner[p.slot_a] = Some(p.slot_b);
                self.unit_partner[p.slot_b] = Some(p.slot_a);
            }
        }
    }

    /// The non-pilot that carries pilot `r`: the other member of its two-robot assembly, or in
    /// a larger one the non-pilot nearest it (in its goal slots: the assembly's robots stand in
    /// the goal's shape). Leading with the pilot is never done (see `start_ready_pairs`), and
    /// an assembly of three with its pilot at the pair's slot used to wait for a re-plan that
    /// never came (a 16-robot line stood still for 230 s).
    fn carrier_of(&self, r: usize, comp: &[usize]) -> Option<usize> {
        if self.kinds[r] != RobotKind::Pilot || comp_size(comp, comp[r]) < 2 {
            return None;
        }
        // (A robot the executed plan leaves out has no slot: it counts as farthest.)
        let at = |o: usize| {
            let slot = self
                .plan
                .slot_of
                .get(o)
                .and_then(|&s| self.goal.poses.get(s));
            slot.map(Pose::position)
        };
        let from = at(r)?;
        let far = |o: usize| at(o).map_or(f64::INFINITY, |p| (p - from).norm());
        (0..comp.len())
            .filter(|&o| o != r && comp[o] == comp[r] && self.kinds[o] == RobotKind::NonPilot)
            .min_by(|&a, &b| far(a).total_cmp(&far(b)))
    }

    /// The non-pilot of the idle unit robot `r` belongs to: a two-robot assembly of a pilot and
    /// the non-pilot holding it, off the root's assembly, both live, neither in a pair now.
    fn idle_unit_carrier(&self, r: usize, comp: &[usize], root: usize) -> Option<usize> {
        if comp[r] == comp[root] || comp_size(comp, comp[r]) != 2 {
            return None;
        }
        let members: Vec<usize> = (0..comp.len()).filter(|&m| comp[m] == comp[r]).collect();
        let idle = members
            .iter()
            .all(|&m| self.live[m] && !self.exec.iter().any(|e| e.mover == m || e.anchor == m));
        let pilot = members.iter().any(|&m| self.kinds[m] == RobotKind::Pilot);
        let carrier = members
            .iter()
            .copied()
            .find(|&m| self.kinds[m] == RobotKind::NonPilot);
        carrier.filter(|_| idle && pilot)
    }

    /// The slots that arrive together with slot `s`: itself, and its unit's other slot unless
    /// that is in the goal already (a pilot that started where its slot is: its partner then
    /// docks alone, and the pilot's lane, walled by then, is none of its business).
    fn cells_of(&self, s: usize, placed: &[bool]) -> Vec<usize> {
        std::iter::once(s)
            .chain(
                self.unit_partner
                    .get(s)
                    .copied()
                    .flatten()
                    .filter(|&t| !placed[t]),
            )
            .collect()
    }

    /// The pair inside a unit (`k`): the non-pilot docks to its lone pilot where the pilot
    /// stands, as soon as both are free (they then wait as one for the unit's pair into the goal).
    fn unit_dock(&self, k: usize, comp: &[usize], tick: u64) -> Option<Exec> {
        let (ra, rb) = self.pair_robots(k);
        let (pilot, carrier) = if self.kinds[ra] == RobotKind::Pilot {
            (ra, rb)
        } else {
            (rb, ra)
        };
        if !self.free_to_carry(carrier, comp) || !self.alone_and_idle(pilot, comp) {
            return None;
        }
        let (ps, cs) = (self.plan.slot_of[pilot], self.plan.slot_of[carrier]);
        let c = *self.goal.contacts_between(&self.body, cs, ps).first()?;
        Some(self.dock_to_pilot(k, carrier, pilot, self.held_by(&c), tick))
    }

    /// Robots of the root's assembly coupled where the goal has no contact (a mover that
    /// brushed a placed robot's knob on its way in, a robot pushed into the wrong one): while
    /// they hold on, their own pair can never be made (its two robots are one assembly already)
    /// and every pair after it waits for good. A robot not placed yet lets go and backs away
    /// from the robot it caught; placed robots and the assemblies of movers (a unit's pilot
    /// touching on the way in) are left be. [`Schedule::strays`] lists every robot letting go
    /// until it has parted.
    fn release_misplaced(
        &mut self,
        poses: &[Pose],
        conn: &[ConnPair],
        comp: &[usize],
        root: usize,
        tick: u64,
    ) {
        let placed = self.placed_slots();
        let slot = |r: usize| {
            self.plan
                .slot_of
                .get(r)
                .copied()
                .filter(|&s| s < placed.len())
        };
        let mut caught = Vec::new();
        for c in conn {
            if comp[c.a] != comp[root] {
                continue;
            }
            let in_goal = match (slot(c.a), slot(c.b)) {
                (Some(sa), Some(sb)) => {
                    self.goal_contacts.contains(&(sa, c.point_a, sb, c.point_b))
                }
                _ => false,
            };
            if in_goal {
                continue;
            }
            for (r, other) in [(c.a, c.b), (c.b, c.a)] {
                let free = r != root
                    && self.live[r]
                    && slot(r).is_none_or(|s| !placed[s])
                    && !self.exec.iter().any(|e| comp[e.mover] == comp[r]);
                if free && self.releasing[r].is_none() {
                    caught.push((r, other));
                }
            }
        }
        for (r, other) in caught {
            self.releasing[r] = Some((other, tick + self.settings.clear_ticks));
            let back = self.back_off_goal(poses, r, other);
            self.clearing[r] = Some((back, tick + self.settings.clear_ticks));
        }
    }

    /// The robots of a stray assembly (see [`Schedule::strays`]) let go of each other and back
    /// apart, as misplaced robots do: released where they stood, two robots flush against each
    /// other latched again on the next step and stood so for good, in the way of a pilot's
    /// helper (a 16-robot polyomino: blocked for 250 s).
    fn release_strays(&mut self, poses: &[Pose], comp: &[usize], root: usize, tick: u64) {
        let n = comp.len();
        let anchored = self.anchored(comp, root);
        let executing: Vec<bool> = (0..n)
            .map(|c| {
                self.exec
                    .iter()
                    .any(|e| comp[e.mover] == c || comp[e.anchor] == c)
            })
            .collect();
        for r in 0..n {
            if anchored[comp[r]]
                || executing[comp[r]]
                || comp_size(comp, comp[r]) < 2
                || self.releasing[r].is_some()
            {
                continue;
            }
            let other = (0..n)
                .filter(|&o| o != r && comp[o] == comp[r])
                .min_by(|&a, &b| {
                    poses[a]
                        .distance(&poses[r])
                        .total_cmp(&poses[b].distance(&poses[r]))
                })
                .expect("an assembly of two or more");
            self.releasing[r] = Some((other, tick + self.settings.clear_ticks));
            let back = self.back_off_goal(poses, r, other);
            self.clearing[r] = Some((back, tick + self.settings.clear_ticks));
            self.waiting[r] = None;
        }
    }

    /// Where robot `r`, letting go of `other`, backs off to: a body length straight along its
    /// own heading, forward or in reverse, whichever leads away from `other`. A lone robot
    /// drives along its heading without turning; told to back away sideways (two robots
    /// latched flush side by side), it had to turn on the spot against its neighbour, which
    /// the contact guard forbids, and two released robots of a 144-cell polyomino stood so,
    /// released again and again, for 670 s. Side by side, neither direction leads away: the
    /// two slide past each other, the lower index forward along its heading and the other
    /// the opposite way in the world (whatever its own heading is, so antiparallel
    /// neighbours do not drive off together).
    fn back_off_goal(&self, poses: &[Pose], r: usize, other: usize) -> [f64; 2] {
        let (me, them) = (&poses[r], &poses[other]);
        let h = me.heading();
        let along = h.dot(&away_from(me, them));
        // Side by side, the lower index leads forward; the other goes against the leader's
        // heading (forward where the two headings are crosswise).
        let against_leader = -h.dot(&them.heading());
        let sign = if along.abs() >= SIDE_BY_SIDE {
            along.signum()
        } else if r < other || against_leader.abs() < SIDE_BY_SIDE {
            1.0
        } else {
            against_leader.signum()
        };
        let back = me.position() + h * (sign * self.body.side);
        [back.x, back.y]
    }

    /// Leaves the couplings of robots that are letting go out of C_conn until they are clear of
    /// the robot they held (a body length and a little apart) or their back-off is over.
    fn part(&mut self, poses: &[Pose], conn: &mut Vec<ConnPair>, tick: u64) {
        for r in 0..self.releasing.len() {
            // Apart, or out of time (backing off can end beside it again, in a slot next to it).
            let parted = |(o, until): (usize, u64)| {
                tick >= until || poses[r].distance(&poses[o]) > self.body.side + 0.02
            };
            if self.releasing[r].is_some_and(parted) {
                self.releasing[r] = None;
            }
        }
        conn.retain(|c| self.releasing[c.a].is_none() && self.releasing[c.b].is_none());
    }

    /// Slots placed now: the root's and those of done pairs.
    fn placed_slots(&self) -> Vec<bool> {
        let mut placed = vec![false; self.goal.len()];
        placed[self.plan.root_slot] = true;
        let unit = |k: usize| self.plan.unit_pair.get(k).copied().unwrap_or(false);
        for (k, (p, d)) in self.plan.pairs.iter().zip(&self.done).enumerate() {
            if *d && !unit(k) {
                placed[p.slot_a] = true;
                placed[p.slot_b] = true;
            }
        }
        // A unit is in the goal once its first slot is (its pair into the goal is done).
        for (k, (p, d)) in self.plan.pairs.iter().zip(&self.done).enumerate() {
            if *d && unit(k) && placed[p.slot_a] {
                placed[p.slot_b] = true;
            }
        }
        placed
    }

    /// Where a pair's mover is headed: its slot's pose relative to its partner's, on the partner.
    fn target_of(&self, e: &Exec, poses: &[Pose]) -> Pose {
        if let Some(h) = e.helper {
            return poses[e.anchor].compose(&h.relative);
        }
        poses[e.anchor].compose(&self.relative_to_anchor(e))
    }

    /// A pair's mover's goal pose relative to its anchor's: from their slots, or for a tug
    /// from its pilot's slot and how it holds the pilot.
    fn relative_to_anchor(&self, e: &Exec) -> Pose {
        let anchor = &self.goal.poses[self.plan.slot_of[e.anchor]];
        match e.tugging {
            Some((pilot, rel)) => anchor
                .relative(&self.goal.poses[self.plan.slot_of[pilot]])
                .compose(&rel),
            None => anchor.relative(&self.goal.poses[self.plan.slot_of[e.mover]]),
        }
    }

    /// The slot whose lane a pair's mover arrives by: its own, or a tug's pilot's.
    fn lane_slot(&self, e: &Exec) -> usize {
        let r = e.tugging.map_or(e.mover, |(pilot, _)| pilot);
        self.plan.slot_of[r]
    }

    /// [`Schedule::tugs`] from the tick's assemblies: every non-pilot off the root's assembly
    /// that holds a lone pilot (an assembly of the two) more than a centimetre from where its
    /// goal slot lies from the pilot's.
    fn find_tugs(&self, poses: &[Pose], comp: &[usize], root: usize) -> Vec<Option<(usize, Pose)>> {
        let n = comp.len();
        (0..n)
            .map(|r| {
                if self.kinds[r] != RobotKind::NonPilot
                    || comp[r] == comp[root]
                    || comp_size(comp, comp[r]) != 2
                {
                    return None;
                }
                let p = (0..n).find(|&o| o != r && comp[o] == comp[r])?;
                if self.kinds[p] != RobotKind::Pilot {
                    return None;
                }
                let rel = poses[p].relative(&poses[r]);
                let slot = |x: usize| {
                    self.plan
                        .slot_of
                        .get(x)
                        .and_then(|&s| self.goal.poses.get(s))
                };
                let goal_rel = slot(p)?.relative(slot(r)?);
                ((rel.position() - goal_rel.position()).norm() > 0.01).then_some((p, rel))
            })
            .collect()
    }

    /// The progress watchdog: each mover's distance to its goal pose (relative to its partner).
    fn watch_progress(&mut self, poses: &[Pose], tick: u64) {
        let targets: Vec<Pose> = self.exec.iter().map(|e| self.target_of(e, poses)).collect();
        for (e, target) in self.exec.iter_mut().zip(targets) {
            let error = poses[e.mover].distance(&target)
                + 0.05 * puzzle_shared::wrap_angle(poses[e.mover].theta - target.theta).abs();
            if error < e.best_error - 0.005 {
                e.best_error = error;
                e.best_tick = tick;
            }
        }
    }

    /// Re-plans a stalled mover's slot: a free robot of the same kind whose own slot is not
    /// placed yet, nearest the stalled slot, takes it over (and the stalled robot takes that
    /// robot's slot, which comes later); none of `stalled`. Returns the robot swapped in.
    fn swap_in_another(
        &mut self,
        mover: usize,
        poses: &[Pose],
        comp: &[usize],
        root: usize,
        stalled: &[usize],
    ) -> Option<usize> {
        if comp_size(comp, comp[mover]) != 1 {
            return None;
        }
        let slot = self.plan.slot_of[mover];
        let root_slot = self.plan.slot_of[root];
        let target = poses[root]
            .compose(&self.goal.poses[root_slot].inverse())
            .compose(&self.goal.poses[slot]);
        let placed = self.placed_slots();
        let other = (0..poses.len())
            .filter(|&r| {
                r != mover
                    && r != root
                    && !stalled.contains(&r)
                    && self.live[r]
                    && !self.busy[r]
                    && self.in_goal[r]
                    && self.kinds[r] == self.kinds[mover]
                    && comp_size(comp, comp[r]) == 1
                    && !placed[self.plan.slot_of[r]]
            })
            .min_by(|&a, &b| {
                poses[a]
                    .distance(&target)
                    .total_cmp(&poses[b].distance(&target))
            })?;
        self.swap_slots(mover, other);
        Some(other)
    }

    /// Where robot `r`, next in line, waits in its own lane's queue: on its slot's heading axis,
    /// on the side its lane arrives from, the point nearest its slot (from `queue_from` out to
    /// `far`, metres from the slot) that every other body and the rest of every executing
    /// mover's way (to its corridor's entry, then along the axis to its goal pose) leave a body
    /// and a half clear. So it follows the mover ahead of it up the lane (a line's end, a ring's
    /// chain) and starts its own dock at its corridor's entry instead of from past the
    /// footprint's edge: most of a dock was that trip (a 36-robot line: 0.3–1 m, 5–16 s of
    /// each 8–19 s dock). `None`: no such point (the mover ahead is still out there, or bodies
    /// stand in the lane).
    fn queue_point(
        &self,
        r: usize,
        frame: &Pose,
        far: f64,
        poses: &[Pose],
        claimed: &[puzzle_shared::Vec2],
    ) -> Option<Pose> {
        let from = self.settings.queue_from;
        let slot = self.plan.slot_of[r];
        // A unit's robots dock to their pilot wherever it stands first: their way starts there.
        let unit = self.unit_partner.get(slot).is_some_and(Option::is_some);
        if from <= 0.0 || far <= from || self.kinds[r] != RobotKind::NonPilot || unit {
            return None;
        }
        let approach = f64::from(self.plan.approach.get(slot).copied().unwrap_or(1));
        let g = frame.compose(&self.goal.poses[slot]);
        let clear = 1.5 * self.body.side;
        // The rest of each executing mover's way (and of each blocked one's, held): to its
        // corridor's entry, then along its axis (the entry is about 0.15 m out: the dock law's
        // shortest staging plus its run-up), and how far to keep from it: an assembly (a pushed
        // pilot) swings wide as it turns.
        let ways: Vec<([puzzle_shared::Vec2; 3], f64)> = self
            .exec
            .iter()
            .chain(self.held_ways.iter().map(|(e, _)| e))
            .filter(|e| e.mover != r)
            .map(|e| {
                let t = self.target_of(e, poses);
                let entry = t.position() - t.heading() * (f64::from(e.approach) * 0.15);
                let wide = if e.mover_size > 1 {
                    ASSEMBLY_BERTH
                } else {
                    0.0
                };
                (
                    [poses[e.mover].position(), entry, t.position()],
                    clear + wide,
                )
            })
            .collect();
        let open = |p: puzzle_shared::Vec2| {
            let bodies = poses
                .iter()
                .enumerate()
                .all(|(o, q)| o == r || (q.position() - p).norm() >= clear);
            bodies
                && claimed.iter().all(|c| (c - p).norm() >= clear)
                && ways.iter().all(|(w, clear)| {
                    point_segment_distance(p, w[0], w[1]) >= *clear
                        && point_segment_distance(p, w[1], w[2]) >= *clear
                })
        };
        let steps = ((far - from) / 0.01).floor() as usize;
        (0..=steps)
            .map(|i| g.position() - g.heading() * (approach * (from + 0.01 * i as f64)))
            .find(|&p| open(p))
            .map(|p| Pose::new(p.x, p.y, g.theta))
    }

    /// Where robot `r` waits for its pair when it is next in line (every pair it waits for done
    /// or running), unless it can queue in its lane: its slot's lane entry, `stage_out` beyond
    /// the footprint along the planned lane, and how far that is from its slot.
    fn waiting_point(
        &self,
        r: usize,
        frame: &Pose,
        bounds: ([f64; 2], [f64; 2]),
    ) -> (puzzle_shared::Vec2, f64) {
        let slot = self.plan.slot_of[r];
        let approach = f64::from(self.plan.approach.get(slot).copied().unwrap_or(1));
        let g = self.goal.poses[slot];
        // Along the slot's heading axis to just past the footprint (which, in the goal's frame,
        // spans `bounds`); for a slot turned in the goal, a fixed distance out.
        let local = if g.theta.sin().abs() < 1e-6 && g.theta.cos() > 0.0 {
            let (lo, hi) = bounds;
            let x = if approach > 0.0 {
                lo[0] - self.settings.stage_out
            } else {
                hi[0] + self.settings.stage_out
            };
            puzzle_shared::Vec2::new(x, g.y)
        } else {
            g.position()
                - g.heading() * (approach * (self.settings.keep_out[0] + self.settings.stage_out))
        };
        (frame.transform_point(local), (local - g.position()).norm())
    }

    /// Where free robot `r`, its pair soon due but not next, waits nearer its lane's entry
    /// ([`Schedule::waiting_point`]) when it is more than `gather_far` from there: the point
    /// on the straight way between the two nearest the entry (from `PARK_FROM` out, and at
    /// least `PARK_MOVE` short of where it stands) that lies off the footprint, off every
    /// unplaced slot's lane (`lanes`, by its planned approach) and `PARK_CLEAR` from every body and
    /// every point already chosen. So the robots the build needs last are not the ones
    /// farthest out: the crowd spreads from the goal as it is built and, unchecked, the last
    /// free robots stood 2–2.7 m off. `None`: near enough, a pilot (it moves only when
    /// carried, §VII-B), or no such point.
    fn park_point(
        &self,
        r: usize,
        frame: &Pose,
        bounds: ([f64; 2], [f64; 2]),
        poses: &[Pose],
        lanes: &[(Pose, f64)],
        parked: &[puzzle_shared::Vec2],
    ) -> Option<puzzle_shared::Vec2> {
        let far = self.settings.gather_far;
        let (entry, _) = self.waiting_point(r, frame, bounds);
        let me = poses[r].position();
        let d = (me - entry).norm();
        if far <= 0.0 || d <= far || self.kinds[r] != RobotKind::NonPilot {
            return None;
        }
        let dir = (me - entry) / d;
        let (lo, hi) = bounds;
        let half_w = self.body.side / 2.0 + PARK_OFF_LANE;
        let open = |p: puzzle_shared::Vec2| {
            let l = frame.inverse_transform_point(p);
            let m = PARK_OFF_LANE;
            let on_footprint =
                l.x > lo[0] - m && l.x < hi[0] + m && l.y > lo[1] - m && l.y < hi[1] + m;
            // In a slot's frame its lane is the strip behind it (approach +1) or ahead.
            let on_a_lane = lanes.iter().any(|(g, a)| {
                let q = g.inverse_transform_point(p);
                q.y.abs() < half_w && q.x * a <= 0.0
            });
            !on_footprint
                && !on_a_lane
                && poses
                    .iter()
                    .enumerate()
                    .all(|(o, q)| o == r || (q.position() - p).norm() >= PARK_CLEAR)
                && parked.iter().all(|c| (c - p).norm() >= PARK_CLEAR)
        };
        let steps = ((d - PARK_FROM) / PARK_STEP).floor().max(0.0) as usize;
        (0..steps)
            .map(|i| entry + dir * (PARK_FROM + PARK_STEP * i as f64))
            .take_while(|p| (me - p).norm() > PARK_MOVE)
            .find(|&p| open(p))
    }

    /// Each unplaced slot's pose where the goal is being built (`frame`) and its planned
    /// approach: the lanes robots coming nearer keep off ([`Schedule::park_point`]). `None`
    /// while a live pilot is not in the goal yet, when no one comes nearer.
    fn unplaced_lanes(&self, frame: &Pose) -> Option<Vec<(Pose, f64)>> {
        let placed = self.placed_slots();
        let pilot_out = (0..self.kinds.len()).any(|r| {
            self.kinds[r] == RobotKind::Pilot && self.live[r] && !placed[self.plan.slot_of[r]]
        });
        (!pilot_out).then(|| {
            (0..self.goal.len())
                .filter(|&s| !placed[s])
                .map(|s| {
                    let a = f64::from(self.plan.approach.get(s).copied().unwrap_or(1));
                    (frame.compose(&self.goal.poses[s]), a)
                })
                .collect()
        })
    }

    /// Pair `k` is in C_exec.
    fn running(&self, k: usize) -> bool {
        self.exec.iter().any(|e| e.pair == k)
    }

    /// Each pair's place in line: 0 done or executing; else one more than the largest place of
    /// the pairs it waits for (`after`): 1 is next in line.
    fn places_in_line(&self) -> Vec<usize> {
        let m = self.plan.pairs.len();
        let mut place: Vec<Option<usize>> = (0..m)
            .map(|k| (self.done[k] || self.running(k)).then_some(0))
            .collect();
        // Depth first over `after`, which the build order keeps acyclic.
        for k in 0..m {
            let mut stack = vec![k];
            while let Some(&j) = stack.last() {
                if place[j].is_some() {
                    stack.pop();
                    continue;
                }
                let waits = self.waits_for(j);
                let pending: Vec<usize> = waits
                    .iter()
                    .copied()
                    .filter(|&i| place[i].is_none() && !stack.contains(&i))
                    .collect();
                if pending.is_empty() {
                    let ahead = waits.iter().filter_map(|&i| place[i]).max();
                    place[j] = Some(1 + ahead.unwrap_or(0));
                    stack.pop();
                } else {
                    stack.extend(pending);
                }
            }
        }
        place.into_iter().map(|p| p.unwrap_or(0)).collect()
    }

    /// Where robot `r`, whose pair is `place` in line ([`Schedule::places_in_line`]), should
    /// go now, if anywhere: up to `queue_depth` in line, its place in its lane's queue
    /// ([`Schedule::queue_point`], with the heading and approach to arrive by); next in line
    /// and with no such place, its lane's entry past the footprint
    /// ([`Schedule::waiting_point`]) when it is on its way there already or more than
    /// `stage_far` from there.
    fn staging_point(
        &self,
        r: usize,
        place: usize,
        frame: &Pose,
        bounds: ([f64; 2], [f64; 2]),
        poses: &[Pose],
        claimed: &[puzzle_shared::Vec2],
    ) -> Option<(puzzle_shared::Vec2, Waiting)> {
        if place == 0 || place > self.settings.queue_depth.max(1) {
            return None;
        }
        let (point, far) = self.waiting_point(r, frame, bounds);
        if let Some(q) = self.queue_point(r, frame, far, poses, claimed) {
            let approach = self.plan.approach.get(self.plan.slot_of[r]).copied();
            let approach = approach.unwrap_or(1);
            return Some((
                q.position(),
                Waiting::Queued {
                    heading: q.theta,
                    approach,
                },
            ));
        }
        let go = self.waiting[r].is_some()
            || (point - poses[r].position()).norm() > self.settings.stage_far;
        (place == 1 && go).then_some((point, Waiting::AtEntry))
    }

    /// Where the goal is being built (the frame that puts the goal's slots around the root's
    /// pose) and its footprint in that frame, grown by `keep_out`: the lanes run there.
    fn footprint(&self, poses: &[Pose], root: usize) -> (Pose, ([f64; 2], [f64; 2])) {
        let root_slot = self.plan.slot_of[root];
        let frame = poses[root].compose(&self.goal.poses[root_slot].inverse());
        let half = self.body.side / 2.0;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for (s, p) in self.goal.poses.iter().enumerate() {
            if !self.in_goal[self.plan.robot_of[s]] {
                continue;
            }
            // In the goal's frame, where `frame` places it.
            let q = [p.x, p.y];
            for a in 0..2 {
                lo[a] = lo[a].min(q[a] - half - self.settings.keep_out[a]);
                hi[a] = hi[a].max(q[a] + half + self.settings.keep_out[a]);
            }
        }
        (frame, (lo, hi))
    }

    /// Hands each slot whose pair is soon due (up to `queue_depth` in line, not started) to
    /// a robot that can get there, every `HAND_OVER_TICKS`: the robot assigned to it swaps
    /// slots with a free non-pilot whose own pair is further back, when that robot's way to
    /// the slot's lane entry is `HAND_OVER_GAIN` shorter. A way is its straight length plus
    /// `WAY_BODY_COST` for each body within a body side of it. The assignment (Alg. 2's
    /// squared distances) is blind to the build order, and a crowded start packs robots
    /// 1 cm apart: the first movers of a 64-robot mesh started 0.87 m out in the middle of
    /// the crowd and took 32 and 45 s to reach the root, every pair after theirs waiting.
    fn hand_over_soon_slots(&mut self, poses: &[Pose], comp: &[usize], root: usize, tick: u64) {
        if !tick.is_multiple_of(HAND_OVER_TICKS) {
            return;
        }
        let places = self.places_in_line();
        let (frame, bounds) = self.footprint(poses, root);
        let depth = self.settings.queue_depth.max(1);
        let place_of =
            |sch: &Self, r: usize| sch.pair_of_slot[sch.plan.slot_of[r]].map_or(0, |k| places[k]);
        let mut soon: Vec<usize> = (0..poses.len())
            .filter(|&r| (1..=depth).contains(&place_of(self, r)))
            .filter(|&r| self.may_hand_over(r, comp, root, tick))
            .collect();
        soon.sort_by_key(|&r| place_of(self, r));
        let mut taken = vec![false; poses.len()];
        for r in soon {
            if taken[r] {
                continue;
            }
            let (entry, _) = self.waiting_point(r, &frame, bounds);
            let way = |x: usize| way_length(poses, x, entry, self.body.side);
            let mine = way(r);
            let best = (0..poses.len())
                .filter(|&c| !taken[c] && place_of(self, c) > depth + 1)
                .filter(|&c| self.waiting[c].is_none() && self.may_hand_over(c, comp, root, tick))
                .map(|c| (c, way(c)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((c, _)) = best.filter(|&(_, w)| w + HAND_OVER_GAIN < mine) {
                self.swap_slots(r, c);
                taken[r] = true;
                taken[c] = true;
            }
        }
    }

    /// Whether robot `r` may give its slot to another or take another's: a lone free
    /// non-pilot of the goal, not the root, no unit's carrier, not pushing, letting go or
    /// stepping aside.
    fn may_hand_over(&self, r: usize, comp: &[usize], root: usize, tick: u64) -> bool {
        r != root
            && self.live[r]
            && self.in_goal[r]
            && !self.busy[r]
            && self.kinds[r] == RobotKind::NonPilot
            && comp_size(comp, comp[r]) == 1
            && self.unit_partner[self.plan.slot_of[r]].is_none()
            && self.tugs[r].is_none()
            && self.releasing[r].is_none()
            && tick >= self.aside_until[r]
    }

    /// Robots `a` and `b` swap slots, in the executed plan and the full one.
    fn swap_slots(&mut self, a: usize, b: usize) {
        for plan in [&mut self.plan, &mut self.full_plan] {
            let (sa, sb) = (plan.slot_of[a], plan.slot_of[b]);
            plan.slot_of[a] = sb;
            plan.slot_of[b] = sa;
            plan.robot_of[sa] = b;
            plan.robot_of[sb] = a;
        }
        for r in [a, b] {
            self.clearing[r] = None;
            self.waiting[r] = None;
        }
    }

    /// Idle free robots inside the goal's footprint (grown by `keep_out`) drive out of it across
    /// its nearest side: the slots' lanes run there, and a robot standing in one would wall it.
    /// The footprint is placed where the goal is being built: around the root's pose.
    fn make_room(&mut self, poses: &[Pose], comp: &[usize], root: usize, tick: u64) {
        let n = poses.len();
        let (frame, (lo, hi)) = self.footprint(poses, root);
        let centre = frame.transform_point(crate::order::centre(&self.goal.poses));
        let places = self.places_in_line();
        let place_of = |r: usize| self.pair_of_slot[self.plan.slot_of[r]].map_or(0, |k| places[k]);
        // Nearest first in line first: each queue point chosen is taken, so two robots of one
        // lane wait one behind the other, not both at the point nearest their slots (they
        // met there, a line of five robots at its first tick).
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&r| place_of(r));
        let mut claimed: Vec<puzzle_shared::Vec2> = Vec::new();
        // Robots come nearer only every `PARK_EVERY_TICKS`, and only once every pilot is in the
        // goal (before, the room round the goal is the units' and helpers'): the lanes they
        // keep off are worked out on those ticks alone.
        let lanes = tick
            .is_multiple_of(PARK_EVERY_TICKS)
            .then(|| self.unplaced_lanes(&frame))
            .flatten();
        let mut parked: Vec<puzzle_shared::Vec2> = Vec::new();
        for r in order {
            let free = comp_size(comp, comp[r]) == 1
                && self.live[r]
                && !self.busy[r]
                && r != root
                && (self.clearing[r].is_none() || self.waiting[r].is_some());
            if !free {
                continue;
            }
            let local = frame.inverse_transform_point(poses[r].position());
            let q = [local.x, local.y];
            let outside = (0..2).any(|a| q[a] <= lo[a] || q[a] >= hi[a]);
            // Next in line (every pair it waits for done or running): up its own lane behind
            // the mover ahead (from anywhere, the footprint too: the lane is its own), or, from
            // outside and far from its lane, to the lane's entry; so the dock starts with a
            // short trip. A queued robot's place moves up every tick.
            let place = place_of(r);
            let staged = if self.settings.stage_out > 0.0 {
                self.staging_point(r, place, &frame, (lo, hi), poses, &claimed)
                    .filter(|&(_, how)| outside || how != Waiting::AtEntry)
            } else {
                None
            };
            if let Some((goal, how)) = staged {
                // Where it was already headed, the old deadline stands (it stops there).
                let until = match self.clearing[r] {
                    Some((g, until)) if self.waiting[r].is_some() && g == [goal.x, goal.y] => until,
                    _ => tick + self.settings.clear_ticks,
                };
                self.clearing[r] = Some(([goal.x, goal.y], until));
                self.waiting[r] = Some(how);
                if matches!(how, Waiting::Queued { .. }) {
                    claimed.push(goal);
                }
                continue;
            }
            if self.waiting[r].is_some() {
                // No longer next in line, or its place closed (a mover's way or a body now
                // covers its whole lane): an ordinary idle robot again.
                self.waiting[r] = None;
                self.clearing[r] = None;
            }
            if outside {
                // Outside: a robot packed among others steps away from the goal, so the crowd
                // thins out from its edge and movers find ways through. Moves along rays from
                // the goal's centre never cross.
                let me = poses[r].position();
                let crowded = (0..n).any(|o| {
                    o != r && (poses[o].position() - me).norm() < self.settings.crowded_within
                });
                if crowded {
                    let away = me - centre;
                    let away = if away.norm() > 1e-9 {
                        away.normalize()
                    } else {
                        puzzle_shared::Vec2::new(1.0, 0.0)
                    };
                    let goal = me + away * self.settings.spread_step;
                    self.clearing[r] = Some(([goal.x, goal.y], tick + self.settings.clear_ticks));
                } else if let Some(lanes) = &lanes
                    // Uncrowded and far from its lane while its pair is soon due: it comes
                    // nearer (where it is not in the way), once it has finished any other move.
                    && place > 0
                    && place <= self.settings.gather_places
                    && self.clearing[r].is_none()
                    && let Some(goal) = self.park_point(r, &frame, (lo, hi), poses, lanes, &parked)
                {
                    parked.push(goal);
                    self.clearing[r] = Some(([goal.x, goal.y], tick + self.settings.clear_ticks));
                }
                continue;
            }
            // The nearest side, and a little past it (more for robots deeper inside, so those
            // that leave by the same side do not all meet at one spot).
            let exits = [
                (q[0] - lo[0], 0, -1.0),
                (hi[0] - q[0], 0, 1.0),
                (q[1] - lo[1], 1, -1.0),
                (hi[1] - q[1], 1, 1.0),
            ];
            let (depth, axis, sign) = exits
                .into_iter()
                .min_by(|x, y| x.0.total_cmp(&y.0))
                .expect("four sides");
            let mut out = q;
            out[axis] += sign * (depth + 0.04 + 0.5 * depth);
            let goal = frame.transform_point(puzzle_shared::Vec2::new(out[0], out[1]));
            self.clearing[r] = Some(([goal.x, goal.y], tick + self.settings.clear_ticks));
        }
    }

    /// Which side of a pair moves: the side that contains a non-pilot and no robot without a
    /// live agent (its wheels would not follow); a single robot before an assembly; the smaller
    /// assembly before the larger; the robot farther from the root last.
    fn choose_mover(&self, ra: usize, rb: usize, comp: &[usize]) -> Option<(usize, usize)> {
        let n = self.kinds.len();
        let movable = |r: usize| {
            (0..n).any(|m| comp[m] == comp[r] && self.kinds[m] == RobotKind::NonPilot)
                && (0..n).all(|m| comp[m] != comp[r] || self.live[m])
        };
        let size = |r: usize| comp_size(comp, comp[r]);
        match (movable(ra), movable(rb)) {
            (false, false) => None,
            (true, false) => Some((ra, rb)),
            (false, true) => Some((rb, ra)),
            (true, true) => {
                if size(ra) < size(rb) {
                    Some((ra, rb))
                } else {
                    Some((rb, ra))
                }
            }
        }
    }
}

/// The strip a mover into slot pose `slot` sweeps arriving by `approach` (+1: from behind): the
/// slot's body and the lane beyond it out to `reach`, `half_w` to each side of the axis.
fn lane_strip(
    slot: &Pose,
    approach: i8,
    reach: f64,
    half_body: f64,
    half_w: f64,
) -> Vec<puzzle_shared::Vec2> {
    let (back, front) = if approach > 0 {
        (-reach, half_body)
    } else {
        (-half_body, reach)
    };
    [
        [front, half_w],
        [back, half_w],
        [back, -half_w],
        [front, -half_w],
    ]
    .iter()
    .map(|&[x, y]| slot.transform_point(puzzle_shared::Vec2::new(x, y)))
    .collect()
}

/// Robot `x`'s way to `to`: the straight length plus `WAY_BODY_COST` per other robot whose
/// centre lies within `side` of the straight way (it must be passed or wait to move).
fn way_length(poses: &[Pose], x: usize, to: Vec2, side: f64) -> f64 {
    let from = poses[x].position();
    let bodies = poses
        .iter()
        .enumerate()
        .filter(|&(o, p)| o != x && point_segment_distance(p.position(), from, to) < side)
        .count();
    (to - from).norm() + WAY_BODY_COST * bodies as f64
}

/// The unit vector from `from`'s position to `pose`'s (the heading of `pose` when the two
/// coincide, so no direction is ever NaN).
fn away_from(pose: &Pose, from: &Pose) -> puzzle_shared::Vec2 {
    (pose.position() - from.position())
        .try_normalize(1e-9)
        .unwrap_or_else(|| pose.heading())
}

/// `step` metres from `at` along the line `dir` (a unit vector), on the side away from `from`
/// (forward where `at` is level with it): where a body in the way is sent.
fn step_away(at: Vec2, dir: Vec2, from: Vec2, step: f64) -> Vec2 {
    let sign = if (at - from).dot(&dir) >= 0.0 {
        1.0
    } else {
        -1.0
    };
    at + dir * (sign * step)
}

fn comp_size(comp: &[usize], c: usize) -> usize {
    comp.iter().filter(|&&x| x == c).count()
}
