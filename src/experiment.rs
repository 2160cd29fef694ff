//! The gap-crossing experiment of §VII-C (Fig. 7): coupled line and mesh assemblies of 1–9
//! robots, with no pilot or a pilot in front, at the back or both, drive across gaps of
//! 10–105 mm to a platform 6 mm higher, heading 20° off the gap's normal; several seeded trials
//! each. A trial counts the robots that end standing on the far platform.
//!
//! Each trial is the world model alone (platforms, support, steps; see `puzzle_world::support`):
//! the assembly starts coupled, 3 cm before the edge, and every robot is commanded the same
//! straight û = (0.1 m/s, 0). With equal headings that û is exactly what the assembly QP of eq. 6
//! returns (it keeps every pair), so the QP is not run; each robot's PWM comes from the §V
//! mapping, and the world adds its actuation noise (seeded per trial).
//!
//! Everything here is a function of its inputs; the command writes the files.

use puzzle_agent::pwm::{PwmWeights, map_to_pwm};
use puzzle_physics::PhysicsConfig;
use puzzle_shared::goal::{Goal, GoalLayout};
use puzzle_shared::{Pose, RobotKind, RobotProfile, Terrain};
use puzzle_world::{Pwm, World, WorldConfig};
use serde::Serialize;
use std::fmt::Write as _;

mod physical;

/// Layout of the assembly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    Line,
    Mesh,
}

impl Layout {
    pub fn name(&self) -> &'static str {
        match self {
            Layout::Line => "line",
            Layout::Mesh => "mesh",
        }
    }
}

/// Where the pilots sit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Pilots {
    None,
    Front,
    Back,
    Both,
}

impl Pilots {
    pub fn name(&self) -> &'static str {
        match self {
            Pilots::None => "none",
            Pilots::Front => "front",
            Pilots::Back => "back",
            Pilots::Both => "both",
        }
    }
}

/// What the sweep covers.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    pub layouts: Vec<Layout>,
    pub robots: Vec<usize>,
    pub pilots: Vec<Pilots>,
    /// Gap lengths, metres.
    pub gaps: Vec<f64>,
    pub trials: u32,
    pub seed: u64,
    /// Rise of the far platform, metres (the paper: 6 mm).
    pub step_height: f64,
    /// Heading of the assembly off the gap's normal, radians (the paper: 20°).
    pub heading: f64,
    /// Run in the physical world with these parameters (`None`: the kinematic world).
    pub physics: Option<PhysicsConfig>,
    /// Find each trial's maximum gap by bisection over [`Self::gaps`] instead of trying every
    /// gap (a configuration that crosses a gap is taken to cross every smaller one).
    pub bisect: bool,
}

impl Default for Sweep {
    /// The paper's sweep: line and mesh, 1, 2, 4, 6, 8, 9 robots, every pilot placement,
    /// gaps 10–105 mm in 5 mm steps, 6 mm step, 20° heading; three trials.
    fn default() -> Self {
        Self {
            layouts: vec![Layout::Line, Layout::Mesh],
            robots: vec![1, 2, 4, 6, 8, 9],
            pilots: vec![Pilots::None, Pilots::Front, Pilots::Back, Pilots::Both],
            gaps: (0..20).map(|k| 0.010 + 0.005 * k as f64).collect(),
            trials: 3,
            seed: 1,
            step_height: 0.006,
            heading: 20f64.to_radians(),
            physics: None,
            bisect: false,
        }
    }
}

/// One configuration of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Config {
    pub layout: Layout,
    pub robots: usize,
    pub pilots: Pilots,
}

impl Config {
    /// Rows and columns of the assembly; columns run along the driving direction. A mesh of an
    /// even number of robots from 4 up has two rows, 9 robots make 3 × 3; other counts (1, 2,
    /// odd) can only be a line.
    pub fn shape(&self) -> (usize, usize) {
        let n = self.robots;
        match self.layout {
            Layout::Line => (1, n),
            Layout::Mesh if n == 9 => (3, 3),
            Layout::Mesh if n >= 4 && n.is_multiple_of(2) => (2, n / 2),
            Layout::Mesh => (1, n),
        }
    }

