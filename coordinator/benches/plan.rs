//! Alg. 2 against swarm size: the whole plan (centre alignment, MST, sorted goal pairs,
//! Hungarian assignment), and its two heavy steps alone so the cost split is visible.
//!
//! Inputs: a near-square mesh goal of N slots (N = 4 … 4096, all squares) and N seeded random
//! start poses at least 0.2 m apart, spread so the density of the 2×2 case (four robots on a
//! 0.6 m square) is kept as N grows. `cargo bench -p puzzle-coordinator --bench plan`.

use divan::{Bencher, black_box};
use puzzle_coordinator::assignment::{align_center, assign_min_cost, minimum_spanning_tree};
use puzzle_coordinator::{PlanOptions, plan};
use puzzle_shared::scenario::random_starts;
use puzzle_shared::{BodyGeometry, Goal, GoalLayout, Pose, Vec2};

const SIZES: [usize; 7] = [4, 9, 16, 64, 256, 1024, 4096];

fn main() {
    divan::main();
}

/// A mesh goal of `n` slots and `n` seeded random start poses.
struct Input {
    goal: Goal,
    starts: Vec<Pose>,
    body: BodyGeometry,
}

impl Input {
    fn new(n: usize) -> Self {
        let body = BodyGeometry::puzzlebot();
        let rows = (n as f64).sqrt().round() as usize;
        assert_eq!(rows * rows, n, "the plan sizes are squares");
        let goal = Goal::generate(&GoalLayout::Mesh { rows, cols: rows }, body.side);
        // Half-extent 0.3 m for four robots, growing with √N: the same robots per square metre.
        let half_extent = 0.3 * (n as f64 / 4.0).sqrt();
        let starts = random_starts(n, 7, half_extent, 0.2).expect("the start area has room");
        Self { goal, starts, body }
    }

    /// The Hungarian step's input as `plan` builds it: d_ij = ‖p′_gi − p_j‖², row-major.
    fn cost_matrix(&self) -> Vec<f64> {
        let shifted = align_center(&self.goal, &self.starts);
        shifted
            .iter()
            .flat_map(|s| {
                self.starts
                    .iter()
                    .map(move |p| (s.position() - p.position()).norm_squared())
            })
            .collect()
    }
}

#[divan::bench(args = SIZES, max_time = 10)]
fn plan_mesh(bencher: Bencher, n: usize) {
    let input = Input::new(n);
    let options = PlanOptions::default();
    bencher.bench(|| {
        plan(
            black_box(&input.goal),
            black_box(&input.starts),
            black_box(&input.body),
            black_box(&options),
        )
        .expect("a mesh goal has a plan")
    });
}

/// Prim's MST over the goal's slot centres (the tree `plan` orders its pairs by).
#[divan::bench(args = SIZES, max_time = 10)]
fn mst(bencher: Bencher, n: usize) {
    let input = Input::new(n);
    let centres: Vec<Vec2> = input.goal.poses.iter().map(Pose::position).collect();
    bencher.bench(|| minimum_spanning_tree(black_box(&centres), black_box(0)));
}

/// The Hungarian assignment of robots to slots on the plan's cost matrix.
#[divan::bench(args = SIZES, max_time = 10)]
fn hungarian(bencher: Bencher, n: usize) {
    let input = Input::new(n);
    let cost = input.cost_matrix();
    bencher.bench(|| assign_min_cost(black_box(n), black_box(&cost)).expect("square costs"));
}
