//! The physical world for terrain: PuzzleBots as rigid bodies on wheels in a rigid-body engine
//! (rapier3d), couplings as joints that break beyond a holding limit, platforms and gaps as
//! static blocks.
//!
//! Where the kinematic world (`puzzle-world`) follows rules for support, steps and tipping, here
//! the engine decides them: a wheel over a gap bears nothing because nothing is under it, a step
//! stops a caster because its face pushes back, an assembly tips because its weight acts beyond
//! its contacts. What this crate decides is the robot (its bodies, wheels, masses and motors,
//! [`robot`]) and when a coupling breaks ([`PhysicsConfig::hold_moment_nm`]).
//!
//! Pure and deterministic: no threads, no clocks; the same inputs and the same fixed step give
//! the same poses bit for bit on one machine.

pub mod robot;

use puzzle_shared::goal::coincident_points;
use puzzle_shared::{Pose, Pwm, RobotProfile, Terrain};
use rapier3d::prelude::*;
use robot::{Robot, RobotBuild};

/// Unknown physical parameters: the ones the paper does not give. Each default says where it
/// comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsConfig {
    /// Bending and twisting moment one connection pair (a knob in its hole) holds before the
    /// coupling breaks, N·m (0.1: an estimate kept while the play was fitted on one point of
    /// Fig. 7, where it breaks the couplings of the trials that fail at the largest gaps;
    /// docs/gap-experiment.md).
    pub hold_moment_nm: f64,
    /// Play of a coupling, radians: a knob sits loosely enough in its hole that two coupled
    /// robots tilt against each other by up to this much, about their shared side (pitch) or
    /// about the axis across it (roll), before the knobs bear (1°, fitted to one point of
    /// Fig. 7, the 8-robot line with two pilots: docs/gap-experiment.md; the paper describes the
    /// drop this play gives, §VII-C).
    pub play_rad: f64,
    /// Pulling force one connection pair holds, newtons.
    pub hold_force_n: f64,
    /// Wheel–ground friction coefficient (rubber tyre on a printed or wooden platform: 0.9).
    pub wheel_friction: f64,
    /// Caster–ground friction coefficient: a ball caster rolls every way, so its contact carries
    /// almost no tangential force (0.02).
    pub caster_friction: f64,
    /// Sideways friction coefficient of a pilot's geared wheels: μ_y of an elliptic friction
    /// limit whose forward coefficient is [`Self::wheel_friction`] (the robot module's
    /// `Robot::grip`). A pilot skid-steers: its four wheels slide sideways as it turns, and its
    /// calibrated k_ω (eq. 7, §VI-A) is an eighteenth of k_v over the wheel base. With friction
    /// the same every way (μ_y = μ_x) the physical pilot turned 0.59 of what its wheel speeds
    /// say, ten times the calibration. 4.5 is fitted on one turn, 120/180 PWM for 1.5 s after
    /// 2 s straight (μ_y 4, 4.5 and 5 turn it 0.32, 0.29 and 0.22 rad; the kinematic world
    /// 0.30), and judged on the other arcs in tests/worlds.rs. An effective coefficient that
    /// holds the turn to the calibration, not a measured property of a tyre.
    pub pilot_lateral_friction: f64,
    /// Body–ground friction coefficient (printed plastic on a platform: 0.3).
    pub body_friction: f64,
    /// Stall torque of one drive motor at full PWM, at the wheels, N·m (0.2: a micro metal gear
    /// motor of the size that fits the 5 cm body and turns a wheel at the speed eq. 7 gives;
    /// an estimate). A pilot's motor drives its side's two wheels, half each.
    pub stall_torque_nm: f64,
    /// Solver iterations a substep (the engine's internal PGS iterations; 16). The engine's
    /// default of one leaves a chain of couplings that carries a sustained load short of
    /// converged, and the couplings it solves first creep past their play: six robots in a
    /// line, two of them hanging beyond an edge, bent 14° at one coupling after 0.5 s with one
    /// iteration, 3° with 4, 0.46° with 16 (the play was 0.25°), at 1, 1.3 and 2.8 times the
    /// cost. 16 is the fewest tried that keeps that bend within twice the play.
    pub solver_iterations: usize,
    /// Platforms and gaps; without platforms a floor without end at height 0.
    pub terrain: Terrain,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            hold_moment_nm: 0.1,
            play_rad: 1f64.to_radians(),
            hold_force_n: 5.0,
            wheel_friction: 0.9,
            caster_friction: 0.02,
            pilot_lateral_friction: 4.5,
            body_friction: 0.3,
            stall_torque_nm: 0.2,
            solver_iterations: 16,
            terrain: Terrain::default(),
        }
    }
}

