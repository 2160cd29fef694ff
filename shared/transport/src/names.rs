//! Every topic and liveness name, built in one place. A swarm name separates swarms that share a
//! host or a network; robot ids are the scenario's.

use puzzle_shared::RobotId;

/// Characters allowed in a swarm name (they appear in iceoryx2 service names and zenoh keys).
pub fn valid_swarm(swarm: &str) -> bool {
    !swarm.is_empty()
        && swarm.len() <= 64
        && swarm
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// The prefix of every topic and liveness name of `swarm` (what a bridge forwards).
pub fn swarm_root(swarm: &str) -> String {
    format!("puzzle/{swarm}/")
}

/// The prefix of every liveness name of `swarm`.
pub fn alive_root(swarm: &str) -> String {
    format!("puzzle/{swarm}/alive/")
}

/// World → everyone: the pose frame of a tick.
pub fn world_poses(swarm: &str) -> String {
    format!("puzzle/{swarm}/world/poses")
}

/// Coordinator → agents: tasks, assemblies and C_conn of a tick.
pub fn coordinator_directive(swarm: &str) -> String {
    format!("puzzle/{swarm}/coordinator/directive")
}

/// Coordinator → the agent of `robot`: its share of a tick's directive (one topic per robot, so
/// each agent reads only what its task needs).
pub fn agent_sight(swarm: &str, robot: RobotId) -> String {
    format!("puzzle/{swarm}/agent/{robot}/sight")
}

/// Coordinator → the agent of `robot` while it is a member of an assembly: its u* of a tick (one
/// topic per robot, so free robots are not woken by other robots' u*).
pub fn agent_ustar(swarm: &str, robot: RobotId) -> String {
    format!("puzzle/{swarm}/agent/{robot}/ustar")
}

/// Coordinator → `puzzle status`: the swarm as the coordinator sees it, a few times a second.
pub fn coordinator_status(swarm: &str) -> String {
    format!("puzzle/{swarm}/coordinator/status")
}

/// Agent → coordinator: the agent's û of a tick.
pub fn agent_uhat(swarm: &str, robot: RobotId) -> String {
    format!("puzzle/{swarm}/agent/{robot}/uhat")
}

/// Agent → its followers: the same û, published only on ticks when another robot follows this
/// one (leader mimic). A topic of its own because a leader may have the whole swarm following
/// it, while its û topic has one reader.
pub fn agent_lead(swarm: &str, robot: RobotId) -> String {
    format!("puzzle/{swarm}/agent/{robot}/lead")
}

/// Agent → world: the robot's wheel command of a tick.
pub fn agent_command(swarm: &str, robot: RobotId) -> String {
    format!("puzzle/{swarm}/agent/{robot}/command")
}

/// Anyone → world: the emergency stop (`puzzle stop`).
pub fn emergency_stop(swarm: &str) -> String {
    format!("puzzle/{swarm}/stop")
}

/// Liveness name of the world process.
pub fn alive_world(swarm: &str) -> String {
    format!("puzzle/{swarm}/alive/world")
}

/// Liveness name of the coordinator process.
pub fn alive_coordinator(swarm: &str) -> String {
    format!("puzzle/{swarm}/alive/coordinator")
}

/// Liveness name of the agent of `robot`.
pub fn alive_agent(swarm: &str, robot: RobotId) -> String {
    format!("puzzle/{swarm}/alive/agent/{robot}")
}

/// Liveness name that says which host the agent of `robot` runs on (`host` a label: letters,
/// digits, - and _, see [`valid_swarm`]); held beside [`alive_agent`] by an agent given one.
pub fn alive_host(swarm: &str, robot: RobotId, host: &str) -> String {
    format!("puzzle/{swarm}/alive/host/{robot}/{host}")
}

/// The robot and host of a host liveness name of `swarm` ([`alive_host`]), if it is one.
pub fn host_of_alive(swarm: &str, name: &str) -> Option<(RobotId, String)> {
    let (robot, host) = name
        .strip_prefix(&format!("puzzle/{swarm}/alive/host/"))?
        .split_once('/')?;
    let robot = robot.parse().ok().map(RobotId)?;
    valid_swarm(host).then(|| (robot, host.to_string()))
}

/// The robot id in an agent liveness name of `swarm`, if it is one.
pub fn agent_of_alive(swarm: &str, name: &str) -> Option<RobotId> {
    name.strip_prefix(&format!("puzzle/{swarm}/alive/agent/"))?
        .parse()
        .ok()
        .map(RobotId)
}

/// Whether `msg` may come on `topic`: a robot's own message (command, û) only on that robot's
/// topics, the others only on the topic of their kind. zenoh's access control binds a topic to
/// a certificate, not a payload to a topic, so this is the other half: robot 2's agent cannot
/// command robot 3 by putting robot 3's command on its own topic. Topics not built here (tests)
/// are not judged.
pub fn matches_topic(topic: &str, msg: &crate::wire::Message) -> bool {
    use crate::wire::Message as M;
    let parts: Vec<&str> = topic.split('/').collect();
    let [root, _swarm, rest @ ..] = parts.as_slice() else {
        return true;
    };
    if *root != "puzzle" {
        return true;
    }
    let robot =
        |r: RobotId| rest.first() == Some(&"agent") && rest.get(1) == Some(&r.to_string().as_str());
    match (msg, rest) {
        (M::PoseFrame(_), ["world", "poses"]) => true,
        (M::Directive(_), ["coordinator", "directive"]) => true,
        (M::Status(_), ["coordinator", "status"]) => true,
        (M::UStar(_), ["agent", _, "ustar"]) => true,
        (M::AgentSight(a), ["agent", _, "sight"]) => robot(a.robot),
        (M::UHat(u), ["agent", _, "uhat" | "lead"]) => robot(u.robot),
        (M::Command(c), ["agent", _, "command"]) => robot(c.robot),
        (M::Stop(_), ["stop"]) => true,
        _ => false,
    }
}

/// Who reads a topic, which decides how a transport sizes it (iceoryx2 fixes a service's
/// reader slots when it creates it, and every publish walks all of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Readers {
    /// One process and a few observers: a robot's û (the coordinator), sight and u* (its agent)
    /// and command (the world).
    Few,
    /// Any number, up to the whole swarm: pose frames, directives, status, a leader's û.
    Many,
}

