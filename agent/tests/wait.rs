//! A robot next in line waiting in its lane (`Task::Wait`), closed through the simulated world:
//! it arrives at its waiting pose along the pose's axis, facing as its dock will, from a start
//! turned across it, without touching the body ahead of it in the lane.

mod common;

use common::{free_tick, noiseless_world};
use puzzle_agent::{Agent, AgentSettings, WAIT_WITHIN};
use puzzle_shared::{Pose, RobotProfile, Task, wrap_angle};

fn wait_from(start: Pose, approach: i8) -> (Pose, u32) {
    // The waiting pose, and the end of the line it waits behind: 0.2 m farther along the way
    // the dock will arrive (forward for +1, in reverse for −1, facing the pose's heading).
    let at = Pose::new(0.0, 0.0, 0.3);
    let ahead = at.compose(&Pose::new(f64::from(approach) * 0.2, 0.0, 0.0));
    let profiles = vec![RobotProfile::non_pilot(); 2];
    let mut world = noiseless_world(vec![start, ahead], &profiles);
    let mut agent = Agent::new(0, profiles[0].clone(), AgentSettings::default());
    let task = Task::Wait {
        goal: [at.x, at.y],
        heading: at.theta,
        approach,
    };
    let mut collisions = 0;
    for _ in 0..3000 {
        collisions += free_tick(&mut agent, &task, &mut world, &profiles) as u32;
    }
    (world.poses()[0], collisions)
}

#[test]
fn a_waiting_robot_arrives_on_its_pose_aligned_for_either_approach() {
    for approach in [1, -1] {
        // Off to the side of the lane, turned across it, farther out than the pose.
        let start = Pose::new(-f64::from(approach) * 0.35, 0.25, -1.2);
        let (end, collisions) = wait_from(start, approach);
        let miss = end.position().norm();
        assert!(
            miss < WAIT_WITHIN + 0.005,
            "approach {approach}: {miss} m off, at {end:?}"
        );
        let turn = wrap_angle(end.theta - 0.3).abs();
        assert!(
            turn < 0.1,
            "approach {approach}: heading {turn} rad off, at {end:?}"
        );
        assert_eq!(collisions, 0, "approach {approach}");
    }
}