    /// Kinds by slot (slot = row · cols + col, column 0 at the front): a front pilot takes
    /// slot 0, a back pilot the last column of row 0. `None` when the placement does not exist
    /// for this many robots (one robot has no back or both).
    pub fn kinds(&self) -> Option<Vec<RobotKind>> {
        let (_, cols) = self.shape();
        let mut kinds = vec![RobotKind::NonPilot; self.robots];
        let back = cols - 1;
        match self.pilots {
            Pilots::None => {}
            Pilots::Front => kinds[0] = RobotKind::Pilot,
            Pilots::Back if back == 0 => return None,
            Pilots::Back => kinds[back] = RobotKind::Pilot,
            Pilots::Both if back == 0 => return None,
            Pilots::Both => {
                kinds[0] = RobotKind::Pilot;
                kinds[back] = RobotKind::Pilot;
            }
        }
        Some(kinds)
    }

    /// Length of the assembly along the driving direction, metres.
    pub fn length(&self, side: f64) -> f64 {
        self.shape().1 as f64 * side
    }
}

/// One trial's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trial {
    pub layout: Layout,
    pub robots: usize,
    pub pilots: Pilots,
    pub gap_mm: f64,
    pub trial: u32,
    pub seed: u64,
    /// Robots standing on the far platform at the end.
    pub crossed: usize,
    /// Robots that fell into the gap.
    pub fell: usize,
    /// Times a step stopped the assembly.
    pub stalls: u64,
    pub breaks: u64,
    /// Of the breaks, those where the moment at the shared side was the larger part of what
    /// the coupling holds, and those of two robots side by side (the physical world only:
    /// `puzzle_physics::BreakTally`).
    pub breaks_by_moment: Option<u64>,
    /// Of the breaks by moment, those where its yaw part was the larger.
    pub breaks_by_yaw: Option<u64>,
    pub breaks_side_by_side: Option<u64>,
    pub time_s: f64,
}

/// Simulation rate of a trial, Hz.
const RATE_HZ: f64 = 100.0;
/// Commanded speed of every robot, m/s.
const SPEED: f64 = 0.1;

/// Runs one trial of `config` across a gap of `gap` metres: in the physical world when the
/// sweep has one ([`Sweep::physics`]), otherwise in the kinematic world.
pub fn trial(config: Config, gap: f64, trial: u32, seed: u64, sweep: &Sweep) -> Option<Trial> {
    if let Some(physics) = &sweep.physics {
        return physical::trial(config, gap, trial, seed, sweep, physics);
    }
    let kinds = config.kinds()?;
    let (starts, profiles) = starts(config, &kinds, sweep);
    let config_w = WorldConfig {
        seed,
        terrain: gap_terrain(gap, sweep),
        ..WorldConfig::default()
    };
    let mut world = World::new(starts, profiles.clone(), config_w);
    let pwm = straight_pwm(&profiles);
    let max_ticks = max_ticks(config, gap, sweep, RATE_HZ);
    let far = 1;
    let mut stuck_ticks = 0;
    let mut tick = 0;
    while tick < max_ticks {
        let before: Vec<Pose> = world.poses().to_vec();
        world.step(&pwm, 1.0 / RATE_HZ);
        tick += 1;
        let standing = (0..config.robots)
            .filter(|&k| world.standing_on(k) == Some(far))
            .count();
        let fallen = world.fallen().iter().filter(|f| **f).count();
        if standing + fallen == config.robots {
            break;
        }
        // Nothing moved for two seconds: a step holds the assembly for good.
        if world.poses() == before.as_slice() {
            stuck_ticks += 1;
            if stuck_ticks > (2.0 * RATE_HZ) as u64 {
                break;
            }
        } else {
            stuck_ticks = 0;
        }
    }
    let stats = world.stats();
    Some(Trial {
        crossed: (0..config.robots)
            .filter(|&k| world.standing_on(k) == Some(far))
            .count(),
        fell: stats.falls as usize,
        stalls: stats.stalls,
        breaks: stats.breaks,
        time_s: tick as f64 / RATE_HZ,
        ..Trial::start(config, gap, trial, seed)
    })
}

