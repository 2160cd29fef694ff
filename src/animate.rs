//! An animated picture of a run (`puzzle replay FILE.mcap --animate run.svg`): each robot's body
//! and heading moving along its path, over its faint trace, with a time bar — an SVG animated
//! by SMIL (`animateTransform`), which a browser plays on its own, looping.

use crate::plot::{PALETTE, svg_open, xml};
use crate::sim::Trajectory;
use puzzle_shared::{Pose, RobotKind, Scenario, Vec2};
use std::fmt::Write as _;
use std::path::Path;

/// At most this many key frames per robot: longer runs are thinned evenly (a browser plays
/// a few thousand values per element smoothly; a 900-s run at 10 Hz has nine thousand).
const MAX_FRAMES: usize = 2000;
/// Picture width, pixels.
const WIDTH: f64 = 900.0;
const MARGIN: f64 = 40.0;

/// Where the picture's pixels are: world point → pixel, and pixels per metre.
struct Frame {
    min: Vec2,
    scale: f64,
    height: f64,
}

impl Frame {
    fn of(traj: &Trajectory) -> Self {
        let mut min = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut max = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in traj.poses.iter().flatten() {
            min = Vec2::new(min.x.min(p.x), min.y.min(p.y));
            max = Vec2::new(max.x.max(p.x), max.y.max(p.y));
        }
        if !min.x.is_finite() {
            (min, max) = (Vec2::new(-0.1, -0.1), Vec2::new(0.1, 0.1));
        }
        let pad = Vec2::new(0.06, 0.06);
        let (min, max) = (min - pad, max + pad);
        let scale = (WIDTH - 2.0 * MARGIN) / (max.x - min.x).max(max.y - min.y).max(0.05);
        let height = ((max.y - min.y) * scale + 2.0 * MARGIN + 30.0).max(200.0);
        Self { min, scale, height }
    }

    fn px(&self, p: Vec2) -> Vec2 {
        Vec2::new(
            MARGIN + (p.x - self.min.x) * self.scale,
            self.height - MARGIN - (p.y - self.min.y) * self.scale,
        )
    }
}

/// The samples kept: every `step`-th, and the last.
fn kept(n: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    let step = n.div_ceil(MAX_FRAMES).max(1);
    let mut k: Vec<usize> = (0..n).step_by(step).collect();
    if k.last() != Some(&(n - 1)) {
        k.push(n - 1);
    }
    k
}

/// The SVG text of `traj`'s animation.
pub fn svg(s: &Scenario, traj: &Trajectory) -> String {
    let f = Frame::of(traj);
    let keys = kept(traj.poses.len());
    let duration = traj.times.last().copied().unwrap_or(0.0).max(0.1);
    // keyTimes are fractions of the duration, as SMIL wants them.
    let key_times: Vec<String> = keys
        .iter()
        .map(|&k| format!("{:.5}", (traj.times[k] / duration).clamp(0.0, 1.0)))
        .collect();
    let key_times = key_times.join(";");
    let (w, h) = (WIDTH, f.height);
    let mut o = svg_open(w, h);
    let _ = writeln!(
        o,
        r#"<text x="12" y="20" font-size="14">{} — {duration:.1} s simulated, played in {duration:.1} s and looping (grey: non-pilot, dark: pilot)</text>"#,
        xml(&s.name)
    );
    time_bar(&mut o, w, h, duration);
    for r in 0..s.robots.len() {
        trace(&mut o, &f, traj, r);
    }
    for r in 0..s.robots.len() {
        robot(&mut o, s, &f, traj, &keys, &key_times, duration, r);
    }
    o.push_str("</svg>\n");
    o
}

/// A bar that fills over the run, with its ends labelled.
fn time_bar(o: &mut String, w: f64, h: f64, duration: f64) {
    let (x0, x1, y) = (12.0, w - 12.0, h - 14.0);
    let _ = writeln!(
        o,
        r##"<rect x="{x0}" y="{y:.1}" width="{:.1}" height="6" fill="#eeeeee"/><rect x="{x0}" y="{y:.1}" width="0" height="6" fill="#888888"><animate attributeName="width" from="0" to="{:.1}" dur="{duration:.3}s" repeatCount="indefinite"/></rect><text x="{x0}" y="{:.1}" font-size="10">0 s</text><text x="{x1}" y="{:.1}" font-size="10" text-anchor="end">{duration:.1} s</text>"##,
        x1 - x0,
        x1 - x0,
        y - 3.0,
        y - 3.0
    );
}

