//! What every subcommand shares: the scenario it reads (a file, or the built-in one) and the
//! failure that ends a command with its exit code (1: not done or a run-time failure, 2: bad
//! input; the type is `puzzle-process`'s, which the lean agent binary shares). A leaf: it
//! imports no other module of this crate.

use puzzle_coordinator::PlanError;
use puzzle_shared::Scenario;
use std::path::Path;

/// The built-in default scenario: a 2×2 mesh of three non-pilots and one pilot, unaligned.
pub const DEFAULT_SCENARIO: &str = include_str!("../scenarios/mesh4.toml");
const DEFAULT_NAME: &str = "built-in mesh4";

pub use puzzle_process::Failure;

/// An output that could not be written ends the command with 1.
pub fn io(e: std::io::Error) -> Failure {
    Failure::failed(format!("cannot write output: {e}"))
}

/// Loads the scenario file, or the built-in one without a path.
pub fn load_scenario(path: Option<&Path>) -> Result<Scenario, Failure> {
    match path {
        Some(path) => Ok(Scenario::load(path)?),
        None => Ok(Scenario::from_toml(DEFAULT_SCENARIO, DEFAULT_NAME)?),
    }
}

/// How errors name the scenario: its path, or the built-in one.
pub fn scenario_label(path: Option<&Path>) -> String {
    path.map(|p| p.display().to_string())
        .unwrap_or_else(|| DEFAULT_NAME.to_string())
}

/// A goal that cannot be planned is bad input.
pub fn plan_failure(file: &str, e: PlanError) -> Failure {
    Failure::bad_input(format!("{file}: goal: cannot plan: {e}"))
}

/// `s` with seeded random starts in the 0.6 m square (at least 0.2 m apart, any heading); the
/// seed also becomes the noise seed.
pub fn with_random_starts(s: &Scenario, seed: u64) -> Result<Scenario, Failure> {
    let starts = puzzle_shared::scenario::random_starts(s.robots.len(), seed, 0.3, 0.2)
        .ok_or_else(|| {
            Failure::bad_input(format!(
                "--random-starts: {} robots do not fit the 0.6 m start square",
                s.robots.len()
            ))
        })?;
    Ok(s.with_starts(&starts, seed))
}
