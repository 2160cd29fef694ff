//! Robot kinds and their calibrated actuation (paper §V and §VI-A).

use crate::geometry::BodyGeometry;
use serde::{Deserialize, Serialize};

/// The two kinds of the heterogeneous swarm (paper §V).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobotKind {
    /// Caster wheels: turns sharply, cannot climb a step.
    NonPilot,
    /// Four geared wheels: climbs onto platforms, needs a large v to turn.
    Pilot,
}

impl RobotKind {
    /// The kind's name in scenario files and messages (`non-pilot`, `pilot`).
    pub fn as_str(&self) -> &'static str {
        match self {
            RobotKind::NonPilot => "non-pilot",
            RobotKind::Pilot => "pilot",
        }
    }
}

/// A convex polygon in the (v, ω) plane as half-planes gᵀu ≤ h.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    /// Each half-plane as (g, h): the points u with gᵀu ≤ h.
    pub halfplanes: Vec<([f64; 2], f64)>,
}

impl Polygon {
    /// Half-planes of the convex polygon with the given vertices (either orientation).
    pub fn from_vertices(v: &[[f64; 2]]) -> Self {
        let n = v.len();
        let area2: f64 = (0..n)
            .map(|k| v[k][0] * v[(k + 1) % n][1] - v[(k + 1) % n][0] * v[k][1])
            .sum();
        let ccw = area2 > 0.0;
        let mut halfplanes = Vec::with_capacity(n);
        for k in 0..n {
            let (a, b) = if ccw {
                (v[k], v[(k + 1) % n])
            } else {
                (v[(k + 1) % n], v[k])
            };
            // Outward normal of a counter-clockwise edge a→b is (e_y, −e_x).
            let g = [b[1] - a[1], -(b[0] - a[0])];
            let h = g[0] * a[0] + g[1] * a[1];
            halfplanes.push((g, h));
        }
        Self { halfplanes }
    }

    /// `u` is inside, or outside by at most `tol` (distance to each half-plane's line).
    pub fn contains(&self, u: [f64; 2], tol: f64) -> bool {
        self.halfplanes.iter().all(|(g, h)| {
            let norm = (g[0] * g[0] + g[1] * g[1]).sqrt();
            (g[0] * u[0] + g[1] * u[1] - h) / norm <= tol
        })
    }
}

/// Calibrated description of one robot kind. Velocities in m/s and rad/s, PWM in counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotProfile {
    /// Pilot or non-pilot.
    pub kind: RobotKind,
    /// Eq. 7: v = k_v (M_r + M_l) / 2, m/s per PWM count.
    pub k_v: f64,
    /// Eq. 7: ω = k_ω (M_r − M_l), rad/s per PWM count.
    pub k_omega: f64,
    /// Calibration point A = (a_v, −a_ω) of §VI-A; the polygon is O, A, B, A' (A' = (a_v, a_ω)).
    pub a_v: f64,
    /// The ω of calibration point A' (A has −a_ω), rad/s.
    pub a_omega: f64,
    /// Calibration point B = (b_v, 0): the top speed.
    pub b_v: f64,
    /// Largest PWM count the motor driver accepts (0..=pwm_range).
    pub pwm_range: f64,
    /// Start-up PWM: a wheel commanded below it does not turn (§V).
    pub m_min: f64,
    /// Largest PWM the controller uses (§V).
    pub m_max: f64,
    /// Box limits on the command, |v| ≤ v_max, |ω| ≤ omega_max (the QP's box).
    pub v_max: f64,
    /// See [`Self::v_max`].
    pub omega_max: f64,
    /// The body's outline and connection points.
    pub body: BodyGeometry,
}

impl RobotProfile {
    /// Non-pilot calibration of §VI-A: k_v = 0.0006, k_ω = 0.0142, A = (0.037, −2.19), B = (0.11, 0).
    pub fn non_pilot() -> Self {
        Self {
            kind: RobotKind::NonPilot,
            k_v: 0.0006,
            k_omega: 0.0142,
            a_v: 0.037,
            a_omega: 2.19,
            b_v: 0.11,
            pwm_range: 255.0,
            m_min: 60.0,
            m_max: 180.0,
            v_max: 0.11,
            omega_max: 2.19,
            body: BodyGeometry::puzzlebot(),
        }
    }

