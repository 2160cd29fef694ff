//! The unicycle of the paper's eq. 1: ṗ = J(θ) u with u = [v, ω].

use crate::math::{Pose, wrap_angle};
use nalgebra::{Matrix2x3, Matrix3x2, Vector2, Vector3};

/// J_i of eq. 1.
pub fn jacobian(theta: f64) -> Matrix3x2<f64> {
    let (s, c) = theta.sin_cos();
    Matrix3x2::new(c, 0.0, s, 0.0, 0.0, 1.0)
}

/// J_i⁺, the Moore–Penrose pseudo-inverse of J_i. Since the columns of J are orthonormal,
/// J⁺ = Jᵀ: v is the projection of the position error on the heading, ω the heading error.
pub fn jacobian_pinv(theta: f64) -> Matrix2x3<f64> {
    jacobian(theta).transpose()
}

/// J⁺ applied to a pose-space difference [Δx, Δy, Δθ].
pub fn pinv_apply(theta: f64, d: Vector3<f64>) -> Vector2<f64> {
    jacobian_pinv(theta) * d
}

/// Integrates eq. 1 exactly over `dt` for constant (v, ω) (an arc, or a straight line).
pub fn integrate(p: &Pose, v: f64, omega: f64, dt: f64) -> Pose {
    let th = p.theta;
    let dth = omega * dt;
    if dth.abs() < 1e-9 {
        let mid = th + 0.5 * dth;
        return Pose::new(
            p.x + v * dt * mid.cos(),
            p.y + v * dt * mid.sin(),
            wrap_angle(th + dth),
        );
    }
    let r = v / omega;
    Pose::new(
        p.x + r * ((th + dth).sin() - th.sin()),
        p.y - r * ((th + dth).cos() - th.cos()),
        wrap_angle(th + dth),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinv_is_left_inverse() {
        let j = jacobian(0.7);
        let p = jacobian_pinv(0.7);
        let id = p * j;
        assert!((id - nalgebra::Matrix2::identity()).norm() < 1e-12);
    }

    #[test]
    fn arc_matches_small_steps() {
        let start = Pose::new(0.1, 0.2, 0.3);
        let exact = integrate(&start, 0.05, 1.2, 1.0);
        let mut p = start;
        for _ in 0..10_000 {
            p = integrate(&p, 0.05, 0.0, 1e-4);
            p.theta = wrap_angle(p.theta + 1.2e-4);
        }
        assert!((p.x - exact.x).abs() < 1e-4 && (p.y - exact.y).abs() < 1e-4);
    }
}
