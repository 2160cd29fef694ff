//! The parallel schedule: pairs that may start start together, never two movers on overlapping
//! lanes nor a slot before the slots it would wall in; a mover that makes no progress is
//! re-planned (another robot takes its slot) and the stall is reported.

use puzzle_coordinator::{Directive, Plan, PlanOptions, Schedule, ScheduleSettings, plan};
use puzzle_shared::{Goal, GoalLayout, Pose, RobotKind, Task};

mod common;
use common::{body, spread};

fn schedule_with_root(goal: &Goal, starts: &[Pose], root: usize) -> Schedule {
    schedule_of_kinds(goal, starts, root, vec![RobotKind::NonPilot; goal.len()])
}

fn schedule_of_kinds(goal: &Goal, starts: &[Pose], root: usize, kinds: Vec<RobotKind>) -> Schedule {
    let p = plan(
        goal,
        starts,
        &body(),
        &PlanOptions {
            root_robot: Some(root),
            ..PlanOptions::default()
        },
    )
    .unwrap();
    Schedule::new(goal.clone(), p, kinds, body(), ScheduleSettings::default())
}

/// Robots 0 and 1 pilots at `pilot_slots`, 2 and 3 non-pilots, the goal grown from robot 0.
fn two_pilots_rooted_at_the_first(
    goal: Goal,
    starts: &[Pose],
    pilot_slots: Vec<usize>,
) -> (Plan, Schedule) {
    let kinds = vec![
        RobotKind::Pilot,
        RobotKind::Pilot,
        RobotKind::NonPilot,
        RobotKind::NonPilot,
    ];
    let options = PlanOptions {
        root_robot: Some(0),
        pilots: kinds.iter().map(|k| *k == RobotKind::Pilot).collect(),
        pilot_slots,
        ..PlanOptions::default()
    };
    let p = plan(&goal, starts, &body(), &options).unwrap();
    let s = Schedule::new(goal, p.clone(), kinds, body(), ScheduleSettings::default());
    (p, s)
}

/// A line of four grown from pilot 0, pilot 1's slot the third: robots 0–3 start at `starts`
/// (robots 2 and 3 non-pilots).
fn line_of_four_with_pilot_1_third(starts: &[Pose; 4]) -> (Goal, Plan, Schedule) {
    let goal = Goal::generate(&GoalLayout::Line { n: 4 }, 0.05);
    let (p, s) = two_pilots_rooted_at_the_first(goal.clone(), starts, vec![0, 2]);
    (goal, p, s)
}

/// Robot `r`'s dock reported blocked by the root (robot 0) whenever `tasks` give it one: it
/// stands idle, its own pair given up each time.
fn blocked_by_the_root(tasks: &[Task], r: usize) -> Vec<(usize, Vec<usize>)> {
    if matches!(tasks[r], Task::Dock { .. }) {
        vec![(r, vec![0])]
    } else {
        Vec::new()
    }
}

fn movers(tasks: &[Task]) -> Vec<usize> {
    (0..tasks.len())
        .filter(|&r| matches!(tasks[r], Task::Dock { .. }))
        .collect()
}

#[test]
fn a_line_docks_at_both_ends_of_its_root_at_once() {
    let goal = Goal::generate(&GoalLayout::Line { n: 5 }, 0.05);
    let starts = spread(&goal);
    // Robot 2 starts near the middle slot: the root, with a slot on each side.
    let mut s = schedule_with_root(&goal, &starts, 2);
    let d = s.update(&starts, 0, &[], &[true; 5]);
    let m = movers(&d.tasks);
    assert_eq!(
        m.len(),
        2,
        "both neighbours of the root dock at once: {:?}",
        d.tasks
    );
    // Each arrives from its own end of the line, so their lanes do not overlap.
    let approaches: Vec<i8> = m
        .iter()
        .map(|&r| match d.tasks[r] {
            Task::Dock { approach, .. } => approach,
            _ => unreachable!(),
        })
        .collect();
    assert_ne!(approaches[0], 0);
    assert_eq!(approaches[0], -approaches[1], "{:?}", d.tasks);
}

#[test]
fn neighbouring_rows_never_dock_side_by_side_and_rows_two_apart_do() {
    // A 4 × 1 column across the heading: every slot beside the next.
    let goal = Goal::generate(&GoalLayout::Mesh { rows: 4, cols: 1 }, 0.05);
    let starts = spread(&goal);
    let mut s = schedule_with_root(&goal, &starts, 1);
    let d = s.update(&starts, 0, &[], &[true; 4]);
    let m = movers(&d.tasks);
    // Slots 0 and 2 both touch the root but lie in the rows beside it on each side, two rows
    // apart from each other: both may go.
    assert_eq!(m.len(), 2, "{:?}", d.tasks);
    for pair in m.windows(2) {
        let rows = |r: usize| s.plan().slot_of[r] as i64;
        assert!((rows(pair[0]) - rows(pair[1])).abs() >= 2, "{m:?}");
    }
}

#[test]
fn a_mover_that_makes_no_progress_hands_its_slot_to_another_robot() {
    let goal = Goal::generate(&GoalLayout::Mesh { rows: 2, cols: 2 }, 0.05);
    let starts = spread(&goal);
    let mut s = schedule_with_root(&goal, &starts, 0);
    let live = [true; 4];
    let d = s.update(&starts, 0, &[], &live);
    let stuck = movers(&d.tasks);
    assert!(!stuck.is_empty());
    let slot = s.plan().slot_of[stuck[0]];
    // Nobody moves: after the stall time the pair is given up and re-planned.
    let limit = ScheduleSettings::default().stall_ticks;
    for tick in 1..=limit + 5 {
        s.update(&starts, tick, &[], &live);
    }
    let stall = s
        .stalls()
        .iter()
        .find(|st| st.mover == stuck[0])
        .expect("the stall is reported");
    assert_eq!(stall.reason, "no progress");
    let other = stall.swapped_with.expect("another robot takes the slot");
    assert_ne!(other, stuck[0]);
    assert_eq!(s.plan().slot_of[other], slot);
    // And that robot is the one sent to dock there.
    let d = s.update(&starts, limit + 6, &[], &live);
    assert!(matches!(d.tasks[other], Task::Dock { .. }), "{:?}", d.tasks);
}

#[test]
fn a_mover_that_closes_in_is_not_a_stall() {
    let goal = Goal::generate(&GoalLayout::Line { n: 2 }, 0.05);
    let mut poses = spread(&goal);
    let mut s = schedule_with_root(&goal, &poses, 0);
    let live = [true; 2];
    let d = s.update(&poses, 0, &[], &live);
    assert_eq!(movers(&d.tasks), vec![1]);
    // Robot 1 drives slowly but steadily toward its slot behind robot 0 (stopping short of it).
    let start = poses[1];
    let target = Pose::new(poses[0].x - 0.05, poses[0].y, 0.0);
    let limit = ScheduleSettings::default().stall_ticks;
    let ticks = 3 * limit;
    for tick in 1..=ticks {
        let f = 0.95 * tick as f64 / ticks as f64;
        poses[1] = Pose::new(start.x + (target.x - start.x) * f, start.y, 0.0);
        s.update(&poses, tick, &[], &live);
    }
    assert!(s.stalls().is_empty(), "{:?}", s.stalls());
}

