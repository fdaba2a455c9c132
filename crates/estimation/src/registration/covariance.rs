//! The parameters' covariance at the registration's solution.
//!
//! The classical `C₀ = σ²·(JᵀJ)⁻¹` takes the points' errors as
//! independent. The points of one frame are not: its speckle moves
//! neighbouring edges together, and on B-mode sweeps `C₀`'s σ of the
//! rotation is about 1.4 times too small (`docs/registration.md`). With
//! `lags > 0`, `C₀` is widened by the factor `max(1, tr(C₀⁻¹·S)/10)`,
//! `S` Newey and West's (1987) covariance: the sandwich
//! `(JᵀJ)⁻¹·M·(JᵀJ)⁻¹`, `M` summing `s_i·s_jᵀ` (`s_i = r_i·∇r_i`) over
//! the pairs of points of one view at most `lags` apart along its contour
//! (the points in ray order, the contour closed), weighted `1 − k/(lags +
//! 1)` (Bartlett's, which keeps `M` positive semi-definite). Points of
//! different views count as independent: their frames see other speckle.
//! The factor never narrows `C₀`, and keeps its shape.

use nalgebra::{Const, Dyn, OMatrix, OVector, SMatrix, SVector};

/// The covariance of the parameters `x` from the residuals `r` and the
/// Jacobian `j` at the solution, `owner[i]` the view of point `i` (the
/// views' points contiguous, each in ray order); infinite where `JᵀJ` is
/// singular.
pub(super) fn covariance_x(
    j: &OMatrix<f64, Dyn, Const<10>>,
    r: &OVector<f64, Dyn>,
    owner: &[usize],
    lags: usize,
) -> SMatrix<f64, 10, 10> {
    let n = r.len();
    let dof = (n as f64 - 10.0).max(1.0);
    let Some(inv) = j.tr_mul(j).try_inverse() else {
        return SMatrix::repeat(f64::INFINITY);
    };
    let classical = inv * (r.norm_squared() / dof);
    if lags == 0 {
        return classical;
    }
    let s: Vec<SVector<f64, 10>> = (0..n).map(|i| j.row(i).transpose() * r[i]).collect();
    let mut meat = SMatrix::<f64, 10, 10>::zeros();
    let mut start = 0;
    while start < n {
        let end = start
            + owner[start..]
                .iter()
                .take_while(|&&v| v == owner[start])
                .count();
        let m = end - start;
        // Each pair once around the closed contour.
        let reach = lags.min(m.saturating_sub(1) / 2);
        for i in 0..m {
            let si = &s[start + i];
            meat += si * si.transpose();
            for k in 1..=reach {
                let w = 1.0 - k as f64 / (lags + 1) as f64;
                let c = si * s[start + (i + k) % m].transpose();
                meat += (c + c.transpose()) * w;
            }
        }
        start = end;
    }
    let sandwich = inv * meat * inv * (n as f64 / dof);
    // The sandwich's variance over the classical one, averaged over the
    // parameters (tr(C₀⁻¹·S)/10): with 20 to 40 points a view, the
    // sandwich itself is too noisy to stand alone (on ±1 px contours it
    // fell below the errors more often than the classical one).
    let widening = (j.tr_mul(j) * sandwich).trace() * dof / r.norm_squared() / 10.0;
    classical * widening.max(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A line fit `y = p₀ + p₁·x` with an offset per view: errors
    /// correlated along each view widen the covariance; independent ones
    /// leave it about the classical one.
    #[test]
    fn correlated_errors_widen_the_sandwich_and_independent_ones_do_not() {
        let mut rng = crate::test_rng::Lcg::new(99);
        let mut uniform = move || rng.uniform() - 0.5;
        let (views, per) = (10, 40);
        let n = views * per;
        let mut j = OMatrix::<f64, Dyn, Const<10>>::zeros(n);
        let owner: Vec<usize> = (0..n).map(|i| i / per).collect();
        for i in 0..n {
            let x = (i % per) as f64 / per as f64;
            j[(i, 0)] = 1.0;
            j[(i, 1)] = x;
            // The other eight parameters are the views' own offsets, so
            // that JᵀJ is regular.
            if i / per < 8 {
                j[(i, 2 + i / per)] = 1.0;
            }
        }
        // Independent errors, and a moving average of 9 of them.
        let white: Vec<f64> = (0..n).map(|_| uniform()).collect();
        let smooth: Vec<f64> = (0..n)
            .map(|i| {
                let (v, k) = (i / per, i % per);
                (0..9)
                    .map(|d| white[v * per + (k + per + d - 4) % per])
                    .sum::<f64>()
                    / 3.0
            })
            .collect();
        // Residuals: the errors less their least-squares fit.
        let resid = |e: &[f64]| {
            let e = OVector::<f64, Dyn>::from_column_slice(e);
            let p = (j.tr_mul(&j)).try_inverse().unwrap() * j.tr_mul(&e);
            e - &j * p
        };
        let ratio = |e: &[f64], lags: usize| {
            let r = resid(e);
            covariance_x(&j, &r, &owner, lags)[(1, 1)] / covariance_x(&j, &r, &owner, 0)[(1, 1)]
        };
        let (w, c) = (ratio(&white, 8), ratio(&smooth, 8));
        assert!((1.0..1.4).contains(&w), "independent: {w}");
        assert!(c > 3.0, "correlated over 9 points: {c}");
        let singular = OMatrix::<f64, Dyn, Const<10>>::zeros(n);
        assert!(covariance_x(&singular, &resid(&white), &owner, 3)[(0, 0)].is_infinite());
    }
}
