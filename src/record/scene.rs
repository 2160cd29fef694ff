//! Scene entities for Foxglove's 3D panel (`foxglove.SceneUpdate`, JSON): each robot's body,
//! heading and connection points, C_conn's pairs, and each docking mover's target pose. Drawn
//! from a tick's pose frame and the directive answering it.

use puzzle_shared::{BodyGeometry, Gender, Pose, RobotId, RobotKind, Scenario, Task};
use puzzle_transport::wire::Directive;
use serde::Serialize;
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

// The parts of `foxglove.SceneUpdate` written here, typed so a scene serialises straight to
// its text: a tree of `serde_json::Value`s built and dropped at 10 Hz cost the recorder more
// than every other message of the tick together.

#[derive(Serialize, Clone, Copy)]
struct Time {
    sec: u64,
    nsec: u64,
}

impl Time {
    fn of(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: ns % 1_000_000_000,
        }
    }
}

#[derive(Serialize, Clone, Copy)]
struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize, Clone, Copy)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize, Clone, Copy)]
struct Pose3 {
    position: Vec3,
    orientation: Quaternion,
}

/// `x` to a tenth of a millimetre (or of 10⁻⁴ of a unit quaternion): the scene is a picture,
/// and seven characters instead of the twenty of a full `f64` halve its share of the file.
fn fine(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

impl Vec3 {
    fn at(x: f64, y: f64, z: f64) -> Self {
        Self {
            x: fine(x),
            y: fine(y),
            z: fine(z),
        }
    }
}

/// A pose at height `z`, turned by `theta` about the vertical.
fn pose3(x: f64, y: f64, z: f64, theta: f64) -> Pose3 {
    let (sin, cos) = (theta / 2.0).sin_cos();
    Pose3 {
        position: Vec3::at(x, y, z),
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: fine(sin),
            w: fine(cos),
        },
    }
}

#[derive(Serialize, Clone, Copy)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