impl Trial {
    /// Trial number `trial` of `config` at a gap of `gap` metres, nothing counted yet.
    fn start(config: Config, gap: f64, trial: u32, seed: u64) -> Self {
        Trial {
            layout: config.layout,
            robots: config.robots,
            pilots: config.pilots,
            gap_mm: (gap * 1e4).round() / 10.0,
            trial,
            seed,
            crossed: 0,
            fell: 0,
            stalls: 0,
            breaks: 0,
            breaks_by_moment: None,
            breaks_by_yaw: None,
            breaks_side_by_side: None,
            time_s: 0.0,
        }
    }
}

/// Ticks at `hz` long enough for the rear of `config` to reach the far side of `gap` at half the
/// commanded speed, and 5 s more.
fn max_ticks(config: Config, gap: f64, sweep: &Sweep, hz: f64) -> u64 {
    let side = RobotProfile::non_pilot().body.side;
    let distance = (config.length(side) + gap + 0.1) / sweep.heading.cos();
    ((distance / (SPEED / 2.0) + 5.0) * hz) as u64
}

/// The assembly of `config` turned by the sweep's heading, its front-most corner 3 cm before the
/// edge at x = 0, centred on y = 0; and each slot's profile.
fn starts(config: Config, kinds: &[RobotKind], sweep: &Sweep) -> (Vec<Pose>, Vec<RobotProfile>) {
    let (rows, cols) = config.shape();
    let body = RobotProfile::non_pilot().body;
    let goal = Goal::generate(&GoalLayout::Mesh { rows, cols }, body.side);
    let turn = Pose::new(0.0, 0.0, sweep.heading);
    let turned: Vec<Pose> = goal.poses.iter().map(|p| turn.compose(p)).collect();
    let front = turned
        .iter()
        .flat_map(|p| body.outline_world(p))
        .map(|q| q.x)
        .fold(f64::NEG_INFINITY, f64::max);
    let mid_y = turned.iter().map(|p| p.y).sum::<f64>() / turned.len() as f64;
    let starts = turned
        .iter()
        .map(|p| Pose::new(p.x - front - 0.03, p.y - mid_y, p.theta))
        .collect();
    let profiles = kinds.iter().map(|&k| RobotProfile::for_kind(k)).collect();
    (starts, profiles)
}

/// The near platform up to x = 0 and the far one from x = `gap`, the sweep's step higher.
fn gap_terrain(gap: f64, sweep: &Sweep) -> Terrain {
    Terrain::gap(gap, sweep.step_height, 3.0)
}

/// Each robot's §V PWM for the straight û = (0.1 m/s, 0).
fn straight_pwm(profiles: &[RobotProfile]) -> Vec<Pwm> {
    profiles
        .iter()
        .map(|p| {
            let (left, right) = map_to_pwm(p, SPEED, 0.0, PwmWeights::for_profile(p));
            Pwm { left, right }
        })
        .collect()
}

/// Every configuration of the sweep that exists (placements that need more robots are left out).
pub fn configs(sweep: &Sweep) -> Vec<Config> {
    let mut out = Vec::new();
    for &layout in &sweep.layouts {
        for &robots in &sweep.robots {
            for &pilots in &sweep.pilots {
                let c = Config {
                    layout,
                    robots,
                    pilots,
                };
                if c.kinds().is_some() {
                    out.push(c);
                }
            }
        }
    }
    out
}

