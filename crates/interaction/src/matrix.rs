//! The raw 10×6 coefficient-rate matrix and the 9×6 interaction matrix `L_s`.

use nalgebra::{Isometry3, SMatrix, SVector, Vector3, Vector6};
use serde::{Deserialize, Serialize};
use sonoservo_features::{FEATURE_MONOMIALS, FeatureOptions, Features, features_from_cubic};
use sonoservo_geometry::{Cubic, Egg, MONOMIALS, N_COEFFS, PlaneMap, Section, SectionTerms, index};

use crate::InteractionError;

/// `L_s`: `ds/dt = L_s·v`, rows in feature order, columns `[vx vy vz ωx ωy ωz]`.
pub type InteractionMatrix = SMatrix<f64, 9, 6>;

/// The raw coefficients' rates: `da/dt = A·v`, rows in [`MONOMIALS`] order.
pub type RawInteractionMatrix = SMatrix<f64, N_COEFFS, 6>;

/// `x·p` for a polynomial of degree ≤ 2 (the callers' polynomials are
/// derivatives of a cubic or the egg's gradient, degree ≤ 2 by construction).
#[inline]
fn times_x(p: &Cubic) -> Cubic {
    let mut out = Cubic::zero();
    for (k, &(i, j)) in MONOMIALS.iter().enumerate().take(6) {
        out.coeffs[index(i + 1, j)] = p.coeffs[k];
    }
    out
}

/// `y·p` for a polynomial of degree ≤ 2.
#[inline]
fn times_y(p: &Cubic) -> Cubic {
    let mut out = Cubic::zero();
    for (k, &(i, j)) in MONOMIALS.iter().enumerate().take(6) {
        out.coeffs[index(i, j + 1)] = p.coeffs[k];
    }
    out
}

/// The section cubic `F` and the matrix `A` of its coefficients' rates under
/// the probe screw `v` (eq. 12 applied to eq. 6–7):
///
/// `dF/dt (x, y) = ∇f(oP)·(x·u̇ + y·ẇ + q̇)` with `u̇ = ω_o × u`, `ẇ = ω_o × w`,
/// `q̇ = v_o` (object-frame screw), which expands to
/// `vx·F_x + vy·F_y + vz·G_n + ωx·y·G_n − ωy·x·G_n + ωz·(x·F_y − y·F_x)`,
/// `G_n = ∇f·n` the egg gradient along the image normal `n = u × w`.
///
/// Infallible for a finite plane map; see [`Interaction::new`] for the checks.
#[inline]
pub fn raw_interaction(egg: &Egg, map: &PlaneMap) -> (Cubic, RawInteractionMatrix) {
    let (f, g) = map.coefficients_and_gradients(egg);
    let a = raw_of(&f, &g, &map.normal());
    (f, a)
}

/// `A` from the section cubic `f`, the egg's gradient polynomials `g` and
/// the image normal `n` in the object frame.
#[inline(always)]
fn raw_of(f: &Cubic, g: &[Cubic; 3], n: &Vector3<f64>) -> RawInteractionMatrix {
    let gn = g[0].scale(n.x).add(&g[1].scale(n.y)).add(&g[2].scale(n.z));
    let (fx, fy) = (f.dx(), f.dy());
    let cols = [
        fx,
        fy,
        gn,
        times_y(&gn),
        times_x(&gn).scale(-1.0),
        times_x(&fy).add(&times_y(&fx).scale(-1.0)),
    ];
    RawInteractionMatrix::from_fn(|r, c| cols[c].coeffs[r])
}

/// The features and interaction matrix at one probe pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interaction {
    /// The section cubic's coefficients `a_ij` (eq. 7).
    pub coefficients: Cubic,
    /// `da/dt = raw·v`.
    pub raw: RawInteractionMatrix,
    /// The features `s` (eq. 9).
    pub features: Features,
    /// `L_s` (eq. 13).
    pub matrix: InteractionMatrix,
}

