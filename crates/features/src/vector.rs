//! The visual features of eq. 8–9: `s = a_ij / a30` in the paper's order.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};
use sonoservo_geometry::Cubic;

use crate::error::FeatureError;

/// The 9 visual features `p_ij = a_ij / a30` (eq. 9), in [`FEATURE_MONOMIALS`] order.
///
/// With image coordinates in metres, `p_ij` has unit m^(3−i−j); see
/// [`convert_length_unit`] for the paper's centimetres.
pub type Features = SVector<f64, 9>;

/// Number of features.
pub const N_FEATURES: usize = 9;

/// `(i, j)` of each feature `p_ij`, in the order of the paper's legend:
/// a03 a20 a21 a12 a11 a10 a01 a02 a00.
pub const FEATURE_MONOMIALS: [(usize, usize); N_FEATURES] = [
    (0, 3),
    (2, 0),
    (2, 1),
    (1, 2),
    (1, 1),
    (1, 0),
    (0, 1),
    (0, 2),
    (0, 0),
];

/// Display names of the features, in order.
pub const FEATURE_NAMES: [&str; N_FEATURES] = [
    "a03", "a20", "a21", "a12", "a11", "a10", "a01", "a02", "a00",
];

/// How strictly [`features_from_cubic`] guards the division by `a30`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeatureOptions {
    /// Smallest accepted `|a30|·ℓ³ / max_ij |a_ij|·ℓ^(i+j)`: the x³ term's
    /// share of the largest term of `F` at distance ℓ from the image origin.
    ///
    /// Default 1e-6. The features are the other coefficients divided by
    /// `a30`, so their relative error is the coefficients' error multiplied
    /// by the inverse of this ratio: at 1e-6 even exact geometry (error
    /// ~1e-16) keeps ~10 digits, and a fitted curve's noise is amplified a
    /// million-fold, which no servo can use. `a30` vanishes whenever the
    /// image x-axis is parallel or perpendicular to the egg axis.
    pub min_a30_ratio: f64,
    /// The length ℓ (m) at which the terms are compared. Default 0.01 m: the
    /// object's scale, and the paper's unit.
    pub reference_length: f64,
}

impl Default for FeatureOptions {
    fn default() -> Self {
        Self {
            min_a30_ratio: 1e-6,
            reference_length: 0.01,
        }
    }
}

/// The features of a section cubic with default [`FeatureOptions`].
///
/// ```
/// use sonoservo_features::{features, cubic_from_features};
/// use sonoservo_geometry::{Egg, section_coefficients, pose::pose_from_rpy};
/// use nalgebra::Vector3;
/// let s_m_o = pose_from_rpy(
///     &Vector3::new(-0.010, -0.040, 0.003),
///     &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
/// );
/// let f = section_coefficients(&Egg::paper(), &s_m_o)?;
/// let s = features(&f)?;
/// // The curve with a30 = 1 and these features is F / a30.
/// let g = cubic_from_features(&s);
/// assert!((g.eval(0.01, -0.03) - f.eval(0.01, -0.03) / f.coeff(3, 0)).abs() < 1e-9);
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub fn features(cubic: &Cubic) -> Result<Features, FeatureError> {
    features_from_cubic(cubic, &FeatureOptions::default())
}

