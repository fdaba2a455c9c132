//! # sonoservo-control
//!
//! The control layer of Bachta & Krupa (ICRA 2006, eq. 19–21): the task
//! function `e = C·(s − s*)` with `C = L*⁺`, the classical and the
//! second-order (ESM) laws, and what servoing users expect around them
//! (ViSP's `vpServo` is the model): the choice of interaction matrix, an
//! adaptive gain, velocity limits that keep the twist's direction, and a
//! convergence test.
//!
//! It owns:
//! - [`explore`]: the exploration before the servo ([`Exploration`]), a
//!   motion out of the image plane that shows the estimator other speckle;
//! - [`law`]: the pure functions (`combination_matrix`, `twist`, gains, limits);
//! - [`moments`]: the moments servo ([`moments::MomentServo`]), six moment
//!   features to six degrees of freedom with the same limits and watchdog;
//! - [`path`]: the planned path of features ([`Strategy`]), a global
//!   strategy on top of the laws;
//! - [`Servo`]: one control step `(measured features, sMb) → twist`, holding
//!   the desired features, the on-line estimator of `bMo` and its state, with
//!   no heap allocation per step once warmed up.
//!
//! The twist is `v = [vx vy vz ωx ωy ωz]`, the probe's velocity screw in its
//! own frame `Rs`, in m/s and rad/s; apply it for one period as
//! `bMs ← bMs·exp(dt·v)`.
#![deny(missing_docs)]

pub mod explore;
pub mod law;
pub mod moments;
pub mod path;
mod servo;

pub use explore::Exploration;
pub use law::{AccelerationLimit, Gain, InteractionChoice, Saturation};
pub use path::Strategy;
pub use servo::{
    Command, Desired, Residuals, SectionGuard, Servo, ServoOptions, StepOutput, StopReason,
    TaskFeatures, Watchdog,
};

use sonoservo_estimation::EstimationError;
use sonoservo_interaction::InteractionError;

/// Every way a control step can fail. The twist is not produced: the caller
/// must command zero velocity (see [`Servo::step`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// The matrix to invert (`C·L` of the chosen law) is singular or too
    /// badly conditioned.
    #[error("the control law's matrix is singular (condition number {condition:.3e})")]
    SingularLaw {
        /// Its condition number.
        condition: f64,
    },
    /// The desired interaction matrix may have too small a singular value
    /// for `C = L*⁺`.
    #[error(
        "the desired interaction matrix is (nearly) rank-deficient (relative smallest singular value at least {sigma:.3e} and at most 6 times that)"
    )]
    RankDeficientDesired {
        /// The lower bound on its smallest singular value relative to the
        /// largest (`law::combination_matrix`); 0 for a zero pivot.
        sigma: f64,
    },
    /// The step was given neither features nor contour points (a lost frame).
    #[error("no measurement: the frame gave neither features nor contour points")]
    NoMeasurement,
    /// A measured feature or pose is not finite.
    #[error("{what} is not finite")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// An option is out of range.
    #[error("option {name} = {value} is invalid: {reason}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
    /// From the interaction layer (e.g. `a30` too small at the estimated pose).
    #[error(transparent)]
    Interaction(#[from] InteractionError),
    /// From the estimation layer.
    #[error(transparent)]
    Estimation(#[from] EstimationError),
}