/// Who reads `topic` ([`Readers::Many`] for any topic not built here).
pub fn readers(topic: &str) -> Readers {
    let mut parts = topic.split('/');
    let few = parts.next() == Some("puzzle")
        && parts.next().is_some_and(valid_swarm)
        && parts.next() == Some("agent")
        && parts.next().is_some_and(|id| id.parse::<u32>().is_ok())
        && matches!(parts.next(), Some("uhat" | "ustar" | "sight" | "command"))
        && parts.next().is_none();
    if few { Readers::Few } else { Readers::Many }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_validate() {
        assert_eq!(
            agent_of_alive("lab", &alive_agent("lab", RobotId(42))),
            Some(RobotId(42))
        );
        assert_eq!(
            agent_of_alive("lab", &alive_agent("other", RobotId(42))),
            None
        );
        assert!(valid_swarm("lab-1_a"));
        assert_eq!(
            host_of_alive("lab", &alive_host("lab", RobotId(3), "companion-1")),
            Some((RobotId(3), "companion-1".to_string()))
        );
        assert_eq!(
            agent_of_alive("lab", &alive_host("lab", RobotId(3), "c")),
            None
        );
        assert_eq!(host_of_alive("lab", &alive_agent("lab", RobotId(3))), None);
        assert!(!valid_swarm("a/b") && !valid_swarm(""));
    }

    #[test]
    fn a_robot_s_messages_only_on_its_own_topics() {
        use crate::wire::{Command, Message, Stop};
        use puzzle_shared::Pwm;
        let command = |r: u32| {
            Message::Command(Command {
                robot: RobotId(r),
                pwm: Pwm::default(),
            })
        };
        assert!(matches_topic(
            &agent_command("lab", RobotId(3)),
            &command(3)
        ));
        assert!(!matches_topic(
            &agent_command("lab", RobotId(2)),
            &command(3)
        ));
        assert!(!matches_topic(&agent_uhat("lab", RobotId(3)), &command(3)));
        assert!(!matches_topic(&world_poses("lab"), &command(3)));
        assert!(matches_topic(&emergency_stop("lab"), &Message::Stop(Stop)));
        assert!(!matches_topic(&world_poses("lab"), &Message::Stop(Stop)));
        // Topics the project does not build are not judged.
        assert!(matches_topic("conformance/topic", &command(3)));
    }

    #[test]
    fn a_robot_s_own_topics_have_few_readers() {
        for few in [
            agent_uhat("lab", RobotId(7)),
            agent_ustar("lab", RobotId(7)),
            agent_sight("lab", RobotId(7)),
            agent_command("lab", RobotId(7)),
        ] {
            assert_eq!(readers(&few), Readers::Few, "{few}");
        }
        for many in [
            agent_lead("lab", RobotId(7)),
            world_poses("lab"),
            coordinator_directive("lab"),
            coordinator_status("lab"),
            "puzzle/lab/agent/x/uhat".to_string(),
            "puzzle/lab/agent/7/uhat/more".to_string(),
            "conformance/topic".to_string(),
        ] {
            assert_eq!(readers(&many), Readers::Many, "{many}");
        }
    }
}
