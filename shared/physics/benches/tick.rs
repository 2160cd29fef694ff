//! One physics tick (2 ms, the gap experiment's rate) of 9 coupled robots — a 3 × 3 mesh with two
//! pilots, the largest assembly of Fig. 7 — driving straight across a 40 mm gap onto a platform
//! 6 mm higher, after 1 s of driving (the front row over the gap).
//!
//! `cargo bench -p puzzle-physics --bench tick`.

use divan::{Bencher, black_box};
use puzzle_physics::{PhysicsConfig, PhysicsWorld};
use puzzle_shared::{Pose, Pwm, RobotKind, RobotProfile, Terrain};

const DT: f64 = 1.0 / 500.0;

fn main() {
    divan::main();
}

/// The mesh 3 cm before the edge at x = 0, one second into its drive.
fn scene() -> (PhysicsWorld, Vec<Pwm>) {
    let side = 0.05;
    let mut poses = Vec::new();
    let mut profiles = Vec::new();
    for row in 0..3 {
        for col in 0..3 {
            poses.push(Pose::new(
                -0.055 - side * col as f64,
                side * (row as f64 - 1.0),
                0.0,
            ));
            let pilot = row == 0 && (col == 0 || col == 2);
            let kind = if pilot {
                RobotKind::Pilot
            } else {
                RobotKind::NonPilot
            };
            profiles.push(RobotProfile::for_kind(kind));
        }
    }
    // The gap experiment's 40 mm gap onto a 6 mm step.
    let terrain = Terrain::gap(0.04, 0.006, 3.0);
    let config = PhysicsConfig {
        terrain,
        ..PhysicsConfig::default()
    };
    let mut world = PhysicsWorld::new(&poses, &profiles, config);
    world.couple_touching();
    let pwm: Vec<Pwm> = profiles
        .iter()
        .map(|p| {
            let m = if p.kind == RobotKind::Pilot {
                60.0
            } else {
                167.0
            };
            Pwm { left: m, right: m }
        })
        .collect();
    for _ in 0..500 {
        world.step(&pwm, DT);
    }
    (world, pwm)
}

#[divan::bench]
fn tick_9_coupled(bencher: Bencher) {
    let (mut world, pwm) = scene();
    bencher.bench_local(|| black_box(world.step(black_box(&pwm), DT)));
}
