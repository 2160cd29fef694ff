//! A pushed pair (a non-pilot pushing the pilot it holds) on its way to its slot, closed
//! through the simulated world: the agent's docking law and push command, the coordinator's
//! handling of a pushed pair (the pusher's command made feasible, the pilot's wheels still),
//! the §V wheel mapping and the world's skid-steer motion of the rigid pair.

use puzzle_agent::dock::Phase;
use puzzle_agent::{Agent, AgentSettings, CARRY_SPEED, View};
use puzzle_shared::{ConnPair, Pose, Pwm, RobotProfile, Task};
use puzzle_world::{World, WorldConfig};

/// The pilot being carried, the anchor's assembly (a pilot and three non-pilots), a robot
/// standing by and the pusher: mesh16-seed15 with pilots (one pilot in eight, seed 15) where
/// the unit's dock starts. The straight way from the pair to its corridor's entry grazes the
/// robot standing by.
fn start() -> (Vec<Pose>, Vec<RobotProfile>) {
    let pusher = Pose::new(0.172, -0.295, -1.38);
    let poses = vec![
        pusher.compose(&Pose::new(0.05, 0.0, 0.0)),
        Pose::new(-0.187, -0.050, -2.82),
        Pose::new(-0.172, -0.097, -2.82),
        Pose::new(-0.235, -0.065, -2.82),
        Pose::new(-0.219, -0.113, -2.82),
        Pose::new(0.016, -0.225, 2.17),
        pusher,
    ];
    let mut profiles = vec![RobotProfile::non_pilot(); poses.len()];
    profiles[0] = RobotProfile::pilot();
    profiles[1] = RobotProfile::pilot();
    (poses, profiles)
}

const PILOT: usize = 0;
const PUSHER: usize = 6;

#[test]
fn a_pushed_pair_whose_way_grazes_a_body_reaches_its_docking_axis() {
    let (poses, profiles) = start();
    let config = WorldConfig {
        noise: false,
        ..WorldConfig::default()
    };
    let mut world = World::new(poses, profiles.clone(), config);
    let mut pusher = Agent::new(PUSHER, profiles[PUSHER].clone(), AgentSettings::default());
    let pilot = Agent::new(PILOT, profiles[PILOT].clone(), AgentSettings::default());
    let task = Task::Dock {
        pair: 0,
        partner: 1,
        my_point: 3,
        partner_point: 6,
        relative: Pose::new(-0.05, -0.05, 0.0),
        approach: 1,
    };
    let assembly = [PILOT, PUSHER];
    let dt = 0.01;
    let mut final_at = None;
    for tick in 0..6000 {
        let poses = world.poses().to_vec();
        let conn: Vec<ConnPair> = world.couplings().iter().map(|c| c.pair).collect();
        let view = View {
            poses: &poses,
            profiles: &profiles,
            radii: &puzzle_agent::radii(&profiles),
            assembly: &assembly,
            conn: &conn,
            sees: None,
        };
        let u = pusher.target_command(&task, &view);
        let u = pusher.blend_bias(u, &view);
        // The coordinator's pushed pair: the pusher's û made feasible; the pilot's wheels stand
        // still, or just above the dead band while the pusher drives straight at top speed.
        let (v, w) = profiles[PUSHER].clamp_keep_speed(u[0], u[1]);
        let p = &profiles[PILOT];
        let pilot_u = if v.abs() > CARRY_SPEED + 1e-9 && w == 0.0 {
            [v.signum() * p.k_v * p.m_min * 1.02, 0.0]
        } else {
            [0.0, 0.0]
        };
        let mut pwm = vec![Pwm::default(); poses.len()];
        let (left, right) = pusher.wheels([v, w]);
        pwm[PUSHER] = Pwm { left, right };
        let (left, right) = pilot.wheels(pilot_u);
        pwm[PILOT] = Pwm { left, right };
        world.step(&pwm, dt);
        if tick == 0 {
            assert!(!world.couplings().is_empty(), "the pair starts coupled");
        }
        if pusher.dock_phase() == Some(Phase::Final) {
            final_at = Some(tick);
            break;
        }
    }
    let pair = world.couplings().iter().any(|c| {
        (c.pair.a == PILOT && c.pair.b == PUSHER) || (c.pair.a == PUSHER && c.pair.b == PILOT)
    });
    assert!(pair, "the pusher still holds its pilot");
    assert!(
        final_at.is_some(),
        "the pushed pair never reached its docking axis in 60 s: pusher at {:?}",
        world.poses()[PUSHER]
    );
}
