//! The PWM mapping of §V: wheel commands that best realise u* = [v*, ω*].
//!
//! argmin over (M_r, M_l) of μ_v (k_v (M_r + M_l)/2 − v*)² + μ_ω (k_ω (M_r − M_l) − ω*)²
//! subject to M_min ≤ |M| ≤ M_max for each wheel. We read the constraint as "each wheel is either
//! off or inside the start-up band": a wheel at 0 is what stops a robot, and the paper's robots
//! do stop. Each wheel's feasible set is then {0} ∪ [M_min, M_max] ∪ [−M_max, −M_min]; we solve the
//! nine convex box problems exactly and keep the best. The weights default to the inverse squared
//! top speeds, so a unit of each error is "the same fraction of what the robot can do".

use puzzle_shared::RobotProfile;

/// Weights μ_v, μ_ω of the §V least squares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PwmWeights {
    /// μ_v: weight of the squared speed error, per (m/s)².
    pub mu_v: f64,
    /// μ_ω: weight of the squared turn-rate error, per (rad/s)².
    pub mu_omega: f64,
}

impl PwmWeights {
    /// The default weights: μ_v = 1 / v_max², μ_ω = 1 / ω_max², so a unit of each error is the
    /// same fraction of what the robot can do.
    pub fn for_profile(p: &RobotProfile) -> Self {
        Self {
            mu_v: 1.0 / (p.v_max * p.v_max),
            mu_omega: 1.0 / (p.omega_max * p.omega_max),
        }
    }
}

/// Wheel commands (left, right), PWM counts.
pub fn map_to_pwm(p: &RobotProfile, v: f64, omega: f64, w: PwmWeights) -> (f64, f64) {
    if !v.is_finite() || !omega.is_finite() || (v == 0.0 && omega == 0.0) {
        return (0.0, 0.0);
    }
    let bands = [(0.0, 0.0), (p.m_min, p.m_max), (-p.m_max, -p.m_min)];
    let cost = |l: f64, r: f64| {
        let ev = p.k_v * (r + l) / 2.0 - v;
        let ew = p.k_omega * (r - l) - omega;
        w.mu_v * ev * ev + w.mu_omega * ew * ew
    };
    let mut best = (0.0, 0.0, cost(0.0, 0.0));
    for bl in bands {
        for br in bands {
            let (l, r) = box_minimum(p, v, omega, w, bl, br);
            let c = cost(l, r);
            if c < best.2 - 1e-15 {
                best = (l, r, c);
            }
        }
    }
    (best.0, best.1)
}

/// Exact minimiser of the convex quadratic over the box bl × br.
fn box_minimum(
    p: &RobotProfile,
    v: f64,
    omega: f64,
    w: PwmWeights,
    bl: (f64, f64),
    br: (f64, f64),
) -> (f64, f64) {
    // Unconstrained optimum realises (v, ω) exactly.
    let (l0, r0) = (
        v / p.k_v - omega / (2.0 * p.k_omega),
        v / p.k_v + omega / (2.0 * p.k_omega),
    );
    if (bl.0..=bl.1).contains(&l0) && (br.0..=br.1).contains(&r0) {
        return (l0, r0);
    }
    // Otherwise the optimum is on the boundary: minimise along each edge.
    // cost(l, r) = A l² + B r² + 2 C l r + linear terms; along an edge with l fixed:
    // ∂/∂r = 0 gives r, clamped to the edge.
    let a_v = p.k_v / 2.0;
    let qa = w.mu_v * a_v * a_v + w.mu_omega * p.k_omega * p.k_omega; // coefficient of l² and of r²
    let qc = w.mu_v * a_v * a_v - w.mu_omega * p.k_omega * p.k_omega; // coefficient of l·r (×2 in the form)
    let lin_l = -2.0 * (w.mu_v * a_v * v - w.mu_omega * p.k_omega * omega);
    let lin_r = -2.0 * (w.mu_v * a_v * v + w.mu_omega * p.k_omega * omega);
    let cost = |l: f64, r: f64| qa * l * l + qa * r * r + 2.0 * qc * l * r + lin_l * l + lin_r * r;
    let mut cands = Vec::with_capacity(8);
    for l in [bl.0, bl.1] {
        let r = (-(2.0 * qc * l + lin_r) / (2.0 * qa)).clamp(br.0, br.1);
        cands.push((l, r));
    }
    for r in [br.0, br.1] {
        let l = (-(2.0 * qc * r + lin_l) / (2.0 * qa)).clamp(bl.0, bl.1);
        cands.push((l, r));
    }
    cands
        .into_iter()
        .min_by(|x, y| cost(x.0, x.1).total_cmp(&cost(y.0, y.1)))
        .unwrap_or((0.0, 0.0))
}

/// (v, ω) that wheel commands produce by eq. 7 (no dead band, no noise).
pub fn pwm_to_velocity(p: &RobotProfile, left: f64, right: f64) -> (f64, f64) {
    (p.k_v * (right + left) / 2.0, p.k_omega * (right - left))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_when_inside_band_and_zero_for_zero() {
        let p = RobotProfile::non_pilot();
        let w = PwmWeights::for_profile(&p);
        let (l, r) = map_to_pwm(&p, 0.06, 0.284, w);
        let (v, om) = pwm_to_velocity(&p, l, r);
        assert!(
            (v - 0.06).abs() < 1e-9 && (om - 0.284).abs() < 1e-9,
            "{l} {r}"
        );
        assert_eq!(map_to_pwm(&p, 0.0, 0.0, w), (0.0, 0.0));
    }

    #[test]
    fn tiny_command_respects_the_dead_band() {
        let p = RobotProfile::non_pilot();
        let (l, r) = map_to_pwm(&p, 0.005, 0.0, PwmWeights::for_profile(&p));
        for m in [l, r] {
            assert!(m == 0.0 || (p.m_min..=p.m_max).contains(&m.abs()), "{m}");
        }
    }
}
