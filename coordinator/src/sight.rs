//! Each robot's share of a tick's directive ([`Sight`]): what its agent's task looks at, and
//! nothing more, so that what an agent reads and computes per tick does not grow with the swarm.
//!
//! - A robot standing still or following (`Idle`, `Hold`, `Follow`, `Steer`, `Release`) needs its
//!   own pose, its coupled neighbours (the connection bias of Alg. 3 pulls on them) and its leader
//!   (leader mimic).
//! - A robot on its way (`Dock`, `Goto`, `Clear`, `Wait`) moves with its whole assembly, and its
//!   law looks at the bodies it may meet: the dynamic window and the guard within a second's
//!   travel, the docking corridors at its goal, the way round assemblies along the line to its
//!   point. It sees every member of its assembly, its partner, and every robot within
//!   [`SIGHT_RANGE`] of the segment from its assembly to the point it is headed for (plus the
//!   assembly's own extent). A way round an assembly longer than that is planned round the part
//!   in sight, and planned again as more of it comes into sight (every half second, `way`).

use crate::schedule::Directive;
use puzzle_shared::geometry::point_segment_distance;
use puzzle_shared::{ConnPair, Pose, Seen, Sight, Task, Vec2};

/// How far from its way a moving robot sees, metres: ten body lengths, past the reach of its
/// window (a second at top speed, 0.11 m), its corridors (stage and entry, up to 0.3 m) and
/// its guard.
pub const SIGHT_RANGE: f64 = 0.5;

/// Every robot's sight of this tick's directive `d` at `poses`, scenario order.
pub fn sights(d: &Directive, poses: &[Pose], range: f64) -> Vec<Sight> {
    let n = poses.len();
    let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); n];
    for c in &d.conn {
        neighbours[c.a].push(c.b);
        neighbours[c.b].push(c.a);
    }
    let mut leads = vec![false; n];
    for t in &d.tasks {
        if let Task::Follow { leader } = *t
            && leader < n
        {
            leads[leader] = true;
        }
    }
    let group = |k: usize| match d.assembly_of[k] {
        Some(a) => (d.assemblies[a][0], d.assemblies[a].len() >= 3),
        None => (k, false),
    };
    (0..n)
        .map(|r| {
            let (assembly, seen) = match heading_for(&d.tasks[r], poses) {
                Some(to) => moving(d, poses, r, to, range),
                None => still(&d.tasks[r], r, &neighbours[r], n),
            };
            let conn = d
                .conn
                .iter()
                .filter(|c| seen.binary_search(&c.a).is_ok() && seen.binary_search(&c.b).is_ok())
                .copied()
                .collect::<Vec<ConnPair>>();
            let seen = seen
                .into_iter()
                .map(|k| {
                    let (assembly, wall) = group(k);
                    Seen {
                        index: k,
                        pose: poses[k],
                        assembly,
                        wall,
                    }
                })
                .collect();
            Sight {
                task: d.tasks[r],
                leads: leads[r],
                assembly,
                seen,
                conn,
            }
        })
        .collect()
}

/// Which robots rest this tick: a robot standing still (`Idle` or `Hold`, leading no one) whose
/// agent was alive on the tick before and now, with the same sight as then (`before`: the last
/// tick's sights, empty on the first), and every other member of its assembly resting too. Its
/// agent would compute what it computed then (those tasks keep no state across ticks), and its
/// assembly's QP would solve the same problem, so it is not woken: the world drives its last
/// command again. None rests on a tick that ends the run.
pub fn resting(
    d: &Directive,
    now: &[Sight],
    before: &[Sight],
    live: &[bool],
    live_before: &[bool],
) -> Vec<bool> {
    let n = now.len();
    if before.len() != n || live.len() != n || live_before.len() != n {
        return vec![false; n];
    }
    let still = |r: usize| {
        live[r]
            && live_before[r]
            && matches!(now[r].task, Task::Idle | Task::Hold)
            && !now[r].leads
            && now[r] == before[r]
    };
    let eligible: Vec<bool> = (0..n).map(still).collect();
    (0..n)
        .map(|r| match d.assembly_of[r] {
            Some(a) => d.assemblies[a].iter().all(|&m| eligible[m]),
            None => eligible[r],
        })
        .collect()
}

