//! Recording, replay and the live view: `--record FILE.mcap` on `simulate` and on `run` (the
//! world process records what it sees of the bus), `puzzle inspect`, `puzzle replay` (bit for
//! bit, and a hand-altered recording caught at the altered tick), bad recordings, and `--view`
//! serving pose frames to a WebSocket client while a swarm runs.

use crate::util::{puzzle, puzzle_bounded, scenario_path, stderr, stdout};
use mcap::records::{MessageHeader, Metadata, Record};
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::time::{Duration, Instant};

/// Every message of a recording per topic, read with the `mcap` crate: (log time, JSON).
pub(crate) fn messages_by_topic(path: &Path) -> BTreeMap<String, Vec<(u64, Value)>> {
    let buf = std::fs::read(path).expect("the recording exists");
    let mut out: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).expect("an MCAP file") {
        let m = m.expect("every message reads");
        let v = serde_json::from_slice(&m.data).expect("JSON messages");
        out.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    out
}

/// Each channel's schema (name, encoding, data) and message encoding, by topic.
fn channels(path: &Path) -> HashMap<String, (String, String, Value, String)> {
    let buf = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&buf)
        .unwrap()
        .expect("a summary section");
    summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().expect("every channel has a schema");
            let data: Value = serde_json::from_slice(&s.data).expect("a JSON schema");
            (
                c.topic.clone(),
                (
                    s.name.clone(),
                    s.encoding.clone(),
                    data,
                    c.message_encoding.clone(),
                ),
            )
        })
        .collect()
}

/// Every key of `v` is a property its schema names (one level down into lists of objects).
fn check_keys(topic: &str, v: &Value, schema: &Value) {
    let props = &schema["properties"];
    for (k, field) in v.as_object().expect("a JSON object") {
        assert!(props[k].is_object(), "{topic}: `{k}` is not in the schema");
        let items = &props[k]["items"]["properties"];
        if let (Some(list), true) = (field.as_array(), items.is_object()) {
            for item in list.iter().filter_map(Value::as_object) {
                for key in item.keys() {
                    assert!(
                        items[key].is_object(),
                        "{topic}: `{k}[].{key}` not in the schema"
                    );
                }
            }
        }
    }
}

