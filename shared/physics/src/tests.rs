use super::*;
use puzzle_shared::Platform;

const DT: f64 = 1.0 / 500.0;

fn run(world: &mut PhysicsWorld, pwm: &[Pwm], seconds: f64) {
    for _ in 0..(seconds / DT).round() as usize {
        world.step(pwm, DT);
    }
}

fn pwm(m: f64) -> Pwm {
    Pwm { left: m, right: m }
}

/// A floor up to x = 0 and another from x = `gap` at `rise` higher.
fn gap_terrain(gap: f64, rise: f64) -> Terrain {
    Terrain {
        platforms: vec![
            Platform {
                x: [-2.0, 0.0],
                y: [-2.0, 2.0],
                height: 0.0,
            },
            Platform {
                x: [gap, 2.0],
                y: [-2.0, 2.0],
                height: rise,
            },
        ],
    }
}

#[test]
fn a_non_pilot_driven_straight_moves_at_the_speed_of_eq_7() {
    let profile = RobotProfile::non_pilot();
    let mut w = PhysicsWorld::new(
        &[Pose::new(0.0, 0.0, 0.0)],
        std::slice::from_ref(&profile),
        PhysicsConfig::default(),
    );
    run(&mut w, &[pwm(150.0)], 1.0);
    let x0 = w.pose(0).x;
    run(&mut w, &[pwm(150.0)], 2.0);
    let v = (w.pose(0).x - x0) / 2.0;
    let expected = profile.k_v * 150.0;
    assert!(
        (v - expected).abs() < 0.15 * expected,
        "v = {v}, eq. 7 gives {expected}"
    );
    assert!(
        w.pose(0).y.abs() < 0.01 && w.pose(0).theta.abs() < 0.05,
        "{:?}",
        w.pose(0)
    );
}

#[test]
fn below_the_start_up_pwm_a_robot_stands_and_a_pilot_is_faster() {
    let np = RobotProfile::non_pilot();
    let pilot = RobotProfile::pilot();
    let poses = [
        Pose::new(0.0, 0.0, 0.0),
        Pose::new(0.0, 0.3, 0.0),
        Pose::new(0.0, -0.3, 0.0),
    ];
    let mut w = PhysicsWorld::new(&poses, &[np.clone(), np, pilot], PhysicsConfig::default());
    run(&mut w, &[pwm(50.0), pwm(100.0), pwm(100.0)], 2.0);
    assert!(w.pose(0).x.abs() < 1e-3, "dead band: {:?}", w.pose(0));
    assert!(
        w.pose(2).x > 2.0 * w.pose(1).x && w.pose(1).x > 0.05,
        "{:?}",
        w.poses()
    );
}

#[test]
fn a_coupled_pair_stays_coupled_driving_on_flat_ground() {
    let p = RobotProfile::non_pilot();
    let poses = [Pose::new(0.05, 0.0, 0.0), Pose::new(0.0, 0.0, 0.0)];
    let mut w = PhysicsWorld::new(&poses, &[p.clone(), p], PhysicsConfig::default());
    assert_eq!(w.couple_touching(), 1);
    assert_eq!(w.joints()[0].pairs, 2);
    run(&mut w, &[pwm(150.0), pwm(150.0)], 2.0);
    assert_eq!(w.joints().len(), 1, "broke on flat ground");
    let (a, b) = (w.pose(0), w.pose(1));
    assert!(a.x > 0.2, "{a:?}");
    assert!(
        ((a.x - b.x).hypot(a.y - b.y) - 0.05).abs() < 1e-3,
        "{a:?} {b:?}"
    );
}

#[test]
fn a_lone_robot_drives_off_an_edge_and_falls() {
    let p = RobotProfile::non_pilot();
    let config = PhysicsConfig {
        terrain: gap_terrain(0.08, 0.0),
        ..PhysicsConfig::default()
    };
    let mut w = PhysicsWorld::new(&[Pose::new(-0.06, 0.0, 0.0)], &[p], config);
    assert_eq!(w.standing_on(0), Some(0));
    run(&mut w, &[pwm(150.0)], 3.0);
    assert!(w.fallen()[0], "height {}", w.height(0));
    assert_eq!(w.standing_on(0), None);
}

#[test]
fn a_robot_crosses_a_gap_narrower_than_its_wheels_span() {
    let p = RobotProfile::non_pilot();
    let config = PhysicsConfig {
        terrain: gap_terrain(0.005, 0.0),
        ..PhysicsConfig::default()
    };
    let mut w = PhysicsWorld::new(&[Pose::new(-0.06, 0.0, 0.0)], &[p], config);
    run(&mut w, &[pwm(150.0)], 3.0);
    assert!(!w.fallen()[0]);
    assert_eq!(w.standing_on(0), Some(1), "{:?}", w.pose(0));
}

/// Robots 0 and 1 on the platform, robot 1's front caster 2 mm before the edge, and robot 2
/// coupled ahead of robot 1 over the gap (its rear caster ball clear of the edge).
fn cantilever(hold: f64) -> PhysicsWorld {
    let p = RobotProfile::non_pilot();
    let config = PhysicsConfig {
        terrain: gap_terrain(0.5, 0.0),
        hold_moment_nm: hold,
        ..PhysicsConfig::default()
    };
    let poses = [
        Pose::new(-0.072, 0.0, 0.0),
        Pose::new(-0.022, 0.0, 0.0),
        Pose::new(0.028, 0.0, 0.0),
    ];
    let mut w = PhysicsWorld::new(&poses, &[p.clone(), p.clone(), p], config);
    assert_eq!(w.couple_touching(), 2);
    w
}

#[test]
fn a_coupling_breaks_beyond_its_holding_limit_and_holds_below_it() {
    // Robot 2 hangs from two pairs: 0.785 N at about 25 mm, about 0.01 N·m a pair.
    let mut weak = cantilever(0.004);
    run(&mut weak, &[Pwm::default(); 3], 1.0);
    assert!(weak.breaks() >= 1);
    assert_eq!(weak.fallen(), &[false, false, true]);
    let mut strong = cantilever(0.05);
    run(&mut strong, &[Pwm::default(); 3], 1.0);
    assert_eq!(strong.breaks(), 0);
    assert_eq!(strong.fallen(), &[false, false, false]);
    assert!(strong.height(2) > -0.005, "sags {}", strong.height(2));
}

#[test]
fn the_same_inputs_give_the_same_poses() {
    let p = RobotProfile::pilot();
    let make = || {
        let mut w = PhysicsWorld::new(
            &[Pose::new(0.0, 0.0, 0.3)],
            std::slice::from_ref(&p),
            PhysicsConfig::default(),
        );
        run(
            &mut w,
            &[Pwm {
                left: 90.0,
                right: 140.0,
            }],
            1.0,
        );
        w.pose(0)
    };
    assert_eq!(make(), make());
}
