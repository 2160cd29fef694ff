//! A build order that never walls a slot in, planned by disassembly.
//!
//! A unicycle reaches its goal pose only along its own heading axis, driving forward (coming
//! from behind the slot) or in reverse (coming from in front). On the way its body must neither
//! cross a body already placed nor slide flush past one where a knob would meet a hole: the
//! coupling would catch there, short of the slot. So whether a slot can still be filled depends
//! on which slots are already present, and a careless order walls a slot in (a robot between two
//! placed neighbours of its own row can never arrive).
//!
//! The planner works backwards (assembly by disassembly): from the full goal it repeatedly takes
//! out a slot that can leave along one of its two lanes without crossing or catching on a slot
//! still present, and whose removal leaves the rest connected to the root through touching
//! neighbours. Reversed, that is a build order in which every slot, when its turn comes, has a
//! free lane and a placed neighbour to dock to. Slots are taken out farthest from the root
//! first, so the goal grows outward from the root and many slots are ready at once.
//!
//! From the order follow the only constraints a parallel schedule must keep: slot `t` goes
//! before slot `s` when `s`'s body obstructs `t`'s lane (and every slot after its parent). Any
//! schedule that places a slot only after its predecessors builds the whole goal, whatever the
//! order in which ready slots happen to finish (a slot's lane is only ever obstructed by slots
//! that come after it).
//!
//! This is a departure from Alg. 2, which sorts the goal's MST edges by length (every edge of a
//! lattice ties) and checks no reachability at all.

use puzzle_shared::geometry::{BodyGeometry, penetration};
use puzzle_shared::{Goal, Pose, Vec2};
use serde::Serialize;

/// How lanes are swept. Distances in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneParams {
    /// Sampling step along a lane (0.003: finer than the catch window below, so none is skipped).
    pub step: f64,
    /// How far a lane runs past the last slot it could meet: the room a robot needs to line up
    /// on the docking axis before it enters (0.2).
    pub room: f64,
    /// Overlap that counts as crossing a body (2e-4).
    pub penetration_tol: f64,
    /// From this distance before the slot on (0.011), no knob may come within `catch_radius` of
    /// a hole, as the docking law checks its corridors.
    pub catch_free_from: f64,
    /// How near a knob may come to a hole along a lane before it counts as catching (0.006).
    pub catch_radius: f64,
}

impl Default for LaneParams {
    fn default() -> Self {
        Self {
            step: 0.003,
            room: 0.2,
            penetration_tol: 2e-4,
            catch_free_from: 0.011,
            catch_radius: 0.006,
        }
    }
}

/// A buildable order for a goal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BuildOrder {
    /// Slots in build order; the root first.
    pub order: Vec<usize>,
    /// `parent[s]`: the placed neighbour slot `s` docks to (the root: itself).
    pub parent: Vec<usize>,
    /// `approach[s]`: +1 when the planned lane arrives driving forward, −1 in reverse.
    pub approach: Vec<f64>,
    /// `after[s]`: the slots that must be placed before `s` starts (its parent among them).
    pub after: Vec<Vec<usize>>,
    /// `layer[s]`: 0 for the root, else one more than the deepest slot in `after[s]`: with
    /// every ready slot docking at once, the goal takes `max(layer)` rounds.
    pub layer: Vec<usize>,
    /// `lanes[s][k]`: the slots that obstruct slot `s`'s lane arriving forward (k = 0) or in
    /// reverse (k = 1).
    #[serde(skip)]
    pub lanes: Vec<[Vec<usize>; 2]>,
    /// `unit[s]`: the other slot of the two-slot unit `s` arrives with, if any (a pilot's slot
    /// and its helper's, see [`build_order_with_pilots`]). In `order` the unit's slot that docks
    /// to the placed part comes first and its `parent` is placed; the other's parent is the
    /// first, and its `after` is empty (that pair is made wherever the pilot stands).
    pub unit: Vec<Option<usize>>,
}

/// Why no order could be found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OrderError {
    /// Disassembly got stuck: no slot left can leave along its lane without crossing or catching
    /// on another, or without cutting the rest off from the root.
    #[error(
        "the goal cannot be built one robot at a time: slots {remaining:?} are left, and none of \
         them can leave along its heading axis without crossing or catching on another, or \
         without cutting the rest off from the root slot {root}"
    )]
    Walled {
        /// The slots still present when no more could be taken out.
        remaining: Vec<usize>,
        /// The root slot the order was to grow from.
        root: usize,
    },
    /// The root slot asked for is out of range.
    #[error("root slot {root} is not a slot of a goal of {slots}")]
    BadRoot {
        /// The root slot asked for.
        root: usize,
        /// How many slots the goal has.
        slots: usize,
    },
}

