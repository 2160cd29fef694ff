//! Calibration of one robot's motors (paper §VI-A) as pure functions: the grid of PWM holds,
//! a hold's mean (v, ω) from its tracked poses, and the fit of eq. 7 — v = k_v (M_r + M_l)/2,
//! ω = k_ω (M_r − M_l) — with the dead band M_min and the feasibility polygon's corners read
//! off the measured points. No clocks, sockets or files: `puzzle calibrate` drives the holds
//! through [`crate::rig`] and hands what it measured here.
//!
//! How each number is read:
//! - **M_min**: a hold *moved* when its |v| or |ω| is over [`FitOptions::moving_v`] or
//!   [`FitOptions::moving_omega`]. A hold that moved had a wheel at or above the dead band and
//!   one that stood still had both below it, so M_min lies above the largest max(|M_l|, |M_r|)
//!   of the still holds and at or below the smallest of the moving ones; the latter is M_min.
//! - **k_v, k_ω**: least squares through the origin, each on its own, over the holds that moved
//!   with both wheels at or above M_min. A hold whose measured |v| or |ω| falls short of the
//!   fit by more than [`FitOptions::edge_shortfall`] lies on the polygon's edge (the robot
//!   cannot do what eq. 7 asks there); the worst such hold is left out and the fit repeated
//!   until none is left.
//! - **B** = (b_v, 0): the largest v among the forward holds with |ω| ≤
//!   [`FitOptions::straight_omega`]. **A** = (a_v, −a_ω): the forward hold of largest |ω|, with
//!   its v (the polygon is symmetric in ω, so A' = (a_v, a_ω)).

use crate::link::WheelPwm;
use puzzle_shared::{Pose, wrap_angle};

/// The largest |PWM| a grid level may have (the firmware's limit).
pub const MAX_LEVEL: i32 = crate::puzzlebot::MAX_PWM;

/// The holds of a grid: every pair (M_l, M_r) of `levels` but (0, 0), each followed by its
/// mirror (−M_l, −M_r), which drives the robot back along about the same path (so the
/// calibration keeps to a small patch of floor) and measures the v ≤ 0 half.
pub fn grid(levels: &[i32]) -> Result<Vec<WheelPwm>, String> {
    if let Some(l) = levels.iter().find(|l| l.abs() > MAX_LEVEL) {
        return Err(format!("grid level {l} is beyond ±{MAX_LEVEL}"));
    }
    let mut levels = levels.to_vec();
    levels.sort_unstable();
    levels.dedup();
    let mut holds = Vec::new();
    for &left in &levels {
        for &right in &levels {
            if (left, right) != (0, 0) {
                holds.push(WheelPwm { left, right });
                holds.push(WheelPwm {
                    left: -left,
                    right: -right,
                });
            }
        }
    }
    if holds.is_empty() {
        return Err("the grid has no level but 0: nothing would move".into());
    }
    Ok(holds)
}

/// One hold's mean (v, ω) from the tracked poses after its transient, `(seconds, pose)` in
/// time order: v sums each step's displacement along the mean heading of the step, ω the
/// wrapped heading changes, both over the time the samples span. Summing steps (rather than
/// taking the end points) keeps a turn of more than half a revolution, and the tracker's
/// position noise telescopes out of the sum. None with fewer than two samples or no time.
pub fn hold_velocity(samples: &[(f64, Pose)]) -> Option<(f64, f64)> {
    let (first, last) = (samples.first()?, samples.last()?);
    let span = last.0 - first.0;
    if samples.len() < 2 || span <= 0.0 {
        return None;
    }
    let (mut along, mut turn) = (0.0, 0.0);
    for w in samples.windows(2) {
        let (a, b) = (w[0].1, w[1].1);
        let dtheta = wrap_angle(b.theta - a.theta);
        let heading = a.theta + dtheta / 2.0;
        along += (b.x - a.x) * heading.cos() + (b.y - a.y) * heading.sin();
        turn += dtheta;
    }
    Some((along / span, turn / span))
}

