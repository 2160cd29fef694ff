//! Pictures of a run: each robot's path, its start (outline) and final pose (filled, with a
//! heading tick), latched couplings, a legend. Written as SVG, or rasterised to PNG (shapes only;
//! the PNG has no text, the SVG carries the labels).

use crate::sim::Trajectory;
use puzzle_shared::{Pose, RobotKind, Scenario, Vec2};
use puzzle_world::Coupling;
use std::fmt::Write as _;
use std::path::Path;

pub(crate) const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

enum Shape {
    Line {
        pts: Vec<Vec2>,
        color: String,
        width: f64,
        dashed: bool,
    },
    Poly {
        pts: Vec<Vec2>,
        fill: Option<String>,
        stroke: String,
        width: f64,
    },
    Dot {
        at: Vec2,
        r: f64,
        color: String,
    },
    Text {
        at: Vec2,
        text: String,
        size: f64,
    },
}

/// The platforms under the robots' paths (cut to 0.1 m around them, so a large platform does
/// not shrink the picture), shaded darker the higher they are; the gaps stay white.
fn platforms(s: &Scenario, traj: &Trajectory) -> Vec<Shape> {
    let pts: Vec<Vec2> = traj.poses.iter().flatten().map(|p| p.position()).collect();
    if s.terrain.is_flat() || pts.is_empty() {
        return Vec::new();
    }
    let margin = 0.1;
    let lo = pts
        .iter()
        .fold(Vec2::repeat(f64::INFINITY), |a, p| a.inf(p))
        - Vec2::repeat(margin);
    let hi = pts
        .iter()
        .fold(Vec2::repeat(f64::NEG_INFINITY), |a, p| a.sup(p))
        + Vec2::repeat(margin);
    let top = s
        .terrain
        .platforms
        .iter()
        .map(|p| p.height)
        .fold(f64::NEG_INFINITY, f64::max);
    let bottom = s
        .terrain
        .platforms
        .iter()
        .map(|p| p.height)
        .fold(f64::INFINITY, f64::min);
    let mut out = Vec::new();
    for p in &s.terrain.platforms {
        let (x0, x1) = (p.x[0].max(lo.x), p.x[1].min(hi.x));
        let (y0, y1) = (p.y[0].max(lo.y), p.y[1].min(hi.y));
        if x0 >= x1 || y0 >= y1 {
            continue;
        }
        let t = if top > bottom {
            (p.height - bottom) / (top - bottom)
        } else {
            0.0
        };
        let grey = (240.0 - 40.0 * t).round() as u8;
        out.push(Shape::Poly {
            pts: vec![
                Vec2::new(x0, y0),
                Vec2::new(x1, y0),
                Vec2::new(x1, y1),
                Vec2::new(x0, y1),
            ],
            fill: Some(format!(
                "#{grey:02x}{grey:02x}{:02x}",
                grey.saturating_add(10)
            )),
            stroke: "#999999".into(),
            width: 0.5,
        });
        out.push(Shape::Text {
            at: Vec2::new(x0 + 0.01, y1 - 0.02),
            text: format!("platform {:.0} mm", p.height * 1000.0),
            size: 10.0,
        });
    }
    out
}

/// Checks that a picture can be written to `path` (known extension).
pub fn check_path(path: &Path) -> Result<(), String> {
    if picture_kind(path).is_none() {
        return Err(format!(
            "{}: --plot: unknown picture format; use a .svg or .png file name",
            path.display()
        ));
    }
    Ok(())
}

/// Writes the picture of a run.
pub fn write(
    path: &Path,
    s: &Scenario,
    traj: &Trajectory,
    couplings: &[Coupling],
) -> std::io::Result<()> {
    let shapes = scene(s, traj, couplings);
    let (min, max) = bounds(&shapes);
    let w = 900.0;
    let scale = (w - 80.0) / (max.x - min.x).max(max.y - min.y).max(0.05);
    let h = ((max.y - min.y) * scale + 80.0).max(200.0);
    let map = |p: Vec2| {
        Vec2::new(
            40.0 + (p.x - min.x) * scale,
            h - 40.0 - (p.y - min.y) * scale,
        )
    };
    match picture_kind(path) {
        Some("png") => png(path, &shapes, w, h, &map, scale),
        _ => std::fs::write(path, svg(s, &shapes, w, h, &map, scale)),
    }
}

