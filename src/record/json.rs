//! The recording's JSON: one shape and one JSON schema per message kind (Foxglove shows
//! JSON-schema channels and plots their fields, e.g. `/poses.robots[0].x`), made from the wire
//! messages. Robots are named by their scenario id in `robot` and `id` fields; lists in scenario
//! order (`tasks`) and the fields the wire keeps as indices (`conn`, `assemblies`, a task's
//! `partner` or `leader`, `release`, `resting`, `blocked_by`) hold scenario indices, as on the wire.

use puzzle_shared::{ConnPair, Pose, RobotId, StepKind, StepOutcome, Task, Twist};
use puzzle_transport::wire::{Header, Message};
use serde::Serialize;
use serde_json::{Value, json};

/// The kinds of message a recording holds, one channel each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    PoseFrame,
    Directive,
    UHat,
    UStar,
    Command,
    Status,
    Stop,
}

impl Kind {
    pub const ALL: [Kind; 7] = [
        Kind::PoseFrame,
        Kind::Directive,
        Kind::UHat,
        Kind::UStar,
        Kind::Command,
        Kind::Status,
        Kind::Stop,
    ];

    /// The channel of `msg`; none for an agent's sight, a share of the directive, which is
    /// recorded whole.
    pub fn of(msg: &Message) -> Option<Kind> {
        Some(match msg {
            Message::PoseFrame(_) => Kind::PoseFrame,
            Message::Directive(_) => Kind::Directive,
            Message::UHat(_) => Kind::UHat,
            Message::UStar(_) => Kind::UStar,
            Message::Command(_) => Kind::Command,
            Message::Status(_) => Kind::Status,
            Message::Stop(_) => Kind::Stop,
            Message::AgentSight(_) => return None,
        })
    }

    /// The channel's topic.
    pub fn topic(self) -> &'static str {
        match self {
            Kind::PoseFrame => "/poses",
            Kind::Directive => "/directive",
            Kind::UHat => "/uhat",
            Kind::UStar => "/ustar",
            Kind::Command => "/command",
            Kind::Status => "/status",
            Kind::Stop => "/stop",
        }
    }

    pub fn from_topic(topic: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.topic() == topic)
    }

    /// How messages name it.
    pub fn name(self) -> &'static str {
        match self {
            Kind::PoseFrame => "pose frame",
            Kind::Directive => "directive",
            Kind::UHat => "û",
            Kind::UStar => "u*",
            Kind::Command => "command",
            Kind::Status => "status",
            Kind::Stop => "emergency stop",
        }
    }

    pub fn schema_name(self) -> &'static str {
        match self {
            Kind::PoseFrame => "puzzleswarm.PoseFrame",
            Kind::Directive => "puzzleswarm.Directive",
            Kind::UHat => "puzzleswarm.UHat",
            Kind::UStar => "puzzleswarm.UStar",
            Kind::Command => "puzzleswarm.Command",
            Kind::Status => "puzzleswarm.Status",
            Kind::Stop => "puzzleswarm.Stop",
        }
    }

    /// The JSON schema of the kind's messages.
    pub fn schema(self) -> Value {
        let (title, required, properties) = match self {
            Kind::PoseFrame => (
                "Every robot's pose at a tick, as the world published it",
                json!(["tick", "time_s", "lockstep", "robots"]),
                json!({
                    "lockstep": {"type": "boolean"},
                    "robots": {"type": "array", "items": object(json!({
                        "id": integer(), "x": number("m"), "y": number("m"),
                        "theta": number("rad"), "live": {"type": "boolean"},
                        "fallen": {"type": "boolean"},
                    }))},
                }),
            ),
            Kind::Directive => (
                "The coordinator's directive of a tick: tasks, assemblies, C_conn, progress",
                json!(["tick", "time_s", "tasks", "assemblies", "conn"]),
                directive_properties(),
            ),
            Kind::UHat => (
                "An agent's û after mimic and bias, its own target before them",
                json!(["tick", "time_s", "robot", "u", "target"]),
                json!({
                    "robot": integer(), "u": twist(), "target": twist(),
                    "blocked_by": indices(),
                }),
            ),
            Kind::UStar => (
                "u* of eq. 6 for one member of an assembly",
                json!(["tick", "time_s", "robot", "u"]),
                json!({"robot": integer(), "u": twist()}),
            ),
            Kind::Command => (
                "One robot's wheel command, PWM counts",
                json!(["tick", "time_s", "robot", "left", "right"]),
                json!({"robot": integer(), "left": number("PWM"), "right": number("PWM")}),
            ),
            Kind::Status => (
                "The swarm as the coordinator sees it (for puzzle status)",
                json!(["tick", "time_s", "robots"]),
                json!({
                    "formed": {"type": "boolean"}, "pairs_done": integer(),
                    "pairs_goal": integer(), "left_out": indices(),
                    "robots": {"type": "array", "items": object(json!({
                        "id": integer(), "pilot": {"type": "boolean"},
                        "alive": {"type": "boolean"}, "busy": {"type": "boolean"},
                        "assembly": {"type": ["integer", "null"]}, "pairs": integer(),
                    }))},
                }),
            ),
            Kind::Stop => (
                "An emergency stop (puzzle stop): the world braked every robot",
                json!(["tick", "time_s"]),
                json!({}),
            ),
        };
        let mut properties = properties;
        properties["tick"] = integer();
        properties["time_s"] = number("s, simulated");
        json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": title,
            "type": "object",
            "required": required,
            "properties": properties,
        })
    }
}

