//! The two worlds where they overlap: lone robots and a coupled pair driving straight on flat
//! ground. The kinematic world (the default: fast, exact lock-step) and the physical one
//! (rapier3d, for terrain; `--physics` in the gap experiment) get the same wheel commands from
//! the same poses, and must put the robots in the same places within 10 % of the way driven
//! (the physical robots spin their wheels up and settle on them: measured 3–7 % short), agree on
//! the dead band, and keep a coupled pair at the same spacing.
//!
//! Turning is not among them: the two worlds do not agree there yet. Measured with 120/200
//! PWM for 1.5 s after 2 s straight, a non-pilot turns 0.63 rad in the kinematic world and
//! 1.8 rad in the physical one, and a pilot (four geared wheels, skid-steered) covers a quarter of
//! the way and ends turned the other way.

use puzzle_physics::{PhysicsConfig, PhysicsWorld};
use puzzle_shared::{Pose, RobotProfile};
use puzzle_world::{Pwm, World, WorldConfig};

/// The kinematic world's control tick and the physical world's step, seconds.
const TICK: f64 = 0.01;
const PHYSICS_STEP: f64 = 0.002;

/// Both worlds from `poses`, actuation noise off, touching robots coupled, after `seconds` of
/// the same `pwm`.
fn drive(poses: &[Pose], profiles: &[RobotProfile], pwm: &[Pwm], seconds: f64) -> [Vec<Pose>; 2] {
    let config = WorldConfig {
        noise: false,
        ..WorldConfig::default()
    };
    let mut kinematic = World::new(poses.to_vec(), profiles.to_vec(), config);
    let mut physical = PhysicsWorld::new(poses, profiles, PhysicsConfig::default());
    physical.couple_touching();
    for _ in 0..(seconds / TICK).round() as usize {
        kinematic.step(pwm, TICK);
        for _ in 0..(TICK / PHYSICS_STEP).round() as usize {
            physical.step(pwm, PHYSICS_STEP);
        }
    }
    assert_eq!(
        kinematic.couplings().is_empty(),
        physical.joints().is_empty(),
        "coupled in one world and not the other"
    );
    [kinematic.poses().to_vec(), physical.poses()]
}

/// One robot of `profile` from `start`, in both worlds: [`drive`] with `left`/`right` PWM.
fn lone(profile: &RobotProfile, start: Pose, left: f64, right: f64, seconds: f64) -> [Pose; 2] {
    let [k, p] = drive(
        &[start],
        std::slice::from_ref(profile),
        &both(left, right, 1),
        seconds,
    );
    [k[0], p[0]]
}

fn both(left: f64, right: f64, n: usize) -> Vec<Pwm> {
    vec![Pwm { left, right }; n]
}

/// `got` within 10 % of the way from `start` to `want`, and heading within 0.1 rad of it.
fn agrees(start: &Pose, want: &Pose, got: &Pose) -> bool {
    let way = start.distance(want);
    let off = want.distance(got);
    let turn = puzzle_shared::wrap_angle(want.theta - got.theta).abs();
    off <= 0.1 * way && turn <= 0.1
}

#[test]
fn a_lone_robot_driven_straight_ends_in_the_same_place_in_both_worlds() {
    let start = Pose::new(0.0, 0.0, 0.3);
    for profile in [RobotProfile::non_pilot(), RobotProfile::pilot()] {
        let [k, p] = lone(&profile, start, 150.0, 150.0, 3.0);
        assert!(start.distance(&k) > 0.2, "{:?} drives: {k:?}", profile.kind);
        assert!(
            agrees(&start, &k, &p),
            "{:?}: kinematic {k:?}, physical {p:?}",
            profile.kind
        );
    }
}

#[test]
fn below_the_start_up_pwm_a_robot_stands_in_both_worlds() {
    let start = Pose::new(0.0, 0.0, 0.3);
    for profile in [RobotProfile::non_pilot(), RobotProfile::pilot()] {
        let [k, p] = lone(&profile, start, 50.0, 50.0, 2.0);
        for (world, at) in [("kinematic", k), ("physical", p)] {
            assert!(
                start.distance(&at) < 0.002,
                "{:?} in the {world} world: {at:?}",
                profile.kind
            );
        }
    }
}

#[test]
fn a_coupled_pair_driven_straight_stays_coupled_at_its_spacing_in_both_worlds() {
    let np = RobotProfile::non_pilot();
    let starts = [Pose::new(0.05, 0.0, 0.0), Pose::new(0.0, 0.0, 0.0)];
    let [k, p] = drive(&starts, &[np.clone(), np], &both(180.0, 180.0, 2), 3.0);
    for r in 0..2 {
        assert!(
            agrees(&starts[r], &k[r], &p[r]),
            "robot {r}: {k:?} against {p:?}"
        );
    }
    for poses in [&k, &p] {
        assert!(
            (poses[0].distance(&poses[1]) - 0.05).abs() < 1e-3,
            "{poses:?}"
        );
    }
}
