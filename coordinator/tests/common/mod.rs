//! Helpers shared by the coordinator's integration tests.

use puzzle_shared::{BodyGeometry, Goal, Pose};

pub fn body() -> BodyGeometry {
    BodyGeometry::puzzlebot()
}

/// The goal's slot poses spread out six times, so nothing is coupled yet: robot r starts near
/// slot r.
pub fn spread(goal: &Goal) -> Vec<Pose> {
    goal.poses
        .iter()
        .map(|p| Pose::new(p.x * 6.0, p.y * 6.0, p.theta))
        .collect()
}