/// The slots that touch, by goal contact: `adjacent[s]` in ascending order.
pub fn adjacency(goal: &Goal, body: &BodyGeometry) -> Vec<Vec<usize>> {
    let mut adj = vec![Vec::new(); goal.len()];
    for c in goal.all_contacts(body) {
        if !adj[c.a].contains(&c.b) {
            adj[c.a].push(c.b);
            adj[c.b].push(c.a);
        }
    }
    for a in &mut adj {
        a.sort_unstable();
    }
    adj
}

/// Whether a body at `other` obstructs the lane of slot pose `slot` in direction `dir` (+1:
/// the robot arrives driving forward, so the lane lies behind the slot), swept out to `reach`.
pub fn obstructs(
    body: &BodyGeometry,
    slot: &Pose,
    dir: f64,
    reach: f64,
    other: &Pose,
    params: &LaneParams,
) -> bool {
    Lane::new(body, slot, dir, reach, params)
        .obstructed_by(&Placed::new(body, other), &mut Scratch::default())
}

/// A body at a pose, in the world: its outline, and its connection points' positions and
/// normals.
struct Placed {
    pose: Pose,
    outline: Vec<Vec2>,
    points: Vec<(Vec2, Vec2)>,
}

impl Placed {
    fn new(body: &BodyGeometry, pose: &Pose) -> Self {
        Self {
            pose: *pose,
            outline: body.outline_world(pose),
            points: body
                .points
                .iter()
                .map(|c| (pose.transform_point(c.offset()), pose.rotate(c.normal())))
                .collect(),
        }
    }
}

/// The products `c·x`, `s·y`, `s·x`, `c·y` of a body-frame point with the cosine and sine of a
/// heading: [`Pose::transform_point`] of the point is then `(x₀ + c·x − s·y, y₀ + s·x + c·y)`,
/// the same sums in the same order, so the same bits, without a sine and cosine per point.
fn rotated_terms(p: Vec2, (s, c): (f64, f64)) -> [f64; 4] {
    [c * p.x, s * p.y, s * p.x, c * p.y]
}

/// [`rotated_terms`] moved to `(x, y)`.
fn moved(t: &[f64; 4], x: f64, y: f64) -> Vec2 {
    Vec2::new(x + t[0] - t[1], y + t[2] + t[3])
}

/// Buffers [`Lane::obstructed_by`] reuses from one call to the next.
#[derive(Default)]
struct Scratch {
    samples: Vec<f64>,
    outline: Vec<Vec2>,
}

/// One slot's lane in one direction, swept out to `reach`: a body in it at every `params.step`
/// from the slot.
struct Lane<'a> {
    body: &'a BodyGeometry,
    params: &'a LaneParams,
    slot: Pose,
    /// Unit vector from the slot along the lane.
    back: Vec2,
    reach: f64,
    /// How far from the lane a body can still meet one in it (twice the circumradius, and the
    /// catch radius).
    r2: f64,
    /// Bodies whose centres are farther apart than twice the circumradius cannot overlap, nor
    /// can connection points meet on centres farther apart than twice the farthest point's
    /// radius and the catch radius.
    cross_within: f64,
    catch_within: f64,
    /// The lane body's outline and connection points at the slot's heading ([`rotated_terms`]),
    /// and the points' world normals.
    outline: Vec<[f64; 4]>,
    points: Vec<([f64; 4], Vec2)>,
}

impl<'a> Lane<'a> {
    fn new(
        body: &'a BodyGeometry,
        slot: &Pose,
        dir: f64,
        reach: f64,
        params: &'a LaneParams,
    ) -> Self {
        let point_radius = body
            .points
            .iter()
            .map(|c| c.offset().norm())
            .fold(0.0, f64::max);
        let sc = slot.theta.sin_cos();
        Self {
            body,
            params,
            slot: *slot,
            back: -slot.heading() * dir,
            reach,
            r2: 2.0 * body.circumradius() + params.catch_radius,
            // Margins far above rounding, far below any distance that matters.
            cross_within: 2.0 * body.circumradius() + 1e-9,
            catch_within: 2.0 * point_radius + params.catch_radius + 1e-9,
            outline: body
                .outline
                .iter()
                .map(|v| rotated_terms(Vec2::new(v[0], v[1]), sc))
                .collect(),
            points: body
                .points
                .iter()
                .map(|c| (rotated_terms(c.offset(), sc), slot.rotate(c.normal())))
                .collect(),
        }
    }

