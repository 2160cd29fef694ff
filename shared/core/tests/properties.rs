//! Property tests of the shared vocabulary: generated line and mesh goals couple on every side
//! (knob meets hole, points coincide, no isolated or overlapping slot), also after a rigid
//! transform of the whole goal; SE(2) pose algebra round trips; and seeded random start poses
//! are separated, inside their square and reproducible.

use proptest::prelude::*;
use puzzle_shared::goal::GoalDefects;
use puzzle_shared::scenario::random_starts;
use puzzle_shared::{BodyGeometry, Goal, GoalLayout, Pose, Vec2, wrap_angle};
use std::f64::consts::PI;

const SIDE: f64 = 0.05;

/// Line layouts of 2..=9 slots and meshes of 1..=4 × 1..=4 with at least two slots.
fn layout() -> impl Strategy<Value = GoalLayout> {
    prop_oneof![
        (2usize..=9).prop_map(|n| GoalLayout::Line { n }),
        (1usize..=4, 1usize..=4)
            .prop_filter("at least two slots", |(r, c)| r * c >= 2)
            .prop_map(|(rows, cols)| GoalLayout::Mesh { rows, cols }),
    ]
}

fn pose(extent: f64) -> impl Strategy<Value = Pose> {
    (-extent..extent, -extent..extent, -10.0..10.0f64).prop_map(|(x, y, t)| Pose::new(x, y, t))
}

/// Checks the coupling properties of a goal generated for `layout`, as given or moved rigidly.
fn check_goal_couples(goal: &Goal, body: &BodyGeometry) -> Result<(), TestCaseError> {
    prop_assert_eq!(goal.defects(body), GoalDefects::default());
    for a in 0..goal.len() {
        for b in a + 1..goal.len() {
            let d = goal.poses[a].distance(&goal.poses[b]);
            let contacts = goal.contacts_between(body, a, b);
            if (d - SIDE).abs() > 1e-9 {
                // Diagonal and farther slots share no side, so they must share no contact either.
                prop_assert!(contacts.is_empty(), "slots {a}, {b} at {d} m: {contacts:?}");
                continue;
            }
            prop_assert_eq!(contacts.len(), 2, "side neighbours {} and {}", a, b);
            for c in &contacts {
                prop_assert_eq!((c.a, c.b), (a, b));
                let pa = body.point_world(&goal.poses[a], c.point_a);
                let pb = body.point_world(&goal.poses[b], c.point_b);
                prop_assert!((pa - pb).norm() < 1e-9, "{c:?}: {pa:?} vs {pb:?}");
                prop_assert_ne!(body.points[c.point_a].gender, body.points[c.point_b].gender);
            }
            prop_assert_ne!(contacts[0].point_a, contacts[1].point_a);
            prop_assert_ne!(contacts[0].point_b, contacts[1].point_b);
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn generated_goals_couple_on_every_side(layout in layout(), moved_by in pose(1.0)) {
        let body = BodyGeometry::puzzlebot();
        let goal = Goal::generate(&layout, SIDE);
        check_goal_couples(&goal, &body)?;
        // Any rigid transform of a goal is the same goal.
        let moved = Goal { poses: goal.poses.iter().map(|p| moved_by.compose(p)).collect() };
        check_goal_couples(&moved, &body)?;
    }

    #[test]
    fn relative_undoes_compose(a in pose(10.0), b in pose(10.0)) {
        let back = a.relative(&a.compose(&b));
        prop_assert!((back.x - b.x).abs() < 1e-9, "{back:?} vs {b:?}");
        prop_assert!((back.y - b.y).abs() < 1e-9, "{back:?} vs {b:?}");
        prop_assert!(wrap_angle(back.theta - b.theta).abs() < 1e-9, "{back:?} vs {b:?}");
    }

    #[test]
    fn compose_with_inverse_is_identity(a in pose(10.0)) {
        for id in [a.compose(&a.inverse()), a.inverse().compose(&a)] {
            prop_assert!(id.x.abs() < 1e-9 && id.y.abs() < 1e-9, "{id:?}");
            prop_assert!(wrap_angle(id.theta).abs() < 1e-9, "{id:?}");
        }
    }

    #[test]
    fn point_transforms_round_trip(a in pose(10.0), px in -1.0..1.0f64, py in -1.0..1.0f64) {
        let p = Vec2::new(px, py);
        let world = a.transform_point(p);
        prop_assert!((a.inverse_transform_point(world) - p).norm() < 1e-9);
        prop_assert!((world - a.position() - a.rotate(p)).norm() < 1e-9);
    }

    #[test]
    fn wrap_angle_is_in_half_open_interval(a in -100.0..100.0f64) {
        let w = wrap_angle(a);
        prop_assert!(w > -PI && w <= PI, "{a} -> {w}");
        let turns = (a - w) / (2.0 * PI);
        prop_assert!((turns - turns.round()).abs() < 1e-9, "{a} -> {w}");
    }

    #[test]
    fn random_starts_are_separated_inside_and_reproducible(n in 0usize..=6, seed in any::<u64>()) {
        let (half_extent, min_separation) = (0.3, 0.2);
        let starts = random_starts(n, seed, half_extent, min_separation);
        prop_assert_eq!(&starts, &random_starts(n, seed, half_extent, min_separation));
        let starts = starts.expect("six robots fit in a 0.6 m square at 0.2 m separation");
        prop_assert_eq!(starts.len(), n);
        for (k, p) in starts.iter().enumerate() {
            prop_assert!(p.x.abs() <= half_extent && p.y.abs() <= half_extent, "{p:?}");
            prop_assert!((-PI..PI).contains(&p.theta), "{p:?}");
            for q in &starts[k + 1..] {
                prop_assert!(p.distance(q) >= min_separation, "{p:?} and {q:?}");
            }
        }
    }
}
