//! The two worlds where they overlap: lone robots and a coupled pair on flat ground. The
//! kinematic world (the default: fast, exact lock-step) and the physical one (rapier3d, for
//! terrain; `--physics` in the gap experiment) get the same wheel commands from the same poses,
//! and must put the robots in the same places within 10 % of the way driven (the physical robots
//! spin their wheels up and settle on them: measured 3–7 % short driving straight), agree on the
//! dead band, keep a coupled pair at the same spacing, and end a non-pilot's arcs within 0.1 rad
//! of the same heading.
//!
//! Arcs are driven with commands whose eq. 7 twist lies inside the kind's polygon, as the closed
//! loop's are. There a non-pilot turns as its wheel speeds say in both worlds (eq. 7's k_ω is
//! 5 % below k_v over the 40 mm wheel base): after 2 s straight, 100/140 PWM for 1.5 s turns
//! it 0.85 rad in the kinematic world and 0.86 rad in the physical one.
//!
//! Not agreed, and not tested:
//! - Outside the polygon the kinematic world clamps ω to what the polygon allows at the
//!   commanded speed, a rule the physical world has no mechanism for. At 120/200 (the right
//!   wheel beyond M_max) a non-pilot turns 0.63 rad kinematic and 1.76 rad physical, as eq. 7
//!   unclamped gives (1.70 rad).
//! - A pilot's turn. Its calibrated k_ω is an eighteenth of k_v over the wheel base: it
//!   skid-steers. The physical pilot's motors (0.2 N·m stall torque a side, 18 N at the
//!   ground against 0.8 N of weight) slide its four wheels sideways without giving way, and
//!   friction in the engine is the same every way, so it turns as a wheel pair with little scrub:
//!   4.3 rad at 120/200 against 0.40 rad kinematic (0.59 of its wheel speeds' 7.2 rad; read as a
//!   heading, turned the other way). A motor weak enough to give way as the calibration says
//!   (τ_stall ω_free = 0.7 W, 0.0126 N·m a side) turns it 0.37 rad there and within 0.17 rad of
//!   the kinematic heading at 200/120, 100/140 and 80/180, but at the gap experiment's PWM 60 no
//!   longer lifts it onto the 6 mm step across a 10 mm gap, so it was not adopted. The pilot's
//!   turn would want sideways wheel friction above the forward one (not tried: the engine's
//!   contact friction is one coefficient every way).
//! - Turns on a stopped wheel: a non-pilot pivoting on one (0/120) turns 2.32 rad physically
//!   against 2.56 rad kinematic, but the stopped wheel's contact sticks and slips (with the
//!   weaker motor above, 1.3 or 2.3 rad for motors 3 % apart).

use puzzle_physics::{PhysicsConfig, PhysicsWorld};
use puzzle_shared::{Pose, RobotProfile};
use puzzle_world::{Pwm, World, WorldConfig};

/// The kinematic world's control tick and the physical world's step, seconds.
const TICK: f64 = 0.01;
const PHYSICS_STEP: f64 = 0.002;

/// Both worlds from `poses`, actuation noise off, touching robots coupled, after `seconds` of
/// the same `pwm`.
fn drive(poses: &[Pose], profiles: &[RobotProfile], pwm: &[Pwm], seconds: f64) -> [Vec<Pose>; 2] {
    drive_phases(poses, profiles, &[(pwm, seconds)])
}

/// [`drive`] through `phases` one after the other, each the same `pwm` for its seconds.
fn drive_phases(
    poses: &[Pose],
    profiles: &[RobotProfile],
    phases: &[(&[Pwm], f64)],
) -> [Vec<Pose>; 2] {
    let config = WorldConfig {
        noise: false,
        ..WorldConfig::default()
    };
    let mut kinematic = World::new(poses.to_vec(), profiles.to_vec(), config);
    let mut physical = PhysicsWorld::new(poses, profiles, PhysicsConfig::default());
    physical.couple_touching();
    for &(pwm, seconds) in phases {
        for _ in 0..(seconds / TICK).round() as usize {
            kinematic.step(pwm, TICK);
            for _ in 0..(TICK / PHYSICS_STEP).round() as usize {
                physical.step(pwm, PHYSICS_STEP);
            }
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

/// One robot of `profile` from `start`: 2 s straight at 150/150 PWM, then 1.5 s of each
/// `left`/`right` pair, in both worlds. Each pair must be one the closed loop sends: its eq. 7
/// twist inside the kind's polygon, where the kinematic world applies eq. 7 unclamped. The
/// ends must [`agree`](agrees) (measured: within 7 % of the way and 0.013 rad).
fn arcs(profile: &RobotProfile, pairs: &[(f64, f64)]) {
    let start = Pose::new(0.0, 0.0, 0.3);
    for &(left, right) in pairs {
        let (v, omega) = puzzle_agent::pwm::pwm_to_velocity(profile, left, right);
        assert!(
            profile.is_feasible(v, omega, 1e-9),
            "{left}/{right} asks a {:?} for ({v}, {omega}), outside its polygon",
            profile.kind
        );
        let [k, p] = drive_phases(
            &[start],
            std::slice::from_ref(profile),
            &[(&both(150.0, 150.0, 1), 2.0), (&both(left, right, 1), 1.5)],
        );
        let (k, p) = (k[0], p[0]);
        assert!(
            agrees(&start, &k, &p),
            "{:?} at {left}/{right}: kinematic {k:?}, physical {p:?}",
            profile.kind
        );
    }
}

#[test]
fn a_non_pilot_driving_arcs_ends_in_the_same_place_and_heading_in_both_worlds() {
    // Both wheels above the start-up PWM, from a gentle arc to a sharp one (0.43 to 1.7 rad in
    // the 1.5 s).
    arcs(
        &RobotProfile::non_pilot(),
        &[
            (100.0, 140.0),
            (140.0, 100.0),
            (150.0, 170.0),
            (70.0, 150.0),
        ],
    );
}