#[test]
fn a_robot_caught_on_the_goal_where_it_has_no_contact_lets_go_and_its_pair_starts_again() {
    // A 3-robot line with the root in front: robot 1 is in its slot behind the root, robot 2
    // (whose slot is behind robot 1) came in beside the root and latched onto its side, where
    // the line has no contact.
    let goal = Goal::generate(&GoalLayout::Line { n: 3 }, 0.05);
    let starts = spread(&goal);
    let mut s = schedule_with_root(&goal, &starts, 0);
    assert_eq!(s.plan().slot_of, vec![0, 1, 2]);
    let poses = [
        starts[0],
        starts[0].compose(&Pose::new(-0.05, 0.0, 0.0)),
        starts[0].compose(&Pose::new(0.0, 0.05, 0.0)),
    ];
    let live = [true; 3];
    let d = s.update(&poses, 0, &[], &live);
    let caught =
        |d: &puzzle_coordinator::Directive, r: usize| d.conn.iter().any(|c| c.a == r || c.b == r);
    assert!(caught(&d, 2), "the side latch is detected: {:?}", d.conn);
    assert_eq!(s.pairs_done(), 1, "robot 1's pair is made");
    assert_eq!(
        s.strays(&d),
        vec![2],
        "only the misplaced robot is released"
    );
    // While it backs away its latch is left out of C_conn, so it is a free robot again, and once
    // it has parted its own pair starts.
    let d = s.update(&poses, 1, &[], &live);
    assert!(!caught(&d, 2), "{:?}", d.conn);
    assert!(caught(&d, 1), "robot 1 stays coupled: {:?}", d.conn);
    assert!(matches!(d.tasks[2], Task::Clear { .. }), "{:?}", d.tasks[2]);
    let apart = [poses[0], poses[1], starts[2]];
    let d = s.update(&apart, 2, &[], &live);
    assert!(s.strays(&d).is_empty());
    assert!(
        matches!(d.tasks[2], Task::Dock { partner: 1, .. }),
        "{:?}",
        d.tasks[2]
    );
}

/// A line of four grown from robot 0, with robots 2 (a pilot) and 3 coupled side by side (no
/// contact of this goal) off the root: the schedule after its first tick, the starts, that
/// tick's directive and the mover of a pair outside the unit.
fn line_of_four_with_a_unit_off_the_root() -> (Schedule, Vec<Pose>, Directive, usize) {
    let goal = Goal::generate(&GoalLayout::Line { n: 4 }, 0.05);
    let mut starts = spread(&goal);
    starts[3] = starts[2].compose(&Pose::new(0.0, 0.05, 0.0));
    let mut kinds = vec![RobotKind::NonPilot; 4];
    kinds[2] = RobotKind::Pilot;
    let mut s = schedule_of_kinds(&goal, &starts, 0, kinds);
    let d = s.update(&starts, 0, &[], &[true; 4]);
    assert_eq!(d.assemblies, vec![vec![2, 3]], "{d:?}");
    let mover = *movers(&d.tasks)
        .iter()
        .find(|&&m| m != 2 && m != 3)
        .unwrap_or_else(|| panic!("a pair outside the unit starts: {:?}", d.tasks));
    (s, starts, d, mover)
}

/// A pilot and the non-pilot holding it, waiting for their turn, stand in a mover's way: the
/// two drive out of it together, the non-pilot leading straight along its own heading, away from
/// the mover's goal pose.
#[test]
fn a_waiting_unit_in_a_movers_way_drives_out_of_it() {
    let (mut s, starts, _, mover) = line_of_four_with_a_unit_off_the_root();
    let live = [true; 4];
    let d = s.update(&starts, 1, &[(mover, vec![2])], &live);
    let Task::Clear { goal: to } = d.tasks[3] else {
        panic!("the non-pilot leads the unit out: {:?}", d.tasks);
    };
    assert_eq!(d.tasks[2], Task::Follow { leader: 3 });
    // Along its own heading (θ = 0 here), 0.2 m.
    let step = Pose::new(to[0], to[1], 0.0).position() - starts[3].position();
    assert!(
        step.y.abs() < 1e-9 && (step.x.abs() - 0.2).abs() < 1e-9,
        "{step:?}"
    );
}

/// Two movers that make no progress, with no free robot to take over either slot, do not both
/// start again at once (two movers in each other's way would stall so for good): one goes on,
/// the other waits while it does.
#[test]
fn two_stalled_movers_with_no_one_to_swap_in_take_turns() {
    let goal = Goal::generate(&GoalLayout::Line { n: 3 }, 0.05);
    let starts = spread(&goal);
    let mut s = schedule_with_root(&goal, &starts, 1);
    let live = [true; 3];
    let d = s.update(&starts, 0, &[], &live);
    assert_eq!(movers(&d.tasks).len(), 2, "{:?}", d.tasks);
    // Nobody moves.
    let limit = ScheduleSettings::default().stall_ticks;
    let mut d = d;
    for tick in 1..=limit + 5 {
        d = s.update(&starts, tick, &[], &live);
    }
    let stalled: Vec<_> = s
        .stalls()
        .iter()
        .filter(|st| st.reason == "no progress")
        .collect();
    assert_eq!(stalled.len(), 2, "{:?}", s.stalls());
    assert!(stalled.iter().all(|st| st.swapped_with.is_none()));
    assert_eq!(
        movers(&d.tasks).len(),
        1,
        "one at a time now: {:?}",
        d.tasks
    );
}

