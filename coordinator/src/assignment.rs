//! Alg. 1 (find existing connection pairs) and Alg. 2 (connection-pair assignment).

use crate::order::{LaneParams, build_order, build_order_with_pilots, build_order_with_tugs};
use puzzle_shared::geometry::BodyGeometry;
use puzzle_shared::goal::coincident_points;
use puzzle_shared::{Goal, Pose, Vec2};
use serde::Serialize;

/// One edge of the goal's spanning tree with the connection points that close it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GoalPair {
    /// The slot nearer the root of the execution order: the placed neighbour `slot_b` docks to.
    pub slot_a: usize,
    /// The connection point of `slot_a`'s body that closes the pair.
    pub point_a: usize,
    /// The slot this pair places.
    pub slot_b: usize,
    /// The connection point of `slot_b`'s body that meets `point_a`.
    pub point_b: usize,
    /// Distance between the two slots' centres in the goal, metres (the sort key of Alg. 2).
    pub slot_distance: f64,
}

/// The result of Alg. 2 on a goal and the robots' current poses.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    /// `slot_of[r]`: the goal slot assigned to robot `r` (scenario order).
    pub slot_of: Vec<usize>,
    /// `robot_of[s]`: the robot assigned to slot `s`.
    pub robot_of: Vec<usize>,
    /// Σ d_ij of the assignment, with the paper's d_ij = ‖p′_gi − p_j‖² (m²).
    pub assignment_cost: f64,
    /// Goal pairs in execution order.
    pub pairs: Vec<GoalPair>,
    /// Total length of the spanning tree over the goal's slot centres, metres.
    pub mst_weight: f64,
    /// The slot the execution order grows from.
    pub root_slot: usize,
    /// `after[k]`: the pairs that must be done before pair `k` starts (its parent's pair, and
    /// the pairs whose lanes its slot would obstruct).
    pub after: Vec<Vec<usize>>,
    /// `lanes[s][k]`: the slots that obstruct slot `s`'s lane arriving forward (k = 0) or in
    /// reverse (k = 1).
    #[serde(skip)]
    pub lanes: Vec<[Vec<usize>; 2]>,
    /// `approach[s]`: the build order's lane for slot `s` (+1 arriving forward, −1 in reverse).
    #[serde(skip)]
    pub approach: Vec<i8>,
    /// `unit_pair[k]`: pair k joins a pilot and the non-pilot that carries it, made wherever
    /// the pilot stands before the two dock into the goal as one (its `after` is empty; the
    /// unit's pair into the goal waits for it).
    #[serde(skip)]
    pub unit_pair: Vec<bool>,
}

/// Why a plan could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The number of robots differs from the number of goal slots.
    #[error("{robots} robots for {slots} goal slots")]
    CountMismatch {
        /// How many robot poses were given.
        robots: usize,
        /// How many slots the goal has.
        slots: usize,
    },
    /// A tree edge of the goal has no coincident connection points.
    #[error(
        "goal slots {a} and {b} are neighbours in the spanning tree but share no connection pair"
    )]
    NoContact {
        /// The placed neighbour slot of the edge.
        a: usize,
        /// The slot the edge would place.
        b: usize,
    },
    /// A pose was NaN or infinite.
    #[error("pose {index} is not finite")]
    NonFinite {
        /// The robots' poses are counted first (scenario order), then the goal's slots.
        index: usize,
    },
    /// The assignment solver failed.
    #[error("assignment failed: {0}")]
    Assignment(String),
    /// No order builds the goal (a slot would be walled in whatever the order).
    #[error("{0}")]
    Unbuildable(String),
}

/// A minimum spanning tree edge: vertices and length.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TreeEdge {
    /// The vertex already in the tree.
    pub a: usize,
    /// The vertex the edge adds to the tree.
    pub b: usize,
    /// Euclidean distance between the two points (metres for positions).
    pub length: f64,
}

