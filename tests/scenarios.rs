//! Every shipped scenario forms (and runs its whole sequence), with no coupling breaks; a run is
//! deterministic for its seed.

use crate::util::{shipped, shipped_names};
use puzzleswarm::sim::Simulation;

#[test]
fn every_shipped_scenario_forms_without_breaks() {
    let names = shipped_names();
    assert!(
        names.len() >= 5,
        "expected the five shipped scenarios, found {names:?}"
    );
    for name in names {
        let s = shipped(&name);
        let summary = Simulation::new(&s).expect("plans").run(|_| {});
        println!(
            "{name}: formed {} in {:.1} s, collisions {}",
            summary.formed, summary.sim_time_s, summary.collisions
        );
        assert!(summary.formed, "{name} did not form: {summary:?}");
        assert!(
            summary.completed,
            "{name} did not finish its sequence: {summary:?}"
        );
        assert_eq!(summary.coupling_breaks, 0, "{name}: couplings broke");
        assert_eq!(summary.pairs_formed, summary.pairs_goal);
    }
}

#[test]
fn same_seed_same_run_and_other_seed_other_run() {
    let s = shipped("mesh4");
    let a = Simulation::new(&s).unwrap().run(|_| {});
    let b = Simulation::new(&s).unwrap().run(|_| {});
    assert_eq!(a, b, "a run must be repeatable bit for bit");
    let mut other = s.clone();
    other.world.seed += 1;
    let c = Simulation::new(&other).unwrap().run(|_| {});
    assert_ne!(
        a.final_poses, c.final_poses,
        "the seed drives the actuation noise"
    );
}

#[test]
fn every_shipped_scenario_written_out_reads_back_the_same() {
    for name in shipped_names() {
        let s = shipped(&name);
        let again = puzzle_shared::Scenario::from_toml(&s.to_toml(), &name).expect("reads back");
        assert_eq!(again, s, "{name}");
    }
}