fn scene(s: &Scenario, traj: &Trajectory, couplings: &[Coupling]) -> Vec<Shape> {
    let mut out = platforms(s, traj);
    let n = s.robots.len();
    let body = s.profile(0).body;
    let outline = |p: &Pose| body.outline_world(p);
    for r in 0..n {
        let color = PALETTE[r % PALETTE.len()].to_string();
        let pts: Vec<Vec2> = traj.poses.iter().map(|f| f[r].position()).collect();
        out.push(Shape::Line {
            pts,
            color: color.clone(),
            width: 1.5,
            dashed: false,
        });
        let start = s.robots[r].start;
        out.push(Shape::Poly {
            pts: outline(&start),
            fill: None,
            stroke: color.clone(),
            width: 1.0,
        });
        if let Some(last) = traj.poses.last() {
            let p = last[r];
            let fill = if s.robots[r].kind == RobotKind::Pilot {
                "#333333"
            } else {
                "#dddddd"
            };
            out.push(Shape::Poly {
                pts: outline(&p),
                fill: Some(fill.to_string()),
                stroke: color.clone(),
                width: 2.0,
            });
            out.push(Shape::Line {
                pts: vec![
                    p.position(),
                    p.transform_point(Vec2::new(body.side * 0.45, 0.0)),
                ],
                color: color.clone(),
                width: 2.0,
                dashed: false,
            });
            out.push(Shape::Text {
                at: p.position(),
                text: s.robots[r].id.to_string(),
                size: 11.0,
            });
        }
        out.push(Shape::Text {
            at: start.transform_point(Vec2::new(0.0, body.side * 0.8)),
            text: format!("{} start", s.robots[r].id),
            size: 9.0,
        });
    }
    if let Some(last) = traj.poses.last() {
        for c in couplings {
            out.push(Shape::Dot {
                at: body.point_world(&last[c.pair.a], c.pair.point_a),
                r: 2.5,
                color: "#000000".into(),
            });
        }
    }
    let _ = Shape::Line {
        pts: Vec::new(),
        color: String::new(),
        width: 0.0,
        dashed: true,
    };
    out
}

fn bounds(shapes: &[Shape]) -> (Vec2, Vec2) {
    let mut min = Vec2::new(f64::INFINITY, f64::INFINITY);
    let mut max = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    let mut add = |p: &Vec2| {
        min = Vec2::new(min.x.min(p.x), min.y.min(p.y));
        max = Vec2::new(max.x.max(p.x), max.y.max(p.y));
    };
    for s in shapes {
        match s {
            Shape::Line { pts, .. } | Shape::Poly { pts, .. } => pts.iter().for_each(&mut add),
            Shape::Dot { at, .. } => add(at),
            Shape::Text { .. } => {}
        }
    }
    if !min.x.is_finite() {
        return (Vec2::new(-0.1, -0.1), Vec2::new(0.1, 0.1));
    }
    let pad = 0.03;
    (min - Vec2::new(pad, pad), max + Vec2::new(pad, pad))
}