fn integer() -> Value {
    json!({"type": "integer"})
}

fn number(unit: &str) -> Value {
    json!({"type": "number", "description": unit})
}

fn twist() -> Value {
    object(json!({"v": number("m/s"), "omega": number("rad/s")}))
}

fn indices() -> Value {
    json!({"type": "array", "items": {"type": "integer"}})
}

fn object(properties: Value) -> Value {
    json!({"type": "object", "properties": properties})
}

fn directive_properties() -> Value {
    json!({
        "formed": {"type": "boolean"}, "pairs_done": integer(), "pairs_goal": integer(),
        "tasks": {"type": "array", "items": object(json!({
            "robot": integer(),
            "task": {"description": "\"Idle\", \"Hold\", or one key (Dock, Follow, Clear, Steer, Release, Goto) holding its fields"},
        }))},
        "assemblies": {"type": "array", "items": indices()},
        "conn": {"type": "array", "items": object(json!({
            "a": integer(), "point_a": integer(), "b": integer(), "point_b": integer(),
        }))},
        "left_out": indices(), "release": indices(), "resting": indices(),
        "over": {"type": "boolean"}, "completed": {"type": "boolean"},
        "steps": {"type": "array", "items": object(json!({
            "step": {"type": "string"}, "outcome": {"type": "string"},
            "started_s": number("s"), "duration_s": number("s"),
        }))},
    })
}

/// One message in the recording's form.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    pub kind: Kind,
    pub tick: u64,
    /// The robot the message is of (û, u*, command), if any.
    pub robot: Option<RobotId>,
    pub json: Vec<u8>,
}

#[derive(Serialize)]
struct Stamp {
    tick: u64,
    time_s: f64,
}

#[derive(Serialize)]
struct RobotPose {
    id: u32,
    x: f64,
    y: f64,
    theta: f64,
    live: bool,
    fallen: bool,
}

#[derive(Serialize)]
struct FrameJson {
    #[serde(flatten)]
    at: Stamp,
    lockstep: bool,
    robots: Vec<RobotPose>,
}

#[derive(Serialize)]
struct TaskJson<'a> {
    robot: u32,
    task: &'a Task,
}

#[derive(Serialize)]
struct StepJson {
    step: StepKind,
    outcome: StepOutcome,
    started_s: f64,
    duration_s: f64,
}

#[derive(Serialize)]
struct DirectiveJson<'a> {
    #[serde(flatten)]
    at: Stamp,
    formed: bool,
    pairs_done: u32,
    pairs_goal: u32,
    tasks: Vec<TaskJson<'a>>,
    assemblies: Vec<Vec<usize>>,
    conn: &'a [ConnPair],
    left_out: Vec<u32>,
    release: Vec<usize>,
    resting: Vec<usize>,
    over: bool,
    completed: bool,
    steps: Vec<StepJson>,
}

#[derive(Serialize)]
struct UHatJson {
    #[serde(flatten)]
    at: Stamp,
    robot: u32,
    u: Twist,
    target: Twist,
    blocked_by: Vec<usize>,
}

#[derive(Serialize)]
struct UStarJson {
    #[serde(flatten)]
    at: Stamp,
    robot: u32,
    u: Twist,
}

#[derive(Serialize)]
struct CommandJson {
    #[serde(flatten)]
    at: Stamp,
    robot: u32,
    left: f64,
    right: f64,
}

#[derive(Serialize)]
struct RobotStatusJson {
    id: u32,
    pilot: bool,
    alive: bool,
    busy: bool,
    assembly: Option<u32>,
    pairs: u32,
}

#[derive(Serialize)]
struct StatusJson {
    #[serde(flatten)]
    at: Stamp,
    formed: bool,
    pairs_done: u32,
    pairs_goal: u32,
    left_out: Vec<u32>,
    robots: Vec<RobotStatusJson>,
}

fn bytes(v: &impl Serialize) -> Vec<u8> {
    serde_json::to_vec(v).expect("recorded messages serialise")
}

