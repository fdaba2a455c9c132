//! The Jacobian against central finite differences.

use nalgebra::{DefaultAllocator, Dim, OVector};

use super::*;

/// The worst disagreement between a problem's Jacobian and central
/// differences of its residuals.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JacobianCheck {
    /// Largest `|J − J_fd|` over the entries.
    pub max_abs_error: f64,
    /// Largest column error relative to the column's norm.
    pub max_column_error: f64,
    /// The row and column of the largest absolute error.
    pub worst: (usize, usize),
}

/// Compares `problem`'s Jacobian at `x` with central differences of step
/// `h·max(1, |x_j|)` per parameter: a check for users' hand-written Jacobians.
pub fn check_jacobian_fd<P: LeastSquaresProblem>(
    problem: &mut P,
    x: &OVector<f64, P::N>,
    h: f64,
) -> Result<JacobianCheck, EstimationError>
where
    DefaultAllocator: LmDims<P::N, P::M>,
{
    if !(h.is_finite() && h > 0.0) {
        return Err(EstimationError::InvalidOption {
            name: "h",
            value: h,
            reason: "must be finite and positive",
        });
    }
    let (n, m) = problem.dims();
    let mut ws = Workspace::new(n, m);
    problem
        .jacobian(x, &mut ws.j)
        .map_err(|_| EstimationError::UndefinedAtStart)?;
    check_jacobian(&ws.j)?;
    let mut out = JacobianCheck {
        max_abs_error: 0.0,
        max_column_error: 0.0,
        worst: (0, 0),
    };
    for c in 0..n.value() {
        let step = h * x[c].abs().max(1.0);
        ws.x_trial.copy_from(x);
        ws.x_trial[c] += step;
        problem
            .residuals(&ws.x_trial, &mut ws.r)
            .map_err(|_| EstimationError::UndefinedAtStart)?;
        ws.x_trial[c] = x[c] - step;
        problem
            .residuals(&ws.x_trial, &mut ws.r_trial)
            .map_err(|_| EstimationError::UndefinedAtStart)?;
        let (mut err2, mut norm2) = (0.0, 0.0);
        for r in 0..m.value() {
            let fd = (ws.r[r] - ws.r_trial[r]) / (2.0 * step);
            let e = (ws.j[(r, c)] - fd).abs();
            err2 += e * e;
            norm2 += ws.j[(r, c)].powi(2).max(fd * fd);
            if e > out.max_abs_error {
                out.max_abs_error = e;
                out.worst = (r, c);
            }
        }
        if norm2 > 0.0 {
            out.max_column_error = out.max_column_error.max((err2 / norm2).sqrt());
        }
    }
    Ok(out)
}
