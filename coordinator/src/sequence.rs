//! Behaviour sequences: form, then move as one assembly, cross a gap, decouple, go.
//!
//! The coordinator runs the steps of a scenario in order. Each step has a completion test and a
//! time limit; a step that fails or runs out of time ends the sequence. `form` is Alg. 3 (the
//! [`Schedule`]); the other steps are decided here, each tick, from the poses:
//!
//! - **drive / cross**: the whole goal is one assembly. Its centre c steers at the target like a
//!   unicycle: heading error e between the assembly's forward direction (its leader's heading,
//!   reversed when the target lies behind) and the bearing of the target, Ω = clamp(k e), and
//!   V = the step's speed. The leader gets û = ((V h_c + Ω × (p_leader − c)) · h_leader, Ω), the
//!   rigid twist of the assembly at its centre; every other member follows it (Alg. 3's mimic)
//!   and the assembly QP (eq. 6) keeps the pairs (§IV-B). Both are done when c is within
//!   [`ARRIVAL_TOL`] of the target, or moves away from it within twice that (an assembly turns
//!   on a wide circle; passing is arriving); `cross` also needs every robot standing on the
//!   target's platform then (it fails otherwise).
//! - **decouple**: the world is told to release every pair (on every tick of the step, which
//!   is idempotent); each robot drives straight along
//!   its heading at the speed [`release_speeds`] gives it (the agents' release manoeuvre) until
//!   it is [`CLEARANCE`] from every other body. Done when all are clear.
//! - **go**: every robot drives to its own goal; done when all are within [`GOAL_TOL`].
//!
//! A robot that falls fails the step it falls in.

use crate::connections::Connections;
use crate::schedule::{Directive, Schedule};
use puzzle_shared::geometry::polygon_distance;
use puzzle_shared::terrain::{Ground, contacts_world, ground_contacts};
use puzzle_shared::{
    BodyGeometry, Pose, RobotKind, Step, StepAction, StepKind, StepOutcome, Task, Terrain, Vec2,
    wrap_angle,
};
use serde::Serialize;
use std::cell::OnceCell;

/// How close an assembly's centre must come to its target, metres.
pub const ARRIVAL_TOL: f64 = 0.02;
/// How close a robot must come to its own goal in `go`, metres (its agent stops within 0.02).
pub const GOAL_TOL: f64 = 0.03;
/// How far a decoupled robot must be from every other body, metres.
pub const CLEARANCE: f64 = 0.01;
/// Steering gain of an assembly, rad/s per rad of heading error.
const STEER_GAIN: f64 = 1.5;
/// Largest turn rate asked of an assembly, rad/s (a non-pilot at 0.1 m/s turns at most 0.3).
const STEER_MAX: f64 = 0.25;

/// One finished step, for the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepReport {
    /// Which step.
    pub step: StepKind,
    /// How it ended.
    pub outcome: StepOutcome,
    /// Simulated time at which the step started, seconds.
    pub started_s: f64,
    /// How long the step ran, seconds of simulated time.
    pub duration_s: f64,
    /// Why it failed or ran out of time; empty when done.
    pub note: String,
}

/// What the sequence decided for one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// This tick's tasks and assemblies, and C_conn.
    pub directive: Directive,
    /// Robots whose couplings the world releases this tick (every tick of `decouple`).
    pub release: Vec<usize>,
}

/// The facts of a robot the coordinator needs besides its pose.
#[derive(Debug, Clone)]
pub struct SequenceSetup {
    /// Each robot's kind, scenario order: its ground contacts decide the platform it stands on.
    pub kinds: Vec<RobotKind>,
    /// The robots' body: C_conn, the decouple step's clearance and the ground contacts.
    pub body: BodyGeometry,
    /// The ground: `cross` checks that its target and every robot end on one platform.
    pub terrain: Terrain,
    /// Distance between a robot's drive wheels, metres (for its ground contacts).
    pub wheel_base: f64,
    /// Ticks per second: turns the steps' time limits into ticks and ticks into the reports'
    /// seconds.
    pub rate_hz: f64,
    /// ε of C_conn, metres: two connection points closer than this are connected.
    pub epsilon_conn: f64,
}

