//! The hardware file (`HW.toml`): where the poses come from and, per robot id, how its motors
//! are reached. Every error names the file and the field.

use puzzle_shared::{RobotId, Scenario};
use serde::Deserialize;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;

/// The whole hardware file.
#[derive(Debug, Clone, PartialEq)]
pub struct HardwareConfig {
    pub tracker: TrackerConfig,
    pub link: LinkConfig,
    /// Scenario order: `robots[k]` is the scenario's k-th robot.
    pub robots: Vec<RobotHardware>,
}

/// The pose source.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerConfig {
    /// Where the world receives the tracker's frames (NatNet: the data port, 1511 by default).
    pub listen: SocketAddr,
    /// A multicast group to join (Motive's default is 239.255.42.99); None: unicast.
    pub multicast: Option<std::net::Ipv4Addr>,
    /// The NatNet version the server streams, (major, minor).
    pub version: (u8, u8),
    /// The tracker's up axis: the floor is the other two.
    pub up: UpAxis,
}

/// Which axis of the tracker's frame points up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// Motive's default: the floor is x and −z.
    Y,
    /// The floor is x and y.
    Z,
}

/// The base station the robots connect to.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// Where the base station listens (the robots' firmware connects to port 8080).
    pub listen: SocketAddr,
}

/// One robot's link and rigid body.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotHardware {
    pub id: RobotId,
    /// The robot's IP address: a connection from it is this robot.
    pub address: IpAddr,
    pub protocol: Protocol,
    /// The tracker's rigid-body id of this robot.
    pub rigid_body: i32,
}

/// The firmware a robot speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// ASCII "L,R" out, "%04d,%04d" back, over TCP.
    Puzzlebot,
}

