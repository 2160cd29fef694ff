//! The process loops, run as threads over the in-memory transport: the lock-step protocol forms
//! the goal and gives exactly the in-process closed loop's result.

use crate::util::shipped;
use puzzle_transport::memory::MemoryBus;
use puzzle_transport::{Transport, TransportError};
use puzzleswarm::runtime::{
    AgentExit, LoopError, LoopSettings, run_agent, run_coordinator, run_world,
};
use puzzleswarm::sim::Simulation;
use std::time::Duration;

#[test]
fn lockstep_threads_match_the_closed_loop() {
    let s = shipped("mesh4");
    let expected = Simulation::new(&s).unwrap().run(|_| {});
    let bus = MemoryBus::new();
    let cfg = LoopSettings {
        swarm: "t1".into(),
        tick_timeout: Duration::from_secs(5),
        ..LoopSettings::default()
    };
    std::thread::scope(|scope| {
        let mut agents = Vec::new();
        for k in 0..s.robots.len() {
            let mut t = bus.endpoint();
            let (s, cfg) = (&s, &cfg);
            agents.push(scope.spawn(move || run_agent(s, k, &mut t, cfg).map(|r| r.0)));
        }
        let coordinator = {
            let mut t = bus.endpoint();
            let (s, cfg) = (&s, &cfg);
            scope.spawn(move || run_coordinator(s, &mut t, cfg))
        };
        let mut t = bus.endpoint();
        let report = run_world(&s, &mut t, &cfg, |_, _, _| {}).expect("world runs");
        drop(t);
        assert_eq!(
            report.summary, expected,
            "processes and the closed loop must agree bit for bit"
        );
        assert_eq!(report.missed_commands, 0);
        for a in agents {
            assert_eq!(a.join().unwrap().unwrap(), AgentExit::Formed);
        }
        assert!(coordinator.join().unwrap().is_ok());
    });
}

#[test]
fn a_second_agent_for_the_same_robot_is_refused() {
    let s = shipped("mesh4");
    let bus = MemoryBus::new();
    let cfg = LoopSettings {
        swarm: "t2".into(),
        tick_timeout: Duration::from_millis(200),
        ..LoopSettings::default()
    };
    let mut first = bus.endpoint();
    first
        .declare_alive(&puzzle_transport::names::alive_agent(
            "t2",
            s.robots[0].id.0,
        ))
        .unwrap();
    let mut second = bus.endpoint();
    let err = run_agent(&s, 0, &mut second, &cfg).unwrap_err();
    assert!(
        matches!(err, LoopError::Transport(TransportError::NameTaken { .. })),
        "{err}"
    );
    // The first keeps its robot.
    assert!(
        second
            .alive()
            .unwrap()
            .contains(&puzzle_transport::names::alive_agent(
                "t2",
                s.robots[0].id.0
            ))
    );
}
