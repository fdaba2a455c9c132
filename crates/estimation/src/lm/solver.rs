//! The solver loop: the checks of residuals and Jacobians, linear least
//! squares in place, and `minimize`.

use nalgebra::allocator::Allocator;
use nalgebra::{DefaultAllocator, Dim, OMatrix, OVector};

use super::*;

use crate::EstimationError;

pub(super) fn check_residuals<M: Dim>(r: &OVector<f64, M>) -> Result<(), EstimationError>
where
    DefaultAllocator: Allocator<M>,
{
    if sonoservo_geometry::all_finite(r.as_slice()) {
        return Ok(());
    }
    match r.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(EstimationError::NonFiniteResidual { index }),
        None => Ok(()),
    }
}

pub(super) fn check_jacobian<N: Dim, M: Dim>(j: &OMatrix<f64, M, N>) -> Result<(), EstimationError>
where
    DefaultAllocator: Allocator<M, N>,
{
    // Column-major storage: the first bad entry in column order, searched
    // for only when the branch-free check finds one (indexing each entry
    // was 4 % of an estimation, the search 4 % again).
    if sonoservo_geometry::all_finite(j.as_slice()) {
        return Ok(());
    }
    match j.as_slice().iter().position(|v| !v.is_finite()) {
        Some(k) => Err(EstimationError::NonFiniteJacobian {
            row: k % j.nrows(),
            column: k / j.nrows(),
        }),
        None => Ok(()),
    }
}

/// The linear least-squares solution `x = argmin ‖A·x − b‖` by the
/// solver's own QR (Householder, in place in `ws`, no allocation), e.g.
/// for a Gauss–Newton step outside the LM loop. `A` is `m × n` with
/// `m ≥ n`; an error for mismatched sizes, non-finite entries or a
/// rank-deficient `A`.
///
/// ```
/// use nalgebra::{Dyn, OMatrix, OVector, U2};
/// use sonoservo_estimation::{Workspace, solve_linear_in};
/// // Fit y = a + b·t to three points.
/// let a = OMatrix::<f64, Dyn, U2>::from_row_slice(&[1.0, 0.0, 1.0, 1.0, 1.0, 2.0]);
/// let b = OVector::<f64, Dyn>::from_column_slice(&[1.0, 3.0, 5.0]);
/// let mut ws = Workspace::new(U2, Dyn(3));
/// let x = solve_linear_in(&a, &b, &mut ws)?;
/// assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12);
/// # Ok::<(), sonoservo_estimation::EstimationError>(())
/// ```
pub fn solve_linear_in<'w, N: Dim, M: Dim>(
    a: &OMatrix<f64, M, N>,
    b: &OVector<f64, M>,
    ws: &'w mut Workspace<N, M>,
) -> Result<&'w OVector<f64, N>, EstimationError>
where
    DefaultAllocator: LmDims<N, M>,
{
    let (m, n) = a.shape_generic();
    if !ws.fits(n, m) || b.len() != a.nrows() || a.nrows() < a.ncols() {
        return Err(EstimationError::DimensionMismatch {
            parameters: a.ncols(),
            residuals: b.len(),
        });
    }
    check_jacobian(a)?;
    check_residuals(b)?;
    ws.j.copy_from(a);
    // The LM's step h minimises ‖J·h + r‖: with r = −b, h = x.
    ws.r.copy_from(b);
    ws.r.neg_mut();
    factor(ws);
    let scale = ws.rf.diagonal().amax();
    if !(scale > 0.0) || ws.rf.diagonal().iter().any(|d| d.abs() <= 1e-14 * scale) {
        return Err(EstimationError::SingularSystem);
    }
    ws.d.fill(0.0);
    if !damped_step(ws, 0.0) {
        return Err(EstimationError::SingularSystem);
    }
    Ok(&ws.h)
}