/// Minimum spanning tree of the complete Euclidean graph over `points` (dense Prim, O(n²)).
/// Edges come out in the order Prim adds them, each as (tree vertex, new vertex); ties are
/// broken by the lower index, so the result is deterministic.
pub fn minimum_spanning_tree(points: &[Vec2], root: usize) -> Vec<TreeEdge> {
    let n = points.len();
    if n < 2 {
        return Vec::new();
    }
    let mut in_tree = vec![false; n];
    let mut best = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    in_tree[root] = true;
    for v in 0..n {
        if !in_tree[v] {
            best[v] = (points[v] - points[root]).norm();
            parent[v] = root;
        }
    }
    let mut edges = Vec::with_capacity(n - 1);
    for _ in 1..n {
        let mut pick = usize::MAX;
        for v in 0..n {
            // A relative tolerance keeps lattice ties (equal lengths up to rounding) deterministic.
            if !in_tree[v]
                && (pick == usize::MAX || best[v] < best[pick] - 1e-12 * best[pick].max(1.0))
            {
                pick = v;
            }
        }
        in_tree[pick] = true;
        edges.push(TreeEdge {
            a: parent[pick],
            b: pick,
            length: best[pick],
        });
        for v in 0..n {
            if !in_tree[v] {
                let d = (points[v] - points[pick]).norm();
                if d < best[v] - 1e-12 * best[v].max(1.0) {
                    best[v] = d;
                    parent[v] = pick;
                }
            }
        }
    }
    edges
}

/// The connection-point pair of minimum distance between two bodies (Alg. 1's
/// findMinDistancePair), restricted to knob–hole pairs on facing sides when any exist.
pub fn min_distance_pair(body: &BodyGeometry, pa: &Pose, pb: &Pose) -> (usize, usize, f64) {
    let facing = coincident_points(body, pa, pb, f64::INFINITY);
    if let Some(best) = facing.into_iter().min_by(|x, y| x.2.total_cmp(&y.2)) {
        return best;
    }
    let mut best = (0, 0, f64::INFINITY);
    for i in 0..body.points.len() {
        for j in 0..body.points.len() {
            let d = (body.point_world(pa, i) - body.point_world(pb, j)).norm();
            if d < best.2 {
                best = (i, j, d);
            }
        }
    }
    best
}

/// Alg. 1: the connection pairs that hold a configuration together: the MST over the pose
/// graph, then the minimum-distance point pair on each edge.
pub fn find_exist_pairs(
    poses: &[Pose],
    body: &BodyGeometry,
    root: usize,
) -> Vec<(TreeEdge, (usize, usize, f64))> {
    let centres: Vec<Vec2> = poses.iter().map(Pose::position).collect();
    minimum_spanning_tree(&centres, root)
        .into_iter()
        .map(|e| (e, min_distance_pair(body, &poses[e.a], &poses[e.b])))
        .collect()
}

/// alignCenter of Alg. 2: p′_g = p_g − mean(p_g) + mean(p), on positions (headings unchanged).
pub fn align_center(goal: &Goal, poses: &[Pose]) -> Vec<Pose> {
    let mean = |ps: &[Pose]| {
        ps.iter().fold(Vec2::zeros(), |acc, p| acc + p.position()) / ps.len().max(1) as f64
    };
    let shift = mean(poses) - mean(&goal.poses);
    goal.poses
        .iter()
        .map(|p| Pose::new(p.x + shift.x, p.y + shift.y, p.theta))
        .collect()
}

/// Minimum-cost assignment of rows to columns for a square row-major cost matrix
/// (the Hungarian step of Alg. 2, solved by [`crate::lap`]). Returns `col_of[row]`.
pub fn assign_min_cost(n: usize, cost: &[f64]) -> Result<Vec<usize>, PlanError> {
    if cost.len() != n * n {
        return Err(PlanError::Assignment(format!(
            "{} costs for {n} × {n}",
            cost.len()
        )));
    }
    if cost.iter().any(|c| !c.is_finite()) {
        return Err(PlanError::Assignment("a cost is not finite".into()));
    }
    Ok(crate::lap::solve(n, cost))
}

/// Options of [`plan`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlanOptions {
    /// The robot whose slot the execution order grows from (the coordinator passes the first
    /// pilot, which cannot move on its own).
    pub root_robot: Option<usize>,
    /// Goal slots reserved for pilots (empty: any robot may take any slot, as in the paper).
    pub pilot_slots: Vec<usize>,
    /// Which robots are pilots (scenario order); used with `pilot_slots`, and with
    /// `place_clear` to root the goal at a pilot.
    pub pilots: Vec<bool>,
    /// Place the goal where the robots are not (see [`clear_placement`]) instead of on their
    /// centre (Alg. 2's alignCenter); without `root_robot`, the root is then the pilot (or, with
    /// none, the robot) whose placement leaves the fewest robots in the goal's way.
    pub place_clear: bool,
}

