//! Exact minimum-cost assignment for a dense square cost matrix (the Hungarian step of Alg. 2).
//!
//! Shortest augmenting paths with dual variables, as in the Hungarian method in Jonker and
//! Volgenant's form, but over a sparse subset of the matrix: each row's few columns of least
//! reduced cost under column prices from an ε-scaling auction (Bertsekas), which are close to
//! the optimal duals, so few entries are needed. Once every row is assigned, every entry of the
//! whole matrix is checked against the duals; a row with an entry of negative reduced cost gets
//! those columns added, its dual lowered until it is feasible again, and is assigned anew. The
//! loop ends when the duals are feasible for the whole matrix, and then the assignment is
//! optimal for it (LP duality: a feasible dual and an assignment on tight entries only), not
//! only for the subset.
//!
//! Why not a dense solver: on the plan's costs (a compact goal, robots spread over a square six
//! times wider) every robot competes for the goal's edge slots, so a shortest-path search from
//! zero duals visits most rows, each scanning a whole row, and the solve grows like N³ (`lsap`,
//! and the `lapjv` crate's column reduction and augmenting row reduction fare no better on these
//! costs). The auction's first bids scan whole rows too; its later, finer phases bid from a few
//! candidates per row ([`Bids`]), and the searches scan a row's few candidates instead of N
//! entries.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Columns of least reduced cost kept per row at the start (more are added where the check
/// finds them missing).
const CANDIDATES: usize = 16;

/// At most this many missing columns are added to a row per check (those of least reduced
/// cost): a row whose dual was far off gets its nearest columns first, not the whole row.
const ADDED_PER_CHECK: usize = 8;

/// No row or column.
const NONE: usize = usize::MAX;

/// `col_of[row]` of a minimum-cost assignment of the `n × n` row-major matrix `cost`, whose
/// entries must be finite.
pub fn solve(n: usize, cost: &[f64]) -> Vec<usize> {
    solve_with(n, cost, CANDIDATES, true).0
}

/// [`solve`] starting from `candidates` columns per row, under the auction's prices or (for
/// tests of the check) none; also returns how many times the whole matrix was checked.
fn solve_with(n: usize, cost: &[f64], candidates: usize, auction: bool) -> (Vec<usize>, usize) {
    assert_eq!(cost.len(), n * n, "a square cost matrix");
    if n == 0 {
        return (Vec::new(), 0);
    }
    let prices = if auction {
        auction_prices(n, cost)
    } else {
        vec![0.0; n]
    };
    let mut s = Solver::new(n, cost, candidates, &prices);
    let mut checks = 1;
    loop {
        for i in 0..n {
            if s.col_of[i] == NONE {
                s.augment(i);
            }
        }
        if !s.repair() {
            return (s.col_of, checks);
        }
        checks += 1;
    }
}

/// A heap entry: a column's tentative distance, free columns first among equal distances.
#[derive(PartialEq)]
struct Entry {
    dist: f64,
    assigned: bool,
    col: usize,
}

impl Eq for Entry {}

impl Ord for Entry {
    /// Reversed, so that `BinaryHeap` (a max-heap) pops the nearest column first.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .dist
            .total_cmp(&self.dist)
            .then(other.assigned.cmp(&self.assigned))
            .then(other.col.cmp(&self.col))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

struct Solver<'a> {
    n: usize,
    cost: &'a [f64],
    /// `edges[i]`: the columns row `i` may take (each once).
    edges: Vec<Vec<usize>>,
    /// Dual variables: `cost[i][j] − u[i] − v[j] ≥ 0` on every edge, `= 0` where assigned.
    u: Vec<f64>,
    v: Vec<f64>,
    col_of: Vec<usize>,
    row_of: Vec<usize>,
    // Scratch of one shortest-path search, reset through `touched`.
    dist: Vec<f64>,
    pred: Vec<usize>,
    done: Vec<bool>,
    touched: Vec<usize>,
    heap: BinaryHeap<Entry>,
}

