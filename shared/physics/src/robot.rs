//! One PuzzleBot as rigid bodies: a chassis box, driven wheels on motor joints, and for a
//! non-pilot two ball casters.
//!
//! Sizes. The body is the paper's square of side L = 0.05 m (§III, Fig. 2a); a non-pilot has one
//! driven wheel on each side at the centre and a caster at the front and at the back, a pilot two
//! geared wheels on each side (§V, Fig. 5). The paper gives no heights, wheel radii or masses;
//! the ones here are estimates for a body of that size and are named as such: wheels of
//! 11 mm radius (four of them fit in 50 mm), balls casters of 7.5 mm radius, the chassis box
//! 30 mm tall with its underside at the casters' centres, 80 g a robot of which 4 g a wheel.
//!
//! Motor (§V). Eq. 7 says the wheel speed is proportional to PWM under a fixed load, with no
//! motion below the start-up PWM M_min. Each motor here is a DC motor behind its gears: at duty
//! d = M / 255 (zero inside the dead band) its torque is τ = τ_stall (d − ω / ω_free), at most
//! τ_stall, where ω_free is the wheel speed that eq. 7 gives at full PWM, k_v · 255 / r. The
//! engine solves it implicitly as a joint motor: target speed d · ω_free, gain τ_stall / ω_free.
//! The paper gives neither kind's gear ratio; both are given the same stall torque at the wheel
//! ([`crate::PhysicsConfig::stall_torque_nm`]), a pilot's shared by the two wheels of a side.
//!
//! Wheel friction. The engine's contact friction is one coefficient every way. A non-pilot's
//! wheels sit on its turning axis and barely slide sideways, so that is all they get. A pilot's
//! four wheels slide sideways whenever it turns (it skid-steers), and its calibrated k_ω says
//! they resist it far more than rolling: each of its wheels also has a grip joint to a fixed
//! anchor that adds the sideways friction of an elliptic limit ([`Robot::grip`]).

use crate::{CHASSIS, PhysicsConfig, TERRAIN, WHEELS};
use puzzle_shared::{Pose, Pwm, RobotKind, RobotProfile, Vec2};
use rapier3d::prelude::*;

/// Wheel radius, metres (estimate: four wheels of this size fit under a 50 mm body).
pub const WHEEL_RADIUS_M: f64 = 0.011;
/// Half the wheel's width, metres.
pub const WHEEL_HALF_WIDTH_M: f64 = 0.003;
/// Ball caster radius, metres (estimate).
pub const CASTER_RADIUS_M: f64 = 0.009;
/// Height of the chassis box's underside above the ground, metres: the wheels' axles.
pub const CHASSIS_CLEARANCE_M: f64 = WHEEL_RADIUS_M;
/// Chassis box height, metres.
pub const CHASSIS_HEIGHT_M: f64 = 0.03;
/// Mass of one robot, kg (80 g, as the kinematic world's support model).
pub const ROBOT_MASS_KG: f64 = 0.08;
/// Mass of one wheel, kg.
pub const WHEEL_MASS_KG: f64 = 0.004;
/// Lateral position of the wheels, metres: the paper's 40 mm wheel base (the kinematic
/// world's `wheel_base`).
pub const WHEEL_Y_M: f64 = 0.02;
/// Fore-aft position of a pilot's wheels, metres: the front wheel's rim at the body's front.
pub const PILOT_WHEEL_X_M: f64 = 0.014;
/// A non-pilot's casters sit 0.4 L ahead of and behind the centre (the kinematic world's
/// contacts).
pub const CASTER_X_FRACTION: f64 = 0.4;

/// Which motor drives a wheel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Left,
    Right,
}

/// One driven wheel: its joint, its motor, and the share of the motor's torque it gets.
#[derive(Debug, Clone, Copy)]
struct Wheel {
    joint: ImpulseJointHandle,
    side: Side,
    /// A pilot's motor drives two wheels through its gears: half its torque each.
    share: f64,
    body: RigidBodyHandle,
    collider: ColliderHandle,
    /// A pilot's wheel: the joint to the ground that carries the sideways friction beyond the
    /// engine's contact ([`crate::PhysicsConfig::pilot_lateral_friction`]).
    grip: Option<ImpulseJointHandle>,
}

