//! The versioned binary encoding of every message between processes.
//!
//! Layout (little-endian): magic `b"PZ"`, version (u8), kind (u8), sender (u32), sequence (u64),
//! tick (u64), then the kind's payload. Lists are a u32 count followed by the items. The decoder
//! checks every length before reading, rejects unknown versions and kinds, non-finite numbers and
//! trailing bytes, and never panics: a receiver counts what it rejects and carries on.

use puzzle_shared::{ConnPair, Pose, Task};

/// Encoding version; a decoder refuses any other.
pub const VERSION: u8 = 5;
const MAGIC: [u8; 2] = *b"PZ";
const HEADER: usize = 24;

/// Who sent a message, its sequence number and the tick it belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    pub sender: u32,
    pub seq: u64,
    pub tick: u64,
}

/// Every message the processes exchange.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// World → all: every robot's pose (scenario order) at `tick`, and the scenario's hash so
    /// that processes started on different scenario files refuse each other.
    /// `live[k]`: robot k's agent is alive as the world sees it (the one liveness view the
    /// coordinator's schedule uses, so every process agrees tick by tick). `lockstep`: the world
    /// waits for every live agent before it steps (else it steps on the wall clock).
    PoseFrame {
        scenario_hash: u64,
        lockstep: bool,
        poses: Vec<Pose>,
        live: Vec<bool>,
        /// `fallen[k]`: robot k fell into a gap (the support model); it fails the running step.
        fallen: Vec<bool>,
    },
    /// Coordinator → agents: each robot's task, its assembly (index into `assemblies`) and C_conn.
    /// `formed`: every pair of the executed goal is connected; that goal is the whole goal when
    /// `left_out` (robot ids, lost or cut off) is empty, and the run is then over;
    /// `pairs_done` of `pairs_goal`. It carries the tick's poses and the world's mode of time on
    /// from the frame it answers, so an agent needs no other message to act on the tick.
    Directive {
        scenario_hash: u64,
        lockstep: bool,
        poses: Vec<Pose>,
        formed: bool,
        pairs_done: u32,
        pairs_goal: u32,
        tasks: Vec<Task>,
        assemblies: Vec<Vec<u32>>,
        conn: Vec<ConnPair>,
        left_out: Vec<u32>,
        /// Robots (indices) whose couplings the world releases before it steps this tick (every
        /// tick of a `decouple` step).
        release: Vec<u32>,
        /// The behaviour sequence is over (every step done, or one failed or ran out of time):
        /// the run ends. `completed`: every step was done.
        over: bool,
        completed: bool,
        /// The steps finished so far, in order: outcome (0 done, 1 timed out, 2 failed), start
        /// and duration in simulated seconds.
        steps: Vec<(u8, f64, f64)>,
    },
    /// Agent → coordinator and followers: û after mimic and bias (for the QP), its own target
    /// before them (for followers to mimic), and who blocks its corridors (robot indices).
    UHat {
        robot: u32,
        u: [f64; 2],
        target: [f64; 2],
        blocked_by: Vec<u32>,
    },
    /// Coordinator → agents: u* for the members of the assemblies (robot index, command).
    UStar { commands: Vec<(u32, [f64; 2])> },
    /// Agent → world: wheel PWM (left, right) of one robot.
    Command { robot: u32, pwm: [f64; 2] },
    /// Coordinator → anyone asking (`puzzle status`): the swarm as the coordinator sees it.
    /// `formed` as in [`Message::Directive`]: of the goal without the robots in `left_out`.
    Status {
        formed: bool,
        pairs_done: u32,
        pairs_goal: u32,
        left_out: Vec<u32>,
        robots: Vec<RobotStatus>,
    },
}

/// One robot in a [`Message::Status`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RobotStatus {
    pub id: u32,
    pub pilot: bool,
    pub alive: bool,
    pub busy: bool,
    /// Index of its assembly, `None` when free.
    pub assembly: Option<u32>,
    /// Connection pairs it takes part in (C_conn).
    pub pairs: u32,
}

impl Message {
    fn kind(&self) -> u8 {
        match self {
            Message::PoseFrame { .. } => 1,
            Message::Directive { .. } => 2,
            Message::UHat { .. } => 3,
            Message::UStar { .. } => 4,
            Message::Command { .. } => 5,
            Message::Status { .. } => 6,
        }
    }
}

