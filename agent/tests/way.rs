//! A free robot inside the pocket of a U-shaped assembly, sent to a point behind the U's base,
//! closed through the simulated world: it goes out of the pocket and round an arm
//! ([`puzzle_agent::way`]) instead of pressing toward its goal through the base. The U is 21
//! coupled robots (a base of 9, arms of 6), the size of one side of a 64-robot ring.

mod common;

use common::{free_tick, noiseless_world};
use puzzle_agent::{Agent, AgentSettings};
use puzzle_shared::{Pose, RobotProfile, Task};

/// The U: a base along y at x = 0 from y = −0.2 to 0.2, arms along +x from both ends.
fn u_shape() -> Vec<Pose> {
    let pitch = 0.05;
    let mut poses: Vec<Pose> = (-4..=4)
        .map(|k| Pose::new(0.0, pitch * f64::from(k), 0.0))
        .collect();
    for k in 1..=6 {
        for y in [-0.2, 0.2] {
            poses.push(Pose::new(pitch * f64::from(k), y, 0.0));
        }
    }
    poses
}

#[test]
fn a_robot_in_the_pocket_of_a_u_goes_round_an_arm_to_a_point_behind_the_base() {
    let wall = u_shape();
    // Inside the pocket, facing the base; the goal is behind the base, 30 cm out.
    let start = Pose::new(0.12, 0.0, std::f64::consts::PI);
    let goal = [-0.3, 0.0];
    let mut poses = vec![start];
    poses.extend(wall.iter().copied());
    let profiles = vec![RobotProfile::non_pilot(); poses.len()];
    let mut world = noiseless_world(poses, &profiles);
    let mut agent = Agent::new(0, profiles[0].clone(), AgentSettings::default());
    let task = Task::Goto { goal };
    let mut collisions = 0;
    let mut arrived = false;
    for _ in 0..12_000 {
        collisions += free_tick(&mut agent, &task, &mut world, &profiles);
        let at = world.poses()[0];
        arrived |= (at.x - goal[0]).hypot(at.y - goal[1]) < 0.03;
    }
    assert!(
        world.couplings().len() >= wall.len() - 1,
        "the U is one assembly: {} couplings",
        world.couplings().len()
    );
    let end = world.poses()[0];
    assert!(
        arrived,
        "never within 3 cm of {goal:?} in 120 s; ends at {end:?}"
    );
    assert_eq!(collisions, 0);
}
