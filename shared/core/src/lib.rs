//! The vocabulary every PuzzleSwarm process speaks.
//!
//! - [`math`] aliases the nalgebra types and defines the planar [`Pose`] with SE(2) algebra.
//! - [`ids`] holds the newtypes for a robot's id ([`RobotId`]) and its index in scenario order
//!   ([`RobotIndex`]).
//! - [`geometry`] describes a robot body: its square outline and its connection points
//!   (the paper's Fig. 2a: eight points, a knob and a hole on each side).
//! - [`profile`] holds the calibrated actuation of each robot kind (paper §V–VI): k_v, k_ω,
//!   PWM limits and the v–ω feasibility polygon built from the calibration points A and B.
//! - [`drive`] types what moves a robot: a twist [`Twist`] (eq. 1's u = [v, ω]) and wheel [`Pwm`].
//! - [`kinematics`] is the unicycle of eq. 1 with its Jacobian J and pseudo-inverse J⁺.
//! - [`goal`] builds goal configurations (line, mesh, explicit poses) and finds which
//!   connection points of a goal coincide.
//! - [`scenario`] reads and validates scenario files (TOML); every error names the file and field.
//! - [`terrain`] is the ground: platforms with heights, the gaps between them, and where each
//!   robot kind touches the ground.
//! - [`task`] is what the coordinator asks of a robot each tick, and the connection pairs it sees.
//!
//! Nothing here touches a clock, a socket or a logger.

pub mod drive;
pub mod geometry;
pub mod goal;
pub mod ids;
pub mod kinematics;
pub mod math;
pub mod profile;
pub mod scenario;
pub mod sight;
pub mod task;
pub mod terrain;

pub use drive::{Pwm, Twist};
pub use geometry::{BodyGeometry, ConnectionPoint, Gender};
pub use goal::{Goal, GoalLayout};
pub use ids::{RobotId, RobotIndex};
pub use math::{Pose, Vec2, wrap_angle};
pub use profile::{Polygon, RobotKind, RobotProfile};
pub use scenario::{
    AlignLaw, ControlSettings, RobotSpec, Scenario, ScenarioError, Step, StepAction, StepKind,
    StepOutcome, WorldSettings,
};
pub use sight::{Seen, Sight};
pub use task::{ConnPair, Task, components};
pub use terrain::{Platform, Terrain};
