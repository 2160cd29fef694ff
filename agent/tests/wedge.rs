//! A free robot wedged beside a pushed pair, closed through the simulated world: it stands 3.3 mm
//! off the pusher's side, turned 3.4° from antiparallel to it, and its goal lies behind it, the
//! way the gap closes (polyomino16-seed2 with pilots, where the two held each other still for
//! 230 s). Every arc toward the goal swings a corner into the pusher; the robot drives straight
//! out the way the gap opens ([`puzzle_agent::avoid::unwedge`]) and then round to its goal.

mod common;

use common::{free_tick, noiseless_world};
use puzzle_agent::{Agent, AgentSettings};
use puzzle_shared::{Pose, RobotProfile, Task};

#[test]
fn a_robot_wedged_beside_a_pushed_pair_drives_out_and_reaches_its_goal() {
    let poses = vec![
        Pose::new(0.162, 0.203, -1.379),
        // The pusher and, in front of it, its pilot: coupled, wheels stopped.
        Pose::new(0.112, 0.173, 1.702),
        Pose::new(0.112, 0.173, 1.702).compose(&Pose::new(0.05, 0.0, 0.0)),
    ];
    let mut profiles = vec![RobotProfile::non_pilot(); poses.len()];
    profiles[2] = RobotProfile::pilot();
    let mut world = noiseless_world(poses, &profiles);
    let mut agent = Agent::new(0, profiles[0].clone(), AgentSettings::default());
    let goal = [0.272, 0.302];
    let task = Task::Clear { goal };
    let mut collisions = 0;
    let mut arrived = None;
    for tick in 0..6000 {
        collisions += free_tick(&mut agent, &task, &mut world, &profiles);
        let at = world.poses()[0];
        if (at.x - goal[0]).hypot(at.y - goal[1]) < 0.03 {
            arrived = Some(tick);
            break;
        }
    }
    let end = world.poses()[0];
    assert!(
        arrived.is_some(),
        "never within 3 cm of {goal:?} in 60 s; ends at {end:?}"
    );
    assert_eq!(collisions, 0);
}