/// Where the goal is built when it is placed clear of the robots: growing from `root_robot`,
/// which holds `root_slot`; `poses[s]` is slot `s` in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// The robot the goal grows from; it stands still while the goal is built.
    pub root_robot: usize,
    /// The slot `root_robot` holds.
    pub root_slot: usize,
    /// `poses[s]`: slot `s`'s pose in the world.
    pub poses: Vec<Pose>,
    /// Robots other than the root that start inside the goal's footprint (grown by `margin`).
    pub in_the_way: usize,
    /// Of those, the ones marked `fixed` (pilots).
    pub fixed_in_the_way: usize,
    /// What the placement was chosen by, lower better: robots in the way, each fixed one as
    /// [`FIXED_IN_THE_WAY`], and [`ROUND_IN_THE_WAY`] a round of the root slot's eccentricity.
    pub score: f64,
}

/// The goal grows around its root, which stands still, so the root robot and its slot fix where
/// the goal will be in the world. With crowded starts, placing the goal on the robots' centre
/// means most of them must first leave its footprint; instead every candidate root (the given
/// robot, else every pilot, else every robot) and every slot it could hold are tried, and the
/// placement whose footprint — grown by `margin` (metres along and across the slots' heading
/// axis, for the lanes) — holds the fewest other robots, counting each round of docks the
/// build needs from that root slot at least (its eccentricity) as [`ROUND_IN_THE_WAY`] robots,
/// wins (ties: nearest the robots' centre). A robot marked in `fixed` (a pilot: it does not
/// move until something docks to it) counts as [`FIXED_IN_THE_WAY`] robots: the others leave
/// the footprint, it would stand in a lane for good.
/// Only slots marked in `roots` may be the root's (a slot from which no build order exists is
/// not).
pub fn clear_placement(
    goal: &Goal,
    poses: &[Pose],
    body: &BodyGeometry,
    candidates: &[usize],
    margin: [f64; 2],
    roots: &[bool],
    fixed: &[bool],
) -> Placement {
    let n = goal.len();
    let half = body.side / 2.0;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &goal.poses {
        for (a, v) in [p.x, p.y].into_iter().enumerate() {
            lo[a] = lo[a].min(v - half - margin[a]);
            hi[a] = hi[a].max(v + half + margin[a]);
        }
    }
    // A fixed robot counts where it stands on the goal's slots or beside them (the footprint
    // grown by the across margin all round): farther out along a lane, the corridor's
    // staging room often ends short of it.
    let tight = |q: Vec2| {
        let d = margin[0] - margin[1];
        q.x > lo[0] + d && q.x < hi[0] - d && q.y > lo[1] && q.y < hi[1]
    };
    let crowd = crate::order::centre(poses);
    let goal_centre = crate::order::centre(&goal.poses);
    // A root deep inside the goal grows it in fewer rounds than one at a corner.
    let ecc = crate::order::eccentricity(goal, body);
    // Bound the work for very large swarms: every k-th candidate root.
    let stride = (candidates.len() * n * n / 50_000_000).max(1);
    let mut best: Option<(f64, f64, usize, usize, [usize; 2])> = None;
    for &r in candidates.iter().step_by(stride) {
        for s in (0..n).filter(|&s| roots.get(s).copied().unwrap_or(true)) {
            let frame = poses[r].compose(&goal.poses[s].inverse());
            let mut inside = 0;
            let mut stuck = 0;
            for (k, p) in poses.iter().enumerate().filter(|&(k, _)| k != r) {
                let q = frame.inverse_transform_point(p.position());
                if q.x > lo[0] && q.x < hi[0] && q.y > lo[1] && q.y < hi[1] {
                    inside += 1;
                    stuck += usize::from(fixed.get(k).copied().unwrap_or(false) && tight(q));
                }
            }
            let off = (frame.transform_point(goal_centre) - crowd).norm();
            let score =
                (inside + (FIXED_IN_THE_WAY - 1) * stuck) as f64 + ROUND_IN_THE_WAY * ecc[s] as f64;
            if best.is_none_or(|(b, d, _, _, _)| {
                score < b - 1e-9 || (score < b + 1e-9 && off < d - 1e-12)
            }) {
                best = Some((score, off, r, s, [inside, stuck]));
            }
        }
    }
    let (score, _, root_robot, root_slot, [in_the_way, fixed_in_the_way]) =
        best.unwrap_or((0.0, 0.0, 0, 0, [0, 0]));
    let frame = poses[root_robot].compose(&goal.poses[root_slot].inverse());
    Placement {
        root_robot,
        root_slot,
        poses: goal.poses.iter().map(|p| frame.compose(p)).collect(),
        in_the_way,
        fixed_in_the_way,
        score,
    }
}