/// A coupling between two robots: a joint at their shared side, rigid but for the knobs' play
/// (tilt either way, [`PhysicsConfig::play_rad`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint {
    /// The two robots, a < b.
    pub bodies: (usize, usize),
    /// Connection pairs the coupling holds by (1 or 2).
    pub pairs: usize,
    handle: ImpulseJointHandle,
    /// The coupling's load as a fraction of what it holds, averaged over [`LOAD_TIME_S`].
    pub load: f64,
}

/// How the couplings that broke gave way, counted since the world was made: by the load that
/// was the larger part of what they hold at the step they broke (the moment at the shared side
/// or the pull), and by how the two robots stood (side by side, as a mesh's rows, or end to
/// end, as a line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BreakTally {
    /// Breaks where the moment was the larger part of what the coupling holds.
    pub moment: u64,
    /// Breaks where the pull was.
    pub pull: u64,
    /// Of the breaks by moment, those where the moment about the vertical (the coupling's
    /// locked yaw: the two robots driven to turn against each other) was larger than the one
    /// about the horizontal (the tilt its play ends in).
    pub yaw: u64,
    /// Breaks of a coupling between two robots side by side (the rest are end to end).
    pub side_by_side: u64,
}

/// What happened in one step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PhysicsEvents {
    /// Couplings (their robots) that broke this step.
    pub broken: Vec<(usize, usize)>,
    /// Robots that fell this step.
    pub fallen: Vec<usize>,
}

/// Time over which a coupling's load is averaged before it is held against its limit, seconds:
/// a knob in a printed hole gives way under a load that lasts, not under the millisecond peak of
/// a wheel landing on a platform (which a rigid engine contact makes far sharper than it is).
pub const LOAD_TIME_S: f64 = 0.02;

/// Depth below the lowest platform top at which a robot counts as fallen, metres: it has
/// dropped into the gap, not just sagged on its couplings.
const FALL_DEPTH_M: f64 = 0.02;
/// Depth of the floor under every gap, metres: something for fallen robots to lie on.
const PIT_DEPTH_M: f64 = 0.2;

/// The physical world.
pub struct PhysicsWorld {
    config: PhysicsConfig,
    world: rapier3d::pipeline::PhysicsWorld,
    robots: Vec<Robot>,
    joints: Vec<Joint>,
    fallen: Vec<bool>,
    breaks: u64,
    tally: BreakTally,
    steps: u64,
}

impl std::fmt::Debug for PhysicsWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PhysicsWorld")
            .field("robots", &self.robots.len())
            .field("joints", &self.joints)
            .finish_non_exhaustive()
    }
}

impl PhysicsWorld {
    /// A world of robots at `poses` (each on the ground under it), one profile each, at rest
    /// and uncoupled.
    ///
    /// # Panics
    ///
    /// If `poses` and `profiles` differ in length.
    pub fn new(poses: &[Pose], profiles: &[RobotProfile], config: PhysicsConfig) -> Self {
        assert_eq!(poses.len(), profiles.len(), "one profile per robot");
        let mut world = rapier3d::pipeline::PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        // Lengths here are millimetres to centimetres: the engine's tolerances scale with it.
        world.integration_parameters.length_unit = 0.02;
        world.integration_parameters.num_solver_iterations = 8;
        world.integration_parameters.num_internal_pgs_iterations = config.solver_iterations.max(1);
        add_terrain(&mut world, &config.terrain);
        // What a pilot's wheels' sideways friction holds against.
        let anchor = world.insert_body(RigidBodyBuilder::fixed());
        let low = lowest_top(&config.terrain);
        let robots = poses
            .iter()
            .zip(profiles)
            .map(|(pose, profile)| {
                let ground = ground_height(&config.terrain, pose).unwrap_or(low);
                RobotBuild {
                    profile,
                    pose: *pose,
                    ground,
                    config: &config,
                    anchor,
                }
                .insert(&mut world)
            })
            .collect();
        Self {
            fallen: vec![false; poses.len()],
            config,
            world,
            robots,
            joints: Vec::new(),
            breaks: 0,
            tally: BreakTally::default(),
            steps: 0,
        }
    }