/// Seed of one trial: the sweep's seed, the configuration, the gap and the trial number mixed
/// (SplitMix64), so every trial has its own noise and the same sweep repeats exactly.
pub fn trial_seed(base: u64, index: u64) -> u64 {
    let mut z = base
        .wrapping_add(index.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Runs the whole sweep; `progress(done, total)` after each trial (with [`Sweep::bisect`], after
/// each trial number's bisection).
pub fn run(sweep: &Sweep, mut progress: impl FnMut(usize, usize)) -> Vec<Trial> {
    let configs = configs(sweep);
    let trials = sweep.trials as usize;
    let per_config = sweep.gaps.len() * trials;
    let total = configs.len() * if sweep.bisect { trials } else { per_config };
    let mut out = Vec::with_capacity(total);
    let mut done = 0;
    // Trial t at gap g of configuration c has the seed of its place in the full grid, so a
    // bisection runs the very trials a full sweep would.
    let seed = |c: usize, g: usize, t: u32| {
        trial_seed(
            sweep.seed,
            (c * per_config + g * trials + t as usize) as u64,
        )
    };
    for (ci, c) in configs.iter().enumerate() {
        for t in 0..sweep.trials {
            if sweep.bisect {
                out.extend(bisect(*c, t, sweep, |g| seed(ci, g, t)));
                done += 1;
                progress(done, total);
            }
        }
        if sweep.bisect {
            continue;
        }
        for (gi, &gap) in sweep.gaps.iter().enumerate() {
            for t in 0..sweep.trials {
                if let Some(r) = trial(*c, gap, t, seed(ci, gi, t), sweep) {
                    out.push(r);
                }
                done += 1;
                progress(done, total);
            }
        }
    }
    out
}

/// The trials a bisection over the sweep's gaps runs for trial number `t` of `config`: the
/// largest gap crossed lies between the largest success and the smallest failure.
fn bisect(config: Config, t: u32, sweep: &Sweep, seed: impl Fn(usize) -> u64) -> Vec<Trial> {
    let mut out = Vec::new();
    // Invariant: gap index `lo` crossed (−1: none known), `hi` did not (len: none known).
    let (mut lo, mut hi) = (-1i64, sweep.gaps.len() as i64);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        let g = mid as usize;
        let Some(r) = trial(config, sweep.gaps[g], t, seed(g), sweep) else {
            return out;
        };
        if r.crossed == r.robots {
            lo = mid;
        } else {
            hi = mid;
        }
        out.push(r);
    }
    out
}

/// The largest gap each trial number of a configuration crossed with every robot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MaxGap {
    pub layout: Layout,
    pub robots: usize,
    pub pilots: Pilots,
    /// Mean, smallest and largest over the trials, mm (0: not even the smallest gap).
    pub mean_mm: f64,
    pub min_mm: f64,
    pub max_mm: f64,
    /// Assembly length along the driving direction, mm.
    pub length_mm: f64,
    /// mean_mm / length_mm.
    pub fraction: f64,
}

/// Fig. 7 a–d's numbers from the trials.
pub fn max_gaps(trials: &[Trial], sweep: &Sweep) -> Vec<MaxGap> {
    let side = RobotProfile::non_pilot().body.side;
    configs(sweep)
        .into_iter()
        .map(|c| {
            let per_trial: Vec<f64> = (0..sweep.trials)
                .map(|t| {
                    trials
                        .iter()
                        .filter(|r| {
                            r.layout == c.layout
                                && r.robots == c.robots
                                && r.pilots == c.pilots
                                && r.trial == t
                                && r.crossed == r.robots
                        })
                        .map(|r| r.gap_mm)
                        .fold(0.0, f64::max)
                })
                .collect();
            let mean = per_trial.iter().sum::<f64>() / per_trial.len().max(1) as f64;
            let length_mm = c.length(side) * 1e3;
            MaxGap {
                layout: c.layout,
                robots: c.robots,
                pilots: c.pilots,
                mean_mm: (mean * 10.0).round() / 10.0,
                min_mm: per_trial.iter().copied().reduce(f64::min).unwrap_or(0.0),
                max_mm: per_trial.iter().copied().fold(0.0, f64::max),
                length_mm,
                fraction: (mean / length_mm * 1000.0).round() / 1000.0,
            }
        })
        .collect()
}

/// The trials as CSV, one row each.
pub fn trials_csv(trials: &[Trial]) -> String {
    let mut s = String::from(
        "layout,robots,pilots,gap_mm,trial,seed,crossed,fell,stalls,breaks,time_s,\
         breaks_by_moment,breaks_by_yaw,breaks_side_by_side\n",
    );
    let count = |c: Option<u64>| c.map(|c| c.to_string()).unwrap_or_default();
    for t in trials {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            t.layout.name(),
            t.robots,
            t.pilots.name(),
            t.gap_mm,
            t.trial,
            t.seed,
            t.crossed,
            t.fell,
            t.stalls,
            t.breaks,
            t.time_s,
            count(t.breaks_by_moment),
            count(t.breaks_by_yaw),
            count(t.breaks_side_by_side)
        );
    }
    s
}

