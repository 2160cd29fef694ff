//! What an observer of the world process (a recorder, a live view) is handed: every message of
//! the swarm as the world saw it, once per sender, kind and tick.

use puzzle_transport::wire::{Header, Message};
use std::collections::HashSet;

/// Sees the swarm's messages. The world's loop hands them over between ticks, never while it
/// waits for a tick's commands, so a tap's cost adds to the tick but never to its deadline.
pub trait Tap {
    /// One message: the world's own pose frame once per tick, and each other process's message
    /// the first time it came for its tick (lock-step re-sends are not handed on again). The
    /// tap owns it: a recorder queues it as it is, with no copy of its own.
    fn message(&mut self, header: Header, msg: Message);
}

/// Which (kind, robot, tick) were handed on, so a re-sent message is not.
#[derive(Debug, Default)]
pub(crate) struct Seen {
    seen: HashSet<(u8, u32, u64)>,
    /// The oldest tick kept: older entries are dropped as the run goes on.
    horizon: u64,
}

/// How many ticks a message may come late and still be told apart from a re-send.
const KEEP_TICKS: u64 = 64;

impl Seen {
    /// True the first time `msg` of `header` comes.
    pub(crate) fn first(&mut self, header: &Header, msg: &Message) -> bool {
        let (kind, robot) = match msg {
            Message::PoseFrame(_) => (1, header.sender),
            Message::Directive(_) => (2, header.sender),
            Message::UHat(u) => (3, u.robot.0),
            // One u* per member and message, all from the coordinator: keyed by the member.
            Message::UStar(u) => (4, u.commands.first().map_or(u32::MAX, |c| c.0.get() as u32)),
            Message::Command(c) => (5, c.robot.0),
            Message::Status(_) => (6, header.sender),
            Message::Stop(_) => (7, header.sender),
            Message::AgentSight(a) => (8, a.robot.0),
        };
        if header.tick < self.horizon {
            return false;
        }
        self.seen.insert((kind, robot, header.tick))
    }

    /// Forgets what is older than `KEEP_TICKS` before `tick`.
    pub(crate) fn advance(&mut self, tick: u64) {
        let horizon = tick.saturating_sub(KEEP_TICKS);
        if horizon > self.horizon + KEEP_TICKS {
            self.horizon = horizon;
            self.seen.retain(|&(_, _, t)| t >= horizon);
        }
    }
}
