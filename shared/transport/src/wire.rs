//! The messages the processes exchange, grouped by who sends them to whom. [`crate::codec`]
//! turns each into bytes and back (the byte layouts are tabulated in ARCHITECTURE.md, "The wire:
//! frame layouts").
//!
//! | direction | messages |
//! | --- | --- |
//! | world → all | [`PoseFrame`] |
//! | coordinator → agents | [`AgentSight`] (each its own), [`UStar`] |
//! | coordinator → world and observers | [`Directive`] (and [`Status`] to anyone asking) |
//! | agent → coordinator (and its followers) | [`UHat`] |
//! | agent → world | [`Command`] |
//! | anyone → world | [`Stop`] |
//!
//! Robots are named two ways and the types keep them apart: a [`RobotId`] (the scenario file's
//! id: topics, liveness names, logs) and a [`RobotIndex`] (the robot's place in scenario order:
//! every per-robot list of a message is in that order). Twists and wheel PWM are [`Twist`] and
//! [`Pwm`], never bare pairs of numbers.

use puzzle_shared::{
    ConnPair, Pose, Pwm, RobotId, RobotIndex, Sight, StepKind, StepOutcome, Task, Twist,
};

/// The sender field of every message the world sends (agents send their robot's id).
pub const WORLD_SENDER: u32 = u32::MAX;
/// The sender field of every message the coordinator sends.
pub const COORDINATOR_SENDER: u32 = u32::MAX - 1;
/// The sender field of an emergency stop (`puzzle stop`).
pub const STOP_SENDER: u32 = u32::MAX - 2;

/// Who sent a message, its sequence number and the tick it belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// An agent's robot id, [`WORLD_SENDER`] or [`COORDINATOR_SENDER`].
    pub sender: u32,
    /// Counts the sender's messages from 1.
    pub seq: u64,
    /// The control tick the message belongs to.
    pub tick: u64,
}

/// Every message the processes exchange.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// World → all.
    PoseFrame(PoseFrame),
    /// Coordinator → the world and observers.
    Directive(Directive),
    /// Coordinator → one agent.
    AgentSight(AgentSight),
    /// Coordinator → the members of assemblies.
    UStar(UStar),
    /// Coordinator → anyone asking (`puzzle status`).
    Status(Status),
    /// Agent → coordinator and followers.
    UHat(UHat),
    /// Agent → world.
    Command(Command),
    /// Anyone → world: the emergency stop.
    Stop(Stop),
}

// ---- world → all ----

/// Every robot's pose (scenario order) at the header's tick, and the scenario's hash so that
/// processes started on different scenario files refuse each other.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseFrame {
    /// The hash of the scenario the world runs: a process started on another refuses the frame.
    pub scenario_hash: u64,
    /// The world waits for every live agent before it steps (else it steps on the wall clock).
    pub lockstep: bool,
    /// Every robot's pose, scenario order.
    pub poses: Vec<Pose>,
    /// `live[k]`: robot k's agent is alive as the world sees it (the one liveness view the
    /// coordinator's schedule uses, so every process agrees tick by tick).
    pub live: Vec<bool>,
    /// `fallen[k]`: robot k fell into a gap (the support model); it fails the running step.
    pub fallen: Vec<bool>,
}

// ---- coordinator → agents ----

/// Each robot's task, the assemblies and C_conn, the run's progress and the steps finished. It
/// carries the tick's poses and the world's mode of time on from the frame it answers, so an
/// agent needs no other message to act on the tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Directive {
    /// The scenario's hash, as in [`PoseFrame`].
    pub scenario_hash: u64,
    /// The frame's mode of time.
    pub lockstep: bool,
    /// The frame's poses.
    pub poses: Vec<Pose>,
    /// Every pair of the executed goal is connected; that goal is the whole goal when
    /// `left_out` is empty, and the run is then over.
    pub formed: bool,
    /// Pairs of the executed goal connected, of `pairs_goal`.
    pub pairs_done: u32,
    /// Pairs of the executed goal.
    pub pairs_goal: u32,
    /// Each robot's task, scenario order.
    pub tasks: Vec<Task>,
    /// Assemblies (two or more coupled robots), members ascending.
    pub assemblies: Vec<Vec<RobotIndex>>,
    /// C_conn (robots as scenario indices).
    pub conn: Vec<ConnPair>,
    /// Robots the executed goal leaves out (lost, or cut off from the root).
    pub left_out: Vec<RobotId>,
    /// Robots whose couplings the world releases before it steps this tick (every tick of a
    /// `decouple` step).
    pub release: Vec<RobotIndex>,
    /// Robots that rest this tick: their agents get no sight and send nothing, and the world
    /// drives each one's last command again (`puzzle_coordinator::sight::resting`).
    pub resting: Vec<RobotIndex>,
    /// The behaviour sequence is over (every step done, or one failed or ran out of time): the
    /// run ends.
    pub over: bool,
    /// Every step was done.
    pub completed: bool,
    /// The steps finished so far, in order.
    pub steps: Vec<StepRecord>,
}

