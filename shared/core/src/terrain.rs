//! The ground: platforms with heights, and the gaps between them; and the points where each
//! robot kind touches the ground.
//!
//! A [`Terrain`] without platforms is a flat floor without end (the formation scenarios). With
//! platforms, every point that no platform covers is a gap: a robot's ground contact there bears
//! nothing.

use crate::math::{Pose, Vec2};
use crate::profile::RobotKind;
use serde::{Deserialize, Serialize};

/// An axis-aligned rectangular platform, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Platform {
    /// x extent [min, max].
    pub x: [f64; 2],
    /// y extent [min, max].
    pub y: [f64; 2],
    /// Height of the top surface above the reference level, metres.
    pub height: f64,
}

impl Platform {
    /// `p` lies on the platform's top (edges included).
    pub fn contains(&self, p: Vec2) -> bool {
        (self.x[0]..=self.x[1]).contains(&p.x) && (self.y[0]..=self.y[1]).contains(&p.y)
    }
}

/// Platforms and gaps. Platforms must not overlap (the scenario checks it).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Terrain {
    /// The platforms; the ground between them is a gap.
    pub platforms: Vec<Platform>,
}

/// What is under a point of the ground plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ground {
    /// A flat floor at height 0: a terrain without platforms.
    Floor,
    /// Platform `k` of the terrain.
    Platform(usize),
    /// No platform: nothing bears here.
    Gap,
}

impl Terrain {
    /// A gap to cross (§VII-C): a floor from x = −`extent` to 0 and a platform from x = `gap`
    /// to `extent`, `rise` higher, both spanning y = ±`extent`.
    pub fn gap(gap: f64, rise: f64, extent: f64) -> Self {
        Self {
            platforms: vec![
                Platform {
                    x: [-extent, 0.0],
                    y: [-extent, extent],
                    height: 0.0,
                },
                Platform {
                    x: [gap, extent],
                    y: [-extent, extent],
                    height: rise,
                },
            ],
        }
    }

    /// No platforms: a flat floor everywhere.
    pub fn is_flat(&self) -> bool {
        self.platforms.is_empty()
    }

    /// What is under `p`.
    pub fn ground_at(&self, p: Vec2) -> Ground {
        if self.is_flat() {
            return Ground::Floor;
        }
        match self.platforms.iter().position(|q| q.contains(p)) {
            Some(k) => Ground::Platform(k),
            None => Ground::Gap,
        }
    }

    /// The highest platform within `radius` of `p` (a wheel of that radius rests on it, or
    /// touches its edge); the floor when flat; `None` when no platform is that close.
    pub fn height_near(&self, p: Vec2, radius: f64) -> Option<f64> {
        if self.is_flat() {
            return Some(0.0);
        }
        self.platforms
            .iter()
            .filter(|q| {
                let dx = (q.x[0] - p.x).max(p.x - q.x[1]).max(0.0);
                let dy = (q.y[0] - p.y).max(p.y - q.y[1]).max(0.0);
                dx * dx + dy * dy <= radius * radius
            })
            .map(|q| q.height)
            .reduce(f64::max)
    }

    /// The platform under every one of `points`, if they all stand on one and the same (never
    /// on a flat floor, which has no platforms).
    pub fn platform_under_all(&self, points: &[Vec2]) -> Option<usize> {
        let mut on = None;
        for &p in points {
            match self.ground_at(p) {
                Ground::Platform(k) if on.is_none_or(|o| o == k) => on = Some(k),
                _ => return None,
            }
        }
        on
    }

    /// Height of the ground at `p`; `None` over a gap.
    pub fn height_at(&self, p: Vec2) -> Option<f64> {
        match self.ground_at(p) {
            Ground::Floor => Some(0.0),
            Ground::Platform(k) => Some(self.platforms[k].height),
            Ground::Gap => None,
        }
    }
}

/// What kind of ground contact a point is: it decides how high a step the contact climbs on
/// its own and whether it drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ContactKind {
    /// A non-pilot's driven side wheel.
    Wheel,
    /// A non-pilot's passive caster (front and back).
    Caster,
    /// One of a pilot's four geared wheels (all driven; they climb).
    PilotWheel,
}

impl ContactKind {
    /// The contact is a driven wheel.
    pub fn drives(&self) -> bool {
        matches!(self, ContactKind::Wheel | ContactKind::PilotWheel)
    }
}

/// A ground contact in the robot's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Position in the robot's frame, metres.
    pub offset: Vec2,
    /// Wheel, caster or pilot wheel.
    pub kind: ContactKind,
}

/// The ground contacts of a robot kind (§V, Fig. 5): a non-pilot has one driven wheel on each
/// side at the centre (`wheel_base` apart) and a caster at the front and at the back (0.4 side
/// from the centre); a pilot has two geared wheels on each side, 0.3 side ahead of and behind
/// the centre.
pub fn ground_contacts(kind: RobotKind, side: f64, wheel_base: f64) -> Vec<Contact> {
    let w = wheel_base / 2.0;
    match kind {
        RobotKind::NonPilot => vec![
            Contact {
                offset: Vec2::new(0.0, w),
                kind: ContactKind::Wheel,
            },
            Contact {
                offset: Vec2::new(0.0, -w),
                kind: ContactKind::Wheel,
            },
            Contact {
                offset: Vec2::new(0.4 * side, 0.0),
                kind: ContactKind::Caster,
            },
            Contact {
                offset: Vec2::new(-0.4 * side, 0.0),
                kind: ContactKind::Caster,
            },
        ],
        RobotKind::Pilot => [(0.3, w), (0.3, -w), (-0.3, w), (-0.3, -w)]
            .iter()
            .map(|&(x, y)| Contact {
                offset: Vec2::new(x * side, y),
                kind: ContactKind::PilotWheel,
            })
            .collect(),
    }
}

/// World positions of contacts at `pose`.
pub fn contacts_world(contacts: &[Contact], pose: &Pose) -> Vec<Vec2> {
    contacts
        .iter()
        .map(|c| pose.transform_point(c.offset))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_terrain_without_platforms_is_a_floor_and_with_them_has_gaps() {
        let flat = Terrain::default();
        assert_eq!(flat.height_at(Vec2::new(5.0, -3.0)), Some(0.0));
        let t = Terrain {
            platforms: vec![
                Platform {
                    x: [-1.0, 0.0],
                    y: [-1.0, 1.0],
                    height: 0.0,
                },
                Platform {
                    x: [0.04, 1.0],
                    y: [-1.0, 1.0],
                    height: 0.005,
                },
            ],
        };
        assert_eq!(t.height_at(Vec2::new(-0.5, 0.0)), Some(0.0));
        assert_eq!(t.height_at(Vec2::new(0.02, 0.0)), None);
        assert_eq!(t.height_at(Vec2::new(0.5, 0.0)), Some(0.005));
    }

    #[test]
    fn contacts_surround_the_centre() {
        for kind in [RobotKind::NonPilot, RobotKind::Pilot] {
            let c = ground_contacts(kind, 0.05, 0.04);
            assert_eq!(c.len(), 4);
            let mean = c.iter().fold(Vec2::zeros(), |a, c| a + c.offset) / 4.0;
            assert!(mean.norm() < 1e-12);
        }
    }
}