/// How many robots in the way each round of docks counts as, in [`clear_placement`]: a goal
/// grows one contact-graph hop from its root per round, so its root's eccentricity bounds the
/// rounds from below, and in a 256-robot mesh's build every pair not yet started waited for
/// earlier rounds, not for robots. Rooted at a corner (the fewest robots in its footprint, 30
/// hops from the far corner) that mesh formed in 514 s, in 31 rounds; near its centre in 427 s,
/// in 24. Chosen on that one run (with 5 and 10 the experiment's 16–64-robot runs without
/// pilots, seeds 1–3, come out the same to the tick) and judged on the rest in
/// `docs/formation.md`.
pub const ROUND_IN_THE_WAY: f64 = 5.0;

/// How many robots in the way a robot that cannot leave the footprint counts as, in
/// [`clear_placement`]: more than any goal's worth of robots that can.
pub const FIXED_IN_THE_WAY: usize = 1_000;

/// Added to d_ij where a robot's kind does not match a reserved slot, m².
const RESERVED_PENALTY: f64 = 1e6;

/// How far beyond the goal's slots a placed goal keeps robots out: along the slots' heading axis
/// (a docking lane needs its staging room there) and across it, metres. The schedule's
/// `keep_out` is the same.
pub const PLACEMENT_MARGIN: [f64; 2] = [0.22, 0.08];

/// Where a goal placed clear of the robots grows from (see [`clear_placement`]): the given root
/// robot, else a pilot (it cannot move on its own), else any robot; a root slot of the root's
/// kind where slots are reserved, from which the goal can be built — with every reserved pilot
/// carried in a unit where possible, else at all. A non-pilot root with every pilot carried in
/// is taken instead where it scores better by more than one more unit costs
/// ([`CARRIED_ROOT_IN_THE_WAY`]), by [`Placement::score`]: where every pilot
/// root leaves another pilot standing in the goal's footprint (two pilots that start side by
/// side in a crowd; a pilot in a lane would wall it in for good), and where the pilot roots
/// lie far out on the goal (a 64-robot line whose pilot roots were its end slots grew 63
/// rounds deep, and formed in 505 s instead of not within 1 280 s when rooted in its middle).
fn place_goal(
    goal: &Goal,
    poses: &[Pose],
    body: &BodyGeometry,
    options: &PlanOptions,
) -> Placement {
    let n = goal.len();
    let pilot = |r: usize| options.pilots.get(r).copied().unwrap_or(false);
    let candidates: Vec<usize> = match options.root_robot {
        Some(r) if r < n => vec![r],
        _ if (0..n).any(pilot) => (0..n).filter(|&r| pilot(r)).collect(),
        _ => (0..n).collect(),
    };
    let (first, _) = place_from(goal, poses, body, options, &candidates);
    if options.root_robot.is_some() || !(0..n).any(pilot) {
        return first;
    }
    let others: Vec<usize> = (0..n).filter(|&r| !pilot(r)).collect();
    if others.is_empty() {
        return first;
    }
    match place_from(goal, poses, body, options, &others) {
        (p, true) if p.score + CARRIED_ROOT_IN_THE_WAY < first.score => p,
        _ => first,
    }
}

/// How many robots in the way a pilot carried in counts as where a non-pilot roots the goal
/// instead of it ([`place_goal`]): a unit's dock into the goal takes 60-95 s, six to nine rounds
/// of lone docks.
pub const CARRIED_ROOT_IN_THE_WAY: f64 = 40.0;

/// The best placement rooted at one of `candidates` (all pilots or all non-pilots) whose root
/// slot the goal can be built from, and whether every reserved pilot slot other than the
/// root's then arrives in a unit.
fn place_from(
    goal: &Goal,
    poses: &[Pose],
    body: &BodyGeometry,
    options: &PlanOptions,
    candidates: &[usize],
) -> (Placement, bool) {
    let n = goal.len();
    // The best placement whose root slot the goal can be built from (and, where slots are
    // reserved for pilots, one of the kind of the root: the candidates are all pilots or
    // all robots).
    let root_is_pilot = candidates
        .first()
        .is_some_and(|&r| options.pilots.get(r).copied().unwrap_or(false));
    let mut roots: Vec<bool> = (0..n)
        .map(|s| {
            options.pilot_slots.is_empty() || options.pilot_slots.contains(&s) == root_is_pilot
        })
        .collect();
    // Reserved pilot slots: a root from which every other pilot has a unit to arrive in;
    // failing that, one from which the goal plans at all.
    let reserved: Vec<bool> = (0..n).map(|s| options.pilot_slots.contains(&s)).collect();
    let first_roots = roots.clone();
    let mut with_units = reserved.iter().any(|r| *r);
    loop {
        let p = clear_placement(
            goal,
            poses,
            body,
            candidates,
            PLACEMENT_MARGIN,
            &roots,
            &options.pilots,
        );
        let params = LaneParams::default();
        let buildable = n < 2
            || if with_units {
                build_order_with_pilots(goal, body, p.root_slot, &reserved, &params).is_ok()
            } else {
                build_order(goal, body, p.root_slot, &params).is_ok()
            };
        roots[p.root_slot] = false;
        if buildable {
            break (p, with_units);
        }
        if roots.iter().all(|r| !r) {
            if !with_units {
                break (p, false);
            }
            with_units = false;
            roots = first_roots.clone();
        }
    }
}

