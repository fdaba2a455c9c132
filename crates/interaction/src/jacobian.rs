//! The Jacobian of the features with respect to the pose parameters
//! `x = [bto, θu(bRo)]` of the constant, unknown `bMo` (eq. 14–16).

use nalgebra::{Isometry3, Matrix3, Matrix6, SMatrix, Vector6};
use sonoservo_features::FeatureOptions;
use sonoservo_geometry::{
    Egg, PlaneMap,
    pose::{pose_from_theta_u, skew, so3_left_jacobian, theta_u},
};

use crate::{Interaction, InteractionError, InteractionMatrix, SectionModel};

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
    screw_at(s_m_b, &PoseParameters::new(x))
}

/// What [`screw_per_parameter`] and [`parameter_jacobian`] need of `x`
/// alone: `bMo(x)` and the left Jacobian `J_l(θu)`. An estimator over
/// several views makes it once per Jacobian instead of twice per view
/// (each with its sine and cosine).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseParameters {
    /// `bMo(x)`.
    pub b_m_o: Isometry3<f64>,
    /// `J_l(θu)`.
    pub left_jacobian: Matrix3<f64>,
}

impl PoseParameters {
    /// From `x = [bto (m); θu(bRo) (rad)]`.
    pub fn new(x: &Vector6<f64>) -> Self {
        Self::with_pose(x, pose_from_params(x))
    }

    /// From `x` and `bMo(x)` made by the caller already
    /// ([`pose_from_params`]; the caller vouches that it is `x`'s).
    pub fn with_pose(x: &Vector6<f64>, b_m_o: Isometry3<f64>) -> Self {
        Self {
            b_m_o,
            left_jacobian: so3_left_jacobian(&x.fixed_rows::<3>(3).into_owned()),
        }
    }
}

fn screw_at(s_m_b: &Isometry3<f64>, p: &PoseParameters) -> Matrix6<f64> {
    let s_r_b = s_m_b.rotation.to_rotation_matrix().into_inner();
    let sto = (s_m_b * p.b_m_o).translation.vector;
    let rj: Matrix3<f64> = s_r_b * p.left_jacobian;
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
    let p = PoseParameters::new(x);
    let s_m_o = s_m_b * p.b_m_o;
    let i = Interaction::of_plane(egg, &PlaneMap::new(&s_m_o)?, opts)?;
    let j = times_screw(&i.matrix, s_m_b, &s_m_o, &p);
    Ok((i, j))
}

/// `L_s·M` ([`screw_per_parameter`]) by `M`'s blocks: with `R = sRb`,
/// `RJ = R·J_l` and `t = sto`, `[−L_v·R, −(L_v·[t]× + L_ω)·RJ]`. About half
/// the products of the full 9×6·6×6 one, and no `M` to build. Written
/// column by column (nine rows at once, which vectorises) with each entry's
/// sums in the order of a row-wise `dot` and `cross`.
#[inline(always)]
fn times_screw(
    l: &InteractionMatrix,
    s_m_b: &Isometry3<f64>,
    s_m_o: &Isometry3<f64>,
    p: &PoseParameters,
) -> SMatrix<f64, 9, 6> {
    let cols = times_screw_columns(l, s_m_b, s_m_o, p);
    SMatrix::<f64, 9, 6>::from_fn(|i, c| cols[c][i])
}

/// [`times_screw`]'s columns.
#[inline(always)]
fn times_screw_columns(
    l: &InteractionMatrix,
    s_m_b: &Isometry3<f64>,
    s_m_o: &Isometry3<f64>,
    p: &PoseParameters,
) -> [[f64; 9]; 6] {
    let r = s_m_b.rotation.to_rotation_matrix().into_inner();
    let rj: Matrix3<f64> = r * p.left_jacobian;
    let t = s_m_o.translation.vector;
    let col = |c: usize| -> [f64; 9] { std::array::from_fn(|i| l[(i, c)]) };
    let lv = [col(0), col(1), col(2)];
    let (l3, l4, l5) = (col(3), col(4), col(5));
    // A row times [t]× is the row crossed with t.
    let lw: [[f64; 9]; 3] = [
        std::array::from_fn(|i| l3[i] + (lv[1][i] * t.z - lv[2][i] * t.y)),
        std::array::from_fn(|i| l4[i] + (lv[2][i] * t.x - lv[0][i] * t.z)),
        std::array::from_fn(|i| l5[i] + (lv[0][i] * t.y - lv[1][i] * t.x)),
    ];
    // Column c of a block: −(a₀·m₀c + a₁·m₁c) − a₂·m₂c, on fixed arrays.
    let column = |a: &[[f64; 9]; 3], m: &Matrix3<f64>, c: usize| -> [f64; 9] {
        let (m0, m1, m2) = (m[(0, c)], m[(1, c)], m[(2, c)]);
        std::array::from_fn(|i| -((a[0][i] * m0 + a[1][i] * m1) + a[2][i] * m2))
    };
    [
        column(&lv, &r, 0),
        column(&lv, &r, 1),
        column(&lv, &r, 2),
        column(&lw, &rj, 0),
        column(&lw, &rj, 1),
        column(&lw, &rj, 2),
    ]
}

/// [`parameter_jacobian`]'s `∂s/∂x` alone, from the [`PoseParameters`] of
/// `x` (made once for all of an estimator's views): the same numbers, for
/// less work per view. The parameters' finiteness is the caller's (the
/// plane map checks the pose).
pub fn parameter_jacobian_with(
    egg: &Egg,
    s_m_b: &Isometry3<f64>,
    p: &PoseParameters,
    opts: &FeatureOptions,
) -> Result<SMatrix<f64, 9, 6>, InteractionError> {
    SectionModel::new(egg, &(s_m_b * p.b_m_o), opts)?.parameter_jacobian(egg, s_m_b, p)
}