/// The state of a running sequence.
#[derive(Debug, Clone)]
pub struct Sequence {
    steps: Vec<Step>,
    setup: SequenceSetup,
    current: usize,
    started_tick: u64,
    /// Each robot's release speed, fixed when `decouple` starts.
    release_speeds: Option<Vec<f64>>,
    /// The assembly's centre on the previous tick of `drive` / `cross`.
    last_centre: Option<Vec2>,
    reports: Vec<StepReport>,
    /// Set when a step failed or timed out: the sequence is over.
    stopped: bool,
}

impl Sequence {
    /// A sequence that runs `steps` in order, the first from tick 0.
    pub fn new(steps: Vec<Step>, setup: SequenceSetup) -> Self {
        Self {
            steps,
            setup,
            current: 0,
            started_tick: 0,
            release_speeds: None,
            last_centre: None,
            reports: Vec::new(),
            stopped: false,
        }
    }

    /// Every step ran and was done.
    pub fn is_complete(&self) -> bool {
        !self.stopped && self.current >= self.steps.len()
    }

    /// Over: complete, or stopped by a step that failed or ran out of time.
    pub fn is_over(&self) -> bool {
        self.stopped || self.current >= self.steps.len()
    }

    /// The reports of the steps that have finished, in order.
    pub fn reports(&self) -> &[StepReport] {
        &self.reports
    }

    /// The reports, and the step still running at `tick` reported as timed out (the run ended
    /// before the step's own limit).
    pub fn reports_at(&self, tick: u64) -> Vec<StepReport> {
        let mut out = self.reports.clone();
        if let Some(step) = self.current() {
            out.push(StepReport {
                step: step.action.kind(),
                outcome: StepOutcome::TimedOut,
                started_s: self.seconds(self.started_tick),
                duration_s: self.seconds(tick.saturating_sub(self.started_tick)),
                note: format!("not done within {} s", step.time_limit_s),
            });
        }
        out
    }

    /// The step being run, if any.
    pub fn current(&self) -> Option<&Step> {
        if self.is_over() {
            None
        } else {
            self.steps.get(self.current)
        }
    }

    fn seconds(&self, ticks: u64) -> f64 {
        (ticks as f64 / self.setup.rate_hz * 1e6).round() / 1e6
    }

    fn finish(&mut self, tick: u64, outcome: StepOutcome, note: String) {
        let step = self.steps[self.current].action.kind();
        self.reports.push(StepReport {
            step,
            outcome,
            started_s: self.seconds(self.started_tick),
            duration_s: self.seconds(tick - self.started_tick),
            note,
        });
        if outcome == StepOutcome::Done {
            self.current += 1;
            self.started_tick = tick;
            self.release_speeds = None;
            self.last_centre = None;
        } else {
            self.stopped = true;
        }
    }

