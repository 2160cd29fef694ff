//! The paper's single-pair alignment law, eq. 2, as written.
//!
//! û_i = J_i⁺ [Δc_x, Δc_y, atan2(Δc_y, Δc_x) − θ_i + θ_bias], Δc = c_j − c_i.
//!
//! Interpretations (the paper leaves these open):
//! - Δθ is wrapped into (−π/2, π/2] as the paper says; the wrap lets the robot back up toward a
//!   point behind it instead of turning round, since J⁺ gives v = Δc·heading, negative then.
//! - θ_bias applies only to side-by-side pairs (the robot's point lies on its left or right
//!   side); its sign turns the robot toward the partner's side, which "helps the robot to push its
//!   knob into the hole of the other robot".
//! - Gains are unity: v in m/s per metre of error, ω in rad/s per radian. The command is then
//!   made feasible by the robot's polygon.

use puzzle_shared::kinematics::pinv_apply;
use puzzle_shared::{Pose, RobotProfile, wrap_angle};
use std::f64::consts::PI;

/// Eq. 2 for robot `me` whose point `my_point` should meet `partner_point` of the partner.
pub fn eq2_command(
    me: &Pose,
    profile: &RobotProfile,
    my_point: usize,
    partner: &Pose,
    partner_profile: &RobotProfile,
    partner_point: usize,
    theta_bias: f64,
) -> [f64; 2] {
    let ci = profile.body.point_world(me, my_point);
    let cj = partner_profile.body.point_world(partner, partner_point);
    let d = cj - ci;
    let normal = profile.body.points[my_point].normal();
    // A point on the left (normal +y) or right (−y) side: side-by-side alignment.
    let bias = if normal.x.abs() < 0.5 {
        theta_bias * normal.y.signum()
    } else {
        0.0
    };
    let dtheta = wrap_half(d.y.atan2(d.x) - me.theta + bias);
    let u = pinv_apply(me.theta, nalgebra::Vector3::new(d.x, d.y, dtheta));
    let (v, w) = profile.clamp_keep_speed(u[0], u[1]);
    [v, w]
}

/// Wraps an angle into (−π/2, π/2].
fn wrap_half(a: f64) -> f64 {
    let mut r = wrap_angle(a);
    if r > PI / 2.0 {
        r -= PI;
    } else if r <= -PI / 2.0 {
        r += PI;
    }
    r
}