impl SectionModel {
    /// [`parameter_jacobian_with`] at the pose this model was made at,
    /// `sMo = sMb·bMo(x)` (the caller vouches for `sMb` and `p`): the same
    /// numbers, without making the section again.
    #[inline]
    pub fn parameter_jacobian(
        &self,
        egg: &Egg,
        s_m_b: &Isometry3<f64>,
        p: &PoseParameters,
    ) -> Result<SMatrix<f64, 9, 6>, InteractionError> {
        let l = self.matrix(egg)?;
        Ok(times_screw(&l, s_m_b, &(s_m_b * p.b_m_o), p))
    }

    /// [`Self::parameter_jacobian`] with its row `i` times `row_scale[i]`,
    /// written into `out`, column `c` at `out[c·stride..c·stride + 9]` (a
    /// block of a column-major matrix with leading dimension `stride`, as
    /// a least-squares problem's Jacobian): the same products as scaling
    /// the returned matrix, in one pass and without it. Nothing is written
    /// on error, and `out` must hold `5·stride + 9` values, `stride ≥ 9`.
    #[inline]
    pub fn scaled_parameter_jacobian_into(
        &self,
        egg: &Egg,
        s_m_b: &Isometry3<f64>,
        p: &PoseParameters,
        row_scale: &[f64; 9],
        out: &mut [f64],
        stride: usize,
    ) -> Result<(), InteractionError> {
        // Checked: a huge stride must be refused, not wrap.
        let needed = stride.checked_mul(5).and_then(|v| v.checked_add(9));
        if stride < 9 || needed.is_none_or(|needed| out.len() < needed) {
            return Err(InteractionError::BadBuffer {
                len: out.len(),
                stride,
            });
        }
        let l = self.matrix(egg)?;
        let cols = times_screw_columns(&l, s_m_b, &(s_m_b * p.b_m_o), p);
        for (c, col) in cols.iter().enumerate() {
            let dst = &mut out[c * stride..c * stride + 9];
            for i in 0..9 {
                dst[i] = col[i] * row_scale[i];
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use sonoservo_geometry::pose::pose_from_rpy;

    #[test]
    fn the_shared_parameters_give_the_same_jacobian() {
        let egg = Egg::paper();
        let deg = |r: f64, p: f64, y: f64| Vector3::new(r, p, y).map(f64::to_radians);
        let o_m_b = pose_from_rpy(
            &Vector3::new(-0.01, -0.01, -0.01),
            &deg(-10.0, -10.0, -10.0),
        );
        let x = params_from_pose(&o_m_b.inverse());
        let p = PoseParameters::new(&x);
        let opts = FeatureOptions::default();
        for (t, r) in [
            (Vector3::new(-0.010, -0.040, 0.003), deg(-20.0, 30.0, -40.0)),
            (Vector3::new(0.006, -0.045, -0.001), deg(-10.0, 50.0, -25.0)),
        ] {
            let s_m_b = pose_from_rpy(&t, &r) * o_m_b;
            let (i, want) = parameter_jacobian(&egg, &s_m_b, &x, &opts).unwrap();
            let got = parameter_jacobian_with(&egg, &s_m_b, &p, &opts).unwrap();
            assert_eq!(got, want);
            // The block product is `L_s·M` with `M` written out.
            let full = i.matrix * screw_per_parameter(&s_m_b, &x);
            assert!((full - want).norm() <= 1e-14 * full.norm());
            assert!(want.norm() > 0.0);
            // A model made again in place equals one made anew.
            let s_m_o = s_m_b * p.b_m_o;
            let mut model =
                SectionModel::new(&egg, &(s_m_o * pose_from_rpy(&t, &r)), &opts).unwrap();
            model.set(&egg, &s_m_o, &opts).unwrap();
            assert_eq!(model, SectionModel::new(&egg, &s_m_o, &opts).unwrap());
            assert_eq!(model.parameter_jacobian(&egg, &s_m_b, &p).unwrap(), want);
            // Scaled into a block of a taller column-major matrix: the
            // products of scaling `want`, bit for bit, and nothing else
            // written.
            let scale = [2.0, -0.5, 1e-3, 3.0, -7.0, 0.25, 1e4, -1.0, 0.1];
            let stride = 20;
            let mut out = vec![f64::NAN; 5 * stride + 9 + 4];
            model
                .scaled_parameter_jacobian_into(&egg, &s_m_b, &p, &scale, &mut out[2..], stride)
                .unwrap();
            for (k, v) in out.iter().enumerate() {
                let (c, i) = (
                    (k as isize - 2).div_euclid(stride as isize),
                    (k as isize - 2).rem_euclid(stride as isize),
                );
                if (0..6).contains(&c) && i < 9 {
                    let expected = want[(i as usize, c as usize)] * scale[i as usize];
                    assert_eq!(v.to_bits(), expected.to_bits(), "entry ({i}, {c})");
                } else {
                    assert!(v.is_nan(), "wrote outside the block at {k}");
                }
            }
            // A buffer too short, or a stride under 9, is refused.
            for (len, stride) in [(5 * 20 + 8, 20), (100, 8), (100, usize::MAX / 4)] {
                let mut short = vec![0.0; len];
                let err = model
                    .scaled_parameter_jacobian_into(&egg, &s_m_b, &p, &scale, &mut short, stride)
                    .unwrap_err();
                assert!(matches!(err, InteractionError::BadBuffer { .. }), "{err}");
                assert!(short.iter().all(|&v| v == 0.0));
            }
        }
    }
}
