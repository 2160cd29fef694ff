//! A pushed pair (a non-pilot pushing the pilot it holds) on its way to its slot, closed
//! through the simulated world: the agent's docking law and push command, the coordinator's
//! handling of a pushed pair (the pusher's command made feasible, the pilot's wheels still),
//! the §V wheel mapping and the world's skid-steer motion of the rigid pair.

mod common;

use common::noiseless_world;
use puzzle_agent::dock::Phase;
use puzzle_agent::{Agent, AgentSettings, CARRY_SPEED, View};
use puzzle_shared::{ConnPair, Pose, Pwm, RobotProfile, Task};
use puzzle_world::World;

/// The pilot being carried, the anchor's assembly (a pilot and three non-pilots), a robot
/// standing by and the pusher: mesh16-seed15 with pilots (one pilot in eight, seed 15) where
/// the unit's dock starts. The straight way from the pair to its corridor's entry grazes the
/// robot standing by.
fn start() -> (Vec<Pose>, Vec<RobotProfile>) {
    let pusher = Pose::new(0.172, -0.295, -1.38);
    let poses = vec![
        pusher.compose(&Pose::new(0.05, 0.0, 0.0)),
        Pose::new(-0.187, -0.050, -2.82),
        Pose::new(-0.172, -0.097, -2.82),
        Pose::new(-0.235, -0.065, -2.82),
        Pose::new(-0.219, -0.113, -2.82),
        Pose::new(0.016, -0.225, 2.17),
        pusher,
    ];
    let mut profiles = vec![RobotProfile::non_pilot(); poses.len()];
    profiles[0] = RobotProfile::pilot();
    profiles[1] = RobotProfile::pilot();
    (poses, profiles)
}

const PILOT: usize = 0;
const PUSHER: usize = 6;

/// Steps the pushed pair (`pusher` pushing `PILOT`) under `task` until `done` holds or `ticks`
/// run out: the pusher's û made feasible as the coordinator does for a pushed pair, the pilot's
/// wheels standing still, or just above the dead band while the pusher drives straight at top
/// speed. Returns the tick `done` first held, and the collisions counted.
fn push(
    world: &mut World,
    profiles: &[RobotProfile],
    pusher: &mut Agent,
    task: &Task,
    ticks: usize,
    done: impl Fn(&World, &Agent) -> bool,
) -> (Option<usize>, usize) {
    let me = pusher.index;
    let pilot = Agent::new(PILOT, profiles[PILOT].clone(), AgentSettings::default());
    let assembly = [PILOT, me];
    let mut collisions = 0;
    for tick in 0..ticks {
        let poses = world.poses().to_vec();
        let conn: Vec<ConnPair> = world.couplings().iter().map(|c| c.pair).collect();
        let view = View {
            poses: &poses,
            profiles,
            radii: &puzzle_agent::radii(profiles),
            assembly: &assembly,
            conn: &conn,
            sees: None,
        };
        let u = pusher.target_command(task, &view);
        let u = pusher.blend_bias(u, &view);
        let (v, w) = profiles[me].clamp_keep_speed(u[0], u[1]);
        let p = &profiles[PILOT];
        let pilot_u = if v.abs() > CARRY_SPEED + 1e-9 && w == 0.0 {
            [v.signum() * p.k_v * p.m_min * 1.02, 0.0]
        } else {
            [0.0, 0.0]
        };
        let mut pwm = vec![Pwm::default(); poses.len()];
        let (left, right) = pusher.wheels([v, w]);
        pwm[me] = Pwm { left, right };
        let (left, right) = pilot.wheels(pilot_u);
        pwm[PILOT] = Pwm { left, right };
        collisions += world.step(&pwm, 0.01).collisions.len();
        if tick == 0 {
            assert!(coupled(world, PILOT, me), "the pair starts coupled");
        }
        if done(world, pusher) {
            return (Some(tick), collisions);
        }
    }
    (None, collisions)
}

/// A world without actuation noise of `poses`, the robots in `pilots` pilots and the others
/// non-pilots, and the agent of the pusher `me`.
fn pushed_world(
    poses: Vec<Pose>,
    pilots: &[usize],
    me: usize,
) -> (World, Vec<RobotProfile>, Agent) {
    let mut profiles = vec![RobotProfile::non_pilot(); poses.len()];
    for &p in pilots {
        profiles[p] = RobotProfile::pilot();
    }
    let world = noiseless_world(poses, &profiles);
    let pusher = Agent::new(me, profiles[me].clone(), AgentSettings::default());
    (world, profiles, pusher)
}

/// The pusher's dock that brings the pilot's front against `partner`'s back, the pusher 10 cm
/// behind the partner, arriving forward.
fn behind(partner: usize) -> Task {
    Task::Dock {
        pair: 0,
        partner,
        my_point: 0,
        partner_point: 5,
        relative: Pose::new(-0.10, 0.0, 0.0),
        approach: 1,
    }
}

