//! Re-planning for lost robots: `Plan::without` keeps every robot's slot and re-grows a spanning
//! tree over the slots reachable from the root; the schedule drops a lost robot's pairs, never moves an
//! assembly holding it, and returns to the full plan when it comes back.

use proptest::prelude::*;
use puzzle_coordinator::{PlanOptions, Schedule, ScheduleSettings, plan};
use puzzle_shared::{Goal, GoalLayout, Pose, RobotKind, Task};

mod common;
use common::{body, spread};

fn schedule_for(goal: &Goal, starts: &[Pose], kinds: Vec<RobotKind>) -> Schedule {
    let p = plan(
        goal,
        starts,
        &body(),
        &PlanOptions {
            root_robot: Some(0),
            ..PlanOptions::default()
        },
    )
    .unwrap();
    Schedule::new(goal.clone(), p, kinds, body(), ScheduleSettings::default())
}

/// The pairs form a spanning tree of exactly `slots` (order aside: the schedule starts a pair only
/// once it touches what is built, so a pair listed early simply waits).
fn tree_reaches(pairs: &[(usize, usize)], root: usize, slots: &[usize]) -> bool {
    if pairs.len() + 1 != slots.len().max(1) || !slots.contains(&root) && !slots.is_empty() {
        return false;
    }
    let mut reached = vec![root];
    let mut grew = true;
    while grew {
        grew = false;
        for &(a, b) in pairs {
            for (x, y) in [(a, b), (b, a)] {
                if reached.contains(&x) && !reached.contains(&y) {
                    reached.push(y);
                    grew = true;
                }
            }
        }
    }
    reached.sort();
    let mut want = slots.to_vec();
    want.sort();
    reached == want
}

#[test]
fn a_lost_corner_of_a_mesh_leaves_an_l_of_three() {
    let goal = Goal::generate(&GoalLayout::Mesh { rows: 2, cols: 2 }, 0.05);
    let starts = spread(&goal);
    let full = plan(&goal, &starts, &body(), &PlanOptions::default()).unwrap();
    let root = full.robot_of[full.root_slot];
    let lost_robot = (0..4).find(|&r| r != root).unwrap();
    let mut lost = vec![false; 4];
    lost[lost_robot] = true;
    let (reduced, kept) = full.without(&goal, &body(), &lost, root).unwrap();
    assert_eq!(kept.len(), 3);
    assert!(!kept.contains(&full.slot_of[lost_robot]));
    assert_eq!(reduced.pairs.len(), 2);
    assert_eq!(reduced.slot_of, full.slot_of, "every robot keeps its slot");
    let pairs: Vec<_> = reduced.pairs.iter().map(|p| (p.slot_a, p.slot_b)).collect();
    assert!(tree_reaches(&pairs, reduced.root_slot, &kept), "{pairs:?}");
}

#[test]
fn a_lost_middle_of_a_line_cuts_it_and_the_root_side_forms() {
    let goal = Goal::generate(&GoalLayout::Line { n: 4 }, 0.05);
    let starts = spread(&goal);
    let full = plan(
        &goal,
        &starts,
        &body(),
        &PlanOptions {
            root_robot: Some(0),
            ..PlanOptions::default()
        },
    )
    .unwrap();
    let root_slot = full.slot_of[0];
    // Lose the robot in the slot next to the root's, towards the longer side.
    let middle = if root_slot <= 1 {
        root_slot + 1
    } else {
        root_slot - 1
    };
    let mut lost = vec![false; 4];
    lost[full.robot_of[middle]] = true;
    let (reduced, kept) = full.without(&goal, &body(), &lost, 0).unwrap();
    assert!(kept.contains(&root_slot) && !kept.contains(&middle));
    for p in &reduced.pairs {
        assert!(kept.contains(&p.slot_a) && kept.contains(&p.slot_b));
    }
    assert_eq!(reduced.pairs.len(), kept.len() - 1);
}

#[test]
fn the_schedule_drops_a_lost_robot_and_takes_it_back() {
    let goal = Goal::generate(&GoalLayout::Mesh { rows: 2, cols: 2 }, 0.05);
    let starts = spread(&goal);
    let kinds = vec![
        RobotKind::Pilot,
        RobotKind::NonPilot,
        RobotKind::NonPilot,
        RobotKind::NonPilot,
    ];
    let mut s = schedule_for(&goal, &starts, kinds);
    let all = vec![true; 4];
    let d = s.update(&starts, 0, &[], &all);
    let mover = (0..4)
        .find(|&r| matches!(d.tasks[r], Task::Dock { .. }))
        .expect("a pair starts");
    assert_eq!(s.plan().pairs.len(), 3);

    // The mover's agent is lost: its pair stops, it is left out, nobody docks to it.
    let mut live = all.clone();
    live[mover] = false;
    let d = s.update(&starts, 1, &[], &live);
    assert_eq!(s.left_out(), vec![mover]);
    assert_eq!(s.plan().pairs.len(), 2);
    assert!(!s.busy()[mover]);
    assert!(!matches!(d.tasks[mover], Task::Dock { .. }));
    for t in &d.tasks {
        if let Task::Dock { partner, .. } = t {
            assert_ne!(*partner, mover, "no pair with a lost robot");
        }
    }
    assert!(!s.is_complete());

    // Back: the full plan again.
    s.update(&starts, 2, &[], &all);
    assert!(s.left_out().is_empty());
    assert_eq!(s.plan().pairs.len(), 3);
}

#[test]
fn an_assembly_holding_a_lost_robot_never_moves() {
    // Robots 0 and 1 coupled at their goal slots (a line of two), 2 and 3 far away; robot 1's
    // agent is lost. No task may move the assembly {0, 1}.
    let goal = Goal::generate(&GoalLayout::Line { n: 4 }, 0.05);
    let mut poses = spread(&goal);
    poses[0] = goal.poses[0];
    poses[1] = goal.poses[1];
    let kinds = vec![RobotKind::NonPilot; 4];
    let mut s = schedule_for(&goal, &poses, kinds);
    let live = vec![true, false, true, true];
    for tick in 0..5 {
        let d = s.update(&poses, tick, &[], &live);
        assert!(
            d.assemblies.iter().any(|a| a == &vec![0, 1]),
            "{:?}",
            d.assemblies
        );
        assert!(
            !matches!(d.tasks[0], Task::Dock { .. } | Task::Follow { .. }),
            "tick {tick}: {:?}",
            d.tasks
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Any set of lost robots on any mesh: the kept slots are connected through touching
    /// neighbours, the new tree spans exactly them from the root, and robots keep their slots.
    #[test]
    fn without_spans_what_is_kept(rows in 1usize..4, cols in 2usize..4, mask in any::<u16>()) {
        let goal = Goal::generate(&GoalLayout::Mesh { rows, cols }, 0.05);
        let n = goal.len();
        let starts = spread(&goal);
        let full = plan(&goal, &starts, &body(), &PlanOptions { root_robot: Some(0), ..PlanOptions::default() }).unwrap();
        let lost: Vec<bool> = (0..n).map(|r| r != 0 && mask & (1 << r) != 0).collect();
        let (reduced, kept) = full.without(&goal, &body(), &lost, 0).unwrap();
        prop_assert_eq!(&reduced.slot_of, &full.slot_of);
        prop_assert!(kept.iter().all(|&s| !lost[full.robot_of[s]]));
        let pairs: Vec<_> = reduced.pairs.iter().map(|p| (p.slot_a, p.slot_b)).collect();
        prop_assert!(tree_reaches(&pairs, full.slot_of[0], &kept), "{:?} over {:?}", pairs, kept);
    }
}
