//! A docking mover on its final approach, closed through the simulated world, meets a robot
//! that has come into its corridor since the corridor was chosen (another mover crossing it on
//! its way): it stands still rather than drive into it. Bodies of the partner's assembly — the
//! goal's neighbours it slides past — never stop it (the corridor search has cleared those).

mod common;

use common::{free_tick, noiseless_world};
use puzzle_agent::dock::Phase;
use puzzle_agent::{Agent, AgentSettings, View};
use puzzle_shared::{ConnPair, Pose, RobotProfile, Task};

#[test]
fn a_mover_in_its_corridor_stands_still_for_a_robot_that_crossed_into_it() {
    // The partner at the origin; the goal pose beside it on its right, reached driving forward
    // from behind along −x. The mover starts 30 cm back on the axis.
    let partner = Pose::new(0.0, 0.0, 0.0);
    let start = Pose::new(-0.3, -0.05, 0.0);
    let profiles = vec![RobotProfile::non_pilot(); 2];
    let mut world = noiseless_world(vec![start, partner], &profiles);
    let mut agent = Agent::new(0, profiles[0].clone(), AgentSettings::default());
    let task = Task::Dock {
        pair: 0,
        partner: 1,
        my_point: 2,
        partner_point: 7,
        relative: Pose::new(0.0, -0.05, 0.0),
        approach: 1,
    };
    let mut ticks = 0;
    while !(agent.dock_phase() == Some(Phase::Final) && world.poses()[0].x > -0.15) {
        assert_eq!(free_tick(&mut agent, &task, &mut world, &profiles), 0);
        ticks += 1;
        assert!(
            ticks < 3000,
            "never on its final approach: {:?}",
            world.poses()[0]
        );
    }
    let me = world.poses()[0];
    // A robot turned across the corridor 6.5 cm ahead of the mover (6 mm between the bodies).
    let stranger = me.compose(&Pose::new(0.065, 0.0, 0.5));
    let command = |poses: &[Pose], conn: &[ConnPair]| {
        let profiles = vec![RobotProfile::non_pilot(); poses.len()];
        let view = View {
            poses,
            profiles: &profiles,
            radii: &puzzle_agent::radii(&profiles),
            assembly: &[],
            conn,
            sees: None,
        };
        agent.clone().target_command(&task, &view)
    };
    let alone = command(&[me, partner], &[]);
    assert!(alone[0] > 0.0, "on its way in: {alone:?}");
    let crossed = command(&[me, partner, stranger], &[]);
    assert_eq!(
        crossed,
        [0.0, 0.0],
        "stands still for the robot in its corridor"
    );
    // The same body coupled to the partner is one of the goal's: the mover goes on.
    let held = [ConnPair {
        a: 1,
        point_a: 1,
        b: 2,
        point_b: 4,
    }];
    let neighbour = command(&[me, partner, stranger], &held);
    assert!(
        neighbour[0] > 0.0,
        "the partner's own are not in its way: {neighbour:?}"
    );
}