    /// One tick: `schedule` runs the `form` step; `fallen` says which robots the world reports
    /// in a gap. C_conn is detected at most once per tick (the decouple step does not need it)
    /// and handed to whichever step runs, also when a step done at once passes to the next.
    pub fn update(
        &mut self,
        schedule: &mut Schedule,
        poses: &[Pose],
        tick: u64,
        blocked: &[(usize, Vec<usize>)],
        live: &[bool],
        fallen: &[bool],
    ) -> Decision {
        let links = OnceCell::new();
        // Steps that are done at once (a formed goal that is already formed) pass in one tick.
        loop {
            let Some(step) = self.current().cloned() else {
                return Decision {
                    directive: self.still(self.links(&links, poses)),
                    release: Vec::new(),
                };
            };
            if let Some(r) = fallen.iter().position(|&f| f) {
                self.finish(
                    tick,
                    StepOutcome::Failed,
                    format!("robot index {r} fell into a gap"),
                );
                continue;
            }
            let limit = (step.time_limit_s * self.setup.rate_hz).ceil() as u64;
            if tick - self.started_tick > limit {
                self.finish(
                    tick,
                    StepOutcome::TimedOut,
                    format!("not done within {} s", step.time_limit_s),
                );
                continue;
            }
            let decision = match &step.action {
                StepAction::Form => {
                    let d =
                        schedule.update_with(poses, self.links(&links, poses), tick, blocked, live);
                    // The whole goal: a goal formed without a lost robot waits for its return.
                    if schedule.is_complete() {
                        self.finish(tick, StepOutcome::Done, String::new());
                        continue;
                    }
                    Decision {
                        release: schedule.strays(&d),
                        directive: d,
                    }
                }
                StepAction::Drive { to, speed } | StepAction::Cross { to, speed } => {
                    let cross = matches!(step.action, StepAction::Cross { .. });
                    let links = self.links(&links, poses);
                    match self.drive(schedule.root_robot(), poses, links, *to, *speed, cross) {
                        Ok(Some(d)) => Decision {
                            directive: d,
                            release: Vec::new(),
                        },
                        Ok(None) => {
                            self.finish(tick, StepOutcome::Done, String::new());
                            continue;
                        }
                        Err(why) => {
                            self.finish(tick, StepOutcome::Failed, why);
                            continue;
                        }
                    }
                }
                StepAction::Decouple => {
                    let first = self.release_speeds.is_none();
                    let speeds = self
                        .release_speeds
                        .get_or_insert_with(|| release_speeds(poses))
                        .clone();
                    // Every tick of the step asks the world to release everything: idempotent,
                    // and a directive lost on the way (real time) loses no release.
                    match self.decouple(poses, &speeds) {
                        Some(d) => Decision {
                            directive: d,
                            release: (0..poses.len()).collect(),
                        },
                        None if first => Decision {
                            // Nothing touches already, but the world may hold latches: release
                            // them all the same, and finish on the next tick.
                            directive: self.still(self.links(&links, poses)),
                            release: (0..poses.len()).collect(),
                        },
                        None => {
                            self.finish(tick, StepOutcome::Done, String::new());
                            continue;
                        }
                    }
                }
                StepAction::Go { goals } => match go(poses, goals) {
                    Some(tasks) => Decision {
                        directive: self.links(&links, poses).directive(tasks),
                        release: Vec::new(),
                    },
                    None => {
                        self.finish(tick, StepOutcome::Done, String::new());
                        continue;
                    }
                },
            };
            return decision;
        }
    }

    /// This tick's C_conn, detected on first use.
    fn links<'c>(&self, cell: &'c OnceCell<Connections>, poses: &[Pose]) -> &'c Connections {
        cell.get_or_init(|| Connections::detect(poses, &self.setup.body, self.setup.epsilon_conn))
    }

    /// Everyone still, with the couplings the poses show.
    fn still(&self, links: &Connections) -> Directive {
        links.directive(vec![Task::Hold; links.comp.len()])
    }

    /// The drive of the whole assembly; `None` once the step's completion test holds.
    fn drive(
        &mut self,
        leader: usize,
        poses: &[Pose],
        links: &Connections,
        to: [f64; 2],
        speed: f64,
        cross: bool,
    ) -> Result<Option<Directive>, String> {
        if let Some(r) = links.outside_of(leader) {
            return Err(format!(
                "the assembly came apart: robot index {r} is not coupled to the others"
            ));
        }
        let c = centre(poses);
        let target = Vec2::new(to[0], to[1]);
        let to_go = target - c;
        // An assembly turns on a wide circle (a pilot cannot go slower than its dead band, a
        // non-pilot turns at most 0.3 rad/s at 0.1 m/s): passing its target within twice the
        // tolerance, the target now behind it, counts as arriving rather than circling back.
        let moving_away = self
            .last_centre
            .replace(c)
            .is_some_and(|before| (c - before).dot(&to_go) < 0.0);
        let passed = moving_away && to_go.norm() < 2.0 * ARRIVAL_TOL;
        if to_go.norm() < ARRIVAL_TOL || passed {
            if !cross {
                return Ok(None);
            }
            let Ground::Platform(platform) = self.setup.terrain.ground_at(target) else {
                return Err("the target is not on a platform".into());
            };
            return match (0..poses.len()).find(|&r| self.stands_on(r, &poses[r]) != Some(platform))
            {
                None => Ok(None),
                Some(r) => Err(format!(
                    "reached the target, but robot index {r} does not stand on its platform"
                )),
            };
        }
        let lead = poses[leader];
        let bearing = to_go.y.atan2(to_go.x);
        let forward = wrap_angle(bearing - lead.theta);
        // Drive in reverse when the target lies behind: an assembly turns poorly.
        let (sign, err) = if forward.abs() <= std::f64::consts::FRAC_PI_2 + 0.2 {
            (1.0, forward)
        } else {
            (-1.0, wrap_angle(forward - std::f64::consts::PI))
        };
        let omega = (STEER_GAIN * err).clamp(-STEER_MAX, STEER_MAX);
        let h = lead.heading();
        let r = lead.position() - c;
        let vel = h * (sign * speed) + Vec2::new(-r.y, r.x) * omega;
        let u = [vel.dot(&h), omega];
        let tasks = (0..poses.len())
            .map(|k| {
                if k == leader {
                    Task::Steer { u }
                } else {
                    Task::Follow { leader }
                }
            })
            .collect();
        Ok(Some(links.directive(tasks)))
    }

    /// The platform every ground contact of robot `r` at `pose` is over, if one and the same.
    fn stands_on(&self, r: usize, pose: &Pose) -> Option<usize> {
        let contacts = ground_contacts(
            self.setup.kinds[r],
            self.setup.body.side,
            self.setup.wheel_base,
        );
        self.setup
            .terrain
            .platform_under_all(&contacts_world(&contacts, pose))
    }

    /// The release manoeuvre; `None` once every robot is clear of every other.
    fn decouple(&self, poses: &[Pose], speeds: &[f64]) -> Option<Directive> {
        let n = poses.len();
        let outlines: Vec<Vec<Vec2>> = poses
            .iter()
            .map(|p| self.setup.body.outline_world(p))
            .collect();
        let clear: Vec<bool> = (0..n)
            .map(|a| {
                (0..n).all(|b| {
                    a == b
                        || poses[a].distance(&poses[b])
                            > 2.0 * self.setup.body.circumradius() + CLEARANCE
                        || polygon_distance(&outlines[a], &outlines[b]) >= CLEARANCE
                })
            })
            .collect();
        if clear.iter().all(|&c| c) {
            return None;
        }
        let tasks = (0..n)
            .map(|r| {
                if clear[r] {
                    Task::Hold
                } else {
                    Task::Release { speed: speeds[r] }
                }
            })
            .collect();
        // Released: no pair is kept any more, so no assembly QP holds the robots together
        // although their points still coincide.
        Some(Connections::of(n, Vec::new()).directive(tasks))
    }
}

