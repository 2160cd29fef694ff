//! The support model: what holds a robot up over platforms and gaps, and when it falls.
//!
//! Quasi-static, checked after every step, per coupled group (a free robot is a group of one):
//!
//! 1. **Bearing contacts.** A ground contact (two wheels and two casters for a non-pilot, four
//!    geared wheels for a pilot; [`puzzle_shared::terrain::ground_contacts`]) bears when a
//!    platform is within [`SupportConfig::contact_radius_m`] of it: a wheel rests on the edges
//!    of a gap narrower than itself.
//! 2. **Self-support.** A robot stands on its own when its centre of mass (the body centre) lies
//!    in the convex hull of its bearing contacts, within [`SupportConfig::tolerance_m`].
//! 3. **Carried robots.** A robot that does not stand on its own hangs from its assembly. Each
//!    connected set C of such robots (connected through their couplings) is held by the
//!    connection pairs between C and the robots that stand. Its weight acts at its centre of
//!    mass, at a lever equal to the distance from there to the convex hull of those pairs'
//!    contact points; each pair holds at most [`SupportConfig::pair_moment_nm`]. A robot coupled
//!    by more pairs, or in two directions (a mesh at an angle to the gap edge), is held by more
//!    pairs at a shorter lever than the end robot of a line. When the moment exceeds what the
//!    pairs hold, they break (counted as breaks) and C falls.
//! 4. **Tipping.** What remains of the group must have its centre of mass inside the convex hull
//!    of all its bearing contacts; otherwise the whole group tips into the gap.
//! 5. **Steps.** A contact that reaches a platform higher than the one it rode on climbs it when
//!    the rise is within what it climbs alone (a pilot's geared wheels
//!    [`SupportConfig::pilot_climb_m`], a non-pilot's wheels and casters
//!    [`SupportConfig::wheel_climb_m`], [`SupportConfig::caster_climb_m`]), or within
//!    [`SupportConfig::assisted_climb_m`] when the rest of its group drives it up: pushes or pulls
//!    with at least [`SupportConfig::assist_traction`] wheel weights (a pilot's wheels weigh
//!    `pilot_wheel_weight`, a non-pilot's 1) whose driven contacts bear. Otherwise the step face
//!    stops the group where it is, like a wall.
//!
//! A fallen robot is out of the run: it no longer moves, couples or collides.

use puzzle_shared::Vec2;
use puzzle_shared::terrain::ContactKind;
use serde::{Deserialize, Serialize};

/// Parameters of the support model. Units in the names; defaults in [`Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SupportConfig {
    /// Weight of one robot, newtons (0.785 N: an 80 g PuzzleBot).
    pub robot_weight_n: f64,
    /// Bending moment one connection pair (a knob in a hole) holds, newton-metres (0.015). A
    /// coupled side has two pairs: it carries one robot a body length past the edge
    /// (0.785 N × 0.025 m = 0.020 N·m) but not two (0.078 N·m).
    pub pair_moment_nm: f64,
    /// Step a non-pilot's passive caster rolls up on its own, metres (0.002).
    pub caster_climb_m: f64,
    /// Step a non-pilot's side wheel climbs on its own, metres (0.003).
    pub wheel_climb_m: f64,
    /// Step a pilot's geared wheels climb, metres (0.010).
    pub pilot_climb_m: f64,
    /// Step any contact gets up when its group drives it up, metres (0.008).
    pub assisted_climb_m: f64,
    /// Wheel weight the rest of a group needs on bearing driven contacts to drive a contact up
    /// a step it cannot climb alone (2.0: a pilot, or two non-pilots).
    pub assist_traction: f64,
    /// Slack of the hull tests, metres (0.0005).
    pub tolerance_m: f64,
    /// Half the footprint of a wheel or caster along the ground, metres (0.004): a contact
    /// within this of a platform rests on it, and meets a higher platform's face that early.
    pub contact_radius_m: f64,
}

impl Default for SupportConfig {
    fn default() -> Self {
        Self {
            robot_weight_n: 0.785,
            pair_moment_nm: 0.015,
            caster_climb_m: 0.002,
            wheel_climb_m: 0.003,
            pilot_climb_m: 0.010,
            assisted_climb_m: 0.008,
            assist_traction: 2.0,
            tolerance_m: 0.0005,
            contact_radius_m: 0.004,
        }
    }
}

impl SupportConfig {
    /// The step a contact of `kind` climbs on its own, metres.
    pub fn climbs_alone(&self, kind: ContactKind) -> f64 {
        match kind {
            ContactKind::Caster => self.caster_climb_m,
            ContactKind::Wheel => self.wheel_climb_m,
            ContactKind::PilotWheel => self.pilot_climb_m,
        }
    }
}

