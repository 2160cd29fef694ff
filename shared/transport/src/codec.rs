//! The versioned binary encoding of every [`Message`] between processes.
//!
//! Layout (little-endian): magic `b"PZ"`, version (u8), kind (u8), sender (u32), sequence (u64),
//! tick (u64), then the kind's body (ARCHITECTURE.md tabulates every body). Lists are a u32
//! count followed by the items. The decoder checks every length before reading, rejects unknown
//! versions and kinds, non-finite numbers, flags and codes out of range and trailing bytes, and
//! never panics: a receiver counts what it rejects and carries on.

use crate::wire::{
    AgentSight, Command, Directive, Header, Message, PoseFrame, RobotStatus, Status, StepRecord,
    Stop, UHat, UStar,
};
use puzzle_shared::{
    ConnPair, Pose, Pwm, RobotId, RobotIndex, Seen, Sight, StepKind, StepOutcome, Task, Twist,
};

/// Encoding version; a decoder refuses any other. 7: each agent reads its own sight (kind 8),
/// not the directive, and the directive lists the robots that rest. (6: a finished step carries its kind. Kind 7, the stop, came without a new
/// version: no layout changed, and a decoder that does not know the kind rejects it as unknown.)
pub const VERSION: u8 = 7;
const MAGIC: [u8; 2] = *b"PZ";
const HEADER: usize = 24;

impl Message {
    /// The kind byte of the envelope.
    fn kind(&self) -> u8 {
        match self {
            Message::PoseFrame(_) => 1,
            Message::Directive(_) => 2,
            Message::UHat(_) => 3,
            Message::UStar(_) => 4,
            Message::Command(_) => 5,
            Message::Status(_) => 6,
            Message::Stop(_) => 7,
            Message::AgentSight(_) => 8,
        }
    }
}

/// Why bytes were not a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The bytes do not start with the magic `PZ`.
    #[error("not a PuzzleSwarm message (bad magic)")]
    BadMagic,
    /// An encoding version other than [`VERSION`] (the version byte).
    #[error("encoding version {0} (this build speaks {VERSION})")]
    UnknownVersion(u8),
    /// A message kind this version does not define (the kind byte).
    #[error("unknown message kind {0}")]
    UnknownKind(u8),
    /// The bytes end inside a field, or a list's count promises more items than the bytes left
    /// could hold.
    #[error("truncated: needed {needed} more bytes at offset {at}")]
    Truncated {
        /// Offset of the field that did not fit, bytes from the start.
        at: usize,
        /// How many more bytes it needed.
        needed: usize,
    },
    /// Bytes left over after the message (how many).
    #[error("{0} trailing bytes")]
    Trailing(usize),
    /// A NaN or infinite number, in the named message part.
    #[error("non-finite number in {0}")]
    NonFinite(&'static str),
    /// A flag, step kind, outcome or task tag out of range, in the named message part.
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
        Message::PoseFrame(m) => w.pose_frame(m),
        Message::Directive(m) => w.directive(m),
        Message::AgentSight(m) => w.agent_sight(m),
        Message::UHat(m) => {
            w.id(m.robot);
            w.twist(m.u);
            w.twist(m.target);
            w.indices(&m.blocked_by);
        }
        Message::UStar(m) => {
            w.u32(m.commands.len() as u32);
            for &(r, u) in &m.commands {
                w.index(r);
                w.twist(u);
            }
        }
        Message::Command(m) => {
            w.id(m.robot);
            w.f64(m.pwm.left);
            w.f64(m.pwm.right);
        }
        Message::Status(m) => w.status(m),
        Message::Stop(Stop) => {}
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
        1 => r.pose_frame()?.into(),
        2 => r.directive()?.into(),
        3 => UHat {
            robot: r.id()?,
            u: r.twist("û")?,
            target: r.twist("û")?,
            blocked_by: r.indices()?,
        }
        .into(),
        4 => {
            let n = r.count(20)?;
            let mut commands = Vec::with_capacity(n);
            for _ in 0..n {
                commands.push((r.index()?, r.twist("u*")?));
            }
            UStar { commands }.into()
        }
        5 => Command {
            robot: r.id()?,
            pwm: Pwm {
                left: r.finite("PWM")?,
                right: r.finite("PWM")?,
            },
        }
        .into(),
        6 => r.status()?.into(),
        7 => Stop.into(),
        8 => r.agent_sight()?.into(),
        k => return Err(DecodeError::UnknownKind(k)),
    };
    if r.at != bytes.len() {
        return Err(DecodeError::Trailing(bytes.len() - r.at));
    }
    Ok((header, msg))
}

