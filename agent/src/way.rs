//! The way round assemblies: a shortest path on a grid, for a robot whose straight way to its
//! next point (a corridor's entry, a queue point, a goto goal) crosses an assembly.
//!
//! The docking law's own detour ([`crate::dock`]) steps beside the first body in the way, and
//! the dynamic window ([`crate::avoid`]) only looks a second ahead: both are local. Neither takes a
//! robot round a wall of coupled robots — a ring's side under construction is 0.85 m long at 64
//! robots — and a robot on the wrong side of one shuttled in place for minutes, every arc it
//! could drive bringing it no nearer its point. The way is planned round assemblies of three
//! or more only (they stand still or move slowly; free robots and pairs move out of the way and
//! are left to the window), A* over 2 cm cells with eight neighbours, and the robot steers at
//! the farthest point of the path it can see. A plan is kept for half a second, so a robot pays
//! for one A* every 50 ticks at most, and nothing while its straight way is clear.

use pathfinding::prelude::astar;
use puzzle_shared::Vec2;

/// A disc the way keeps its centre out of: an assembly's body grown by the mover's reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// The body's centre.
    pub centre: Vec2,
    /// The body's circumradius, the mover's reach and a margin, summed.
    pub radius: f64,
}

/// What the last plan said, kept across ticks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Via {
    /// The straight way was clear (or nothing was planned yet).
    #[default]
    Straight,
    /// Steer at this point of the planned path.
    Point([f64; 2]),
    /// No way round was found: head straight for the point, as without a plan.
    NoWay,
}

/// The way's memory: what was planned, to where, and how many ticks ago.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WayState {
    via: Via,
    to: [f64; 2],
    age: u32,
}

/// Grid cell, metres.
const CELL: f64 = 0.02;
/// Ticks a plan is kept before it is planned again.
const KEEP_TICKS: u32 = 50;
/// How far into a disc a line of sight may cut, metres ([`sight`]).
const SIGHT_SLACK: f64 = 0.005;
/// Nearer than this to the point it steers at, a robot has passed it and looks farther on.
const PASSED: f64 = 0.05;
/// Farther than this from the kept plan's end, the plan is for another point.
const SAME_POINT: f64 = 0.03;
/// The grid's largest side, cells: beyond it (16 m) no way is planned.
const MAX_SIDE: usize = 800;

/// The point to steer at on the way from `from` to `to` round `discs`: `to` itself while the
/// straight way is clear, else the farthest point of a shortest path round them that `from`
/// sees. A disc that holds `from` or `to` is shrunk to leave them out, so a robot beside an
/// assembly (or a point beside one) is never inside an obstacle.
pub fn next_point(state: &mut WayState, from: Vec2, to: Vec2, discs: &[Disc]) -> Vec2 {
    // Most ticks the straight way is clear: tested without building the shrunk list.
    if clear_of(
        from,
        to,
        discs.iter().filter_map(|d| leave_out(from, to, d)),
    ) {
        *state = WayState::default();
        return to;
    }
    let discs: Vec<Disc> = discs
        .iter()
        .filter_map(|d| leave_out(from, to, d))
        .collect();
    let same = (Vec2::from(state.to) - to).norm() < SAME_POINT && state.age < KEEP_TICKS;
    if same {
        match state.via {
            Via::Point(p) => {
                let p = Vec2::from(p);
                // Seen as it was chosen (with slack): a point right at the edge of sight would
                // otherwise come and go from tick to tick, and the robot with it.
                if (p - from).norm() > PASSED && clear(from, p, &sight(&discs)) {
                    state.age += 1;
                    return p;
                }
            }
            Via::NoWay => {
                state.age += 1;
                return to;
            }
            Via::Straight => {}
        }
    }
    let via = match plan(from, to, &discs) {
        Some(path) => Via::Point(farthest_seen(from, &path, &sight(&discs)).into()),
        None => Via::NoWay,
    };
    *state = WayState {
        via,
        to: to.into(),
        age: 0,
    };
    match via {
        Via::Point(p) => Vec2::from(p),
        _ => to,
    }
}

/// Disc `d` shrunk to leave `from` and `to` out (a disc that would hold either ends 1 mm short
/// of it), or `None` when nothing of it is left.
fn leave_out(from: Vec2, to: Vec2, d: &Disc) -> Option<Disc> {
    let radius = d
        .radius
        .min((from - d.centre).norm() - 1e-3)
        .min((to - d.centre).norm() - 1e-3);
    (radius > 0.0).then_some(Disc {
        centre: d.centre,
        radius,
    })
}

/// The discs less [`SIGHT_SLACK`], for what a robot sees: the path runs on cell centres just
/// outside the discs, and a line of sight along it would otherwise be cut off by the rounding
/// of the cells; the discs themselves carry `avoid_margin` and the mover's reach, more than that.
fn sight(discs: &[Disc]) -> Vec<Disc> {
    discs
        .iter()
        .map(|d| Disc {
            centre: d.centre,
            radius: d.radius - SIGHT_SLACK,
        })
        .collect()
}