#[test]
fn the_robot_next_in_line_waits_in_its_lane_behind_the_mover_ahead_facing_its_slot() {
    let goal = Goal::generate(&GoalLayout::Line { n: 5 }, 0.05);
    let starts = spread(&goal);
    let mut s = schedule_with_root(&goal, &starts, 2);
    let p = s.plan().clone();
    // The root on its slot (so the goal's frame is the world's), the root's two neighbours on
    // their lanes 0.12 m out, the two ends' robots far off to the side.
    let root_slot = p.slot_of[2];
    let out_of = |slot: usize| {
        let g = goal.poses[slot];
        let side = (g.position() - goal.poses[root_slot].position()).dot(&g.heading());
        if side >= 0.0 { 1.0 } else { -1.0 }
    };
    let poses: Vec<Pose> = (0..5)
        .map(|r| {
            let slot = p.slot_of[r];
            let g = goal.poses[slot];
            let hops = (slot as i64 - root_slot as i64).abs();
            match hops {
                0 => g,
                1 => g.compose(&Pose::new(out_of(slot) * 0.12, 0.0, 0.0)),
                _ => Pose::new(g.x + out_of(slot) * 0.3, 0.6, 1.0),
            }
        })
        .collect();
    let d = s.update(&poses, 0, &[], &[true; 5]);
    assert_eq!(movers(&d.tasks).len(), 2, "{:?}", d.tasks);
    let side = body().side;
    for slot in [0, goal.len() - 1] {
        let r = p.robot_of[slot];
        let Task::Wait {
            goal: at,
            heading,
            approach,
        } = d.tasks[r]
        else {
            panic!(
                "robot {r} (slot {slot}) should wait in its lane: {:?}",
                d.tasks[r]
            );
        };
        let g = goal.poses[slot];
        let at = puzzle_shared::Vec2::new(at[0], at[1]);
        let local = g.inverse_transform_point(at);
        assert!(local.y.abs() < 1e-9, "on its slot's axis: {local:?}");
        assert!(
            (heading - g.theta).abs() < 1e-9,
            "facing as its slot: {heading}"
        );
        assert_eq!(approach, p.approach[slot], "arriving by its planned lane");
        // On the side its lane arrives from, at least 0.17 m out (past its corridor's entry).
        assert!(-f64::from(approach) * local.x >= 0.17 - 1e-9, "{local:?}");
        // Behind the mover ahead, a body and a half clear of it and of every other body.
        for (o, q) in poses.iter().enumerate().filter(|&(o, _)| o != r) {
            let gap = (q.position() - at).norm();
            assert!(gap >= 1.5 * side - 1e-9, "robot {o} only {gap} m away");
        }
        let ahead = p.robot_of[if slot == 0 { 1 } else { slot - 1 }];
        let beyond = (at - poses[ahead].position()).dot(&g.heading()) * -f64::from(approach);
        assert!(
            beyond > 0.0,
            "the queue is behind robot {ahead}, not between it and its slot"
        );
    }
}

#[test]
fn two_robots_coupled_by_accident_off_the_goal_let_go_and_back_apart() {
    // A 4-robot line grown from robot 0; robots 2 and 3 latched onto each other out in the open,
    // far from the root, as two robots in a crowd can.
    let goal = Goal::generate(&GoalLayout::Line { n: 4 }, 0.05);
    let starts = spread(&goal);
    let mut s = schedule_with_root(&goal, &starts, 0);
    let far = Pose::new(0.0, 0.8, 0.0);
    let poses = [
        starts[0],
        starts[1],
        far,
        far.compose(&Pose::new(0.05, 0.0, 0.0)),
    ];
    let live = [true; 4];
    let caught = |d: &puzzle_coordinator::Directive| {
        d.conn
            .iter()
            .any(|c| (c.a == 2 && c.b == 3) || (c.a == 3 && c.b == 2))
    };
    let d = s.update(&poses, 0, &[], &live);
    assert!(
        caught(&d),
        "the accidental latch is seen first: {:?}",
        d.conn
    );
    let mut released = s.strays(&d);
    released.sort_unstable();
    assert_eq!(
        released,
        vec![2, 3],
        "both robots of the stray assembly are released"
    );
    // Next tick their latch is left out of C_conn and each backs away from the other.
    let d = s.update(&poses, 1, &[], &live);
    assert!(!caught(&d), "{:?}", d.conn);
    for (r, o) in [(2, 3), (3, 2)] {
        let Task::Clear { goal: g } = d.tasks[r] else {
            panic!("robot {r} should back away: {:?}", d.tasks[r]);
        };
        let g = puzzle_shared::Vec2::new(g[0], g[1]);
        let before = (poses[r].position() - poses[o].position()).norm();
        assert!(
            (g - poses[o].position()).norm() > before,
            "robot {r} backs away from robot {o}: goal {g:?}"
        );
    }
}

/// Two robots latched flush side by side cannot back apart sideways (a unicycle has to turn
/// first, and its neighbour is in the way): they slide past each other along their headings,
/// in opposite directions whichever way each faces.
#[test]
fn two_robots_latched_side_by_side_slide_apart_along_their_headings() {
    let goal = Goal::generate(&GoalLayout::Line { n: 4 }, 0.05);
    let starts = spread(&goal);
    let live = [true; 4];
    let far = Pose::new(0.0, 0.8, 0.0);
    for beside in [
        Pose::new(0.0, 0.05, 0.0),
        Pose::new(0.0, 0.05, std::f64::consts::PI),
    ] {
        let mut s = schedule_with_root(&goal, &starts, 0);
        let poses = [starts[0], starts[1], far, far.compose(&beside)];
        let d = s.update(&poses, 0, &[], &live);
        assert!(
            d.conn
                .iter()
                .any(|c| c.a.min(c.b) == 2 && c.a.max(c.b) == 3),
            "the two latch side by side: {:?}",
            d.conn
        );
        let d = s.update(&poses, 1, &[], &live);
        let mut moves = Vec::new();
        for r in [2, 3] {
            let Task::Clear { goal: g } = d.tasks[r] else {
                panic!("robot {r} should back away: {:?}", d.tasks[r]);
            };
            let step = puzzle_shared::Vec2::new(g[0], g[1]) - poses[r].position();
            let h = poses[r].heading();
            assert!(
                (step.x * h.y - step.y * h.x).abs() < 1e-9 && step.norm() > 0.04,
                "robot {r} backs off along its own heading: step {step:?}, heading {h:?}"
            );
            moves.push(step);
        }
        assert!(
            moves[0].dot(&moves[1]) < 0.0,
            "the two slide past each other, not off together: {moves:?} (beside {beside:?})"
        );
    }
}

/// While pairs remain and nothing executes, the schedule says which pair waits and why: here
/// two robots that latched onto each other out in the open never part (nobody moves in this
/// test), so they let go again and again and the goal's pairs never start.
#[test]
fn a_swarm_where_nothing_executes_reports_the_waiting_pair_and_why() {
    let goal = Goal::generate(&GoalLayout::Line { n: 3 }, 0.05);
    let starts = spread(&goal);
    let settings = ScheduleSettings::default();
    let mut s = schedule_with_root(&goal, &starts, 0);
    let far = Pose::new(0.0, 0.8, 0.0);
    let poses = [starts[0], far, far.compose(&Pose::new(0.05, 0.0, 0.0))];
    let live = [true; 3];
    for tick in 0..=settings.stall_ticks {
        let d = s.update(&poses, tick, &[], &live);
        assert!(movers(&d.tasks).is_empty(), "tick {tick}: {:?}", d.tasks);
    }
    assert!(s.stalls().is_empty(), "not yet: {:?}", s.stalls());
    s.update(&poses, settings.stall_ticks + 1, &[], &live);
    let [stall] = s.stalls() else {
        panic!("one idle stall: {:?}", s.stalls());
    };
    assert_eq!(stall.reason, "idle");
    assert_eq!(stall.why, "a robot of it is letting go of another");
    assert!(
        [stall.mover, stall.anchor].contains(&1),
        "the waiting pair holds robot 1: {stall:?}"
    );
    assert_eq!(stall.blockers, vec![1, 2]);
}