/// The maximum gaps as a text table, one line per configuration.
pub fn max_gaps_table(rows: &[MaxGap]) -> String {
    let mut s = String::from(
        "layout  robots  pilots  max gap mm (mean, min–max)  length mm  gap / length\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<7} {:>6}  {:<6}  {:>6.1} ({:>5.1}–{:>5.1})        {:>6.0}     {:>5.1} %",
            r.layout.name(),
            r.robots,
            r.pilots.name(),
            r.mean_mm,
            r.min_mm,
            r.max_mm,
            r.length_mm,
            r.fraction * 100.0
        );
    }
    s
}

/// The maximum gaps as CSV.
pub fn max_gaps_csv(rows: &[MaxGap]) -> String {
    let mut s = String::from(
        "layout,robots,pilots,max_gap_mean_mm,max_gap_min_mm,max_gap_max_mm,length_mm,fraction_of_length\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{}",
            r.layout.name(),
            r.robots,
            r.pilots.name(),
            r.mean_mm,
            r.min_mm,
            r.max_mm,
            r.length_mm,
            r.fraction
        );
    }
    s
}

/// Fig. 7 a–d as one SVG: maximum gap against the number of robots for line and mesh, and the
/// same as a fraction of the assembly's length; one series per pilot placement, bars from the
/// smallest to the largest trial.
pub fn figure_svg(rows: &[MaxGap]) -> String {
    const W: f64 = 460.0;
    const H: f64 = 320.0;
    let colors = [
        (Pilots::None, "#7f7f7f"),
        (Pilots::Front, "#1f77b4"),
        (Pilots::Back, "#ff7f0e"),
        (Pilots::Both, "#2ca02c"),
    ];
    let max_n = rows.iter().map(|r| r.robots).max().unwrap_or(1).max(2) as f64;
    let max_mm = rows.iter().map(|r| r.max_mm).fold(10.0, f64::max).max(10.0) * 1.1;
    let max_frac = rows
        .iter()
        .map(|r| r.max_mm / r.length_mm)
        .fold(0.1, f64::max)
        * 1.1;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" font-family="sans-serif" font-size="11">"#,
        2.0 * W,
        2.0 * H + 30.0
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let panels = [
        ("(a) line: maximum gap crossed (mm)", Layout::Line, false),
        ("(b) mesh: maximum gap crossed (mm)", Layout::Mesh, false),
        (
            "(c) line: maximum gap / assembly length",
            Layout::Line,
            true,
        ),
        (
            "(d) mesh: maximum gap / assembly length",
            Layout::Mesh,
            true,
        ),
    ];
    for (k, (title, layout, frac)) in panels.iter().enumerate() {
        let (ox, oy) = ((k % 2) as f64 * W, (k / 2) as f64 * H);
        let panel = Panel {
            l: ox + 50.0,
            r: ox + W - 15.0,
            t: oy + 25.0,
            b: oy + H - 35.0,
            top: if *frac { max_frac } else { max_mm },
            max_n,
            frac: *frac,
        };
        panel.axes(&mut s, title, oy);
        for (p, color) in colors {
            let series: Vec<&MaxGap> = rows
                .iter()
                .filter(|m| m.layout == *layout && m.pilots == p)
                .collect();
            if !series.is_empty() {
                panel.series(&mut s, &series, color);
            }
        }
    }
    // Legend.
    for (k, (p, color)) in colors.iter().enumerate() {
        let lx = 60.0 + k as f64 * 150.0;
        let ly = 2.0 * H + 15.0;
        let _ = writeln!(
            s,
            r#"<circle cx="{lx}" cy="{ly}" r="4" fill="{color}"/><text x="{}" y="{}">pilot: {}</text>"#,
            lx + 8.0,
            ly + 4.0,
            p.name()
        );
    }
    s.push_str("</svg>\n");
    s
}

