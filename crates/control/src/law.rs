//! The control laws as pure functions.

use nalgebra::{Matrix6, SMatrix, Vector6};
use serde::{Deserialize, Serialize};
use sonoservo_features::Features;
use sonoservo_interaction::InteractionMatrix;

use crate::ControlError;

/// Which interaction matrix the law inverts (ViSP's choices).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InteractionChoice {
    /// `L̂`, at the current pose: the classical law, eq. 20,
    /// `v = −λ·(C·L̂)⁻¹·e`.
    Current,
    /// `L*`, at the desired pose: `C·L* = I`, so `v = −λ·e`.
    Desired,
    /// `(L̂ + L*)/2`: the second-order (ESM) law, eq. 21,
    /// `v = −2λ·(C·(L̂ + L*))⁻¹·e`.
    Mean,
}

/// The gain λ (1/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Gain {
    /// A constant λ.
    Constant {
        /// λ, 1/s.
        lambda: f64,
    },
    /// `λ(‖e‖) = (λ0 − λ∞)·exp(−λ'0·‖e‖/(λ0 − λ∞)) + λ∞`: λ0 at `e = 0`,
    /// λ∞ for large errors, slope `−λ'0` at 0 (ViSP's adaptive gain).
    Adaptive {
        /// Gain at zero error, 1/s.
        at_zero: f64,
        /// Gain for large errors, 1/s.
        at_infinity: f64,
        /// Slope of the gain at zero error.
        slope_at_zero: f64,
    },
}

impl Gain {
    /// λ for the task function's norm.
    pub fn value(&self, e_norm: f64) -> f64 {
        match *self {
            Gain::Constant { lambda } => lambda,
            Gain::Adaptive {
                at_zero,
                at_infinity,
                slope_at_zero,
            } => {
                let d = at_zero - at_infinity;
                if d == 0.0 {
                    at_zero
                } else {
                    d * (-slope_at_zero * e_norm / d).exp() + at_infinity
                }
            }
        }
    }

    /// Checks the parameters: all finite, gains positive, λ0 ≥ λ∞, slope ≥ 0.
    pub fn validate(&self) -> Result<(), ControlError> {
        let bad = |name, value, reason| {
            Err(ControlError::InvalidOption {
                name,
                value,
                reason,
            })
        };
        match *self {
            Gain::Constant { lambda } => {
                if !(lambda.is_finite() && lambda > 0.0) {
                    return bad("lambda", lambda, "must be finite and positive");
                }
            }
            Gain::Adaptive {
                at_zero,
                at_infinity,
                slope_at_zero,
            } => {
                if !(at_infinity.is_finite() && at_infinity > 0.0) {
                    return bad("at_infinity", at_infinity, "must be finite and positive");
                }
                if !(at_zero.is_finite() && at_zero >= at_infinity) {
                    return bad(
                        "at_zero",
                        at_zero,
                        "must be finite and at least at_infinity",
                    );
                }
                if !(slope_at_zero.is_finite() && slope_at_zero >= 0.0) {
                    return bad(
                        "slope_at_zero",
                        slope_at_zero,
                        "must be finite and non-negative",
                    );
                }
            }
        }
        Ok(())
    }
}

/// Velocity limits. Whenever any is exceeded the whole twist is scaled down
/// by one factor, so its direction is kept.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Saturation {
    /// Largest |vx|, |vy|, |vz|, m/s.
    pub max_linear_component: f64,
    /// Largest |ωx|, |ωy|, |ωz|, rad/s.
    pub max_angular_component: f64,
    /// Largest ‖v‖, m/s.
    pub max_linear_norm: f64,
    /// Largest ‖ω‖, rad/s.
    pub max_angular_norm: f64,
}

impl Default for Saturation {
    /// No limits (∞): the paper's laws unmodified.
    fn default() -> Self {
        Self {
            max_linear_component: f64::INFINITY,
            max_angular_component: f64::INFINITY,
            max_linear_norm: f64::INFINITY,
            max_angular_norm: f64::INFINITY,
        }
    }
}

impl Saturation {
    /// Checks that every limit is positive (∞ allowed).
    pub fn validate(&self) -> Result<(), ControlError> {
        for (name, v) in [
            ("max_linear_component", self.max_linear_component),
            ("max_angular_component", self.max_angular_component),
            ("max_linear_norm", self.max_linear_norm),
            ("max_angular_norm", self.max_angular_norm),
        ] {
            if !(v > 0.0) {
                return Err(ControlError::InvalidOption {
                    name,
                    value: v,
                    reason: "must be positive (inf for no limit)",
                });
            }
        }
        Ok(())
    }

    /// The twist scaled by the largest factor ≤ 1 that meets every limit,
    /// and that factor.
    pub fn apply(&self, v: &Vector6<f64>) -> (Vector6<f64>, f64) {
        let lin = v.fixed_rows::<3>(0);
        let ang = v.fixed_rows::<3>(3);
        let ratio = |value: f64, limit: f64| if value > limit { limit / value } else { 1.0 };
        let k = ratio(lin.amax(), self.max_linear_component)
            .min(ratio(ang.amax(), self.max_angular_component))
            .min(ratio(lin.norm(), self.max_linear_norm))
            .min(ratio(ang.norm(), self.max_angular_norm));
        (v * k, k)
    }
}

/// Singular values of a 9×6 matrix below `threshold × the largest` are
/// treated as zero in [`combination_matrix`].
pub const PINV_THRESHOLD: f64 = 1e-10;

