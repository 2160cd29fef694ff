//! Helpers shared by the integration tests.

use puzzle_shared::Scenario;
use puzzle_shared::scenario::random_starts;
use std::path::PathBuf;

/// Path of a shipped scenario file.
pub fn scenario_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"))
}

pub fn shipped(name: &str) -> Scenario {
    Scenario::load(&scenario_path(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// A shipped scenario with seeded random non-overlapping, unaligned starts: robots scattered in a
/// 0.6 m square, at least 0.2 m apart, headings uniform.
pub fn random_variant(base: &Scenario, seed: u64) -> Scenario {
    let starts =
        random_starts(base.robots.len(), seed, 0.3, 0.2).expect("the square holds the robots");
    base.with_starts(&starts, seed)
}
