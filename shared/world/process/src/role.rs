//! The world's part of a tick: the bodies under the wheel commands.

use crate::bodies::{Bodies, BodyCounts};
use puzzle_shared::{Pose, Scenario};
use puzzle_world::{Pwm, World, WorldConfig};

/// The world process's part: the bodies.
pub struct WorldRole {
    pub world: World,
    dt: f64,
}

impl WorldRole {
    pub fn new(scenario: &Scenario) -> Self {
        let cfg = WorldConfig {
            noise: scenario.world.noise,
            noise_level: scenario.world.noise_level,
            seed: scenario.world.seed,
            terrain: scenario.terrain.clone(),
            ..WorldConfig::default()
        };
        let starts = scenario.robots.iter().map(|r| r.start).collect();
        Self {
            world: World::new(starts, scenario.profiles(), cfg),
            dt: scenario.dt(),
        }
    }

    pub fn poses(&self) -> Vec<Pose> {
        self.world.poses().to_vec()
    }

    /// Advances one tick under the wheel commands (a robot without a command gets zero PWM,
    /// as its firmware's command watchdog would do).
    pub fn step(&mut self, pwm: &[Pwm]) -> puzzle_world::StepEvents {
        self.world.step(pwm, self.dt)
    }
}

impl Bodies for WorldRole {
    fn poses(&self) -> Vec<Pose> {
        WorldRole::poses(self)
    }

    fn fallen(&self) -> Vec<bool> {
        self.world.fallen().to_vec()
    }

    fn release(&mut self, robots: &[usize]) {
        self.world.release(robots);
    }

    fn step(&mut self, pwm: &[Option<Pwm>]) {
        let pwm: Vec<Pwm> = pwm.iter().map(|p| p.unwrap_or_default()).collect();
        WorldRole::step(self, &pwm);
    }

    fn counts(&self) -> BodyCounts {
        let s = self.world.stats();
        BodyCounts {
            breaks: s.breaks,
            releases: s.releases,
            collisions: s.collisions,
            falls: s.falls,
            latched: self.world.couplings().len(),
        }
    }
}