/// Alg. 2: align the goal's centre with the robots', assign robots to slots by the Hungarian
/// algorithm on d_ij = ‖p′_gi − p_j‖², and order the goal pairs.
///
/// `root_robot` chooses where the execution order grows from: the slot assigned to that robot
/// (the coordinator passes the first pilot, which cannot move on its own). Without one, the
/// root is the slot nearest the goal's centre. Pairs are sorted by slot distance as in the paper
/// (convex assemblies first); equal distances go outward from the root, along its heading first,
/// so each new pair touches what is already built and its approach lane is still open.
pub fn plan(
    goal: &Goal,
    poses: &[Pose],
    body: &BodyGeometry,
    options: &PlanOptions,
) -> Result<Plan, PlanError> {
    let root_robot = options.root_robot;
    let n = goal.len();
    if poses.len() != n {
        return Err(PlanError::CountMismatch {
            robots: poses.len(),
            slots: n,
        });
    }
    if let Some(index) = poses
        .iter()
        .chain(goal.poses.iter())
        .position(|p| !p.is_finite())
    {
        return Err(PlanError::NonFinite { index });
    }
    let placement = options
        .place_clear
        .then(|| place_goal(goal, poses, body, options));
    let shifted = match &placement {
        Some(p) => p.poses.clone(),
        None => align_center(goal, poses),
    };
    let mut cost = vec![0.0; n * n];
    for s in 0..n {
        for r in 0..n {
            cost[s * n + r] = (shifted[s].position() - poses[r].position()).norm_squared();
        }
    }
    // Slots reserved for pilots take only pilots, the others only non-pilots: a mismatch costs
    // far more than any distance on a lab floor, so the Hungarian step never picks one while a
    // matching assignment exists. A placed goal's root slot takes its root robot.
    let mut constrained = cost.clone();
    if !options.pilot_slots.is_empty() {
        for s in 0..n {
            let reserved = options.pilot_slots.contains(&s);
            for r in 0..n {
                if reserved != options.pilots.get(r).copied().unwrap_or(false) {
                    constrained[s * n + r] += RESERVED_PENALTY;
                }
            }
        }
    }
    if let Some(p) = &placement {
        for r in 0..n {
            for s in 0..n {
                if (s == p.root_slot) != (r == p.root_robot) {
                    constrained[s * n + r] += 10.0 * RESERVED_PENALTY;
                }
            }
        }
    }
    let robot_of = assign_min_cost(n, &constrained)?;
    let mut slot_of = vec![0; n];
    for (s, &r) in robot_of.iter().enumerate() {
        slot_of[r] = s;
    }
    let assignment_cost = (0..n).map(|s| cost[s * n + robot_of[s]]).sum();

    let root_slot = match (root_robot, &placement) {
        (_, Some(p)) => p.root_slot,
        (Some(r), None) if r < n => slot_of[r],
        _ => {
            let c = goal
                .poses
                .iter()
                .fold(Vec2::zeros(), |a, p| a + p.position())
                / n.max(1) as f64;
            (0..n)
                .min_by(|&a, &b| {
                    (goal.poses[a].position() - c)
                        .norm()
                        .total_cmp(&(goal.poses[b].position() - c).norm())
                })
                .unwrap_or(0)
        }
    };
    let pilot_slot: Vec<bool> = (0..n)
        .map(|s| options.pilots.get(robot_of[s]).copied().unwrap_or(false))
        .collect();
    let o = order_pairs(goal, body, root_slot, &pilot_slot)?;
    Ok(Plan {
        slot_of,
        robot_of,
        assignment_cost,
        pairs: o.pairs,
        mst_weight: o.weight,
        root_slot,
        after: o.after,
        lanes: o.lanes,
        approach: o.approach,
        unit_pair: o.unit_pair,
    })
}

