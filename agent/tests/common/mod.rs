//! What the closed-loop agent tests share: a world without actuation noise, and one tick of a
//! free robot through it.

use puzzle_agent::{Agent, View};
use puzzle_shared::{ConnPair, Pwm, RobotProfile, Task};
use puzzle_world::{World, WorldConfig};

/// One tick of robot 0, free, under `task` (every other body's wheels stopped): its agent's
/// command from the world's poses and couplings, stepped through the world. Returns the tick's
/// collisions. (`carried.rs` steps a pushed pair its own way and never calls it.)
#[allow(dead_code)]
pub fn free_tick(
    agent: &mut Agent,
    task: &Task,
    world: &mut World,
    profiles: &[RobotProfile],
) -> usize {
    let poses = world.poses().to_vec();
    let conn: Vec<ConnPair> = world.couplings().iter().map(|c| c.pair).collect();
    let view = View {
        poses: &poses,
        profiles,
        radii: &puzzle_agent::radii(profiles),
        assembly: &[],
        conn: &conn,
        sees: None,
    };
    let u = agent.target_command(task, &view);
    let u = agent.free_command(u);
    let (left, right) = agent.wheels(u);
    let mut pwm = vec![Pwm::default(); poses.len()];
    pwm[0] = Pwm { left, right };
    world.step(&pwm, 0.01).collisions.len()
}

/// A world of `poses` and `profiles` without actuation noise, so a test's run is exact.
pub fn noiseless_world(poses: Vec<puzzle_shared::Pose>, profiles: &[RobotProfile]) -> World {
    let config = WorldConfig {
        noise: false,
        ..WorldConfig::default()
    };
    World::new(poses, profiles.to_vec(), config)
}