    /// Couples every two robots whose connection points meet (within 2 mm, facing) with one
    /// joint each, holding by as many pairs as meet. Returns the number of joints made.
    pub fn couple_touching(&mut self) -> usize {
        let poses = self.poses();
        let mut made = 0;
        for a in 0..poses.len() {
            for b in a + 1..poses.len() {
                if self.joints.iter().any(|j| j.bodies == (a, b)) {
                    continue;
                }
                let body = &self.robots[a].profile.body;
                let pairs = coincident_points(body, &poses[a], &poses[b], 0.002).len();
                if pairs > 0 {
                    self.couple(a, b, pairs);
                    made += 1;
                }
            }
        }
        made
    }

    /// Couples robots `a` and `b` where they stand now (rigid but for the play), holding by
    /// `pairs` connection pairs.
    pub fn couple(&mut self, a: usize, b: usize, pairs: usize) {
        let (a, b) = (a.min(b), a.max(b));
        let (ha, hb) = (self.robots[a].chassis, self.robots[b].chassis);
        let pa = *self.world.bodies[ha].position();
        let pb = *self.world.bodies[hb].position();
        // The joint's frame sits halfway between the two centres, its x axis from a to b in
        // a's plane (the knobs' axis: a knob is a pin pushed sideways into the other robot's
        // hole, §III), its y axis along the shared side.
        let mid = (pa.translation + pb.translation) * 0.5;
        let towards = pa.inverse_transform_point(pb.translation);
        let along = Rotation::from_rotation_z(towards.y.atan2(towards.x));
        let world_frame = Pose3::from_parts(mid, pa.rotation * along);
        let frame1 = pa.inverse() * world_frame;
        let play = self.config.play_rad as f32;
        // What a pin's clearance in its hole lets the pair do: tilt the pins in their holes
        // (the pair pitches about the shared side, y), and move the side's two pins up and
        // down against each other (the pair rolls about the pins' axis, x). Both are bounded by
        // the same clearance, and neither is measured, so both get the same angle, as a cone:
        // the limit is on the angle between the two robots' vertical axes, in whatever
        // direction they tilt (a bare per-axis limit would let a pair lean 1.4 times as far
        // diagonally). A line's pairs pitch with it; a mesh's side-by-side pairs (a front row)
        // roll, which is what lets one of them climb a step before the other. Yaw stays locked:
        // it changes nothing about what bears on the ground, and eq. 6 keeps coupled headings
        // equal. The cone's angle is never negative: its lower bound only has to be below 0.
        let tilt = JointAxesMask::ANG_X | JointAxesMask::ANG_Y;
        let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_FIXED_AXES - tilt)
            .coupled_axes(tilt)
            .limits(JointAxis::AngX, [-play, play])
            .local_frame1(frame1)
            .local_frame2(pb.inverse() * world_frame)
            .contacts_enabled(false);
        let handle = self.world.insert_impulse_joint(ha, hb, joint);
        self.joints.push(Joint {
            bodies: (a, b),
            pairs,
            handle,
            load: 0.0,
        });
    }

    /// Advances the world by `dt` seconds with one wheel command per robot (§V PWM counts).
    pub fn step(&mut self, pwm: &[Pwm], dt: f64) -> PhysicsEvents {
        for (k, robot) in self.robots.iter_mut().enumerate() {
            let cmd = pwm.get(k).copied().unwrap_or_default();
            robot.drive(&mut self.world, cmd, self.config.stall_torque_nm);
            robot.grip(&mut self.world, &self.config, dt);
        }
        self.world.integration_parameters.dt = dt as f32;
        self.world.step();
        self.steps += 1;
        let mut events = PhysicsEvents::default();
        self.break_overloaded(dt, &mut events);
        let floor = lowest_top(&self.config.terrain) - FALL_DEPTH_M;
        for k in 0..self.robots.len() {
            if !self.fallen[k] && self.height(k) < floor {
                self.fallen[k] = true;
                events.fallen.push(k);
            }
        }
        events
    }

    /// Removes every joint whose moment or force last step exceeded what its pairs hold.
    fn break_overloaded(&mut self, dt: f64, events: &mut PhysicsEvents) {
        let (moment, force) = (self.config.hold_moment_nm, self.config.hold_force_n);
        let world = &mut self.world;
        let mut broken = Vec::new();
        // The engine solves in substeps and keeps each joint's impulses of the last one, in the
        // joint's frame. Its linear rows push at the joint's anchor (the shared side's
        // midpoint, where the knobs hold), so the moment the knobs carry is the angular rows
        // alone: the locked yaw row and the play's limit row (zero until the pair leans against
        // it; the cone's one row acts about an axis in the horizontal plane, square to yaw).
        let substep = dt / world.integration_parameters.num_solver_iterations as f64;
        self.joints.retain_mut(|j| {
            let Some(joint) = world.impulse_joints.get(j.handle) else {
                return false;
            };
            let i = joint.impulses.map(|x| f64::from(x) / substep);
            let cone = f64::from(joint.data.limits[3].impulse) / substep;
            let lin = (i[0] * i[0] + i[1] * i[1] + i[2] * i[2]).sqrt();
            let ang = (i[3] * i[3] + i[4] * i[4] + i[5] * i[5] + cone * cone).sqrt();
            let pairs = j.pairs as f64;
            let (bend, pull) = (ang / (moment * pairs), lin / (force * pairs));
            j.load += (bend.max(pull) - j.load) * (dt / LOAD_TIME_S).min(1.0);
            let holds = j.load <= 1.0;
            if !holds {
                // The joint's z axis is the vertical of the first robot: its row is the yaw.
                let tilt = (i[3] * i[3] + i[4] * i[4] + cone * cone).sqrt();
                broken.push((*j, bend >= pull, i[5].abs() > tilt));
            }
            holds
        });
        for (j, by_moment, by_yaw) in broken {
            self.world.remove_impulse_joint(j.handle);
            events.broken.push(j.bodies);
            self.breaks += 1;
            let (a, b) = j.bodies;
            let rel = self.pose(a).relative(&self.pose(b));
            self.tally.side_by_side += u64::from(rel.y.abs() > rel.x.abs());
            if by_moment {
                self.tally.moment += 1;
                self.tally.yaw += u64::from(by_yaw);
            } else {
                self.tally.pull += 1;
            }
        }
    }

    /// Every robot's planar pose: its chassis centre's x, y and the heading of its forward axis.
    pub fn poses(&self) -> Vec<Pose> {
        (0..self.robots.len()).map(|k| self.pose(k)).collect()
    }

    /// Robot `k`'s planar pose.
    pub fn pose(&self, k: usize) -> Pose {
        let p = self.world.bodies[self.robots[k].chassis].position();
        let fwd = p.rotation * Vector::X;
        Pose::new(
            f64::from(p.translation.x),
            f64::from(p.translation.y),
            f64::from(fwd.y).atan2(f64::from(fwd.x)),
        )
    }

    /// Height of robot `k`'s lowest ground contact (wheel or caster bottom) above the reference
    /// level, metres, with the chassis taken as level.
    pub fn height(&self, k: usize) -> f64 {
        let z = self.world.bodies[self.robots[k].chassis].translation().z;
        f64::from(z) - self.robots[k].centre_height
    }

    /// Robot `k`'s forward speed along its heading, m/s.
    pub fn speed(&self, k: usize) -> f64 {
        let b = &self.world.bodies[self.robots[k].chassis];
        f64::from(b.linvel().dot(b.rotation() * Vector::X))
    }

    /// Which robots have fallen into a gap.
    pub fn fallen(&self) -> &[bool] {
        &self.fallen
    }

    /// The platform robot `k` stands on: every ground contact over it and the robot at its
    /// height (within 3 mm); `None` when fallen, hanging or between platforms.
    pub fn standing_on(&self, k: usize) -> Option<usize> {
        if self.fallen[k] || self.config.terrain.is_flat() {
            return None;
        }
        let pose = self.pose(k);
        let points: Vec<_> = self.robots[k]
            .footprint
            .iter()
            .map(|&o| pose.transform_point(o))
            .collect();
        let on = self.config.terrain.platform_under_all(&points)?;
        let top = self.config.terrain.platforms[on].height;
        ((self.height(k) - top).abs() < 0.003).then_some(on)
    }

    /// The couplings that hold now.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Couplings broken since the world was made.
    pub fn breaks(&self) -> u64 {
        self.breaks
    }

    /// How the couplings broken since the world was made gave way.
    pub fn break_tally(&self) -> BreakTally {
        self.tally
    }

    /// Sets robot `k`'s motor gains (left, right): each wheel's duty is scaled by its gain, the
    /// spread between real motors of one type.
    pub fn set_motor_gains(&mut self, k: usize, gains: [f64; 2]) {
        self.robots[k].gains = gains;
    }
}