impl Interaction {
    /// Features and `L_s` at `sMo`, with the geometry's checks (finite pose,
    /// plane cutting the egg) and the features' (`a30` not too small).
    pub fn new(egg: &Egg, s_m_o: &Isometry3<f64>) -> Result<Self, InteractionError> {
        Self::of_section(&Section::new(egg, s_m_o)?, &FeatureOptions::default())
    }

    /// Features and `L_s` of a section already known to exist.
    pub fn of_section(section: &Section, opts: &FeatureOptions) -> Result<Self, InteractionError> {
        Self::of_plane(section.egg(), section.plane_map(), opts)
    }

    /// Features and `L_s` for a plane map, checking only `a30` (the caller
    /// vouches that the plane cuts the egg). The cheapest entry point.
    pub fn of_plane(
        egg: &Egg,
        map: &PlaneMap,
        opts: &FeatureOptions,
    ) -> Result<Self, InteractionError> {
        let (coefficients, raw) = raw_interaction(egg, map);
        let features = features_from_cubic(&coefficients, opts)?;
        let matrix = normalised_rates(&coefficients, &raw, &features)?;
        Ok(Self {
            coefficients,
            raw,
            features,
            matrix,
        })
    }

    /// Singular values and condition number of `L_s`.
    pub fn conditioning(&self) -> Conditioning {
        Conditioning::of(&self.matrix)
    }
}

/// One section as a model of one image: the plane map's factors, the
/// cubic and the features at a probe pose `sMo`. An estimator's residuals
/// make it, and its Jacobian at the same pose needs it again
/// ([`SectionModel::parameter_jacobian`]): the map, the factors, the cubic
/// and the features are then not made twice.
///
/// ```
/// use sonoservo_interaction::{SectionModel, PoseParameters, parameter_jacobian_with, params_from_pose};
/// use sonoservo_geometry::{Egg, pose::pose_from_rpy};
/// use nalgebra::Vector3;
/// let egg = Egg::paper();
/// let deg = |r: f64, p: f64, y: f64| Vector3::new(r, p, y).map(f64::to_radians);
/// let b_m_o = pose_from_rpy(&Vector3::new(-0.01, -0.01, -0.01), &deg(-10.0, -10.0, -10.0)).inverse();
/// let s_m_o = pose_from_rpy(&Vector3::new(-0.010, -0.040, 0.003), &deg(-20.0, 30.0, -40.0));
/// let s_m_b = s_m_o * b_m_o.inverse();
/// let p = PoseParameters::new(&params_from_pose(&b_m_o));
/// let opts = Default::default();
/// let model = SectionModel::new(&egg, &(s_m_b * p.b_m_o), &opts)?;
/// let j = model.parameter_jacobian(&egg, &s_m_b, &p)?;
/// assert_eq!(j, parameter_jacobian_with(&egg, &s_m_b, &p, &opts)?);
/// # Ok::<(), sonoservo_interaction::InteractionError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectionModel {
    terms: SectionTerms,
    coefficients: Cubic,
    features: Features,
}

impl SectionModel {
    /// The section at `sMo`: an error for a non-finite pose or a tiny
    /// `a30` (the plane is assumed to cut the egg, as in
    /// [`Interaction::of_plane`]).
    #[inline]
    pub fn new(
        egg: &Egg,
        s_m_o: &Isometry3<f64>,
        opts: &FeatureOptions,
    ) -> Result<Self, InteractionError> {
        let terms = PlaneMap::new(s_m_o)?.terms(egg);
        let coefficients = terms.coefficients(egg);
        let features = features_from_cubic(&coefficients, opts)?;
        Ok(Self {
            terms,
            coefficients,
            features,
        })
    }