impl<'a> Solver<'a> {
    /// Column duals `v`: the negated `prices`, then for each row the `candidates` columns of
    /// least `cost − v`, and column `i` besides so the edges always hold a perfect matching (an
    /// augmenting path then exists from every free row); `u[i]`, the least `cost − v` of row
    /// `i`, is among them, so the duals start feasible for the whole matrix.
    fn new(n: usize, cost: &'a [f64], candidates: usize, prices: &[f64]) -> Self {
        let v: Vec<f64> = prices.iter().map(|q| -q).collect();
        let k = candidates.clamp(1, n);
        let mut scratch: Vec<(f64, usize)> = Vec::with_capacity(n);
        let mut edges = Vec::with_capacity(n);
        let mut u = Vec::with_capacity(n);
        for (i, row) in cost.chunks_exact(n).enumerate() {
            scratch.clear();
            scratch.extend(
                row.iter()
                    .zip(&v)
                    .enumerate()
                    .map(|(j, (c, vj))| (c - vj, j)),
            );
            if k < n {
                scratch.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
            }
            let mut e: Vec<usize> = scratch[..k].iter().map(|&(_, j)| j).collect();
            if !e.contains(&i) {
                e.push(i);
            }
            e.sort_unstable();
            u.push(
                e.iter()
                    .map(|&j| row[j] - v[j])
                    .fold(f64::INFINITY, f64::min),
            );
            edges.push(e);
        }
        Self {
            n,
            cost,
            edges,
            u,
            v,
            col_of: vec![NONE; n],
            row_of: vec![NONE; n],
            dist: vec![f64::INFINITY; n],
            pred: vec![NONE; n],
            done: vec![false; n],
            touched: Vec::new(),
            heap: BinaryHeap::new(),
        }
    }

    fn reduced(&self, i: usize, j: usize) -> f64 {
        self.cost[i * self.n + j] - self.u[i] - self.v[j]
    }

    /// Assigns the free row `i0` along a shortest augmenting path (Dijkstra over reduced
    /// costs), and updates the duals so that every edge stays feasible and the path's edges
    /// tight (the update of the shortest-augmenting-path Hungarian method).
    fn augment(&mut self, i0: usize) {
        let mut rows = vec![i0];
        let (mut i, mut base) = (i0, 0.0);
        let (sink, length) = loop {
            for &j in &self.edges[i] {
                let d = base + self.reduced(i, j);
                if !self.done[j] && d < self.dist[j] {
                    if self.dist[j] == f64::INFINITY {
                        self.touched.push(j);
                    }
                    self.dist[j] = d;
                    self.pred[j] = i;
                    let assigned = self.row_of[j] != NONE;
                    self.heap.push(Entry {
                        dist: d,
                        assigned,
                        col: j,
                    });
                }
            }
            let j = loop {
                let e = self
                    .heap
                    .pop()
                    .expect("the edges hold a perfect matching, so a path exists");
                if !self.done[e.col] && e.dist == self.dist[e.col] {
                    break e.col;
                }
            };
            self.done[j] = true;
            if self.row_of[j] == NONE {
                break (j, self.dist[j]);
            }
            i = self.row_of[j];
            base = self.dist[j];
            rows.push(i);
        };
        self.u[i0] += length;
        for &r in &rows[1..] {
            self.u[r] += length - self.dist[self.col_of[r]];
        }
        for &j in &self.touched {
            if self.done[j] {
                self.v[j] -= length - self.dist[j];
            }
        }
        let mut j = sink;
        loop {
            let r = self.pred[j];
            self.row_of[j] = r;
            std::mem::swap(&mut self.col_of[r], &mut j);
            if r == i0 {
                break;
            }
        }
        for &j in &self.touched {
            self.dist[j] = f64::INFINITY;
            self.done[j] = false;
        }
        self.touched.clear();
        self.heap.clear();
    }

    /// Checks every entry of the matrix against the duals. Each row with an entry of negative
    /// reduced cost (beyond rounding) gets those columns as edges, its dual lowered to its least
    /// reduced cost over the whole row (feasible again), and loses its column. Returns whether
    /// any row changed.
    fn repair(&mut self) -> bool {
        let n = self.n;
        let mut changed = false;
        for i in 0..n {
            let row = &self.cost[i * n..(i + 1) * n];
            let ui = self.u[i];
            let mut least = f64::INFINITY;
            let mut missing = Vec::new();
            for (j, (&c, &vj)) in row.iter().zip(&self.v).enumerate() {
                let r = c - vj;
                least = least.min(r);
                if r - ui < -1e-12 * (c.abs() + vj.abs() + ui.abs()) {
                    missing.push((r, j));
                }
            }
            let keep = ADDED_PER_CHECK;
            if missing.len() > keep {
                missing.select_nth_unstable_by(keep - 1, |a, b| a.0.total_cmp(&b.0));
                missing.truncate(keep);
            }
            let mut missing: Vec<usize> = missing.into_iter().map(|(_, j)| j).collect();
            missing.retain(|j| self.edges[i].binary_search(j).is_err());
            if missing.is_empty() {
                continue;
            }
            changed = true;
            let e = &mut self.edges[i];
            e.extend(missing);
            e.sort_unstable();
            self.u[i] = least;
            let j = std::mem::replace(&mut self.col_of[i], NONE);
            self.row_of[j] = NONE;
        }
        changed
    }
}

