//! OptiTrack NatNet frames of data, as far as rigid bodies: a minimal decoder (the world's
//! pose source) and an encoder (the tracker emulator). NatNet streams one UDP datagram per
//! frame: a 4-byte header (message id, payload size, both u16), the frame number, the marker
//! sets, the legacy unlabelled markers, then the rigid bodies — id, position (3 × f32, metres),
//! orientation (quaternion x, y, z, w as f32), mean marker error (f32) and a parameter word
//! whose bit 0 says the body is tracked. From NatNet 4.1 on, each section's count is followed by
//! the section's size in bytes. Everything after the rigid bodies (skeletons, labelled markers,
//! force plates, devices, the timing suffix) is not read; the encoder writes those sections
//! empty and the suffix with zero time codes. Little-endian throughout; versions 3.0 to 4.x
//! (before 3.0 the rigid bodies carried their markers).

use crate::config::UpAxis;
use puzzle_shared::Pose;

/// The message id of a frame of data.
pub const FRAME_OF_DATA: u16 = 7;

/// One rigid body of a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    pub id: i32,
    /// Metres, in the tracker's frame.
    pub position: [f32; 3],
    /// Quaternion (x, y, z, w).
    pub orientation: [f32; 4],
    /// Mean marker error, metres.
    pub mean_error: f32,
    pub tracked: bool,
}

/// What a frame of data says about the rigid bodies.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameOfData {
    pub frame_number: i32,
    pub rigid_bodies: Vec<RigidBody>,
}

