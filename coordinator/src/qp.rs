//! The assembly QP of eq. 6: u* = argmin ‖u − û‖² s.t. A u ≤ b, for the members of one assembly.
//!
//! A u ≤ b stacks, for every member, its box limits and the convex half of its feasibility
//! polygon that contains its target (the full region O-A-B-A' ∪ its mirror is not convex: the
//! halves meet only at the origin), and for every connected pair the linearised connection-pair
//! constraint of eq. 5, −ε ≤ c_i(u_i) − c_j(u_j) ≤ ε per axis.
//!
//! Interpretation of eq. 5: the paper linearises the contact positions one control step Δt
//! ahead. At 100 Hz a step is 10 ms, over which any command keeps the contacts within a few
//! millimetres, so the constraint would never bind. We predict over a horizon `horizon_s`
//! (default 0.1 s) instead: the bound then limits the relative velocity of the two contact
//! points to ε / horizon. Where a pair is already farther apart than ε (noise), its bound is
//! widened to the current offset, so u = 0 always satisfies every constraint and the QP is never
//! infeasible; if the solver still fails, the outcome is a stop for the whole assembly.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use puzzle_shared::{Pose, RobotProfile};

/// Tuning of the assembly QP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpSettings {
    /// ε of eq. 5, metres per axis (typical 0.001).
    pub epsilon: f64,
    /// Prediction horizon of the linearised contact positions, seconds (typical 0.1).
    pub horizon_s: f64,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            epsilon: 0.001,
            horizon_s: 0.1,
        }
    }
}

/// One member of an assembly as the QP sees it.
#[derive(Debug, Clone)]
pub struct Member<'a> {
    /// The member's pose this tick, for its contacts' linearisation (eq. 5).
    pub pose: Pose,
    /// The member's profile: its box limits, feasibility polygon (§VI) and connection points.
    pub profile: &'a RobotProfile,
    /// Target command û = [v, ω].
    pub u_hat: [f64; 2],
}

/// A connected pair inside the assembly: member indices and their connection-point indices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairConstraint {
    /// One member of the pair (index into the QP's members).
    pub i: usize,
    /// The connection point of member `i`'s body.
    pub point_i: usize,
    /// The other member of the pair.
    pub j: usize,
    /// The connection point of member `j`'s body that `point_i` is coupled to.
    pub point_j: usize,
}

/// What the QP decided.
#[derive(Debug, Clone, PartialEq)]
pub enum QpOutcome {
    /// u*, one [v, ω] per member, with the solver's iteration count.
    Solved {
        /// u*: one [v, ω] per member, in the members' order (m/s, rad/s).
        u: Vec<[f64; 2]>,
        /// The solver's interior-point iterations (0 when û satisfied every row already).
        iterations: u32,
    },
    /// The solver failed; every member gets u = 0 (the safe outcome: the pairs stay where they are).
    Stopped {
        /// What failed: a non-finite input, the solver's setup, or its final status.
        reason: String,
    },
}

impl QpOutcome {
    /// The commands to apply: u* when solved, zeros when stopped.
    pub fn commands(&self, members: usize) -> Vec<[f64; 2]> {
        match self {
            QpOutcome::Solved { u, .. } => u.clone(),
            QpOutcome::Stopped { .. } => vec![[0.0, 0.0]; members],
        }
    }
}

/// Rows of A u ≤ b: (column, value) entries and the bound.
pub type Row = (Vec<(usize, f64)>, f64);