/// Robot `r`'s whole path, faint.
fn trace(o: &mut String, f: &Frame, traj: &Trajectory, r: usize) {
    let pts: Vec<String> = traj
        .poses
        .iter()
        .map(|p| {
            let m = f.px(p[r].position());
            format!("{:.1},{:.1}", m.x, m.y)
        })
        .collect();
    let color = PALETTE[r % PALETTE.len()];
    let _ = writeln!(
        o,
        r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="1" stroke-opacity="0.3"/>"#,
        pts.join(" ")
    );
}

/// Robot `r`'s body and heading in its own frame, moved and turned through the key frames.
#[allow(clippy::too_many_arguments)]
fn robot(
    o: &mut String,
    s: &Scenario,
    f: &Frame,
    traj: &Trajectory,
    keys: &[usize],
    key_times: &str,
    duration: f64,
    r: usize,
) {
    let body = s.profile(r).body;
    let color = PALETTE[r % PALETTE.len()];
    let fill = if s.robots[r].kind == RobotKind::Pilot {
        "#333333"
    } else {
        "#dddddd"
    };
    // The outline about the robot's own origin, in pixels (y up in the world, down on screen).
    let local: Vec<String> = body
        .outline_world(&Pose::new(0.0, 0.0, 0.0))
        .iter()
        .map(|q| format!("{:.1},{:.1}", q.x * f.scale, -q.y * f.scale))
        .collect();
    let tick = body.side * 0.45 * f.scale;
    let moves: Vec<String> = keys
        .iter()
        .map(|&k| {
            let m = f.px(traj.poses[k][r].position());
            format!("{:.1},{:.1}", m.x, m.y)
        })
        .collect();
    // Screen rotation is clockwise: the world's counter-clockwise heading, negated, unwrapped
    // so a turn through ±π does not spin the body the long way round.
    let mut turn = Vec::with_capacity(keys.len());
    let mut last: Option<f64> = None;
    for &k in keys {
        let mut a = -traj.poses[k][r].theta.to_degrees();
        if let Some(prev) = last {
            a = prev + (a - prev + 180.0).rem_euclid(360.0) - 180.0;
        }
        last = Some(a);
        turn.push(format!("{a:.1}"));
    }
    let anim = |kind: &str, values: &[String], additive: &str| {
        format!(
            r#"<animateTransform attributeName="transform" type="{kind}" values="{}" keyTimes="{key_times}" dur="{duration:.3}s" repeatCount="indefinite"{additive}/>"#,
            values.join(";")
        )
    };
    let _ = writeln!(
        o,
        r#"<g id="robot-{id}">{}<g>{}<polygon points="{}" fill="{fill}" stroke="{color}" stroke-width="2"/><line x1="0" y1="0" x2="{tick:.1}" y2="0" stroke="{color}" stroke-width="2"/></g><text font-size="10" text-anchor="middle" dominant-baseline="middle">{id}</text></g>"#,
        anim("translate", &moves, ""),
        anim("rotate", &turn, ""),
        local.join(" "),
        id = s.robots[r].id,
    );
}

/// Checks an `--animate` path: an `.svg` file name.
pub fn check_path(path: &Path) -> Result<(), String> {
    if path.extension().is_none_or(|e| e != "svg") {
        return Err(format!(
            "{}: --animate: an animation is an SVG; use a .svg file name",
            path.display()
        ));
    }
    Ok(())
}

/// Writes the animation of `traj`.
pub fn write(path: &Path, s: &Scenario, traj: &Trajectory) -> std::io::Result<()> {
    std::fs::write(path, svg(s, traj))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_runs_are_thinned_to_the_cap_and_keep_their_last_frame() {
        assert!(kept(0).is_empty());
        assert_eq!(kept(3), vec![0, 1, 2]);
        let k = kept(9001);
        assert!(k.len() <= MAX_FRAMES + 1, "{}", k.len());
        assert_eq!(k.first(), Some(&0));
        assert_eq!(k.last(), Some(&9000));
        assert!(k.windows(2).all(|w| w[0] < w[1]));
    }
}