/// One robot in the engine.
#[derive(Debug, Clone)]
pub(crate) struct Robot {
    pub(crate) profile: RobotProfile,
    pub(crate) chassis: RigidBodyHandle,
    wheels: Vec<Wheel>,
    /// Height of the chassis origin above the ground its wheels stand on, metres.
    pub(crate) centre_height: f64,
    /// Ground contacts in the body frame (wheel and caster centres' projections).
    pub(crate) footprint: Vec<Vec2>,
    /// Per-motor gain (left, right).
    pub(crate) gains: [f64; 2],
    /// The duties last given to the motors: they are set again only when they change.
    last: Option<[f64; 2]>,
}

/// What [`RobotBuild::insert`] needs.
pub(crate) struct RobotBuild<'a> {
    pub(crate) profile: &'a RobotProfile,
    pub(crate) pose: Pose,
    /// Height of the ground under the robot, metres.
    pub(crate) ground: f64,
    pub(crate) config: &'a PhysicsConfig,
    /// A fixed body without shape: what a pilot's wheels' grip joints hold against.
    pub(crate) anchor: RigidBodyHandle,
}

impl RobotBuild<'_> {
    /// Inserts the robot's bodies, colliders and wheel joints; returns the robot.
    pub(crate) fn insert(&self, world: &mut rapier3d::pipeline::PhysicsWorld) -> Robot {
        let centre_height = CHASSIS_CLEARANCE_M + CHASSIS_HEIGHT_M / 2.0;
        let (wheel_x, casters): (&[f64], &[f64]) = match self.profile.kind {
            RobotKind::NonPilot => (
                &[0.0],
                &[
                    CASTER_X_FRACTION * self.profile.body.side,
                    -CASTER_X_FRACTION * self.profile.body.side,
                ],
            ),
            RobotKind::Pilot => (&[PILOT_WHEEL_X_M, -PILOT_WHEEL_X_M], &[]),
        };
        let n_wheels = 2 * wheel_x.len();
        let chassis_mass = ROBOT_MASS_KG - WHEEL_MASS_KG * n_wheels as f64;
        let origin = Vector::new(
            self.pose.x as f32,
            self.pose.y as f32,
            (self.ground + centre_height) as f32,
        );
        let turn = AngVector::new(0.0, 0.0, self.pose.theta as f32);
        let chassis = world.insert_body(
            RigidBodyBuilder::dynamic()
                .translation(origin)
                .rotation(turn)
                .can_sleep(false),
        );
        let h = (self.profile.body.side / 2.0 - 5e-4) as f32;
        let body_groups =
            InteractionGroups::new(CHASSIS, TERRAIN | CHASSIS, InteractionTestMode::And);
        world.insert_collider(
            ColliderBuilder::cuboid(h, h, (CHASSIS_HEIGHT_M / 2.0) as f32)
                .mass(chassis_mass as f32)
                .friction(self.config.body_friction as f32)
                .collision_groups(body_groups),
            Some(chassis),
        );
        let mut footprint = Vec::new();
        let ground_groups = InteractionGroups::new(WHEELS, TERRAIN, InteractionTestMode::And);
        for &x in casters {
            let at = Vector::new(x as f32, 0.0, (CASTER_RADIUS_M - centre_height) as f32);
            world.insert_collider(
                ColliderBuilder::ball(CASTER_RADIUS_M as f32)
                    .translation(at)
                    .mass(1e-4)
                    .friction(self.config.caster_friction as f32)
                    .friction_combine_rule(CoefficientCombineRule::Min)
                    .collision_groups(ground_groups),
                Some(chassis),
            );
            footprint.push(Vec2::new(x, 0.0));
        }
        let mut wheels = Vec::new();
        for &x in wheel_x {
            for (side, y) in [(Side::Left, WHEEL_Y_M), (Side::Right, -WHEEL_Y_M)] {
                let local =
                    Vector::new(x as f32, y as f32, (WHEEL_RADIUS_M - centre_height) as f32);
                let (joint, body, collider) = self.wheel(world, chassis, local);
                let grip = (self.profile.kind == RobotKind::Pilot).then(|| {
                    // All six axes free: the joint only carries its sideways motor, set each
                    // step by `Robot::grip`.
                    let joint = GenericJointBuilder::new(JointAxesMask::empty())
                        .contacts_enabled(false)
                        .motor_model(JointAxis::LinY, MotorModel::ForceBased)
                        .motor_velocity(JointAxis::LinY, 0.0, 0.0)
                        .motor_max_force(JointAxis::LinY, 0.0);
                    world.insert_impulse_joint(self.anchor, body, joint)
                });
                wheels.push(Wheel {
                    joint,
                    side,
                    share: 1.0 / wheel_x.len() as f64,
                    body,
                    collider,
                    grip,
                });
                footprint.push(Vec2::new(x, y));
            }
        }
        Robot {
            profile: self.profile.clone(),
            chassis,
            wheels,
            centre_height,
            footprint,
            gains: [1.0, 1.0],
            last: None,
        }
    }

    /// One wheel body at `local` (chassis frame) on a revolute joint about the chassis's y axis:
    /// its joint, body and collider.
    fn wheel(
        &self,
        world: &mut rapier3d::pipeline::PhysicsWorld,
        chassis: RigidBodyHandle,
        local: Vector,
    ) -> (ImpulseJointHandle, RigidBodyHandle, ColliderHandle) {
        let at = *world.bodies[chassis].position() * local;
        let rotation = world.bodies[chassis].rotation().to_scaled_axis();
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .translation(at)
                .rotation(rotation)
                .can_sleep(false),
        );
        // A cylinder's axis is its local y: the axle.
        let collider = world.insert_collider(
            ColliderBuilder::round_cylinder(
                (WHEEL_HALF_WIDTH_M - 0.001) as f32,
                (WHEEL_RADIUS_M - 0.001) as f32,
                0.001,
            )
            .mass(WHEEL_MASS_KG as f32)
            .friction(self.config.wheel_friction as f32)
            .collision_groups(InteractionGroups::new(
                WHEELS,
                TERRAIN,
                InteractionTestMode::And,
            )),
            Some(body),
        );
        let joint = RevoluteJointBuilder::new(Vector::Y)
            .local_anchor1(local)
            .local_anchor2(Vector::ZERO)
            .contacts_enabled(false)
            .motor_model(MotorModel::ForceBased)
            .motor_velocity(0.0, 0.0);
        (
            world.insert_impulse_joint(chassis, body, joint),
            body,
            collider,
        )
    }
}