/// Slowest and fastest speed of the release manoeuvre, m/s (a non-pilot's dead band starts at
/// k_v · M_min = 0.036 m/s).
pub const RELEASE_SPEEDS: [f64; 2] = [0.04, 0.10];

/// The release manoeuvre: every robot drives straight along its own heading, so each knob
/// leaves its hole along its axis and nothing turns into a neighbour. Its place in the assembly,
/// s = along + lateral / 2 (metres from the assembly's centre, along its heading and to its
/// left), sets direction and speed: forward when s > 0, in reverse when s < 0, faster the farther
/// out. Two touching neighbours have different s, so they part: robots one behind the other
/// drive apart, robots side by side slide past each other along their shared side. A robot at
/// the centre (s = 0) stays; its neighbours leave it.
pub fn release_speeds(poses: &[Pose]) -> Vec<f64> {
    let c = centre(poses);
    let [slow, fast] = RELEASE_SPEEDS;
    poses
        .iter()
        .map(|p| {
            let r = p.position() - c;
            let h = p.heading();
            let s = r.dot(&h) + 0.5 * r.dot(&Vec2::new(-h.y, h.x));
            if s.abs() < 0.002 {
                0.0
            } else {
                s.signum() * (slow + (fast - slow) * (s.abs() / 0.04).min(1.0))
            }
        })
        .collect()
}

/// Each robot's Goto until it arrives; `None` once all have.
fn go(poses: &[Pose], goals: &[[f64; 2]]) -> Option<Vec<Task>> {
    let arrived =
        |r: usize| (poses[r].position() - Vec2::new(goals[r][0], goals[r][1])).norm() < GOAL_TOL;
    if (0..poses.len()).all(arrived) {
        return None;
    }
    Some(
        (0..poses.len())
            .map(|r| {
                if arrived(r) {
                    Task::Idle
                } else {
                    Task::Goto { goal: goals[r] }
                }
            })
            .collect(),
    )
}

/// Mean of the robots' positions.
fn centre(poses: &[Pose]) -> Vec2 {
    poses
        .iter()
        .fold(Vec2::zeros(), |acc, p| acc + p.position())
        / poses.len().max(1) as f64
}