    /// Pilot calibration of §VI-A: k_v = 0.0024, k_ω = 0.0033, A = (0.34, −0.561), B = (0.47, 0).
    pub fn pilot() -> Self {
        Self {
            kind: RobotKind::Pilot,
            k_v: 0.0024,
            k_omega: 0.0033,
            a_v: 0.34,
            a_omega: 0.561,
            b_v: 0.47,
            pwm_range: 255.0,
            m_min: 60.0,
            m_max: 180.0,
            v_max: 0.47,
            omega_max: 0.561,
            body: BodyGeometry::puzzlebot(),
        }
    }

    /// The calibrated profile of `kind` ([`Self::non_pilot`] or [`Self::pilot`]).
    pub fn for_kind(kind: RobotKind) -> Self {
        match kind {
            RobotKind::NonPilot => Self::non_pilot(),
            RobotKind::Pilot => Self::pilot(),
        }
    }

    /// One convex half of the feasibility region: `sign` ≥ 0 gives O, A, B, A' (v ≥ 0), a negative
    /// sign its mirror into v ≤ 0. The full region is the union of both halves; they meet only
    /// at the origin, which is why a robot cannot turn in place.
    pub fn polygon_half(&self, sign: f64) -> Polygon {
        let s = if sign >= 0.0 { 1.0 } else { -1.0 };
        Polygon::from_vertices(&[
            [0.0, 0.0],
            [s * self.a_v, -self.a_omega],
            [s * self.b_v, 0.0],
            [s * self.a_v, self.a_omega],
        ])
    }

    /// Whether (v, ω) lies in the feasibility region (either half) and the box.
    pub fn is_feasible(&self, v: f64, omega: f64, tol: f64) -> bool {
        v.abs() <= self.v_max + tol
            && omega.abs() <= self.omega_max + tol
            && self.polygon_half(v).contains([v, omega], tol)
    }

    /// Largest |ω| the polygon allows at linear speed `v`.
    pub fn omega_limit(&self, v: f64) -> f64 {
        let a = v.abs();
        let lim = if a <= self.a_v {
            self.a_omega * a / self.a_v
        } else if a <= self.b_v {
            self.a_omega * (self.b_v - a) / (self.b_v - self.a_v)
        } else {
            0.0
        };
        lim.min(self.omega_max)
    }

    /// Makes a command feasible while keeping its linear speed where possible: |v| is capped at
    /// the top speed, then ω is clamped to what the polygon allows at that v. A free robot uses
    /// this in place of the closest-point projection, which near the origin would shrink a turn
    /// command to almost nothing (the polygon is a thin wedge there).
    pub fn clamp_keep_speed(&self, v: f64, omega: f64) -> (f64, f64) {
        let v = v.clamp(-self.v_max.min(self.b_v), self.v_max.min(self.b_v));
        let lim = self.omega_limit(v);
        (v, omega.clamp(-lim, lim))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_has_origin_as_vertex_and_calibration_points_inside() {
        for p in [RobotProfile::non_pilot(), RobotProfile::pilot()] {
            assert!(p.is_feasible(0.0, 0.0, 1e-12));
            assert!(p.is_feasible(p.a_v, -p.a_omega, 1e-9));
            assert!(p.is_feasible(-p.b_v, 0.0, 1e-9));
            assert!(!p.is_feasible(0.0, 0.1, 1e-9), "no turn in place");
            assert!(!p.is_feasible(p.b_v * 1.01, 0.0, 1e-9));
        }
    }

    #[test]
    fn clamp_keep_speed_is_feasible() {
        let p = RobotProfile::non_pilot();
        for (v, w) in [(0.01, 3.0), (-0.05, -2.0), (0.2, 0.5), (0.0, 1.0)] {
            let (cv, cw) = p.clamp_keep_speed(v, w);
            assert!(p.is_feasible(cv, cw, 1e-9), "{v} {w} -> {cv} {cw}");
        }
    }
}