    /// Whether a body in the lane anywhere along it crosses the body `other` or, from
    /// `params.catch_free_from` on, would catch on it: a knob within `params.catch_radius` of
    /// a facing hole (as [`puzzle_shared::goal::coincident_points`] finds them).
    fn obstructed_by(&self, other: &Placed, scratch: &mut Scratch) -> bool {
        let (params, r2) = (self.params, self.r2);
        let rel = other.pose.position() - self.slot.position();
        let along = rel.dot(&self.back);
        if along < -r2 || along > self.reach + r2 {
            return false;
        }
        if !within(rel - self.back * along, r2) {
            return false;
        }
        let lo = (along - r2).max(params.step);
        let hi = (along + r2).min(self.reach);
        // The sample positions, stepped by repeated addition as the sweep walks them.
        let Scratch { samples, outline } = scratch;
        samples.clear();
        let mut d = (lo / params.step).ceil() * params.step;
        while d <= hi + 1e-12 {
            samples.push(d);
            d += params.step;
        }
        nearest_first(samples, along).any(|d| {
            let (x, y) = (self.slot.x + self.back.x * d, self.slot.y + self.back.y * d);
            let apart = (Vec2::new(x, y) - other.pose.position()).norm();
            let catching = d >= params.catch_free_from
                && apart < self.catch_within
                && self.catches(x, y, &other.points);
            catching
                || apart < self.cross_within && {
                    outline.clear();
                    outline.extend(self.outline.iter().map(|t| moved(t, x, y)));
                    penetration(outline, &other.outline).is_some_and(|x| x > params.penetration_tol)
                }
        })
    }

    /// Whether a connection point of the lane body at `(x, y)` lies within the catch radius of
    /// one of the other gender among `points` (positions and normals), facing it.
    fn catches(&self, x: f64, y: f64, points: &[(Vec2, Vec2)]) -> bool {
        let (all, tol) = (&self.body.points, self.params.catch_radius);
        all.iter().zip(&self.points).any(|(ci, (t, ni))| {
            let wi = moved(t, x, y);
            all.iter().zip(points).any(|(cj, (wj, nj))| {
                ci.gender != cj.gender && ni.dot(nj) < -0.9 && within(wi - wj, tol)
            })
        })
    }
}

/// `v.norm() <= tol`, from the squared norm unless that is within rounding of `tol²`.
fn within(v: Vec2, tol: f64) -> bool {
    let excess = v.norm_squared() - tol * tol;
    excess < -1e-9 * tol * tol || (excess <= 1e-9 * tol * tol && v.norm() <= tol)
}

/// `samples` (ascending) nearest `along` first, alternating ahead of it and behind. Whether any
/// sample of a lane is blocked does not depend on the order they are tried in, and where two
/// bodies line up is where they cross (a body in the lane) or catch (a body beside it): an
/// obstructed lane is known after a sample or two, not after half the sweep.
fn nearest_first(samples: &[f64], along: f64) -> impl Iterator<Item = f64> + '_ {
    let (behind, ahead) = samples.split_at(samples.partition_point(|&d| d < along));
    let mut ahead = ahead.iter().copied();
    let mut behind = behind.iter().rev().copied();
    std::iter::from_fn(move || {
        Some([ahead.next(), behind.next()]).filter(|pair| pair.iter().any(Option::is_some))
    })
    .flatten()
    .flatten()
}

/// For every slot and both directions (index 0: forward, 1: reverse), the slots that obstruct
/// its lane, each lane swept past the farthest slot it could meet.
fn lane_obstructions(
    goal: &Goal,
    body: &BodyGeometry,
    params: &LaneParams,
) -> Vec<[Vec<usize>; 2]> {
    let n = goal.len();
    let placed: Vec<Placed> = goal.poses.iter().map(|p| Placed::new(body, p)).collect();
    (0..n)
        .map(|s| {
            let slot = goal.poses[s];
            [1.0, -1.0].map(|dir| {
                let back = -slot.heading() * dir;
                let far = (0..n)
                    .map(|o| (goal.poses[o].position() - slot.position()).dot(&back))
                    .fold(0.0, f64::max);
                let reach = far + 2.0 * body.circumradius() + params.room;
                let lane = Lane::new(body, &slot, dir, reach, params);
                let mut scratch = Scratch::default();
                (0..n)
                    .filter(|&o| o != s && lane.obstructed_by(&placed[o], &mut scratch))
                    .collect()
            })
        })
        .collect()
}