/// One hold as measured: the PWM held and the mean (v, ω) over it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    pub pwm: WheelPwm,
    /// m/s.
    pub v: f64,
    /// rad/s.
    pub omega: f64,
}

/// The thresholds of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// A hold moved when |v| is at least this, m/s ...
    pub moving_v: f64,
    /// ... or |ω| at least this, rad/s.
    pub moving_omega: f64,
    /// A hold whose |v| or |ω| falls short of the fit by more than this fraction of the fit
    /// (and by more than the moving thresholds) is on the polygon's edge and left out.
    pub edge_shortfall: f64,
    /// |ω| up to this counts as straight, for B, rad/s.
    pub straight_omega: f64,
    /// Fewer usable holds than this is an error.
    pub min_holds: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            moving_v: 0.005,
            moving_omega: 0.05,
            edge_shortfall: 0.2,
            straight_omega: 0.1,
            min_holds: 3,
        }
    }
}

/// What a calibration found.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// m/s per PWM count.
    pub k_v: f64,
    /// rad/s per PWM count.
    pub k_omega: f64,
    /// The smallest |PWM| seen to move a wheel.
    pub m_min: i32,
    /// The largest |PWM| seen to move nothing (M_min is above it); None: every hold moved.
    pub still_up_to: Option<i32>,
    /// Corner A = (a_v, −a_ω); None without a forward turning hold.
    pub a: Option<[f64; 2]>,
    /// Corner B = (b_v, 0); None without a forward straight hold.
    pub b_v: Option<f64>,
    /// Holds the fit used.
    pub fitted: usize,
    /// Holds left out on the polygon's edge.
    pub on_edge: usize,
    /// Holds left out with a wheel below the dead band (or that did not move).
    pub below_dead_band: usize,
}

/// Why the holds do not make a calibration.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FitError {
    #[error("none of the {holds} holds moved the robot: raise the grid's levels")]
    NoMotion { holds: usize },
    #[error(
        "{usable} usable holds (both wheels at or above the dead band, off the polygon's edge), {needed} needed: add grid levels above the dead band"
    )]
    TooFew { usable: usize, needed: usize },
    #[error("no usable hold turns (M_r = M_l in every one): k_ω cannot be fitted; add grid levels")]
    NoTurn,
}

fn moved(h: &Hold, o: &FitOptions) -> bool {
    h.v.abs() >= o.moving_v || h.omega.abs() >= o.moving_omega
}

fn big_wheel(p: WheelPwm) -> i32 {
    p.left.abs().max(p.right.abs())
}

fn small_wheel(p: WheelPwm) -> i32 {
    p.left.abs().min(p.right.abs())
}

/// (M_r + M_l)/2 and M_r − M_l.
fn mean_and_difference(p: WheelPwm) -> (f64, f64) {
    let (l, r) = (f64::from(p.left), f64::from(p.right));
    ((r + l) / 2.0, r - l)
}

/// Least squares through the origin of eq. 7 over `holds`: (k_v, k_ω); k_ω is None when no
/// hold turns.
fn least_squares(holds: &[Hold]) -> (f64, Option<f64>) {
    let (mut sv, mut ss, mut sw, mut sd) = (0.0, 0.0, 0.0, 0.0);
    for h in holds {
        let (s, d) = mean_and_difference(h.pwm);
        sv += h.v * s;
        ss += s * s;
        sw += h.omega * d;
        sd += d * d;
    }
    let k_v = if ss > 0.0 { sv / ss } else { 0.0 };
    (k_v, (sd > 0.0).then(|| sw / sd))
}

/// The rounds of the edge rule the fit takes at most (it settles in two or three).
const MAX_ROUNDS: usize = 20;

