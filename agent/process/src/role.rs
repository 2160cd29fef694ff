//! The agent's part of one tick, as plain functions of its inputs: its robot's target command,
//! leader mimic, connection bias and wheel mapping. The in-process closed loop (`puzzle
//! simulate`) and the agent process ([`crate::run_agent`]) both call exactly these, on the
//! same [`Sight`] of each tick.

use puzzle_agent::{Agent, AgentSettings, Sees, View, mimic};
use puzzle_shared::{ConnPair, Pose, Pwm, RobotProfile, Scenario, Sight, Task, Twist};

/// Why a sight cannot be acted on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SightError {
    /// A robot index past the scenario's robots.
    Index(usize),
    /// The robot's own pose is not in it.
    NotSelf,
}

/// One agent process's part: its robot's target command, mimic, bias and wheel mapping, on the
/// tick's [`Sight`].
pub struct AgentRole {
    pub agent: Agent,
    sighted: Sighted,
}

/// The tick's sight, as the agent's [`View`] reads it: poses, assemblies and walls indexed by
/// robot (only the robots in `others` and the robot itself are this tick's; the rest are NaN,
/// so a read of one would show), the other robots seen, the assembly in sight and C_conn among
/// them.
struct Sighted {
    profiles: Vec<RobotProfile>,
    radii: Vec<f64>,
    poses: Vec<Pose>,
    assembly_of: Vec<usize>,
    wall: Vec<bool>,
    others: Vec<usize>,
    members: Vec<usize>,
    conn: Vec<ConnPair>,
    task: Task,
    leads: bool,
}

impl Sighted {
    fn view(&self) -> View<'_> {
        View {
            poses: &self.poses,
            profiles: &self.profiles,
            radii: &self.radii,
            assembly: &self.members,
            conn: &self.conn,
            sees: Some(Sees {
                others: &self.others,
                assembly: &self.assembly_of,
                wall: &self.wall,
            }),
        }
    }
}

/// The pose of a robot not in sight this tick.
const UNSEEN: Pose = Pose {
    x: f64::NAN,
    y: f64::NAN,
    theta: f64::NAN,
};

impl AgentRole {
    pub fn new(scenario: &Scenario, index: usize) -> Self {
        let settings = AgentSettings {
            law: scenario.control.law,
            k_bias: scenario.control.k_bias,
            theta_bias: scenario.control.theta_bias,
            ..AgentSettings::default()
        };
        let n = scenario.robots.len();
        let profiles: Vec<_> = (0..n).map(|k| scenario.profile(k)).collect();
        Self {
            agent: Agent::new(index, scenario.profile(index), settings),
            sighted: Sighted {
                radii: puzzle_agent::radii(&profiles),
                profiles,
                poses: vec![UNSEEN; n],
                assembly_of: (0..n).collect(),
                wall: vec![false; n],
                others: Vec::new(),
                members: vec![index],
                conn: Vec::new(),
                task: Task::Idle,
                leads: false,
            },
        }
    }

    /// Takes in the tick's sight; what the last one showed and this one does not is forgotten.
    /// A sight with an index past the swarm or without the robot itself is refused whole.
    pub fn see(&mut self, sight: &Sight) -> Result<(), SightError> {
        let me = self.agent.index;
        let v = &mut self.sighted;
        let n = v.poses.len();
        let bad = sight
            .seen
            .iter()
            .map(|s| s.index)
            .chain(sight.assembly.iter().copied())
            .chain(sight.conn.iter().flat_map(|c| [c.a, c.b]))
            .find(|&k| k >= n);
        if let Some(k) = bad {
            return Err(SightError::Index(k));
        }
        if !sight.seen.iter().any(|s| s.index == me) {
            return Err(SightError::NotSelf);
        }
        for &k in &v.others {
            v.poses[k] = UNSEEN;
        }
        v.others.clear();
        for s in &sight.seen {
            v.poses[s.index] = s.pose;
            v.assembly_of[s.index] = s.assembly;
            v.wall[s.index] = s.wall;
            if s.index != me {
                v.others.push(s.index);
            }
        }
        v.members.clone_from(&sight.assembly);
        if v.members.is_empty() {
            v.members.push(me);
        }
        v.conn.clone_from(&sight.conn);
        v.task = sight.task;
        v.leads = sight.leads;
        Ok(())
    }

    /// The task of the last sight.
    pub fn task(&self) -> Task {
        self.sighted.task
    }

    /// Another robot follows this one this tick.
    pub fn leads(&self) -> bool {
        self.sighted.leads
    }

    /// The robot is a member of an assembly this tick (its wheels then take u* of eq. 6).
    pub fn member(&self) -> bool {
        self.sighted.members.len() > 1
    }

    /// û from the robot's own task, before leader mimic and bias.
    pub fn target(&mut self) -> Twist {
        let u = self
            .agent
            .target_command(&self.sighted.task, &self.sighted.view());
        Twist::from_array(u)
    }

    /// The final û: the leader's û transferred to this robot when it follows (Alg. 3's mimic),
    /// then blended with the connection bias.
    pub fn finish(&self, own: Twist, leader_target: Option<Twist>) -> Twist {
        let r = self.agent.index;
        let v = &self.sighted;
        let u = match (v.task, leader_target) {
            (Task::Follow { leader }, Some(lu)) => {
                mimic(&v.poses[leader], lu.to_array(), &v.poses[r])
            }
            _ => own.to_array(),
        };
        Twist::from_array(self.agent.blend_bias(u, &v.view()))
    }

    /// Wheel PWM: u* from the coordinator for a member of an assembly, the robot's own
    /// projection of û when free.
    pub fn wheels(&self, u_hat: Twist, u_star: Option<Twist>) -> Pwm {
        let u = u_star.map_or_else(
            || self.agent.free_command(u_hat.to_array()),
            Twist::to_array,
        );
        let (left, right) = self.agent.wheels(u);
        Pwm { left, right }
    }
}