/// For every slot, its touching neighbours on its left and on its right (across its heading
/// axis). A robot cannot arrive between a placed left and a placed right neighbour: the gap is
/// exactly a body wide, with no room for any lateral error.
// The `if` picks a side (0 left, 1 right), as `lanes[s][k]` picks a lane: `usize::from` of the
// negated test would read as arithmetic on a flag.
#[allow(clippy::bool_to_int_with_if)]
fn lateral_neighbours(goal: &Goal, adj: &[Vec<usize>]) -> Vec<[Vec<usize>; 2]> {
    (0..goal.len())
        .map(|s| {
            let mut sides = [Vec::new(), Vec::new()];
            for &t in &adj[s] {
                let q = goal.poses[s].relative(&goal.poses[t]);
                if q.y.abs() > 2.0 * q.x.abs() {
                    sides[if q.y > 0.0 { 0 } else { 1 }].push(t);
                }
            }
            sides
        })
        .collect()
}

/// Whether slot `s` has a present neighbour on both sides.
fn notched(sides: &[Vec<usize>; 2], present: &[bool]) -> bool {
    sides.iter().all(|side| side.iter().any(|&t| present[t]))
}

/// Each slot's eccentricity in the goal's contact graph: the most hops from it to any slot it
/// reaches. A build grown from slot `s` takes at least `eccentricity[s]` rounds of docks
/// (each slot docks to a neighbour placed in an earlier round).
pub fn eccentricity(goal: &Goal, body: &BodyGeometry) -> Vec<usize> {
    let adj = adjacency(goal, body);
    (0..adj.len())
        .map(|s| {
            hops(&adj, s)
                .into_iter()
                .filter(|&d| d != usize::MAX)
                .max()
                .unwrap_or(0)
        })
        .collect()
}

/// Hop distance from `root` through touching slots (usize::MAX where unreachable).
fn hops(adj: &[Vec<usize>], root: usize) -> Vec<usize> {
    let mut dist = vec![usize::MAX; adj.len()];
    let mut queue = std::collections::VecDeque::from([root]);
    dist[root] = 0;
    while let Some(s) = queue.pop_front() {
        for &t in &adj[s] {
            if dist[t] == usize::MAX {
                dist[t] = dist[s] + 1;
                queue.push_back(t);
            }
        }
    }
    dist
}

/// What the disassembly sees of the goal: lanes, sides, touching neighbours, the root, and
/// which slots hold pilots.
struct Parts<'a> {
    lanes: &'a [[Vec<usize>; 2]],
    sides: &'a [[Vec<usize>; 2]],
    adj: &'a [Vec<usize>],
    root: usize,
    pilot: &'a [bool],
    /// Whether pilots arrive in units (else each alone, pushed in by a tug).
    units: bool,
    poses: &'a [Pose],
    /// The goal's centre: a slot's lane that leaves away from it is taken before one that
    /// leaves toward it.
    centre: Vec2,
}

impl Parts<'_> {
    /// Whether the slots `cells` can leave together along lane `k` (0: forward, 1: reverse):
    /// nothing present but themselves obstructs any of their lanes.
    fn free(&self, cells: &[usize], k: usize, present: &[bool]) -> bool {
        cells.iter().all(|&s| {
            self.lanes[s][k]
                .iter()
                .all(|&o| !present[o] || cells.contains(&o))
        })
    }

    /// Whether `cells` would arrive between a present slot on their left and one on their right.
    fn notched(&self, cells: &[usize], present: &[bool]) -> bool {
        (0..2).all(|side| {
            cells.iter().any(|&s| {
                self.sides[s][side]
                    .iter()
                    .any(|&t| present[t] && !cells.contains(&t))
            })
        })
    }

    /// Whether every present slot but `cells` is reached from the root through present slots.
    fn connected_without(&self, present: &[bool], cells: &[usize]) -> bool {
        let want = present.iter().filter(|p| **p).count() - cells.len();
        let mut seen = vec![false; self.adj.len()];
        for &c in cells {
            seen[c] = true;
        }
        seen[self.root] = true;
        let mut stack = vec![self.root];
        let mut count = 1;
        while let Some(s) = stack.pop() {
            for &t in &self.adj[s] {
                if present[t] && !seen[t] {
                    seen[t] = true;
                    count += 1;
                    stack.push(t);
                }
            }
        }
        count == want
    }

    /// The lane by which `cells` can leave now, if any.
    fn leaves(&self, cells: &[usize], present: &[bool]) -> Option<f64> {
        if self.notched(cells, present) {
            return None;
        }
        // The lane test reads a few lists, the connectivity test walks the goal: lanes first.
        // Of two free lanes, the one that leaves outward: its robot arrives from outside the
        // goal, never through a hollow inside that later slots close off (a ring's).
        let p = self.poses[cells[0]];
        let behind_is_out = (p.position() - self.centre).dot(&p.heading()) <= 0.0;
        let lanes = if behind_is_out {
            [(0, 1.0), (1, -1.0)]
        } else {
            [(1, -1.0), (0, 1.0)]
        };
        let dir = lanes
            .into_iter()
            .find(|&(k, _)| self.free(cells, k, present))
            .map(|(_, dir)| dir)?;
        self.connected_without(present, cells).then_some(dir)
    }

    /// The present non-pilot neighbours that could come out together with pilot slot `p`: in
    /// front of it or behind it with its heading, so that pushing the pilot (whose wheels stay
    /// below their dead band) drives the two straight rather than round (a neighbour at the
    /// pilot's side would turn them about the pilot's stopped wheels).
    fn helpers<'b>(&'b self, p: usize, present: &'b [bool]) -> impl Iterator<Item = usize> + 'b {
        self.adj[p].iter().copied().filter(move |&h| {
            let q = self.poses[p].relative(&self.poses[h]);
            present[h]
                && !self.pilot[h]
                && h != self.root
                && q.theta.abs() < 1e-9
                && q.y.abs() < 0.25 * q.x.abs()
        })
    }
}