    /// [`Self::new`] in place: the same numbers, without moving the
    /// model's 650 bytes (an estimator's slots). On error the model is
    /// left partly made: the caller must not use it.
    #[inline]
    pub fn set(
        &mut self,
        egg: &Egg,
        s_m_o: &Isometry3<f64>,
        opts: &FeatureOptions,
    ) -> Result<(), InteractionError> {
        self.terms = PlaneMap::new(s_m_o)?.terms(egg);
        self.coefficients = self.terms.coefficients(egg);
        self.features = features_from_cubic(&self.coefficients, opts)?;
        Ok(())
    }

    /// The features `s` (eq. 9).
    pub fn features(&self) -> &Features {
        &self.features
    }

    /// The section cubic's coefficients (eq. 7).
    pub fn coefficients(&self) -> &Cubic {
        &self.coefficients
    }

    /// The plane map.
    pub fn map(&self) -> &PlaneMap {
        self.terms.map()
    }

    /// `L_s` here ([`Interaction::of_plane`]'s matrix, the same numbers);
    /// `egg` must be the one the model was made with.
    #[inline(always)]
    pub fn matrix(&self, egg: &Egg) -> Result<InteractionMatrix, InteractionError> {
        let g = self.terms.gradients(egg);
        let raw = raw_of(&self.coefficients, &g, &self.map().normal());
        normalised_rates(&self.coefficients, &raw, &self.features)
    }
}

/// The coefficient index of each feature's monomial.
const FEATURE_ROWS: [usize; 9] = {
    let mut rows = [0; 9];
    let mut k = 0;
    while k < 9 {
        rows[k] = index(FEATURE_MONOMIALS[k].0, FEATURE_MONOMIALS[k].1);
        k += 1;
    }
    rows
};

/// Eq. 13: the rates of the features `a_ij/a30` from the coefficients'.
#[inline]
fn normalised_rates(
    coefficients: &Cubic,
    raw: &RawInteractionMatrix,
    features: &Features,
) -> Result<InteractionMatrix, InteractionError> {
    // One division: 54 of them were a fifth of this function.
    let inv_a30 = 1.0 / coefficients.coeff(3, 0);
    let d30 = index(3, 0);
    let mut matrix = InteractionMatrix::zeros();
    for c in 0..6 {
        for (r, &k) in FEATURE_ROWS.iter().enumerate() {
            matrix[(r, c)] = (raw[(k, c)] - features[r] * raw[(d30, c)]) * inv_a30;
        }
    }
    if !sonoservo_geometry::all_finite(matrix.as_slice()) {
        return Err(InteractionError::NonFinite {
            what: "interaction matrix",
        });
    }
    Ok(matrix)
}

/// The conditioning of an interaction matrix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Conditioning {
    /// Singular values, largest first.
    pub singular_values: Vector6<f64>,
    /// Largest over smallest singular value (∞ if rank-deficient).
    pub condition_number: f64,
}

impl Conditioning {
    /// The conditioning of a 9×6 matrix.
    pub fn of(l: &InteractionMatrix) -> Self {
        let mut sv: SVector<f64, 6> = l.svd_unordered(false, false).singular_values;
        sv.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
        let condition_number = if sv[5] > 0.0 {
            sv[0] / sv[5]
        } else {
            f64::INFINITY
        };
        Self {
            singular_values: sv,
            condition_number,
        }
    }
}

