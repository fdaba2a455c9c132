//! # sonoservo-estimation
//!
//! Nonlinear least squares, and the on-line estimate of the unknown object
//! pose of Bachta & Krupa (ICRA 2006, eq. 14–18).
//!
//! It owns:
//! - [`minimize`] / [`minimize_in`]: Levenberg–Marquardt with Nielsen's
//!   damping update (the default) or Moré's trust region
//!   ([`DampingUpdate`]), on any [`LeastSquaresProblem`] of fixed (`Const`, no
//!   heap) or dynamic (`Dyn`) size, with [`LmOptions`], a [`LmReport`] and
//!   its [`Termination`] reason; steps by QR by default, or by the normal
//!   equations ([`LinearSolver`]) for well-conditioned problems such as the
//!   estimators' own;
//!   [`check_jacobian_fd`] checks a user's Jacobian against central differences;
//! - [`estimate_pose`] and [`OnlineEstimator`]: `bMo` as
//!   `x = [bto, θu(bRo)]` from features measured at known `sMb`, over a
//!   sliding window, warm-started, with a [`PoseEstimate`] that says how far
//!   to trust it (residual, conditioning, covariance, [`Posedness`]).
//!
//! - [`normals`]: the object's surface normals along the contour, on line
//!   from successive contours at known probe poses (for the moments servo).
//!
//! The solver is validated on the Moré–Garbow–Hillstrom problems and the NIST
//! StRD nonlinear regression sets (`tests/tests/lm_*.rs`); the math is in
//! `docs/estimation.md`.
#![deny(missing_docs)]

mod contour;
mod lm;
pub mod normals;
mod pose;
pub mod registration;
#[cfg(test)]
mod test_rng;

pub use contour::{ContourView, OnlineContourEstimator};
pub use lm::{
    Damping, DampingUpdate, JacobianCheck, LeastSquaresProblem, LinearSolver, LmDims, LmOptions,
    LmReport, Termination, Undefined, Workspace, check_jacobian_fd, minimize, minimize_in,
    solve_linear_in,
};
pub use pose::{
    EstimatorOptions, KeyframeAverage, KeyframeSpacing, Linearised, MultiStart, OnlineEstimator,
    PoseEstimate, Posedness, View, estimate_pose, estimate_pose_in, keyframes_kept, views_from,
};
pub use registration::{Registration, RegistrationOptions, RegistrationView, Robust, register};

use sonoservo_interaction::InteractionError;

/// Every way estimation can be rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EstimationError {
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
    /// The problem has no parameters or no residuals.
    #[error("the problem has no parameters or no residuals")]
    EmptyProblem,
    /// The starting point or workspace does not match the problem's dimensions.
    #[error("dimensions do not match the problem ({parameters} parameters, {residuals} residuals)")]
    DimensionMismatch {
        /// Parameters given.
        parameters: usize,
        /// Residuals of the problem.
        residuals: usize,
    },
    /// A starting parameter is not finite.
    #[error("starting parameter {index} is not finite")]
    NonFiniteParameter {
        /// Its index.
        index: usize,
    },
    /// The problem cannot be evaluated at the starting point.
    #[error("the residuals or Jacobian are undefined at the starting point")]
    UndefinedAtStart,
    /// The Jacobian is undefined at an accepted point.
    #[error("the Jacobian is undefined at a point where the residuals are defined")]
    UndefinedJacobian,
    /// A residual is NaN or infinite.
    #[error("residual {index} is not finite")]
    NonFiniteResidual {
        /// Its index.
        index: usize,
    },
    /// A Jacobian entry is NaN or infinite.
    #[error("Jacobian entry ({row}, {column}) is not finite")]
    NonFiniteJacobian {
        /// Row.
        row: usize,
        /// Column.
        column: usize,
    },
    /// Robot poses and feature vectors of different counts.
    #[error("{poses} robot poses but {features} feature vectors")]
    WindowMismatch {
        /// Poses given.
        poses: usize,
        /// Feature vectors given.
        features: usize,
    },
    /// A contour view with no points or more than the estimator holds.
    #[error("a contour view holds 1 to {max} points, got {got}")]
    PointCount {
        /// Points given.
        got: usize,
        /// The estimator's points per view.
        max: usize,
    },
    /// A linear least-squares system whose matrix is rank-deficient.
    #[error("the system is singular (rank-deficient matrix)")]
    SingularSystem,
    /// No views to estimate from.
    #[error("the estimation window is empty")]
    EmptyWindow,
    /// A view has a non-finite pose or feature.
    #[error("view {index} has a non-finite pose or feature")]
    NonFiniteView {
        /// Its index.
        index: usize,
    },
    /// From the interaction layer.
    #[error(transparent)]
    Interaction(#[from] InteractionError),
}