/// What [`peel`] gives: the slots in removal order, each one's lane, each one's unit partner.
type Peeled = (Vec<usize>, Vec<f64>, Vec<Option<usize>>);

/// Takes the goal apart in `by_preference` order wherever a slot can leave: the slots in removal
/// order and each one's lane (+1 forward, −1 reverse), or the slots left when none can. A pilot's
/// slot (other than the root) leaves together with a neighbouring non-pilot's (the pair of them
/// arrives as one assembly), and a non-pilot that is the last such partner left for a pilot
/// stays for it. Without units (where no order with them exists) a pilot's slot leaves on its
/// own, to be pushed in by a tug, and only once a non-pilot's has left: that one is built after
/// it, and its robot is left free to push the pilot in. A unit is recorded as (the slot that
/// docks to the rest, then the other).
fn peel(by_preference: &[usize], parts: &Parts<'_>) -> Result<Peeled, Vec<usize>> {
    let n = parts.adj.len();
    let mut present = vec![true; n];
    let mut approach = vec![1.0; n];
    let mut unit = vec![None; n];
    let mut removed: Vec<usize> = Vec::with_capacity(n);
    while removed.len() + 1 < n {
        // Without units a pilot leaves on its own (a tug pushes it in), and only once a
        // non-pilot, built after it, is out to be its tug.
        let tug_out = !parts.units && removed.iter().any(|&s| !parts.pilot[s]);
        let pick = parts.pick(by_preference, &present, tug_out);
        let Some((cells, dir)) = pick else {
            return Err((0..n).filter(|&s| present[s] && s != parts.root).collect());
        };
        for &c in &cells {
            present[c] = false;
            approach[c] = dir;
        }
        if let [p, h] = cells[..] {
            // The slot that docks to the rest: the non-pilot where it touches the rest.
            let touches = |s: usize| parts.adj[s].iter().any(|&t| present[t]);
            let (first, second) = if touches(h) { (h, p) } else { (p, h) };
            unit[p] = Some(h);
            unit[h] = Some(p);
            // Removal order is the reverse of the build order.
            removed.push(second);
            removed.push(first);
        } else {
            removed.push(cells[0]);
        }
    }
    Ok((removed, approach, unit))
}

impl Parts<'_> {
    /// The first slot in `by_preference` that can leave now, with its unit partner if it is a
    /// pilot's (with units), and its lane; without units, a pilot only if `pilot_alone`.
    fn pick(
        &self,
        by_preference: &[usize],
        present: &[bool],
        pilot_alone: bool,
    ) -> Option<(Vec<usize>, f64)> {
        for &s in by_preference {
            if !present[s] {
                continue;
            }
            if self.pilot[s] {
                match self.pilot_leaving(s, present, pilot_alone) {
                    Some(found) => return Some(found),
                    None => continue,
                }
            }
            // The last partner a pilot still has stays until the pilot leaves with it.
            let needed = self.units
                && self.adj[s].iter().any(|&p| {
                    present[p]
                        && self.pilot[p]
                        && p != self.root
                        && self.helpers(p, present).all(|h| h == s)
                });
            if needed {
                continue;
            }
            if let Some(dir) = self.leaves(&[s], present) {
                return Some((vec![s], dir));
            }
        }
        None
    }

    /// Pilot slot `s` leaving now, with its lane: with units together with a partner that can
    /// leave along one lane with it; without, on its own if `alone` allows.
    fn pilot_leaving(&self, s: usize, present: &[bool], alone: bool) -> Option<(Vec<usize>, f64)> {
        if self.units {
            self.helpers(s, present)
                .find_map(|h| self.leaves(&[s, h], present).map(|dir| (vec![s, h], dir)))
        } else if alone {
            self.leaves(&[s], present).map(|dir| (vec![s], dir))
        } else {
            None
        }
    }
}