/// The point a moving task heads for (a dock's goal pose, a go-to's goal), or `None` for a task
/// that stands still or follows.
fn heading_for(task: &Task, poses: &[Pose]) -> Option<Vec2> {
    match *task {
        Task::Dock {
            partner, relative, ..
        } => poses.get(partner).map(|p| p.compose(&relative).position()),
        Task::Goto { goal } | Task::Clear { goal } | Task::Wait { goal, .. } => {
            Some(Vec2::new(goal[0], goal[1]))
        }
        Task::Idle
        | Task::Hold
        | Task::Follow { .. }
        | Task::Steer { .. }
        | Task::Release { .. } => None,
    }
}

/// A still or following robot: itself, its coupled neighbours and its leader. Its assembly in
/// sight is itself and its neighbours (empty of others when free).
fn still(task: &Task, r: usize, neighbours: &[usize], n: usize) -> (Vec<usize>, Vec<usize>) {
    let mut assembly: Vec<usize> = std::iter::once(r)
        .chain(neighbours.iter().copied())
        .collect();
    assembly.sort_unstable();
    assembly.dedup();
    let mut seen = assembly.clone();
    if let Task::Follow { leader } = *task
        && leader < n
    {
        seen.push(leader);
    }
    seen.sort_unstable();
    seen.dedup();
    (assembly, seen)
}

