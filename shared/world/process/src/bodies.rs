//! What the world process's loop steps: the simulated bodies ([`crate::WorldRole`]) or real
//! robots behind a motion-capture system and their motor links (`puzzle-hardware`). The loop
//! publishes their poses, hands them the tick's commands and asks which robots can be driven.

use puzzle_shared::{Pose, Pwm};

/// What a run counts of the bodies (zero where the bodies cannot tell, as real robots cannot).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BodyCounts {
    pub breaks: u64,
    pub releases: u64,
    pub collisions: u64,
    pub falls: u64,
    /// Couplings latched now.
    pub latched: usize,
}

/// The bodies behind the world process.
pub trait Bodies {
    /// Every robot's pose now, scenario order.
    fn poses(&self) -> Vec<Pose>;
    /// `fallen[k]`: robot k fell into a gap.
    fn fallen(&self) -> Vec<bool>;
    /// `available[k]`: robot k can be driven now. A robot that is not is marked not alive in the
    /// pose frame, so the coordinator plans without it (real robots: the tracker lost it).
    fn available(&self) -> Vec<bool> {
        vec![true; self.poses().len()]
    }
    /// A command of the tick being collected, as it comes (real robots get it on the wire at
    /// once; the simulated bodies wait for the tick's step).
    fn command(&mut self, _robot: usize, _tick: u64, _pwm: Pwm) {}
    /// Decouples these robots (the release mechanism).
    fn release(&mut self, robots: &[usize]);
    /// Ends the tick: `pwm[k]` is robot k's command, or None when its agent has sent nothing
    /// fresh (the robot stops).
    fn step(&mut self, pwm: &[Option<Pwm>]);
    /// The emergency stop: every robot brakes now and stays braked.
    fn emergency_stop(&mut self) {}
    /// The bodies ask the run to end (real robots: on Ctrl-C).
    fn interrupted(&self) -> bool {
        false
    }
    fn counts(&self) -> BodyCounts;
}