/// A taken-apart goal, for deriving the build order's constraints.
struct Built<'a> {
    adj: &'a [Vec<usize>],
    pilot: &'a [bool],
    lanes: &'a [[Vec<usize>; 2]],
    sides: &'a [[Vec<usize>; 2]],
    dist: &'a [usize],
    unit: &'a [Option<usize>],
    approach: &'a [f64],
}

impl Built<'_> {
    /// Each slot's parent, its `after` (the slots that must be placed before it starts) and its
    /// layer, for the build order `order` grown from `root` (see [`BuildOrder`]).
    // The `if` picks the lane index k of `lanes[t][k]` (0 forward, 1 reverse), as the docs name
    // it; `usize::from` of the negated test would read as arithmetic on a flag.
    #[allow(clippy::bool_to_int_with_if)]
    fn constraints(
        &self,
        order: &[usize],
        root: usize,
    ) -> (Vec<usize>, Vec<Vec<usize>>, Vec<usize>) {
        let (adj, lanes, sides, dist, unit, approach) = (
            self.adj,
            self.lanes,
            self.sides,
            self.dist,
            self.unit,
            self.approach,
        );
        let n = order.len();
        let mut pos = vec![0; n];
        for (k, &s) in order.iter().enumerate() {
            pos[s] = k;
        }
        // The slot of a unit placed second is placed when the first is: constraints on it are the
        // first's.
        let second = |s: usize| unit[s].is_some_and(|o| pos[o] < pos[s]);
        let rep = |s: usize| {
            if second(s) {
                unit[s].expect("a unit")
            } else {
                s
            }
        };
        // Parent: a neighbour placed earlier, the one nearest the root (ties: the lower slot); the
        // second slot of a unit docks to the first.
        let mut parent = vec![root; n];
        for &s in &order[1..] {
            parent[s] = if second(s) {
                unit[s].expect("a unit")
            } else {
                adj[s]
                    .iter()
                    .copied()
                    .filter(|&t| pos[t] < pos[s] && unit[s] != Some(t))
                    .min_by_key(|&t| (dist[t], t))
                    .expect("disassembly keeps every removed slot touching the rest")
            };
        }
        let mut after: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut require = |s: usize, t: usize| {
            let (s, t) = (rep(s), rep(t));
            if s != t && pos[s] > pos[t] && !after[s].contains(&t) {
                after[s].push(t);
            }
        };
        for &s in &order[1..] {
            if !second(s) {
                require(s, parent[s]);
            }
        }
        for t in 0..n {
            let k = if approach[t] > 0.0 { 0 } else { 1 };
            for &s in &lanes[t][k] {
                require(s, t);
            }
        }
        // A pilot that arrives on its own is pushed in by a tug, a free non-pilot whose own slot
        // is not placed yet: the last lone non-pilot slot of the order waits for it, so that one
        // is left (with every other slot placed first, nobody was left to push the last pilot
        // of an 8 × 8 mesh in).
        let lone = |s: usize| s != root && unit[s].is_none();
        if let Some(q) = order
            .iter()
            .rev()
            .copied()
            .find(|&s| lone(s) && !self.pilot[s])
        {
            for &p in order.iter().filter(|&&p| lone(p) && self.pilot[p]) {
                require(q, p);
            }
        }
        // Of a slot's two sides, the one filled later must wait for the slot (so both are never
        // present when it arrives).
        for (s, side) in sides.iter().enumerate() {
            let first = |side: &Vec<usize>| side.iter().map(|&t| pos[rep(t)]).min();
            if let (Some(a), Some(b)) = (first(&side[0]), first(&side[1])) {
                require(order[a.max(b)], s);
            }
        }
        let mut layer = vec![0; n];
        for &s in &order[1..] {
            layer[s] = if second(s) {
                layer[parent[s]]
            } else {
                1 + after[s].iter().map(|&t| layer[t]).max().unwrap_or(0)
            };
        }
        for a in &mut after {
            a.sort_unstable();
        }
        (parent, after, layer)
    }
}

/// Plans the build order of `goal` grown from `root` (module docs), every slot placed by one
/// robot.
pub fn build_order(
    goal: &Goal,
    body: &BodyGeometry,
    root: usize,
    params: &LaneParams,
) -> Result<BuildOrder, OrderError> {
    build_order_with_pilots(goal, body, root, &vec![false; goal.len()], params)
}