/// `L_s` for features and screws in another length unit: with `x = k·x'`
/// (`k` metres per unit, 0.01 for cm), features scale as `k^(i+j−3)`
/// (see `sonoservo_features::convert_length_unit`) and translational
/// velocities as `1/k`, so `L' = S·L·T`, `T = diag(k, k, k, 1, 1, 1)`.
pub fn convert_length_unit(l: &InteractionMatrix, k: f64) -> InteractionMatrix {
    InteractionMatrix::from_fn(|r, c| {
        let (i, j) = FEATURE_MONOMIALS[r];
        let row = k.powi(i as i32 + j as i32 - 3);
        let col = if c < 3 { k } else { 1.0 };
        l[(r, c)] * row * col
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use sonoservo_geometry::pose::pose_from_rpy;

    fn desired() -> Isometry3<f64> {
        pose_from_rpy(
            &Vector3::new(-0.010, -0.040, 0.003),
            &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
        )
    }

    #[test]
    fn structural_zeros() {
        let i = Interaction::new(&Egg::paper(), &desired()).unwrap();
        // Raw: translations only reach coefficients of degree ≤ 2.
        for deg3 in [(3, 0), (2, 1), (1, 2), (0, 3)] {
            for c in 0..3 {
                assert_eq!(i.raw[(index(deg3.0, deg3.1), c)], 0.0);
            }
        }
        // Raw: F(0, 0) does not change under rotations about the probe origin.
        for c in 3..6 {
            assert_eq!(i.raw[(index(0, 0), c)], 0.0);
        }
        // Normalised: rows a03, a21, a12 have no translational part.
        for r in [0, 2, 3] {
            for c in 0..3 {
                assert_eq!(i.matrix[(r, c)], 0.0);
            }
        }
        // ωx's column is y·G_n: no pure-x monomial, and no x³, so the
        // normalised rows a20, a10, a00 do not feel ωx.
        for r in [1, 5, 8] {
            assert_eq!(i.matrix[(r, 3)], 0.0);
        }
        // Every other row does depend on the translation.
        for r in [1, 4, 5, 6, 7, 8] {
            assert!(i.matrix.fixed_view::<1, 3>(r, 0).norm() > 0.0);
        }
        // Full rank at the desired pose.
        let c = i.conditioning();
        assert!(c.singular_values[5] > 0.0 && c.condition_number.is_finite());
        assert!(c.singular_values[0] >= c.singular_values[5]);
    }

    #[test]
    fn translation_along_the_image_x_axis_shifts_the_curve() {
        // Moving the probe by vx shifts the image content by −vx along x:
        // dF/dt = F_x·vx, the vx column is the coefficients of F_x.
        let egg = Egg::paper();
        let map = PlaneMap::new(&desired()).unwrap();
        let (f, a) = raw_interaction(&egg, &map);
        let fx = f.dx();
        for r in 0..N_COEFFS {
            assert_eq!(a[(r, 0)], fx.coeffs[r]);
        }
    }

    #[test]
    fn degenerate_poses_are_errors() {
        use sonoservo_features::FeatureError;
        use sonoservo_geometry::GeometryError;
        let egg = Egg::paper();
        // Image x axis along the egg axis: u = ±e_x, so a30 = 0.
        let aligned = pose_from_rpy(&Vector3::new(0.0, 0.0, 0.0), &Vector3::zeros());
        assert!(matches!(
            Interaction::new(&egg, &aligned),
            Err(InteractionError::Features(
                FeatureError::DegenerateA30 { .. }
            ))
        ));
        // Tangent plane.
        let tangent = pose_from_rpy(&Vector3::new(-0.007, 0.0, -0.025), &Vector3::zeros());
        assert!(matches!(
            Interaction::new(&egg, &tangent),
            Err(InteractionError::Geometry(
                GeometryError::PlaneMissesObject { .. }
            ))
        ));
        let mut nan = desired();
        nan.translation.vector.y = f64::NAN;
        assert!(matches!(
            Interaction::new(&egg, &nan),
            Err(InteractionError::Geometry(GeometryError::NonFinite { .. }))
        ));
    }

    #[test]
    fn unit_conversion_is_consistent_with_features() {
        let egg = Egg::paper();
        let i = Interaction::new(&egg, &desired()).unwrap();
        let l_cm = convert_length_unit(&i.matrix, 0.01);
        // A screw of 1 cm/s along x is 0.01 m/s.
        let v_si = Vector6::new(0.01, 0.0, 0.0, 0.0, 0.1, 0.0);
        let v_cm = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.1, 0.0);
        let ds_si = sonoservo_features::convert_length_unit(&(i.matrix * v_si), 0.01);
        let ds_cm = l_cm * v_cm;
        assert!((ds_si - ds_cm).norm() < 1e-10 * ds_cm.norm());
    }
}