/// A moving robot: its whole assembly, its partner, and every robot within `range` of the way
/// from its assembly to `to` (grown by the assembly's extent).
fn moving(
    d: &Directive,
    poses: &[Pose],
    r: usize,
    to: Vec2,
    range: f64,
) -> (Vec<usize>, Vec<usize>) {
    let assembly = match d.assembly_of[r] {
        Some(a) => d.assemblies[a].clone(),
        None => vec![r],
    };
    let centre = assembly
        .iter()
        .fold(Vec2::zeros(), |s, &m| s + poses[m].position())
        / assembly.len() as f64;
    let extent = assembly
        .iter()
        .map(|&m| (poses[m].position() - centre).norm())
        .fold(0.0, f64::max);
    let reach = range + extent;
    let mut seen: Vec<usize> = (0..poses.len())
        .filter(|&k| point_segment_distance(poses[k].position(), centre, to) <= reach)
        .collect();
    seen.extend(assembly.iter().copied());
    if let Task::Dock { partner, .. } = d.tasks[r]
        && partner < poses.len()
    {
        seen.push(partner);
    }
    seen.sort_unstable();
    seen.dedup();
    (assembly, seen)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Connections;
    use puzzle_shared::BodyGeometry;

    /// A line of `n` robots 0.1 m apart along x, none coupled.
    fn line(n: usize) -> Vec<Pose> {
        (0..n)
            .map(|k| Pose::new(0.1 * k as f64, 0.0, 0.0))
            .collect()
    }

    fn directive(poses: &[Pose], tasks: Vec<Task>) -> Directive {
        let body = BodyGeometry::puzzlebot();
        Connections::detect(poses, &body, 0.002).directive(tasks)
    }

    #[test]
    fn an_idle_robot_sees_itself_alone() {
        let poses = line(50);
        let d = directive(&poses, vec![Task::Idle; 50]);
        let s = sights(&d, &poses, SIGHT_RANGE);
        assert_eq!(s.len(), 50);
        for (r, sight) in s.iter().enumerate() {
            assert_eq!(sight.seen.len(), 1);
            assert_eq!(sight.seen[0].index, r);
            assert_eq!(sight.seen[0].pose, poses[r]);
            assert_eq!(sight.assembly, vec![r]);
            assert!(!sight.leads && sight.conn.is_empty());
        }
    }

    #[test]
    fn a_moving_robot_sees_along_its_way_and_no_farther() {
        // Robot 0 goes to x = 1.0 along the line: robots up to 1.5 m away (x ≤ 1.5) are within
        // the range of its way, the rest are not; a follower sees its leader.
        let poses = line(40);
        let mut tasks = vec![Task::Idle; 40];
        tasks[0] = Task::Goto { goal: [1.0, 0.0] };
        tasks[30] = Task::Follow { leader: 0 };
        let d = directive(&poses, tasks);
        let s = sights(&d, &poses, SIGHT_RANGE);
        let seen: Vec<usize> = s[0].seen.iter().map(|k| k.index).collect();
        assert_eq!(seen, (0..=15).collect::<Vec<_>>());
        assert!(s[0].leads);
        let follower: Vec<usize> = s[30].seen.iter().map(|k| k.index).collect();
        assert_eq!(follower, vec![0, 30]);
    }

    #[test]
    fn a_robot_rests_only_while_still_seeing_the_same_and_its_whole_assembly_rests() {
        let body = BodyGeometry::puzzlebot();
        // Robots 0 and 1 coupled side by side (a pair), 2 and 3 free far away.
        let mut poses = vec![Pose::new(0.0, 0.0, 0.0), Pose::new(0.0, 0.0, 0.0)];
        poses[1] = poses[0].compose(&Pose::new(0.0, body.side, 0.0));
        poses.push(Pose::new(2.0, 0.0, 0.0));
        poses.push(Pose::new(3.0, 0.0, 0.0));
        let tasks = vec![
            Task::Hold,
            Task::Hold,
            Task::Idle,
            Task::Goto { goal: [3.5, 0.0] },
        ];
        let d = Connections::detect(&poses, &body, 0.002).directive(tasks);
        assert_eq!(d.assemblies, vec![vec![0, 1]], "robots 0 and 1 are coupled");
        let now = sights(&d, &poses, SIGHT_RANGE);
        let live = vec![true; 4];
        // The first tick: nothing to compare with.
        assert_eq!(resting(&d, &now, &[], &live, &live), vec![false; 4]);
        // The same sights again: the held pair and the idle robot rest, the mover does not.
        let rest = resting(&d, &now, &now, &live, &live);
        assert_eq!(rest, vec![true, true, true, false]);
        // Robot 1's agent was not alive on the tick before: neither of the pair rests.
        let rest = resting(&d, &now, &now, &live, &[true, false, true, true]);
        assert_eq!(rest, vec![false, false, true, false]);
        // Robot 2 moved: its sight changed, it does not rest.
        let mut moved = poses.clone();
        moved[2].x += 1e-9;
        let d2 = Connections::detect(&moved, &body, 0.002).directive(d.tasks.clone());
        let later = sights(&d2, &moved, SIGHT_RANGE);
        assert_eq!(
            resting(&d2, &later, &now, &live, &live),
            vec![true, true, false, false]
        );
    }

    #[test]
    fn what_a_robot_sees_does_not_grow_with_the_swarm() {
        // The same robot's way among 100 and among 400 robots spread over a square that grows
        // with them (the same density): about as many robots in sight.
        let grid = |side: usize| -> Vec<Pose> {
            (0..side * side)
                .map(|k| Pose::new(0.2 * (k % side) as f64, 0.2 * (k / side) as f64, 0.0))
                .collect()
        };
        let count = |side: usize| {
            let poses = grid(side);
            let n = poses.len();
            let mut tasks = vec![Task::Idle; n];
            tasks[0] = Task::Goto { goal: [0.4, 0.4] };
            let d = directive(&poses, tasks);
            let s = sights(&d, &poses, SIGHT_RANGE);
            (
                s[0].seen.len(),
                s.iter().map(|x| x.seen.len()).sum::<usize>(),
            )
        };
        let (small, small_total) = count(10);
        let (large, large_total) = count(20);
        assert_eq!(small, large);
        // Every other robot is idle and sees itself: the total grows by one per robot.
        assert_eq!(large_total - small_total, 300);
    }
}
