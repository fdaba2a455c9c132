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
///
/// The default is [`Saturation::PROBE_ON_TISSUE`]: 2 cm/s and 20°/s in
/// norm. [`Saturation::UNLIMITED`] is the paper's setting, an explicit
/// opt-out.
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
    /// [`Saturation::PROBE_ON_TISSUE`].
    fn default() -> Self {
        Self::PROBE_ON_TISSUE
    }
}

impl Saturation {
    /// The recommended limits for a probe held on a patient: ‖v‖ ≤ 2 cm/s
    /// and ‖ω‖ ≤ 20°/s. Hand-held scanning moves a probe at about 1 cm/s;
    /// twice that leaves the servo room to correct while a lost contact or
    /// a wrong estimate can move the probe at most 0.8 mm and 0.8° in one
    /// 40 ms period. The paper's tasks peak at 1.2 cm/s (ESM) when
    /// they converge.
    pub const PROBE_ON_TISSUE: Self = Self {
        max_linear_component: f64::INFINITY,
        max_angular_component: f64::INFINITY,
        max_linear_norm: 0.02,
        max_angular_norm: 20.0 * std::f64::consts::PI / 180.0,
    };

    /// No limits (∞): the paper's laws unmodified. An explicit opt-out.
    pub const UNLIMITED: Self = Self {
        max_linear_component: f64::INFINITY,
        max_angular_component: f64::INFINITY,
        max_linear_norm: f64::INFINITY,
        max_angular_norm: f64::INFINITY,
    };

    /// Whether any limit is finite.
    pub fn is_limited(&self) -> bool {
        [
            self.max_linear_component,
            self.max_angular_component,
            self.max_linear_norm,
            self.max_angular_norm,
        ]
        .iter()
        .any(|v| v.is_finite())
    }

    /// Whether `v` is within every limit, with a relative slack of `rel`
    /// for rounding (`1e-12` is plenty for a twist this type scaled).
    pub fn admits(&self, v: &Vector6<f64>, rel: f64) -> bool {
        let (lin, ang) = (v.fixed_rows::<3>(0), v.fixed_rows::<3>(3));
        self.admits_peaks([lin.amax(), ang.amax(), lin.norm(), ang.norm()], rel)
    }

    /// Whether twists whose largest translational and rotational
    /// components and norms are `[linear component, angular component,
    /// linear norm, angular norm]` are all within the limits (each limit
    /// bounds one of them, so peaks over many twists decide for all).
    pub fn admits_peaks(&self, peaks: [f64; 4], rel: f64) -> bool {
        let limits = [
            self.max_linear_component,
            self.max_angular_component,
            self.max_linear_norm,
            self.max_angular_norm,
        ];
        peaks
            .iter()
            .zip(limits)
            .all(|(value, limit)| *value <= limit * (1.0 + rel))
    }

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

/// A bound on the twist's change from one period to the next: the
/// commanded twist moves from the previous one by at most
/// `max_linear·period` (m/s) and `max_angular·period` (rad/s), both parts
/// scaled by one factor so the change keeps its direction.
///
/// Applied after the velocity limits, it keeps the twist within them (the
/// result lies between two twists that are). Stops are exempt: a servo that
/// stops commands zero at once.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelerationLimit {
    /// Largest ‖dv/dt‖, m/s².
    pub max_linear: f64,
    /// Largest ‖dω/dt‖, rad/s².
    pub max_angular: f64,
    /// The control period the twist is held for, s.
    pub period: f64,
}

impl AccelerationLimit {
    /// The recommended bound: 0.1 m/s² and 100°/s², so that
    /// [`Saturation::PROBE_ON_TISSUE`]'s speeds are reached from rest in
    /// 0.2 s (5 periods at 25 frames a second), never in one jump.
    pub const PROBE_ON_TISSUE: Self = Self {
        max_linear: 0.1,
        max_angular: 100.0 * std::f64::consts::PI / 180.0,
        period: 0.04,
    };

    /// Checks that the bounds and the period are positive (∞ allowed for
    /// the bounds).
    pub fn validate(&self) -> Result<(), ControlError> {
        for (name, v) in [
            ("max_linear_acceleration", self.max_linear),
            ("max_angular_acceleration", self.max_angular),
        ] {
            if !(v > 0.0) {
                return Err(ControlError::InvalidOption {
                    name,
                    value: v,
                    reason: "must be positive (inf for no limit)",
                });
            }
        }
        if !(self.period.is_finite() && self.period > 0.0) {
            return Err(ControlError::InvalidOption {
                name: "acceleration period",
                value: self.period,
                reason: "must be finite and positive",
            });
        }
        Ok(())
    }