impl Plan {
    /// The same assignment for a goal without the slots of the `lost` robots (scenario order):
    /// the goal pairs re-grown from the slot of `root_robot` over the slots still reachable from
    /// it through touching neighbours. Returns the plan and the slots it keeps; a robot whose
    /// slot is not kept (lost, or cut off from the root by a lost slot) is left out of the goal.
    ///
    /// The robots keep their slots, so pairs already coupled stay done: only the tree (Alg. 2's
    /// MST and order) is rebuilt over what is left.
    pub fn without(
        &self,
        goal: &Goal,
        body: &BodyGeometry,
        lost: &[bool],
        root_robot: usize,
    ) -> Result<(Plan, Vec<usize>), PlanError> {
        let n = self.robot_of.len();
        let kept_slot = |s: usize| !lost.get(self.robot_of[s]).copied().unwrap_or(false);
        let root = self.slot_of[root_robot];
        // The slots reachable from the root through touching neighbours.
        let mut reached = vec![false; n];
        let mut stack = vec![root];
        reached[root] = kept_slot(root);
        while let Some(s) = stack.pop() {
            if !reached[s] {
                continue;
            }
            let next: Vec<usize> = (0..n)
                .filter(|&t| {
                    !reached[t]
                        && kept_slot(t)
                        && min_distance_pair(body, &goal.poses[s], &goal.poses[t]).2 <= 1e-6
                })
                .collect();
            for t in next {
                reached[t] = true;
                stack.push(t);
            }
        }
        let kept: Vec<usize> = (0..n).filter(|&s| reached[s]).collect();
        let sub = Goal {
            poses: kept.iter().map(|&s| goal.poses[s]).collect(),
        };
        let sub_root = kept.iter().position(|&s| s == root).unwrap_or(0);
        let o = if kept.is_empty() {
            order_pairs(&Goal { poses: Vec::new() }, body, 0, &[])?
        } else {
            order_pairs(&sub, body, sub_root, &[]).map_err(|e| match e {
                PlanError::NoContact { a, b } => PlanError::NoContact {
                    a: kept[a],
                    b: kept[b],
                },
                e => e,
            })?
        };
        let pairs = o
            .pairs
            .into_iter()
            .map(|p| GoalPair {
                slot_a: kept[p.slot_a],
                slot_b: kept[p.slot_b],
                ..p
            })
            .collect();
        // Lanes and approaches by slot of the whole goal; a slot not kept has none.
        let mut lanes = vec![[Vec::new(), Vec::new()]; n];
        let mut approach = vec![0; n];
        for (k, l) in o.lanes.into_iter().enumerate() {
            lanes[kept[k]] = l.map(|v| v.into_iter().map(|t| kept[t]).collect());
            approach[kept[k]] = o.approach[k];
        }
        let (mst_weight, after, unit_pair) = (o.weight, o.after, o.unit_pair);
        Ok((
            Plan {
                pairs,
                mst_weight,
                root_slot: root,
                after,
                lanes,
                approach,
                unit_pair,
                ..self.clone()
            },
            kept,
        ))
    }
}