/// The recording's entries of one wire message (a u* message gives one per member); `ids` are
/// the scenario's robot ids in scenario order and `dt` its control period. A message naming a
/// robot the scenario lacks gives none.
pub fn entries(header: &Header, msg: &Message, ids: &[RobotId], dt: f64) -> Vec<Entry> {
    let tick = header.tick;
    let at = || Stamp {
        tick,
        time_s: tick as f64 * dt,
    };
    let Some(kind) = Kind::of(msg) else {
        return Vec::new();
    };
    let entry = |robot: Option<RobotId>, json| Entry {
        kind,
        tick,
        robot,
        json,
    };
    let known = |r: RobotId| ids.contains(&r);
    match msg {
        Message::PoseFrame(f) => {
            let robots = f.poses.iter().zip(ids).enumerate();
            let robots = robots
                .map(|(k, (p, id))| robot_pose(*id, p, f.live.get(k), f.fallen.get(k)))
                .collect();
            let json = bytes(&FrameJson {
                at: at(),
                lockstep: f.lockstep,
                robots,
            });
            vec![entry(None, json)]
        }
        Message::Directive(d) => {
            let json = bytes(&DirectiveJson {
                at: at(),
                formed: d.formed,
                pairs_done: d.pairs_done,
                pairs_goal: d.pairs_goal,
                tasks: d
                    .tasks
                    .iter()
                    .zip(ids)
                    .map(|(task, id)| TaskJson { robot: id.0, task })
                    .collect(),
                assemblies: d
                    .assemblies
                    .iter()
                    .map(|a| a.iter().map(|r| r.get()).collect())
                    .collect(),
                conn: &d.conn,
                left_out: d.left_out.iter().map(|r| r.0).collect(),
                release: d.release.iter().map(|r| r.get()).collect(),
                resting: d.resting.iter().map(|r| r.get()).collect(),
                over: d.over,
                completed: d.completed,
                steps: d
                    .steps
                    .iter()
                    .map(|s| StepJson {
                        step: s.kind,
                        outcome: s.outcome,
                        started_s: s.started_s,
                        duration_s: s.duration_s,
                    })
                    .collect(),
            });
            vec![entry(None, json)]
        }
        Message::UHat(u) if known(u.robot) => {
            let json = bytes(&UHatJson {
                at: at(),
                robot: u.robot.0,
                u: u.u,
                target: u.target,
                blocked_by: u.blocked_by.iter().map(|r| r.get()).collect(),
            });
            vec![entry(Some(u.robot), json)]
        }
        Message::UStar(u) => u
            .commands
            .iter()
            .filter_map(|&(r, twist)| {
                let id = *ids.get(r.get())?;
                let json = bytes(&UStarJson {
                    at: at(),
                    robot: id.0,
                    u: twist,
                });
                Some(entry(Some(id), json))
            })
            .collect(),
        Message::Command(c) if known(c.robot) => {
            let json = bytes(&CommandJson {
                at: at(),
                robot: c.robot.0,
                left: c.pwm.left,
                right: c.pwm.right,
            });
            vec![entry(Some(c.robot), json)]
        }
        Message::Status(s) => {
            let robots = s.robots.iter().map(|r| RobotStatusJson {
                id: r.id.0,
                pilot: r.pilot,
                alive: r.alive,
                busy: r.busy,
                assembly: r.assembly,
                pairs: r.pairs,
            });
            let json = bytes(&StatusJson {
                at: at(),
                formed: s.formed,
                pairs_done: s.pairs_done,
                pairs_goal: s.pairs_goal,
                left_out: s.left_out.iter().map(|r| r.0).collect(),
                robots: robots.collect(),
            });
            vec![entry(None, json)]
        }
        Message::Stop(_) => vec![entry(None, bytes(&at()))],
        Message::UHat(_) | Message::Command(_) | Message::AgentSight(_) => Vec::new(),
    }
}

fn robot_pose(id: RobotId, p: &Pose, live: Option<&bool>, fallen: Option<&bool>) -> RobotPose {
    RobotPose {
        id: id.0,
        x: p.x,
        y: p.y,
        theta: p.theta,
        live: live.copied().unwrap_or(false),
        fallen: fallen.copied().unwrap_or(false),
    }
}

/// Where two JSON texts of the same shape first differ: the path of the value there (e.g.
/// `robots[2].x`) and the two values as written. None when they are equal. Exact: it compares
/// the texts, never numbers parsed from them.
pub fn first_difference(recorded: &[u8], replayed: &[u8]) -> Option<Difference> {
    let at = recorded.iter().zip(replayed).position(|(a, b)| a != b);
    let at = match at {
        Some(at) => at,
        None if recorded.len() == replayed.len() => return None,
        None => recorded.len().min(replayed.len()),
    };
    let (path, start) = path_at(recorded, at);
    Some(Difference {
        path,
        recorded: token_from(recorded, start),
        replayed: token_from(replayed, start),
    })
}