fn coupled(world: &World, a: usize, b: usize) -> bool {
    world
        .couplings()
        .iter()
        .any(|c| (c.pair.a == a && c.pair.b == b) || (c.pair.a == b && c.pair.b == a))
}

#[test]
fn a_pushed_pair_whose_way_grazes_a_body_reaches_its_docking_axis() {
    let (poses, profiles) = start();
    let mut world = noiseless_world(poses, &profiles);
    let mut pusher = Agent::new(PUSHER, profiles[PUSHER].clone(), AgentSettings::default());
    let task = Task::Dock {
        pair: 0,
        partner: 1,
        my_point: 3,
        partner_point: 6,
        relative: Pose::new(-0.05, -0.05, 0.0),
        approach: 1,
    };
    let (final_at, _) = push(&mut world, &profiles, &mut pusher, &task, 6000, |_, a| {
        a.dock_phase() == Some(Phase::Final)
    });
    assert!(
        coupled(&world, PILOT, PUSHER),
        "the pusher still holds its pilot"
    );
    assert!(
        final_at.is_some(),
        "the pushed pair never reached its docking axis in 60 s: pusher at {:?}",
        world.poses()[PUSHER]
    );
}

/// A pushed pair on the far side of an assembly from its slot: the pilot is to dock onto the
/// back of the middle robot of a wall of seven coupled robots, and the pair stands in front of
/// the wall. (mesh36-seed1 with pilots: a tug pressed its pilot against the goal's assembly for
/// ten minutes, its slot on the far side.) The pair goes round the wall's end by a planned way
/// ([`puzzle_agent::way`]) and docks; steering only round the first body in the way, it pressed
/// against the wall.
#[test]
fn a_pushed_pair_goes_round_an_assembly_between_it_and_its_slot() {
    let pusher_at = Pose::new(0.2, -0.05, std::f64::consts::FRAC_PI_2);
    let mut poses = vec![pusher_at.compose(&Pose::new(0.05, 0.0, 0.0))];
    poses.extend((-3..=3).map(|k| Pose::new(0.0, 0.05 * f64::from(k), 0.0)));
    poses.push(pusher_at);
    let me = poses.len() - 1;
    let (mut world, profiles, mut pusher) = pushed_world(poses, &[PILOT], me);
    let middle = 4;
    let task = behind(middle);
    let (docked_at, collisions) =
        push(&mut world, &profiles, &mut pusher, &task, 30_000, |w, _| {
            coupled(w, PILOT, middle)
        });
    assert!(
        (1..7).all(|k| coupled(&world, k, k + 1)),
        "the wall is one assembly"
    );
    assert_docked_behind(&world, middle, me, docked_at, collisions);
}

/// The pusher `me` still holds its pilot, the pilot docked (at `docked_at`) with its front
/// against `partner`'s back, flush and square, and nothing collided on the way.
fn assert_docked_behind(
    world: &World,
    partner: usize,
    me: usize,
    docked_at: Option<usize>,
    collisions: usize,
) {
    assert!(
        coupled(world, PILOT, me),
        "the pusher still holds its pilot"
    );
    assert!(
        docked_at.is_some(),
        "the pilot never docked in 300 s: pusher at {:?}",
        world.poses()[me]
    );
    let at = world.poses()[partner].relative(&world.poses()[PILOT]);
    assert!(
        (at.x + 0.05).abs() < 0.005 && at.y.abs() < 0.005 && at.theta.abs() < 0.05,
        "the pilot docked at {at:?} from robot {partner}, not behind it"
    );
    assert_eq!(collisions, 0);
}

/// A pushed pair beside its lane, 13 cm from its goal pose: its approach steers for the
/// corridor's entry 16 cm away and drives there (both robots rolling, a tick's move above
/// what a push makes) though it is within `DRIVE_FROM` of its goal pose, then docks. Pushed
/// the whole way at 1 cm/s, as before, a unit's approach round its slot took most of its
/// dock.
#[test]
fn a_pushed_pair_near_its_slot_drives_to_its_corridor_and_docks() {
    let pusher_at = Pose::new(-0.15, 0.12, 0.0);
    let poses = vec![
        pusher_at.compose(&Pose::new(0.05, 0.0, 0.0)),
        Pose::new(0.0, 0.0, 0.0),
        pusher_at,
    ];
    let (anchor, me) = (1, 2);
    let (mut world, profiles, mut pusher) = pushed_world(poses, &[PILOT], me);
    let task = behind(anchor);
    let goal = Pose::new(-0.10, 0.0, 0.0);
    let last = std::cell::Cell::new(pusher_at);
    let drove = std::cell::Cell::new(false);
    let (docked_at, collisions) =
        push(&mut world, &profiles, &mut pusher, &task, 30_000, |w, _| {
            let now = w.poses()[me];
            let step = now.distance(&last.replace(now));
            // A push moves the pair at most CARRY_SPEED (0.3 mm a tick); driving, about 1 mm.
            if now.distance(&goal) < puzzle_agent::DRIVE_FROM && step > 2.0 * CARRY_SPEED * 0.01 {
                drove.set(true);
            }
            coupled(w, PILOT, anchor)
        });
    assert!(
        drove.get(),
        "the pair never drove within DRIVE_FROM of its goal pose"
    );
    assert_docked_behind(&world, anchor, me, docked_at, collisions);
}