/// The goal pairs in execution order, grown from `root_slot`, the spanning tree's weight, and
/// for each pair the pairs that must be done before it starts.
///
/// Alg. 2 sorts the MST's edges by length; on a lattice every edge ties, and an order that
/// ignores how a robot reaches its slot walls slots in. The order is instead planned by
/// disassembly ([`crate::order`]): each slot's pair joins it to a neighbour placed before it,
/// and a pair waits for the pairs whose lanes its slot would obstruct. Where `pilot_slot` marks
/// pilots beyond the root, each arrives in a unit with a non-pilot if the goal allows it
/// ([`build_order_with_pilots`]), else on its own.
fn order_pairs(
    goal: &Goal,
    body: &BodyGeometry,
    root_slot: usize,
    pilot_slot: &[bool],
) -> Result<Ordered, PlanError> {
    let n = goal.len();
    if n < 2 {
        return Ok(Ordered {
            pairs: Vec::new(),
            weight: 0.0,
            after: Vec::new(),
            lanes: vec![[Vec::new(), Vec::new()]; n],
            approach: vec![0; n],
            unit_pair: Vec::new(),
        });
    }
    let params = LaneParams::default();
    let order = build_order_with_pilots(goal, body, root_slot, pilot_slot, &params)
        .or_else(|_| build_order_with_tugs(goal, body, root_slot, pilot_slot, &params))
        .or_else(|_| build_order(goal, body, root_slot, &params))
        .map_err(|e| PlanError::Unbuildable(e.to_string()))?;
    debug_assert_eq!(order.order[0], root_slot);
    // Pair k places slot order[k + 1].
    let mut pair_of_slot = vec![usize::MAX; n];
    let mut pairs = Vec::with_capacity(n - 1);
    let mut mst_weight = 0.0;
    for (k, &s) in order.order[1..].iter().enumerate() {
        let p = order.parent[s];
        let (pa, pb, d) = min_distance_pair(body, &goal.poses[p], &goal.poses[s]);
        if d > 1e-6 {
            return Err(PlanError::NoContact { a: p, b: s });
        }
        let length = (goal.poses[p].position() - goal.poses[s].position()).norm();
        mst_weight += length;
        pair_of_slot[s] = k;
        pairs.push(GoalPair {
            slot_a: p,
            point_a: pa,
            slot_b: s,
            point_b: pb,
            slot_distance: length,
        });
    }
    // The second slot of a unit is placed by the pair inside the unit, made first; the unit's
    // pair into the goal waits for it.
    let second = |s: usize| order.unit[s].is_some_and(|o| order.parent[s] == o);
    let after = order.order[1..]
        .iter()
        .map(|&s| {
            let mut a: Vec<usize> = order.after[s]
                .iter()
                .filter(|&&t| t != root_slot)
                .map(|&t| pair_of_slot[t])
                .collect();
            if let Some(o) = order.unit[s].filter(|_| !second(s)) {
                a.push(pair_of_slot[o]);
            }
            a
        })
        .collect();
    let unit_pair = order.order[1..].iter().map(|&s| second(s)).collect();
    Ok(Ordered {
        pairs,
        weight: mst_weight,
        after,
        unit_pair,
        approach: order.approach.iter().map(|&a| a as i8).collect(),
        lanes: order.lanes,
    })
}

/// What [`order_pairs`] returns.
struct Ordered {
    unit_pair: Vec<bool>,
    pairs: Vec<GoalPair>,
    weight: f64,
    after: Vec<Vec<usize>>,
    lanes: Vec<[Vec<usize>; 2]>,
    approach: Vec<i8>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use puzzle_shared::GoalLayout;

    #[test]
    fn mesh4_plan_has_three_unit_pairs_grown_from_the_root() {
        let body = BodyGeometry::puzzlebot();
        let goal = Goal::generate(&GoalLayout::Mesh { rows: 2, cols: 2 }, body.side);
        let poses = vec![
            Pose::new(0.0, 0.0, 0.3),
            Pose::new(0.2, 0.0, 1.0),
            Pose::new(0.0, 0.2, -1.0),
            Pose::new(0.2, 0.2, 2.0),
        ];
        let plan = plan(
            &goal,
            &poses,
            &body,
            &PlanOptions {
                root_robot: Some(3),
                ..PlanOptions::default()
            },
        )
        .unwrap();
        assert_eq!(plan.pairs.len(), 3);
        assert!((plan.mst_weight - 0.15).abs() < 1e-9);
        assert_eq!(plan.pairs[0].slot_a, plan.root_slot);
        let mut built = vec![plan.root_slot];
        for p in &plan.pairs {
            assert!(built.contains(&p.slot_a), "each pair grows the built part");
            built.push(p.slot_b);
        }
    }

    /// A crowd the goal cannot be placed clear of: a corner root leaves the fewest robots in
    /// the footprint (7 here), but the build grows from the root a hop per round: from a corner
    /// of a 7 × 7 mesh it takes 12 rounds, from the centre 6.
    #[test]
    fn a_crowded_goal_grows_from_its_centre_not_its_emptiest_corner() {
        let body = BodyGeometry::puzzlebot();
        let goal = Goal::generate(&GoalLayout::Mesh { rows: 7, cols: 7 }, body.side);
        let poses: Vec<Pose> = (0..49)
            .map(|k| Pose::new(0.07 * f64::from(k % 7), 0.07 * f64::from(k / 7), 0.0))
            .collect();
        let ecc = crate::order::eccentricity(&goal, &body);
        assert_eq!(ecc.iter().min(), Some(&6));
        assert_eq!(ecc.iter().max(), Some(&12));
        let placed = place_goal(&goal, &poses, &body, &PlanOptions::default());
        assert!(
            ecc[placed.root_slot] <= 7,
            "rooted at slot {} ({} robots in the way)",
            placed.root_slot,
            placed.in_the_way
        );
        let corner = (0..49).filter(|&s| ecc[s] == 12).collect::<Vec<_>>();
        let roots: Vec<bool> = (0..49).map(|s| corner.contains(&s)).collect();
        let cornered = clear_placement(
            &goal,
            &poses,
            &body,
            &(0..49).collect::<Vec<_>>(),
            PLACEMENT_MARGIN,
            &roots,
            &[false; 49],
        );
        assert!(
            cornered.in_the_way < placed.in_the_way,
            "a corner root leaves {} in the way, the centre {}",
            cornered.in_the_way,
            placed.in_the_way
        );
    }