/// Where and how two messages differ.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Difference {
    /// The JSON path of the value that differs.
    pub path: String,
    pub recorded: String,
    pub replayed: String,
}

impl Difference {
    /// The index of the first array on the path, when the path starts with `name[`: which
    /// robot of a per-robot list differs.
    pub fn index_in(&self, name: &str) -> Option<usize> {
        let rest = self.path.strip_prefix(name)?.strip_prefix('[')?;
        rest[..rest.find(']')?].parse().ok()
    }
}

/// The path of the value being written at byte `at` of `text`, and where that value starts.
fn path_at(text: &[u8], at: usize) -> (String, usize) {
    // Each open container: an object with the key being written, or an array with its index.
    enum Open {
        Object(String),
        Array(usize),
    }
    let mut stack: Vec<Open> = Vec::new();
    let mut value_start = 0;
    let mut i = 0;
    while i < at.min(text.len()) {
        match text[i] {
            b'{' => {
                stack.push(Open::Object(String::new()));
                value_start = i + 1;
            }
            b'[' => {
                stack.push(Open::Array(0));
                value_start = i + 1;
            }
            b'}' | b']' => {
                stack.pop();
            }
            b',' => {
                if let Some(Open::Array(k)) = stack.last_mut() {
                    *k += 1;
                }
                value_start = i + 1;
            }
            b'"' => {
                let end = string_end(text, i);
                if let Some(Open::Object(key)) = stack.last_mut()
                    && text.get(end + 1) == Some(&b':')
                {
                    *key = String::from_utf8_lossy(&text[i + 1..end]).into_owned();
                    i = end + 1;
                    value_start = end + 2;
                } else {
                    i = end;
                }
            }
            _ => {}
        }
        i += 1;
    }
    let mut path = String::new();
    for open in &stack {
        match open {
            Open::Object(key) if !key.is_empty() => {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(key);
            }
            Open::Object(_) => {}
            Open::Array(k) => path.push_str(&format!("[{k}]")),
        }
    }
    (path, value_start.min(at))
}

/// The index of the quote that closes the string opening at `open`.
fn string_end(text: &[u8], open: usize) -> usize {
    let mut i = open + 1;
    while i < text.len() {
        match text[i] {
            b'\\' => i += 2,
            b'"' => return i,
            _ => i += 1,
        }
    }
    text.len()
}

/// The scalar (or the start of the container) written from `start`.
fn token_from(text: &[u8], start: usize) -> String {
    let rest = &text[start.min(text.len())..];
    let end = rest
        .iter()
        .position(|&b| matches!(b, b',' | b'}' | b']'))
        .unwrap_or(rest.len())
        .clamp(1.min(rest.len()), 60);
    String::from_utf8_lossy(&rest[..end]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(a: &str, b: &str, path: &str, recorded: &str, replayed: &str) {
        let d = first_difference(a.as_bytes(), b.as_bytes()).expect("they differ");
        assert_eq!(
            (d.path.as_str(), d.recorded.as_str(), d.replayed.as_str()),
            (path, recorded, replayed)
        );
    }

    #[test]
    fn the_first_difference_is_named_by_its_path() {
        let a = r#"{"tick":3,"robots":[{"id":1,"x":0.5},{"id":2,"x":0.25}]}"#;
        let b = r#"{"tick":3,"robots":[{"id":1,"x":0.5},{"id":2,"x":0.26}]}"#;
        check(a, b, "robots[1].x", "0.25", "0.26");
        let c = r#"{"tick":3,"robots":[{"id":1,"x":0.5},{"id":2,"x":-0.25}]}"#;
        check(a, c, "robots[1].x", "0.25", "-0.25");
        check(
            r#"{"task":"Idle","n":[1,2,3]}"#,
            r#"{"task":"Idle","n":[1,2,4]}"#,
            "n[2]",
            "3",
            "4",
        );
        check(
            r#"{"s":"a,b","v":1}"#,
            r#"{"s":"a,b","v":2}"#,
            "v",
            "1",
            "2",
        );
        assert_eq!(first_difference(a.as_bytes(), a.as_bytes()), None);
        let d = first_difference(a.as_bytes(), b.as_bytes()).unwrap();
        assert_eq!(d.index_in("robots"), Some(1));
    }

    #[test]
    fn every_kind_has_a_schema_naming_its_fields() {
        for k in Kind::ALL {
            let s = k.schema();
            assert_eq!(s["type"], "object", "{k:?}");
            assert!(s["properties"]["tick"].is_object(), "{k:?}");
            assert_eq!(Kind::from_topic(k.topic()), Some(k));
        }
    }
}