/// Minimises `½‖r(x)‖²` from `x0`, allocating its own buffers.
pub fn minimize<P: LeastSquaresProblem>(
    problem: &mut P,
    x0: OVector<f64, P::N>,
    opts: &LmOptions,
) -> Result<LmReport<P::N>, EstimationError>
where
    DefaultAllocator: LmDims<P::N, P::M>,
{
    let (n, m) = problem.dims();
    let mut ws = Workspace::new(n, m);
    minimize_in(problem, x0, opts, &mut ws)
}

/// Minimises `½‖r(x)‖²` from `x0` in the caller's buffers: no heap
/// allocation for fixed sizes, none after the workspace's for dynamic ones.
pub fn minimize_in<P: LeastSquaresProblem>(
    problem: &mut P,
    x0: OVector<f64, P::N>,
    opts: &LmOptions,
    ws: &mut Workspace<P::N, P::M>,
) -> Result<LmReport<P::N>, EstimationError>
where
    DefaultAllocator: LmDims<P::N, P::M>,
{
    opts.validate()?;
    let (n, m) = problem.dims();
    if !ws.fits(n, m) || x0.len() != n.value() {
        return Err(EstimationError::DimensionMismatch {
            parameters: x0.len(),
            residuals: m.value(),
        });
    }
    if m.value() == 0 || n.value() == 0 {
        return Err(EstimationError::EmptyProblem);
    }
    if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
        return Err(EstimationError::NonFiniteParameter { index: i });
    }
    let mut x = x0;
    problem
        .residuals(&x, &mut ws.r)
        .map_err(|_| EstimationError::UndefinedAtStart)?;
    check_residuals(&ws.r)?;
    problem
        .jacobian(&x, &mut ws.j)
        .map_err(|_| EstimationError::UndefinedAtStart)?;
    check_jacobian(&ws.j)?;
    let (mut nres, mut njac) = (1, 1);
    let mut cost = 0.5 * ws.r.norm_squared();
    let initial_cost = cost;
    let normal = opts.solver == LinearSolver::NormalEquations;
    let prepare = |ws: &mut Workspace<P::N, P::M>| {
        if normal {
            normal_equations(ws)
        } else {
            factor(ws)
        }
    };
    prepare(ws);
    let nn = n.value();
    let col_norm = |ws: &Workspace<P::N, P::M>, c: usize| ws.cn[c];
    for c in 0..nn {
        ws.d[c] = match opts.damping {
            Damping::Identity => 1.0,
            Damping::Marquardt => {
                let v = col_norm(ws, c);
                if v > 0.0 { v } else { 1.0 }
            }
        };
    }
    let mut mu = opts.tau
        * (0..nn)
            .map(|c| (col_norm(ws, c) / ws.d[c]).powi(2))
            .fold(0.0, f64::max);
    if !(mu > 0.0) {
        mu = opts.tau;
    }
    let mut nu: f64 = 2.0;
    let trust_region = opts.update == DampingUpdate::TrustRegion;
    // MINPACK's first radius, 100·‖D·x₀‖ (100 if x₀ = 0), cut to the
    // first step's length; μ starts at 0 (Gauss–Newton if it fits).
    let mut delta = 0.0;
    if trust_region {
        let dx = (0..nn)
            .map(|c| (ws.d[c] * x[c]).powi(2))
            .sum::<f64>()
            .sqrt();
        delta = if dx > 0.0 { 100.0 * dx } else { 100.0 };
        mu = 0.0;
    }
    // ‖D·h‖ of the trust region's step.
    let mut step_norm = 0.0;
    let mut iterations = 0;
    let termination = loop {
        if cost <= opts.absolute_cost {
            break Termination::SmallCost;
        }
        // Gradient test, scale-free: the cosine between r and each column.
        let rnorm = (2.0 * cost).sqrt();
        let cosine = (0..nn)
            .map(|c| {
                let cn = col_norm(ws, c);
                if cn > 0.0 {
                    ws.g[c].abs() / (cn * rnorm)
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max);
        if cosine <= opts.gradient_tolerance {
            break Termination::Gradient;
        }
        if iterations >= opts.max_iterations {
            break Termination::IterationLimit;
        }
        iterations += 1;
        let solved = if trust_region {
            match trust_region_step(ws, delta, mu, normal) {
                Some((m, norm)) => {
                    mu = m;
                    step_norm = norm;
                    true
                }
                None => false,
            }
        } else if normal {
            damped_step_normal(ws, mu)
        } else {
            damped_step(ws, mu)
        };
        if trust_region && !solved {
            break Termination::Stalled;
        }
        if !solved {
            // Normal equations that rounding made indefinite: more damping.
            if normal && mu.is_finite() && nu.is_finite() {
                mu *= nu;
                nu *= 2.0;
                continue;
            }
            break Termination::Stalled;
        }
        // Component by component, so that a large parameter does not hide a
        // small one that is still moving (Nielsen's ‖h‖ ≤ ε(‖x‖ + ε) stops
        // Misra1c from NIST's start 2 after two steps).
        let negligible = (0..nn)
            .all(|c| ws.h[c].abs() <= opts.step_tolerance * (x[c].abs() + opts.step_tolerance));
        if negligible {
            break Termination::Step;
        }
        ws.x_trial.copy_from(&x);
        ws.x_trial += &ws.h;
        nres += 1;
        let trial_ok = problem.residuals(&ws.x_trial, &mut ws.r_trial).is_ok()
            && sonoservo_geometry::all_finite(ws.r_trial.as_slice());
        // Predicted reduction L(0) − L(h) = ½·hᵀ(μD²h − g).
        let predicted = 0.5
            * (0..nn)
                .map(|c| ws.h[c] * (mu * ws.d[c] * ws.d[c] * ws.h[c] - ws.g[c]))
                .sum::<f64>();
        let trial_cost = if trial_ok {
            0.5 * ws.r_trial.norm_squared()
        } else {
            f64::INFINITY
        };
        let actual = cost - trial_cost;
        let rho = if predicted > 0.0 {
            actual / predicted
        } else {
            -1.0
        };
        if trust_region {
            if iterations == 1 {
                delta = delta.min(step_norm);
            }
            let gh = (0..nn).map(|c| ws.g[c] * ws.h[c]).sum::<f64>();
            let trial = trial_ok.then_some(trial_cost);
            (delta, mu) = radius_update(delta, mu, step_norm, cost, trial, predicted, gh);
            if !(delta > 0.0 && delta.is_finite()) {
                break Termination::Stalled;
            }
        }
        let accept = if trust_region { rho >= 1e-4 } else { rho > 0.0 };
        if trial_ok && accept {
            let old = cost;
            std::mem::swap(&mut x, &mut ws.x_trial);
            std::mem::swap(&mut ws.r, &mut ws.r_trial);
            cost = trial_cost;
            njac += 1;
            problem
                .jacobian(&x, &mut ws.j)
                .map_err(|_| EstimationError::UndefinedJacobian)?;
            check_jacobian(&ws.j)?;
            prepare(ws);
            if opts.damping == Damping::Marquardt {
                for c in 0..nn {
                    ws.d[c] = ws.d[c].max(col_norm(ws, c));
                }
            }
            if !trust_region {
                mu *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
            }
            if actual <= opts.cost_tolerance * old && predicted <= opts.cost_tolerance * old {
                break Termination::Cost;
            }
        } else if !trust_region {
            mu *= nu;
            nu *= 2.0;
            if !(mu.is_finite() && nu.is_finite()) {
                break Termination::Stalled;
            }
        }
    };
    // The report's R at x: with the normal equations the Cholesky factor of
    // the JᵀJ they hold (a QR of J cost more than the last two LM
    // iterations' solves), the QR of J when that fails.
    if normal && !gram_factor(ws) {
        factor(ws);
    }
    Ok(LmReport {
        x,
        cost,
        initial_cost,
        iterations,
        residual_evaluations: nres,
        jacobian_evaluations: njac,
        termination,
        damping: mu,
        r_factor: ws.rf.clone(),
    })
}