/// A robot already moving (the crowd spreading out from the goal) that a blocked mover names
/// steps off the mover's lane: that order outranks spreading out, or a robot sent out again
/// every time its last order ran out is never free when it is asked.
#[test]
fn a_spreading_robot_in_a_blocked_movers_way_steps_off_its_lane() {
    let goal = Goal::generate(&GoalLayout::Line { n: 9 }, 0.05);
    let mut starts = spread(&goal);
    // Robot 8, far down the build order, starts crowded against robot 7.
    starts[8] = starts[7].compose(&Pose::new(0.0, 0.08, 0.0));
    let p = plan_from_robot_4(&goal, &starts);
    // Nobody waits in line here (no staging): every idle robot outside only spreads out.
    let settings = ScheduleSettings {
        stage_out: 0.0,
        ..ScheduleSettings::default()
    };
    let kinds = vec![RobotKind::NonPilot; 9];
    let mut s = Schedule::new(goal.clone(), p, kinds, body(), settings);
    let live = [true; 9];
    let d = s.update(&starts, 0, &[], &live);
    let Task::Clear { goal: spreading } = d.tasks[8] else {
        panic!("a crowded robot spreads out: {:?}", d.tasks[8]);
    };
    assert!(movers(&d.tasks).contains(&5), "{:?}", d.tasks);
    let d = s.update(&starts, 1, &[(5, vec![8])], &live);
    let Task::Clear { goal: aside } = d.tasks[8] else {
        panic!("the blocker moves: {:?}", d.tasks[8]);
    };
    assert_ne!(aside, spreading);
    // Across the mover's lane (its slot faces θ = 0: across is y), 0.2 m.
    let step = Pose::new(aside[0], aside[1], 0.0).position() - starts[8].position();
    assert!(
        step.x.abs() < 1e-9 && (step.y.abs() - 0.2).abs() < 1e-9,
        "{step:?}"
    );
}

/// Robots of one lane queue one behind the other: a queue point taken is not handed out again.
#[test]
fn two_robots_in_one_lanes_queue_wait_apart() {
    let (mut s, starts) = line_of_five_with_a_robot_from_the_side();
    let d = s.update(&starts, 0, &[], &[true; 5]);
    let queued: Vec<[f64; 2]> = d
        .tasks
        .iter()
        .filter_map(|t| match t {
            Task::Wait { goal, .. } => Some(*goal),
            _ => None,
        })
        .collect();
    assert_eq!(queued.len(), 2, "{:?}", d.tasks);
    let apart = Pose::new(queued[0][0], queued[0][1], 0.0).distance(&Pose::new(
        queued[1][0],
        queued[1][1],
        0.0,
    ));
    // A body and a half between them (bodies are 5 cm).
    assert!(apart >= 1.5 * 0.05 - 1e-9, "{queued:?}");
}

/// A line of five from spread starts with robot 3 coming in from the side, root robot 2: two
/// pairs start at once and the two robots left wait in one lane, behind one mover.
fn line_of_five_with_a_robot_from_the_side() -> (Schedule, Vec<Pose>) {
    let goal = Goal::generate(&GoalLayout::Line { n: 5 }, 0.05);
    let mut starts = spread(&goal);
    starts[3] = Pose::new(0.2, 0.15, 0.0);
    (schedule_with_root(&goal, &starts, 2), starts)
}

/// A blocked mover's way stays reserved until its pair may start again: the robot queued
/// behind it keeps its place, so the queue does not reshuffle around a way that is about to be
/// taken again.
#[test]
fn a_blocked_movers_way_stays_clear_of_the_queue_behind_it() {
    let goal = Goal::generate(&GoalLayout::Line { n: 5 }, 0.05);
    let mut starts = spread(&goal);
    // Robot 1 (slot 1) comes in from the side of its lane, whose corridor entry is 15 cm out
    // on the left; robot 0 (slot 0) queues in the same lane behind it.
    starts[1] = Pose::new(-0.2, 0.12, 0.0);
    let mut s = schedule_with_root(&goal, &starts, 2);
    let live = [true; 5];
    let d = s.update(&starts, 0, &[], &live);
    let Task::Wait { goal: queued, .. } = d.tasks[0] else {
        panic!("robot 0 queues: {:?}", d.tasks);
    };
    assert!(movers(&d.tasks).contains(&1), "{:?}", d.tasks);
    let d = s.update(&starts, 1, &[(1, vec![2])], &live);
    assert!(!movers(&d.tasks).contains(&1), "{:?}", d.tasks);
    let Task::Wait { goal: still, .. } = d.tasks[0] else {
        panic!("robot 0 still queues: {:?}", d.tasks);
    };
    assert_eq!(still, queued);
}

/// A lone pilot whose slot has neighbours only at its sides (a column side by side) has no
/// unit to arrive in and no neighbour in front or behind to carry it: a tug docks to its back
/// or its front, never beside it (pushed from its side, the pilot's stopped wheels would turn
/// the pair toward it whatever the pusher steered).
#[test]
fn a_pilot_with_neighbours_only_at_its_sides_gets_a_tug_in_front_or_behind() {
    let goal = Goal {
        poses: (0..4)
            .map(|k| Pose::new(0.0, -0.05 * f64::from(k), 0.0))
            .collect(),
    };
    let starts = vec![
        Pose::new(0.0, 0.0, 0.0),
        Pose::new(0.3, 0.3, 0.5),
        Pose::new(0.3, -0.3, -0.5),
        Pose::new(-0.3, -0.3, 2.0),
    ];
    let (p, mut s) = two_pilots_rooted_at_the_first(goal, &starts, vec![0, 1]);
    assert!(
        p.unit_pair.iter().all(|u| !u),
        "no unit can carry the second pilot: {p:?}"
    );
    let live = [true; 4];
    let tug = (0..50).find_map(|tick| {
        let d = s.update(&starts, tick, &[], &live);
        d.tasks.iter().enumerate().find_map(|(r, t)| match t {
            Task::Dock {
                partner: 1,
                relative,
                ..
            } => Some((r, *relative)),
            _ => None,
        })
    });
    let Some((r, relative)) = tug else {
        panic!("nobody goes to carry pilot 1: {:?}", s.stalls());
    };
    assert!(r >= 2, "a non-pilot carries it: robot {r}");
    assert!(
        relative.y.abs() < 1e-9 && (relative.x.abs() - 0.05).abs() < 1e-9,
        "in front of the pilot or behind it, not beside: {relative:?}"
    );
}

