//! The Jacobian of the features with respect to the pose parameters
//! `x = [bto, θu(bRo)]` of the constant, unknown `bMo` (eq. 14–16).

use nalgebra::{Isometry3, Matrix3, Matrix6, SMatrix, Vector6};
use sonoservo_features::FeatureOptions;
use sonoservo_geometry::{
    Egg, PlaneMap,
    pose::{pose_from_theta_u, skew, so3_left_jacobian, theta_u},
};

use crate::{Interaction, InteractionError};

/// `bMo` from `x = [bto (m); θu(bRo) (rad)]`.
pub fn pose_from_params(x: &Vector6<f64>) -> Isometry3<f64> {
    pose_from_theta_u(
        &x.fixed_rows::<3>(0).into_owned(),
        &x.fixed_rows::<3>(3).into_owned(),
    )
}

/// `x = [bto; θu(bRo)]` of `bMo`, with `|θ| ≤ π`.
pub fn params_from_pose(b_m_o: &Isometry3<f64>) -> Vector6<f64> {
    let t = b_m_o.translation.vector;
    let r = theta_u(&b_m_o.rotation);
    Vector6::new(t.x, t.y, t.z, r.x, r.y, r.z)
}

/// `M`: the probe screw equivalent to a unit change of each parameter, so
/// that `∂s/∂x = L_s(sMo)·M` with `sMo = sMb·bMo(x)`.
///
/// A change `δt` of `bto` moves the object by `sRb·δt` in the probe frame,
/// as the probe screw `v = −sRb·δt` would. A change `δ` of `θu(bRo)` turns
/// `bRo` by `J_l(θu)·δ` in the base frame (`J_l` the left Jacobian of SO(3)),
/// i.e. by `φ = sRb·J_l·δ` in the probe frame about the probe origin, as the
/// screw `ω = −φ`, `v = sto × ω` would (eq. 12 with `d(sto) = 0`):
///
/// `M = [ −sRb   −[sto]×·sRb·J_l ]`
/// `    [  0          −sRb·J_l   ]`
pub fn screw_per_parameter(s_m_b: &Isometry3<f64>, x: &Vector6<f64>) -> Matrix6<f64> {
    let s_r_b = s_m_b.rotation.to_rotation_matrix().into_inner();
    let s_m_o = s_m_b * pose_from_params(x);
    let sto = s_m_o.translation.vector;
    let rj: Matrix3<f64> = s_r_b * so3_left_jacobian(&x.fixed_rows::<3>(3).into_owned());
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-s_r_b));
    m.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-(skew(&sto) * rj)));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-rj));
    m
}

/// The features and their Jacobian `∂s/∂x` (9×6) at the parameters `x` of
/// `bMo`, for the probe pose `sMb` (from the robot). The plane is assumed to
/// cut the egg (the estimator checks residuals, not sections); `a30` and the
/// inputs' finiteness are checked.
///
/// ```
/// use sonoservo_interaction::{parameter_jacobian, params_from_pose};
/// use sonoservo_geometry::{Egg, pose::pose_from_rpy};
/// use nalgebra::Vector3;
/// let o_m_b = pose_from_rpy(&Vector3::new(-0.01, -0.01, -0.01), &Vector3::new(-10f64, -10.0, -10.0).map(f64::to_radians));
/// let b_m_o = o_m_b.inverse();
/// let s_m_o = pose_from_rpy(&Vector3::new(-0.010, -0.040, 0.003), &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians));
/// let s_m_b = s_m_o * o_m_b;
/// let (i, j) = parameter_jacobian(&Egg::paper(), &s_m_b, &params_from_pose(&b_m_o), &Default::default())?;
/// assert_eq!(j.shape(), (9, 6));
/// assert!((i.features - sonoservo_features::features(&i.coefficients)?).norm() == 0.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn parameter_jacobian(
    egg: &Egg,
    s_m_b: &Isometry3<f64>,
    x: &Vector6<f64>,
    opts: &FeatureOptions,
) -> Result<(Interaction, SMatrix<f64, 9, 6>), InteractionError> {
    if x.iter().any(|v| !v.is_finite()) {
        return Err(InteractionError::NonFinite {
            what: "pose parameters",
        });
    }
    let s_m_o = s_m_b * pose_from_params(x);
    let map = PlaneMap::new(&s_m_o)?;
    let i = Interaction::of_plane(egg, &map, opts)?;
    let j = i.matrix * screw_per_parameter(s_m_b, x);
    Ok((i, j))
}