/// Why bytes were not a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("not a PuzzleSwarm message (bad magic)")]
    BadMagic,
    #[error("encoding version {0} (this build speaks {VERSION})")]
    UnknownVersion(u8),
    #[error("unknown message kind {0}")]
    UnknownKind(u8),
    #[error("truncated: needed {needed} more bytes at offset {at}")]
    Truncated { at: usize, needed: usize },
    #[error("{0} trailing bytes")]
    Trailing(usize),
    #[error("non-finite number in {0}")]
    NonFinite(&'static str),
    #[error("invalid value in {0}")]
    Invalid(&'static str),
}

/// Encodes a message with its header.
pub fn encode(header: &Header, msg: &Message) -> Vec<u8> {
    let mut w = Writer(Vec::with_capacity(64));
    w.0.extend_from_slice(&MAGIC);
    w.u8(VERSION);
    w.u8(msg.kind());
    w.u32(header.sender);
    w.u64(header.seq);
    w.u64(header.tick);
    match msg {
        Message::PoseFrame {
            scenario_hash,
            lockstep,
            poses,
            live,
            fallen,
        } => {
            w.u64(*scenario_hash);
            w.u8(*lockstep as u8);
            w.poses(poses);
            for flags in [live, fallen] {
                w.u32(flags.len() as u32);
                for &l in flags {
                    w.u8(l as u8);
                }
            }
        }
        Message::Directive { .. } => w.directive(msg),
        Message::UHat {
            robot,
            u,
            target,
            blocked_by,
        } => {
            w.u32(*robot);
            w.f64(u[0]);
            w.f64(u[1]);
            w.f64(target[0]);
            w.f64(target[1]);
            w.u32s(blocked_by);
        }
        Message::UStar { commands } => {
            w.u32(commands.len() as u32);
            for (r, u) in commands {
                w.u32(*r);
                w.f64(u[0]);
                w.f64(u[1]);
            }
        }
        Message::Command { robot, pwm } => {
            w.u32(*robot);
            w.f64(pwm[0]);
            w.f64(pwm[1]);
        }
        Message::Status { .. } => w.status(msg),
    }
    w.0
}

/// Decodes one message; any defect is an error, never a panic.
pub fn decode(bytes: &[u8]) -> Result<(Header, Message), DecodeError> {
    let mut r = Reader { b: bytes, at: 0 };
    if bytes.len() < 2 || bytes[..2] != MAGIC {
        return Err(DecodeError::BadMagic);
    }
    r.at = 2;
    let version = r.u8()?;
    if version != VERSION {
        return Err(DecodeError::UnknownVersion(version));
    }
    let kind = r.u8()?;
    let header = Header {
        sender: r.u32()?,
        seq: r.u64()?,
        tick: r.u64()?,
    };
    debug_assert_eq!(r.at, HEADER);
    let msg = match kind {
        1 => r.pose_frame()?,
        2 => r.directive()?,
        3 => {
            let robot = r.u32()?;
            let u = [r.finite("û")?, r.finite("û")?];
            let target = [r.finite("û")?, r.finite("û")?];
            let blocked_by = r.u32s()?;
            Message::UHat {
                robot,
                u,
                target,
                blocked_by,
            }
        }
        4 => {
            let n = r.count(20)?;
            let mut commands = Vec::with_capacity(n);
            for _ in 0..n {
                commands.push((r.u32()?, [r.finite("u*")?, r.finite("u*")?]));
            }
            Message::UStar { commands }
        }
        5 => Message::Command {
            robot: r.u32()?,
            pwm: [r.finite("PWM")?, r.finite("PWM")?],
        },
        6 => r.status()?,
        k => return Err(DecodeError::UnknownKind(k)),
    };
    if r.at != bytes.len() {
        return Err(DecodeError::Trailing(bytes.len() - r.at));
    }
    Ok((header, msg))
}

impl Writer {
    /// The body of a [`Message::Directive`].
    fn directive(&mut self, msg: &Message) {
        let Message::Directive {
            scenario_hash,
            formed,
            pairs_done,
            pairs_goal,
            tasks,
            assemblies,
            conn,
            left_out,
            lockstep,
            poses,
            release,
            over,
            completed,
            steps,
        } = msg
        else {
            return;
        };
        self.u64(*scenario_hash);
        self.u8(*lockstep as u8);
        self.poses(poses);
        self.u8(*formed as u8);
        self.u32(*pairs_done);
        self.u32(*pairs_goal);
        self.u32(tasks.len() as u32);
        for t in tasks {
            self.task(t);
        }
        self.u32(assemblies.len() as u32);
        for a in assemblies {
            self.u32s(a);
        }
        self.u32(conn.len() as u32);
        for c in conn {
            self.u32(c.a as u32);
            self.u8(c.point_a as u8);
            self.u32(c.b as u32);
            self.u8(c.point_b as u8);
        }
        self.u32s(left_out);
        self.u32s(release);
        self.u8(*over as u8);
        self.u8(*completed as u8);
        self.u32(steps.len() as u32);
        for (outcome, start, duration) in steps {
            self.u8(*outcome);
            self.f64(*start);
            self.f64(*duration);
        }
    }

    /// The body of a [`Message::Status`].
    fn status(&mut self, msg: &Message) {
        let Message::Status {
            formed,
            pairs_done,
            pairs_goal,
            left_out,
            robots,
        } = msg
        else {
            return;
        };
        self.u8(*formed as u8);
        self.u32(*pairs_done);
        self.u32(*pairs_goal);
        self.u32s(left_out);
        self.u32(robots.len() as u32);
        for r in robots {
            self.u32(r.id);
            self.u8(r.pilot as u8);
            self.u8(r.alive as u8);
            self.u8(r.busy as u8);
            self.u32(r.assembly.unwrap_or(u32::MAX));
            self.u32(r.pairs);
        }
    }
}

impl Reader<'_> {
    /// The body of a [`Message::PoseFrame`].
    fn pose_frame(&mut self) -> Result<Message, DecodeError> {
        let scenario_hash = self.u64()?;
        let lockstep = self.flag("pose frame")?;
        let poses = self.poses("pose frame")?;
        let nl = self.count(1)?;
        let live = (0..nl)
            .map(|_| self.flag("pose frame"))
            .collect::<Result<_, _>>()?;
        let nf = self.count(1)?;
        let fallen = (0..nf)
            .map(|_| self.flag("pose frame"))
            .collect::<Result<_, _>>()?;
        Ok(Message::PoseFrame {
            scenario_hash,
            lockstep,
            poses,
            live,
            fallen,
        })
    }

    /// The body of a [`Message::Directive`].
    fn directive(&mut self) -> Result<Message, DecodeError> {
        let scenario_hash = self.u64()?;
        let lockstep = self.flag("directive")?;
        let poses = self.poses("directive")?;
        let formed = self.flag("directive")?;
        let pairs_done = self.u32()?;
        let pairs_goal = self.u32()?;
        let n = self.count(1)?;
        let tasks = (0..n).map(|_| self.task()).collect::<Result<_, _>>()?;
        let na = self.count(4)?;
        let mut assemblies = Vec::with_capacity(na);
        for _ in 0..na {
            assemblies.push(self.u32s()?);
        }
        let nc = self.count(10)?;
        let mut conn = Vec::with_capacity(nc);
        for _ in 0..nc {
            conn.push(ConnPair {
                a: self.u32()? as usize,
                point_a: self.u8()? as usize,
                b: self.u32()? as usize,
                point_b: self.u8()? as usize,
            });
        }
        let left_out = self.u32s()?;
        let release = self.u32s()?;
        let over = self.flag("directive")?;
        let completed = self.flag("directive")?;
        let ns = self.count(17)?;
        let mut steps = Vec::with_capacity(ns);
        for _ in 0..ns {
            let outcome = self.u8()?;
            if outcome > 2 {
                return Err(DecodeError::Invalid("directive"));
            }
            steps.push((
                outcome,
                self.finite("directive")?,
                self.finite("directive")?,
            ));
        }
        Ok(Message::Directive {
            scenario_hash,
            lockstep,
            poses,
            formed,
            pairs_done,
            pairs_goal,
            tasks,
            assemblies,
            conn,
            left_out,
            release,
            over,
            completed,
            steps,
        })
    }

    /// The body of a [`Message::Status`].
    fn status(&mut self) -> Result<Message, DecodeError> {
        let formed = self.flag("status")?;
        let pairs_done = self.u32()?;
        let pairs_goal = self.u32()?;
        let left_out = self.u32s()?;
        let n = self.count(15)?;
        let mut robots = Vec::with_capacity(n);
        for _ in 0..n {
            robots.push(RobotStatus {
                id: self.u32()?,
                pilot: self.flag("status")?,
                alive: self.flag("status")?,
                busy: self.flag("status")?,
                assembly: Some(self.u32()?).filter(|&a| a != u32::MAX),
                pairs: self.u32()?,
            });
        }
        Ok(Message::Status {
            formed,
            pairs_done,
            pairs_goal,
            left_out,
            robots,
        })
    }
}

struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// A counted list of u32.
    fn u32s(&mut self, v: &[u32]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.u32(x);
        }
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// A counted list of poses.
    fn poses(&mut self, ps: &[Pose]) {
        self.u32(ps.len() as u32);
        for p in ps {
            self.pose(p);
        }
    }
    fn pose(&mut self, p: &Pose) {
        self.f64(p.x);
        self.f64(p.y);
        self.f64(p.theta);
    }
    fn task(&mut self, t: &Task) {
        match *t {
            Task::Idle => self.u8(0),
            Task::Hold => self.u8(1),
            Task::Dock {
                pair,
                partner,
                my_point,
                partner_point,
                relative,
                approach,
            } => {
                self.u8(2);
                self.u32(pair as u32);
                self.u32(partner as u32);
                self.u8(my_point as u8);
                self.u8(partner_point as u8);
                self.pose(&relative);
                self.u8((approach + 1) as u8);
            }
            Task::Follow { leader } => {
                self.u8(3);
                self.u32(leader as u32);
            }
            Task::Clear { goal } => {
                self.u8(4);
                self.f64(goal[0]);
                self.f64(goal[1]);
            }
            Task::Steer { u } => {
                self.u8(5);
                self.f64(u[0]);
                self.f64(u[1]);
            }
            Task::Release { speed } => {
                self.u8(6);
                self.f64(speed);
            }
            Task::Goto { goal } => {
                self.u8(7);
                self.f64(goal[0]);
                self.f64(goal[1]);
            }
        }
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], DecodeError> {
        if self.b.len() - self.at < n {
            return Err(DecodeError::Truncated {
                at: self.at,
                needed: n - (self.b.len() - self.at),
            });
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn u64(&mut self) -> Result<u64, DecodeError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn f64(&mut self) -> Result<f64, DecodeError> {
        Ok(f64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    /// A counted list of u32.
    fn u32s(&mut self) -> Result<Vec<u32>, DecodeError> {
        let n = self.count(4)?;
        (0..n).map(|_| self.u32()).collect()
    }
    fn flag(&mut self, what: &'static str) -> Result<bool, DecodeError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(DecodeError::Invalid(what)),
        }
    }
    fn finite(&mut self, what: &'static str) -> Result<f64, DecodeError> {
        let v = self.f64()?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(DecodeError::NonFinite(what))
        }
    }
    /// A list count whose items take at least `min_item` bytes each: a count larger than the
    /// remaining bytes could hold is garbage, caught before any allocation.
    fn count(&mut self, min_item: usize) -> Result<usize, DecodeError> {
        let n = self.u32()? as usize;
        let left = self.b.len() - self.at;
        if n.saturating_mul(min_item) > left {
            return Err(DecodeError::Truncated {
                at: self.at,
                needed: n * min_item - left,
            });
        }
        Ok(n)
    }
    /// A counted list of poses.
    fn poses(&mut self, what: &'static str) -> Result<Vec<Pose>, DecodeError> {
        let n = self.count(24)?;
        (0..n).map(|_| self.pose(what)).collect()
    }
    fn pose(&mut self, what: &'static str) -> Result<Pose, DecodeError> {
        Ok(Pose::new(
            self.finite(what)?,
            self.finite(what)?,
            self.finite(what)?,
        ))
    }
    fn task(&mut self) -> Result<Task, DecodeError> {
        Ok(match self.u8()? {
            0 => Task::Idle,
            1 => Task::Hold,
            2 => Task::Dock {
                pair: self.u32()? as usize,
                partner: self.u32()? as usize,
                my_point: self.u8()? as usize,
                partner_point: self.u8()? as usize,
                relative: self.pose("task")?,
                approach: match self.u8()? {
                    a @ 0..=2 => a as i8 - 1,
                    _ => return Err(DecodeError::Invalid("task")),
                },
            },
            3 => Task::Follow {
                leader: self.u32()? as usize,
            },
            4 => Task::Clear {
                goal: [self.finite("task")?, self.finite("task")?],
            },
            5 => Task::Steer {
                u: [self.finite("task")?, self.finite("task")?],
            },
            6 => Task::Release {
                speed: self.finite("task")?,
            },
            7 => Task::Goto {
                goal: [self.finite("task")?, self.finite("task")?],
            },
            _ => return Err(DecodeError::Invalid("task")),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> Vec<Message> {
        vec![
            Message::PoseFrame {
                scenario_hash: 7,
                lockstep: true,
                poses: vec![Pose::new(0.1, -0.2, 3.0), Pose::new(0.0, 0.0, 0.0)],
                live: vec![true, false],
                fallen: vec![false, true],
            },
            Message::Directive {
                scenario_hash: 9,
                lockstep: false,
                poses: vec![Pose::new(0.2, 0.1, -1.0)],
                formed: false,
                pairs_done: 1,
                pairs_goal: 3,
                tasks: vec![
                    Task::Idle,
                    Task::Hold,
                    Task::Dock {
                        pair: 2,
                        partner: 1,
                        my_point: 3,
                        partner_point: 6,
                        relative: Pose::new(0.0, -0.05, 0.0),
                        approach: -1,
                    },
                    Task::Follow { leader: 2 },
                    Task::Clear { goal: [0.3, 0.4] },
                    Task::Steer { u: [0.1, -0.2] },
                    Task::Release { speed: -0.05 },
                    Task::Goto { goal: [0.7, 0.8] },
                ],
                assemblies: vec![vec![0, 1], vec![]],
                conn: vec![ConnPair {
                    a: 0,
                    point_a: 2,
                    b: 1,
                    point_b: 7,
                }],
                left_out: vec![3],
                release: vec![0, 1],
                over: true,
                completed: false,
                steps: vec![(0, 0.0, 23.5), (2, 23.5, 1.25)],
            },
            Message::UHat {
                robot: 3,
                u: [0.05, -1.0],
                target: [0.04, -1.1],
                blocked_by: vec![1, 2],
            },
            Message::UStar {
                commands: vec![(0, [0.01, 0.2]), (1, [0.0, 0.0])],
            },
            Message::Command {
                robot: 4,
                pwm: [-61.0, 180.0],
            },
            Message::Status {
                formed: false,
                pairs_done: 2,
                pairs_goal: 3,
                left_out: vec![2],
                robots: vec![
                    RobotStatus {
                        id: 1,
                        pilot: true,
                        alive: true,
                        busy: false,
                        assembly: Some(0),
                        pairs: 2,
                    },
                    RobotStatus {
                        id: 2,
                        pilot: false,
                        alive: false,
                        busy: true,
                        assembly: None,
                        pairs: 0,
                    },
                ],
            },
        ]
    }

    #[test]
    fn round_trip_every_kind() {
        for (k, m) in samples().into_iter().enumerate() {
            let h = Header {
                sender: 5,
                seq: k as u64,
                tick: 1000 + k as u64,
            };
            let bytes = encode(&h, &m);
            assert_eq!(decode(&bytes), Ok((h, m)));
        }
    }

    #[test]
    fn garbage_is_rejected_not_a_panic() {
        let h = Header {
            sender: 1,
            seq: 1,
            tick: 1,
        };
        for m in samples() {
            let bytes = encode(&h, &m);
            for cut in 0..bytes.len() {
                assert!(decode(&bytes[..cut]).is_err(), "truncated at {cut}");
            }
            let mut long = bytes.clone();
            long.push(0);
            assert_eq!(decode(&long), Err(DecodeError::Trailing(1)));
            let mut v = bytes.clone();
            v[2] = 99;
            assert_eq!(decode(&v), Err(DecodeError::UnknownVersion(99)));
        }
        assert_eq!(
            decode(b"hello world, not a message"),
            Err(DecodeError::BadMagic)
        );
        let nan = encode(
            &h,
            &Message::Command {
                robot: 1,
                pwm: [f64::NAN, 0.0],
            },
        );
        assert_eq!(decode(&nan), Err(DecodeError::NonFinite("PWM")));
        // A huge list count must not allocate or read past the end.
        let mut huge = encode(&h, &Message::UStar { commands: vec![] });
        huge[HEADER..HEADER + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(decode(&huge), Err(DecodeError::Truncated { .. })));
    }
}