/// `C = L*⁺`, the Moore–Penrose pseudo-inverse of `L*` by SVD; an error if
/// `L*` has a singular value below [`PINV_THRESHOLD`] of the largest (the
/// task would then have uncontrolled directions), and its relative smallest
/// singular value otherwise.
pub fn combination_matrix(
    l_desired: &InteractionMatrix,
) -> Result<(SMatrix<f64, 6, 9>, f64), ControlError> {
    if l_desired.iter().any(|v| !v.is_finite()) {
        return Err(ControlError::NonFinite {
            what: "desired interaction matrix",
        });
    }
    let svd = l_desired.svd(true, true);
    let sv = svd.singular_values;
    let (hi, lo) = (sv.max(), sv.min());
    let rel = if hi > 0.0 { lo / hi } else { 0.0 };
    if !(rel > PINV_THRESHOLD) {
        return Err(ControlError::RankDeficientDesired { sigma: rel });
    }
    let c = svd
        .pseudo_inverse(hi * PINV_THRESHOLD)
        .map_err(|_| ControlError::RankDeficientDesired { sigma: rel })?;
    Ok((c, rel))
}

/// The task function `e = C·(s − s*)` (eq. 19).
pub fn task_function(c: &SMatrix<f64, 6, 9>, s: &Features, s_star: &Features) -> Vector6<f64> {
    c * (s - s_star)
}

/// Largest condition number of the law's 6×6 matrix accepted before
/// [`ControlError::SingularLaw`].
pub const MAX_LAW_CONDITION: f64 = 1e10;

/// The law's twist `v = −λ·(C·L)⁻¹·e` with `L` the chosen interaction matrix
/// (eq. 20, 21), before limits; an error if `C·L` is singular.
pub fn twist(
    c: &SMatrix<f64, 6, 9>,
    l_current: &InteractionMatrix,
    l_desired: &InteractionMatrix,
    choice: InteractionChoice,
    lambda: f64,
    e: &Vector6<f64>,
) -> Result<Vector6<f64>, ControlError> {
    let m: Matrix6<f64> = match choice {
        InteractionChoice::Current => c * l_current,
        InteractionChoice::Desired => c * l_desired,
        InteractionChoice::Mean => c * (l_current + l_desired) * 0.5,
    };
    let lu = m.lu();
    let v = lu.solve(e).ok_or(ControlError::SingularLaw {
        condition: f64::INFINITY,
    })?;
    // LU gives no condition number; a cheap bound from the inverse's norm.
    let inv = lu.try_inverse().ok_or(ControlError::SingularLaw {
        condition: f64::INFINITY,
    })?;
    let condition = m.norm() * inv.norm();
    if !(condition <= MAX_LAW_CONDITION) || v.iter().any(|x| !x.is_finite()) {
        return Err(ControlError::SingularLaw { condition });
    }
    Ok(-v * lambda)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adaptive_gain_limits() {
        let g = Gain::Adaptive {
            at_zero: 4.0,
            at_infinity: 0.4,
            slope_at_zero: 30.0,
        };
        assert!((g.value(0.0) - 4.0).abs() < 1e-12);
        assert!((g.value(1e6) - 0.4).abs() < 1e-12);
        let h = 1e-7;
        assert!(((g.value(h) - g.value(0.0)) / h + 30.0).abs() < 1e-4);
        assert!(g.validate().is_ok());
        assert!(Gain::Constant { lambda: 0.0 }.validate().is_err());
        assert!(Gain::Constant { lambda: f64::NAN }.validate().is_err());
        assert!(
            Gain::Adaptive {
                at_zero: 0.1,
                at_infinity: 0.4,
                slope_at_zero: 1.0
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn saturation_keeps_the_direction() {
        let s = Saturation {
            max_linear_component: 0.01,
            max_angular_component: 0.1,
            max_linear_norm: 0.012,
            max_angular_norm: f64::INFINITY,
        };
        let v = Vector6::new(0.02, -0.005, 0.0, 0.05, 0.0, -0.3);
        let (out, k) = s.apply(&v);
        assert!(k < 1.0);
        assert!((out - v * k).norm() < 1e-15);
        assert!(out.fixed_rows::<3>(0).amax() <= 0.01 + 1e-15);
        assert!(out.fixed_rows::<3>(3).amax() <= 0.1 + 1e-15);
        assert!(out.fixed_rows::<3>(0).norm() <= 0.012 + 1e-15);
        let small = Vector6::new(1e-4, 0.0, 0.0, 0.0, 0.0, 1e-3);
        assert_eq!(s.apply(&small).0, small);
        assert!(
            Saturation {
                max_linear_norm: 0.0,
                ..s
            }
            .validate()
            .is_err()
        );
        assert!(
            Saturation {
                max_linear_norm: f64::NAN,
                ..s
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn singular_matrices_are_errors() {
        let zero = InteractionMatrix::zeros();
        assert!(matches!(
            combination_matrix(&zero),
            Err(ControlError::RankDeficientDesired { .. })
        ));
        let c = SMatrix::<f64, 6, 9>::zeros();
        let e = Vector6::repeat(1.0);
        assert!(matches!(
            twist(&c, &zero, &zero, InteractionChoice::Mean, 1.0, &e),
            Err(ControlError::SingularLaw { .. })
        ));
    }

    #[test]
    fn desired_choice_gives_minus_lambda_e() {
        let l = InteractionMatrix::from_fn(|r, c| {
            ((r * 7 + c * 3) % 11) as f64 - 5.0 + if r == c { 10.0 } else { 0.0 }
        });
        let (c, _) = combination_matrix(&l).unwrap();
        let e = Vector6::new(1.0, -2.0, 0.5, 0.0, 0.3, -0.1);
        let v = twist(&c, &l, &l, InteractionChoice::Desired, 0.64, &e).unwrap();
        assert!((v + e * 0.64).norm() < 1e-9);
    }
}
