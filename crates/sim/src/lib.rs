//! # sonoservo-sim
//!
//! The closed-loop simulator of sonoservo, on top of every other layer.
//!
//! It owns:
//! - [`scenario`]: TOML scenario files with their units stated (the paper's
//!   cm and degrees), validated with errors that name the file, line and field;
//!   the paper's tasks 1–3 are built in ([`scenario::builtin`]);
//! - [`measure`]: measurement models: exact features, and the paper's task 3
//!   (noisy contour points re-fitted by Gradient-one each image);
//! - [`runner`]: the loop — measure at the true pose, one servo step, move
//!   the probe by `bMs ← bMs·exp(dt·v)` — with per-iteration records, a
//!   stop on convergence, on the iteration limit or on a failure (recorded
//!   with its reason), and a summary;
//! - [`report`]: CSV logs, SVG plots in the paper's layout and an HTML report;
//! - [`sweep`]: the convergence basin by Monte Carlo over random starts, in
//!   parallel; [`random_views`]: the same over random eggs, desired views,
//!   object poses and initial estimates, with [`turn`] telling an end the
//!   image cannot tell from the desired view (a turn about the egg's axis)
//!   from a wrong one;
//! - [`bmode`]: B-mode frame synthesis; [`image_io`]: PNG/PGM input and
//!   contour overlays;
//! - [`Rng`]: the seeded noise source.
#![deny(missing_docs)]

pub mod bmode;
pub mod image_io;
pub mod measure;
pub mod moments;
pub mod random_views;
pub mod report;
mod rng;
pub mod runner;
pub mod scenario;
pub mod sweep;
pub mod trace;
pub mod turn;

pub use rng::Rng;
pub use runner::{Outcome, Record, Run, Setup, Summary, run, run_until, setup};
pub use scenario::Scenario;

/// Every way a simulation can fail to start or to finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A scenario file is malformed or out of range.
    #[error("{file}: {message}")]
    Scenario {
        /// The file.
        file: String,
        /// What is wrong (line and field where known).
        message: String,
    },
    /// The scenario is valid TOML but describes an impossible setup.
    #[error("invalid scenario: {0}")]
    Invalid(String),
    /// The image plane no longer cuts the object.
    #[error("section lost: {0}")]
    SectionLost(String),
    /// The servo step failed (singular law, degenerate features, …).
    #[error("control step failed: {0}")]
    Control(String),
    /// Features could not be measured.
    #[error("measurement failed: {0}")]
    Measurement(String),
    /// An image file is malformed, truncated, too large or unsupported.
    #[error("{file}: {message}")]
    Image {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The system's message.
        message: String,
    },
}
