//! # sonoservo
//!
//! Ultrasound image-based visual servoing after Bachta & Krupa (ICRA 2006):
//! a robot holds a 2-D ultrasound probe and moves it until the image
//! matches a desired one. This crate re-exports the layers, so a robot
//! stack depends on one crate; each layer is also usable alone.
//!
//! | module | crate | owns |
//! | --- | --- | --- |
//! | [`geometry`] | `sonoservo-geometry` | egg, poses, SE(3), section cubic, contour, pixels (eq. 1–7) |
//! | [`features`] | `sonoservo-features` | features `s = a_ij/a30`, curve fitting (eq. 8–9) |
//! | [`interaction`] | `sonoservo-interaction` | `L_s` and the pose-parameter Jacobian (eq. 10–16) |
//! | [`estimation`] | `sonoservo-estimation` | Levenberg–Marquardt, on-line `bMo` estimation (eq. 14–18) |
//! | [`control`] | `sonoservo-control` | laws, gains, limits, the [`Servo`](control::Servo) (eq. 19–21) |
//! | [`sim`] | `sonoservo-sim` | scenarios, simulation, reports, sweeps |
//!
//! ## Frames, units and the twist, once
//!
//! - SI units throughout: m, rad, s. The paper's centimetres appear only in
//!   scenario files that say so, and in reports.
//! - `sMo`: the object frame in the probe frame (`sP = sRo·oP + sto`);
//!   `sMb`: the robot base in the probe frame, from the robot; `bMo` is
//!   constant and estimated. The image is the probe's `z = 0` plane.
//! - The twist `v = [vx vy vz ωx ωy ωz]` is the probe's velocity screw
//!   expressed in the probe frame, translation first, in m/s and rad/s.
//!   Apply it for one period as `bMs ← bMs·exp(dt·v)`
//!   ([`geometry::pose::se3_exp`]).
//! - Boundary types are nalgebra's: `Isometry3<f64>`, `Vector6<f64>`,
//!   `SMatrix<f64, 9, 6>`, `Point2<f64>`.
//!
//! ```
//! use sonoservo::prelude::*;
//! use nalgebra::Vector3;
//! // The paper's egg and desired view; a robot base pose (all SI).
//! let egg = Egg::paper();
//! let deg = |r: f64, p: f64, y: f64| Vector3::new(r, p, y).map(f64::to_radians);
//! let s_m_o_star = pose_from_rpy(&Vector3::new(-0.01, -0.04, 0.003), &deg(-20.0, 30.0, -40.0));
//! let b_m_o = pose_from_rpy(&Vector3::new(-0.01, -0.01, -0.01), &deg(-10.0, -10.0, -10.0)).inverse();
//! let s_star = features(Section::new(&egg, &s_m_o_star)?.cubic())?;
//! let desired = Desired { features: s_star, b_m_s: b_m_o * s_m_o_star.inverse() };
//! let mut servo = Servo::new(egg, desired, &b_m_o, ServoOptions { estimate_online: false, ..Default::default() })?;
//! // One period: the robot reports sMb, the image gives s.
//! let s_m_b = (desired.b_m_s * pose_from_rpy(&Vector3::new(0.002, 0.0, 0.0), &deg(2.0, 0.0, 0.0))).inverse();
//! let s = features(Section::new(&egg, &(s_m_b * b_m_o))?.cubic())?;
//! let cmd = servo.command(Some(&s), None, &s_m_b);
//! assert!(cmd.stop.is_none());
//! let twist: nalgebra::Vector6<f64> = cmd.twist; // send to the robot
//! assert!(twist.norm() > 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub use sonoservo_control as control;
pub use sonoservo_estimation as estimation;
pub use sonoservo_features as features;
pub use sonoservo_geometry as geometry;
pub use sonoservo_interaction as interaction;
pub use sonoservo_sim as sim;

/// The names most programs need.
pub mod prelude {
    pub use sonoservo_control::{
        Command, ControlError, Desired, Exploration, Gain, InteractionChoice, Residuals,
        Saturation, Servo, ServoOptions, StopReason, TaskFeatures, Watchdog,
    };
    pub use sonoservo_estimation::{
        EstimationError, EstimatorOptions, LeastSquaresProblem, LmOptions, OnlineContourEstimator,
        OnlineEstimator, PoseEstimate, Posedness, View, estimate_pose, minimize,
    };
    pub use sonoservo_features::{
        FeatureError, Features, GradientOneOptions, convert_length_unit, features,
        gradient_one_fit_ordered,
    };
    pub use sonoservo_geometry::{
        Cubic, Egg, GeometryError, PixelMapping, Section,
        pose::{pose_from_rpy, se3_exp, se3_log},
        section_coefficients,
    };
    pub use sonoservo_interaction::{Interaction, InteractionMatrix, parameter_jacobian};
}

/// The README's code, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;
