//! Property tests of the coordinator's pure core against brute force: the Hungarian assignment
//! and Alg. 2's plan reach the minimum over all permutations, the plan's pairs close the goal at
//! coincident connection points, Prim's spanning tree is minimal, and the assembly QP of eq. 6
//! returns a feasible u* that no sampled feasible command beats.

use proptest::prelude::*;
use puzzle_coordinator::assignment::{align_center, assign_min_cost, minimum_spanning_tree};
use puzzle_coordinator::qp::{
    Member, PairConstraint, QpOutcome, QpSettings, constraint_rows, max_violation, solve_assembly,
};
use puzzle_coordinator::{PlanOptions, plan};
use puzzle_shared::{BodyGeometry, Goal, GoalLayout, Pose, RobotProfile, Vec2};

const SIDE: f64 = 0.05;

/// Every permutation of 0..n, in no particular order (Heap's algorithm).
fn permutations(n: usize) -> Vec<Vec<usize>> {
    fn heap(k: usize, p: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if k <= 1 {
            out.push(p.clone());
            return;
        }
        for i in 0..k {
            heap(k - 1, p, out);
            let j = if k.is_multiple_of(2) { i } else { 0 };
            p.swap(j, k - 1);
        }
    }
    let mut out = Vec::new();
    heap(n, &mut (0..n).collect(), &mut out);
    out
}

fn is_permutation(p: &[usize]) -> bool {
    let mut seen = vec![false; p.len()];
    p.iter()
        .all(|&k| k < seen.len() && !std::mem::replace(&mut seen[k], true))
}

/// Union-find root of `v`.
fn find(parent: &mut [usize], mut v: usize) -> usize {
    while parent[v] != v {
        parent[v] = parent[parent[v]];
        v = parent[v];
    }
    v
}

/// Whether `edges` over `n` vertices form a spanning tree.
fn is_spanning_tree(n: usize, edges: &[(usize, usize)]) -> bool {
    let mut parent: Vec<usize> = (0..n).collect();
    edges.len() + 1 == n
        && edges.iter().all(|&(a, b)| {
            if a >= n || b >= n {
                return false;
            }
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            parent[ra] = rb;
            ra != rb
        })
}