/// Object prices of a forward auction with ε-scaling (persons: rows, objects: columns), whose
/// negatives are close to the optimal column duals. Only a starting point: the shortest paths
/// and the check make the result exact whatever the prices, so the auction reads the costs
/// rounded to `f32` (half the memory a bid streams through; the prices stay `f64`).
fn auction_prices(n: usize, cost: &[f64]) -> Vec<f64> {
    let scale = typical_spread(cost);
    let cost: Vec<f32> = cost
        .iter()
        .map(|&c| (c as f32).clamp(-f32::MAX, f32::MAX))
        .collect();
    let mut q = vec![0.0; n];
    let mut owner = vec![NONE; n];
    let mut free = Vec::with_capacity(n);
    let mut bids = Bids::new(n);
    for phase in 0..=EPS_STEPS {
        let eps = scale * 0.1f64.powi(phase);
        owner.fill(NONE);
        free.extend((0..n).rev());
        while let Some(i) = free.pop() {
            let row = &cost[i * n..(i + 1) * n];
            let (j, best, second) = if phase < DENSE_PHASES {
                best_two(row, &q)
            } else {
                bids.two_least(i, row, &q)
            };
            q[j] += second - best + eps;
            let prev = std::mem::replace(&mut owner[j], i);
            if prev != NONE {
                free.push(prev);
            }
        }
    }
    q
}

/// The auction's ε runs from the typical cost spread down by ten this many times.
const EPS_STEPS: i32 = 5;

/// While ε is coarse, a bid moves prices by more than a row's candidates are apart, so the
/// candidates of [`Bids`] would be scanned anew at almost every bid: the first phases scan
/// whole rows.
const DENSE_PHASES: i32 = 3;

/// Columns kept per row for the auction's bids.
const BID_CANDIDATES: usize = 16;

/// Each row's columns of least `cost + q` when the row was last scanned whole, and the least
/// value of the others then. Prices only rise in a forward auction, so a column left out stays
/// at or above that bound: while a row's two least candidates are within it, they are the two
/// least of the whole row, and a bid reads `BID_CANDIDATES` entries instead of N.
struct Bids {
    k: usize,
    cols: Vec<Vec<usize>>,
    bound: Vec<f64>,
    scratch: Vec<(f64, usize)>,
}

impl Bids {
    fn new(n: usize) -> Self {
        Self {
            k: BID_CANDIDATES.min(n),
            cols: vec![Vec::new(); n],
            bound: vec![f64::NEG_INFINITY; n],
            scratch: Vec::with_capacity(BID_CANDIDATES + 1),
        }
    }

    /// The column of least `row[j] + q[j]` for row `i`, that value and the second least (the
    /// first itself when the row has one entry), as a scan of the whole row finds them (up to
    /// which of equal values is taken).
    fn two_least(&mut self, i: usize, row: &[f32], q: &[f64]) -> (usize, f64, f64) {
        let least = |cols: &[usize]| {
            let (mut j, mut best, mut second) = (NONE, f64::INFINITY, f64::INFINITY);
            for &c in cols {
                let a = f64::from(row[c]) + q[c];
                if a < best {
                    (second, best, j) = (best, a, c);
                } else if a < second {
                    second = a;
                }
            }
            (j, best, if second.is_finite() { second } else { best })
        };
        let found = least(&self.cols[i]);
        if found.0 != NONE && found.2 <= self.bound[i] {
            return found;
        }
        // The k + 1 least values in ascending order, by insertion: after the first few entries
        // of a row, few are below the k + 1-th least so far. With k = N the bound stays ∞.
        let k = self.k;
        let top = &mut self.scratch;
        top.clear();
        top.resize(k + 1, (f64::INFINITY, NONE));
        for (j, (c, p)) in row.iter().zip(q).enumerate() {
            let a = f64::from(*c) + p;
            if a < top[k].0 {
                let at = top.partition_point(|e| e.0 <= a);
                top.pop();
                top.insert(at, (a, j));
            }
        }
        self.bound[i] = top[k].0;
        self.cols[i].clear();
        self.cols[i].extend(top[..k].iter().map(|&(_, j)| j));
        least(&self.cols[i])
    }
}

