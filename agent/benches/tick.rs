//! One agent tick, against the number of other robots it must keep clear of.
//!
//! The scene: an N-slot mesh goal with every slot but the back-right corner filled (one formed
//! assembly of N − 1 robots, every goal contact latched), and the last robot — a free non-pilot —
//! 0.4 m away, asked to dock into the corner behind its front neighbour, as Alg. 3 asks of a mover.
//!
//! - `dock_first_tick`: `Agent::target_command` on the task's first tick, which searches both
//!   corridors into the slot against every other body, then takes the first step of the law.
//! - `dock_steady_tick`: the same call on a later tick of the same task (no corridor search).
//! - `blend_bias`: the connection bias of a member in the middle of the assembly (it walks C_conn).
//! - `free_command`, `wheels`: the projection of û onto the polygon and the §V PWM mapping.
//! - `tick`: what the mover's agent does on a steady tick: target, bias, projection, wheels.
//!
//! `cargo bench -p puzzle-agent --bench tick`.

use divan::{Bencher, black_box};
use puzzle_agent::{Agent, AgentSettings, View};
use puzzle_shared::{
    BodyGeometry, ConnPair, Goal, GoalLayout, Pose, RobotKind, RobotProfile, Task,
};

const SIZES: [usize; 4] = [4, 16, 64, 256];

fn main() {
    divan::main();
}

struct Scene {
    poses: Vec<Pose>,
    profiles: Vec<RobotProfile>,
    radii: Vec<f64>,
    conn: Vec<ConnPair>,
    /// Every robot but the mover, ascending.
    assembly: Vec<usize>,
    mover: usize,
    task: Task,
}

impl Scene {
    fn new(n: usize) -> Self {
        let body = BodyGeometry::puzzlebot();
        let rows = (n as f64).sqrt().round() as usize;
        assert_eq!(rows * rows, n, "the scene sizes are squares");
        let goal = Goal::generate(&GoalLayout::Mesh { rows, cols: rows }, body.side);
        let place = Pose::new(0.4, -0.3, 0.3);
        let mut poses: Vec<Pose> = goal.poses.iter().map(|p| place.compose(p)).collect();
        // Robot r sits in slot r; the mover's slot is the back-right corner, its partner the slot
        // in front of it (same row, one column forward).
        let mover = n - 1;
        let partner = n - 2;
        let contact = goal.contacts_between(&body, partner, mover)[0];
        let task = Task::Dock {
            pair: 0,
            partner,
            my_point: contact.point_b,
            partner_point: contact.point_a,
            relative: goal.poses[partner].relative(&goal.poses[mover]),
            approach: 0,
        };
        // The mover starts behind and to the right of its slot, turned away from the axis.
        poses[mover] = poses[mover].compose(&Pose::new(-0.35, -0.2, 0.8));
        let conn = goal
            .all_contacts(&body)
            .into_iter()
            .filter(|c| c.a != mover && c.b != mover)
            .map(|c| ConnPair {
                a: c.a,
                point_a: c.point_a,
                b: c.b,
                point_b: c.point_b,
            })
            .collect();
        let profiles = vec![RobotProfile::for_kind(RobotKind::NonPilot); n];
        Self {
            poses,
            radii: puzzle_agent::radii(&profiles),
            profiles,
            conn,
            assembly: (0..n - 1).collect(),
            mover,
            task,
        }
    }

    fn agent(&self, index: usize) -> Agent {
        Agent::new(
            index,
            self.profiles[index].clone(),
            AgentSettings::default(),
        )
    }

    fn mover_view(&self) -> View<'_> {
        View {
            poses: &self.poses,
            profiles: &self.profiles,
            radii: &self.radii,
            assembly: std::slice::from_ref(&self.mover),
            conn: &self.conn,
            sees: None,
        }
    }

    /// The mover's agent after the task's first tick: a corridor chosen, docking under way.
    fn docking_agent(&self) -> Agent {
        let mut agent = self.agent(self.mover);
        let u = agent.target_command(&self.task, &self.mover_view());
        assert!(
            agent.dock_phase().is_some() && agent.blocked_by().is_empty() && u != [0.0, 0.0],
            "the corner slot has a usable corridor: {u:?}, blocked by {:?}",
            agent.blocked_by()
        );
        agent
    }
}

#[divan::bench(args = SIZES)]
fn dock_first_tick(bencher: Bencher, n: usize) {
    let scene = Scene::new(n);
    scene.docking_agent();
    let fresh = scene.agent(scene.mover);
    let view = scene.mover_view();
    bencher
        .with_inputs(|| fresh.clone())
        .bench_local_refs(|agent| agent.target_command(black_box(&scene.task), black_box(&view)));
}

#[divan::bench(args = SIZES)]
fn dock_steady_tick(bencher: Bencher, n: usize) {
    let scene = Scene::new(n);
    let docking = scene.docking_agent();
    let view = scene.mover_view();
    bencher
        .with_inputs(|| docking.clone())
        .bench_local_refs(|agent| agent.target_command(black_box(&scene.task), black_box(&view)));
}

#[divan::bench(args = SIZES)]
fn blend_bias(bencher: Bencher, n: usize) {
    let scene = Scene::new(n);
    // A member in the middle of the assembly, so it has partners on every side.
    let rows = (n as f64).sqrt().round() as usize;
    let member = (rows / 2) * rows + rows / 2 - usize::from(rows == 2);
    let agent = scene.agent(member);
    let view = View {
        poses: &scene.poses,
        profiles: &scene.profiles,
        radii: &scene.radii,
        assembly: &scene.assembly,
        conn: &scene.conn,
        sees: None,
    };
    bencher.bench(|| agent.blend_bias(black_box([0.05, 0.3]), black_box(&view)));
}

#[divan::bench]
fn free_command(bencher: Bencher) {
    let agent = Agent::new(
        0,
        RobotProfile::for_kind(RobotKind::NonPilot),
        AgentSettings::default(),
    );
    bencher.bench(|| agent.free_command(black_box([0.09, 1.5])));
}

#[divan::bench]
fn wheels(bencher: Bencher) {
    let agent = Agent::new(
        0,
        RobotProfile::for_kind(RobotKind::NonPilot),
        AgentSettings::default(),
    );
    bencher.bench(|| agent.wheels(black_box([0.05, 0.8])));
}

/// The mover's whole steady tick: û from the task, bias, its own projection (it is free), PWM.
#[divan::bench(args = SIZES)]
fn tick(bencher: Bencher, n: usize) {
    let scene = Scene::new(n);
    let docking = scene.docking_agent();
    let view = scene.mover_view();
    bencher
        .with_inputs(|| docking.clone())
        .bench_local_refs(|agent| {
            let task = black_box(&scene.task);
            let view = black_box(&view);
            let u_hat = agent.target_command(task, view);
            let u_hat = agent.blend_bias(u_hat, view);
            let u = agent.free_command(u_hat);
            agent.wheels(u)
        });
}
