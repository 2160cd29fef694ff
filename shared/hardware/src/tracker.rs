//! The pose source: the tracker's NatNet stream over UDP, received by one tokio task, and the
//! [`PoseBoard`] it writes — each robot's newest tracked pose and when it came. The world
//! publishes the board at its control rate, holding each robot's newest pose (no
//! interpolation: at a tracker rate at or above the control rate the newest pose is at most one
//! tracker period old, and an extrapolated pose would put noise into the docking law); the
//! links read when each robot was last seen for their watchdog.

use crate::config::TrackerConfig;
use crate::natnet::{decode_frame, planar_pose};
use puzzle_shared::Pose;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Each robot's newest tracked pose and when it came (scenario order).
#[derive(Debug)]
pub struct PoseBoard {
    entries: Mutex<Vec<(Option<Pose>, Option<Instant>)>>,
}

impl PoseBoard {
    pub fn new(robots: usize) -> Self {
        Self {
            entries: Mutex::new(vec![(None, None); robots]),
        }
    }

    /// Robot k was seen at `pose` at `at`.
    pub fn update(&self, k: usize, pose: Pose, at: Instant) {
        self.entries.lock().expect("board lock")[k] = (Some(pose), Some(at));
    }

    /// When robot k was last seen.
    pub fn seen(&self, k: usize) -> Option<Instant> {
        self.entries.lock().expect("board lock")[k].1
    }

    /// Every robot's newest pose and when it came.
    pub fn snapshot(&self) -> Vec<(Option<Pose>, Option<Instant>)> {
        self.entries.lock().expect("board lock").clone()
    }
}

/// What the tracker's receiver counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct TrackerStats {
    /// Frames of data decoded.
    pub frames: u64,
    /// Datagrams that were not a frame of data in the configured version.
    pub garbage: u64,
    /// Rigid bodies of a robot reported as not tracked.
    pub untracked: u64,
}

/// Receives the NatNet stream on `cfg.listen` (joining its multicast group, if any) and writes
/// `board`; `bodies[k]` is robot k's rigid-body id.
pub fn start_natnet(
    rt: &tokio::runtime::Handle,
    cfg: &TrackerConfig,
    bodies: Vec<i32>,
    board: Arc<PoseBoard>,
) -> std::io::Result<Arc<Mutex<TrackerStats>>> {
    let socket = std::net::UdpSocket::bind(cfg.listen)?;
    if let Some(group) = cfg.multicast {
        let interface = match cfg.listen.ip() {
            std::net::IpAddr::V4(ip) => ip,
            std::net::IpAddr::V6(_) => std::net::Ipv4Addr::UNSPECIFIED,
        };
        socket.join_multicast_v4(&group, &interface)?;
    }
    socket.set_nonblocking(true)?;
    let _guard = rt.enter();
    let socket = tokio::net::UdpSocket::from_std(socket)?;
    let stats = Arc::new(Mutex::new(TrackerStats::default()));
    let (version, up) = (cfg.version, cfg.up);
    let counted = Arc::clone(&stats);
    rt.spawn(async move {
        let mut buf = vec![0u8; 65_536];
        loop {
            let Ok(n) = socket.recv(&mut buf).await else {
                continue;
            };
            let at = Instant::now();
            let mut c = counted.lock().expect("stats lock");
            match decode_frame(version, &buf[..n]) {
                Ok(frame) => {
                    c.frames += 1;
                    for rb in &frame.rigid_bodies {
                        let Some(k) = bodies.iter().position(|&b| b == rb.id) else {
                            continue;
                        };
                        if rb.tracked {
                            board.update(k, planar_pose(rb, up), at);
                        } else {
                            c.untracked += 1;
                        }
                    }
                }
                Err(e) => {
                    if c.garbage == 0 {
                        tracing::warn!("tracker: {e} (counted; further ones are not logged)");
                    }
                    c.garbage += 1;
                }
            }
        }
    });
    Ok(stats)
}
