//! The build order against a brute-force blocking check, on random polyominoes and rings: the
//! planned order, and every parallel schedule that keeps its constraints, fills every slot.

use proptest::prelude::*;
use puzzle_coordinator::order::{
    BuildOrder, LaneParams, adjacency, build_order, build_order_from_any, build_order_with_pilots,
    build_order_with_tugs, first_walled_in, obstructs,
};
use puzzle_shared::geometry::penetration;
use puzzle_shared::goal::coincident_points;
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

/// [`random_schedule`] with its picks drawn by xorshift from `seed`.
fn seeded_schedule(order: &BuildOrder, seed: u64) -> Vec<usize> {
    let mut state = seed | 1;
    random_schedule(order, |k| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % k as u64) as usize
    })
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
    let schedule = seeded_schedule(order, seed);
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

/// A hollow ring's slots whose heading axis crosses their wall arrive from outside: a robot
/// sent in through the hollow must find a way round into it, and later slots close it off.
#[test]
fn a_rings_slots_across_their_wall_arrive_from_outside() {
    let body = BodyGeometry::puzzlebot();
    for k in [4, 6, 10] {
        let cells = ring(k, 1);
        let goal = goal_of(&cells);
        let centre = puzzle_coordinator::order::centre(&goal.poses);
        let order = build_order(&goal, &body, 0, &LaneParams::default()).unwrap();
        let reach = goal
            .poses
            .iter()
            .map(|p| (p.x - centre.x).abs())
            .fold(0.0, f64::max);
        let mut across = 0;
        for (s, p) in goal.poses.iter().enumerate() {
            let out = p.position() - centre;
            let radial = out.dot(&p.heading());
            // Slots on the two walls the heading axis (x) crosses, corners included.
            if (out.x.abs() - reach).abs() > 1e-9 || s == order.order[0] {
                continue;
            }
            across += 1;
            // Arriving forward (+1) the robot comes from behind the slot: outside when the
            // slot's heading points in toward the centre.
            assert!(
                order.approach[s] * radial < 0.0,
                "{k} × {k} ring, slot {s} at {out:?}: arrives by {} from inside",
                order.approach[s]
            );
        }
        assert!(
            across >= 2 * k as usize - 1,
            "{k} × {k}: {across} slots checked"
        );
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

/// Brute-force check of an order with pilot units: walking `sequence` (a slot of a unit stands
/// for the whole unit; the unit's second slot, placed off the goal, is skipped), every arrival
/// touches a placed slot, has a lane (one direction for all its slots) that no placed slot
/// obstructs, and has no placed slot on both its sides. Every pilot but the root's arrives in a
/// unit with a non-pilot in front of or behind it. Returns the first slot that fails.
fn first_unit_walled_in(
    goal: &Goal,
    order: &BuildOrder,
    pilot: &[bool],
    sequence: &[usize],
) -> Option<usize> {
    let body = BodyGeometry::puzzlebot();
    let params = LaneParams::default();
    let n = goal.len();
    let adj = adjacency(goal, &body);
    let rel = |a: usize, b: usize| goal.poses[a].relative(&goal.poses[b]);
    let mut placed = vec![false; n];
    for (k, &s) in sequence.iter().enumerate() {
        if k == 0 {
            placed[s] = true;
            continue;
        }
        // A unit's second slot is placed with its first.
        if placed[s] || order.unit[s].is_some_and(|o| order.parent[s] == o) {
            continue;
        }
        let cells: Vec<usize> = std::iter::once(s).chain(order.unit[s]).collect();
        if let [a, b] = cells[..] {
            let q = rel(a, b);
            let fore_aft = q.y.abs() < 0.25 * q.x.abs();
            if !(pilot[a] ^ pilot[b]) || !fore_aft {
                return Some(s);
            }
        } else if pilot[s] {
            return Some(s);
        }
        let touches = cells.iter().any(|&c| adj[c].iter().any(|&t| placed[t]));
        let lane_free = [1.0, -1.0].iter().any(|&dir| {
            cells.iter().all(|&c| {
                (0..n).all(|o| {
                    !placed[o]
                        || !obstructs(&body, &goal.poses[c], dir, 3.0, &goal.poses[o], &params)
                })
            })
        });
        let notched = [1.0, -1.0].iter().all(|&side| {
            cells.iter().any(|&c| {
                adj[c].iter().any(|&t| {
                    let q = rel(c, t);
                    placed[t] && !cells.contains(&t) && q.y * side > 2.0 * q.x.abs()
                })
            })
        });
        if !touches || !lane_free || notched {
            return Some(s);
        }
        for c in cells {
            placed[c] = true;
        }
    }
    None
}

/// Random pilot slots (about one in `every`), never the root's.
fn pilots_of(n: usize, root: usize, every: u64, mut seed: u64) -> Vec<bool> {
    (0..n)
        .map(|s| {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            s == root || (seed >> 33).is_multiple_of(every)
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// With pilots at random slots, every order the planner returns brings each pilot but the
    /// root's in a unit with a non-pilot along its axis, and neither the order nor a random
    /// schedule that keeps its constraints walls a unit or a slot in. Goals whose pilots cannot
    /// all be carried are refused (the schedule then falls back on the order with tugs).
    #[test]
    fn pilot_units_never_wall_a_slot_in(n in 2usize..=64, seed in any::<u64>(), every in 3u64..=8) {
        let cells = polyomino(n, seed);
        let goal = goal_of(&cells);
        let pilot = pilots_of(n, 0, every, seed);
        let body = BodyGeometry::puzzlebot();
        if let Ok(order) = build_order_with_pilots(&goal, &body, 0, &pilot, &LaneParams::default()) {
            prop_assert_eq!(first_unit_walled_in(&goal, &order, &pilot, &order.order), None, "{:?}", order.order);
            let schedule = seeded_schedule(&order, seed);
            prop_assert_eq!(first_unit_walled_in(&goal, &order, &pilot, &schedule), None, "{:?}", schedule);
        }
    }
}

#[test]
fn a_pilot_at_the_end_of_a_line_arrives_with_its_neighbour() {
    // Pilots at both ends, the root at one: the other pilot cannot dock alone, and once the
    // middle slot were placed, nothing could carry it. Planned as a unit, the middle robot
    // docks to the pilot first and the two arrive together.
    let body = BodyGeometry::puzzlebot();
    let goal = goal_of(&[(0, 0), (1, 0), (2, 0)]);
    let pilot = [true, false, true];
    let order = build_order_with_pilots(&goal, &body, 0, &pilot, &LaneParams::default()).unwrap();
    assert_eq!(order.order, vec![0, 1, 2]);
    assert_eq!(order.unit, vec![None, Some(2), Some(1)]);
    assert_eq!(order.parent[1], 0, "the carrier docks to the placed root");
    assert_eq!(
        order.parent[2], 1,
        "the pilot's pair is made inside the unit"
    );
    assert!(order.after[2].is_empty(), "made wherever the pilot stands");
    assert_eq!(
        first_unit_walled_in(&goal, &order, &pilot, &order.order),
        None
    );
    // Without the unit the same pilot would have to arrive on its own.
    assert_eq!(
        first_unit_walled_in(
            &goal,
            &build_order(&goal, &body, 0, &LaneParams::default()).unwrap(),
            &pilot,
            &[0, 1, 2]
        ),
        Some(2)
    );
    // A pilot whose only neighbours are the root and a slot beside it has no carrier.
    let corner = goal_of(&[(0, 0), (1, 0), (1, 1)]);
    assert!(
        build_order_with_pilots(
            &corner,
            &body,
            0,
            &[true, true, false],
            &LaneParams::default()
        )
        .is_err()
    );
}

/// How often random polyominoes with one pilot in eight (at random slots) plan with every pilot
/// carried, over fixed seeds: a quarter (15 of 60 when measured). A pilot whose slot has no
/// neighbour in front or behind cannot be carried, and one such pilot sends the whole goal back
/// to the order without units; the floor here guards against that getting worse.
#[test]
fn most_goals_with_random_pilots_plan_with_units() {
    let body = BodyGeometry::puzzlebot();
    let (mut planned, mut total) = (0, 0);
    for seed in 0..60u64 {
        let n = 4 + (seed as usize * 7) % 61;
        let goal = goal_of(&polyomino(n, seed));
        let pilot = pilots_of(n, 0, 8, seed);
        if build_order(&goal, &body, 0, &LaneParams::default()).is_err() {
            continue;
        }
        total += 1;
        if let Ok(order) = build_order_with_pilots(&goal, &body, 0, &pilot, &LaneParams::default())
        {
            assert_eq!(
                first_unit_walled_in(&goal, &order, &pilot, &order.order),
                None
            );
            planned += 1;
        }
    }
    println!(
        "{planned} of {total} buildable random polyominoes (4–64 cells, one pilot in eight) plan with every pilot carried"
    );
    assert!(
        planned * 5 >= total,
        "only {planned} of {total} plan with units"
    );
}

/// [`obstructs`] as a plain sweep: every sample from the slot outward, each tested with the
/// shared geometry's own functions.
fn obstructs_by_plain_sweep(
    body: &BodyGeometry,
    slot: &Pose,
    dir: f64,
    reach: f64,
    other: &Pose,
    params: &LaneParams,
) -> bool {
    let back = -slot.heading() * dir;
    let rel = other.position() - slot.position();
    let along = rel.dot(&back);
    let lateral = (rel - back * along).norm();
    let r2 = 2.0 * body.circumradius() + params.catch_radius;
    if lateral > r2 || along < -r2 || along > reach + r2 {
        return false;
    }
    let other_outline = body.outline_world(other);
    let hi = (along + r2).min(reach);
    let mut d = ((along - r2).max(params.step) / params.step).ceil() * params.step;
    while d <= hi + 1e-12 {
        let p = Pose::new(slot.x + back.x * d, slot.y + back.y * d, slot.theta);
        let crossing = penetration(&body.outline_world(&p), &other_outline)
            .is_some_and(|x| x > params.penetration_tol);
        let catching = d >= params.catch_free_from
            && !coincident_points(body, &p, other, params.catch_radius).is_empty();
        if crossing || catching {
            return true;
        }
        d += params.step;
    }
    false
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The lane test, which tries the samples nearest the other body first and skips the
    /// geometry where the bodies are too far apart to meet, says what the plain sweep says:
    /// bodies on the lattice (as in a goal), off it by a little (near every threshold), any
    /// heading.
    #[test]
    fn the_lane_test_is_the_plain_sweep(
        cells in prop::collection::vec((-6i32..=6, -2i32..=2), 1..12),
        offsets in prop::collection::vec((-0.012..0.012f64, -0.012..0.012f64, -0.3..0.3f64), 12),
        on_lattice in prop::bool::ANY,
        theta in -3.2..3.2f64,
        dir in prop::sample::select(vec![1.0, -1.0]),
        reach in 0.05..0.4f64,
    ) {
        let body = BodyGeometry::puzzlebot();
        let params = LaneParams::default();
        let frame = Pose::new(0.3, -0.2, theta);
        let slot = frame.compose(&Pose::new(0.0, 0.0, 0.0));
        for (&(c, r), &(dx, dy, dt)) in cells.iter().zip(&offsets) {
            let (dx, dy, dt) = if on_lattice { (0.0, 0.0, 0.0) } else { (dx, dy, dt) };
            let local = Pose::new(0.05 * c as f64 + dx, 0.05 * r as f64 + dy, dt);
            let other = frame.compose(&local);
            prop_assert_eq!(
                obstructs(&body, &slot, dir, reach, &other, &params),
                obstructs_by_plain_sweep(&body, &slot, dir, reach, &other, &params),
                "{:?} in the lane of {:?}, direction {}", other, slot, dir
            );
        }
    }
}

/// The first pilot slot (but the root's) of `sequence` placed when no non-pilot slot is left
/// unplaced: nobody is then free to push it in (a tug is a free non-pilot whose own slot is
/// not placed yet).
fn first_without_a_tug(pilot: &[bool], sequence: &[usize]) -> Option<usize> {
    let mut placed = vec![false; pilot.len()];
    for (k, &s) in sequence.iter().enumerate() {
        placed[s] = true;
        let tug_left = (0..pilot.len()).any(|t| !pilot[t] && !placed[t]);
        if k > 0 && pilot[s] && !tug_left {
            return Some(s);
        }
    }
    None
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Without units, every pilot but the root's is pushed in by a tug: neither the order nor a
    /// random schedule that keeps its constraints walls a slot in or places a pilot with no
    /// non-pilot left to push it.
    #[test]
    fn pilots_without_units_always_have_a_tug_left(n in 2usize..=64, seed in any::<u64>(), every in 2u64..=8) {
        let cells = polyomino(n, seed);
        let goal = goal_of(&cells);
        let pilot = pilots_of(n, 0, every, seed);
        prop_assume!(pilot.iter().any(|&p| !p));
        let body = BodyGeometry::puzzlebot();
        if let Ok(order) = build_order_with_tugs(&goal, &body, 0, &pilot, &LaneParams::default()) {
            prop_assert!(order.unit.iter().all(Option::is_none));
            check_order(&goal, &order, seed)?;
            prop_assert_eq!(first_without_a_tug(&pilot, &order.order), None, "{:?}", order.order);
            for salt in 1..4u64 {
                let schedule = seeded_schedule(&order, seed ^ salt.wrapping_mul(0x9e37_79b9_7f4a_7c15));
                prop_assert_eq!(first_without_a_tug(&pilot, &schedule), None, "{:?}", schedule);
            }
        }
    }
}

#[test]
fn two_pilots_that_share_their_one_partner_are_pushed_in_before_the_last_non_pilot() {
    // A 2 x 4 mesh grown from slot 0, pilots at 4, 6 and 7 of the second row: 4 and 6 could
    // only arrive with slot 5 (7 is a pilot), so no order with units exists. Without units,
    // the order keeps a non-pilot's slot for after every pilot's.
    let body = BodyGeometry::puzzlebot();
    let cells: Vec<(i32, i32)> = (0..2).flat_map(|r| (0..4).map(move |c| (c, r))).collect();
    let goal = goal_of(&cells);
    let mut pilot = vec![false; 8];
    for s in [0, 4, 6, 7] {
        pilot[s] = true;
    }
    let params = LaneParams::default();
    assert!(build_order_with_pilots(&goal, &body, 0, &pilot, &params).is_err());
    let order = build_order_with_tugs(&goal, &body, 0, &pilot, &params).unwrap();
    assert_eq!(first_walled_in(&goal, &body, &order.order, &params), None);
    let last = *order.order.last().unwrap();
    assert!(!pilot[last], "{:?}", order.order);
    for p in [4, 6, 7] {
        let mut waits = order.after[last].clone();
        let mut seen = [false; 8];
        while let Some(t) = waits.pop() {
            if !std::mem::replace(&mut seen[t], true) {
                waits.extend(order.after[t].iter().copied());
            }
        }
        assert!(
            seen[p],
            "slot {last} waits for pilot {p}: {:?}",
            order.after
        );
    }
    // The order without pilots builds the pilots last here.
    let plain = build_order(&goal, &body, 0, &params).unwrap();
    assert_eq!(
        first_without_a_tug(&pilot, &plain.order),
        Some(*plain.order.last().unwrap())
    );
}