/// One panel of Fig. 7: its plot area (left, right, top, bottom, pixels) and what its axes
/// span.
struct Panel {
    l: f64,
    r: f64,
    t: f64,
    b: f64,
    /// The largest value on the vertical axis.
    top: f64,
    /// The largest number of robots.
    max_n: f64,
    /// Gaps as a fraction of the assembly's length rather than in millimetres.
    frac: bool,
}

impl Panel {
    fn x(&self, n: f64) -> f64 {
        self.l + (n / self.max_n) * (self.r - self.l)
    }

    fn y(&self, v: f64) -> f64 {
        self.b - (v / self.top) * (self.b - self.t)
    }

    fn value(&self, m: &MaxGap, v: f64) -> f64 {
        if self.frac { v / m.length_mm } else { v }
    }

    /// The title, the axes, their ticks and labels.
    fn axes(&self, s: &mut String, title: &str, oy: f64) {
        let (l, r, b) = (self.l, self.r, self.b);
        let t = self.t;
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" font-weight="bold">{title}</text>"#,
            l,
            oy + 15.0
        );
        let _ = writeln!(
            s,
            r##"<path d="M{l} {t} V{b} H{r}" fill="none" stroke="#333"/>"##
        );
        for tick in 0..=5 {
            let v = self.top * tick as f64 / 5.0;
            let label = if self.frac {
                format!("{:.0}%", v * 100.0)
            } else {
                format!("{v:.0}")
            };
            let _ = writeln!(
                s,
                r##"<text x="{}" y="{}" text-anchor="end">{label}</text><path d="M{} {} H{}" stroke="#ddd"/>"##,
                l - 4.0,
                self.y(v) + 4.0,
                l,
                self.y(v),
                r
            );
        }
        for n in 1..=self.max_n as usize {
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{}" text-anchor="middle">{n}</text>"#,
                self.x(n as f64),
                b + 14.0
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">robots</text>"#,
            (l + r) / 2.0,
            b + 28.0
        );
    }

    /// One pilot placement's series: the mean as a line, each trial's range as a bar.
    fn series(&self, s: &mut String, series: &[&MaxGap], color: &str) {
        let path: Vec<String> = series
            .iter()
            .enumerate()
            .map(|(i, m)| {
                format!(
                    "{}{:.1} {:.1}",
                    if i == 0 { "M" } else { "L" },
                    self.x(m.robots as f64),
                    self.y(self.value(m, m.mean_mm))
                )
            })
            .collect();
        let _ = writeln!(
            s,
            r#"<path d="{}" fill="none" stroke="{color}" stroke-width="1.5"/>"#,
            path.join(" ")
        );
        for m in series {
            let cx = self.x(m.robots as f64);
            let _ = writeln!(
                s,
                r#"<path d="M{cx:.1} {:.1} V{:.1}" stroke="{color}"/><circle cx="{cx:.1}" cy="{:.1}" r="3" fill="{color}"/>"#,
                self.y(self.value(m, m.min_mm)),
                self.y(self.value(m, m.max_mm)),
                self.y(self.value(m, m.mean_mm))
            );
        }
    }
}
