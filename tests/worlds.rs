//! The two worlds where they overlap: lone robots and a coupled pair on flat ground. The
//! kinematic world (the default: fast, exact lock-step) and the physical one (rapier3d, for
//! terrain; `--physics` in the gap experiment) get the same wheel commands from the same poses,
//! and must put the robots in the same places within 10 % of the way driven (the physical robots
//! spin their wheels up and settle on them: measured 3–7 % short driving straight), agree on the
//! dead band, keep a coupled pair at the same spacing, and end arcs within 0.1 rad of the same
//! heading.
//!
//! Arcs are driven with commands whose eq. 7 twist lies inside the kind's polygon, as the closed
//! loop's are. There a non-pilot turns as its wheel speeds say in both worlds (eq. 7's k_ω is
//! 5 % below k_v over the 40 mm wheel base): after 2 s straight, 100/140 PWM for 1.5 s turns
//! it 0.85 rad in the kinematic world and 0.86 rad in the physical one.
//!
//! A pilot skid-steers: its calibrated k_ω is an eighteenth of k_v over the wheel base. The
//! physical pilot's wheels take sideways friction on an ellipse of μ 0.9 along and 4.5 across
//! (`PhysicsConfig::pilot_lateral_friction`, fitted on the 120/180 turn: 0.29 rad physical
//! against 0.30 kinematic), and its arcs agree: within 6 % of the way and 0.09 rad of heading at
//! 100/140, 140/100, 120/180, 70/150 and 180/80, of which 0.046 rad is the 2 s straight before
//! them (from heading 0.3 its launch turns the physical pilot that much in its first 0.2 s;
//! from heading 0, −0.023 rad). With friction the same every way it turned 0.59 of what its
//! wheel speeds say, ending 1.2 to 2.8 rad off the kinematic heading and 27–49 % of the way
//! away at those five pairs.
//!
//! Not agreed, and not tested:
//! - A pilot's sharper arcs: at 80/180 (ω 0.33 rad/s) it ends 0.146 rad off, turning 0.60 rad
//!   against 0.50; its gentlest ones turn short (100/140: 0.15 rad against 0.20; 150/130:
//!   0.06 against 0.10), why not measured.
//! - Outside the polygon the kinematic world clamps ω to what the polygon allows at the
//!   commanded speed, a rule the physical world has no mechanism for. At 120/200 (the right
//!   wheel beyond M_max) a non-pilot turns 0.63 rad kinematic and 1.76 rad physical, as eq. 7
//!   unclamped gives (1.70 rad).
//! - Turns on a stopped wheel: a non-pilot pivoting on one (0/120) turns 2.32 rad physically
//!   against 2.56 rad kinematic, but the stopped wheel's contact sticks and slips (with a
//!   weaker motor, τ_stall ω_free = 0.7 W, 1.3 or 2.3 rad for motors 3 % apart).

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
/// ends must [`agree`](agrees) (measured: a non-pilot within 7 % of the way and 0.013 rad, a
/// pilot within 6 % and 0.086 rad).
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

#[test]
fn a_pilot_driving_arcs_ends_in_the_same_place_and_heading_in_both_worlds() {
    // Its sideways wheel friction was fitted on 120/180; the other pairs judge it. Gentle to
    // sharper arcs, 0.20 to 0.50 rad in the 1.5 s (measured: 4–6 % of the way, 0.007–0.086 rad
    // of heading; with the same friction every way 27–49 % and 1.2–2.8 rad).
    arcs(
        &RobotProfile::pilot(),
        &[
            (100.0, 140.0),
            (140.0, 100.0),
            (120.0, 180.0),
            (70.0, 150.0),
            (180.0, 80.0),
        ],
    );
}