/// A pushed pair with a body beside it, 7–9 cm from the pusher's side and 4 cm ahead, bound for
/// a slot 0.45 m away on that side: its pivot starts inside the room its way keeps round the
/// body, and the point radially out of it lies abeam, inside the pair's turning circle. It
/// leaves along its own axis and docks; steered for the radial point, it turned forward and
/// back beside the body, and none of the three docked in 120 s (a tug in mesh64-seed1 with
/// pilots stood so for 80 s).
#[test]
fn a_pushed_pair_with_a_body_abeam_leaves_along_its_axis_and_docks() {
    for beside in [0.07, 0.08, 0.09] {
        let poses = vec![
            Pose::new(0.05, 0.0, 0.0),
            Pose::new(0.2, -0.4, 0.0),
            Pose::new(0.04, -beside, 0.0),
            Pose::new(0.0, 0.0, 0.0),
        ];
        let (anchor, me) = (1, 3);
        let (mut world, profiles, mut pusher) = pushed_world(poses, &[PILOT], me);
        let task = behind(anchor);
        let (docked_at, collisions) =
            push(&mut world, &profiles, &mut pusher, &task, 12_000, |w, _| {
                coupled(w, PILOT, anchor)
            });
        assert!(
            docked_at.is_some(),
            "the body {beside} m beside: never docked in 120 s"
        );
        assert_docked_behind(&world, anchor, me, docked_at, collisions);
    }
}

/// A unit (a pilot and the non-pilot pushing it) whose way to its slot beside the root is
/// crossed by another unit waiting for its turn, 1 cm off (mesh36-seed3 with pilots), and a
/// robot standing 2 mm ahead of its pilot: the contact guard holds it back. Held back for 2 s of tries, the pusher names the bodies in
/// its way as blocking it (so that the coordinator moves them, as for a blocked corridor), and
/// stops: in mesh36-seed3 with pilots the pushed pair backed out and pressed in again until its
/// pair stalled, again and again, while the idle unit never moved (it holds still until told
/// to). The guard weighs each body's gap for itself: compared as the smallest gap of all, the
/// pilot touching the robot ahead let every command pass, also one pressing into it, which the
/// world refused, and the pusher stood so to the end without naming anything.
#[test]
fn a_pushed_pair_held_back_by_a_waiting_unit_names_it_as_blocking() {
    let pilot_at = Pose::new(-0.1802, -0.2524, 1.8439);
    let poses = vec![
        pilot_at,
        Pose::new(-0.2178, 0.0502, 1.9459),
        Pose::new(-0.1026, -0.3092, -1.2489),
        Pose::new(-0.1185, -0.2618, -1.2489),
        Pose::new(-0.1667, -0.3005, 1.8439),
        pilot_at.compose(&Pose::new(0.052, 0.0, 0.0)),
    ];
    let me = 4;
    // The pilot's side meets the root's: the pusher behind and beside the root.
    let task = Task::Dock {
        pair: 0,
        partner: 1,
        my_point: 7,
        partner_point: 2,
        relative: Pose::new(-0.05, 0.05, 0.0),
        approach: 1,
    };
    let (mut world, profiles, mut pusher) = pushed_world(poses, &[PILOT, 1, 2], me);
    let (named_at, collisions) = push(&mut world, &profiles, &mut pusher, &task, 6000, |_, a| {
        !a.blocked_by().is_empty()
    });
    assert!(
        named_at.is_some(),
        "the pusher never named what holds it back in 60 s: at {:?}",
        world.poses()[me]
    );
    let mut named = pusher.blocked_by().to_vec();
    named.sort_unstable();
    assert_eq!(
        named,
        vec![2, 3, 5],
        "the waiting unit's robots and the robot ahead, and only they"
    );
    assert!(coupled(&world, 2, 3), "the waiting unit is one assembly");
    assert!(
        coupled(&world, PILOT, me),
        "the pusher still holds its pilot"
    );
    assert_eq!(collisions, 0);
}
