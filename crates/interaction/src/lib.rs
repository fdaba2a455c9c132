//! # sonoservo-interaction
//!
//! How the features move when the probe moves: the closed-form interaction
//! matrix of Bachta & Krupa (ICRA 2006, eq. 10–13), `ds/dt = L_s·v`, with
//! `v = [vx vy vz ωx ωy ωz]` the probe's velocity screw in the probe frame
//! `Rs` (m/s, rad/s), and the Jacobian of the features with respect to the
//! parameters `x = [bto, θu(bRo)]` of the unknown object pose (eq. 14–16).
//!
//! It owns:
//! - [`raw_interaction`]: the 10×6 matrix of the raw coefficients' rates,
//!   `da/dt = A·v`, derived symbolically (`docs/interaction.md`): with `F` the
//!   section cubic and `G_n` the egg gradient's component along the image
//!   normal, the six columns are the coefficients of `F_x`, `F_y`, `G_n`,
//!   `y·G_n`, `−x·G_n` and `x·F_y − y·F_x`;
//! - [`Interaction`]: `L_s` (9×6) built from it, `L_s = (A_ij − p_ij·A_30)/a30`;
//! - [`parameter_jacobian`]: `∂s/∂x` for a known `sMb`, `L_s·M(sMb, x)`;
//! - [`SectionModel`]: one image's section at a pose, kept by an estimator
//!   between its residuals and its Jacobian there, which it writes row-scaled
//!   into a block of the estimator's Jacobian
//!   ([`SectionModel::scaled_parameter_jacobian_into`]);
//! - [`Conditioning`]: singular values and condition number of `L_s`;
//! - [`kinematics`]: eq. 12, the rates of `sMo` under a probe screw;
//! - [`moments`]: the interaction matrix of image moments and of the six
//!   moment features, from contour points and surface normals (any shape).
//!
//! No numerical differentiation is used; every matrix is tested against
//! central finite differences of the exact geometry, moving the probe by the
//! SE(3) exponential (`tests/tests/it/interaction.rs`).
//!
//! ```
//! use sonoservo_interaction::Interaction;
//! use sonoservo_geometry::{Egg, pose::pose_from_rpy};
//! use nalgebra::Vector3;
//! let s_m_o = pose_from_rpy(
//!     &Vector3::new(-0.010, -0.040, 0.003),
//!     &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
//! );
//! let i = Interaction::new(&Egg::paper(), &s_m_o)?;
//! assert_eq!(i.matrix.shape(), (9, 6));
//! // The third-degree features (a03, a21, a12) do not feel translations.
//! for row in [0, 2, 3] {
//!     assert!(i.matrix.fixed_view::<1, 3>(row, 0).norm() == 0.0);
//! }
//! # Ok::<(), sonoservo_interaction::InteractionError>(())
//! ```
#![deny(missing_docs)]

mod jacobian;
pub mod kinematics;
mod matrix;
pub mod moments;

pub use jacobian::{
    PoseParameters, parameter_jacobian, parameter_jacobian_with, params_from_pose,
    pose_from_params, screw_per_parameter,
};
pub use matrix::{
    Conditioning, Interaction, InteractionMatrix, RawInteractionMatrix, SectionModel,
    convert_length_unit, raw_interaction,
};

use sonoservo_features::FeatureError;
use sonoservo_geometry::GeometryError;

/// Every way an interaction computation can be rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InteractionError {
    /// From the geometry layer: non-finite pose, plane missing the egg, …
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// From the features layer: `a30` too small to normalise by, …
    #[error(transparent)]
    Features(#[from] FeatureError),
    /// A non-finite input.
    #[error("{what} must be finite")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// A contour sample whose surface normal is across the image plane:
    /// the plane is tangent to the surface there.
    #[error("contour sample {index}: the surface is tangent to the image plane there")]
    GrazingSection {
        /// Index of the sample.
        index: usize,
    },
    /// A matrix that must be invertible is not (to working precision).
    #[error("{what} is singular")]
    Singular {
        /// Which matrix.
        what: &'static str,
    },
    /// An output buffer too short for its stride (or a stride under 9).
    #[error("a buffer of {len} values cannot hold six columns of 9 at stride {stride}")]
    BadBuffer {
        /// The buffer's length.
        len: usize,
        /// The stride asked for.
        stride: usize,
    },
}
