//! `puzzle plan`: a dry run of Alg. 2.

use crate::cli::PlanArgs;
use crate::input::{Failure, io, load_scenario, plan_failure, scenario_label};
use crate::sim::plan_scenario;
use serde_json::json;
use std::io::Write;

/// `puzzle plan`: Alg. 2 on the start poses, as a table or one JSON object.
pub fn run(a: &PlanArgs, out: &mut dyn Write) -> Result<i32, Failure> {
    let path = a.scenario.scenario.as_deref();
    let s = load_scenario(path)?;
    let p = plan_scenario(&s).map_err(|e| plan_failure(&scenario_label(path), e))?;
    let id = |r: usize| s.robots[r].id.0;
    // A unit's own pair: a non-pilot docks to a pilot wherever it stands, and the two arrive as one.
    let unit = |k: usize| p.unit_pair.get(k).copied().unwrap_or(false);
    if a.json {
        let v = json!({
            "assignment": (0..s.robots.len()).map(|r| json!({"robot": id(r), "slot": p.slot_of[r]})).collect::<Vec<_>>(),
            "assignment_cost": p.assignment_cost,
            "pairs": p.pairs.iter().map(|g| json!({
                "a": {"robot": id(p.robot_of[g.slot_a]), "point": g.point_a},
                "b": {"robot": id(p.robot_of[g.slot_b]), "point": g.point_b},
                "slot_distance": g.slot_distance,
            })).collect::<Vec<_>>(),
            "unit_pairs": (0..p.pairs.len()).filter(|&k| unit(k)).collect::<Vec<_>>(),
            "mst_weight": p.mst_weight,
        });
        writeln!(out, "{v}").map_err(io)?;
    } else {
        writeln!(
            out,
            "scenario {} — {} robots, goal: {}",
            s.name,
            s.robots.len(),
            s.layout
        )
        .map_err(io)?;
        writeln!(
            out,
            "assignment (cost Σ‖p′_g − p‖² = {:.6} m²):",
            p.assignment_cost
        )
        .map_err(io)?;
        for r in 0..s.robots.len() {
            writeln!(
                out,
                "  robot {:>4} ({:<9}) → slot {}",
                id(r),
                s.robots[r].kind.as_str(),
                p.slot_of[r]
            )
            .map_err(io)?;
        }
        writeln!(
            out,
            "goal pairs in execution order (MST weight {:.3} m):",
            p.mst_weight
        )
        .map_err(io)?;
        for (k, g) in p.pairs.iter().enumerate() {
            writeln!(
                out,
                "  {k:>3}: robot {} point {} ↔ robot {} point {}  ({:.3} m){}",
                id(p.robot_of[g.slot_a]),
                g.point_a,
                id(p.robot_of[g.slot_b]),
                g.point_b,
                g.slot_distance,
                if unit(k) {
                    "  unit: made where the pilot stands"
                } else {
                    ""
                }
            )
            .map_err(io)?;
        }
    }
    Ok(0)
}
