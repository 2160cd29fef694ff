//! One gap trial in the physical world (`puzzle-physics`): the same assembly, gap and wheel
//! commands as the kinematic trial, with the engine deciding support, steps and breaks.
//!
//! Trials differ by seeded noise, drawn once per trial: the assembly's start is shifted by
//! 2 mm (σ, in x and y) and turned by 2° (σ) about its centre — how well robots are set down by
//! hand — and each motor's gain is scaled by 1 ± 3 % (σ, the kinematic world's actuation noise).

use super::{Config, Sweep, Trial, gap_terrain, max_ticks, starts, straight_pwm};
use puzzle_physics::{PhysicsConfig, PhysicsWorld};
use puzzle_shared::Pose;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Physics step rate, Hz (fixed: the engine's results depend on it).
pub const PHYSICS_HZ: f64 = 500.0;
/// Standard deviations of the start noise: position (m), heading (rad), motor gain.
const POSE_SIGMA_M: f64 = 0.002;
const HEADING_SIGMA_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;
const GAIN_SIGMA: f64 = 0.03;

/// Runs one trial of `config` across a gap of `gap` metres in the physical world.
pub fn trial(
    config: Config,
    gap: f64,
    trial: u32,
    seed: u64,
    sweep: &Sweep,
    physics: &PhysicsConfig,
) -> Option<Trial> {
    let kinds = config.kinds()?;
    let (starts, profiles) = starts(config, &kinds, sweep);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let starts = jitter(&starts, &mut rng);
    let world_config = PhysicsConfig {
        terrain: gap_terrain(gap, sweep),
        ..physics.clone()
    };
    let mut world = PhysicsWorld::new(&starts, &profiles, world_config);
    world.couple_touching();
    let gain = Normal::new(1.0, GAIN_SIGMA).expect("a positive deviation");
    for k in 0..profiles.len() {
        world.set_motor_gains(k, [gain.sample(&mut rng), gain.sample(&mut rng)]);
    }
    let pwm = straight_pwm(&profiles);
    let (tick, fell) = drive(&mut world, &pwm, max_ticks(config, gap, sweep, PHYSICS_HZ));
    let far = 1;
    let tally = world.break_tally();
    Some(Trial {
        crossed: (0..config.robots)
            .filter(|&k| world.standing_on(k) == Some(far))
            .count(),
        fell,
        stalls: 0,
        breaks: world.breaks(),
        breaks_by_moment: Some(tally.moment),
        breaks_by_yaw: Some(tally.yaw),
        breaks_side_by_side: Some(tally.side_by_side),
        time_s: tick as f64 / PHYSICS_HZ,
        ..Trial::start(config, gap, trial, seed)
    })
}

/// Steps until every robot stands on the far platform, one falls (the assembly can no longer
/// cross whole), the assembly has advanced less than 1 mm in 2 s (a step holds it), or
/// `max_ticks`. Returns the ticks run and the robots fallen.
fn drive(world: &mut PhysicsWorld, pwm: &[puzzle_shared::Pwm], max_ticks: u64) -> (u64, usize) {
    let n = pwm.len();
    let window = (2.0 * PHYSICS_HZ) as u64;
    let mean_x = |w: &PhysicsWorld| w.poses().iter().map(|p| p.x).sum::<f64>() / n as f64;
    let mut mark = mean_x(world);
    let mut tick = 0;
    while tick < max_ticks {
        world.step(pwm, 1.0 / PHYSICS_HZ);
        tick += 1;
        let fallen = world.fallen().iter().filter(|f| **f).count();
        if fallen > 0 {
            return (tick, fallen);
        }
        if (0..n).all(|k| world.standing_on(k) == Some(1)) {
            break;
        }
        if tick.is_multiple_of(window) {
            let x = mean_x(world);
            if x - mark < 0.001 {
                break;
            }
            mark = x;
        }
    }
    (tick, 0)
}

/// The start poses shifted and turned as one rigid assembly by the start noise.
fn jitter(starts: &[Pose], rng: &mut ChaCha8Rng) -> Vec<Pose> {
    let normal = |s: f64| Normal::new(0.0, s).expect("a positive deviation");
    let (dx, dy) = (
        normal(POSE_SIGMA_M).sample(rng),
        normal(POSE_SIGMA_M).sample(rng),
    );
    let turn = normal(HEADING_SIGMA_RAD).sample(rng);
    let n = starts.len() as f64;
    let cx = starts.iter().map(|p| p.x).sum::<f64>() / n;
    let cy = starts.iter().map(|p| p.y).sum::<f64>() / n;
    let about = Pose::new(cx + dx, cy + dy, turn);
    starts
        .iter()
        .map(|p| about.compose(&Pose::new(p.x - cx, p.y - cy, p.theta)))
        .collect()
}