/// Builds the inequality rows of eq. 6 for `members` and `pairs` (exposed for tests and checks).
pub fn constraint_rows(
    members: &[Member<'_>],
    pairs: &[PairConstraint],
    settings: &QpSettings,
) -> Vec<Row> {
    let mut rows: Vec<Row> = Vec::new();
    for (k, m) in members.iter().enumerate() {
        let (cv, cw) = (2 * k, 2 * k + 1);
        let p = m.profile;
        rows.push((vec![(cv, 1.0)], p.v_max));
        rows.push((vec![(cv, -1.0)], p.v_max));
        rows.push((vec![(cw, 1.0)], p.omega_max));
        rows.push((vec![(cw, -1.0)], p.omega_max));
        for (g, h) in p.polygon_half(m.u_hat[0]).halfplanes {
            rows.push((vec![(cv, g[0]), (cw, g[1])], h));
        }
    }
    let h = settings.horizon_s;
    for pc in pairs {
        let (mi, mj) = (&members[pc.i], &members[pc.j]);
        let (ji, ci) = contact_linearisation(&mi.pose, mi.profile.body.points[pc.point_i].offset);
        let (jj, cj) = contact_linearisation(&mj.pose, mj.profile.body.points[pc.point_j].offset);
        for axis in 0..2 {
            let d0 = ci[axis] - cj[axis];
            let bound = settings.epsilon.max(d0.abs());
            // Δ = (J_i u_i − J_j u_j) h + d0 ;  Δ ≤ bound  and  −Δ ≤ bound.
            let coeffs = vec![
                (2 * pc.i, ji[axis][0] * h),
                (2 * pc.i + 1, ji[axis][1] * h),
                (2 * pc.j, -jj[axis][0] * h),
                (2 * pc.j + 1, -jj[axis][1] * h),
            ];
            rows.push((coeffs.clone(), bound - d0));
            rows.push((
                coeffs.into_iter().map(|(c, v)| (c, -v)).collect(),
                bound + d0,
            ));
        }
    }
    rows
}

/// Eq. 5: the contact position as an affine function of u = [v, ω]:
/// c = M u Δt + c0 with M = [[cos θ, −d_x sin θ − d_y cos θ], [sin θ, d_x cos θ − d_y sin θ]].
pub fn contact_linearisation(pose: &Pose, d: [f64; 2]) -> ([[f64; 2]; 2], [f64; 2]) {
    let (s, c) = pose.theta.sin_cos();
    let (dx, dy) = (d[0], d[1]);
    (
        [[c, -dx * s - dy * c], [s, dx * c - dy * s]],
        [pose.x + dx * c - dy * s, pose.y + dx * s + dy * c],
    )
}

/// Solves eq. 6 for one assembly.
pub fn solve_assembly(
    members: &[Member<'_>],
    pairs: &[PairConstraint],
    settings: &QpSettings,
) -> QpOutcome {
    let n = 2 * members.len();
    if n == 0 {
        return QpOutcome::Solved {
            u: Vec::new(),
            iterations: 0,
        };
    }
    if members
        .iter()
        .any(|m| !m.pose.is_finite() || !m.u_hat.iter().all(|v| v.is_finite()))
    {
        return QpOutcome::Stopped {
            reason: "non-finite pose or target command".into(),
        };
    }
    let rows = constraint_rows(members, pairs, settings);
    // û is the unconstrained minimiser of eq. 6's ‖u − û‖²: when it already satisfies every row
    // (an assembly asked to move rigidly within every member's polygon) it is u* exactly, and one
    // pass over the rows replaces the interior-point solve.
    let u_hat: Vec<[f64; 2]> = members.iter().map(|m| m.u_hat).collect();
    if max_violation(&rows, &u_hat) <= 0.0 {
        return QpOutcome::Solved {
            u: u_hat,
            iterations: 0,
        };
    }
    // Constraint generation, an exact outer loop around the solver: solve with only the rows û
    // violates, then add every row the solution violates and solve again. A solution of the
    // smaller problem that satisfies every row is the optimum of the whole one (its feasible set
    // contains the whole one's), and most rows (the far edges of each member's polygon, the
    // pairs a rigid motion keeps) never bind: a 64-robot assembly asked beyond its limits needs
    // one round of ~130 rows instead of 1 408.
    let mut active: Vec<bool> = rows
        .iter()
        .map(|r| row_violation(r, &u_hat) > 0.0)
        .collect();
    let mut iterations = 0;
    for _ in 0..GENERATION_ROUNDS {
        let subset: Vec<Row> = rows
            .iter()
            .zip(&active)
            .filter(|(_, a)| **a)
            .map(|(r, _)| r.clone())
            .collect();
        let u = match solve_rows(members, &subset, n) {
            QpOutcome::Solved { u, iterations: i } => {
                iterations += i;
                u
            }
            QpOutcome::Stopped { .. } => break, // the whole problem decides
        };
        let mut added = false;
        for (row, a) in rows.iter().zip(active.iter_mut()) {
            if !*a && row_violation(row, &u) > GENERATION_TOL {
                *a = true;
                added = true;
            }
        }
        if !added {
            return QpOutcome::Solved { u, iterations };
        }
    }
    solve_rows(members, &rows, n)
}

/// Most rounds of constraint generation before the whole problem is solved at once.
const GENERATION_ROUNDS: usize = 6;
/// A row left out of a round counts as violated above this (the solver's own accuracy is
/// ~1e-8 on the rows it has).
const GENERATION_TOL: f64 = 1e-9;

/// The interior-point solve of ‖u − û‖² subject to `rows`.
fn solve_rows(members: &[Member<'_>], rows: &[Row], n: usize) -> QpOutcome {
    let p = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), vec![2.0; n]);
    let q: Vec<f64> = members
        .iter()
        .flat_map(|m| [-2.0 * m.u_hat[0], -2.0 * m.u_hat[1]])
        .collect();
    let a = rows_to_csc(rows, n);
    let b: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let cones = [NonnegativeConeT(rows.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("static solver settings are valid");
    let mut solver = match DefaultSolver::new(&p, &q, &a, &b, &cones, settings) {
        Ok(s) => s,
        Err(e) => {
            return QpOutcome::Stopped {
                reason: format!("solver setup failed: {e:?}"),
            };
        }
    };
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = &solver.solution.x;
            QpOutcome::Solved {
                u: (0..members.len())
                    .map(|k| [x[2 * k], x[2 * k + 1]])
                    .collect(),
                iterations: solver.info.iterations,
            }
        }
        status => QpOutcome::Stopped {
            reason: format!("solver status {status:?}"),
        },
    }
}

fn rows_to_csc(rows: &[Row], n: usize) -> CscMatrix<f64> {
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for (r, (coeffs, _)) in rows.iter().enumerate() {
        for &(c, v) in coeffs {
            if v != 0.0 {
                cols[c].push((r, v));
            }
        }
    }
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for col in cols {
        for (r, v) in col {
            rowval.push(r);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows.len(), n, colptr, rowval, nzval)
}

/// Largest violation of A u ≤ b by `u` (0 when feasible).
pub fn max_violation(rows: &[Row], u: &[[f64; 2]]) -> f64 {
    rows.iter().map(|r| row_violation(r, u)).fold(0.0, f64::max)
}

/// How far `u` is beyond one row (negative inside).
fn row_violation((coeffs, b): &Row, u: &[[f64; 2]]) -> f64 {
    coeffs
        .iter()
        .map(|&(c, v)| v * u[c / 2][c % 2])
        .sum::<f64>()
        - b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn side_by_side_pair_keeps_contact_while_turning() {
        let np = RobotProfile::non_pilot();
        // Robot 1 left of robot 0, same heading; point 2 (left, hole) of 0 meets point 7 of 1.
        let members = [
            Member {
                pose: Pose::new(0.0, 0.0, 0.0),
                profile: &np,
                u_hat: [0.05, 1.0],
            },
            Member {
                pose: Pose::new(0.0, 0.05, 0.0),
                profile: &np,
                u_hat: [0.05, 1.0],
            },
        ];
        let pairs = [PairConstraint {
            i: 0,
            point_i: 2,
            j: 1,
            point_j: 7,
        }];
        let s = QpSettings::default();
        let out = solve_assembly(&members, &pairs, &s);
        let QpOutcome::Solved { u, .. } = &out else {
            panic!("{out:?}")
        };
        let rows = constraint_rows(&members, &pairs, &s);
        assert!(max_violation(&rows, u) < 1e-6);
        // Turning left, the outer (right, robot 0) member must go faster than the inner one.
        assert!(u[0][0] > u[1][0]);
    }

    #[test]
    fn constraint_generation_finds_the_optimum_of_every_row() {
        let np = RobotProfile::non_pilot();
        // Six robots side by side (each left of the previous), asked beyond their limits and to
        // turn, each a little differently: the pairs bind, and so do the polygons.
        let members: Vec<Member<'_>> = (0..6)
            .map(|k| Member {
                pose: Pose::new(0.0, 0.05 * k as f64, 0.0),
                profile: &np,
                u_hat: [0.2 - 0.01 * k as f64, 0.8 + 0.1 * k as f64],
            })
            .collect();
        let pairs: Vec<PairConstraint> = (0..5)
            .map(|k| PairConstraint {
                i: k,
                point_i: 2,
                j: k + 1,
                point_j: 7,
            })
            .collect();
        let s = QpSettings::default();
        let rows = constraint_rows(&members, &pairs, &s);
        let QpOutcome::Solved { u, .. } = solve_assembly(&members, &pairs, &s) else {
            panic!("generation failed")
        };
        let QpOutcome::Solved { u: whole, .. } = solve_rows(&members, &rows, 2 * members.len())
        else {
            panic!("the whole problem failed")
        };
        assert!(max_violation(&rows, &u) < 1e-6);
        for (a, b) in u.iter().zip(&whole) {
            assert!(
                (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6,
                "{u:?} vs {whole:?}"
            );
        }
    }
}
