//! `puzzle inspect FILE.mcap`: what a recording holds — who recorded which scenario, the run's
//! summary, and every channel with its schema and message count.

use crate::cli::InspectArgs;
use crate::input::{Failure, io};
use crate::record::Recording;
use serde_json::{Value, json};
use std::io::Write;

/// `puzzle inspect`.
pub fn run(a: &InspectArgs, out: &mut dyn Write) -> Result<i32, Failure> {
    let rec = Recording::open(&a.file)?;
    let s = &rec.scenario;
    let ticks = rec.last_tick().map_or(0, |t| t + 1);
    if a.json {
        let channels: Vec<Value> = rec
            .channels
            .iter()
            .map(|c| {
                json!({
                    "topic": c.topic, "schema": c.schema_name,
                    "schema_encoding": c.schema_encoding,
                    "message_encoding": c.message_encoding, "messages": c.messages,
                })
            })
            .collect();
        let v = json!({
            "format_version": rec.field("format_version"),
            "puzzle_version": rec.field("puzzle_version"),
            "source": rec.field("source"),
            "clock": rec.field("clock"),
            "scenario": s.name,
            "robots": s.robots.len(),
            "seed": s.world.seed,
            "ticks": ticks,
            "pose_frames": rec.pose_frames(),
            "channels": channels,
            "summary": rec.summary,
        });
        writeln!(out, "{v}").map_err(io)?;
        return Ok(0);
    }
    writeln!(
        out,
        "{}: a PuzzleSwarm recording (format {}, puzzle {}) of {} ({} robots, seed {}), by {} ({})",
        a.file.display(),
        rec.field("format_version"),
        rec.field("puzzle_version"),
        s.name,
        s.robots.len(),
        s.world.seed,
        rec.field("source"),
        rec.field("clock"),
    )
    .map_err(io)?;
    writeln!(
        out,
        "  ticks            {ticks} ({:.2} s simulated), {} pose frames",
        ticks as f64 * s.dt(),
        rec.pose_frames()
    )
    .map_err(io)?;
    print_summary(out, rec.summary.as_ref())?;
    writeln!(
        out,
        "  {:<12} {:<24} {:>10}",
        "channel", "schema", "messages"
    )
    .map_err(io)?;
    for c in &rec.channels {
        writeln!(
            out,
            "  {:<12} {:<24} {:>10}",
            c.topic, c.schema_name, c.messages
        )
        .map_err(io)?;
    }
    Ok(0)
}

/// The run's summary as the recording ended (a world's report holds it under `summary`).
fn print_summary(out: &mut dyn Write, summary: Option<&Value>) -> Result<(), Failure> {
    let Some(v) = summary else {
        return writeln!(
            out,
            "  summary          none (the recording was not finished)"
        )
        .map_err(io);
    };
    let m = if v["summary"].is_object() {
        &v["summary"]
    } else {
        v
    };
    writeln!(
        out,
        "  summary          {} in {} s simulated ({} ticks), pairs {}/{}, breaks {}, collisions {}",
        if m["completed"] == true {
            "done"
        } else {
            "NOT done"
        },
        m["sim_time_s"],
        m["ticks"],
        m["pairs_formed"],
        m["pairs_goal"],
        m["coupling_breaks"],
        m["collisions"]
    )
    .map_err(io)?;
    for st in m["steps"].as_array().into_iter().flatten() {
        writeln!(
            out,
            "  step {:<11} {:<10} from {} s, took {} s",
            st["step"].as_str().unwrap_or("?"),
            st["outcome"].as_str().unwrap_or("?"),
            st["started_s"],
            st["duration_s"]
        )
        .map_err(io)?;
    }
    Ok(())
}