/// Collision groups: terrain, chassis, wheels and casters.
pub(crate) const TERRAIN: Group = Group::GROUP_1;
/// See [`TERRAIN`].
pub(crate) const CHASSIS: Group = Group::GROUP_2;
/// See [`TERRAIN`].
pub(crate) const WHEELS: Group = Group::GROUP_3;

/// Each platform a fixed block with its top at the platform's height; a flat terrain one floor
/// without end; under gaps a pit floor [`PIT_DEPTH_M`] down.
fn add_terrain(world: &mut rapier3d::pipeline::PhysicsWorld, terrain: &Terrain) {
    let groups = InteractionGroups::new(TERRAIN, CHASSIS | WHEELS, InteractionTestMode::And);
    let mut block = |x: [f64; 2], y: [f64; 2], top: f64, depth: f64| {
        let half = Vector::new(
            ((x[1] - x[0]) / 2.0) as f32,
            ((y[1] - y[0]) / 2.0) as f32,
            (depth / 2.0) as f32,
        );
        let centre = Vector::new(
            ((x[0] + x[1]) / 2.0) as f32,
            ((y[0] + y[1]) / 2.0) as f32,
            (top - depth / 2.0) as f32,
        );
        let body = world.insert_body(RigidBodyBuilder::fixed().translation(centre));
        let collider = ColliderBuilder::cuboid(half.x, half.y, half.z)
            .friction(1.0)
            .collision_groups(groups);
        world.insert_collider(collider, Some(body));
    };
    if terrain.is_flat() {
        block([-50.0, 50.0], [-50.0, 50.0], 0.0, 0.1);
        return;
    }
    for p in &terrain.platforms {
        block(p.x, p.y, p.height, 0.1);
    }
    let low = lowest_top(terrain);
    block([-50.0, 50.0], [-50.0, 50.0], low - PIT_DEPTH_M, 0.1);
}