    /// `v` moved toward `previous` until the change meets the bound, and
    /// the factor applied to the change (1 = none).
    pub fn apply(&self, previous: &Vector6<f64>, v: &Vector6<f64>) -> (Vector6<f64>, f64) {
        let d = v - previous;
        let ratio = |value: f64, limit: f64| if value > limit { limit / value } else { 1.0 };
        let k = ratio(d.fixed_rows::<3>(0).norm(), self.max_linear * self.period).min(ratio(
            d.fixed_rows::<3>(3).norm(),
            self.max_angular * self.period,
        ));
        (previous + d * k, k)
    }
}

/// `L*` is rank-deficient for [`combination_matrix`] when its relative
/// smallest singular value may be below this.
pub const PINV_THRESHOLD: f64 = 1e-10;

/// `C = L*⁺`, the Moore–Penrose pseudo-inverse of `L*`, and a lower bound
/// on `L*`'s relative smallest singular value `σ_min/σ_max`, at most 6×
/// below it; an error if that bound is below [`PINV_THRESHOLD`] (the task
/// would then have uncontrolled directions).
///
/// For a full-rank 9×6 `L* = Q·R` (thin Householder QR), `L*⁺ = R⁻¹·Qᵀ`:
/// the same matrix as from an SVD, for a twentieth of its instructions
/// (the SVD was about 4 µs a step, and the on-line estimate moves every
/// step). The bound is `1/(‖L*‖_F·‖L*⁺‖_F)`: with `L*`'s singular values
/// `σ₁ ≥ … ≥ σ₆`, `κ = σ₁/σ₆ ≤ ‖L*‖_F·‖L*⁺‖_F ≤ 6·κ`.
/// `Interaction::conditioning` gives the singular values exactly.
///
/// ```
/// use sonoservo_control::law::combination_matrix;
/// use sonoservo_interaction::Interaction;
/// use sonoservo_geometry::{Egg, pose::pose_from_rpy};
/// use nalgebra::Vector3;
/// let s_m_o = pose_from_rpy(&Vector3::new(-0.010, -0.040, 0.003),
///     &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians));
/// let l = Interaction::new(&Egg::paper(), &s_m_o)?.matrix;
/// let (c, rel) = combination_matrix(&l)?;
/// assert!((c * l - nalgebra::Matrix6::identity()).amax() < 1e-9);
/// let sv = l.singular_values();
/// let exact = sv.min() / sv.max();
/// assert!(rel <= exact * (1.0 + 1e-12) && rel >= exact / 6.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn combination_matrix(
    l_desired: &InteractionMatrix,
) -> Result<(SMatrix<f64, 6, 9>, f64), ControlError> {
    if !sonoservo_geometry::all_finite(l_desired.as_slice()) {
        return Err(ControlError::NonFinite {
            what: "desired interaction matrix",
        });
    }
    let (q, r) = thin_qr(l_desired);
    let scale = r.diagonal().amax();
    // A (numerically) zero pivot: R⁻¹ would not exist or not be finite.
    if !(scale > 0.0) || r.diagonal().iter().any(|d| d.abs() <= 1e-300 * scale) {
        return Err(ControlError::RankDeficientDesired { sigma: 0.0 });
    }
    // C = R⁻¹·Qᵀ, column by column: R·C_c = (row c of Q)ᵀ.
    let mut c = q.transpose();
    for x in c.as_mut_slice().chunks_exact_mut(6) {
        for k in (0..6).rev() {
            let mut v = x[k];
            for j in k + 1..6 {
                v -= r[(k, j)] * x[j];
            }
            x[k] = v / r[(k, k)];
        }
    }
    let kappa = l_desired.norm() * c.norm();
    let rel = if kappa.is_finite() { 1.0 / kappa } else { 0.0 };
    if !(rel > PINV_THRESHOLD) {
        return Err(ControlError::RankDeficientDesired { sigma: rel });
    }
    Ok((c, rel))
}