impl Robot {
    /// Sets the motors for the wheel command `pwm` (§V): dead band, gains, then the DC motor of
    /// the module doc. Joints are touched only when a duty changes.
    pub(crate) fn drive(
        &mut self,
        world: &mut rapier3d::pipeline::PhysicsWorld,
        pwm: Pwm,
        stall: f64,
    ) {
        let p = &self.profile;
        let duty = |m: f64, gain: f64| {
            let m = if m.is_finite() {
                m.clamp(-p.pwm_range, p.pwm_range)
            } else {
                0.0
            };
            if m.abs() < p.m_min {
                0.0
            } else {
                (gain * m / p.pwm_range).clamp(-1.0, 1.0)
            }
        };
        let duties = [
            duty(pwm.left, self.gains[0]),
            duty(pwm.right, self.gains[1]),
        ];
        if self.last == Some(duties) {
            return;
        }
        self.last = Some(duties);
        let free = p.k_v * p.pwm_range / WHEEL_RADIUS_M;
        for w in &self.wheels {
            let d = if w.side == Side::Left {
                duties[0]
            } else {
                duties[1]
            };
            let torque = stall * w.share;
            if let Some(j) = world.impulse_joints.get_mut(w.joint, true) {
                j.data
                    .set_motor_velocity(JointAxis::AngX, (d * free) as f32, (torque / free) as f32)
                    .set_motor_max_force(JointAxis::AngX, torque as f32);
            }
        }
    }