/// The lowest platform top (0 for a flat floor).
fn lowest_top(terrain: &Terrain) -> f64 {
    terrain
        .platforms
        .iter()
        .map(|p| p.height)
        .reduce(f64::min)
        .unwrap_or(0.0)
}

/// Height of the ground under a robot's centre; `None` over a gap.
fn ground_height(terrain: &Terrain, pose: &Pose) -> Option<f64> {
    terrain.height_at(pose.position())
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 500.0;

    fn run(world: &mut PhysicsWorld, pwm: &[Pwm], seconds: f64) {
        for _ in 0..(seconds / DT).round() as usize {
            world.step(pwm, DT);
        }
    }

    fn pwm(m: f64) -> Pwm {
        Pwm { left: m, right: m }
    }

    /// A floor up to x = 0 and another from x = `gap` at `rise` higher.
    fn gap_terrain(gap: f64, rise: f64) -> Terrain {
        Terrain::gap(gap, rise, 2.0)
    }

    #[test]
    fn a_non_pilot_driven_straight_moves_at_the_speed_of_eq_7() {
        let profile = RobotProfile::non_pilot();
        let mut w = PhysicsWorld::new(
            &[Pose::new(0.0, 0.0, 0.0)],
            std::slice::from_ref(&profile),
            PhysicsConfig::default(),
        );
        run(&mut w, &[pwm(150.0)], 1.0);
        let x0 = w.pose(0).x;
        run(&mut w, &[pwm(150.0)], 2.0);
        let v = (w.pose(0).x - x0) / 2.0;
        let expected = profile.k_v * 150.0;
        assert!(
            (v - expected).abs() < 0.15 * expected,
            "v = {v}, eq. 7 gives {expected}"
        );
        assert!(
            w.pose(0).y.abs() < 0.01 && w.pose(0).theta.abs() < 0.05,
            "{:?}",
            w.pose(0)
        );
    }

    #[test]
    fn below_the_start_up_pwm_a_robot_stands_and_a_pilot_is_faster() {
        let np = RobotProfile::non_pilot();
        let pilot = RobotProfile::pilot();
        let poses = [
            Pose::new(0.0, 0.0, 0.0),
            Pose::new(0.0, 0.3, 0.0),
            Pose::new(0.0, -0.3, 0.0),
        ];
        let mut w = PhysicsWorld::new(&poses, &[np.clone(), np, pilot], PhysicsConfig::default());
        run(&mut w, &[pwm(50.0), pwm(100.0), pwm(100.0)], 2.0);
        assert!(w.pose(0).x.abs() < 1e-3, "dead band: {:?}", w.pose(0));
        assert!(
            w.pose(2).x > 2.0 * w.pose(1).x && w.pose(1).x > 0.05,
            "{:?}",
            w.poses()
        );
    }

    #[test]
    fn a_coupled_pair_stays_coupled_driving_on_flat_ground() {
        let p = RobotProfile::non_pilot();
        let poses = [Pose::new(0.05, 0.0, 0.0), Pose::new(0.0, 0.0, 0.0)];
        let mut w = PhysicsWorld::new(&poses, &[p.clone(), p], PhysicsConfig::default());
        assert_eq!(w.couple_touching(), 1);
        assert_eq!(w.joints()[0].pairs, 2);
        run(&mut w, &[pwm(150.0), pwm(150.0)], 2.0);
        assert_eq!(w.joints().len(), 1, "broke on flat ground");
        let (a, b) = (w.pose(0), w.pose(1));
        assert!(a.x > 0.2, "{a:?}");
        assert!(
            ((a.x - b.x).hypot(a.y - b.y) - 0.05).abs() < 1e-3,
            "{a:?} {b:?}"
        );
    }

    #[test]
    fn a_lone_robot_drives_off_an_edge_and_falls() {
        let p = RobotProfile::non_pilot();
        let config = PhysicsConfig {
            terrain: gap_terrain(0.08, 0.0),
            ..PhysicsConfig::default()
        };
        let mut w = PhysicsWorld::new(&[Pose::new(-0.06, 0.0, 0.0)], &[p], config);
        assert_eq!(w.standing_on(0), Some(0));
        run(&mut w, &[pwm(150.0)], 3.0);
        assert!(w.fallen()[0], "height {}", w.height(0));
        assert_eq!(w.standing_on(0), None);
    }

    #[test]
    fn a_robot_crosses_a_gap_narrower_than_its_wheels_span() {
        let p = RobotProfile::non_pilot();
        let config = PhysicsConfig {
            terrain: gap_terrain(0.005, 0.0),
            ..PhysicsConfig::default()
        };
        let mut w = PhysicsWorld::new(&[Pose::new(-0.06, 0.0, 0.0)], &[p], config);
        run(&mut w, &[pwm(150.0)], 3.0);
        assert!(!w.fallen()[0]);
        assert_eq!(w.standing_on(0), Some(1), "{:?}", w.pose(0));
    }

    /// Robots 0 and 1 on the platform, robot 1's front caster 2 mm before the edge, and robot 2
    /// coupled ahead of robot 1 over the gap (its rear caster ball clear of the edge).
    fn cantilever(hold: f64) -> PhysicsWorld {
        let p = RobotProfile::non_pilot();
        let config = PhysicsConfig {
            terrain: gap_terrain(0.5, 0.0),
            hold_moment_nm: hold,
            ..PhysicsConfig::default()
        };
        let poses = [
            Pose::new(-0.072, 0.0, 0.0),
            Pose::new(-0.022, 0.0, 0.0),
            Pose::new(0.028, 0.0, 0.0),
        ];
        let mut w = PhysicsWorld::new(&poses, &[p.clone(), p.clone(), p], config);
        assert_eq!(w.couple_touching(), 2);
        w
    }

    #[test]
    fn a_coupling_breaks_beyond_its_holding_limit_and_holds_below_it() {
        // Robot 2 hangs from two pairs: 0.785 N at about 25 mm, about 0.01 N·m a pair.
        let mut weak = cantilever(0.004);
        run(&mut weak, &[Pwm::default(); 3], 1.0);
        assert!(weak.breaks() >= 1);
        assert_eq!(weak.fallen(), &[false, false, true]);
        let mut strong = cantilever(0.05);
        run(&mut strong, &[Pwm::default(); 3], 1.0);
        assert_eq!(strong.breaks(), 0);
        assert_eq!(strong.fallen(), &[false, false, false]);
        assert!(strong.height(2) > -0.005, "sags {}", strong.height(2));
    }

    /// Two robots side by side (b to a's left) floating without gravity over a wide gap, the
    /// given couple (N·m, world axes) on b and its opposite on a for 0.3 s. Returns the angle
    /// between their vertical axes and their relative yaw, radians.
    fn lean(play_deg: f64, couple: [f32; 3]) -> (f64, f64) {
        let p = RobotProfile::non_pilot();
        let config = PhysicsConfig {
            terrain: gap_terrain(1.0, 0.0),
            play_rad: play_deg.to_radians(),
            ..PhysicsConfig::default()
        };
        let poses = [Pose::new(0.4, 0.0, 0.0), Pose::new(0.4, 0.05, 0.0)];
        let mut w = PhysicsWorld::new(&poses, &[p.clone(), p], config);
        assert_eq!(w.couple_touching(), 1);
        w.world.gravity = Vector::ZERO;
        let torque = Vector::new(couple[0], couple[1], couple[2]);
        let (ha, hb) = (w.robots[0].chassis, w.robots[1].chassis);
        w.world.bodies[hb].add_torque(torque, true);
        w.world.bodies[ha].add_torque(-torque, true);
        run(&mut w, &[Pwm::default(); 2], 0.3);
        assert_eq!(w.breaks(), 0, "the couple is far below what two pairs hold");
        let (ra, rb) = (
            *w.world.bodies[ha].rotation(),
            *w.world.bodies[hb].rotation(),
        );
        let up = f64::from((ra * Vector::Z).dot(rb * Vector::Z));
        (
            up.clamp(-1.0, 1.0).acos(),
            w.pose(1).theta - w.pose(0).theta,
        )
    }

    #[test]
    fn a_side_by_side_pair_pitches_and_rolls_within_the_play_and_no_further() {
        let play = 2f64.to_radians();
        // About the axis across the shared side (the pins' axis, world y here: the roll that
        // lets one robot of a mesh's front row climb before the other), and about the shared
        // side (world x: the pitch of a line's pairs), each pushed well past the play.
        for couple in [[0.0, 0.02, 0.0], [0.02, 0.0, 0.0], [0.014, -0.014, 0.0]] {
            let (tilt, yaw) = lean(2.0, couple);
            assert!(
                tilt > 0.9 * play && tilt < 1.1 * play,
                "{couple:?}: tilt {:.3}° against a play of 2°",
                tilt.to_degrees()
            );
            assert!(yaw.abs() < 0.05 * play, "{couple:?}: yaw {yaw}");
        }
        // Yaw has no play.
        let (tilt, yaw) = lean(2.0, [0.0, 0.0, 0.02]);
        assert!(
            tilt < 0.05 * play && yaw.abs() < 0.05 * play,
            "{tilt} {yaw}"
        );
    }

    /// Six robots in line, robots 4 and 5 beyond the edge, robot 3's front caster 2 mm before
    /// it and robots 0–2 behind holding robot 3 down, left for 0.5 s.
    fn overhang(config: PhysicsConfig) -> (PhysicsWorld, Vec<(usize, usize)>) {
        overhang_heading(config, 0.0)
    }

    /// Six non-pilots coupled in a row along x, each heading `theta` (0: end to end, a line;
    /// π/2: side by side, a mesh's row), the last two beyond the edge of a gap, for 0.5 s.
    fn overhang_heading(config: PhysicsConfig, theta: f64) -> (PhysicsWorld, Vec<(usize, usize)>) {
        let p = RobotProfile::non_pilot();
        let config = PhysicsConfig {
            terrain: gap_terrain(0.5, 0.0),
            ..config
        };
        let poses: Vec<_> = (0..6)
            .map(|k| Pose::new(-0.172 + 0.05 * k as f64, 0.0, theta))
            .collect();
        let mut w = PhysicsWorld::new(&poses, &vec![p; 6], config);
        assert_eq!(w.couple_touching(), 5);
        let mut broken = Vec::new();
        for _ in 0..(0.5 / DT) as usize {
            broken.extend(w.step(&[Pwm::default(); 6], DT).broken);
        }
        (w, broken)
    }

    #[test]
    fn a_loaded_line_of_couplings_bends_by_its_play_not_further() {
        let config = PhysicsConfig::default();
        let play = config.play_rad;
        let (w, broken) = overhang(config);
        assert!(broken.is_empty());
        for k in 0..5 {
            let ra = *w.world.bodies[w.robots[k].chassis].rotation();
            let rb = *w.world.bodies[w.robots[k + 1].chassis].rotation();
            let tilt = f64::from((ra * Vector::Z).dot(rb * Vector::Z))
                .clamp(-1.0, 1.0)
                .acos();
            assert!(
                tilt < 1.5 * play,
                "coupling {k}–{}: {:.2}° against a play of {:.2}°",
                k + 1,
                tilt.to_degrees(),
                play.to_degrees()
            );
        }
    }

    #[test]
    fn a_couplings_load_is_the_moment_of_everything_beyond_it() {
        // Settled, the coupling at the edge (robots 3–4) carries the two hanging robots'
        // weight at 25 and 75 mm from it, 0.785 N × 0.1 m ≈ 0.079 N·m, and the one beyond
        // (4–5) the last robot's at 25 mm, 0.020 N·m: with a limit of 1 N·m a pair and a pull
        // that never binds, their loads are those moments over two pairs.
        let (w, broken) = overhang(PhysicsConfig {
            hold_moment_nm: 1.0,
            hold_force_n: 1e6,
            ..PhysicsConfig::default()
        });
        assert!(broken.is_empty());
        let moment = |bodies| {
            let j = w
                .joints()
                .iter()
                .find(|j| j.bodies == bodies)
                .expect("holds");
            j.load * 2.0
        };
        let (edge, last) = (moment((3, 4)), moment((4, 5)));
        assert!((edge - 0.0785).abs() < 0.008, "edge {edge} N·m");
        assert!((last - 0.0196).abs() < 0.003, "last {last} N·m");
        // A pair holding 0.03 N·m gives way there; the default 0.1 N·m holds.
        let hang = |hold_moment_nm| {
            let (w, broken) = overhang(PhysicsConfig {
                hold_moment_nm,
                ..PhysicsConfig::default()
            });
            (broken, w.fallen().iter().filter(|f| **f).count())
        };
        let (broken, fallen) = hang(0.03);
        assert!(
            broken.contains(&(3, 4)) && fallen >= 2,
            "{broken:?} {fallen}"
        );
        assert_eq!(hang(0.1), (Vec::new(), 0));
    }

    #[test]
    fn a_break_is_told_by_the_load_that_broke_it_and_how_the_pair_stood() {
        let tally = |hold_moment_nm, hold_force_n, theta| {
            let config = PhysicsConfig {
                hold_moment_nm,
                hold_force_n,
                ..PhysicsConfig::default()
            };
            let (w, broken) = overhang_heading(config, theta);
            assert!(!broken.is_empty(), "a coupling gives way");
            (w.breaks(), w.break_tally())
        };
        // A line's couplings, end to end: bent where they hold little moment, pulled apart
        // where they hold little pull.
        let (n, bent) = tally(0.03, 1e6, 0.0);
        assert_eq!((bent.moment, bent.pull, bent.side_by_side), (n, 0, 0));
        let (n, pulled) = tally(1e6, 0.05, 0.0);
        assert_eq!((pulled.moment, pulled.pull, pulled.side_by_side), (0, n, 0));
        assert_eq!(bent.yaw, 0, "the weight tilts, it does not turn");
        // The same row side by side.
        let (n, row) = tally(0.03, 1e6, std::f64::consts::FRAC_PI_2);
        assert_eq!((row.moment, row.side_by_side), (n, n));
        // Two robots end to end on the floor, each turning on the spot the other way: the
        // coupling is twisted about the vertical (by about 0.004 N·m: their wheels slip, so a
        // pair holding 0.001 N·m gives way).
        let p = RobotProfile::non_pilot();
        let config = PhysicsConfig {
            hold_moment_nm: 0.001,
            hold_force_n: 1e6,
            ..PhysicsConfig::default()
        };
        let poses = [Pose::new(0.0, 0.0, 0.0), Pose::new(0.05, 0.0, 0.0)];
        let mut w = PhysicsWorld::new(&poses, &[p.clone(), p], config);
        assert_eq!(w.couple_touching(), 1);
        let spin = |m: f64| Pwm { left: -m, right: m };
        run(&mut w, &[spin(-200.0), spin(200.0)], 0.5);
        let twisted = w.break_tally();
        assert_eq!((w.breaks(), twisted.moment, twisted.yaw), (1, 1, 1));
    }

    #[test]
    fn the_same_inputs_give_the_same_poses() {
        let p = RobotProfile::pilot();
        let make = || {
            let mut w = PhysicsWorld::new(
                &[Pose::new(0.0, 0.0, 0.3)],
                std::slice::from_ref(&p),
                PhysicsConfig::default(),
            );
            run(
                &mut w,
                &[Pwm {
                    left: 90.0,
                    right: 140.0,
                }],
                1.0,
            );
            w.pose(0)
        };
        assert_eq!(make(), make());
    }

    #[test]
    fn a_pilot_climbs_a_6_mm_step_and_a_lone_non_pilot_does_not() {
        let climb = |profile: RobotProfile| {
            let config = PhysicsConfig {
                terrain: gap_terrain(0.005, 0.006),
                ..PhysicsConfig::default()
            };
            let mut w = PhysicsWorld::new(&[Pose::new(-0.06, 0.0, 0.0)], &[profile], config);
            run(&mut w, &[pwm(120.0)], 4.0);
            (w.standing_on(0), w.fallen()[0])
        };
        assert_eq!(climb(RobotProfile::pilot()), (Some(1), false));
        // The caster meets the step face: the lone non-pilot stays on the near platform.
        assert_eq!(climb(RobotProfile::non_pilot()), (Some(0), false));
    }
}
