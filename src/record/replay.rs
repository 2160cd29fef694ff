//! `puzzle replay`: the recorded scenario re-run from its start in one process, each tick's
//! messages compared with the recording's, text for text (so bit for bit: the JSON writes
//! every number in its shortest exact form). It stops at the first message that differs and
//! names its tick, kind and robot. Only a lock-step recording can match whole: a real-time run
//! depends on when each message came.

use super::json::{Difference, Kind, entries, first_difference};
use super::read::{Recorded, Recording};
use crate::sim::Simulation;
use puzzle_shared::RobotId;
use puzzle_transport::wire::{Header, Message};
use puzzle_world_process::Tap;

/// How a replay ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Every recorded message of ticks `0..=last` was the replay's own.
    Matched { last: Option<u64>, compared: u64 },
    /// The first message that differs.
    Differs(Mismatch),
}

/// A recorded message the replay did not send the same.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    pub tick: u64,
    pub kind: Kind,
    pub robot: Option<RobotId>,
    /// The field that differs; None when the replay sent no such message at all.
    pub difference: Option<Difference>,
    /// Messages that matched before it.
    pub compared: u64,
}

/// Collects what the simulation sends in a tick, in the recording's form.
struct Collect {
    ids: Vec<RobotId>,
    dt: f64,
    out: Vec<super::json::Entry>,
}

impl Tap for Collect {
    fn message(&mut self, header: Header, msg: Message) {
        self.out.extend(entries(&header, &msg, &self.ids, self.dt));
    }
}

/// Replays `rec` up to tick `until` (default: its last), stepping `sim` (new, on the recorded
/// scenario). Status messages are not compared: the coordinator sends them on the wall clock.
pub fn replay(rec: &Recording, sim: &mut Simulation, until: Option<u64>) -> Verdict {
    let s = &rec.scenario;
    let mut collect = Collect {
        ids: s.robots.iter().map(|r| r.id).collect(),
        dt: s.dt(),
        out: Vec::new(),
    };
    let last = match (rec.last_tick(), until) {
        (Some(l), Some(u)) => Some(l.min(u)),
        (l, _) => l,
    };
    let mut compared = 0;
    let Some(last) = last else {
        return Verdict::Matched {
            last: None,
            compared,
        };
    };
    let empty = Vec::new();
    let mut over = false;
    for tick in 0..=last {
        collect.out.clear();
        if !over {
            over = sim.step_tapped(Some(&mut collect));
        }
        for r in rec.ticks.get(&tick).unwrap_or(&empty) {
            if r.kind == Kind::Status {
                continue;
            }
            match compare(r, &collect.out, &collect.ids) {
                Ok(()) => compared += 1,
                Err(difference) => {
                    return Verdict::Differs(Mismatch {
                        tick,
                        kind: r.kind,
                        robot: difference.as_ref().and_then(|d| d.1).or(r.robot),
                        difference: difference.map(|d| d.0),
                        compared,
                    });
                }
            }
        }
    }
    Verdict::Matched {
        last: Some(last),
        compared,
    }
}

/// The recorded message against the replay's of the same kind and robot: Ok when equal, else
/// the difference and the robot it is of (None: the replay sent none).
#[allow(clippy::type_complexity)]
fn compare(
    r: &Recorded,
    replayed: &[super::json::Entry],
    ids: &[RobotId],
) -> Result<(), Option<(Difference, Option<RobotId>)>> {
    let Some(mine) = replayed
        .iter()
        .find(|e| e.kind == r.kind && e.robot == r.robot)
    else {
        return Err(None);
    };
    let Some(d) = first_difference(&r.json, &mine.json) else {
        return Ok(());
    };
    // In a frame the robots, in a directive the tasks, are listed in scenario order.
    let list = match r.kind {
        Kind::PoseFrame => "robots",
        Kind::Directive => "tasks",
        _ => "",
    };
    let robot = d.index_in(list).and_then(|k| ids.get(k).copied());
    Err(Some((d, robot)))
}