    /// Two pilots that start one behind the other: a line rooted at either has the other on
    /// it, for good (a pilot does not move until something docks to it), so the goal grows
    /// from a non-pilot, away from both, and both pilots are carried in.
    #[test]
    fn two_pilots_in_each_others_way_root_the_goal_at_a_non_pilot() {
        let body = BodyGeometry::puzzlebot();
        let goal = Goal::generate(&GoalLayout::Line { n: 6 }, body.side);
        let mut poses = vec![Pose::new(0.0, 0.0, 0.0), Pose::new(0.08, 0.0, 0.0)];
        poses.extend((0..4).map(|k| Pose::new(-0.1 * f64::from(k), 0.6, 1.0)));
        let pilots = vec![true, true, false, false, false, false];
        let options = PlanOptions {
            root_robot: None,
            pilot_slots: vec![0, 5],
            pilots: pilots.clone(),
            place_clear: true,
        };
        let placed = place_goal(&goal, &poses, &body, &options);
        assert!(
            !pilots[placed.root_robot],
            "rooted at robot {}",
            placed.root_robot
        );
        assert_eq!(placed.fixed_in_the_way, 0);
        let plan = plan(&goal, &poses, &body, &options).unwrap();
        assert_eq!(plan.unit_pair.iter().filter(|u| **u).count(), 2);
        // The pilot-rooted placements all had the other pilot on the line.
        let candidates = [0, 1];
        let roots: Vec<bool> = (0..6).map(|s| s == 0 || s == 5).collect();
        let rooted = clear_placement(
            &goal,
            &poses,
            &body,
            &candidates,
            PLACEMENT_MARGIN,
            &roots,
            &pilots,
        );
        assert_eq!(rooted.fixed_in_the_way, 1);
    }

    /// A line of `n` with pilots at both ends: one pilot at the origin, the other far off, the
    /// non-pilots on a circle of 3 m round it heading outward (so a line placed at any one of
    /// them holds no other robot). Where the placement roots it, and that slot's rounds.
    fn line_with_pilots_at_its_ends(n: usize) -> (bool, usize) {
        let body = BodyGeometry::puzzlebot();
        let goal = Goal::generate(&GoalLayout::Line { n }, body.side);
        let mut poses = vec![Pose::new(0.0, 0.0, 0.0), Pose::new(10.0, 0.0, 0.0)];
        poses.extend((2..n).map(|k| {
            let a = std::f64::consts::TAU * k as f64 / (n - 2) as f64;
            Pose::new(3.0 * a.cos(), 3.0 * a.sin(), a)
        }));
        let pilots: Vec<bool> = (0..n).map(|r| r < 2).collect();
        let options = PlanOptions {
            root_robot: None,
            pilot_slots: vec![0, n - 1],
            pilots: pilots.clone(),
            place_clear: true,
        };
        let placed = place_goal(&goal, &poses, &body, &options);
        assert_eq!(placed.in_the_way, 0);
        let plan = plan(&goal, &poses, &body, &options).unwrap();
        let units = plan.unit_pair.iter().filter(|u| **u).count();
        let pilot_root = pilots[placed.root_robot];
        assert_eq!(
            units,
            if pilot_root { 1 } else { 2 },
            "every other pilot carried"
        );
        let rounds = crate::order::eccentricity(&goal, &body)[placed.root_slot];
        (pilot_root, rounds)
    }

    #[test]
    fn a_long_line_with_pilots_at_its_ends_grows_from_its_middle() {
        // Rooted at a pilot, 31 rounds from the far end; at a non-pilot in the middle, 16, with
        // both pilots carried in.
        assert_eq!(line_with_pilots_at_its_ends(32), (false, 16));
        // Six robots: 5 rounds from a pilot root against 3, not worth a second unit.
        assert_eq!(line_with_pilots_at_its_ends(6), (true, 5));
    }
}