/// Why a datagram was not a frame of data.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NatNetError {
    #[error("message id {0}, not a frame of data")]
    NotAFrame(u16),
    #[error("truncated at byte {0}")]
    Truncated(usize),
    #[error("header says {said} payload bytes, the datagram has {has}")]
    Size { said: usize, has: usize },
    #[error("{0} section's size does not match its contents")]
    SectionSize(&'static str),
    #[error("negative count in the {0} section")]
    Count(&'static str),
    #[error("non-finite number in a rigid body")]
    NonFinite,
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], NatNetError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.b.len());
        let end = end.ok_or(NatNetError::Truncated(self.at))?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn i32(&mut self) -> Result<i32, NatNetError> {
        Ok(i32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }

    fn f32(&mut self) -> Result<f32, NatNetError> {
        Ok(f32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }

    fn count(&mut self, section: &'static str) -> Result<usize, NatNetError> {
        usize::try_from(self.i32()?).map_err(|_| NatNetError::Count(section))
    }

    /// From 4.1 on: the section's size in bytes, checked against what `read` consumed.
    fn section<T>(
        &mut self,
        sized: bool,
        name: &'static str,
        read: impl FnOnce(&mut Self) -> Result<T, NatNetError>,
    ) -> Result<T, NatNetError> {
        let size = if sized { Some(self.count(name)?) } else { None };
        let start = self.at;
        let v = read(self)?;
        match size {
            Some(s) if s != self.at - start => Err(NatNetError::SectionSize(name)),
            _ => Ok(v),
        }
    }
}

/// 4.1 and later carry each section's size after its count.
fn sized(version: (u8, u8)) -> bool {
    version >= (4, 1)
}

/// Decodes the rigid bodies of a frame of data streamed in NatNet `version`.
pub fn decode_frame(version: (u8, u8), bytes: &[u8]) -> Result<FrameOfData, NatNetError> {
    let mut r = Reader { b: bytes, at: 0 };
    let head = r.take(4)?;
    let id = u16::from_le_bytes([head[0], head[1]]);
    let said = u16::from_le_bytes([head[2], head[3]]) as usize;
    if id != FRAME_OF_DATA {
        return Err(NatNetError::NotAFrame(id));
    }
    if said > bytes.len() - 4 {
        return Err(NatNetError::Size {
            said,
            has: bytes.len() - 4,
        });
    }
    r.b = &bytes[..4 + said];
    let frame_number = r.i32()?;
    let sized = sized(version);
    let sets = r.count("marker set")?;
    r.section(sized, "marker set", |r| {
        for _ in 0..sets {
            let name_end = r.b[r.at..]
                .iter()
                .position(|&c| c == 0)
                .ok_or(NatNetError::Truncated(r.at))?;
            r.take(name_end + 1)?;
            let markers = r.count("marker set")?;
            r.take(
                markers
                    .checked_mul(12)
                    .ok_or(NatNetError::Count("marker set"))?,
            )?;
        }
        Ok(())
    })?;
    let legacy = r.count("legacy marker")?;
    r.section(sized, "legacy marker", |r| {
        r.take(
            legacy
                .checked_mul(12)
                .ok_or(NatNetError::Count("legacy marker"))?,
        )
        .map(|_| ())
    })?;
    let bodies = r.count("rigid body")?;
    let rigid_bodies = r.section(sized, "rigid body", |r| {
        (0..bodies.min(r.b.len() / 38 + 1))
            .map(|_| rigid_body(r))
            .collect::<Result<Vec<_>, _>>()
    })?;
    if rigid_bodies.len() != bodies {
        return Err(NatNetError::Truncated(r.at));
    }
    Ok(FrameOfData {
        frame_number,
        rigid_bodies,
    })
}

fn rigid_body(r: &mut Reader<'_>) -> Result<RigidBody, NatNetError> {
    let id = r.i32()?;
    let mut f = [0f32; 8];
    for v in &mut f {
        *v = r.f32()?;
    }
    let params = r.take(2)?;
    if f.iter().any(|v| !v.is_finite()) {
        return Err(NatNetError::NonFinite);
    }
    Ok(RigidBody {
        id,
        position: [f[0], f[1], f[2]],
        orientation: [f[3], f[4], f[5], f[6]],
        mean_error: f[7],
        tracked: params[0] & 1 == 1,
    })
}

/// A frame of data with these rigid bodies, in NatNet `version` (the emulator's tracker).
pub fn encode_frame(version: (u8, u8), frame_number: i32, bodies: &[RigidBody]) -> Vec<u8> {
    let sized = sized(version);
    let mut b = Vec::with_capacity(64 + 38 * bodies.len());
    b.extend_from_slice(&FRAME_OF_DATA.to_le_bytes());
    b.extend_from_slice(&[0, 0]); // the payload size, below
    b.extend_from_slice(&frame_number.to_le_bytes());
    let empty = |b: &mut Vec<u8>| {
        b.extend_from_slice(&0i32.to_le_bytes());
        if sized {
            b.extend_from_slice(&0i32.to_le_bytes());
        }
    };
    empty(&mut b); // marker sets
    empty(&mut b); // legacy markers
    b.extend_from_slice(&(bodies.len() as i32).to_le_bytes());
    if sized {
        b.extend_from_slice(&((38 * bodies.len()) as i32).to_le_bytes());
    }
    for rb in bodies {
        b.extend_from_slice(&rb.id.to_le_bytes());
        for v in rb.position.iter().chain(&rb.orientation) {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&rb.mean_error.to_le_bytes());
        b.extend_from_slice(&i16::from(rb.tracked).to_le_bytes());
    }
    for _ in 0..4 {
        empty(&mut b); // skeletons, labelled markers, force plates, devices
    }
    b.extend_from_slice(&[0u8; 8]); // time code, sub-frame
    b.extend_from_slice(&0f64.to_le_bytes()); // timestamp
    b.extend_from_slice(&[0u8; 24]); // camera mid-exposure, data received, transmit stamps
    b.extend_from_slice(&0i16.to_le_bytes()); // frame parameters
    let size = (b.len() - 4) as u16;
    b[2..4].copy_from_slice(&size.to_le_bytes());
    b
}

/// The robot's pose on the floor: the position's two floor axes and the heading of the body's
/// x axis about the up axis (a y-up frame's floor is x and −z, so the pose is right-handed).
pub fn planar_pose(rb: &RigidBody, up: UpAxis) -> Pose {
    let [x, y, z] = rb.position.map(f64::from);
    let [qx, qy, qz, qw] = rb.orientation.map(f64::from);
    // The body's x axis rotated into the tracker's frame: the first column of R(q).
    let ex = [
        1.0 - 2.0 * (qy * qy + qz * qz),
        2.0 * (qx * qy + qw * qz),
        2.0 * (qx * qz - qw * qy),
    ];
    match up {
        UpAxis::Z => Pose::new(x, y, ex[1].atan2(ex[0])),
        UpAxis::Y => Pose::new(x, -z, (-ex[2]).atan2(ex[0])),
    }
}

/// The rigid body of a robot at `pose` on the floor (the inverse of [`planar_pose`]).
pub fn body_at(id: i32, pose: Pose, up: UpAxis, tracked: bool) -> RigidBody {
    let (s, c) = (pose.theta / 2.0).sin_cos();
    let (position, orientation) = match up {
        UpAxis::Z => ([pose.x, pose.y, 0.0], [0.0, 0.0, s, c]),
        UpAxis::Y => ([pose.x, 0.0, -pose.y], [0.0, s, 0.0, c]),
    };
    RigidBody {
        id,
        position: position.map(|v| v as f32),
        orientation: orientation.map(|v| v as f32),
        mean_error: 0.0002,
        tracked,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bodies() -> Vec<RigidBody> {
        vec![
            body_at(1, Pose::new(0.25, -0.5, 0.7), UpAxis::Y, true),
            body_at(7, Pose::new(-1.0, 2.0, -3.0), UpAxis::Y, false),
        ]
    }

    #[test]
    fn frames_round_trip_in_every_layout() {
        for v in [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)] {
            let b = encode_frame(v, 42, &bodies());
            let f = decode_frame(v, &b).expect("decodes");
            assert_eq!(f.frame_number, 42);
            assert_eq!(f.rigid_bodies, bodies(), "version {v:?}");
        }
    }

    #[test]
    fn a_4_1_frame_has_section_sizes() {
        let old = encode_frame((4, 0), 1, &bodies());
        let new = encode_frame((4, 1), 1, &bodies());
        assert_eq!(new.len(), old.len() + 4 * 7);
        let misread = decode_frame((4, 0), &new).map(|f| f.rigid_bodies);
        assert_ne!(misread, Ok(bodies()), "read as 4.0 it is off by the sizes");
    }

    #[test]
    fn the_rigid_body_layout_is_natnet_s() {
        // One body, NatNet 3.1: header, frame number, two empty sections, then the body.
        let b = encode_frame((3, 1), 9, &bodies()[..1]);
        assert_eq!(&b[0..2], &7u16.to_le_bytes());
        assert_eq!(&b[4..8], &9i32.to_le_bytes());
        assert_eq!(&b[8..16], &[0u8; 8], "no marker sets, no legacy markers");
        assert_eq!(&b[16..20], &1i32.to_le_bytes(), "one rigid body");
        assert_eq!(&b[20..24], &1i32.to_le_bytes(), "its id");
        assert_eq!(&b[24..28], &0.25f32.to_le_bytes(), "x");
        assert_eq!(&b[56..58], &1i16.to_le_bytes(), "tracked");
        assert_eq!(u16::from_le_bytes([b[2], b[3]]) as usize, b.len() - 4);
    }

    #[test]
    fn bad_datagrams_are_refused() {
        let good = encode_frame((3, 1), 1, &bodies());
        for cut in [0, 3, 10, 20, 40] {
            assert!(decode_frame((3, 1), &good[..cut]).is_err(), "cut at {cut}");
        }
        let mut other = good.clone();
        other[0] = 5;
        assert_eq!(decode_frame((3, 1), &other), Err(NatNetError::NotAFrame(5)));
        let mut huge = good.clone();
        huge[16..20].copy_from_slice(&i32::MAX.to_le_bytes());
        assert!(decode_frame((3, 1), &huge).is_err());
        let mut negative = good.clone();
        negative[16..20].copy_from_slice(&(-1i32).to_le_bytes());
        assert_eq!(
            decode_frame((3, 1), &negative),
            Err(NatNetError::Count("rigid body"))
        );
        let mut nan = good;
        nan[24..28].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(decode_frame((3, 1), &nan), Err(NatNetError::NonFinite));
    }

    #[test]
    fn planar_poses_invert_body_at() {
        for up in [UpAxis::Y, UpAxis::Z] {
            for theta in [-3.0, -1.2, 0.0, 0.4, 2.9] {
                let p = Pose::new(0.3, -0.7, theta);
                let q = planar_pose(&body_at(3, p, up, true), up);
                assert!(
                    (q.x - p.x).abs() < 1e-6 && (q.y - p.y).abs() < 1e-6,
                    "{up:?}"
                );
                assert!(
                    (q.theta - theta).abs() < 1e-5,
                    "{up:?} {theta}: {}",
                    q.theta
                );
            }
        }
    }
}
