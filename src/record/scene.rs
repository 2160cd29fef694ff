//! Scene entities for Foxglove's 3D panel (`foxglove.SceneUpdate`, JSON): each robot's body,
//! heading and connection points, C_conn's pairs, and each docking mover's target pose. Drawn
//! from a tick's pose frame and the directive answering it.

use puzzle_shared::{BodyGeometry, Gender, Pose, RobotId, RobotKind, Scenario, Task};
use puzzle_transport::wire::Directive;
use serde_json::{Value, json};

/// The channel's topic and schema name (the name Foxglove recognises).
pub const TOPIC: &str = "/scene";
pub const SCHEMA_NAME: &str = "foxglove.SceneUpdate";

/// What the scene needs of the scenario.
#[derive(Debug, Clone)]
pub struct SceneSetup {
    ids: Vec<RobotId>,
    pilots: Vec<bool>,
    body: BodyGeometry,
}

impl SceneSetup {
    pub fn new(s: &Scenario) -> Self {
        Self {
            ids: s.robots.iter().map(|r| r.id).collect(),
            pilots: s
                .robots
                .iter()
                .map(|r| r.kind == RobotKind::Pilot)
                .collect(),
            body: s.profile(0).body,
        }
    }
}

/// Bodies stand this high, metres (only for the picture: the world is planar).
const HEIGHT: f64 = 0.03;

fn time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn pose3(x: f64, y: f64, z: f64, theta: f64) -> Value {
    json!({
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": (theta / 2.0).sin(), "w": (theta / 2.0).cos()},
    })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn point(x: f64, y: f64, z: f64) -> Value {
    json!({"x": x, "y": y, "z": z})
}

/// An entity with every primitive list present (Foxglove's JSON reader expects them all).
fn entity(id: String, ns: u64, parts: Value) -> Value {
    let mut e = json!({
        "timestamp": time(ns), "frame_id": "world", "id": id, "lifetime": time(0),
        "frame_locked": false, "metadata": [], "arrows": [], "cubes": [], "spheres": [],
        "cylinders": [], "lines": [], "triangles": [], "texts": [], "models": [],
    });
    if let (Some(e), Some(parts)) = (e.as_object_mut(), parts.as_object()) {
        for (k, v) in parts {
            e.insert(k.clone(), v.clone());
        }
    }
    e
}

/// The scene at `ns` (simulated time) from the tick's poses and its directive.
pub fn scene_update(setup: &SceneSetup, ns: u64, poses: &[Pose], d: &Directive) -> Vec<u8> {
    let mut entities: Vec<Value> = poses
        .iter()
        .enumerate()
        .map(|(r, p)| robot_entity(setup, ns, r, p))
        .collect();
    let side = setup.body.side;
    let centre = |r: usize| poses.get(r).map(|p| point(p.x, p.y, HEIGHT + 0.002));
    let pairs: Vec<Value> = d
        .conn
        .iter()
        .filter_map(|c| Some([centre(c.a)?, centre(c.b)?]))
        .flatten()
        .collect();
    entities.push(entity(
        "pairs".into(),
        ns,
        json!({"lines": [{
            "type": 2, "pose": pose3(0.0, 0.0, 0.0, 0.0), "thickness": side / 8.0,
            "scale_invariant": false, "points": pairs, "color": color(0.1, 0.7, 0.2, 1.0),
            "colors": [], "indices": [],
        }]}),
    ));
    let targets: Vec<Value> = d
        .tasks
        .iter()
        .filter_map(|t| match t {
            Task::Dock {
                partner, relative, ..
            } => poses.get(*partner).map(|p| p.compose(relative)),
            _ => None,
        })
        .map(|t| {
            json!({
                "pose": pose3(t.x, t.y, HEIGHT / 2.0, t.theta), "shaft_length": side * 0.6,
                "shaft_diameter": side / 10.0, "head_length": side * 0.3,
                "head_diameter": side / 4.0, "color": color(0.9, 0.5, 0.1, 0.9),
            })
        })
        .collect();
    entities.push(entity("targets".into(), ns, json!({ "arrows": targets })));
    serde_json::to_vec(&json!({"deletions": [], "entities": entities})).expect("a scene serialises")
}

/// One robot: its body, an arrow along its heading, its connection points and its id.
fn robot_entity(setup: &SceneSetup, ns: u64, r: usize, p: &Pose) -> Value {
    let side = setup.body.side;
    let pilot = setup.pilots.get(r).copied().unwrap_or(false);
    let body_color = if pilot {
        color(0.25, 0.25, 0.3, 0.9)
    } else {
        color(0.35, 0.55, 0.9, 0.9)
    };
    let knobs: Vec<Value> = (0..setup.body.points.len())
        .map(|k| {
            let w = setup.body.point_world(p, k);
            let knob = setup.body.points[k].gender == Gender::Knob;
            json!({
                "pose": pose3(w.x, w.y, HEIGHT / 2.0, 0.0),
                "size": point(side / 6.0, side / 6.0, side / 6.0),
                "color": if knob { color(0.9, 0.2, 0.2, 1.0) } else { color(0.95, 0.95, 0.95, 1.0) },
            })
        })
        .collect();
    let id = setup.ids.get(r).map_or(r as u32, |i| i.0);
    entity(
        format!("robot-{id}"),
        ns,
        json!({
            "metadata": [{"key": "kind", "value": if pilot { "pilot" } else { "non-pilot" }}],
            "cubes": [{
                "pose": pose3(p.x, p.y, HEIGHT / 2.0, p.theta),
                "size": point(side, side, HEIGHT), "color": body_color,
            }],
            "arrows": [{
                "pose": pose3(p.x, p.y, HEIGHT + 0.001, p.theta), "shaft_length": side * 0.35,
                "shaft_diameter": side / 12.0, "head_length": side * 0.2,
                "head_diameter": side / 5.0, "color": color(1.0, 1.0, 1.0, 1.0),
            }],
            "spheres": knobs,
            "texts": [{
                "pose": pose3(p.x, p.y, HEIGHT * 2.0, 0.0), "billboard": true, "font_size": 14.0,
                "scale_invariant": true, "color": color(0.0, 0.0, 0.0, 1.0),
                "text": id.to_string(),
            }],
        }),
    )
}

/// The JSON schema of the channel: the parts of `foxglove.SceneUpdate` written here (Foxglove
/// knows the schema by its name).
pub fn schema() -> Value {
    let any_list = json!({"type": "array", "items": {"type": "object"}});
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": SCHEMA_NAME,
        "type": "object",
        "properties": {
            "deletions": any_list,
            "entities": {"type": "array", "items": {
                "type": "object",
                "properties": {
                    "timestamp": {"type": "object"}, "frame_id": {"type": "string"},
                    "id": {"type": "string"}, "lifetime": {"type": "object"},
                    "frame_locked": {"type": "boolean"}, "metadata": any_list,
                    "arrows": any_list, "cubes": any_list, "spheres": any_list,
                    "cylinders": any_list, "lines": any_list, "triangles": any_list,
                    "texts": any_list, "models": any_list,
                },
            }},
        },
    })
}