    /// Sets each pilot wheel's sideways friction for the coming step from the wheel's slip and
    /// load now (see [`crate::PhysicsConfig::pilot_lateral_friction`]): anisotropic Coulomb
    /// friction with an elliptic limit, μ_x along the rolling direction and μ_y along the axle,
    /// the force opposing the slip s in the ellipse's metric,
    /// F = −N (μ_x² s_x, μ_y² s_y) / √(μ_x² s_x² + μ_y² s_y²). The engine's contact supplies an
    /// isotropic μ_x (−N μ_x s / |s|); the grip joint adds the rest of the sideways part as a
    /// damper on the sideways slip whose damping is taken from the slip now. That keeps the force
    /// implicit in the slip (stable at any damping, as a rolling wheel's near-zero slip asks)
    /// and homogeneous of degree zero in it, as Coulomb friction is: with motors that hold their
    /// speed, a turn twice as fast in wheel speeds meets the same forces and turns twice as
    /// fast, as eq. 7's ω = k_ω (M_r − M_l) asks.
    pub(crate) fn grip(
        &self,
        world: &mut rapier3d::pipeline::PhysicsWorld,
        config: &PhysicsConfig,
        dt: f64,
    ) {
        let (mu_x, mu_y) = (config.wheel_friction, config.pilot_lateral_friction);
        for w in &self.wheels {
            let Some(grip) = w.grip else { continue };
            let load = normal_load(world, w.collider, dt);
            let body = &world.bodies[w.body];
            let up = Vector::Z;
            let axle = body.rotation() * Vector::Y;
            let side = (axle - up * axle.dot(up)).normalize_or_zero();
            let forward = side.cross(up);
            let contact = body.translation() - up * WHEEL_RADIUS_M as f32;
            let slip = body.velocity_at_point(contact);
            let (sx, sy) = (f64::from(slip.dot(forward)), f64::from(slip.dot(side)));
            // A slip this small counts as this small: the damping stays finite when the wheel
            // rolls without slipping.
            let floor = SLIP_FLOOR_M_S * SLIP_FLOOR_M_S;
            let isotropic = (sx * sx + sy * sy + floor).sqrt();
            let elliptic = (mu_x * mu_x * (sx * sx + floor) + mu_y * mu_y * sy * sy).sqrt();
            let damping = load * (mu_y * mu_y / elliptic - mu_x / isotropic).max(0.0);
            // Sliding purely sideways the ellipse gives μ_y N, of which the contact gives μ_x N.
            let limit = load * (mu_y - mu_x).max(0.0);
            let frame = Pose3::from_parts(
                contact,
                Rotation::from_mat3(&Matrix::from_cols(forward, side, up)),
            );
            let on_wheel = body.position().inverse() * frame;
            if let Some(j) = world.impulse_joints.get_mut(grip, false) {
                j.data
                    .set_local_frame1(frame)
                    .set_local_frame2(on_wheel)
                    .set_motor_velocity(JointAxis::LinY, 0.0, damping as f32)
                    .set_motor_max_force(JointAxis::LinY, limit as f32);
            }
        }
    }
}

/// Slip speed below which a wheel's slip direction is not resolved, m/s (1 mm/s: under a
/// hundredth of a pilot's slowest speed, k_v M_min = 0.144 m/s).
const SLIP_FLOOR_M_S: f64 = 0.001;

/// The normal force on a collider from its contacts in the last step, newtons: the engine's
/// contact impulses over the step (a standing pilot's four wheels sum to its weight, 0.785 N).
fn normal_load(world: &rapier3d::pipeline::PhysicsWorld, collider: ColliderHandle, dt: f64) -> f64 {
    let impulse: f32 = world
        .narrow_phase
        .contact_pairs_with(collider)
        .map(ContactPair::total_impulse_magnitude)
        .sum();
    f64::from(impulse) / dt
}
