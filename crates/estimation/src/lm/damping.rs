//! Moré's trust region (MINPACK's `lmpar`): the μ search and the radius update.

use nalgebra::{DefaultAllocator, Dim};

use super::*;

/// The step `h` of Moré's trust region into `ws.h`: `μ = 0` (Gauss–Newton)
/// if `‖D·h‖ ≤ 1.1·Δ`, else the `μ` with `|‖D·h(μ)‖ − Δ| ≤ 0.1·Δ` by
/// safeguarded Newton steps on `φ(μ) = ‖D·h(μ)‖ − Δ` from `mu` (at most 10
/// solves; MINPACK's `lmpar`). `φ′(μ) = −‖S⁻ᵀ·D²h‖²/‖D·h‖` with `SᵀS =
/// JᵀJ + μD²`, the factor each solve leaves in `ws.w`. Returns the `μ`
/// of `ws.h` and `‖D·h‖`; `None` if no damped system could be solved.
pub(super) fn trust_region_step<N: Dim, M: Dim>(
    ws: &mut Workspace<N, M>,
    delta: f64,
    mu: f64,
    normal: bool,
) -> Option<(f64, f64)>
where
    DefaultAllocator: LmDims<N, M>,
{
    let n = ws.h.len();
    let solve = |ws: &mut Workspace<N, M>, mu: f64| {
        if normal {
            damped_step_normal(ws, mu)
        } else {
            damped_step(ws, mu)
        }
    };
    let scaled_norm = |ws: &Workspace<N, M>| {
        (0..n)
            .map(|i| (ws.d[i] * ws.h[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    // ‖S⁻ᵀ·D²h/‖D·h‖‖²: Sᵀ is lower triangular, stored as Rᵀ (QR, upper
    // triangle of ws.w) or L (normal equations, lower triangle).
    let slope = |ws: &mut Workspace<N, M>, dx: f64| {
        for k in 0..n {
            let mut v = ws.d[k] * ws.d[k] * ws.h[k] / dx;
            for j in 0..k {
                let s = if normal { ws.w[(k, j)] } else { ws.w[(j, k)] };
                v -= s * ws.row[j];
            }
            ws.row[k] = v / ws.w[(k, k)];
        }
        ws.row.norm_squared()
    };
    // The Gauss–Newton step first: inside the region, it is the step; if
    // J has full rank, it gives φ's lower bound for μ.
    let (mut lower, mut fp, mut gauss_newton) = (0.0, f64::INFINITY, None);
    if solve(ws, 0.0) {
        let dx = scaled_norm(ws);
        fp = dx - delta;
        if fp <= 0.1 * delta {
            return Some((0.0, dx));
        }
        let y2 = slope(ws, dx);
        let l = fp / delta / y2;
        if l.is_finite() && l > 0.0 {
            lower = l;
        }
        gauss_newton = Some(dx);
    }
    let gnorm = (0..n)
        .map(|i| (ws.g[i] / ws.d[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let mut upper = gnorm / delta;
    if !(upper > 0.0 && upper.is_finite()) {
        upper = f64::MIN_POSITIVE / delta.min(0.1);
    }
    let mut par = mu.max(lower).min(upper);
    if par == 0.0 {
        par = gauss_newton.map_or(0.0, |dx| gnorm / dx);
    }
    let mut solved = None;
    for iteration in 1..=10 {
        if !(par > 0.0) {
            par = f64::MIN_POSITIVE.max(1e-3 * upper);
        }
        if !solve(ws, par) {
            // Rounding made the normal equations indefinite: more damping.
            lower = lower.max(par);
            par *= 10.0;
            solved = None;
            continue;
        }
        let dx = scaled_norm(ws);
        solved = Some((par, dx));
        let previous = fp;
        fp = dx - delta;
        if fp.abs() <= 0.1 * delta
            || (lower == 0.0 && fp <= previous && previous < 0.0)
            || iteration == 10
        {
            break;
        }
        let correction = fp / delta / slope(ws, dx);
        if fp > 0.0 {
            lower = lower.max(par);
        } else if fp < 0.0 {
            upper = upper.min(par);
        }
        if !correction.is_finite() {
            break;
        }
        par = lower.max(par + correction);
    }
    solved
}

/// MINPACK's update of the trust radius `Δ` and of `μ` after a trial step
/// of scaled length `step_norm`, from the cost before it, the trial's cost
/// (`None` if undefined), the predicted reduction and `gᵀh`. The
/// reductions are taken relative to `‖r‖² = 2·cost`: the actual one is −1
/// for a trial 10× the residual, and `gᵀh` gives the directional
/// derivative for the shrink factor.
pub(super) fn radius_update(
    delta: f64,
    mu: f64,
    step_norm: f64,
    cost: f64,
    trial_cost: Option<f64>,
    predicted: f64,
    gh: f64,
) -> (f64, f64) {
    let far = trial_cost.is_none_or(|t| t >= 100.0 * cost);
    let relative = match trial_cost {
        Some(t) if !far => (cost - t) / cost,
        _ => -1.0,
    };
    let ratio = if predicted > 0.0 {
        relative / (predicted / cost)
    } else {
        0.0
    };
    if ratio <= 0.25 {
        let dirder = gh / (2.0 * cost);
        let mut shrink = if relative >= 0.0 {
            0.5
        } else {
            0.5 * dirder / (dirder + 0.5 * relative)
        };
        if far || !(shrink >= 0.1) {
            shrink = 0.1;
        }
        (shrink * delta.min(step_norm / 0.1), mu / shrink)
    } else if mu == 0.0 || ratio >= 0.75 {
        (step_norm / 0.5, mu * 0.5)
    } else {
        (delta, mu)
    }
}