/// A lone pilot whose helper finds the pilot's face walled by a body that will not step aside
/// (here the root, beside it) drives straight along its own heading, away from that body: it
/// cannot turn in place, and the sideways step a free robot in the way takes would not move it.
#[test]
fn a_lone_pilot_walled_in_by_the_root_drives_out_along_its_heading() {
    // Pilot 1 stands beside the root, a little ahead of it, heading as it does.
    let starts = [
        Pose::new(0.0, 0.0, 0.0),
        Pose::new(0.03, 0.06, 0.0),
        Pose::new(0.4, -0.3, 1.0),
        Pose::new(-0.4, -0.3, 2.0),
    ];
    let (_, _, mut s) = line_of_four_with_pilot_1_third(&starts);
    let live = [true; 4];
    let d = s.update(&starts, 0, &[], &live);
    let helper = (2..4)
        .find(|&r| matches!(d.tasks[r], Task::Dock { partner: 1, .. }))
        .unwrap_or_else(|| panic!("a non-pilot goes to hold pilot 1: {:?}", d.tasks));
    let d = s.update(&starts, 1, &[(helper, vec![0, 1])], &live);
    let Task::Clear { goal: to } = d.tasks[1] else {
        panic!("the walled pilot drives out: {:?}", d.tasks);
    };
    let step = Pose::new(to[0], to[1], 0.0).position() - starts[1].position();
    assert!(
        step.y.abs() < 1e-9 && (step.x - 0.2).abs() < 1e-9,
        "forward along its heading, away from the root: {step:?}"
    );
    assert!(
        matches!(d.tasks[0], Task::Idle | Task::Hold),
        "the root stays: {:?}",
        d.tasks
    );
    assert_eq!(s.stalls().last().map(|st| st.reason), Some("blocked"));
}

/// The line of four of [`line_of_four_with_pilot_1_third`], pilot 1 12 cm from the root, after
/// its first tick: the schedule, the starts, the non-pilot that goes to hold pilot 1 and where
/// it holds it (its pose relative to the pilot).
fn pilot_1_and_its_helper() -> (Schedule, [Pose; 4], usize, Pose) {
    let starts = [
        Pose::new(0.0, 0.0, 0.0),
        Pose::new(0.03, 0.12, 0.0),
        Pose::new(0.4, -0.3, 1.0),
        Pose::new(-0.4, -0.3, 2.0),
    ];
    let (_, _, mut s) = line_of_four_with_pilot_1_third(&starts);
    let d = s.update(&starts, 0, &[], &[true; 4]);
    let Some((helper, relative)) = (2..4).find_map(|r| match d.tasks[r] {
        Task::Dock {
            partner: 1,
            relative,
            ..
        } => Some((r, relative)),
        _ => None,
    }) else {
        panic!("a non-pilot goes to hold pilot 1: {:?}", d.tasks);
    };
    (s, starts, helper, relative)
}

/// A helper whose dock to its lone pilot makes no progress (it stands 9 cm out, turned 1.3 rad
/// off its axis) backs off along its approach before it tries again, and the pilot, 12 cm from
/// the root, drives out along its heading away from it.
#[test]
fn a_helper_that_makes_no_progress_backs_off_and_its_pilot_drives_away_from_the_root() {
    let (mut s, starts, helper, relative) = pilot_1_and_its_helper();
    let live = [true; 4];
    let target = starts[1].compose(&relative);
    let mut poses = starts;
    poses[helper] = target.compose(&Pose::new(-0.09, 0.0, 1.3));
    let limit = ScheduleSettings::default().stall_ticks;
    let mut tick = 1;
    let mut d = s.update(&poses, tick, &[], &live);
    while s.stalls().iter().all(|st| st.reason != "no progress") && tick <= limit + 5 {
        tick += 1;
        d = s.update(&poses, tick, &[], &live);
    }
    let stall = s.stalls().last().cloned();
    assert!(
        stall.as_ref().is_some_and(|st| st.mover == helper),
        "{:?}",
        s.stalls()
    );
    let Task::Clear { goal: back } = d.tasks[helper] else {
        panic!("the helper backs off: {:?}", d.tasks);
    };
    let out = target.position() - starts[1].position();
    let want = target.position() + out / out.norm() * 0.15;
    let back = Pose::new(back[0], back[1], 0.0).position();
    assert!((back - want).norm() < 1e-9, "{back:?} against {want:?}");
    let Task::Clear { goal: to } = d.tasks[1] else {
        panic!("the pilot drives away from the root: {:?}", d.tasks);
    };
    let step = Pose::new(to[0], to[1], 0.0).position() - starts[1].position();
    assert!(
        step.y.abs() < 1e-9 && (step.x - 0.2).abs() < 1e-9,
        "{step:?}"
    );
    // It does not start again where it stands before it has backed off.
    for t in tick + 1..tick + 100 {
        let d = s.update(&poses, t, &[], &live);
        assert!(
            !matches!(d.tasks[helper], Task::Dock { .. }),
            "{t}: {:?}",
            d.tasks
        );
    }
}

/// A helper that makes no progress where the root stands in the room it lines up in, 20 cm
/// behind the pilot (farther than the bodies beside a pilot), backs off and the pilot drives
/// away from the root along its heading: the helper had no room to hold it by. So it does when
/// another robot takes the helper's slot over: the pilot would stand where it is all the same.
#[test]
fn a_pilot_whose_helper_has_no_room_to_line_up_drives_away_from_what_fills_it() {
    let (mut s, starts, helper, relative) = pilot_1_and_its_helper();
    let live = [true; 4];
    // The pilot stands so that the root is 15 cm out beyond the face the helper holds.
    let face = relative.position();
    let to_face = face / face.norm();
    let mut poses = starts;
    let at = -(face + to_face * 0.15);
    poses[1] = Pose::new(at.x, at.y, 0.0);
    assert!(poses[1].distance(&poses[0]) > 0.19);
    poses[helper] = poses[1]
        .compose(&relative)
        .compose(&Pose::new(-0.09, 0.0, 1.3));
    // The other non-pilot's own dock is blocked whenever it starts, so it is free to take the
    // helper's slot over when the helper stalls.
    let other = 5 - helper;
    let limit = ScheduleSettings::default().stall_ticks;
    let mut tick = 1;
    let mut d = s.update(&poses, tick, &[], &live);
    while s.stalls().iter().all(|st| st.reason != "no progress") && tick <= limit + 5 {
        tick += 1;
        d = s.update(&poses, tick, &blocked_by_the_root(&d.tasks, other), &live);
    }
    let stall = s.stalls().iter().find(|st| st.reason == "no progress");
    assert_eq!(
        stall.map(|st| (st.mover, st.swapped_with)),
        Some((helper, Some(other))),
        "the helper stalls and the other non-pilot takes its slot over: {:?}",
        s.stalls()
    );
    let Task::Clear { goal: to } = d.tasks[1] else {
        panic!(
            "the pilot drives away from the root: {:?} {:?}",
            d.tasks,
            s.stalls()
        );
    };
    let step = Pose::new(to[0], to[1], 0.0).position() - poses[1].position();
    assert!(
        step.y.abs() < 1e-9 && (step.x.abs() - 0.2).abs() < 1e-9,
        "along its heading: {step:?}"
    );
    let away = poses[1].position() - poses[0].position();
    assert!(step.dot(&away) > 0.0, "away from the root: {step:?}");
}

