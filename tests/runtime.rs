//! The process loops, run as threads over the in-memory transport: the lock-step protocol forms
//! the goal and gives exactly the in-process closed loop's result.

use crate::util::{scenario_path, shipped};
use puzzle_shared::Scenario;
use puzzle_shared::StepOutcome as Outcome;
use puzzle_transport::memory::MemoryBus;
use puzzle_transport::{Transport, TransportError};
use puzzleswarm::runtime::{
    AgentExit, LoopError, LoopSettings, WorldReport, run_agent, run_coordinator, run_world,
};
use puzzleswarm::sim::Simulation;
use std::time::Duration;

/// Runs the world on this thread and the coordinator and every agent on threads of their own,
/// all over one in-memory bus; returns the world's report, with the stalls the coordinator
/// kept (as `puzzle run` reports them), and each agent's exit.
fn run_threads(s: &Scenario, cfg: &LoopSettings) -> (WorldReport, Vec<AgentExit>) {
    let bus = MemoryBus::new();
    std::thread::scope(|scope| {
        let mut agents = Vec::new();
        for k in 0..s.robots.len() {
            let mut t = bus.endpoint();
            agents.push(scope.spawn(move || run_agent(s, k, &mut t, cfg).map(|r| r.0)));
        }
        let coordinator = {
            let mut t = bus.endpoint();
            scope.spawn(move || {
                let mut kept = Vec::new();
                run_coordinator(s, &mut t, cfg, &mut |all| kept = all.to_vec()).map(|_| kept)
            })
        };
        let mut t = bus.endpoint();
        let mut report = run_world(s, &mut t, cfg, |_, _, _| {}).expect("world runs");
        drop(t);
        let exits = agents
            .into_iter()
            .map(|a| a.join().unwrap().expect("agent runs"))
            .collect();
        report.summary.stalls = coordinator.join().unwrap().expect("coordinator runs");
        (report, exits)
    })
}

#[test]
fn lockstep_threads_match_the_closed_loop() {
    let s = shipped("mesh4");
    let expected = Simulation::new(&s).unwrap().run(|_| {});
    let cfg = LoopSettings {
        swarm: "t1".into(),
        tick_timeout: Duration::from_secs(5),
        ..LoopSettings::default()
    };
    let (report, exits) = run_threads(&s, &cfg);
    assert_eq!(
        report.summary, expected,
        "processes and the closed loop must agree bit for bit"
    );
    assert_eq!(report.missed_commands, 0);
    for exit in exits {
        assert_eq!(exit, AgentExit::Completed);
        assert_eq!(exit.code(), 0);
    }
}

/// A goal whose pairs stall on the way (a 9-cell random polyomino with a pilot, from crowded
/// starts: three stalls in `simulate`): the coordinator hands over every stall it re-planned,
/// and they are the closed loop's, bit for bit with the rest of the summary.
#[test]
fn lockstep_threads_keep_the_stalls_of_the_closed_loop() {
    use puzzleswarm::formation::{Case, Shape, scenario};
    let s = scenario(&Case {
        shape: Shape::Polyomino,
        size: 9,
        seed: 1,
        pilot_every: 8,
        time_limit_s: 300.0,
        law: puzzle_shared::AlignLaw::Staged,
    });
    let expected = Simulation::new(&s).unwrap().run(|_| {});
    assert!(!expected.stalls.is_empty(), "this goal stalls in simulate");
    let cfg = LoopSettings {
        swarm: "t5".into(),
        tick_timeout: Duration::from_secs(5),
        ..LoopSettings::default()
    };
    let (report, _) = run_threads(&s, &cfg);
    assert_eq!(report.summary.stalls, expected.stalls);
    assert_eq!(report.summary, expected);
}

/// A sequence whose `form` step runs out of time ends there, not done: every agent says so and
/// its process exits non-zero (it used to report the goal formed).
#[test]
fn agents_report_a_sequence_that_was_not_done() {
    let text = std::fs::read_to_string(scenario_path("mesh4")).unwrap()
        + "\n[[step]]\ndo = \"form\"\ntime_limit_s = 0.2\n\n[[step]]\ndo = \"drive\"\nto = [0.5, 0.5]\n";
    let s = Scenario::from_toml(&text, "mesh4 with a short form").expect("loads");
    let cfg = LoopSettings {
        swarm: "t3".into(),
        tick_timeout: Duration::from_secs(5),
        ..LoopSettings::default()
    };
    let (report, exits) = run_threads(&s, &cfg);
    assert!(!report.summary.completed, "{:?}", report.summary.steps);
    assert_eq!(report.summary.steps[0].outcome, Outcome::TimedOut);
    assert_eq!(exits.len(), s.robots.len());
    for exit in exits {
        assert_eq!(exit, AgentExit::Failed);
        assert_ne!(exit.code(), 0);
    }
}

/// A run that reaches the world's time limit unformed ends there for everyone: each agent acts
/// on the last tick (no robot rests on it), sees the world gone after it and leaves, not done,
/// at once rather than after waiting `world_return` (a minute) for it as for a partition.
#[test]
fn agents_leave_with_a_world_that_reached_its_time_limit() {
    let text = std::fs::read_to_string(scenario_path("mesh4"))
        .unwrap()
        .replace("time_limit_s = ", "time_limit_s = 0.5 # ");
    let s = Scenario::from_toml(&text, "mesh4 with half a second").expect("loads");
    assert_eq!(s.max_ticks(), 50);
    let cfg = LoopSettings {
        swarm: "t4".into(),
        tick_timeout: Duration::from_secs(5),
        ..LoopSettings::default()
    };
    assert_eq!(cfg.world_return, Duration::from_secs(60));
    let (report, exits) = run_threads(&s, &cfg);
    assert!(!report.summary.formed);
    assert_eq!(report.summary.ticks, 51, "ticks 0 to 50");
    assert_eq!(exits.len(), s.robots.len());
    for exit in exits {
        assert_eq!(
            exit,
            AgentExit::Failed,
            "the time limit, not a silent world"
        );
    }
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
        .declare_alive(&puzzle_transport::names::alive_agent("t2", s.robots[0].id))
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
            .contains(&puzzle_transport::names::alive_agent("t2", s.robots[0].id))
    );
}