/// The hold falls short of the fit by more than the edge rule allows, in v or in ω.
fn on_the_edge(h: &Hold, k_v: f64, k_omega: f64, o: &FitOptions) -> bool {
    let (s, d) = mean_and_difference(h.pwm);
    let short = |measured: f64, fit: f64, floor: f64| {
        let gap = fit.abs() - measured.abs();
        gap > floor && gap > o.edge_shortfall * fit.abs()
    };
    short(h.v, k_v * s, o.moving_v) || short(h.omega, k_omega * d, o.moving_omega)
}

/// The median of measured / PWM over the holds whose PWM term (of the mean and the
/// difference) is not zero.
fn median_ratio(
    holds: &[Hold],
    term: impl Fn(f64, f64) -> f64,
    measured: impl Fn(&Hold) -> f64,
) -> Option<f64> {
    let mut r: Vec<f64> = holds
        .iter()
        .filter_map(|h| {
            let (s, d) = mean_and_difference(h.pwm);
            let x = term(s, d);
            (x != 0.0).then(|| measured(h) / x)
        })
        .collect();
    r.sort_by(f64::total_cmp);
    let n = r.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(r[n / 2]),
        _ => Some((r[n / 2 - 1] + r[n / 2]) / 2.0),
    }
}

/// Fits eq. 7, the dead band and the polygon's corners to the holds (see the module's doc).
pub fn fit(holds: &[Hold], o: &FitOptions) -> Result<Calibration, FitError> {
    let m_min = holds
        .iter()
        .filter(|h| moved(h, o))
        .map(|h| big_wheel(h.pwm))
        .min()
        .ok_or(FitError::NoMotion { holds: holds.len() })?;
    let still_up_to = holds
        .iter()
        .filter(|h| !moved(h, o))
        .map(|h| big_wheel(h.pwm))
        .max();
    let mut kept: Vec<Hold> = holds
        .iter()
        .filter(|h| moved(h, o) && small_wheel(h.pwm) >= m_min)
        .copied()
        .collect();
    let below_dead_band = holds.len() - kept.len();
    if kept.len() < o.min_holds {
        return Err(FitError::TooFew {
            usable: kept.len(),
            needed: o.min_holds,
        });
    }
    let usable = kept.clone();
    // Start from the median ratios, which the holds on the edge (each short of eq. 7) cannot
    // drag down while they are fewer than half; then alternate: leave out the holds short of
    // the fit, fit the rest, until the set left out stays the same.
    let (mut k_v, mut k_omega) = (
        median_ratio(&usable, |s, _| s, |h| h.v).unwrap_or(0.0),
        median_ratio(&usable, |_, d| d, |h| h.omega).ok_or(FitError::NoTurn)?,
    );
    for _ in 0..MAX_ROUNDS {
        let next: Vec<Hold> = usable
            .iter()
            .filter(|h| !on_the_edge(h, k_v, k_omega, o))
            .copied()
            .collect();
        if next.len() < o.min_holds {
            return Err(FitError::TooFew {
                usable: next.len(),
                needed: o.min_holds,
            });
        }
        let (v, w) = least_squares(&next);
        let same = next == kept;
        (k_v, k_omega, kept) = (v, w.ok_or(FitError::NoTurn)?, next);
        if same {
            break;
        }
    }
    let on_edge = usable.len() - kept.len();
    let forward: Vec<&Hold> = holds.iter().filter(|h| moved(h, o) && h.v > 0.0).collect();
    let b_v = forward
        .iter()
        .filter(|h| h.omega.abs() <= o.straight_omega)
        .map(|h| h.v)
        .max_by(f64::total_cmp);
    let a = forward
        .iter()
        .filter(|h| h.omega.abs() > o.straight_omega)
        .max_by(|x, y| x.omega.abs().total_cmp(&y.omega.abs()))
        .map(|h| [h.v, -h.omega.abs()]);
    Ok(Calibration {
        k_v,
        k_omega,
        m_min,
        still_up_to,
        a,
        b_v,
        fitted: kept.len(),
        on_edge,
        below_dead_band,
    })
}

