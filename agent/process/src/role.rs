//! The agent's part of one tick, as plain functions of its inputs: its robot's target command,
//! leader mimic, connection bias and wheel mapping. The in-process closed loop (`puzzle
//! simulate`) and the agent process ([`crate::run_agent`]) both call exactly these.

use puzzle_agent::{Agent, AgentSettings, View, mimic};
use puzzle_shared::{ConnPair, Pose, RobotProfile, Scenario, Task};

/// The members of robot `r`'s assembly (itself alone when free).
pub fn assembly_members(assemblies: &[Vec<usize>], r: usize) -> Vec<usize> {
    assemblies
        .iter()
        .find(|a| a.contains(&r))
        .cloned()
        .unwrap_or_else(|| vec![r])
}

/// One agent process's part: its robot's target command, mimic, bias and wheel mapping.
pub struct AgentRole {
    pub agent: Agent,
    profiles: Vec<RobotProfile>,
}

impl AgentRole {
    pub fn new(scenario: &Scenario, index: usize) -> Self {
        let settings = AgentSettings {
            law: scenario.control.law,
            k_bias: scenario.control.k_bias,
            theta_bias: scenario.control.theta_bias,
            ..AgentSettings::default()
        };
        Self {
            agent: Agent::new(index, scenario.profile(index), settings),
            profiles: (0..scenario.robots.len())
                .map(|k| scenario.profile(k))
                .collect(),
        }
    }

    fn view<'a>(
        &'a self,
        poses: &'a [Pose],
        members: &'a [usize],
        conn: &'a [ConnPair],
    ) -> View<'a> {
        View {
            poses,
            profiles: &self.profiles,
            assembly: members,
            conn,
        }
    }

    /// û from the robot's own task, before leader mimic and bias.
    pub fn target(
        &mut self,
        task: &Task,
        poses: &[Pose],
        assemblies: &[Vec<usize>],
        conn: &[ConnPair],
    ) -> [f64; 2] {
        let members = assembly_members(assemblies, self.agent.index);
        let profiles = std::mem::take(&mut self.profiles);
        let view = View {
            poses,
            profiles: &profiles,
            assembly: &members,
            conn,
        };
        let u = self.agent.target_command(task, &view);
        self.profiles = profiles;
        u
    }

    /// The final û: the leader's û transferred to this robot when it follows (Alg. 3's mimic),
    /// then blended with the connection bias.
    pub fn finish(
        &self,
        task: &Task,
        own: [f64; 2],
        leader_target: Option<[f64; 2]>,
        poses: &[Pose],
        assemblies: &[Vec<usize>],
        conn: &[ConnPair],
    ) -> [f64; 2] {
        let r = self.agent.index;
        let u = match (task, leader_target) {
            (Task::Follow { leader }, Some(lu)) => mimic(&poses[*leader], lu, &poses[r]),
            _ => own,
        };
        let members = assembly_members(assemblies, r);
        self.agent.blend_bias(u, &self.view(poses, &members, conn))
    }

    /// Wheel PWM (left, right): u* from the coordinator for a member of an assembly, the
    /// robot's own projection of û when free.
    pub fn wheels(&self, u_hat: [f64; 2], u_star: Option<[f64; 2]>) -> (f64, f64) {
        let u = u_star.unwrap_or_else(|| self.agent.free_command(u_hat));
        self.agent.wheels(u)
    }
}
