//! The wire layout of ARCHITECTURE.md ("The wire: frame layouts") is enough to read a frame: a
//! reader written from its tables alone — byte offsets, little-endian integers and floats, counted
//! lists — decodes what the codec encodes, and frames built from the tables alone decode with the
//! codec to the same messages.

use puzzle_shared::{
    ConnPair, Pose, Pwm, RobotId, RobotIndex, Seen, Sight, StepKind, StepOutcome, Task, Twist,
};
use puzzle_transport::codec::{decode, encode};
use puzzle_transport::wire::{
    AgentSight, Command, Directive, Header, Message, PoseFrame, RobotStatus, Status, StepRecord,
    UHat, UStar,
};

/// A reader that knows nothing but the documented layout.
struct Doc<'a> {
    b: &'a [u8],
    at: usize,
}

impl Doc<'_> {
    fn bytes(&mut self, n: usize) -> &[u8] {
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        s
    }
    fn u8(&mut self) -> u8 {
        self.bytes(1)[0]
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.bytes(4).try_into().unwrap())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.bytes(8).try_into().unwrap())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.bytes(8).try_into().unwrap())
    }
    fn flag(&mut self) -> bool {
        match self.u8() {
            0 => false,
            1 => true,
            v => panic!("flag {v}"),
        }
    }
    fn pose(&mut self) -> Pose {
        Pose::new(self.f64(), self.f64(), self.f64())
    }
    /// A `list<T>`: a u32 count, then the items.
    fn list<T>(&mut self, mut item: impl FnMut(&mut Self) -> T) -> Vec<T> {
        let n = self.u32();
        (0..n).map(|_| item(self)).collect()
    }
    /// A task: its u8 code, then its fields (the task table).
    fn task(&mut self) -> Task {
        match self.u8() {
            0 => Task::Idle,
            1 => Task::Hold,
            2 => Task::Dock {
                pair: self.u32() as usize,
                partner: self.u32() as usize,
                my_point: self.u8() as usize,
                partner_point: self.u8() as usize,
                relative: self.pose(),
                approach: self.u8() as i8 - 1,
            },
            3 => Task::Follow {
                leader: self.u32() as usize,
            },
            4 => Task::Clear {
                goal: [self.f64(), self.f64()],
            },
            5 => Task::Steer {
                u: [self.f64(), self.f64()],
            },
            6 => Task::Release { speed: self.f64() },
            7 => Task::Goto {
                goal: [self.f64(), self.f64()],
            },
            8 => Task::Wait {
                goal: [self.f64(), self.f64()],
                heading: self.f64(),
                approach: self.u8() as i8 - 1,
            },
            c => panic!("task code {c}"),
        }
    }
    /// The envelope: magic, version, kind, sender, sequence, tick (24 bytes).
    fn envelope(&mut self) -> (u8, u32, u64, u64) {
        assert_eq!(self.bytes(2), b"PZ");
        assert_eq!(self.u8(), 7, "version");
        let kind = self.u8();
        let sender = self.u32();
        let seq = self.u64();
        let tick = self.u64();
        assert_eq!(self.at, 24);
        (kind, sender, seq, tick)
    }
    fn end(&self) {
        assert_eq!(self.at, self.b.len(), "no trailing bytes");
    }
}

const HEADER: Header = Header {
    sender: 7,
    seq: 41,
    tick: 1234,
};

#[test]
fn a_command_frame_reads_from_the_layout_alone() {
    let frame = encode(
        &HEADER,
        &Command {
            robot: RobotId(3),
            pwm: Pwm {
                left: 55.5,
                right: -12.25,
            },
        }
        .into(),
    );
    let mut r = Doc { b: &frame, at: 0 };
    assert_eq!(r.envelope(), (5, 7, 41, 1234));
    assert_eq!((r.u32(), r.f64(), r.f64()), (3, 55.5, -12.25));
    r.end();
}