/// The features `p_ij = a_ij / a30` of a cubic (eq. 9); an error if a
/// coefficient is not finite or `|a30|` is too small (see [`FeatureOptions`]).
///
/// ```
/// use sonoservo_features::{FeatureError, FeatureOptions, features_from_cubic};
/// use sonoservo_geometry::Cubic;
/// // F = y³ + x² − 1: no x³ term, so no features.
/// let f = Cubic::new([-1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
/// let err = features_from_cubic(&f, &FeatureOptions::default()).unwrap_err();
/// assert!(matches!(err, FeatureError::DegenerateA30 { .. }));
/// ```
pub fn features_from_cubic(cubic: &Cubic, opts: &FeatureOptions) -> Result<Features, FeatureError> {
    if !cubic.is_finite() {
        return Err(FeatureError::NonFinite {
            what: "cubic coefficient",
        });
    }
    let l = opts.reference_length;
    if !(l.is_finite() && l > 0.0) {
        return Err(FeatureError::InvalidOption {
            name: "reference_length",
            value: l,
            reason: "must be finite and positive",
        });
    }
    if !(opts.min_a30_ratio.is_finite() && opts.min_a30_ratio >= 0.0) {
        return Err(FeatureError::InvalidOption {
            name: "min_a30_ratio",
            value: opts.min_a30_ratio,
            reason: "must be finite and non-negative",
        });
    }
    let a30 = cubic.coeff(3, 0);
    let largest = sonoservo_geometry::MONOMIALS
        .iter()
        .zip(cubic.coeffs.iter())
        .map(|(&(i, j), c)| c.abs() * l.powi((i + j) as i32))
        .fold(0.0, f64::max);
    let ratio = if largest > 0.0 {
        a30.abs() * l.powi(3) / largest
    } else {
        0.0
    };
    if !(ratio >= opts.min_a30_ratio) || a30 == 0.0 {
        return Err(FeatureError::DegenerateA30 {
            a30,
            ratio,
            min: opts.min_a30_ratio,
        });
    }
    let s = Features::from_fn(|k, _| {
        let (i, j) = FEATURE_MONOMIALS[k];
        cubic.coeff(i, j) / a30
    });
    if s.iter().all(|v| v.is_finite()) {
        Ok(s)
    } else {
        Err(FeatureError::NonFinite { what: "feature" })
    }
}

/// The cubic `x³ + Σ p_ij xⁱyʲ` of eq. 8 (that is, `F/a30`).
pub fn cubic_from_features(s: &Features) -> Cubic {
    let mut c = Cubic::zero();
    *c.coeff_mut(3, 0) = 1.0;
    for (k, &(i, j)) in FEATURE_MONOMIALS.iter().enumerate() {
        *c.coeff_mut(i, j) = s[k];
    }
    c
}

/// Features expressed with another length unit: if image coordinates are
/// `x = k·x'` (`k` metres per new unit, e.g. 0.01 for cm), then
/// `p'_ij = p_ij · k^(i+j−3)`.
///
/// ```
/// use sonoservo_features::{Features, convert_length_unit};
/// let mut s = Features::zeros();
/// s[8] = 30.0e-6; // a00 in m³
/// assert!((convert_length_unit(&s, 0.01)[8] - 30.0).abs() < 1e-9); // cm³
/// ```
pub fn convert_length_unit(s: &Features, k: f64) -> Features {
    Features::from_fn(|n, _| {
        let (i, j) = FEATURE_MONOMIALS[n];
        s[n] * k.powi(i as i32 + j as i32 - 3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_matches_names() {
        for (k, &(i, j)) in FEATURE_MONOMIALS.iter().enumerate() {
            assert_eq!(FEATURE_NAMES[k], format!("a{i}{j}"));
        }
    }

    #[test]
    fn rejects_tiny_or_zero_a30_and_non_finite() {
        let mut c = Cubic::new([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0, 1.0, 1.0, 1.0]);
        assert!(matches!(
            features(&c),
            Err(FeatureError::DegenerateA30 { .. })
        ));
        // 1e-8 of the largest term at 1 cm: rejected; 1e-4: accepted.
        let l: f64 = 0.01;
        *c.coeff_mut(3, 0) = 1e-8 * 1.0 / l.powi(3);
        assert!(matches!(
            features(&c),
            Err(FeatureError::DegenerateA30 { .. })
        ));
        *c.coeff_mut(3, 0) = 1e-4 * 1.0 / l.powi(3);
        assert!(features(&c).is_ok());
        *c.coeff_mut(2, 1) = f64::NAN;
        assert!(matches!(features(&c), Err(FeatureError::NonFinite { .. })));
        assert!(matches!(
            features(&Cubic::zero()),
            Err(FeatureError::DegenerateA30 { .. })
        ));
        let bad = FeatureOptions {
            reference_length: -1.0,
            ..Default::default()
        };
        assert!(matches!(
            features_from_cubic(&Cubic::zero(), &bad),
            Err(FeatureError::InvalidOption { .. })
        ));
    }

    #[test]
    fn unit_conversion_round_trips() {
        let s = Features::from_fn(|k, _| k as f64 - 3.5);
        let back = convert_length_unit(&convert_length_unit(&s, 0.01), 100.0);
        assert!((back - s).norm() < 1e-12 * s.norm());
    }
}
