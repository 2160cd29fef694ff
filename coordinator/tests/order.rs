//! The build order against a brute-force blocking check, on random polyominoes and rings: the
//! planned order, and every parallel schedule that keeps its constraints, fills every slot.

use proptest::prelude::*;
use puzzle_coordinator::order::{
    BuildOrder, LaneParams, build_order, build_order_from_any, first_walled_in,
};
use puzzle_shared::{BodyGeometry, Goal, Pose};

fn goal_of(cells: &[(i32, i32)]) -> Goal {
    Goal {
        poses: cells
            .iter()
            .map(|&(c, r)| Pose::new(-0.05 * c as f64, -0.05 * r as f64, 0.0))
            .collect(),
    }
}

/// A random polyomino of `n` cells grown from one, from a seed (SplitMix64).
fn polyomino(n: usize, mut seed: u64) -> Vec<(i32, i32)> {
    let mut next = move || {
        seed = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = seed;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    let mut out = vec![(0, 0)];
    while out.len() < n {
        let (c, r) = out[(next() % out.len() as u64) as usize];
        let (dc, dr) = [(1, 0), (-1, 0), (0, 1), (0, -1)][(next() % 4) as usize];
        if !out.contains(&(c + dc, r + dr)) {
            out.push((c + dc, r + dr));
        }
    }
    out
}

/// A hollow k × k ring (k ≥ 3), or one with walls `w` cells thick.
fn ring(k: i32, w: i32) -> Vec<(i32, i32)> {
    (0..k)
        .flat_map(|r| (0..k).map(move |c| (c, r)))
        .filter(|&(c, r)| r < w || c < w || r >= k - w || c >= k - w)
        .collect()
}

/// A schedule that keeps the constraints: at every step, a random slot whose `after` are all
/// placed (what a parallel schedule may finish next, in any order).
fn random_schedule(order: &BuildOrder, mut pick: impl FnMut(usize) -> usize) -> Vec<usize> {
    let n = order.order.len();
    let mut placed = vec![false; n];
    placed[order.order[0]] = true;
    let mut out = vec![order.order[0]];
    while out.len() < n {
        let ready: Vec<usize> = (0..n)
            .filter(|&s| !placed[s] && order.after[s].iter().all(|&t| placed[t]))
            .collect();
        assert!(!ready.is_empty(), "the constraints deadlock");
        let s = ready[pick(ready.len())];
        placed[s] = true;
        out.push(s);
    }
    out
}

fn check(cells: &[(i32, i32)], root: usize, seed: u64) -> Result<(), TestCaseError> {
    let body = BodyGeometry::puzzlebot();
    let params = LaneParams::default();
    let goal = goal_of(cells);
    // The planner grows the goal from the given root where it can, else from another slot.
    let order = build_order_from_any(&goal, &body, root, &params)
        .map_err(|e| TestCaseError::fail(format!("{cells:?}: {e}")))?;
    check_order(&goal, &order, seed)
}

/// The order, and a random schedule that keeps its constraints, pass the brute-force check.
fn check_order(goal: &Goal, order: &BuildOrder, seed: u64) -> Result<(), TestCaseError> {
    let body = BodyGeometry::puzzlebot();
    let params = LaneParams::default();
    prop_assert_eq!(first_walled_in(goal, &body, &order.order, &params), None);
    let mut state = seed | 1;
    let schedule = random_schedule(order, |k| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % k as u64) as usize
    });
    prop_assert_eq!(
        first_walled_in(goal, &body, &schedule, &params),
        None,
        "a schedule keeping the constraints walled a slot in: {:?}",
        schedule
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Some random polyominoes cannot be built one robot at a time from any root (single-cell
    /// notches in every order; they need sub-assemblies): those the planner refuses, with a
    /// clear error; every order it does return is checked.
    #[test]
    fn random_polyominoes_build_or_are_refused(n in 2usize..=64, seed in any::<u64>(), root in any::<prop::sample::Index>()) {
        let cells = polyomino(n, seed);
        let goal = goal_of(&cells);
        match build_order_from_any(&goal, &BodyGeometry::puzzlebot(), root.index(n), &LaneParams::default()) {
            Ok(order) => check_order(&goal, &order, seed)?,
            Err(e) => prop_assert!(e.to_string().contains("cannot be built one robot at a time"), "{e}"),
        }
    }

    #[test]
    fn rings_build(k in 3i32..=17, thick in any::<bool>(), seed in any::<u64>(), root in any::<prop::sample::Index>()) {
        let w = if thick && k >= 5 { 2 } else { 1 };
        let cells = ring(k, w);
        prop_assume!(cells.len() <= 64);
        check(&cells, root.index(cells.len()), seed)?;
    }
}

/// How often random polyominoes plan, over fixed seeds: most do (the rest need sub-assemblies).
#[test]
fn most_random_polyominoes_plan() {
    let body = BodyGeometry::puzzlebot();
    let (mut planned, mut total) = (0, 0);
    for seed in 0..60u64 {
        let n = 2 + (seed as usize * 7) % 63;
        let goal = goal_of(&polyomino(n, seed));
        total += 1;
        if let Ok(order) = build_order_from_any(&goal, &body, 0, &LaneParams::default()) {
            check_order(&goal, &order, seed).unwrap();
            planned += 1;
        }
    }
    println!("{planned} of {total} random polyominoes (2–64 cells) plan one robot at a time");
    assert!(planned * 10 >= total * 9, "only {planned} of {total} plan");
}

#[test]
fn meshes_and_long_lines_build_from_every_root_tried() {
    for (rows, cols) in [(1, 16), (2, 8), (4, 4), (8, 8)] {
        let cells: Vec<(i32, i32)> = (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (c, r)))
            .collect();
        for root in [0, cells.len() / 2, cells.len() - 1] {
            let body = BodyGeometry::puzzlebot();
            let order = build_order(&goal_of(&cells), &body, root, &LaneParams::default());
            assert!(order.is_ok(), "{rows} × {cols} from slot {root}: {order:?}");
            check(&cells, root, 7).unwrap();
        }
    }
}

#[test]
fn the_brute_force_check_finds_a_walled_in_slot() {
    // A 3 × 3 mesh filled row by row along the heading: the middle of each later row has placed
    // neighbours on both sides of its lane, or a placed slot in it.
    let body = BodyGeometry::puzzlebot();
    let goal = goal_of(&ring(3, 2));
    let params = LaneParams::default();
    let rows_first: Vec<usize> = (0..9).collect();
    assert!(first_walled_in(&goal, &body, &rows_first, &params).is_some());
}