/// The calibration as TOML, with the names of [`puzzle_shared::RobotProfile`]'s fields.
/// Scenario files take a robot's `kind` only (the kind's profile is built in), so the snippet
/// says where the numbers go rather than pretending a field that is not read.
pub fn profile_snippet(robot: u32, c: &Calibration) -> String {
    let mut s = format!(
        "# robot {robot}: puzzle calibrate, {} holds fitted ({} on the polygon's edge and {} below the dead band left out)\n",
        c.fitted, c.on_edge, c.below_dead_band
    );
    s.push_str(
        "# Scenario files do not read these fields yet (a [[robot]] takes its kind's built-in\n\
         # profile): they are RobotProfile's, for shared/core/src/profile.rs.\n",
    );
    s.push_str(&format!("k_v = {:.6}\nk_omega = {:.5}\n", c.k_v, c.k_omega));
    s.push_str(&format!("m_min = {:.1}\n", f64::from(c.m_min)));
    match c.a {
        Some([v, w]) => s.push_str(&format!("a_v = {v:.4}\na_omega = {:.4}\n", w.abs())),
        None => s.push_str("# a_v, a_omega: no forward hold turned\n"),
    }
    match c.b_v {
        Some(v) => s.push_str(&format!("b_v = {v:.4}\n")),
        None => s.push_str("# b_v: no forward hold went straight\n"),
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// A robot of eq. 7 with a dead band and an optional cap on |ω| (the polygon's edge).
    fn holds_of(levels: &[i32], k_v: f64, k_omega: f64, m_min: i32, cap: f64) -> Vec<Hold> {
        grid(levels)
            .unwrap()
            .into_iter()
            .map(|pwm| {
                let wheel = |m: i32| if m.abs() < m_min { 0.0 } else { f64::from(m) };
                let (l, r) = (wheel(pwm.left), wheel(pwm.right));
                Hold {
                    pwm,
                    v: k_v * (r + l) / 2.0,
                    omega: (k_omega * (r - l)).clamp(-cap, cap),
                }
            })
            .collect()
    }

    #[test]
    fn the_grid_pairs_every_level_and_mirrors_each_hold() {
        let g = grid(&[0, 100, 100, 50]).unwrap();
        assert_eq!(
            g.len(),
            2 * 8,
            "3 levels: 9 pairs but (0, 0), each mirrored"
        );
        assert!(!g.contains(&WheelPwm::BRAKE));
        for pair in g.chunks(2) {
            assert_eq!(pair[1].left, -pair[0].left);
            assert_eq!(pair[1].right, -pair[0].right);
        }
        assert!(grid(&[0]).is_err());
        assert!(grid(&[0, 251]).unwrap_err().contains("251"));
    }

    #[test]
    fn a_hold_velocity_follows_an_arc_past_half_a_turn() {
        let (v, w) = (0.08, 1.5);
        let samples: Vec<(f64, Pose)> = (0..=300)
            .map(|k| {
                let t = f64::from(k) * 0.01;
                let th = 0.3 + w * t;
                let r = v / w;
                let pose = Pose::new(
                    r * (th.sin() - 0.3f64.sin()),
                    -r * (th.cos() - 0.3f64.cos()),
                    wrap_angle(th),
                );
                (10.0 + t, pose)
            })
            .collect();
        let (mv, mw) = hold_velocity(&samples).unwrap();
        assert!((mv - v).abs() < 1e-4 * v, "{mv}");
        assert!((mw - w).abs() < 1e-9, "{mw}");
        assert_eq!(hold_velocity(&samples[..1]), None);
    }

    #[test]
    fn noise_free_holds_give_eq_7_back_exactly() {
        let levels = [0, 40, 70, 100, 130];
        let c = fit(
            &holds_of(&levels, 0.0006, 0.0142, 60, 1e9),
            &FitOptions::default(),
        )
        .unwrap();
        assert!((c.k_v - 0.0006).abs() < 1e-12, "{c:?}");
        assert!((c.k_omega - 0.0142).abs() < 1e-12, "{c:?}");
        assert_eq!((c.m_min, c.still_up_to), (70, Some(40)));
        assert_eq!(c.on_edge, 0);
        // Both wheels at 70 or more: 3 × 3 pairs, mirrored.
        assert_eq!(c.fitted, 18);
        assert_eq!(c.below_dead_band, 2 * 24 - 18);
        assert!((c.b_v.unwrap() - 0.0006 * 130.0).abs() < 1e-12);
        let a = c.a.unwrap();
        // The hardest forward turn: one wheel at 130, the other below the dead band.
        assert!((a[1] + 0.0142 * 130.0).abs() < 1e-12, "{a:?}");
        assert!(a[0] > 0.0);
    }

    #[test]
    fn holds_on_the_polygons_edge_are_left_out() {
        // |ω| capped at 0.6 rad/s: the pairs 70/130 (ω = 0.85) are on the edge.
        let holds = holds_of(&[70, 100, 130], 0.0006, 0.0142, 60, 0.6);
        let c = fit(&holds, &FitOptions::default()).unwrap();
        assert_eq!(c.on_edge, 4, "{c:?}");
        assert!((c.k_omega - 0.0142).abs() < 1e-9, "{c:?}");
        assert_eq!(c.still_up_to, None);
    }

    #[test]
    fn noisy_holds_are_within_tolerance() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (nv, nw) = (
            Normal::new(0.0, 0.002).unwrap(),
            Normal::new(0.0, 0.03).unwrap(),
        );
        let holds: Vec<Hold> = holds_of(&[0, 40, 80, 120, 160], 0.0024, 0.0033, 60, 1e9)
            .into_iter()
            .map(|h| Hold {
                v: h.v + nv.sample(&mut rng),
                omega: h.omega + nw.sample(&mut rng),
                ..h
            })
            .collect();
        let c = fit(&holds, &FitOptions::default()).unwrap();
        assert!((c.k_v / 0.0024 - 1.0).abs() < 0.02, "{c:?}");
        assert!((c.k_omega / 0.0033 - 1.0).abs() < 0.05, "{c:?}");
        assert_eq!(c.m_min, 80);
    }

    #[test]
    fn too_few_usable_holds_is_a_clear_error() {
        let o = FitOptions::default();
        let still = holds_of(&[0, 20, 40], 0.0006, 0.0142, 60, 1e9);
        assert_eq!(fit(&still, &o), Err(FitError::NoMotion { holds: 16 }));
        // Only one level above the dead band: (100, 100) and its mirror, neither turning.
        let one = holds_of(&[0, 40, 100], 0.0006, 0.0142, 60, 1e9);
        let e = fit(&one, &o).unwrap_err();
        assert_eq!(
            e,
            FitError::TooFew {
                usable: 2,
                needed: 3
            }
        );
        assert!(e.to_string().contains("2 usable holds"), "{e}");
        let straight = fit(&one, &FitOptions { min_holds: 2, ..o }).unwrap_err();
        assert_eq!(straight, FitError::NoTurn);
    }

    #[test]
    fn the_snippet_names_the_profiles_fields() {
        let c = fit(
            &holds_of(&[0, 40, 70, 100], 0.0006, 0.0142, 60, 1e9),
            &FitOptions::default(),
        )
        .unwrap();
        let s = profile_snippet(3, &c);
        for field in [
            "k_v = 0.000600",
            "k_omega = 0.01420",
            "m_min = 70.0",
            "a_v",
            "a_omega",
            "b_v",
        ] {
            assert!(s.contains(field), "{field} in {s}");
        }
        assert!(s.contains("do not read these fields"), "{s}");
    }
}