/// Convex hull of `points`, counter-clockwise, without collinear points (monotone chain).
pub fn convex_hull(points: &[Vec2]) -> Vec<Vec2> {
    let mut p: Vec<Vec2> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
    if p.len() < 3 {
        return p;
    }
    let cross = |o: Vec2, a: Vec2, b: Vec2| (a - o).perp(&(b - o));
    let mut hull: Vec<Vec2> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vec2>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Distance from `q` to the convex hull of `points` (0 inside); infinite without points.
pub fn distance_to_hull(q: Vec2, points: &[Vec2]) -> f64 {
    let hull = convex_hull(points);
    match hull.len() {
        0 => f64::INFINITY,
        1 => (q - hull[0]).norm(),
        2 => puzzle_shared::geometry::point_segment_distance(q, hull[0], hull[1]),
        n => {
            let inside = (0..n).all(|k| (hull[(k + 1) % n] - hull[k]).perp(&(q - hull[k])) >= 0.0);
            if inside {
                0.0
            } else {
                (0..n)
                    .map(|k| {
                        puzzle_shared::geometry::point_segment_distance(
                            q,
                            hull[k],
                            hull[(k + 1) % n],
                        )
                    })
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }
}

/// One member of a group, as the support check sees it.
#[derive(Debug, Clone)]
pub struct Member {
    /// Body index in the world.
    pub body: usize,
    /// World position of the body's centre.
    pub centre: Vec2,
    /// World positions of the contacts that bear.
    pub bearing: Vec<Vec2>,
}

/// A coupling of the group: the two bodies and the world position of its contact point.
#[derive(Debug, Clone, Copy)]
pub struct Link {
    /// One body of the coupling (its index in the world).
    pub a: usize,
    /// The other body.
    pub b: usize,
    /// World position of the coupling's contact point.
    pub point: Vec2,
}

/// What the support check decided for one group.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Verdict {
    /// Bodies that fall.
    pub falls: Vec<usize>,
    /// Indices (into the links given) of couplings that broke under a carried load.
    pub broken: Vec<usize>,
}

/// The support check of one group (module documentation, points 2–4).
pub fn assess(members: &[Member], links: &[Link], cfg: &SupportConfig) -> Verdict {
    let mut verdict = Verdict::default();
    let stands: Vec<bool> = members
        .iter()
        .map(|m| distance_to_hull(m.centre, &m.bearing) <= cfg.tolerance_m)
        .collect();
    let index = |body: usize| members.iter().position(|m| m.body == body);
    if !stands.iter().any(|&s| s) {
        verdict.falls = members.iter().map(|m| m.body).collect();
        return verdict;
    }
    // Connected sets of carried members, through links among them.
    let n = members.len();
    let mut comp: Vec<Option<usize>> = vec![None; n];
    let mut sets: Vec<Vec<usize>> = Vec::new();
    for start in 0..n {
        if stands[start] || comp[start].is_some() {
            continue;
        }
        let id = sets.len();
        let mut set = vec![start];
        comp[start] = Some(id);
        let mut k = 0;
        while k < set.len() {
            let m = members[set[k]].body;
            for l in links {
                let other = if l.a == m {
                    l.b
                } else if l.b == m {
                    l.a
                } else {
                    continue;
                };
                if let Some(o) = index(other)
                    && !stands[o]
                    && comp[o].is_none()
                {
                    comp[o] = Some(id);
                    set.push(o);
                }
            }
            k += 1;
        }
        sets.push(set);
    }
    let mut fallen = vec![false; n];
    for set in &sets {
        let holding: Vec<usize> = links
            .iter()
            .enumerate()
            .filter(|(_, l)| match (index(l.a), index(l.b)) {
                (Some(a), Some(b)) => {
                    (set.contains(&a) && stands[b]) || (set.contains(&b) && stands[a])
                }
                _ => false,
            })
            .map(|(k, _)| k)
            .collect();
        let com = set
            .iter()
            .fold(Vec2::zeros(), |acc, &k| acc + members[k].centre)
            / set.len() as f64;
        let points: Vec<Vec2> = holding.iter().map(|&k| links[k].point).collect();
        let moment = cfg.robot_weight_n * set.len() as f64 * distance_to_hull(com, &points);
        if holding.is_empty() || moment > cfg.pair_moment_nm * holding.len() as f64 {
            verdict.broken.extend(&holding);
            for &k in set {
                fallen[k] = true;
            }
        }
    }
    // Tipping of what is left.
    let rest: Vec<usize> = (0..n).filter(|&k| !fallen[k]).collect();
    let com = rest
        .iter()
        .fold(Vec2::zeros(), |acc, &k| acc + members[k].centre)
        / rest.len().max(1) as f64;
    let bearing: Vec<Vec2> = rest
        .iter()
        .flat_map(|&k| members[k].bearing.iter().copied())
        .collect();
    if distance_to_hull(com, &bearing) > cfg.tolerance_m {
        for k in rest {
            fallen[k] = true;
        }
    }
    verdict.falls = (0..n)
        .filter(|&k| fallen[k])
        .map(|k| members[k].body)
        .collect();
    verdict
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    /// A non-pilot's contacts at centre (x, 0), heading +x; `edge`: contacts beyond it bear
    /// nothing.
    fn robot(body: usize, x: f64, edge: f64) -> Member {
        let bearing = [v(x, 0.02), v(x, -0.02), v(x + 0.02, 0.0), v(x - 0.02, 0.0)]
            .into_iter()
            .filter(|p| p.x <= edge)
            .collect();
        Member {
            body,
            centre: v(x, 0.0),
            bearing,
        }
    }

    /// The two pairs of a coupled side at x, between bodies a and b.
    fn side(a: usize, b: usize, x: f64) -> [Link; 2] {
        [
            Link {
                a,
                b,
                point: v(x, 0.0125),
            },
            Link {
                a,
                b,
                point: v(x, -0.0125),
            },
        ]
    }

    #[test]
    fn hull_and_distance() {
        let square = [
            v(0.0, 0.0),
            v(1.0, 0.0),
            v(1.0, 1.0),
            v(0.0, 1.0),
            v(0.5, 0.5),
        ];
        assert_eq!(convex_hull(&square).len(), 4);
        assert_eq!(distance_to_hull(v(0.5, 0.5), &square), 0.0);
        assert!((distance_to_hull(v(2.0, 0.5), &square) - 1.0).abs() < 1e-12);
        assert!((distance_to_hull(v(0.5, 1.0), &[v(0.0, 0.0), v(1.0, 0.0)]) - 1.0).abs() < 1e-12);
        assert!(distance_to_hull(v(0.0, 0.0), &[]).is_infinite());
    }

    #[test]
    fn a_robot_on_the_platform_stands_and_one_past_the_edge_falls() {
        let cfg = SupportConfig::default();
        assert!(assess(&[robot(0, -0.05, 0.0)], &[], &cfg).falls.is_empty());
        // Front caster over the gap: wheels and back caster still hold the centre.
        assert!(assess(&[robot(0, -0.01, 0.0)], &[], &cfg).falls.is_empty());
        assert_eq!(assess(&[robot(0, 0.005, 0.0)], &[], &cfg).falls, vec![0]);
    }

    #[test]
    fn a_line_carries_one_robot_past_the_edge_but_not_two() {
        let cfg = SupportConfig::default();
        // Robot 1 fully over the gap, hanging from robot 0 by one side (two pairs).
        let one = [robot(0, -0.03, 0.0), robot(1, 0.02, 0.0)];
        assert_eq!(assess(&one, &side(0, 1, -0.005), &cfg), Verdict::default());
        // Robots 1 and 2 over the gap: the side holding them breaks and both fall.
        let two = [
            robot(0, -0.03, 0.0),
            robot(1, 0.02, 0.0),
            robot(2, 0.07, 0.0),
        ];
        let mut links = side(0, 1, -0.005).to_vec();
        links.extend(side(1, 2, 0.045));
        let verdict = assess(&two, &links, &cfg);
        assert_eq!(verdict.falls, vec![1, 2]);
        assert_eq!(verdict.broken, vec![0, 1]);
    }

    #[test]
    fn a_group_whose_weight_is_past_its_contacts_tips() {
        let cfg = SupportConfig {
            pair_moment_nm: 10.0,
            ..SupportConfig::default()
        };
        // Strong couplings, but one standing robot cannot balance three beyond the edge.
        let members = [
            robot(0, -0.03, 0.0),
            robot(1, 0.02, 0.0),
            robot(2, 0.07, 0.0),
            robot(3, 0.12, 0.0),
        ];
        let mut links = side(0, 1, -0.005).to_vec();
        links.extend(side(1, 2, 0.045));
        links.extend(side(2, 3, 0.095));
        assert_eq!(assess(&members, &links, &cfg).falls, vec![0, 1, 2, 3]);
    }
}