/// Plans the build order of `goal` grown from `root` where `pilot[s]` says slot `s` holds a
/// pilot. A pilot does not move on its own (§VII-B: its dead band and turning radius make fine
/// alignment impossible), so every pilot's slot but the root's is placed together with a
/// neighbouring non-pilot's as one unit: that robot first docks to the pilot wherever the pilot
/// stands, and the two then dock into the goal as one assembly. The disassembly takes such a
/// unit out only when both slots can leave along one lane together.
pub fn build_order_with_pilots(
    goal: &Goal,
    body: &BodyGeometry,
    root: usize,
    pilot: &[bool],
    params: &LaneParams,
) -> Result<BuildOrder, OrderError> {
    order_for(goal, body, root, pilot, params, true)
}

/// Plans the build order of `goal` grown from `root` with every pilot's slot (`pilot[s]`) but
/// the root's pushed in on its own by a tug, where no order with units exists: the last lone
/// non-pilot slot of the order waits for every such pilot, so that a tug is left for each.
pub fn build_order_with_tugs(
    goal: &Goal,
    body: &BodyGeometry,
    root: usize,
    pilot: &[bool],
    params: &LaneParams,
) -> Result<BuildOrder, OrderError> {
    order_for(goal, body, root, pilot, params, false)
}

/// [`build_order_with_pilots`] with `units`, else [`build_order_with_tugs`].
// Its one `expect` cannot fire: every strategy that fails records its error first.
#[allow(clippy::missing_panics_doc)]
fn order_for(
    goal: &Goal,
    body: &BodyGeometry,
    root: usize,
    pilot: &[bool],
    params: &LaneParams,
    units: bool,
) -> Result<BuildOrder, OrderError> {
    let n = goal.len();
    if root >= n {
        return Err(OrderError::BadRoot { root, slots: n });
    }
    let adj = adjacency(goal, body);
    let lanes = lane_obstructions(goal, body, params);
    let sides = lateral_neighbours(goal, &adj);
    let pilot: Vec<bool> = (0..n)
        .map(|s| pilot.get(s).copied().unwrap_or(false))
        .collect();
    let parts = Parts {
        lanes: &lanes,
        sides: &sides,
        adj: &adj,
        root,
        pilot: &pilot,
        units,
        poses: &goal.poses,
        centre: centre(&goal.poses),
    };
    let dist = hops(&adj, root);
    let centre = goal.poses[root].position();
    let far = |s: usize| (goal.poses[s].position() - centre).norm();
    let along = |s: usize| goal.poses[root].relative(&goal.poses[s]).x;
    let across = |s: usize| goal.poses[root].relative(&goal.poses[s]).y.abs();
    // Peeling preferences, tried in turn until one takes the goal apart: farthest from the root
    // in hops (then metres); a sweep from the front; from the back; from the sides. Greedy
    // peeling can corner itself on a concave goal where another sweep does not.
    let strategies: [&dyn Fn(usize, usize) -> std::cmp::Ordering; 4] = [
        &|a, b| dist[b].cmp(&dist[a]).then(far(b).total_cmp(&far(a))),
        &|a, b| along(b).total_cmp(&along(a)).then(dist[b].cmp(&dist[a])),
        &|a, b| along(a).total_cmp(&along(b)).then(dist[b].cmp(&dist[a])),
        &|a, b| across(b).total_cmp(&across(a)).then(dist[b].cmp(&dist[a])),
    ];
    let mut first_error = None;
    let mut peeled = None;
    for cmp in strategies {
        let mut by_preference: Vec<usize> = (0..n).filter(|&s| s != root).collect();
        by_preference.sort_by(|&a, &b| cmp(a, b).then(a.cmp(&b)));
        match peel(&by_preference, &parts) {
            Ok(p) => {
                peeled = Some(p);
                break;
            }
            Err(remaining) => {
                first_error.get_or_insert(OrderError::Walled { remaining, root });
            }
        }
    }
    let Some((mut removed, approach, unit)) = peeled else {
        return Err(first_error.expect("a strategy failed"));
    };
    removed.push(root);
    removed.reverse();
    let order = removed;
    let parts = Built {
        adj: &adj,
        pilot: &pilot,
        lanes: &lanes,
        sides: &sides,
        dist: &dist,
        unit: &unit,
        approach: &approach,
    };
    let (parent, after, layer) = parts.constraints(&order, root);
    Ok(BuildOrder {
        order,
        parent,
        approach,
        after,
        layer,
        lanes,
        unit,
    })
}