const fn color(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// A cube or a sphere.
#[derive(Serialize)]
struct Solid {
    pose: Pose3,
    size: Vec3,
    color: Color,
}

#[derive(Serialize)]
struct Arrow {
    pose: Pose3,
    shaft_length: f64,
    shaft_diameter: f64,
    head_length: f64,
    head_diameter: f64,
    color: Color,
}

#[derive(Serialize)]
struct Text {
    pose: Pose3,
    billboard: bool,
    font_size: f64,
    scale_invariant: bool,
    color: Color,
    text: String,
}

#[derive(Serialize)]
struct Line {
    /// 2: a list of segments, two points each.
    #[serde(rename = "type")]
    kind: u8,
    pose: Pose3,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<Vec3>,
    color: Color,
    colors: [Color; 0],
    indices: [u32; 0],
}

#[derive(Serialize)]
struct KeyValue {
    key: &'static str,
    value: &'static str,
}

/// An entity with every primitive list present (Foxglove's JSON reader expects them all).
#[derive(Serialize)]
struct Entity {
    timestamp: Time,
    frame_id: &'static str,
    id: String,
    lifetime: Time,
    frame_locked: bool,
    metadata: Vec<KeyValue>,
    arrows: Vec<Arrow>,
    cubes: Vec<Solid>,
    spheres: Vec<Solid>,
    cylinders: [Solid; 0],
    lines: Vec<Line>,
    triangles: [Solid; 0],
    texts: Vec<Text>,
    models: [Solid; 0],
}

impl Entity {
    fn new(id: String, ns: u64) -> Self {
        Self {
            timestamp: Time::of(ns),
            frame_id: "world",
            id,
            lifetime: Time::of(0),
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: [],
            lines: Vec::new(),
            triangles: [],
            texts: Vec::new(),
            models: [],
        }
    }
}

#[derive(Serialize)]
struct SceneUpdate {
    deletions: [Entity; 0],
    entities: Vec<Entity>,
}

/// The scene at `ns` (simulated time) from the tick's poses and its directive.
pub fn scene_update(setup: &SceneSetup, ns: u64, poses: &[Pose], d: &Directive) -> Vec<u8> {
    let mut entities: Vec<Entity> = poses
        .iter()
        .enumerate()
        .map(|(r, p)| robot_entity(setup, ns, r, p))
        .collect();
    let side = setup.body.side;
    let centre = |r: usize| poses.get(r).map(|p| Vec3::at(p.x, p.y, HEIGHT + 0.002));
    let mut pairs = Entity::new("pairs".into(), ns);
    pairs.lines.push(Line {
        kind: 2,
        pose: pose3(0.0, 0.0, 0.0, 0.0),
        thickness: fine(side / 8.0),
        scale_invariant: false,
        points: d
            .conn
            .iter()
            .filter_map(|c| Some([centre(c.a)?, centre(c.b)?]))
            .flatten()
            .collect(),
        color: color(0.1, 0.7, 0.2, 1.0),
        colors: [],
        indices: [],
    });
    entities.push(pairs);
    let mut targets = Entity::new("targets".into(), ns);
    targets.arrows = d
        .tasks
        .iter()
        .filter_map(|t| match t {
            Task::Dock {
                partner, relative, ..
            } => poses.get(*partner).map(|p| p.compose(relative)),
            _ => None,
        })
        .map(|t| Arrow {
            pose: pose3(t.x, t.y, HEIGHT / 2.0, t.theta),
            shaft_length: fine(side * 0.6),
            shaft_diameter: fine(side / 10.0),
            head_length: fine(side * 0.3),
            head_diameter: fine(side / 4.0),
            color: color(0.9, 0.5, 0.1, 0.9),
        })
        .collect();
    entities.push(targets);
    let scene = SceneUpdate {
        deletions: [],
        entities,
    };
    serde_json::to_vec(&scene).expect("a scene serialises")
}

/// One robot: its body, an arrow along its heading, its connection points and its id.
fn robot_entity(setup: &SceneSetup, ns: u64, r: usize, p: &Pose) -> Entity {
    let side = setup.body.side;
    let pilot = setup.pilots.get(r).copied().unwrap_or(false);
    let body_color = if pilot {
        color(0.25, 0.25, 0.3, 0.9)
    } else {
        color(0.35, 0.55, 0.9, 0.9)
    };
    let knob_size = Vec3::at(side / 6.0, side / 6.0, side / 6.0);
    let id = setup.ids.get(r).map_or(r as u32, |i| i.0);
    let mut e = Entity::new(format!("robot-{id}"), ns);
    e.metadata.push(KeyValue {
        key: "kind",
        value: if pilot { "pilot" } else { "non-pilot" },
    });
    e.cubes.push(Solid {
        pose: pose3(p.x, p.y, HEIGHT / 2.0, p.theta),
        size: Vec3::at(side, side, HEIGHT),
        color: body_color,
    });
    e.arrows.push(Arrow {
        pose: pose3(p.x, p.y, HEIGHT + 0.001, p.theta),
        shaft_length: fine(side * 0.35),
        shaft_diameter: fine(side / 12.0),
        head_length: fine(side * 0.2),
        head_diameter: fine(side / 5.0),
        color: color(1.0, 1.0, 1.0, 1.0),
    });
    e.spheres = (0..setup.body.points.len())
        .map(|k| {
            let w = setup.body.point_world(p, k);
            let knob = setup.body.points[k].gender == Gender::Knob;
            Solid {
                pose: pose3(w.x, w.y, HEIGHT / 2.0, 0.0),
                size: knob_size,
                color: if knob {
                    color(0.9, 0.2, 0.2, 1.0)
                } else {
                    color(0.95, 0.95, 0.95, 1.0)
                },
            }
        })
        .collect();
    e.texts.push(Text {
        pose: pose3(p.x, p.y, HEIGHT * 2.0, 0.0),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: color(0.0, 0.0, 0.0, 1.0),
        text: id.to_string(),
    });
    e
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
