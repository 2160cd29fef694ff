//! Property tests of the agent's pure maps: the §V PWM mapping keeps every wheel off or inside
//! the start-up band, realises any command the bands allow exactly, and is never beaten by another
//! admissible wheel pair in its weighted cost; the leader mimic hands a same-heading follower the
//! leader's own command.

use proptest::prelude::*;
use puzzle_agent::mimic;
use puzzle_agent::pwm::{PwmWeights, map_to_pwm, pwm_to_velocity};
use puzzle_shared::{Pose, RobotProfile};

fn profile() -> impl Strategy<Value = RobotProfile> {
    prop_oneof![Just(RobotProfile::non_pilot()), Just(RobotProfile::pilot())]
}

/// One admissible wheel command for `p`: off, or ±[m_min, m_max].
fn admissible_wheel(p: &RobotProfile) -> impl Strategy<Value = f64> + use<> {
    let (lo, hi) = (p.m_min, p.m_max);
    prop_oneof![Just(0.0), lo..=hi, -hi..=-lo]
}

/// A profile with an admissible (left, right) wheel pair.
fn profile_and_wheels() -> impl Strategy<Value = (RobotProfile, f64, f64)> {
    profile().prop_flat_map(|p| {
        let (l, r) = (admissible_wheel(&p), admissible_wheel(&p));
        (Just(p), l, r)
    })
}

/// A profile with 32 admissible (left, right) wheel pairs to compare a mapping against.
fn profile_and_rivals() -> impl Strategy<Value = (RobotProfile, Vec<(f64, f64)>)> {
    profile().prop_flat_map(|p| {
        let pair = (admissible_wheel(&p), admissible_wheel(&p));
        (Just(p), prop::collection::vec(pair, 32))
    })
}

/// The §V least-squares cost of wheels (left, right) for the command (v, ω).
fn weighted_cost(p: &RobotProfile, w: PwmWeights, v: f64, omega: f64, l: f64, r: f64) -> f64 {
    let (rv, rw) = pwm_to_velocity(p, l, r);
    w.mu_v * (rv - v).powi(2) + w.mu_omega * (rw - omega).powi(2)
}

fn is_admissible(p: &RobotProfile, m: f64) -> bool {
    m == 0.0 || (p.m_min - 1e-9..=p.m_max + 1e-9).contains(&m.abs())
}

fn pose() -> impl Strategy<Value = Pose> {
    (-1.0..1.0f64, -1.0..1.0f64, -4.0..4.0f64).prop_map(|(x, y, t)| Pose::new(x, y, t))
}

#[test]
fn in_band_example_is_realised_exactly() {
    let p = RobotProfile::non_pilot();
    let (l, r) = map_to_pwm(&p, 0.06, 0.284, PwmWeights::for_profile(&p));
    let (v, omega) = pwm_to_velocity(&p, l, r);
    assert!(
        (v - 0.06).abs() < 1e-9 && (omega - 0.284).abs() < 1e-9,
        "{l} {r} -> {v} {omega}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn wheels_are_off_or_inside_the_band(p in profile(), v in -0.6..0.6f64, omega in -4.0..4.0f64) {
        let (l, r) = map_to_pwm(&p, v, omega, PwmWeights::for_profile(&p));
        prop_assert!(is_admissible(&p, l) && is_admissible(&p, r), "({v}, {omega}) -> {l} {r}");
    }

    #[test]
    fn commands_the_bands_allow_are_realised_exactly((p, l, r) in profile_and_wheels()) {
        let (v, omega) = pwm_to_velocity(&p, l, r);
        let (ml, mr) = map_to_pwm(&p, v, omega, PwmWeights::for_profile(&p));
        let (rv, rw) = pwm_to_velocity(&p, ml, mr);
        prop_assert!((rv - v).abs() < 1e-9, "({v}, {omega}) from {l} {r} -> {ml} {mr}");
        prop_assert!((rw - omega).abs() < 1e-9, "({v}, {omega}) from {l} {r} -> {ml} {mr}");
    }

    #[test]
    fn mapping_is_never_beaten_by_an_admissible_pair(
        (p, rivals) in profile_and_rivals(),
        v in -0.6..0.6f64,
        omega in -4.0..4.0f64,
    ) {
        let w = PwmWeights::for_profile(&p);
        let (ml, mr) = map_to_pwm(&p, v, omega, w);
        let best = weighted_cost(&p, w, v, omega, ml, mr);
        let off = weighted_cost(&p, w, v, omega, 0.0, 0.0);
        prop_assert!(best <= off + 1e-12, "({v}, {omega}) -> {ml} {mr}: {best} > off {off}");
        // Small moves of each wheel probe local optimality; the random rivals probe other bands.
        let nudges = [-1.0, -1e-3, 0.0, 1e-3, 1.0];
        let nearby = nudges.iter().flat_map(|&dl| nudges.map(|dr| (ml + dl, mr + dr)));
        let admissible = |&(l, r): &(f64, f64)| is_admissible(&p, l) && is_admissible(&p, r);
        for (l, r) in rivals.into_iter().chain(nearby.filter(admissible)) {
            let other = weighted_cost(&p, w, v, omega, l, r);
            prop_assert!(
                best <= other + 1e-12,
                "({v}, {omega}) -> {ml} {mr} costs {best}, but {l} {r} costs {other}"
            );
        }
    }

    #[test]
    fn same_heading_follower_mimics_a_straight_leader(
        leader in pose(),
        follower_x in -1.0..1.0f64,
        follower_y in -1.0..1.0f64,
        v in -0.5..0.5f64,
    ) {
        let follower = Pose::new(follower_x, follower_y, leader.theta);
        let u = mimic(&leader, [v, 0.0], &follower);
        prop_assert!((u[0] - v).abs() < 1e-12 && u[1] == 0.0, "{u:?} for v = {v}");
    }

    #[test]
    fn leader_mimicking_itself_keeps_its_command(
        leader in pose(),
        v in -0.5..0.5f64,
        omega in -3.0..3.0f64,
    ) {
        let u = mimic(&leader, [v, omega], &leader);
        prop_assert!((u[0] - v).abs() < 1e-12 && u[1] == omega, "{u:?} for ({v}, {omega})");
    }
}