/// The build order from `root`, or where none exists from there, from the nearest slot from
/// which one does (the root is where the goal grows from; any slot can be it). The error is the
/// one from `root` when no slot works.
pub fn build_order_from_any(
    goal: &Goal,
    body: &BodyGeometry,
    root: usize,
    params: &LaneParams,
) -> Result<BuildOrder, OrderError> {
    let first = match build_order(goal, body, root, params) {
        Ok(o) => return Ok(o),
        Err(e) => e,
    };
    let mut others: Vec<usize> = (0..goal.len()).filter(|&s| s != root).collect();
    others.sort_by(|&a, &b| {
        goal.poses[a]
            .distance(&goal.poses[root])
            .total_cmp(&goal.poses[b].distance(&goal.poses[root]))
    });
    others
        .into_iter()
        .find_map(|r| build_order(goal, body, r, params).ok())
        .ok_or(first)
}

/// Brute-force check of an order: every slot, when its turn comes, touches a slot already
/// placed, has no placed neighbour on both its sides, and has a lane (either direction) that no
/// placed slot obstructs. Returns the first slot that fails. For tests and for checking orders that came from elsewhere.
pub fn first_walled_in(
    goal: &Goal,
    body: &BodyGeometry,
    order: &[usize],
    params: &LaneParams,
) -> Option<usize> {
    let n = goal.len();
    let adj = adjacency(goal, body);
    let sides = lateral_neighbours(goal, &adj);
    let mut placed = vec![false; n];
    let extent = goal
        .poses
        .iter()
        .flat_map(|a| {
            goal.poses
                .iter()
                .map(move |b| (a.position() - b.position()).norm())
        })
        .fold(0.0, f64::max);
    let reach = extent + 2.0 * body.circumradius() + params.room;
    for (k, &s) in order.iter().enumerate() {
        if k > 0 {
            let touches = adj[s].iter().any(|&t| placed[t]);
            let lane_free = [1.0, -1.0].iter().any(|&dir| {
                (0..n).all(|o| {
                    !placed[o]
                        || !obstructs(body, &goal.poses[s], dir, reach, &goal.poses[o], params)
                })
            });
            if !touches || !lane_free || notched(&sides[s], &placed) {
                return Some(s);
            }
        }
        placed[s] = true;
    }
    None
}

/// Centre of a set of poses.
pub fn centre(poses: &[Pose]) -> Vec2 {
    poses.iter().fold(Vec2::zeros(), |a, p| a + p.position()) / poses.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use puzzle_shared::GoalLayout;

    fn body() -> BodyGeometry {
        BodyGeometry::puzzlebot()
    }

    #[test]
    fn a_mesh_orders_and_passes_the_brute_force_check() {
        let goal = Goal::generate(&GoalLayout::Mesh { rows: 4, cols: 4 }, 0.05);
        let o = build_order(&goal, &body(), 5, &LaneParams::default()).unwrap();
        assert_eq!(o.order[0], 5);
        assert_eq!(o.order.len(), 16);
        assert_eq!(
            first_walled_in(&goal, &body(), &o.order, &LaneParams::default()),
            None
        );
    }

    #[test]
    fn a_line_grows_from_its_root_and_every_slot_must_touch_one_placed() {
        let goal = Goal::generate(&GoalLayout::Line { n: 3 }, 0.05);
        let p = LaneParams::default();
        // Slot 2 touches nothing placed when it comes right after slot 0.
        assert_eq!(first_walled_in(&goal, &body(), &[0, 2, 1], &p), Some(2));
        assert_eq!(first_walled_in(&goal, &body(), &[1, 0, 2], &p), None);
        let o = build_order(&goal, &body(), 1, &p).unwrap();
        assert_eq!(first_walled_in(&goal, &body(), &o.order, &p), None);
    }

    #[test]
    fn a_slot_beside_a_placed_one_blocks_the_lane_past_it() {
        let b = body();
        let p = LaneParams::default();
        let slot = Pose::new(0.0, 0.0, 0.0);
        // Behind the slot and one row to the left: the lane slides flush past it, and a knob
        // would catch a hole where the two are level.
        assert!(obstructs(
            &b,
            &slot,
            1.0,
            0.3,
            &Pose::new(-0.05, 0.05, 0.0),
            &p
        ));
        // The final neighbour beside the slot itself does not block: that pair is the goal's.
        assert!(!obstructs(
            &b,
            &slot,
            1.0,
            0.3,
            &Pose::new(0.0, 0.05, 0.0),
            &p
        ));
        // In front of a forward arrival: not in the lane.
        assert!(!obstructs(
            &b,
            &slot,
            1.0,
            0.3,
            &Pose::new(0.05, 0.0, 0.0),
            &p
        ));
        // Two rows over: clear.
        assert!(!obstructs(
            &b,
            &slot,
            1.0,
            0.3,
            &Pose::new(-0.05, 0.1, 0.0),
            &p
        ));
    }
}
