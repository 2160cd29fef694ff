//! Goals with pilots beyond the root: each is carried to its slot by a non-pilot that first
//! docks to it where it stands (the pilot's wheels stay below their dead band while the
//! non-pilot pushes), from starts and pilot slots no test seed was tuned for.

use crate::util::random_variant;
use puzzle_shared::{AlignLaw, Scenario};
use puzzleswarm::sim::Simulation;

/// Three robots in a line with a pilot at each end: the first goal the former schedule could
/// never form (once the middle robot docked to the root, nothing could bring the other pilot).
fn line_with_pilots_at_both_ends() -> Scenario {
    let text = r#"
        name = "line3-two-pilots"
        [goal]
        layout = "line"
        n = 3
        pilot_slots = [0, 2]
    "#;
    with_two_pilots(text, "")
}

/// A scenario of `goal` (its name and `[goal]` table) with two pilots and a non-pilot, and
/// `more` robots: seed 5, 300 s.
fn with_two_pilots(goal: &str, more: &str) -> Scenario {
    let robots = r#"
        [world]
        seed = 5
        time_limit_s = 300.0
        [[robot]]
        id = 1
        kind = "pilot"
        start = [0.0, 0.0, 0.0]
        [[robot]]
        id = 2
        kind = "pilot"
        start = [0.3, 0.25, 1.0]
        [[robot]]
        id = 3
        kind = "non-pilot"
        start = [0.25, -0.25, -1.0]
    "#;
    let text = format!("{goal}{robots}{more}");
    Scenario::from_toml(&text, "two-pilots").expect("a valid scenario")
}

#[test]
fn a_pilot_at_either_end_of_a_line_is_carried_in() {
    let base = line_with_pilots_at_both_ends();
    for seed in 1..=4 {
        let s = random_variant(&base, seed);
        let summary = Simulation::new(&s).expect("plans").run(|_| {});
        println!(
            "seed {seed}: formed {} in {:.0} s, {} breaks, {} stalls",
            summary.formed,
            summary.sim_time_s,
            summary.coupling_breaks,
            summary.stalls.len()
        );
        assert!(summary.formed, "seed {seed}: {summary:?}");
        assert_eq!(summary.coupling_breaks, 0, "seed {seed}");
    }
}

/// A column of four side by side (each slot's neighbours at its sides only), pilots in the
/// first two: the root pilot stands still and the other has no neighbour in front or behind to
/// carry it in a unit. A tug (a free non-pilot whose own slot is still empty) docks to its back,
/// pushes it in by its lane and lets go, and then takes its own slot. Before tugs no robot could
/// carry that pilot and the swarm stood still: this goal never formed.
#[test]
fn a_pilot_with_neighbours_only_at_its_sides_is_pushed_in_by_a_tug_that_lets_go() {
    let text = r#"
        name = "column4-two-pilots"
        [goal]
        layout = "poses"
        poses = [[0.0, 0.0, 0.0], [0.0, -0.05, 0.0], [0.0, -0.10, 0.0], [0.0, -0.15, 0.0]]
        pilot_slots = [0, 1]
    "#;
    let more = r#"
        [[robot]]
        id = 4
        kind = "non-pilot"
        start = [-0.25, -0.2, 2.0]
    "#;
    let base = with_two_pilots(text, more);
    for seed in 11..=14 {
        let s = random_variant(&base, seed);
        let summary = Simulation::new(&s).expect("plans").run(|_| {});
        println!(
            "seed {seed}: formed {} in {:.0} s, {} releases, {} breaks, {} stalls",
            summary.formed,
            summary.sim_time_s,
            summary.releases,
            summary.coupling_breaks,
            summary.stalls.len()
        );
        assert!(summary.formed, "seed {seed}: {summary:?}");
        assert_eq!(summary.coupling_breaks, 0, "seed {seed}");
        // The tug's coupling with the pilot is none of the goal's: it was let go.
        assert!(
            summary.releases >= 1,
            "seed {seed}: the tug never let go: {summary:?}"
        );
    }
}

/// 16-robot lines and meshes with two pilots at random slots from crowded random starts (the
/// formation experiment's generator, seeds 1–3). Measured: 5 of the 6 form within the limit;
/// none may break a coupling, be refused, or form fewer than half of them.
#[test]
fn pilots_at_random_slots_form_from_crowded_starts() {
    use puzzleswarm::formation::{Case, Shape, run_case};
    let (mut formed, mut runs) = (0, 0);
    for shape in [Shape::Line, Shape::Mesh] {
        for seed in 1..=3 {
            let r = run_case(&Case {
                shape,
                size: 16,
                seed,
                pilot_every: 8,
                time_limit_s: 300.0,
                law: AlignLaw::Staged,
            });
            println!(
                "{} seed {seed}: {} pilots, success {} in {:.0} s, {}/{} pairs, {} stalls",
                shape.name(),
                r.pilots,
                r.success,
                r.time_s,
                r.pairs_formed,
                r.pairs_goal,
                r.stalls
            );
            assert!(r.refused.is_none(), "{:?}", r.refused);
            assert_eq!(r.pilots, 2);
            assert_eq!(r.breaks, 0);
            runs += 1;
            formed += usize::from(r.success);
        }
    }
    assert!(formed * 2 >= runs, "only {formed} of {runs} formed");
}