/// All edges of the complete graph over `points`, with their lengths.
fn complete_graph(points: &[Vec2]) -> Vec<(usize, usize, f64)> {
    let n = points.len();
    (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .map(|(a, b)| (a, b, (points[a] - points[b]).norm()))
        .collect()
}

/// Minimum spanning tree weight by trying every (n − 1)-subset of the complete graph's edges.
fn brute_force_mst_weight(points: &[Vec2]) -> f64 {
    let n = points.len();
    let edges = complete_graph(points);
    let mut best = f64::INFINITY;
    for mask in 0u32..1 << edges.len() {
        if mask.count_ones() as usize + 1 != n {
            continue;
        }
        let chosen: Vec<_> = (0..edges.len()).filter(|k| mask & 1 << k != 0).collect();
        let pairs: Vec<_> = chosen.iter().map(|&k| (edges[k].0, edges[k].1)).collect();
        if is_spanning_tree(n, &pairs) {
            best = best.min(chosen.iter().map(|&k| edges[k].2).sum());
        }
    }
    best
}

/// Minimum spanning tree weight by Kruskal's algorithm.
fn kruskal_mst_weight(points: &[Vec2]) -> f64 {
    let mut edges = complete_graph(points);
    edges.sort_by(|x, y| x.2.total_cmp(&y.2));
    let mut parent: Vec<usize> = (0..points.len()).collect();
    let mut total = 0.0;
    for (a, b, d) in edges {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra != rb {
            parent[ra] = rb;
            total += d;
        }
    }
    total
}

/// Points in the plane; half the time snapped to a 0.05 m lattice, so ties (and even duplicate
/// points) are common.
fn points(sizes: std::ops::RangeInclusive<usize>) -> impl Strategy<Value = Vec<Vec2>> {
    let free = (-1.0..1.0f64, -1.0..1.0f64).prop_map(|(x, y)| Vec2::new(x, y));
    let lattice = (0..4i32, 0..4i32).prop_map(|(i, j)| Vec2::new(i as f64, j as f64) * SIDE);
    prop_oneof![
        prop::collection::vec(free, sizes.clone()),
        prop::collection::vec(lattice, sizes),
    ]
}

/// Points with a root vertex among them.
fn points_and_root(
    sizes: std::ops::RangeInclusive<usize>,
) -> impl Strategy<Value = (Vec<Vec2>, usize)> {
    points(sizes).prop_flat_map(|p| {
        let n = p.len();
        (Just(p), 0..n)
    })
}

/// Checks that `minimum_spanning_tree(points, root)` is a spanning tree grown from `root` and
/// returns its weight.
fn checked_mst_weight(points: &[Vec2], root: usize) -> Result<f64, TestCaseError> {
    let n = points.len();
    let tree = minimum_spanning_tree(points, root);
    let pairs: Vec<_> = tree.iter().map(|e| (e.a, e.b)).collect();
    prop_assert!(is_spanning_tree(n, &pairs), "not a spanning tree: {tree:?}");
    let mut in_tree = vec![false; n];
    in_tree[root] = true;
    for e in &tree {
        prop_assert!(
            in_tree[e.a] && !in_tree[e.b],
            "{e:?} does not grow the tree from {root}"
        );
        in_tree[e.b] = true;
        prop_assert!(
            (e.length - (points[e.a] - points[e.b]).norm()).abs() < 1e-12,
            "{e:?}"
        );
    }
    Ok(tree.iter().map(|e| e.length).sum())
}

/// Line and mesh goals of 1..=7 slots.
fn layout() -> impl Strategy<Value = GoalLayout> {
    prop_oneof![
        (1usize..=7).prop_map(|n| GoalLayout::Line { n }),
        (1usize..=3)
            .prop_flat_map(|rows| (Just(rows), 1..=7 / rows))
            .prop_map(|(rows, cols)| GoalLayout::Mesh { rows, cols }),
    ]
}

fn pose(extent: f64) -> impl Strategy<Value = Pose> {
    (-extent..extent, -extent..extent, -4.0..4.0f64).prop_map(|(x, y, t)| Pose::new(x, y, t))
}

/// A goal, one random pose per slot and, half the time, the robot to grow the plan from.
fn goal_and_poses() -> impl Strategy<Value = (Goal, Vec<Pose>, Option<usize>)> {
    layout().prop_flat_map(|layout| {
        let goal = Goal::generate(&layout, SIDE);
        let n = goal.len();
        let root = prop::option::of(0..n);
        (Just(goal), prop::collection::vec(pose(0.5), n), root)
    })
}

/// A small splitmix64 generator for the QP's many probe points.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// ‖u − û‖² summed over the members.
fn qp_cost(members: &[Member<'_>], u: &[[f64; 2]]) -> f64 {
    members
        .iter()
        .zip(u)
        .map(|(m, u)| (u[0] - m.u_hat[0]).powi(2) + (u[1] - m.u_hat[1]).powi(2))
        .sum()
}

/// A probe counts as feasible when it violates no row by more than the solver's own accuracy.
const FEASIBLE_TOL: f64 = 1e-9;

/// Candidate commands for an assembly: zero, the scaled targets t·û, a straight drive of the
/// whole line, and random commands at several scales with each member's v on the side of its
/// target (the QP keeps a member in the polygon half that contains û).
fn probe_commands(members: &[Member<'_>], rng: &mut SplitMix) -> Vec<Vec<[f64; 2]>> {
    let n = members.len();
    let mut probes = vec![vec![[0.0; 2]; n]];
    for k in 0..=20 {
        let t = k as f64 / 20.0;
        probes.push(
            members
                .iter()
                .map(|m| [t * m.u_hat[0], t * m.u_hat[1]])
                .collect(),
        );
        probes.push(vec![[t * members[0].u_hat[0], 0.0]; n]);
    }
    for scale in [1.0, 0.1, 0.01, 0.001] {
        for _ in 0..100 {
            let probe = members.iter().map(|m| {
                let (v_max, omega_max) = (m.profile.v_max, m.profile.omega_max);
                let v = m.u_hat[0].signum() * rng.uniform(0.0, v_max);
                [scale * v, scale * rng.uniform(-omega_max, omega_max)]
            });
            probes.push(probe.collect());
        }
    }
    probes
}

/// One assembly member as drawn: pilot or not, and its target command û = [v, ω].
type MemberDraw = (bool, f64, f64);

/// The members of a coupled line, whether it runs side by side, where it is placed, and the
/// seed of the QP's probe points.
fn assembly() -> impl Strategy<Value = (Vec<MemberDraw>, bool, Pose, u64)> {
    let member = (any::<bool>(), -0.15..0.15f64, -3.0..3.0f64);
    (
        prop::collection::vec(member, 2..=4),
        any::<bool>(),
        pose(1.0),
        any::<u64>(),
    )
}

/// A coupled line of `draws.len()` members in the goal frame, moved rigidly to `placed_at`:
/// front to back (member k's back, point 4, meets member k + 1's front, point 1) or side by
/// side (member k's left, point 2, meets member k + 1's right, point 7).
fn coupled_line<'a>(
    draws: &[MemberDraw],
    side_by_side: bool,
    placed_at: &Pose,
    profiles: [&'a RobotProfile; 2],
) -> (Vec<Member<'a>>, Vec<PairConstraint>) {
    let (offset, point_i, point_j) = if side_by_side {
        (Vec2::new(0.0, SIDE), 2, 7)
    } else {
        (Vec2::new(-SIDE, 0.0), 4, 1)
    };
    let members = draws
        .iter()
        .enumerate()
        .map(|(k, &(is_pilot, v, omega))| {
            let at = offset * k as f64;
            Member {
                pose: placed_at.compose(&Pose::new(at.x, at.y, 0.0)),
                profile: profiles[usize::from(is_pilot)],
                u_hat: [v, omega],
            }
        })
        .collect();
    let pairs = (1..draws.len())
        .map(|k| PairConstraint {
            i: k - 1,
            point_i,
            j: k,
            point_j,
        })
        .collect();
    (members, pairs)
}

/// λ·a + (1 − λ)·b, member by member.
fn mix(a: &[[f64; 2]], b: &[[f64; 2]], lambda: f64) -> Vec<[f64; 2]> {
    let mix = |x: f64, y: f64| lambda * x + (1.0 - lambda) * y;
    a.iter()
        .zip(b)
        .map(|(a, b)| [mix(a[0], b[0]), mix(a[1], b[1])])
        .collect()
}

/// n and an n × n row-major cost matrix with entries in [0, 10].
fn cost_matrix() -> impl Strategy<Value = (usize, Vec<f64>)> {
    (1usize..=7).prop_flat_map(|n| (Just(n), prop::collection::vec(0.0..10.0f64, n * n)))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn assignment_is_optimal((n, cost) in cost_matrix()) {
        let col_of = assign_min_cost(n, &cost).expect("a finite square cost matrix");
        prop_assert_eq!(col_of.len(), n);
        prop_assert!(is_permutation(&col_of), "{col_of:?}");
        let total = |p: &[usize]| (0..n).map(|r| cost[r * n + p[r]]).sum::<f64>();
        let best = permutations(n).iter().map(|p| total(p)).fold(f64::INFINITY, f64::min);
        let got = total(&col_of);
        prop_assert!((got - best).abs() < 1e-9, "{col_of:?} costs {got}, brute force {best}");
    }

    #[test]
    fn plan_is_optimal_and_closes_the_goal((goal, poses, root_robot) in goal_and_poses()) {
        let n = goal.len();
        let body = BodyGeometry::puzzlebot();
        let options = PlanOptions { root_robot, ..PlanOptions::default() };
        let plan = plan(&goal, &poses, &body, &options).expect("a valid goal");

        prop_assert!(is_permutation(&plan.robot_of) && is_permutation(&plan.slot_of));
        for s in 0..n {
            prop_assert_eq!(plan.slot_of[plan.robot_of[s]], s);
        }
        let shifted = align_center(&goal, &poses);
        let d = |s: usize, r: usize| (shifted[s].position() - poses[r].position()).norm_squared();
        let total = |robot_of: &[usize]| (0..n).map(|s| d(s, robot_of[s])).sum::<f64>();
        let best = permutations(n).iter().map(|p| total(p)).fold(f64::INFINITY, f64::min);
        let cost = plan.assignment_cost;
        prop_assert!((cost - best).abs() < 1e-9, "assignment cost {cost}, brute force {best}");
        prop_assert!((cost - total(&plan.robot_of)).abs() < 1e-9);

        if let Some(r) = root_robot {
            prop_assert_eq!(plan.root_slot, plan.slot_of[r]);
        }
        prop_assert_eq!(plan.pairs.len(), n - 1);
        for pair in &plan.pairs {
            let pa = body.point_world(&goal.poses[pair.slot_a], pair.point_a);
            let pb = body.point_world(&goal.poses[pair.slot_b], pair.point_b);
            prop_assert!((pa - pb).norm() < 1e-9, "{pair:?}: {pa:?} vs {pb:?}");
            prop_assert_ne!(body.points[pair.point_a].gender, body.points[pair.point_b].gender);
        }
        // The pairs are a spanning tree of the slots hung from the root: every other slot is
        // the new end of exactly one pair, and the first pair starts at the root.
        let edges: Vec<_> = plan.pairs.iter().map(|p| (p.slot_a, p.slot_b)).collect();
        prop_assert!(is_spanning_tree(n, &edges), "{edges:?}");
        let mut new_ends: Vec<_> = plan.pairs.iter().map(|p| p.slot_b).collect();
        new_ends.push(plan.root_slot);
        new_ends.sort_unstable();
        prop_assert_eq!(new_ends, (0..n).collect::<Vec<_>>());
        if let Some(first) = plan.pairs.first() {
            prop_assert_eq!(first.slot_a, plan.root_slot);
        }
        // Execution order grows the tree: each pair hangs its new slot on one already built.
        let mut built = vec![plan.root_slot];
        for p in &plan.pairs {
            prop_assert!(built.contains(&p.slot_a), "{:?} before its parent: {edges:?}", p);
            built.push(p.slot_b);
        }
        let pair_sum: f64 = plan.pairs.iter().map(|p| p.slot_distance).sum();
        prop_assert!((plan.mst_weight - pair_sum).abs() < 1e-12);
        // Every slot of a lattice goal is one body length from its tree neighbour.
        let lattice = (n - 1) as f64 * SIDE;
        prop_assert!((plan.mst_weight - lattice).abs() < 1e-9, "{} vs {lattice}", plan.mst_weight);
    }

    #[test]
    fn mst_is_minimal_against_all_spanning_trees((points, root) in points_and_root(1..=6)) {
        let weight = checked_mst_weight(&points, root)?;
        let best = brute_force_mst_weight(&points);
        prop_assert!((weight - best).abs() < 1e-9, "{weight} vs brute force {best}");
    }

    #[test]
    fn mst_is_minimal_against_kruskal((points, root) in points_and_root(1..=8)) {
        let weight = checked_mst_weight(&points, root)?;
        let best = kruskal_mst_weight(&points);
        prop_assert!((weight - best).abs() < 1e-9, "{weight} vs Kruskal {best}");
    }

    #[test]
    fn assembly_qp_is_feasible_and_optimal((draws, side_by_side, placed_at, seed) in assembly()) {
        let (np, pilot) = (RobotProfile::non_pilot(), RobotProfile::pilot());
        let (members, pairs) = coupled_line(&draws, side_by_side, &placed_at, [&np, &pilot]);
        for pc in &pairs {
            let ci = np.body.point_world(&members[pc.i].pose, pc.point_i);
            let cj = np.body.point_world(&members[pc.j].pose, pc.point_j);
            prop_assert!((ci - cj).norm() < 1e-9, "the test's assembly is not coupled: {pc:?}");
        }

        let settings = QpSettings::default();
        let outcome = solve_assembly(&members, &pairs, &settings);
        let QpOutcome::Solved { u, .. } = &outcome else {
            return Err(TestCaseError::fail(format!("{outcome:?}")));
        };
        prop_assert_eq!(u.len(), members.len());
        let rows = constraint_rows(&members, &pairs, &settings);
        let violation = max_violation(&rows, u);
        prop_assert!(violation < 1e-6, "u* = {u:?} violates a row by {violation}");

        // No feasible probe may cost less than u*. The zero command satisfies every row.
        let feasible: Vec<_> = probe_commands(&members, &mut SplitMix(seed))
            .into_iter()
            .filter(|p| max_violation(&rows, p) <= FEASIBLE_TOL)
            .collect();
        prop_assert!(!feasible.is_empty());
        // Points just off u* towards each feasible probe are feasible too (the set is convex):
        // they catch a u* from which some feasible direction still descends.
        let nearby: Vec<_> = feasible
            .iter()
            .flat_map(|p| [0.5, 0.9, 0.99, 0.999].map(|lambda| mix(u, p, lambda)))
            .filter(|p| max_violation(&rows, p) <= FEASIBLE_TOL)
            .collect();
        let best = qp_cost(&members, u);
        for probe in feasible.iter().chain(&nearby) {
            let c = qp_cost(&members, probe);
            prop_assert!(c >= best - 1e-6, "{probe:?} is feasible, costs {c} < {best} of {u:?}");
        }
    }
}