fn svg(
    s: &Scenario,
    shapes: &[Shape],
    w: f64,
    h: f64,
    map: &dyn Fn(Vec2) -> Vec2,
    scale: f64,
) -> String {
    let mut o = svg_open(w, h);
    let _ = writeln!(
        o,
        r#"<text x="12" y="20" font-size="14">{} — paths from start (outline) to final pose (filled: grey non-pilot, dark pilot); dots: latched connection pairs</text>"#,
        xml(&s.name)
    );
    // 10 cm scale bar.
    let _ = writeln!(
        o,
        r#"<line x1="12" y1="{y:.1}" x2="{x2:.1}" y2="{y:.1}" stroke="black" stroke-width="2"/><text x="14" y="{ty:.1}" font-size="11">10 cm</text>"#,
        y = h - 12.0,
        x2 = 12.0 + 0.1 * scale,
        ty = h - 16.0
    );
    let pts = |p: &[Vec2]| {
        p.iter()
            .map(|q| {
                let m = map(*q);
                format!("{:.1},{:.1}", m.x, m.y)
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    for sh in shapes {
        match sh {
            Shape::Line {
                pts: p,
                color,
                width,
                dashed,
            } => {
                let dash = if *dashed {
                    r#" stroke-dasharray="4 3""#
                } else {
                    ""
                };
                let _ = writeln!(
                    o,
                    r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="{width}"{dash}/>"#,
                    pts(p)
                );
            }
            Shape::Poly {
                pts: p,
                fill,
                stroke,
                width,
            } => {
                let _ = writeln!(
                    o,
                    r#"<polygon points="{}" fill="{}" stroke="{stroke}" stroke-width="{width}"/>"#,
                    pts(p),
                    fill.as_deref().unwrap_or("none")
                );
            }
            Shape::Dot { at, r, color } => {
                let m = map(*at);
                let _ = writeln!(
                    o,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="{r}" fill="{color}"/>"#,
                    m.x, m.y
                );
            }
            Shape::Text { at, text, size } => {
                let m = map(*at);
                let _ = writeln!(
                    o,
                    r#"<text x="{:.1}" y="{:.1}" font-size="{size}" text-anchor="middle" dominant-baseline="middle">{}</text>"#,
                    m.x,
                    m.y,
                    xml(text)
                );
            }
        }
    }
    o.push_str("</svg>\n");
    o
}

/// An SVG document's opening, `w` × `h` pixels on white.
pub(crate) fn svg_open(w: f64, h: f64) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif">"#
    );
    let _ = writeln!(o, r##"<rect width="100%" height="100%" fill="#ffffff"/>"##);
    o
}

/// `s` as SVG text.
pub(crate) fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn png(
    path: &Path,
    shapes: &[Shape],
    w: f64,
    h: f64,
    map: &dyn Fn(Vec2) -> Vec2,
    _scale: f64,
) -> std::io::Result<()> {
    use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Stroke, Transform};
    let mut pm = Pixmap::new(w as u32, h as u32)
        .ok_or_else(|| std::io::Error::other("picture too large"))?;
    pm.fill(Color::WHITE);
    let paint = |hex: &str| {
        let v = u32::from_str_radix(hex.trim_start_matches('#'), 16).unwrap_or(0);
        let mut p = Paint::default();
        p.set_color_rgba8((v >> 16) as u8, (v >> 8) as u8, v as u8, 255);
        p.anti_alias = true;
        p
    };
    let path_of = |p: &[Vec2], close: bool| {
        let mut b = PathBuilder::new();
        for (k, q) in p.iter().enumerate() {
            let m = map(*q);
            if k == 0 {
                b.move_to(m.x as f32, m.y as f32)
            } else {
                b.line_to(m.x as f32, m.y as f32)
            }
        }
        if close {
            b.close();
        }
        b.finish()
    };
    for sh in shapes {
        match sh {
            Shape::Line {
                pts, color, width, ..
            } => {
                if let Some(p) = path_of(pts, false) {
                    pm.stroke_path(
                        &p,
                        &paint(color),
                        &Stroke {
                            width: *width as f32,
                            ..Stroke::default()
                        },
                        Transform::identity(),
                        None,
                    );
                }
            }
            Shape::Poly {
                pts,
                fill,
                stroke,
                width,
            } => {
                if let Some(p) = path_of(pts, true) {
                    if let Some(f) = fill {
                        pm.fill_path(
                            &p,
                            &paint(f),
                            FillRule::Winding,
                            Transform::identity(),
                            None,
                        );
                    }
                    pm.stroke_path(
                        &p,
                        &paint(stroke),
                        &Stroke {
                            width: *width as f32,
                            ..Stroke::default()
                        },
                        Transform::identity(),
                        None,
                    );
                }
            }
            Shape::Dot { at, r, color } => {
                let m = map(*at);
                if let Some(p) = PathBuilder::from_circle(m.x as f32, m.y as f32, *r as f32) {
                    pm.fill_path(
                        &p,
                        &paint(color),
                        FillRule::Winding,
                        Transform::identity(),
                        None,
                    );
                }
            }
            Shape::Text { .. } => {}
        }
    }
    pm.save_png(path)
        .map_err(|e| std::io::Error::other(e.to_string()))
}

/// Whether `path` names a picture format this build can write.
pub fn picture_kind(path: &Path) -> Option<&'static str> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("svg") => Some("svg"),
        Some("png") => Some("png"),
        _ => None,
    }
}
