//! Formation success over seeded random starts, for both alignment laws.

use crate::util::{random_variant, shipped};
use puzzle_shared::AlignLaw;
use puzzleswarm::sim::Simulation;

struct Rate {
    formed: usize,
    collisions_in_formed: u64,
    breaks: u64,
    trials: usize,
    failures: Vec<u64>,
}

fn rate(name: &str, law: AlignLaw, trials: u64) -> Rate {
    let base = shipped(name);
    let mut r = Rate {
        formed: 0,
        collisions_in_formed: 0,
        breaks: 0,
        trials: trials as usize,
        failures: Vec::new(),
    };
    for seed in 0..trials {
        let mut s = random_variant(&base, 1000 + seed);
        s.control.law = law;
        let summary = Simulation::new(&s).expect("plans").run(|_| {});
        if summary.formed && summary.collisions == 0 {
            r.formed += 1;
        } else {
            r.failures.push(1000 + seed);
        }
        if summary.formed {
            r.collisions_in_formed += summary.collisions;
        }
        r.breaks += summary.coupling_breaks;
    }
    println!(
        "{name} law={}: formed without collision {}/{} ({:.0} %), breaks {}, failing seeds {:?}",
        law.as_str(),
        r.formed,
        r.trials,
        100.0 * r.formed as f64 / r.trials as f64,
        r.breaks,
        r.failures
    );
    r
}

fn check_default_law(name: &str) {
    let r = rate(name, AlignLaw::Staged, 50);
    assert!(
        r.formed * 100 >= 95 * r.trials,
        "{name}: only {}/{} formed without collision",
        r.formed,
        r.trials
    );
    assert_eq!(r.breaks, 0, "{name}: couplings broke");
    // The paper's law is not required to succeed, but the staged law is a departure from it
    // (README: eq. 2 rarely couples a pair), which holds only while it forms far more often
    // from the same starts: here at most half as often.
    let paper = rate(name, AlignLaw::Paper, 50);
    assert!(
        paper.formed * 2 <= r.formed,
        "{name}: the paper's law formed {}/{}, the staged law {}/{}: the departure no longer \
         pays for itself",
        paper.formed,
        paper.trials,
        r.formed,
        r.trials
    );
}

#[test]
fn mesh4_forms_from_random_starts() {
    check_default_law("mesh4");
}

#[test]
fn line4_forms_from_random_starts() {
    check_default_law("line4");
}

/// Goals and starts from the formation experiment's generators (no test seed tuned for): a
/// 3 × 3 mesh and a 9-cell random polyomino, each from crowded random starts (bodies 1 cm
/// apart, any heading). Most must form cleanly; every run must plan and never break a coupling.
#[test]
fn crowded_starts_form() {
    use puzzleswarm::formation::{Case, Shape, run_case};
    let mut formed = 0;
    let mut runs = 0;
    for shape in [Shape::Mesh, Shape::Polyomino] {
        for seed in 1..=3 {
            let r = run_case(&Case {
                shape,
                size: 9,
                seed,
                pilot_every: 0,
                time_limit_s: 300.0,
                law: AlignLaw::Staged,
            });
            println!(
                "{} seed {seed}: success {} in {:.0} s, {}/{} pairs, {} collisions, {} stalls",
                shape.name(),
                r.success,
                r.time_s,
                r.pairs_formed,
                r.pairs_goal,
                r.collisions,
                r.stalls
            );
            assert!(r.refused.is_none(), "{:?}", r.refused);
            assert_eq!(r.breaks, 0);
            runs += 1;
            formed += usize::from(r.success);
        }
    }
    assert!(
        formed * 3 >= runs * 2,
        "only {formed} of {runs} crowded starts formed"
    );
}

/// Two robots latched flush side by side out in the open (a crowd's accident), both needed
/// elsewhere in the goal: the schedule lets them go and they back off along their own headings,
/// sliding past each other (sideways a unicycle cannot go, and a turn on the spot runs a corner
/// into the neighbour), then dock. Same headings and opposite ones, a little askew.
#[test]
fn two_robots_latched_side_by_side_part_and_form() {
    use puzzle_shared::Scenario;
    for heading in [-0.78, -0.74, 2.36, 2.40] {
        let text = format!(
            r#"
name = "side-by-side"
[goal]
layout = "line"
n = 3
[world]
seed = 1
time_limit_s = 120.0
control_rate_hz = 100.0
[[robot]]
id = 1
kind = "non-pilot"
start = [0.0, 0.0, 0.0]
[[robot]]
id = 2
kind = "non-pilot"
start = [0.6, 0.5, -0.78]
[[robot]]
id = 3
kind = "non-pilot"
start = [0.6367, 0.5367, {heading}]
"#
        );
        let scenario = Scenario::from_toml(&text, "side-by-side").expect("the scenario parses");
        let mut sim = Simulation::new(&scenario).expect("it plans");
        let summary = sim.run(|_| {});
        assert!(
            summary.formed && summary.coupling_breaks == 0,
            "heading {heading}: {} of {} pairs, stalls {:?}",
            summary.pairs_formed,
            summary.pairs_goal,
            summary.stalls
        );
        assert!(
            summary.releases > 0,
            "heading {heading}: the two latched and were let go"
        );
    }
}