/// Whether the segment from `a` to `b` keeps out of every disc.
pub fn clear(a: Vec2, b: Vec2, discs: &[Disc]) -> bool {
    clear_of(a, b, discs.iter().copied())
}

/// [`clear`] over discs as they come.
fn clear_of(a: Vec2, b: Vec2, discs: impl IntoIterator<Item = Disc>) -> bool {
    let seg = b - a;
    let len2 = seg.norm_squared();
    discs.into_iter().all(|d| {
        let t = if len2 > 0.0 {
            ((d.centre - a).dot(&seg) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (a + seg * t - d.centre).norm() >= d.radius
    })
}

/// The farthest point of `path` that `from` sees, or, when that is nearer than [`PASSED`] (a
/// robot grazing a disc's edge sees little of a path that hugs it), the first point of the
/// path at least that far on.
fn farthest_seen(from: Vec2, path: &[Vec2], discs: &[Disc]) -> Vec2 {
    let seen = path
        .iter()
        .rev()
        .find(|&&p| clear(from, p, discs))
        .copied()
        .unwrap_or(path[0]);
    if (seen - from).norm() >= PASSED {
        return seen;
    }
    path.iter()
        .find(|&&p| (p - from).norm() >= PASSED)
        .copied()
        .unwrap_or(path[path.len() - 1])
}

/// The cells of a grid over the discs and both ends, free or not.
struct Grid {
    origin: Vec2,
    nx: usize,
    ny: usize,
    blocked: Vec<bool>,
}

impl Grid {
    fn new(from: Vec2, to: Vec2, discs: &[Disc]) -> Option<Self> {
        let (mut lo, mut hi) = (from.inf(&to), from.sup(&to));
        for d in discs {
            let r = Vec2::new(d.radius, d.radius);
            lo = lo.inf(&(d.centre - r));
            hi = hi.sup(&(d.centre + r));
        }
        let pad = Vec2::new(3.0 * CELL, 3.0 * CELL);
        let origin = lo - pad;
        let span = hi + pad - origin;
        let nx = (span.x / CELL).ceil() as usize + 1;
        let ny = (span.y / CELL).ceil() as usize + 1;
        if nx > MAX_SIDE || ny > MAX_SIDE {
            return None;
        }
        let mut grid = Self {
            origin,
            nx,
            ny,
            blocked: vec![false; nx * ny],
        };
        for d in discs {
            grid.block(d);
        }
        Some(grid)
    }

    /// Marks every cell whose centre lies inside `d`.
    fn block(&mut self, d: &Disc) {
        let (i0, j0) = self.cell(d.centre - Vec2::new(d.radius, d.radius));
        let (i1, j1) = self.cell(d.centre + Vec2::new(d.radius, d.radius));
        for j in j0.max(0)..=j1.min(self.ny as i32 - 1) {
            for i in i0.max(0)..=i1.min(self.nx as i32 - 1) {
                if (self.centre((i, j)) - d.centre).norm() < d.radius {
                    self.blocked[j as usize * self.nx + i as usize] = true;
                }
            }
        }
    }

    fn cell(&self, p: Vec2) -> (i32, i32) {
        let q = (p - self.origin) / CELL;
        (q.x.round() as i32, q.y.round() as i32)
    }

    fn centre(&self, (i, j): (i32, i32)) -> Vec2 {
        self.origin + Vec2::new(i as f64, j as f64) * CELL
    }

    fn free(&self, (i, j): (i32, i32)) -> bool {
        i >= 0
            && j >= 0
            && (i as usize) < self.nx
            && (j as usize) < self.ny
            && !self.blocked[j as usize * self.nx + i as usize]
    }

    /// Free neighbours of a cell with their costs (10 straight, 14 diagonal); a diagonal step
    /// needs both cells it passes between free, so the path never cuts a blocked corner.
    fn successors(&self, (i, j): (i32, i32)) -> Vec<((i32, i32), u32)> {
        let mut out = Vec::with_capacity(8);
        for (di, dj) in [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let n = (i + di, j + dj);
            if !self.free(n) {
                continue;
            }
            if di != 0 && dj != 0 {
                if !self.free((i + di, j)) || !self.free((i, j + dj)) {
                    continue;
                }
                out.push((n, 14));
            } else {
                out.push((n, 10));
            }
        }
        out
    }
}

/// A shortest path from `from` to `to` round the discs (cell centres between the two ends), or
/// `None` when there is none within the grid.
pub fn plan(from: Vec2, to: Vec2, discs: &[Disc]) -> Option<Vec<Vec2>> {
    let mut grid = Grid::new(from, to, discs)?;
    let start = grid.cell(from);
    let goal = grid.cell(to);
    for c in [start, goal] {
        grid.blocked[c.1 as usize * grid.nx + c.0 as usize] = false;
    }
    let octile = |&(i, j): &(i32, i32)| {
        let (dx, dy) = ((i - goal.0).unsigned_abs(), (j - goal.1).unsigned_abs());
        10 * dx.max(dy) + 4 * dx.min(dy)
    };
    let (cells, _) = astar(&start, |&c| grid.successors(c), octile, |&c| c == goal)?;
    let mut path: Vec<Vec2> = cells.iter().map(|&c| grid.centre(c)).collect();
    path[0] = from;
    if let Some(last) = path.last_mut() {
        *last = to;
    }
    Some(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall of discs along x = 0 from y = −0.4 to 0.4 (pitch 5 cm, radius 8 cm).
    fn wall() -> Vec<Disc> {
        (-8..=8)
            .map(|k| Disc {
                centre: Vec2::new(0.0, 0.05 * k as f64),
                radius: 0.08,
            })
            .collect()
    }

    #[test]
    fn a_clear_straight_way_is_taken_as_it_is() {
        let mut s = WayState::default();
        let to = Vec2::new(-0.5, 0.6);
        assert_eq!(next_point(&mut s, Vec2::new(0.5, 0.6), to, &wall()), to);
        assert_eq!(s, WayState::default());
    }

    #[test]
    fn the_way_round_a_wall_goes_past_one_of_its_ends_and_keeps_out_of_every_disc() {
        let (from, to) = (Vec2::new(0.2, 0.1), Vec2::new(-0.2, 0.0));
        let path = plan(from, to, &wall()).expect("a way round the wall");
        let top = path.iter().map(|p| p.y).fold(f64::MIN, f64::max);
        let bottom = path.iter().map(|p| p.y).fold(f64::MAX, f64::min);
        assert!(
            top >= 0.48 - 1e-9 || bottom <= -0.48 + 1e-9,
            "the path passes an end of the wall: y from {bottom} to {top}"
        );
        for p in &path[1..path.len() - 1] {
            for d in wall() {
                assert!((p - d.centre).norm() >= d.radius, "{p:?} inside {d:?}");
            }
        }
        let mut s = WayState::default();
        let via = next_point(&mut s, from, to, &wall());
        assert!(
            via != to && clear(from, via, &sight(&wall())),
            "steers at a seen point {via:?}"
        );
        assert!(
            via.x > 0.0,
            "the first point seen is on the robot's own side: {via:?}"
        );
    }

    #[test]
    fn a_kept_plan_is_reused_and_a_moved_point_is_planned_anew() {
        let (from, to) = (Vec2::new(0.2, 0.1), Vec2::new(-0.2, 0.0));
        let mut s = WayState::default();
        let first = next_point(&mut s, from, to, &wall());
        assert_eq!(next_point(&mut s, from, to, &wall()), first);
        assert_eq!(s.age, 1);
        let elsewhere = Vec2::new(-0.2, -0.3);
        next_point(&mut s, from, elsewhere, &wall());
        assert_eq!(s.age, 0, "another point, another plan");
    }

    #[test]
    fn a_point_walled_in_gives_no_way_and_the_robot_heads_straight_for_it() {
        // A closed ring of discs round the origin; the point is inside, the robot outside.
        let ring: Vec<Disc> = (0..40)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 40.0;
                Disc {
                    centre: Vec2::new(0.3 * a.cos(), 0.3 * a.sin()),
                    radius: 0.06,
                }
            })
            .collect();
        let (from, to) = (Vec2::new(0.6, 0.0), Vec2::new(0.0, 0.0));
        assert!(plan(from, to, &ring).is_none());
        let mut s = WayState::default();
        assert_eq!(next_point(&mut s, from, to, &ring), to);
        assert_eq!(s.via, Via::NoWay);
    }

    #[test]
    fn a_robot_beside_the_wall_is_not_inside_it() {
        // 4 cm from the wall's line, inside the nearest discs' reach: those shrink to leave it out.
        let (from, to) = (Vec2::new(0.04, 0.0), Vec2::new(-0.3, 0.0));
        let shrunk: Vec<Disc> = wall()
            .iter()
            .filter_map(|d| leave_out(from, to, d))
            .collect();
        let path = plan(from, to, &shrunk).expect("a way out");
        let ends = path.iter().map(|p| p.y.abs()).fold(0.0, f64::max);
        assert!(
            ends >= 0.4 + 0.08 - 1e-9,
            "round an end of the wall, not through it: {path:?}"
        );
        let mut s = WayState::default();
        let via = next_point(&mut s, from, to, &wall());
        assert!(
            matches!(s.via, Via::Point(_)) && via.x > from.x,
            "away from the wall: {via:?}"
        );
    }
}