/// Householder QR of a 9×6 matrix: the thin `Q` (9×6, orthonormal
/// columns) and `R` (6×6, upper triangular), `L = Q·R`. The columns as
/// fixed arrays, so the loops' bounds are known and unchecked.
fn thin_qr(l: &InteractionMatrix) -> (InteractionMatrix, Matrix6<f64>) {
    const M: usize = 9;
    let mut a: [[f64; M]; 6] = std::array::from_fn(|c| std::array::from_fn(|i| l[(i, c)]));
    let mut v = [[0.0f64; M]; 6];
    let mut beta = [0.0f64; 6];
    let mut r = Matrix6::zeros();
    for k in 0..6 {
        let mut ss = 0.0;
        for x in &a[k][k..] {
            ss += x * x;
        }
        let norm = ss.sqrt();
        let akk = a[k][k];
        let alpha = if akk > 0.0 { -norm } else { norm };
        // ‖v‖² = 2·norm·(norm + |a_kk|) for v = x − α·e_k.
        let vnorm2 = 2.0 * norm * (norm + akk.abs());
        if vnorm2 > 0.0 && vnorm2.is_finite() {
            v[k][k..].copy_from_slice(&a[k][k..]);
            v[k][k] -= alpha;
            beta[k] = 2.0 / vnorm2;
            for col in a.iter_mut().skip(k + 1) {
                reflect(col, &v[k], beta[k], k);
            }
            r[(k, k)] = alpha;
        } else {
            r[(k, k)] = akk;
        }
        for j in k + 1..6 {
            r[(k, j)] = a[j][k];
        }
    }
    // Q = H₁·…·H₆·[I; 0].
    let mut q: [[f64; M]; 6] = std::array::from_fn(|c| std::array::from_fn(|i| f64::from(i == c)));
    for k in (0..6).rev() {
        if beta[k] == 0.0 {
            continue;
        }
        for col in q.iter_mut() {
            reflect(col, &v[k], beta[k], k);
        }
    }
    (InteractionMatrix::from_fn(|i, c| q[c][i]), r)
}

/// `x ← (I − β·v·vᵀ)·x` on the entries `k..` (where `v` lives).
#[inline(always)]
fn reflect(x: &mut [f64; 9], v: &[f64; 9], beta: f64, k: usize) {
    let mut d = 0.0;
    for i in k..9 {
        d += v[i] * x[i];
    }
    let f = beta * d;
    for i in k..9 {
        x[i] -= f * v[i];
    }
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

    /// `L = U·diag(σ)·Vᵀ` with chosen singular values: the QR's `C` is the
    /// SVD's pseudo-inverse, the bound is within [σ_min/σ_max / 6, σ_min/σ_max],
    /// and a relative σ_min of 1e-12 is refused, 1e-8 is not.
    #[test]
    fn the_qr_pseudo_inverse_and_its_bound() {
        let u = InteractionMatrix::from_fn(|r, c| {
            ((r * 5 + c * 7) % 13) as f64 - 6.0 + (r == c) as u8 as f64 * 9.0
        })
        .qr()
        .q();
        let v = nalgebra::Matrix6::from_fn(|r, c| {
            ((r * 3 + c * 11) % 7) as f64 - 3.0 + (r == c) as u8 as f64 * 8.0
        })
        .qr()
        .q();
        let with = |smallest: f64| {
            let s = Vector6::new(50.0, 40.0, 20.0, 10.0, 2.0, 50.0 * smallest);
            u * nalgebra::Matrix6::from_diagonal(&s) * v.transpose()
        };
        for smallest in [0.03, 1e-4, 1e-8] {
            let l = with(smallest);
            let (c, rel) = combination_matrix(&l).unwrap();
            let svd = l.svd(true, true).pseudo_inverse(0.0).unwrap();
            // Both are backward stable: they agree to a few ε·κ, κ =
            // 1/smallest (measured: 2e-17·κ to 8e-17·κ).
            let diff = (c - svd).norm() / svd.norm();
            assert!(diff <= 1e-15 / smallest, "{smallest}: {diff:e}");
            assert!(
                rel <= smallest * (1.0 + 1e-6) && rel >= smallest / 6.0,
                "{smallest}: {rel}"
            );
        }
        assert!(matches!(
            combination_matrix(&with(1e-12)),
            Err(ControlError::RankDeficientDesired { .. })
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