#[test]
fn a_pose_frame_reads_from_the_layout_alone() {
    let poses = vec![Pose::new(0.1, -0.2, 0.3), Pose::new(1.5, 2.5, -3.0)];
    let frame = encode(
        &HEADER,
        &PoseFrame {
            scenario_hash: 0xDEAD_BEEF_0123_4567,
            lockstep: true,
            poses: poses.clone(),
            live: vec![true, false],
            fallen: vec![false, true],
        }
        .into(),
    );
    let mut r = Doc { b: &frame, at: 0 };
    assert_eq!(r.envelope().0, 1);
    assert_eq!(r.u64(), 0xDEAD_BEEF_0123_4567);
    assert!(r.flag());
    let n = r.u32() as usize;
    let read: Vec<Pose> = (0..n)
        .map(|_| Pose::new(r.f64(), r.f64(), r.f64()))
        .collect();
    assert_eq!(read, poses);
    let live: Vec<bool> = (0..r.u32()).map(|_| r.flag()).collect();
    let fallen: Vec<bool> = (0..r.u32()).map(|_| r.flag()).collect();
    assert_eq!((live, fallen), (vec![true, false], vec![false, true]));
    r.end();
}

#[test]
fn u_hat_and_u_star_frames_read_from_the_layout_alone() {
    let frame = encode(
        &HEADER,
        &UHat {
            robot: RobotId(2),
            u: Twist {
                v: 0.05,
                omega: -0.5,
            },
            target: Twist {
                v: 0.04,
                omega: 0.25,
            },
            blocked_by: vec![RobotIndex(4), RobotIndex(9)],
        }
        .into(),
    );
    let mut r = Doc { b: &frame, at: 0 };
    assert_eq!(r.envelope().0, 3);
    assert_eq!(r.u32(), 2);
    assert_eq!(
        [r.f64(), r.f64(), r.f64(), r.f64()],
        [0.05, -0.5, 0.04, 0.25]
    );
    let blocked: Vec<u32> = (0..r.u32()).map(|_| r.u32()).collect();
    assert_eq!(blocked, vec![4, 9]);
    r.end();

    let frame = encode(
        &HEADER,
        &UStar {
            commands: vec![
                (RobotIndex(1), Twist { v: 0.1, omega: 0.2 }),
                (
                    RobotIndex(6),
                    Twist {
                        v: -0.3,
                        omega: 0.0,
                    },
                ),
            ],
        }
        .into(),
    );
    let mut r = Doc { b: &frame, at: 0 };
    assert_eq!(r.envelope().0, 4);
    let n = r.u32();
    assert_eq!(frame.len(), 24 + 4 + 20 * n as usize, "20 bytes an item");
    let items: Vec<(u32, [f64; 2])> = (0..n).map(|_| (r.u32(), [r.f64(), r.f64()])).collect();
    assert_eq!(items, vec![(1, [0.1, 0.2]), (6, [-0.3, 0.0])]);
    r.end();
}

#[test]
fn a_frame_built_from_the_layout_alone_decodes() {
    // A command frame, byte by byte from the tables: envelope, then robot id, left and right PWM.
    let mut b = Vec::new();
    b.extend_from_slice(b"PZ");
    b.push(7); // version
    b.push(5); // kind: command
    b.extend_from_slice(&9u32.to_le_bytes()); // sender
    b.extend_from_slice(&2u64.to_le_bytes()); // sequence
    b.extend_from_slice(&77u64.to_le_bytes()); // tick
    b.extend_from_slice(&9u32.to_le_bytes()); // robot
    b.extend_from_slice(&30.0f64.to_le_bytes());
    b.extend_from_slice(&(-30.0f64).to_le_bytes());
    let (header, msg) = decode(&b).expect("a documented command frame decodes");
    assert_eq!(
        header,
        Header {
            sender: 9,
            seq: 2,
            tick: 77
        }
    );
    assert_eq!(
        msg,
        Message::Command(Command {
            robot: RobotId(9),
            pwm: Pwm {
                left: 30.0,
                right: -30.0
            }
        })
    );
    // What the tables say a decoder rejects: a trailing byte, a non-finite number.
    let mut trailing = b.clone();
    trailing.push(0);
    assert!(decode(&trailing).is_err());
    let mut nan = b.clone();
    nan[28..36].copy_from_slice(&f64::NAN.to_le_bytes());
    assert!(decode(&nan).is_err());
}