/// One finished step of a [`Directive`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Which step.
    pub kind: StepKind,
    /// How it ended.
    pub outcome: StepOutcome,
    /// When it started, simulated seconds.
    pub started_s: f64,
    /// How long it ran, simulated seconds.
    pub duration_s: f64,
}

/// One robot's share of a tick's directive: its task and what the task needs to see (a
/// [`Sight`]: not the whole swarm, so what an agent reads per tick does not grow with it), with
/// the scenario's hash, the world's mode of time and whether the run is over, so the agent needs
/// no other message to act on the tick.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentSight {
    /// The robot whose sight it is.
    pub robot: RobotId,
    /// The scenario's hash, as in [`PoseFrame`].
    pub scenario_hash: u64,
    /// The frame's mode of time.
    pub lockstep: bool,
    /// As in [`Directive`]: the run ends.
    pub over: bool,
    /// As in [`Directive`]: every step was done.
    pub completed: bool,
    /// The robot's sight of the tick.
    pub sight: Sight,
}

/// u* of eq. 6 for members of assemblies.
#[derive(Debug, Clone, PartialEq)]
pub struct UStar {
    /// (member, its u*).
    pub commands: Vec<(RobotIndex, Twist)>,
}

/// The swarm as the coordinator sees it, for `puzzle status`.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// As in [`Directive`]: of the goal without the robots in `left_out`.
    pub formed: bool,
    /// Pairs connected, of `pairs_goal`.
    pub pairs_done: u32,
    /// Pairs of the executed goal.
    pub pairs_goal: u32,
    /// Robots the executed goal leaves out.
    pub left_out: Vec<RobotId>,
    /// Every robot, scenario order.
    pub robots: Vec<RobotStatus>,
}

/// One robot in a [`Status`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RobotStatus {
    /// Its id.
    pub id: RobotId,
    /// A pilot (else a non-pilot).
    pub pilot: bool,
    /// Its agent is alive.
    pub alive: bool,
    /// Busy in Alg. 3 (docking, or the anchor of a pair docking).
    pub busy: bool,
    /// Index of its assembly, `None` when free.
    pub assembly: Option<u32>,
    /// Connection pairs it takes part in (C_conn).
    pub pairs: u32,
}

// ---- agent → coordinator and followers ----

/// An agent's û after mimic and bias (for the QP), its own target before them (for followers to
/// mimic), and who blocks its corridors.
#[derive(Debug, Clone, PartialEq)]
pub struct UHat {
    /// The sender's robot.
    pub robot: RobotId,
    /// û, after leader mimic and connection bias.
    pub u: Twist,
    /// Its own target command, before them.
    pub target: Twist,
    /// Robots in the way of both of its corridors.
    pub blocked_by: Vec<RobotIndex>,
}

// ---- agent → world ----

/// One robot's wheel command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The sender's robot.
    pub robot: RobotId,
    /// Its wheels' PWM.
    pub pwm: Pwm,
}

// ---- anyone → world ----

/// The emergency stop (`puzzle stop`, from any host): the world brakes every robot and ends
/// the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stop;

macro_rules! into_message {
    ($($body:ident),*) => {$(
        impl From<$body> for Message {
            fn from(m: $body) -> Self {
                Message::$body(m)
            }
        }
    )*};
}
into_message!(
    PoseFrame, Directive, AgentSight, UStar, Status, UHat, Command, Stop
);
