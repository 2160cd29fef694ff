//! The wire layout of ARCHITECTURE.md ("The wire: frame layouts") is enough to read a frame: a
//! reader written from its tables alone — byte offsets, little-endian integers and floats, counted
//! lists — decodes what the codec encodes, and frames built from the tables alone decode with the
//! codec to the same messages.

use puzzle_shared::Pose;
use puzzle_transport::codec::{Header, Message, decode, encode};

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
    /// The envelope: magic, version, kind, sender, sequence, tick (24 bytes).
    fn envelope(&mut self) -> (u8, u32, u64, u64) {
        assert_eq!(self.bytes(2), b"PZ");
        assert_eq!(self.u8(), 5, "version");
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
        &Message::Command {
            robot: 3,
            pwm: [55.5, -12.25],
        },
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
        &Message::PoseFrame {
            scenario_hash: 0xDEAD_BEEF_0123_4567,
            lockstep: true,
            poses: poses.clone(),
            live: vec![true, false],
            fallen: vec![false, true],
        },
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
        &Message::UHat {
            robot: 2,
            u: [0.05, -0.5],
            target: [0.04, 0.25],
            blocked_by: vec![4, 9],
        },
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
        &Message::UStar {
            commands: vec![(1, [0.1, 0.2]), (6, [-0.3, 0.0])],
        },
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
    b.push(5); // version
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
        Message::Command {
            robot: 9,
            pwm: [30.0, -30.0]
        }
    );
    // What the tables say a decoder rejects: a trailing byte, a non-finite number.
    let mut trailing = b.clone();
    trailing.push(0);
    assert!(decode(&trailing).is_err());
    let mut nan = b.clone();
    nan[28..36].copy_from_slice(&f64::NAN.to_le_bytes());
    assert!(decode(&nan).is_err());
}