#[test]
fn a_directive_frame_reads_from_the_layout_alone() {
    let tasks = vec![
        Task::Idle,
        Task::Hold,
        Task::Dock {
            pair: 4,
            partner: 0,
            my_point: 1,
            partner_point: 5,
            relative: Pose::new(-0.1, 0.0, 0.0),
            approach: 1,
        },
        Task::Follow { leader: 2 },
        Task::Clear { goal: [0.5, -0.5] },
        Task::Steer { u: [0.08, 0.1] },
        Task::Release { speed: -0.04 },
        Task::Goto { goal: [1.0, 2.0] },
        Task::Wait {
            goal: [-1.0, 0.5],
            heading: -2.0,
            approach: 1,
        },
    ];
    let poses: Vec<Pose> = (0..tasks.len())
        .map(|k| Pose::new(0.1 * k as f64, -0.2, 0.5))
        .collect();
    let conn = ConnPair {
        a: 0,
        point_a: 5,
        b: 2,
        point_b: 1,
    };
    let frame = encode(
        &HEADER,
        &Directive {
            scenario_hash: 42,
            lockstep: false,
            poses: poses.clone(),
            formed: false,
            pairs_done: 3,
            pairs_goal: 7,
            tasks: tasks.clone(),
            assemblies: vec![vec![RobotIndex(0), RobotIndex(2)]],
            conn: vec![conn],
            left_out: vec![RobotId(11)],
            release: vec![RobotIndex(5)],
            resting: vec![RobotIndex(3), RobotIndex(4)],
            over: true,
            completed: false,
            steps: vec![
                StepRecord {
                    kind: StepKind::Form,
                    outcome: StepOutcome::Done,
                    started_s: 0.0,
                    duration_s: 12.5,
                },
                StepRecord {
                    kind: StepKind::Decouple,
                    outcome: StepOutcome::TimedOut,
                    started_s: 12.5,
                    duration_s: 30.0,
                },
            ],
        }
        .into(),
    );
    let mut r = Doc { b: &frame, at: 0 };
    assert_eq!(r.envelope().0, 2);
    assert_eq!(r.u64(), 42);
    assert!(!r.flag(), "lockstep");
    assert_eq!(r.list(Doc::pose), poses);
    assert!(!r.flag(), "formed");
    assert_eq!((r.u32(), r.u32()), (3, 7));
    assert_eq!(r.list(Doc::task), tasks);
    let assemblies = r.list(|r| r.list(Doc::u32));
    assert_eq!(assemblies, vec![vec![0, 2]]);
    let pairs = r.list(|r| (r.u32(), r.u8(), r.u32(), r.u8()));
    assert_eq!(pairs, vec![(0, 5, 2, 1)]);
    assert_eq!(r.list(Doc::u32), vec![11], "left out (ids)");
    assert_eq!(r.list(Doc::u32), vec![5], "release (indices)");
    assert_eq!(r.list(Doc::u32), vec![3, 4], "resting (indices)");
    assert_eq!((r.flag(), r.flag()), (true, false), "over, completed");
    let at = r.at;
    let steps = r.list(|r| (r.u8(), r.u8(), r.f64(), r.f64()));
    assert_eq!(r.at - at, 4 + 18 * steps.len(), "18 bytes a step");
    assert_eq!(steps, vec![(0, 0, 0.0, 12.5), (3, 1, 12.5, 30.0)]);
    r.end();
}

#[test]
fn a_sight_frame_reads_from_the_layout_alone() {
    let task = Task::Goto { goal: [0.4, -0.1] };
    let seen = [
        (2, Pose::new(0.1, 0.2, 0.3), 2, false),
        (5, Pose::new(-0.4, 0.0, 1.0), 3, true),
    ];
    let frame = encode(
        &HEADER,
        &AgentSight {
            robot: RobotId(12),
            scenario_hash: 42,
            lockstep: true,
            over: false,
            completed: false,
            sight: Sight {
                task,
                leads: true,
                assembly: vec![2],
                seen: seen
                    .iter()
                    .map(|&(index, pose, assembly, wall)| Seen {
                        index,
                        pose,
                        assembly,
                        wall,
                    })
                    .collect(),
                conn: vec![ConnPair {
                    a: 2,
                    point_a: 0,
                    b: 5,
                    point_b: 4,
                }],
            },
        }
        .into(),
    );
    let mut r = Doc { b: &frame, at: 0 };
    assert_eq!(r.envelope().0, 8);
    assert_eq!(r.u32(), 12, "robot (id)");
    assert_eq!(r.u64(), 42);
    assert_eq!(
        (r.flag(), r.flag(), r.flag(), r.flag()),
        (true, false, false, true),
        "lockstep, over, completed, leads"
    );
    assert_eq!(r.task(), task);
    assert_eq!(r.list(Doc::u32), vec![2], "assembly in sight (indices)");
    let at = r.at;
    let got = r.list(|r| (r.u32(), r.pose(), r.u32(), r.flag()));
    assert_eq!(r.at - at, 4 + 33 * got.len(), "33 bytes a robot seen");
    let want: Vec<(u32, Pose, u32, bool)> = seen
        .iter()
        .map(|&(k, p, a, w)| (k as u32, p, a as u32, w))
        .collect();
    assert_eq!(got, want);
    let pairs = r.list(|r| (r.u32(), r.u8(), r.u32(), r.u8()));
    assert_eq!(pairs, vec![(2, 0, 5, 4)]);
    r.end();
}