/// The median minus the least of a sample of the entries: the scale of the cost differences
/// the auction resolves (a few very large entries, such as the plan's penalties for a robot of
/// the wrong kind, do not move it).
fn typical_spread(cost: &[f64]) -> f64 {
    let picks = cost.len().min(4096) as u64;
    // Pseudo-random entries (a multiplicative hash of 0, 1, …), so no row or column dominates.
    let mut sample: Vec<f64> = (0..picks)
        .map(|k| cost[(k.wrapping_mul(0x9E37_79B9_7F4A_7C15) % cost.len() as u64) as usize])
        .collect();
    let mid = sample.len() / 2;
    let (low, median, _) = sample.select_nth_unstable_by(mid, f64::total_cmp);
    let least = low.iter().copied().fold(*median, f64::min);
    let spread = *median - least;
    if spread > 0.0 { spread } else { 1.0 }
}

/// The column of least `row[j] + q[j]`, that value and the second least (the first itself when
/// the row has one entry). The two least are kept per lane of eight without branches, so the
/// scan vectorises; the column is found in a second pass.
fn best_two(row: &[f32], q: &[f64]) -> (usize, f64, f64) {
    const LANES: usize = 8;
    let mut b1 = [f64::INFINITY; LANES];
    let mut b2 = [f64::INFINITY; LANES];
    let (rc, rt) = row.split_at(row.len() - row.len() % LANES);
    let (qc, qt) = q.split_at(rc.len());
    for (r, p) in rc.chunks_exact(LANES).zip(qc.chunks_exact(LANES)) {
        for l in 0..LANES {
            let a = f64::from(r[l]) + p[l];
            let hi = if a > b1[l] { a } else { b1[l] };
            b2[l] = if hi < b2[l] { hi } else { b2[l] };
            b1[l] = if a < b1[l] { a } else { b1[l] };
        }
    }
    let (mut best, mut second) = (f64::INFINITY, f64::INFINITY);
    let tail = rt.iter().zip(qt).map(|(r, p)| f64::from(*r) + p);
    for a in b1.into_iter().chain(b2).chain(tail) {
        if a < best {
            second = best;
            best = a;
        } else if a < second {
            second = a;
        }
    }
    let j = row
        .iter()
        .zip(q)
        .position(|(r, p)| f64::from(*r) + p == best)
        .expect("the least value is in the row");
    (j, best, if second.is_finite() { second } else { best })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The least total over every permutation (Heap's algorithm), for small `n`.
    fn brute_force(n: usize, cost: &[f64]) -> f64 {
        fn heap(k: usize, p: &mut Vec<usize>, cost: &[f64], best: &mut f64) {
            if k <= 1 {
                let n = p.len();
                *best = best.min((0..n).map(|r| cost[r * n + p[r]]).sum());
                return;
            }
            for i in 0..k {
                heap(k - 1, p, cost, best);
                let j = if k.is_multiple_of(2) { i } else { 0 };
                p.swap(j, k - 1);
            }
        }
        let mut best = f64::INFINITY;
        heap(n, &mut (0..n).collect(), cost, &mut best);
        best
    }

    fn total(n: usize, cost: &[f64], col_of: &[usize]) -> f64 {
        let mut seen = vec![false; n];
        for &c in col_of {
            assert!(
                !std::mem::replace(&mut seen[c], true),
                "{col_of:?} repeats a column"
            );
        }
        (0..n).map(|r| cost[r * n + col_of[r]]).sum()
    }

    #[test]
    fn a_matrix_whose_cheap_entries_are_not_the_optimum() {
        // Every row's least entry is in column 0; the optimum must spread the rows out.
        let cost = [1.0, 5.0, 9.0, 1.0, 2.0, 8.0, 1.0, 7.0, 3.0];
        assert_eq!(solve(3, &cost), vec![0, 1, 2]);
        // Without prices and with one candidate per row (its least entry, column 0) and the
        // diagonal, the only assignment in reach costs 19; the check against every entry must
        // add the missing columns to reach the optimum, 5.
        let cost = [1.0, 2.0, 3.0, 1.0, 9.0, 2.0, 1.0, 3.0, 9.0];
        let (col_of, checks) = solve_with(3, &cost, 1, false);
        assert_eq!(col_of, vec![1, 2, 0]);
        assert!(checks > 1, "solved without a repair: {checks} check");
    }

    #[test]
    fn one_candidate_per_row_is_repaired_to_the_optimum() {
        // With one candidate (and the diagonal) per row the first solve is rarely optimal:
        // the check against every entry must add what is missing.
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        for n in 1..=7 {
            for _ in 0..40 {
                let cost: Vec<f64> = (0..n * n).map(|_| (next() * 10.0).floor()).collect();
                let best = brute_force(n, &cost);
                for auction in [true, false] {
                    let (col_of, _) = solve_with(n, &cost, 1, auction);
                    assert_eq!(total(n, &cost, &col_of), best, "{cost:?}");
                }
            }
        }
    }

    /// A seeded generator of uniform numbers in [0, 1).
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The plan's kind of costs: squared distances from a compact grid of `n` slots to `n`
    /// robots spread over a square six times wider, some with the plan's penalty for a robot of
    /// the wrong kind, and ties (two robots on the same spot) besides.
    fn plan_like(n: usize, next: &mut impl FnMut() -> f64) -> Vec<f64> {
        let side = (n as f64).sqrt().ceil() as usize;
        let slots: Vec<[f64; 2]> = (0..n)
            .map(|s| [(s % side) as f64 * 0.05, (s / side) as f64 * 0.05])
            .collect();
        let spread = 6.0 * 0.05 * side as f64;
        let mut robots: Vec<[f64; 2]> = (0..n)
            .map(|_| [spread * (next() - 0.5), spread * (next() - 0.5)])
            .collect();
        if n > 2 {
            robots[1] = robots[0];
        }
        let mut cost = Vec::with_capacity(n * n);
        for (s, g) in slots.iter().enumerate() {
            for (r, p) in robots.iter().enumerate() {
                let d = (g[0] - p[0]).powi(2) + (g[1] - p[1]).powi(2);
                let penalty = if (s % 5 == 0) == (r % 5 == 0) {
                    0.0
                } else {
                    1e6
                };
                cost.push(d + penalty);
            }
        }
        cost
    }

    #[test]
    fn plan_like_costs_against_brute_force_and_lsap() {
        let mut next = uniform(0x9e37_79b9_7f4a_7c15);
        for n in 1..=7 {
            for _ in 0..20 {
                let cost = plan_like(n, &mut next);
                let best = brute_force(n, &cost);
                let got = total(n, &cost, &solve(n, &cost));
                assert!(
                    (got - best).abs() <= 1e-9 * best.max(1.0),
                    "{got} vs {best}"
                );
            }
        }
        // Beyond brute force: the same optimum as an independent dense solver.
        for n in [16, 50, 100, 200] {
            for _ in 0..3 {
                let cost = plan_like(n, &mut next);
                let (rows, cols) = lsap::solve(n, n, &cost, false).expect("a finite matrix");
                let best: f64 = rows.iter().zip(&cols).map(|(&r, &c)| cost[r * n + c]).sum();
                let got = total(n, &cost, &solve(n, &cost));
                assert!(
                    (got - best).abs() <= 1e-9 * best,
                    "n = {n}: {got} vs lsap {best}"
                );
            }
        }
    }

    #[test]
    fn a_bid_from_candidates_is_the_bid_from_the_whole_row() {
        // Random rows, prices that only rise (some by a lot, so candidates run out): the two
        // least values found from the candidates are those of a full scan.
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        let n = 200;
        let cost: Vec<f32> = (0..n * n).map(|_| (next() * 100.0) as f32).collect();
        let mut q = vec![0.0; n];
        let mut bids = Bids::new(n);
        for round in 0..5000 {
            let i = round % n;
            let row = &cost[i * n..(i + 1) * n];
            let (j, best, second) = bids.two_least(i, row, &q);
            let mut all: Vec<f64> = row.iter().zip(&q).map(|(c, p)| f64::from(*c) + p).collect();
            assert_eq!(f64::from(row[j]) + q[j], best);
            all.sort_by(f64::total_cmp);
            assert_eq!((best, second), (all[0], all[1]), "round {round}");
            q[j] += second - best + if next() < 0.1 { 30.0 } else { 0.01 };
        }
    }
}