/// The line of four of [`line_of_four_with_pilot_1_third`] with pilot 1 and its carrier standing
/// coupled as their unit, `out` metres from the root across the line (heading across it): the
/// schedule, the poses, the carrier and the other non-pilot.
fn unit_of_pilot_1_at(out: f64) -> (Schedule, [Pose; 4], usize, usize) {
    let starts = [
        Pose::new(0.0, 0.0, 0.0),
        Pose::new(0.3, 0.3, 0.5),
        Pose::new(0.3, -0.3, -0.5),
        Pose::new(-0.4, -0.3, 2.0),
    ];
    let (goal, p, s) = line_of_four_with_pilot_1_third(&starts);
    let k = p
        .unit_pair
        .iter()
        .position(|&u| u)
        .expect("pilot 1 arrives in a unit");
    let (pilot_slot, carrier_slot) = (
        p.slot_of[1],
        p.pairs[k].slot_b + p.pairs[k].slot_a - p.slot_of[1],
    );
    let carrier = p.robot_of[carrier_slot];
    let mut poses = starts;
    poses[1] = Pose::new(0.0, -out, std::f64::consts::FRAC_PI_2);
    poses[carrier] = poses[1].compose(&goal.poses[pilot_slot].relative(&goal.poses[carrier_slot]));
    let other = (2..4).find(|&r| r != carrier).unwrap();
    (s, poses, carrier, other)
}

/// A unit (a pilot and the non-pilot pushing it) that makes no progress a third time, with a
/// robot standing close beside it, drives straight along its own heading away from that robot,
/// 0.6 m from its slot as 0.2 m from it: a pushed pair turns about a point ahead of it and
/// cannot turn where it is wedged, and backing out to its lane would press it into what wedges
/// it.
#[test]
fn a_wedged_unit_that_makes_no_progress_drives_along_its_heading_away_from_what_wedges_it() {
    for out in [0.6, 0.2] {
        // The unit stands coupled `out` from the root, heading across the line; the fourth
        // robot beside it.
        let (mut s, mut poses, carrier, other) = unit_of_pilot_1_at(out);
        let at = poses[carrier].position();
        poses[other] = Pose::new(at.x + 0.08, at.y - 0.06, 0.0);
        let live = [true; 4];
        // It backs out along its lane the first two times, as any unit that stopped short; on
        // the third it drives out of the wedge.
        let mut cleared = Vec::new();
        let mut tick = 0;
        while cleared.len() < 3 && tick < 20_000 {
            let d = s.update(&poses, tick, &[], &live);
            let stalls = s.stalls().iter();
            let n = stalls
                .filter(|st| st.mover == carrier && st.reason == "no progress")
                .count();
            if n > cleared.len() {
                cleared.push(d.tasks[carrier]);
            }
            tick += 1;
        }
        let cleared = cleared.get(2).copied();
        let Some(Task::Clear { goal: to }) = cleared else {
            panic!(
                "{out} m out, the unit drives out: {cleared:?} {:?}",
                s.stalls()
            );
        };
        let step = Pose::new(to[0], to[1], 0.0).position() - at;
        let h = poses[carrier].heading();
        assert!(
            (step - h * 0.2).norm() < 1e-9,
            "{out} m out: {step:?} along {h:?}"
        );
    }
}

/// A unit that makes no progress (the first time) 28 cm from its slot, with an idle robot
/// standing 5 cm from its pusher, out of its slot, names that robot as in its way, and the
/// robot steps aside: the contact guard holds a pushed pair short of it, and the pair reports
/// nothing blocked.
#[test]
fn a_unit_without_progress_names_the_robot_crowding_it_and_that_robot_makes_room() {
    let (mut s, mut poses, carrier, other) = unit_of_pilot_1_at(0.28);
    let at = poses[carrier].position();
    poses[other] = Pose::new(at.x + 0.1, at.y, 0.0);
    let live = [true; 4];
    let mut tick = 0;
    let mut d = s.update(&poses, tick, &[], &live);
    let stalled = |s: &Schedule| {
        s.stalls()
            .iter()
            .find(|st| st.mover == carrier && st.reason == "no progress")
            .cloned()
    };
    // The robot's own dock is blocked whenever it starts, so it stands idle there.
    while stalled(&s).is_none() && tick < 20_000 {
        tick += 1;
        d = s.update(&poses, tick, &blocked_by_the_root(&d.tasks, other), &live);
    }
    let Some(stall) = stalled(&s) else {
        panic!("the unit stalls: {:?}", s.stalls());
    };
    assert!(stall.blockers.contains(&other), "{stall:?}");
    assert!(
        matches!(d.tasks[other], Task::Clear { .. }),
        "the robot steps aside: {:?}",
        d.tasks
    );
}

/// A mover held short of its slot by an idle unit parked across it (the contact guard stops it
/// there, and it reports no corridor blocked) stalls, and the stall names the unit's robots and
/// sends the unit out of the slot along its heading.
#[test]
fn a_unit_parked_in_a_stalled_movers_slot_is_named_and_drives_out_of_it() {
    let (mut s, starts, d, mover) = line_of_four_with_a_unit_off_the_root();
    let live = [true; 4];
    let Task::Dock {
        partner, relative, ..
    } = d.tasks[mover]
    else {
        unreachable!()
    };
    let target = starts[partner].compose(&relative);
    // The unit stands 3 cm beside the mover's goal pose, turned across it; the mover stands
    // still 2 cm short of it, and so it stays.
    let mut poses = starts.clone();
    poses[2] = target.compose(&Pose::new(0.0, 0.03, 1.0));
    poses[3] = poses[2].compose(&Pose::new(0.0, 0.05, 0.0));
    poses[mover] = target.compose(&Pose::new(-0.02, 0.0, 0.0));
    let limit = ScheduleSettings::default().stall_ticks;
    let mut cleared = None;
    for tick in 1..=limit + 5 {
        let d = s.update(&poses, tick, &[], &live);
        if let Task::Clear { goal: to } = d.tasks[3] {
            cleared.get_or_insert((tick, to, d.tasks[2]));
        }
    }
    let stall = s
        .stalls()
        .iter()
        .find(|st| st.mover == mover && st.reason == "no progress")
        .unwrap_or_else(|| panic!("the stall is reported: {:?}", s.stalls()));
    assert!(
        stall.blockers.contains(&2),
        "the pilot in the slot is named: {stall:?}"
    );
    let (tick, to, pilot_task) = cleared.expect("the unit is sent out");
    assert!(tick >= stall.tick, "sent out by the stall, at {tick}");
    assert_eq!(pilot_task, Task::Follow { leader: 3 });
    // Along its own heading, 0.2 m, away from the slot.
    let step = Pose::new(to[0], to[1], 0.0).position() - poses[3].position();
    let h = poses[3].heading();
    assert!((step.dot(&h).abs() - 0.2).abs() < 1e-9, "{step:?}");
    let before = (poses[3].position() - target.position()).norm();
    let after = (Pose::new(to[0], to[1], 0.0).position() - target.position()).norm();
    assert!(after > before, "away from the slot: {before} -> {after}");
}

