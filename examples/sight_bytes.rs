//! What an agent reads per tick, against the swarm's size: runs each scenario given in one
//! process (`puzzle simulate`'s loop) for a number of ticks and measures the bytes on the wire
//! of every robot's sight of each tick (what its agent decodes) against the whole directive
//! (what every agent decoded before sights). A measurement, not a test: BENCHMARKS.md's table
//! comes from it.
//!
//! ```sh
//! for side in 4 8 16 32; do puzzle generate --rows $side --cols $side --seed 1 > m$side.toml; done
//! cargo run --release --example sight_bytes -- --ticks 1000 m4.toml m8.toml m16.toml m32.toml
//! ```

use puzzle_transport::codec::encode;
use puzzle_transport::wire::{Header, Message};
use puzzle_world_process::Tap;
use puzzleswarm::sim::Simulation;
use std::path::Path;

/// Bytes of the tick's sights and directives as they would go on the wire.
#[derive(Default)]
struct Bytes {
    sights: Vec<usize>,
    directives: Vec<usize>,
}

impl Tap for Bytes {
    fn message(&mut self, header: Header, msg: Message) {
        match &msg {
            Message::AgentSight(_) => self.sights.push(encode(&header, &msg).len()),
            Message::Directive(_) => self.directives.push(encode(&header, &msg).len()),
            _ => {}
        }
    }
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut ticks = 1000u64;
    if let Some(k) = args.iter().position(|a| a == "--ticks") {
        ticks = args
            .get(k + 1)
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| fail("--ticks: a number of ticks, please"));
        args.drain(k..k + 2);
    }
    if args.is_empty() {
        fail("usage: sight_bytes [--ticks N] SCENARIO.toml ...");
    }
    println!(
        "| robots | ticks | directive bytes per tick | sight bytes per agent per tick: mean | p99 | max |"
    );
    println!("| ---: | ---: | ---: | ---: | ---: | ---: |");
    for path in &args {
        let scenario = puzzleswarm::input::load_scenario(Some(Path::new(path)))
            .unwrap_or_else(|e| fail(&format!("{path}: {}", e.message)));
        let mut sim = Simulation::new(&scenario)
            .unwrap_or_else(|e| fail(&format!("{path}: the plan failed: {e}")));
        let mut bytes = Bytes::default();
        let mut ran = 0;
        while ran < ticks && !sim.step_tapped(Some(&mut bytes)) {
            ran += 1;
        }
        let n = scenario.robots.len();
        let mean = |v: &[usize]| v.iter().sum::<usize>() as f64 / v.len().max(1) as f64;
        let mut sights = bytes.sights.clone();
        sights.sort_unstable();
        let p99 = sights.get(sights.len() * 99 / 100).copied().unwrap_or(0);
        println!(
            "| {n} | {ran} | {:.0} | {:.0} | {p99} | {} |",
            mean(&bytes.directives),
            mean(&bytes.sights),
            sights.last().copied().unwrap_or(0)
        );
    }
}

fn fail(message: &str) -> ! {
    eprintln!("sight_bytes: {message}");
    std::process::exit(2);
}