/// Why a hardware file was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}: {message}")]
pub struct ConfigError {
    pub file: String,
    pub message: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    tracker: RawTracker,
    link: RawLink,
    #[serde(default)]
    robot: Vec<RawRobot>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTracker {
    source: String,
    listen: String,
    multicast: Option<String>,
    #[serde(default = "default_version")]
    version: String,
    #[serde(default = "default_up")]
    up: UpAxis,
}

fn default_version() -> String {
    "3.1".into()
}

fn default_up() -> UpAxis {
    UpAxis::Y
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLink {
    listen: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    id: u32,
    address: String,
    protocol: Protocol,
    rigid_body: Option<i32>,
}

impl HardwareConfig {
    /// Reads and checks `path` against the scenario: every robot of the scenario needs exactly
    /// one entry, and no entry may name a robot the scenario lacks.
    pub fn load(path: &Path, s: &Scenario) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: file.clone(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, s).map_err(|message| ConfigError { file, message })
    }

    /// Reads and checks `path` without a scenario: the robots in file order (`puzzle
    /// calibrate` drives one robot of the file, whatever scenario it later joins).
    pub fn load_file(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: file.clone(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse_with(&text, |raw| {
            let mut out: Vec<RobotHardware> = Vec::new();
            for (n, r) in raw.into_iter().enumerate() {
                let entry = robot_entry(n, r, &out)?;
                if out.iter().any(|o| o.id == entry.id) {
                    return Err(format!(
                        "robot[{n}] (id {}): robot {} is listed twice",
                        entry.id, entry.id
                    ));
                }
                out.push(entry);
            }
            Ok(out)
        })
        .map_err(|message| ConfigError { file, message })
    }

    /// Parses the text of a hardware file; the error says which field is wrong.
    pub fn parse(text: &str, s: &Scenario) -> Result<Self, String> {
        Self::parse_with(text, |raw| robots(raw, s))
    }

    fn parse_with(
        text: &str,
        robots: impl FnOnce(Vec<RawRobot>) -> Result<Vec<RobotHardware>, String>,
    ) -> Result<Self, String> {
        let raw: RawFile = toml::from_str(text).map_err(|e| e.to_string().trim().to_string())?;
        if raw.tracker.source != "natnet" {
            return Err(format!(
                "tracker.source: {:?} is not a pose source this build reads (natnet)",
                raw.tracker.source
            ));
        }
        let tracker = TrackerConfig {
            listen: socket(&raw.tracker.listen, "tracker.listen")?,
            multicast: raw
                .tracker
                .multicast
                .as_deref()
                .map(multicast)
                .transpose()?,
            version: natnet_version(&raw.tracker.version)?,
            up: raw.tracker.up,
        };
        let link = LinkConfig {
            listen: socket(&raw.link.listen, "link.listen")?,
        };
        Ok(Self {
            tracker,
            link,
            robots: robots(raw.robot)?,
        })
    }
}

fn socket(text: &str, field: &str) -> Result<SocketAddr, String> {
    text.parse()
        .map_err(|_| format!("{field}: {text:?} is not an address:port such as 0.0.0.0:1511"))
}

fn multicast(text: &str) -> Result<std::net::Ipv4Addr, String> {
    text.parse()
        .ok()
        .filter(std::net::Ipv4Addr::is_multicast)
        .ok_or_else(|| format!("tracker.multicast: {text:?} is not an IPv4 multicast group"))
}

fn natnet_version(text: &str) -> Result<(u8, u8), String> {
    let bad = || format!("tracker.version: {text:?} is not a NatNet version from 3.0 to 4.x");
    let (major, minor) = text.split_once('.').ok_or_else(bad)?;
    let v: (u8, u8) = (
        major.parse().map_err(|_| bad())?,
        minor.parse().map_err(|_| bad())?,
    );
    if (3..=4).contains(&v.0) {
        Ok(v)
    } else {
        Err(bad())
    }
}

/// One `[[robot]]` entry, its address unlike those of `others`.
fn robot_entry<'a>(
    n: usize,
    r: RawRobot,
    others: impl IntoIterator<Item = &'a RobotHardware>,
) -> Result<RobotHardware, String> {
    let at = format!("robot[{n}] (id {})", r.id);
    let address: IpAddr = r
        .address
        .parse()
        .map_err(|_| format!("{at}.address: {:?} is not an IP address", r.address))?;
    if let Some(other) = others.into_iter().find(|o| o.address == address) {
        return Err(format!(
            "{at}.address: {address} is robot {}'s address too",
            other.id
        ));
    }
    Ok(RobotHardware {
        id: RobotId(r.id),
        address,
        protocol: r.protocol,
        rigid_body: r.rigid_body.unwrap_or(r.id as i32),
    })
}

/// The robots in scenario order.
fn robots(raw: Vec<RawRobot>, s: &Scenario) -> Result<Vec<RobotHardware>, String> {
    let mut out: Vec<Option<RobotHardware>> = vec![None; s.robots.len()];
    for (n, r) in raw.into_iter().enumerate() {
        let at = format!("robot[{n}] (id {})", r.id);
        let k = s
            .robots
            .iter()
            .position(|sr| sr.id.0 == r.id)
            .ok_or_else(|| format!("{at}: the scenario {:?} has no robot {}", s.name, r.id))?;
        if out[k].is_some() {
            return Err(format!("{at}: robot {} is listed twice", r.id));
        }
        let entry = robot_entry(n, r, out.iter().flatten())?;
        out[k] = Some(entry);
    }
    out.into_iter()
        .zip(&s.robots)
        .map(|(r, sr)| r.ok_or_else(|| format!("robot {}: no [[robot]] entry for it", sr.id)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mesh4() -> Scenario {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/mesh4.toml");
        Scenario::load(&p).expect("mesh4 loads")
    }

    const GOOD: &str = r#"
[tracker]
source = "natnet"
listen = "127.0.0.1:1511"
version = "4.1"

[link]
listen = "127.0.0.1:8080"

[[robot]]
id = 1
address = "127.0.0.101"
protocol = "puzzlebot"
[[robot]]
id = 2
address = "127.0.0.102"
protocol = "puzzlebot"
rigid_body = 7
[[robot]]
id = 3
address = "127.0.0.103"
protocol = "puzzlebot"
[[robot]]
id = 4
address = "127.0.0.104"
protocol = "puzzlebot"
"#;

    #[test]
    fn a_good_file_is_read_in_scenario_order() {
        let c = HardwareConfig::parse(GOOD, &mesh4()).expect("parses");
        assert_eq!(c.tracker.version, (4, 1));
        assert_eq!(c.tracker.up, UpAxis::Y);
        assert_eq!(c.robots.len(), 4);
        assert_eq!(c.robots[1].rigid_body, 7);
        assert_eq!(c.robots[0].rigid_body, 1);
        assert_eq!(c.robots[3].address.to_string(), "127.0.0.104");
    }

    #[test]
    fn a_bad_file_names_the_field() {
        let s = mesh4();
        let check = |text: &str, says: &str| {
            let e = HardwareConfig::parse(text, &s).expect_err("refused");
            assert!(e.contains(says), "{e:?} should mention {says:?}");
        };
        check(&GOOD.replace("127.0.0.1:1511", "nowhere"), "tracker.listen");
        check(&GOOD.replace("\"4.1\"", "\"2.9\""), "tracker.version");
        check(&GOOD.replace("\"natnet\"", "\"vicon\""), "tracker.source");
        check(
            &GOOD.replace("127.0.0.102", "127.0.0.101"),
            "robot 1's address",
        );
        check(&GOOD.replace("id = 4", "id = 9"), "has no robot 9");
        check(&GOOD.replace("id = 4", "id = 3"), "listed twice");
        check(
            &GOOD.replace("\"127.0.0.103\"", "\"robot3\""),
            "robot[2] (id 3).address",
        );
        check(
            &GOOD.replace(
                "protocol = \"puzzlebot\"\n[[robot]]\nid = 2",
                "protocol = \"ros\"\n[[robot]]\nid = 2",
            ),
            "protocol",
        );
        let missing: String = GOOD
            .split("[[robot]]")
            .take(4)
            .collect::<Vec<_>>()
            .join("[[robot]]");
        check(&missing, "robot 4: no [[robot]] entry");
    }
}
