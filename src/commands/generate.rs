//! `puzzle generate`: print a scenario file.

use crate::cli::{GenerateArgs, LayoutArg};
use crate::input::{Failure, io};
use puzzle_shared::Scenario;
use std::io::Write;

/// `puzzle generate`: a scenario file for a line or mesh goal of any size.
pub fn run(a: &GenerateArgs, out: &mut dyn Write) -> Result<i32, Failure> {
    let line = a.layout == LayoutArg::Line;
    let n = if line { a.cols } else { a.rows * a.cols };
    if n == 0 || n > 4096 {
        return Err(Failure::bad_input(format!(
            "--rows/--cols: {n} robots; between 1 and 4096, please"
        )));
    }
    if a.pilots > n {
        return Err(Failure::bad_input(format!(
            "--pilots: {} pilots for {n} robots",
            a.pilots
        )));
    }
    if !(a.rate.is_finite() && a.rate > 0.0) {
        return Err(Failure::bad_input(format!(
            "--rate: {} Hz is not a control rate",
            a.rate
        )));
    }
    let (goal, rows_cols) = if line {
        (format!("layout = \"line\"\nn = {n}"), format!("line{n}"))
    } else {
        (
            format!("layout = \"mesh\"\nrows = {}\ncols = {}", a.rows, a.cols),
            format!("mesh{}x{}", a.rows, a.cols),
        )
    };
    // The start square grows with √N so the robots are as crowded as in the 2×2 default.
    let half = 0.3 * (n as f64 / 4.0).sqrt().max(1.0);
    let starts = puzzle_shared::scenario::random_starts(n, a.seed, half, 0.2)
        .ok_or_else(|| Failure::bad_input(format!("{n} robots do not fit the start square")))?;
    let limit = a.time_limit.unwrap_or((60.0 * n as f64).max(300.0));
    let mut text = format!(
        "name = \"{rows_cols}-seed{}\"\n\n[goal]\n{goal}\n\n[world]\nseed = {}\ntime_limit_s = {limit:?}\ncontrol_rate_hz = {:?}\n",
        a.seed, a.seed, a.rate
    );
    for (k, p) in starts.iter().enumerate() {
        let kind = if k < a.pilots { "pilot" } else { "non-pilot" };
        text.push_str(&format!(
            "\n[[robot]]\nid = {}\nkind = \"{kind}\"\nstart = [{:?}, {:?}, {:?}]\n",
            k + 1,
            p.x,
            p.y,
            p.theta
        ));
    }
    // What is printed must load: the same validation as any scenario file.
    Scenario::from_toml(&text, "generated")?;
    write!(out, "{text}").map_err(io)?;
    Ok(0)
}
