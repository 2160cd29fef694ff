//! The agent process, beside the agent's pure control (`puzzle-agent`): the agent's part of a
//! tick ([`AgentRole`], which `puzzle simulate` calls too), its loop over a transport
//! ([`run_agent`]) and the process around it ([`agent_process`], what both `puzzle agent` and
//! the lean `puzzle-agent` binary of this package run). It needs no simulator, planner,
//! plotting or experiments: a robot's companion computer runs `puzzle-agent` alone.

mod process_loop;
mod role;

pub use process_loop::{AgentExit, run_agent};
pub use role::AgentRole;

use puzzle_process::{Failure, TransportOptions, open_transport, process_settings};
use puzzle_shared::Scenario;
use puzzle_transport::names;
use std::io::Write;

/// The agent process of robot `id` of `s` (named `label` in messages), over the transport of
/// `transport`, polling `spin_us` before each receive blocks, saying it runs on `host` when
/// given one: it says on `err` what it waits for and how it ended, and returns its exit code (0
/// only when the sequence was done).
pub fn agent_process(
    s: &Scenario,
    label: &str,
    id: u32,
    transport: &TransportOptions,
    spin_us: u64,
    host: Option<&str>,
    err: &mut dyn Write,
) -> Result<i32, Failure> {
    let Some(index) = s.robots.iter().position(|r| r.id.0 == id) else {
        let ids: Vec<String> = s.robots.iter().map(|r| r.id.to_string()).collect();
        return Err(Failure::bad_input(format!(
            "{label}: --id: the scenario has no robot {id} (it has {})",
            ids.join(", ")
        )));
    };
    let cfg = process_settings(&transport.swarm, spin_us)?;
    if let Some(h) = host.filter(|h| !names::valid_swarm(h)) {
        return Err(Failure::bad_input(format!(
            "--host-name: {h:?} is not a valid label (letters, digits, - and _, at most 64)"
        )));
    }
    let mut t = open_transport(transport)?;
    // Which host this agent is on, for `puzzle status`: a name of its own beside the agent's.
    if let Some(h) = host {
        t.declare_alive(&names::alive_host(
            &transport.swarm,
            puzzle_shared::RobotId(id),
            h,
        ))?;
    }
    let _ = writeln!(
        err,
        "agent {id} waiting for the world and coordinator on swarm {}",
        transport.swarm
    );
    let (exit, dropped) = run_agent(s, index, t.as_mut(), &cfg)?;
    let _ = writeln!(
        err,
        "agent {id}: {}; dropped {dropped:?}",
        match exit {
            AgentExit::Completed => "the sequence is done",
            AgentExit::Failed => "the sequence ended NOT done (a step failed or timed out)",
            AgentExit::Silent => "the world has stopped",
        }
    );
    Ok(exit.code())
}