/// The wire codes of a step's kind and outcome (ARCHITECTURE.md's directive table).
fn step_kind_code(k: StepKind) -> u8 {
    match k {
        StepKind::Form => 0,
        StepKind::Drive => 1,
        StepKind::Cross => 2,
        StepKind::Decouple => 3,
        StepKind::Go => 4,
    }
}

fn step_kind(code: u8) -> Option<StepKind> {
    Some(match code {
        0 => StepKind::Form,
        1 => StepKind::Drive,
        2 => StepKind::Cross,
        3 => StepKind::Decouple,
        4 => StepKind::Go,
        _ => return None,
    })
}

fn outcome_code(o: StepOutcome) -> u8 {
    match o {
        StepOutcome::Done => 0,
        StepOutcome::TimedOut => 1,
        StepOutcome::Failed => 2,
    }
}

fn outcome(code: u8) -> Option<StepOutcome> {
    Some(match code {
        0 => StepOutcome::Done,
        1 => StepOutcome::TimedOut,
        2 => StepOutcome::Failed,
        _ => return None,
    })
}

impl Writer {
    fn pose_frame(&mut self, m: &PoseFrame) {
        self.u64(m.scenario_hash);
        self.flag(m.lockstep);
        self.poses(&m.poses);
        self.flags(&m.live);
        self.flags(&m.fallen);
    }

    fn directive(&mut self, m: &Directive) {
        self.u64(m.scenario_hash);
        self.flag(m.lockstep);
        self.poses(&m.poses);
        self.flag(m.formed);
        self.u32(m.pairs_done);
        self.u32(m.pairs_goal);
        self.u32(m.tasks.len() as u32);
        for t in &m.tasks {
            self.task(t);
        }
        self.u32(m.assemblies.len() as u32);
        for a in &m.assemblies {
            self.indices(a);
        }
        self.conn(&m.conn);
        self.ids(&m.left_out);
        self.indices(&m.release);
        self.indices(&m.resting);
        self.flag(m.over);
        self.flag(m.completed);
        self.u32(m.steps.len() as u32);
        for s in &m.steps {
            self.u8(step_kind_code(s.kind));
            self.u8(outcome_code(s.outcome));
            self.f64(s.started_s);
            self.f64(s.duration_s);
        }
    }

    fn agent_sight(&mut self, m: &AgentSight) {
        self.id(m.robot);
        self.u64(m.scenario_hash);
        self.flag(m.lockstep);
        self.flag(m.over);
        self.flag(m.completed);
        let s = &m.sight;
        self.flag(s.leads);
        self.task(&s.task);
        self.u32(s.assembly.len() as u32);
        for &k in &s.assembly {
            self.u32(k as u32);
        }
        self.u32(s.seen.len() as u32);
        for k in &s.seen {
            self.u32(k.index as u32);
            self.pose(&k.pose);
            self.u32(k.assembly as u32);
            self.flag(k.wall);
        }
        self.conn(&s.conn);
    }

    fn conn(&mut self, conn: &[ConnPair]) {
        self.u32(conn.len() as u32);
        for c in conn {
            self.u32(c.a as u32);
            self.u8(c.point_a as u8);
            self.u32(c.b as u32);
            self.u8(c.point_b as u8);
        }
    }