/// A line of six grown from its front slot (robot 0), robots placed as `at` gives them by
/// slot; the schedule's first tick, and the robot assigned to each slot before it.
fn line_of_six_first_tick(at: impl Fn(usize) -> Pose) -> (Schedule, Directive, Vec<usize>) {
    let goal = Goal::generate(&GoalLayout::Line { n: 6 }, 0.05);
    let starts = spread(&goal);
    let mut s = schedule_with_root(&goal, &starts, 0);
    let robot_of: Vec<usize> = (0..6)
        .map(|slot| (0..6).find(|&r| s.plan().slot_of[r] == slot).unwrap())
        .collect();
    let mut poses = vec![Pose::new(0.0, 0.0, 0.0); 6];
    for (slot, &r) in robot_of.iter().enumerate() {
        poses[r] = at(slot);
    }
    let d = s.update(&poses, 0, &[], &[true; 6]);
    (s, d, robot_of)
}

#[test]
fn a_slot_due_now_goes_to_a_free_robot_that_can_get_there() {
    // Slot 1 (behind the root) is due first; its lane comes in from behind the line. Its robot
    // stands 1.5 m off to the side, the robot of slot 5 (due last) right on that lane.
    let beside = |slot: usize| Pose::new(-0.3 * slot as f64, -0.6, 0.0);
    let (s, d, robot_of) = line_of_six_first_tick(|slot| match slot {
        0 => Pose::new(0.0, 0.0, 0.0),
        1 => Pose::new(-0.6, 1.5, 0.0),
        5 => Pose::new(-0.7, 0.0, 0.0),
        _ => beside(slot),
    });
    let (far, near) = (robot_of[1], robot_of[5]);
    assert_eq!(
        s.plan().slot_of[near],
        1,
        "the robot on the lane takes slot 1"
    );
    assert_eq!(
        s.plan().slot_of[far],
        5,
        "and the far one the slot due last"
    );
    assert!(matches!(d.tasks[near], Task::Dock { .. }), "{:?}", d.tasks);
    assert!(!matches!(d.tasks[far], Task::Dock { .. }), "{:?}", d.tasks);

    // With the robot of slot 1 on its lane already, nothing changes hands.
    let (s, d, robot_of) = line_of_six_first_tick(|slot| match slot {
        0 => Pose::new(0.0, 0.0, 0.0),
        1 => Pose::new(-0.7, 0.0, 0.0),
        _ => beside(slot),
    });
    for (slot, &r) in robot_of.iter().enumerate() {
        assert_eq!(s.plan().slot_of[r], slot);
    }
    assert!(
        matches!(d.tasks[robot_of[1]], Task::Dock { .. }),
        "{:?}",
        d.tasks
    );
}

#[test]
fn a_lone_mover_stalled_close_to_its_slot_queues_in_its_lane_before_it_tries_again() {
    // A line of two: nobody to hand the slot to. Robot 1 stands 9 cm behind its goal pose and
    // 2 cm off the axis, and does not move.
    let goal = Goal::generate(&GoalLayout::Line { n: 2 }, 0.05);
    let starts = vec![Pose::new(0.0, 0.0, 0.0), Pose::new(-0.14, 0.02, 0.0)];
    let mut s = schedule_with_root(&goal, &starts, 0);
    let live = [true; 2];
    let limit = ScheduleSettings::default().stall_ticks;
    let d = s.update(&starts, 0, &[], &live);
    assert!(matches!(d.tasks[1], Task::Dock { .. }), "{:?}", d.tasks);
    let mut tick = 1;
    while s.stalls().is_empty() && tick <= limit + 5 {
        s.update(&starts, tick, &[], &live);
        tick += 1;
    }
    assert_eq!(s.stalls()[0].reason, "no progress", "{:?}", s.stalls());
    // It waits on its lane, on the slot's axis, instead of docking again from where it stands.
    let d = s.update(&starts, tick, &[], &live);
    let Task::Wait { goal: at, .. } = d.tasks[1] else {
        panic!("queued in its lane: {:?}", d.tasks);
    };
    assert!(at[1].abs() < 1e-9 && at[0] < -0.05 - 0.1, "{at:?}");
    // And docks again later.
    let restarted = (tick + 1..tick + 2 * limit)
        .find(|&t| matches!(s.update(&starts, t, &[], &live).tasks[1], Task::Dock { .. }));
    assert!(restarted.is_some());
}

#[test]
fn with_its_pilot_placed_a_units_own_pair_goes_before_the_slots_that_would_wall_it_in() {
    // A 2 × 4 mesh with pilots at slots 0 (the root) and 4, which stand coupled side by side in
    // place; slot 1 is placed too. Slot 5, beside the pilot of slot 4, is the unit's other
    // slot: it can only come in from behind, past slot 2's place, and slot 2's robot is free.
    let goal = Goal::generate(&GoalLayout::Mesh { rows: 2, cols: 4 }, 0.05);
    let mut kinds = vec![RobotKind::NonPilot; 8];
    kinds[0] = RobotKind::Pilot;
    kinds[1] = RobotKind::Pilot;
    let options = PlanOptions {
        root_robot: Some(0),
        pilots: kinds.iter().map(|k| *k == RobotKind::Pilot).collect(),
        pilot_slots: vec![0, 4],
        ..PlanOptions::default()
    };
    let mut starts = spread(&goal);
    starts.swap(1, 4);
    let p = plan(&goal, &starts, &body(), &options).unwrap();
    assert_eq!((p.robot_of[0], p.robot_of[4]), (0, 1), "{p:?}");
    let mut poses: Vec<Pose> = (0..8)
        .map(|slot| Pose::new(-0.3 * slot as f64, 0.5, 0.0))
        .collect();
    for slot in [0, 4, 1] {
        poses[p.robot_of[slot]] = goal.poses[slot];
    }
    poses[p.robot_of[5]] = goal.poses[5].compose(&Pose::new(-0.3, 0.0, 0.0));
    poses[p.robot_of[2]] = goal.poses[2].compose(&Pose::new(-0.3, 0.0, 0.0));
    let mut s = Schedule::new(goal, p.clone(), kinds, body(), ScheduleSettings::default());
    let d = s.update(&poses, 0, &[], &[true; 8]);
    assert_eq!(s.pairs_done(), 2, "{d:?}");
    assert!(
        matches!(d.tasks[p.robot_of[5]], Task::Dock { .. }),
        "{:?}",
        d.tasks
    );
    // Its mover is blocked and gives up the pair for a while. Slot 2 would wall slot 5's lane
    // in: it still waits, though every pair its own `after` names is done (the build order put
    // slot 5's constraints on the pilot's pair).
    let d = s.update(&poses, 1, &[(p.robot_of[5], Vec::new())], &[true; 8]);
    assert_eq!(s.stalls().len(), 1, "{:?}", s.stalls());
    assert!(
        !matches!(d.tasks[p.robot_of[2]], Task::Dock { .. }),
        "{:?}",
        d.tasks
    );
    let placing = |slot: usize| p.pairs.iter().position(|q| q.slot_b == slot).unwrap();
    let placed = [placing(1), placing(4)];
    assert!(
        p.after[placing(2)].iter().all(|k| placed.contains(k)),
        "{:?}",
        p.after
    );
}