#[test]
fn a_recorded_simulate_of_mesh4_has_a_schema_per_kind_and_a_frame_per_tick() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("mesh4.mcap");
    let mesh4 = scenario_path("mesh4").display().to_string();
    let o = puzzle(&[
        "simulate",
        &mesh4,
        "--json",
        "--record",
        &file.display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let summary: Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let ticks = summary["ticks"].as_u64().unwrap();
    let by_topic = messages_by_topic(&file);
    let chans = channels(&file);
    let kinds = [
        "/poses",
        "/directive",
        "/uhat",
        "/ustar",
        "/command",
        "/scene",
    ];
    let mut topics: Vec<&str> = chans.keys().map(String::as_str).collect();
    topics.sort();
    let mut expected = kinds.to_vec();
    expected.sort();
    assert_eq!(
        topics, expected,
        "one channel per message kind, and the scene"
    );
    for (topic, (name, encoding, schema, message_encoding)) in &chans {
        assert_eq!(encoding, "jsonschema", "{topic}");
        assert_eq!(message_encoding, "json", "{topic}");
        assert_eq!(schema["type"], "object", "{topic}");
        let want = if topic == "/scene" {
            "foxglove.SceneUpdate"
        } else {
            "puzzleswarm."
        };
        assert!(name.starts_with(want), "{topic}: schema {name}");
        if topic != "/scene" {
            for (_, v) in &by_topic[topic] {
                check_keys(topic, v, schema);
            }
        }
    }
    // Exactly one pose frame per tick, ticks 0 to the last, at the tick's simulated time.
    let frames = &by_topic["/poses"];
    let frame_ticks: Vec<u64> = frames
        .iter()
        .map(|(_, v)| v["tick"].as_u64().unwrap())
        .collect();
    assert_eq!(frame_ticks, (0..=ticks).collect::<Vec<_>>());
    for (t, v) in frames {
        assert_eq!(*t, v["tick"].as_u64().unwrap() * 10_000_000, "100 Hz");
        assert_eq!(v["robots"].as_array().unwrap().len(), 4);
    }
    // Every robot's û and command on every tick that acted (the last only decides it is over),
    // but for the robots the tick's directive lists as resting (their last command is driven
    // again); some do rest (robots that wait their turn).
    assert_eq!(by_topic["/directive"].len() as u64, ticks + 1);
    let resting: u64 = by_topic["/directive"][..ticks as usize]
        .iter()
        .map(|(_, v)| v["resting"].as_array().unwrap().len() as u64)
        .sum();
    assert!(resting > 0, "no robot ever rested");
    assert_eq!(by_topic["/uhat"].len() as u64, 4 * ticks - resting);
    assert_eq!(by_topic["/command"].len() as u64, 4 * ticks - resting);
    assert!(!by_topic["/ustar"].is_empty(), "assemblies got u*");
    // The scene draws every robot, the pairs and the targets, at 10 Hz.
    let (_, scene) = by_topic["/scene"].last().unwrap();
    let ids: Vec<&str> = scene["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids.len(), 6, "{ids:?}");
    assert!(
        ids.contains(&"pairs") && ids.contains(&"targets"),
        "{ids:?}"
    );
    assert_eq!(by_topic["/scene"].len() as u64, ticks / 10 + 1);
    // `puzzle inspect` says the same.
    let o = puzzle(&["inspect", "--json", &file.display().to_string()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(v["pose_frames"].as_u64(), Some(ticks + 1));
    assert_eq!(v["source"], "simulate");
    assert_eq!(v["summary"]["ticks"].as_u64(), Some(ticks));
    let o = puzzle(&["inspect", &file.display().to_string()]);
    assert!(stdout(&o).contains("/uhat") && stdout(&o).contains("puzzleswarm.UHat"));
    // A reader that is not ours, Python's `mcap` (the format's reference reader), sees the
    // same channels, schemas and counts.
    let python = python_mcap_counts(&file);
    for (topic, msgs) in &by_topic {
        let (name, encoding, _, _) = &chans[topic];
        let want = format!("{topic} {name} {encoding} {}", msgs.len());
        assert!(
            python.lines().any(|l| l == want),
            "{want} not in:\n{python}"
        );
    }
    assert_eq!(python.lines().count(), by_topic.len(), "{python}");
}

/// One line per channel, `topic schema-name schema-encoding messages`, as Python's `mcap`
/// reader counts them.
fn python_mcap_counts(file: &Path) -> String {
    const SCRIPT: &str = r#"
import sys, collections
try:
    from mcap.reader import make_reader
except ImportError:
    sys.exit("Python's mcap reader is missing: python3 -m pip install mcap (.ci/run does)")
counts = collections.Counter()
names = {}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        counts[channel.topic] += 1
        names[channel.topic] = (schema.name, schema.encoding)
for topic, n in sorted(counts.items()):
    print(topic, names[topic][0], names[topic][1], n)
"#;
    let o = std::process::Command::new("python3")
        .args(["-c", SCRIPT])
        .arg(file)
        .output()
        .expect("python3 runs (the test reads the recording with Python's mcap reader)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Writes `src`'s recording to `dst` with the mcap crate, the text of the pose frame of `tick`
/// changed by `alter` (text, so that the rest keeps its bytes and key order); every other
/// message is copied byte for byte.
fn rewrite(
    src: &Path,
    dst: &Path,
    tick: u64,
    alter: impl Fn(&str) -> String,
    meta: impl Fn(&mut Metadata),
) {
    let buf = std::fs::read(src).unwrap();
    let file = std::fs::File::create(dst).unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(std::io::BufWriter::new(file))
        .unwrap();
    let mut schemas = HashMap::new();
    let mut channels: HashMap<u16, (u16, String)> = HashMap::new();
    for record in mcap::read::ChunkFlattener::new(&buf).unwrap() {
        match record.unwrap() {
            Record::Schema { header, data } => {
                let id = w.add_schema(&header.name, &header.encoding, &data).unwrap();
                schemas.insert(header.id, id);
            }
            Record::Channel(c) if !channels.contains_key(&c.id) => {
                let id = w
                    .add_channel(
                        schemas[&c.schema_id],
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .unwrap();
                channels.insert(c.id, (id, c.topic));
            }
            Record::Metadata(mut m) => {
                meta(&mut m);
                w.write_metadata(&m).unwrap();
            }
            Record::Message { header, data } => {
                let (id, topic) = &channels[&header.channel_id];
                let mut data = data.into_owned();
                if topic == "/poses" {
                    let v: Value = serde_json::from_slice(&data).unwrap();
                    if v["tick"].as_u64() == Some(tick) {
                        data = alter(std::str::from_utf8(&data).unwrap()).into_bytes();
                    }
                }
                let header = MessageHeader {
                    channel_id: *id,
                    ..header
                };
                w.write_to_known_channel(&header, &data).unwrap();
            }
            _ => {}
        }
    }
    w.finish().unwrap();
}

/// The animated SVG moves and turns each of `robots` bodies through one key frame per sample
/// of the run (10 Hz, and its end), over the run's simulated time.
fn check_animation(svg: &str, robots: usize, ticks: u64) {
    assert_eq!(
        svg.matches("<g id=\"robot-").count(),
        robots,
        "one body per robot"
    );
    let attr = |tag: &str, name: &str| -> String {
        let at = tag.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        tag[at..at + tag[at..].find('"').unwrap()].to_string()
    };
    let anims: Vec<&str> = svg.split("<animateTransform").skip(1).collect();
    assert_eq!(anims.len(), 2 * robots, "a translation and a turn each");
    let samples = ticks / 10 + 1;
    for a in anims {
        let values = attr(a, "values").split(';').count() as u64;
        let times = attr(a, "keyTimes");
        let times: Vec<f64> = times.split(';').map(|t| t.parse().unwrap()).collect();
        assert_eq!(values, times.len() as u64, "a key time per value");
        assert!(
            (samples..=samples + 1).contains(&values),
            "{values} key frames, {ticks} ticks"
        );
        assert_eq!((times[0], *times.last().unwrap()), (0.0, 1.0));
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "key times in order");
        let dur: f64 = attr(a, "dur").trim_end_matches('s').parse().unwrap();
        assert!(
            (dur - ticks as f64 * 0.01).abs() < 1e-3,
            "dur {dur} for {ticks} ticks"
        );
    }
}

#[test]
fn replay_of_a_lockstep_run_matches_and_a_hand_altered_recording_is_caught() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("run.mcap");
    let (o, _) = puzzle_bounded(
        &[
            "run",
            "--lockstep",
            "--no-plot",
            "--json",
            "--record",
            &file.display().to_string(),
        ],
        Duration::from_secs(300),
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let run: Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    // The world recorded what it saw of the bus: the agents' û and u*, and the status too.
    let by_topic = messages_by_topic(&file);
    for topic in [
        "/poses",
        "/directive",
        "/uhat",
        "/ustar",
        "/command",
        "/status",
    ] {
        assert!(
            by_topic.get(topic).is_some_and(|m| !m.is_empty()),
            "{topic} recorded"
        );
    }
    let ticks = run["ticks"].as_u64().unwrap();
    assert_eq!(
        by_topic["/poses"].len() as u64,
        ticks + 1,
        "one frame per tick"
    );
    let path = file.display().to_string();
    let animation = dir.path().join("run.svg");
    let o = puzzle(&[
        "replay",
        &path,
        "--animate",
        &animation.display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("MATCHES"), "{}", stdout(&o));
    check_animation(&std::fs::read_to_string(&animation).unwrap(), 4, ticks);

    // One coordinate of robot 3 (the third in scenario order) moved by a micrometre at tick 500.
    let altered = dir.path().join("altered.mcap");
    rewrite(
        &file,
        &altered,
        500,
        |text| {
            // The third robot's `"x":` is the third in the frame; its number ends at a comma.
            let at = text.match_indices("\"x\":").nth(2).unwrap().0 + 4;
            let end = at + text[at..].find(',').unwrap();
            let x: f64 = text[at..end].parse().unwrap();
            format!("{}{}{}", &text[..at], x + 1e-6, &text[end..])
        },
        |_| {},
    );
    let o = puzzle(&["replay", &altered.display().to_string()]);
    assert_eq!(o.status.code(), Some(1), "{}{}", stdout(&o), stderr(&o));
    let said = stdout(&o);
    assert!(
        said.contains("tick 500 ") && said.contains("pose frame"),
        "{said}"
    );
    assert!(
        said.contains("of robot 3") && said.contains("robots[2].x"),
        "{said}"
    );

    // Until tick 499 the altered recording still matches, and the picture is drawn.
    let picture = dir.path().join("at-4.99.svg");
    let o = puzzle(&[
        "replay",
        &altered.display().to_string(),
        "--until",
        "4.99",
        "--plot",
        &picture.display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    assert!(std::fs::read_to_string(&picture).unwrap().contains("<svg"));

    // A recording of another format version is refused, naming the file and the version.
    let future = dir.path().join("future.mcap");
    rewrite(
        &file,
        &future,
        u64::MAX,
        |t| t.to_string(),
        |m| {
            if m.name == "puzzleswarm" {
                m.metadata.insert("format_version".into(), "99".into());
            }
        },
    );
    let o = puzzle(&["replay", &future.display().to_string()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("future.mcap") && stderr(&o).contains("format version 99"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_missing_corrupt_or_foreign_recording_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.mcap").display().to_string();
    let o = puzzle(&["replay", &missing]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains(&missing) && stderr(&o).contains("cannot read"),
        "{}",
        stderr(&o)
    );

    let garbage = crate::util::write(dir.path(), "garbage.mcap", "not a recording at all");
    let o = puzzle(&["inspect", &garbage]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not an MCAP file"), "{}", stderr(&o));

    // A valid MCAP file that is not a recording of ours.
    let foreign = dir.path().join("foreign.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&foreign).unwrap(),
    ))
    .unwrap();
    let ch = w
        .add_channel(0, "/chatter", "json", &BTreeMap::new())
        .unwrap();
    let header = MessageHeader {
        channel_id: ch,
        sequence: 1,
        log_time: 0,
        publish_time: 0,
    };
    w.write_to_known_channel(&header, b"{}").unwrap();
    w.finish().unwrap();
    drop(w);
    let o = puzzle(&["replay", &foreign.display().to_string()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("not a PuzzleSwarm recording"),
        "{}",
        stderr(&o)
    );

    // A recording cut short in its middle is reported, not a panic.
    let good = dir.path().join("good.mcap");
    let o = puzzle(&[
        "simulate",
        "--json",
        "--record",
        &good.display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let bytes = std::fs::read(&good).unwrap();
    let cut = crate::util::write(dir.path(), "cut.mcap", "");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let o = puzzle(&["replay", &cut]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("cut.mcap") && stderr(&o).contains("corrupt"),
        "{}",
        stderr(&o)
    );

    let o = puzzle(&[
        "simulate",
        "--record",
        &dir.path().join("x.txt").display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains(".mcap"), "{}", stderr(&o));

    // An animation is an SVG: another name is refused before the replay runs.
    let good = good.display().to_string();
    let o = puzzle(&["replay", &good, "--animate", "run.gif"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("run.gif") && stderr(&o).contains(".svg"),
        "{}",
        stderr(&o)
    );
}

/// Reads WebSocket messages until `want` is satisfied or the deadline passes.
fn read_until<S: std::io::Read + std::io::Write>(
    ws: &mut tungstenite::WebSocket<S>,
    deadline: Instant,
    mut want: impl FnMut(tungstenite::Message) -> bool,
) {
    while Instant::now() < deadline {
        match ws.read() {
            Ok(m) => {
                if want(m) {
                    return;
                }
            }
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => panic!("the view closed early: {e}"),
        }
    }
    panic!("nothing wanted came before the deadline");
}

#[test]
fn a_websocket_client_of_view_receives_pose_frames_while_the_swarm_runs() {
    use tungstenite::client::IntoClientRequest;
    let port = puzzleswarm::procs::free_loopback_port().unwrap();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_puzzle"))
        .args(["run", "--no-plot", "--json", &format!("--view={port}")])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("puzzle starts");
    // The world process listens once its scenario is loaded; the swarm runs for ~17 s of real time.
    let deadline = Instant::now() + Duration::from_secs(120);
    let url = format!("ws://127.0.0.1:{port}");
    let mut ws = loop {
        let mut req = url.as_str().into_client_request().unwrap();
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            puzzleswarm::view::SUBPROTOCOL.parse().unwrap(),
        );
        match tungstenite::connect(req) {
            Ok((ws, resp)) => {
                assert_eq!(
                    resp.headers()["Sec-WebSocket-Protocol"],
                    puzzleswarm::view::SUBPROTOCOL
                );
                break ws;
            }
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => panic!("no view on {url}: {e}"),
        }
    };
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
    }
    let mut poses_channel = None;
    read_until(&mut ws, deadline, |m| {
        let Ok(text) = m.into_text() else {
            return false;
        };
        let v: Value = serde_json::from_str(&text).unwrap_or_default();
        if v["op"] == "advertise" {
            poses_channel = v["channels"]
                .as_array()
                .unwrap()
                .iter()
                .find(|c| c["topic"] == "/poses")
                .map(|c| c["id"].as_u64().unwrap());
        }
        poses_channel.is_some()
    });
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{"id": 7, "channelId": poses_channel.unwrap()}],
    });
    ws.send(tungstenite::Message::Text(subscribe.to_string()))
        .unwrap();
    let mut ticks = Vec::new();
    read_until(&mut ws, deadline, |m| {
        if let tungstenite::Message::Binary(b) = m {
            assert_eq!(b[0], 1, "messageData");
            assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 7);
            let v: Value = serde_json::from_slice(&b[13..]).unwrap();
            assert_eq!(v["robots"].as_array().unwrap().len(), 4);
            ticks.push(v["tick"].as_u64().unwrap());
        }
        ticks.len() >= 20
    });
    assert!(
        ticks.windows(2).all(|w| w[0] < w[1]),
        "frames in tick order: {ticks:?}"
    );
    drop(ws);
    // The run ends by itself (formed, or in real time on a loaded host maybe not: either way
    // the view did not stop it).
    let o = crate::util::bounded_output(child, "puzzle run --view", Duration::from_secs(300));
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
}