    fn status(&mut self, m: &Status) {
        self.flag(m.formed);
        self.u32(m.pairs_done);
        self.u32(m.pairs_goal);
        self.ids(&m.left_out);
        self.u32(m.robots.len() as u32);
        for r in &m.robots {
            self.id(r.id);
            self.flag(r.pilot);
            self.flag(r.alive);
            self.flag(r.busy);
            self.u32(r.assembly.unwrap_or(u32::MAX));
            self.u32(r.pairs);
        }
    }
}

impl Reader<'_> {
    fn pose_frame(&mut self) -> Result<PoseFrame, DecodeError> {
        Ok(PoseFrame {
            scenario_hash: self.u64()?,
            lockstep: self.flag("pose frame")?,
            poses: self.poses("pose frame")?,
            live: self.flags("pose frame")?,
            fallen: self.flags("pose frame")?,
        })
    }

    fn directive(&mut self) -> Result<Directive, DecodeError> {
        let scenario_hash = self.u64()?;
        let lockstep = self.flag("directive")?;
        let poses = self.poses("directive")?;
        let formed = self.flag("directive")?;
        let pairs_done = self.u32()?;
        let pairs_goal = self.u32()?;
        let n = self.count(1)?;
        let tasks = (0..n).map(|_| self.task()).collect::<Result<_, _>>()?;
        let na = self.count(4)?;
        let assemblies = (0..na).map(|_| self.indices()).collect::<Result<_, _>>()?;
        let conn = self.conn()?;
        let left_out = self.ids()?;
        let release = self.indices()?;
        let resting = self.indices()?;
        let over = self.flag("directive")?;
        let completed = self.flag("directive")?;
        let ns = self.count(18)?;
        let mut steps = Vec::with_capacity(ns);
        for _ in 0..ns {
            steps.push(StepRecord {
                kind: step_kind(self.u8()?).ok_or(DecodeError::Invalid("directive"))?,
                outcome: outcome(self.u8()?).ok_or(DecodeError::Invalid("directive"))?,
                started_s: self.finite("directive")?,
                duration_s: self.finite("directive")?,
            });
        }
        Ok(Directive {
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
            resting,
            over,
            completed,
            steps,
        })
    }

    fn agent_sight(&mut self) -> Result<AgentSight, DecodeError> {
        let robot = self.id()?;
        let scenario_hash = self.u64()?;
        let lockstep = self.flag("sight")?;
        let over = self.flag("sight")?;
        let completed = self.flag("sight")?;
        let leads = self.flag("sight")?;
        let task = self.task()?;
        let na = self.count(4)?;
        let assembly = (0..na)
            .map(|_| self.u32().map(|k| k as usize))
            .collect::<Result<_, _>>()?;
        let ns = self.count(33)?;
        let mut seen = Vec::with_capacity(ns);
        for _ in 0..ns {
            seen.push(Seen {
                index: self.u32()? as usize,
                pose: self.pose("sight")?,
                assembly: self.u32()? as usize,
                wall: self.flag("sight")?,
            });
        }
        let conn = self.conn()?;
        Ok(AgentSight {
            robot,
            scenario_hash,
            lockstep,
            over,
            completed,
            sight: Sight {
                task,
                leads,
                assembly,
                seen,
                conn,
            },
        })
    }

    fn conn(&mut self) -> Result<Vec<ConnPair>, DecodeError> {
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
        Ok(conn)
    }

    fn status(&mut self) -> Result<Status, DecodeError> {
        let formed = self.flag("status")?;
        let pairs_done = self.u32()?;
        let pairs_goal = self.u32()?;
        let left_out = self.ids()?;
        let n = self.count(15)?;
        let mut robots = Vec::with_capacity(n);
        for _ in 0..n {
            robots.push(RobotStatus {
                id: self.id()?,
                pilot: self.flag("status")?,
                alive: self.flag("status")?,
                busy: self.flag("status")?,
                assembly: Some(self.u32()?).filter(|&a| a != u32::MAX),
                pairs: self.u32()?,
            });
        }
        Ok(Status {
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
    fn flag(&mut self, v: bool) {
        self.u8(u8::from(v));
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn id(&mut self, r: RobotId) {
        self.u32(r.0);
    }
    fn index(&mut self, r: RobotIndex) {
        self.u32(r.0);
    }
    fn twist(&mut self, u: Twist) {
        self.f64(u.v);
        self.f64(u.omega);
    }
    /// A counted list of flags.
    fn flags(&mut self, v: &[bool]) {
        self.u32(v.len() as u32);
        for &f in v {
            self.flag(f);
        }
    }
    /// A counted list of robot ids.
    fn ids(&mut self, v: &[RobotId]) {
        self.u32(v.len() as u32);
        for &r in v {
            self.id(r);
        }
    }
    /// A counted list of robot indices.
    fn indices(&mut self, v: &[RobotIndex]) {
        self.u32(v.len() as u32);
        for &r in v {
            self.index(r);
        }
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
            Task::Wait {
                goal,
                heading,
                approach,
            } => {
                self.u8(8);
                self.f64(goal[0]);
                self.f64(goal[1]);
                self.f64(heading);
                self.u8((approach + 1) as u8);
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
    fn id(&mut self) -> Result<RobotId, DecodeError> {
        Ok(RobotId(self.u32()?))
    }
    fn index(&mut self) -> Result<RobotIndex, DecodeError> {
        Ok(RobotIndex(self.u32()?))
    }
    /// A counted list of robot ids.
    fn ids(&mut self) -> Result<Vec<RobotId>, DecodeError> {
        let n = self.count(4)?;
        (0..n).map(|_| self.id()).collect()
    }
    /// A counted list of robot indices.
    fn indices(&mut self) -> Result<Vec<RobotIndex>, DecodeError> {
        let n = self.count(4)?;
        (0..n).map(|_| self.index()).collect()
    }
    fn twist(&mut self, what: &'static str) -> Result<Twist, DecodeError> {
        Ok(Twist {
            v: self.finite(what)?,
            omega: self.finite(what)?,
        })
    }
    fn flag(&mut self, what: &'static str) -> Result<bool, DecodeError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(DecodeError::Invalid(what)),
        }
    }
    /// A counted list of flags.
    fn flags(&mut self, what: &'static str) -> Result<Vec<bool>, DecodeError> {
        let n = self.count(1)?;
        (0..n).map(|_| self.flag(what)).collect()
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
            8 => Task::Wait {
                goal: [self.finite("task")?, self.finite("task")?],
                heading: self.finite("task")?,
                approach: match self.u8()? {
                    0 => -1,
                    2 => 1,
                    _ => return Err(DecodeError::Invalid("task")),
                },
            },
            _ => return Err(DecodeError::Invalid("task")),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::COORDINATOR_SENDER;

    fn samples() -> Vec<Message> {
        vec![
            PoseFrame {
                scenario_hash: 7,
                lockstep: true,
                poses: vec![Pose::new(0.1, -0.2, 3.0), Pose::new(0.0, 0.0, 0.0)],
                live: vec![true, false],
                fallen: vec![false, true],
            }
            .into(),
            Directive {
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
                    Task::Wait {
                        goal: [0.9, -0.1],
                        heading: 1.5,
                        approach: -1,
                    },
                ],
                assemblies: vec![vec![RobotIndex(0), RobotIndex(1)], vec![]],
                conn: vec![ConnPair {
                    a: 0,
                    point_a: 2,
                    b: 1,
                    point_b: 7,
                }],
                left_out: vec![RobotId(3)],
                release: vec![RobotIndex(0), RobotIndex(1)],
                resting: vec![RobotIndex(1)],
                over: true,
                completed: false,
                steps: vec![
                    StepRecord {
                        kind: StepKind::Form,
                        outcome: StepOutcome::Done,
                        started_s: 0.0,
                        duration_s: 23.5,
                    },
                    StepRecord {
                        kind: StepKind::Cross,
                        outcome: StepOutcome::Failed,
                        started_s: 23.5,
                        duration_s: 1.25,
                    },
                ],
            }
            .into(),
            UHat {
                robot: RobotId(3),
                u: Twist {
                    v: 0.05,
                    omega: -1.0,
                },
                target: Twist {
                    v: 0.04,
                    omega: -1.1,
                },
                blocked_by: vec![RobotIndex(1), RobotIndex(2)],
            }
            .into(),
            UStar {
                commands: vec![
                    (
                        RobotIndex(0),
                        Twist {
                            v: 0.01,
                            omega: 0.2,
                        },
                    ),
                    (RobotIndex(1), Twist::ZERO),
                ],
            }
            .into(),
            Command {
                robot: RobotId(4),
                pwm: Pwm {
                    left: -61.0,
                    right: 180.0,
                },
            }
            .into(),
            Status {
                formed: false,
                pairs_done: 2,
                pairs_goal: 3,
                left_out: vec![RobotId(2)],
                robots: vec![
                    RobotStatus {
                        id: RobotId(1),
                        pilot: true,
                        alive: true,
                        busy: false,
                        assembly: Some(0),
                        pairs: 2,
                    },
                    RobotStatus {
                        id: RobotId(2),
                        pilot: false,
                        alive: false,
                        busy: true,
                        assembly: None,
                        pairs: 0,
                    },
                ],
            }
            .into(),
            Stop.into(),
            AgentSight {
                robot: RobotId(9),
                scenario_hash: 11,
                lockstep: true,
                over: false,
                completed: false,
                sight: Sight {
                    task: Task::Follow { leader: 2 },
                    leads: true,
                    assembly: vec![1, 4],
                    seen: vec![
                        Seen {
                            index: 1,
                            pose: Pose::new(0.1, 0.2, -0.3),
                            assembly: 1,
                            wall: false,
                        },
                        Seen {
                            index: 4,
                            pose: Pose::new(-0.5, 0.25, 2.0),
                            assembly: 1,
                            wall: true,
                        },
                    ],
                    conn: vec![ConnPair {
                        a: 1,
                        point_a: 0,
                        b: 4,
                        point_b: 5,
                    }],
                },
            }
            .into(),
        ]
    }

    #[test]
    fn round_trip_every_kind() {
        let samples = samples();
        let kinds: Vec<u8> = samples.iter().map(Message::kind).collect();
        assert_eq!(kinds, vec![1, 2, 3, 4, 5, 6, 7, 8], "every kind is sampled");
        for (k, m) in samples.into_iter().enumerate() {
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
            &Command {
                robot: RobotId(1),
                pwm: Pwm {
                    left: f64::NAN,
                    right: 0.0,
                },
            }
            .into(),
        );
        assert_eq!(decode(&nan), Err(DecodeError::NonFinite("PWM")));
        // A huge list count must not allocate or read past the end.
        let mut huge = encode(&h, &UStar { commands: vec![] }.into());
        huge[HEADER..HEADER + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(decode(&huge), Err(DecodeError::Truncated { .. })));
    }

    #[test]
    fn a_step_code_out_of_range_is_rejected() {
        let h = Header {
            sender: COORDINATOR_SENDER,
            seq: 1,
            tick: 1,
        };
        let directive = samples().swap_remove(1);
        let bytes = encode(&h, &directive);
        // The last step record is the last 18 bytes: kind, outcome, start, duration.
        let at = bytes.len() - 18;
        for (offset, bad) in [(0, 5u8), (1, 3u8)] {
            let mut b = bytes.clone();
            b[at + offset] = bad;
            assert_eq!(decode(&b), Err(DecodeError::Invalid("directive")));
        }
    }
}