/// A lone pilot's helper trails it along the pilot's lane, never leads: leading, it would sweep
/// through the pilot's slot past the neighbour the pilot docks to and catch on it. A 6 × 6 mesh
/// with pilots in an L at the root (no order with units exists): the pilot beside the root
/// arrives in reverse, and the non-pilot of the slot behind it, nearest, does not hold it there.
#[test]
fn a_lone_pilots_helper_trails_it_along_its_lane() {
    let goal = Goal {
        poses: (0..36)
            .map(|i| Pose::new(-0.05 * f64::from(i % 6), -0.05 * f64::from(i / 6), 0.0))
            .collect(),
    };
    let pilot_slots = vec![2, 24, 25, 31];
    let starts = spread(&goal);
    let pilots: Vec<bool> = (0..36).map(|r| pilot_slots.contains(&r)).collect();
    let options = PlanOptions {
        root_robot: Some(31),
        pilots: pilots.clone(),
        pilot_slots,
        ..PlanOptions::default()
    };
    let p = plan(&goal, &starts, &body(), &options).unwrap();
    assert!(p.unit_pair.iter().all(|u| !u), "no order with units: {p:?}");
    let (pilot, behind) = (p.robot_of[25], p.robot_of[26]);
    assert_eq!(
        p.approach[25], -1,
        "the pilot beside the root arrives in reverse"
    );
    let mut poses = starts.clone();
    poses[behind] = poses[pilot].compose(&Pose::new(-0.1, 0.0, 0.0));
    let kinds = pilots
        .iter()
        .map(|&q| {
            if q {
                RobotKind::Pilot
            } else {
                RobotKind::NonPilot
            }
        })
        .collect();
    let mut s = Schedule::new(goal, p, kinds, body(), ScheduleSettings::default());
    let d = s.update(&poses, 0, &[], &[true; 36]);
    let Some(relative) = d.tasks.iter().find_map(|t| match t {
        Task::Dock {
            partner, relative, ..
        } if *partner == pilot => Some(*relative),
        _ => None,
    }) else {
        panic!("nobody goes to hold the pilot: {:?}", d.tasks);
    };
    assert!(
        relative.x >= -1e-9,
        "the helper holds the pilot in front or beside: {relative:?}"
    );
}

/// Alg. 2's plan of `goal` from `starts`, grown from robot 4.
fn plan_from_robot_4(goal: &Goal, starts: &[Pose]) -> Plan {
    let options = PlanOptions {
        root_robot: Some(4),
        ..PlanOptions::default()
    };
    plan(goal, starts, &body(), &options).unwrap()
}

/// A line of nine grown from its middle robot (on its slot, so the goal's frame is the
/// world's), the robots of slots 1–8 but 0 0.4 m to the side of their slots, slot 0's robot 2 m
/// beyond the line's end and 1.2 m to the side; the first tick's task of slot 0's robot.
fn far_end_of_a_line_of_nine(settings: ScheduleSettings) -> (Pose, Task, Vec<Pose>) {
    let goal = Goal::generate(&GoalLayout::Line { n: 9 }, 0.05);
    let starts = spread(&goal);
    let p = plan_from_robot_4(&goal, &starts);
    let far = p.robot_of[0];
    let poses: Vec<Pose> = (0..9)
        .map(|r| {
            let g = goal.poses[p.slot_of[r]];
            match p.slot_of[r] {
                4 => g,
                0 => Pose::new(g.x + 2.0, 1.2, -2.0),
                _ => Pose::new(g.x, 0.4, 0.5),
            }
        })
        .collect();
    let mut s = Schedule::new(goal, p, vec![RobotKind::NonPilot; 9], body(), settings);
    let d = s.update(&poses, 0, &[], &[true; 9]);
    (poses[far], d.tasks[far], poses)
}

#[test]
fn a_far_robot_whose_pair_waits_comes_nearer_its_lane_off_the_goal_and_every_lane() {
    // Slot 0's pair is third in line once 4–3 runs (then 3–2, 2–1, 1–0), so it neither
    // queues nor stages: it comes nearer on its own. Its lane's entry lies past the line's
    // end at x = 0.345 (slots run from 0 to -0.4 m; the footprint reaches 0.025 + 0.22
    // beyond, the entry 0.1 further).
    let (at, task, poses) = far_end_of_a_line_of_nine(ScheduleSettings::default());
    let Task::Clear { goal } = task else {
        panic!("slot 0's robot should come nearer: {task:?}");
    };
    let goal = puzzle_shared::Vec2::new(goal[0], goal[1]);
    let entry = puzzle_shared::Vec2::new(0.345, 0.0);
    let before = (at.position() - entry).norm();
    let after = (goal - entry).norm();
    assert!(after < 0.6, "within 0.6 m of its lane's entry: {after} m");
    assert!(before - after > 0.3, "{before} m -> {after} m");
    // Off the footprint (x from -0.4 - 0.245 to 0.245, |y| to 0.025 + 0.08) and the lanes
    // beyond the line's ends (|y| to a body's half width), each with 5 cm to spare; clear of
    // every body.
    let on_footprint = goal.x > -0.695 && goal.x < 0.295 && goal.y.abs() < 0.155;
    assert!(!on_footprint, "on the footprint: {goal:?}");
    assert!(goal.y.abs() >= 0.075 - 1e-9, "on a lane: {goal:?}");
    for (o, q) in poses.iter().enumerate() {
        let gap = (q.position() - goal).norm();
        assert!(gap >= 0.1 - 1e-9, "robot {o} only {gap} m from {goal:?}");
    }
    // Not asked to, it waits where it is.
    let off = ScheduleSettings {
        gather_far: 0.0,
        ..ScheduleSettings::default()
    };
    let (_, task, _) = far_end_of_a_line_of_nine(off);
    assert_eq!(task, Task::Idle);
}