#[test]
fn a_status_frame_reads_from_the_layout_alone() {
    let robot = |id: u32, pilot, alive, busy, assembly, pairs| RobotStatus {
        id: RobotId(id),
        pilot,
        alive,
        busy,
        assembly,
        pairs,
    };
    let frame = encode(
        &HEADER,
        &Status {
            formed: true,
            pairs_done: 2,
            pairs_goal: 3,
            left_out: vec![RobotId(8)],
            robots: vec![
                robot(1, true, true, false, Some(0), 2),
                robot(8, false, false, true, None, 0),
            ],
        }
        .into(),
    );
    let mut r = Doc { b: &frame, at: 0 };
    assert_eq!(r.envelope().0, 6);
    assert!(r.flag(), "formed");
    assert_eq!((r.u32(), r.u32()), (2, 3));
    assert_eq!(r.list(Doc::u32), vec![8]);
    let at = r.at;
    let robots = r.list(|r| (r.u32(), r.flag(), r.flag(), r.flag(), r.u32(), r.u32()));
    assert_eq!(r.at - at, 4 + 15 * robots.len(), "15 bytes a robot");
    assert_eq!(
        robots,
        vec![
            (1, true, true, false, 0, 2),
            (8, false, false, true, 0xFFFF_FFFF, 0)
        ]
    );
    r.end();
}

#[test]
fn a_directive_built_from_the_layout_alone_decodes() {
    // A directive for one robot, byte by byte from the tables: envelope, then the body.
    let mut b = Vec::new();
    b.extend_from_slice(b"PZ");
    b.extend_from_slice(&[7, 2]); // version, kind: directive
    b.extend_from_slice(&0xFFFF_FFFEu32.to_le_bytes()); // sender: the coordinator
    b.extend_from_slice(&1u64.to_le_bytes()); // sequence
    b.extend_from_slice(&5u64.to_le_bytes()); // tick
    b.extend_from_slice(&99u64.to_le_bytes()); // scenario hash
    b.push(1); // lockstep
    b.extend_from_slice(&1u32.to_le_bytes()); // one pose
    for v in [0.25f64, -0.5, 1.0] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.push(0); // formed
    b.extend_from_slice(&0u32.to_le_bytes()); // pairs done
    b.extend_from_slice(&0u32.to_le_bytes()); // pairs of the goal
    b.extend_from_slice(&1u32.to_le_bytes()); // one task: go to (2.0, 3.0)
    b.push(7);
    b.extend_from_slice(&2.0f64.to_le_bytes());
    b.extend_from_slice(&3.0f64.to_le_bytes());
    for _ in 0..5 {
        b.extend_from_slice(&0u32.to_le_bytes()); // assemblies, C_conn, left out, release, resting
    }
    b.extend_from_slice(&[0, 0]); // over, completed
    b.extend_from_slice(&1u32.to_le_bytes()); // one finished step: form, done, 0 s, 4.5 s
    b.extend_from_slice(&[0, 0]);
    b.extend_from_slice(&0.0f64.to_le_bytes());
    b.extend_from_slice(&4.5f64.to_le_bytes());
    let (header, msg) = decode(&b).expect("a documented directive decodes");
    assert_eq!((header.sender, header.tick), (0xFFFF_FFFE, 5));
    let Message::Directive(d) = msg else {
        panic!("not a directive: {msg:?}");
    };
    assert_eq!(d.poses, vec![Pose::new(0.25, -0.5, 1.0)]);
    assert_eq!(d.tasks, vec![Task::Goto { goal: [2.0, 3.0] }]);
    assert_eq!(
        d.steps,
        vec![StepRecord {
            kind: StepKind::Form,
            outcome: StepOutcome::Done,
            started_s: 0.0,
            duration_s: 4.5
        }]
    );
    // What the tables say a decoder rejects: a step kind or an outcome outside its table.
    let step = b.len() - 18;
    for (offset, bad) in [(0, 5), (1, 3)] {
        let mut wrong = b.clone();
        wrong[step + offset] = bad;
        assert!(decode(&wrong).is_err(), "code {bad} at step byte {offset}");
    }
}
