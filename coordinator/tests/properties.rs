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
            let j = if k % 2 == 0 { i } else { 0 };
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
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            parent[ra] = rb;
            a < n && b < n && ra != rb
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

/// A goal and one random pose per slot.
fn goal_and_poses() -> impl Strategy<Value = (Goal, Vec<Pose>)> {
    layout().prop_flat_map(|layout| {
        let goal = Goal::generate(&layout, SIDE);
        let n = goal.len();
        (Just(goal), prop::collection::vec(pose(0.5), n))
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

/// One assembly member as drawn: pilot or not, and its target command û = [v, ω].
type MemberDraw = (bool, f64, f64);

fn assembly() -> impl Strategy<Value = (Vec<MemberDraw>, bool, Pose, u64)> {
    let member = (any::<bool>(), -0.15..0.15f64, -3.0..3.0f64);
    (
        prop::collection::vec(member, 2..=4),
        any::<bool>(),
        pose(1.0),
        any::<u64>(),
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn assignment_is_optimal(
        (n, cost) in (1usize..=7).prop_flat_map(|n| (Just(n), prop::collection::vec(0.0..10.0f64, n * n))),
    ) {
        let col_of = assign_min_cost(n, &cost).expect("a finite square cost matrix");
        prop_assert_eq!(col_of.len(), n);
        prop_assert!(is_permutation(&col_of), "{col_of:?}");
        let total = |p: &[usize]| (0..n).map(|r| cost[r * n + p[r]]).sum::<f64>();
        let best = permutations(n).iter().map(|p| total(p)).fold(f64::INFINITY, f64::min);
        prop_assert!((total(&col_of) - best).abs() < 1e-9, "{} vs brute force {best}", total(&col_of));
    }

    #[test]
    fn plan_is_optimal_and_closes_the_goal((goal, poses) in goal_and_poses()) {
        let n = goal.len();
        let body = BodyGeometry::puzzlebot();
        let plan = plan(&goal, &poses, &body, &PlanOptions::default()).expect("a valid goal");

        prop_assert!(is_permutation(&plan.robot_of) && is_permutation(&plan.slot_of));
        for s in 0..n {
            prop_assert_eq!(plan.slot_of[plan.robot_of[s]], s);
        }
        let shifted = align_center(&goal, &poses);
        let d = |s: usize, r: usize| (shifted[s].position() - poses[r].position()).norm_squared();
        let total = |robot_of: &[usize]| (0..n).map(|s| d(s, robot_of[s])).sum::<f64>();
        let best = permutations(n).iter().map(|p| total(p)).fold(f64::INFINITY, f64::min);
        prop_assert!((plan.assignment_cost - best).abs() < 1e-9, "{} vs {best}", plan.assignment_cost);
        prop_assert!((plan.assignment_cost - total(&plan.robot_of)).abs() < 1e-9);

        prop_assert_eq!(plan.pairs.len(), n - 1);
        let mut built = vec![plan.root_slot];
        for pair in &plan.pairs {
            let pa = body.point_world(&goal.poses[pair.slot_a], pair.point_a);
            let pb = body.point_world(&goal.poses[pair.slot_b], pair.point_b);
            prop_assert!((pa - pb).norm() < 1e-9, "{pair:?}: {pa:?} vs {pb:?}");
            prop_assert_ne!(body.points[pair.point_a].gender, body.points[pair.point_b].gender);
            // Each pair grows what is already built (the plan's documented execution order).
            prop_assert!(built.contains(&pair.slot_a), "{pair:?} after {built:?}");
            prop_assert!(!built.contains(&pair.slot_b), "{pair:?} after {built:?}");
            built.push(pair.slot_b);
        }
        let pair_sum: f64 = plan.pairs.iter().map(|p| p.slot_distance).sum();
        prop_assert!((plan.mst_weight - pair_sum).abs() < 1e-12);
        // Every slot of a lattice goal is one body length from its tree neighbour.
        prop_assert!((plan.mst_weight - (n - 1) as f64 * SIDE).abs() < 1e-9, "{}", plan.mst_weight);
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
        // A coupled line in the goal's frame, moved rigidly to `placed_at`: front to back (member
        // k's back meets member k + 1's front) or side by side (member k's left meets k + 1's right).
        let (offset, point_i, point_j) = if side_by_side {
            (Vec2::new(0.0, SIDE), 2, 7)
        } else {
            (Vec2::new(-SIDE, 0.0), 4, 1)
        };
        let members: Vec<Member<'_>> = draws
            .iter()
            .enumerate()
            .map(|(k, &(is_pilot, v, w))| {
                let at = offset * k as f64;
                Member {
                    pose: placed_at.compose(&Pose::new(at.x, at.y, 0.0)),
                    profile: if is_pilot { &pilot } else { &np },
                    u_hat: [v, w],
                }
            })
            .collect();
        let pairs: Vec<PairConstraint> = (1..members.len())
            .map(|k| PairConstraint { i: k - 1, point_i, j: k, point_j })
            .collect();
        for pc in &pairs {
            let ci = np.body.point_world(&members[pc.i].pose, pc.point_i);
            let cj = np.body.point_world(&members[pc.j].pose, pc.point_j);
            prop_assert!((ci - cj).norm() < 1e-9, "the test's assembly is not coupled");
        }

        let settings = QpSettings::default();
        let outcome = solve_assembly(&members, &pairs, &settings);
        let QpOutcome::Solved { u, .. } = &outcome else {
            return Err(TestCaseError::fail(format!("{outcome:?}")));
        };
        prop_assert_eq!(u.len(), members.len());
        let rows = constraint_rows(&members, &pairs, &settings);
        prop_assert!(max_violation(&rows, u) < 1e-6, "u* = {u:?} violates by {}", max_violation(&rows, u));

        // Probe points: zero, the scaled targets t·û, straight drives, random commands, and
        // random small moves away from u*. None that is feasible may cost less than u*.
        let best = qp_cost(&members, u);
        let u_hat: Vec<[f64; 2]> = members.iter().map(|m| m.u_hat).collect();
        let mut rng = SplitMix(seed);
        let mut probes: Vec<Vec<[f64; 2]>> = vec![vec![[0.0; 2]; members.len()]];
        for k in 0..=20 {
            let t = k as f64 / 20.0;
            probes.push(u_hat.iter().map(|&[v, w]| [t * v, t * w]).collect());
            let v = t * u_hat[0][0];
            probes.push(vec![[v, 0.0]; members.len()]);
        }
        for _ in 0..200 {
            probes.push(u_hat.iter().map(|_| [rng.uniform(-0.15, 0.15), rng.uniform(-3.0, 3.0)]).collect());
        }
        for scale in [1e-2, 1e-3, 1e-4] {
            for _ in 0..200 {
                probes.push(
                    u.iter()
                        .map(|&[v, w]| [v + scale * rng.uniform(-0.1, 0.1), w + scale * rng.uniform(-1.0, 1.0)])
                        .collect(),
                );
            }
        }
        let mut feasible = 0;
        for probe in &probes {
            if max_violation(&rows, probe) <= 0.0 {
                feasible += 1;
                let c = qp_cost(&members, probe);
                prop_assert!(c >= best - 1e-6, "{probe:?} is feasible and costs {c} < {best} of u* = {u:?}");
            }
        }
        // The zero command always satisfies every row, so at least one probe was compared.
        prop_assert!(feasible >= 1);
    }
}
