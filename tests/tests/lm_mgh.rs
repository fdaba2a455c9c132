//! The LM solver on the Moré–Garbow–Hillstrom problems from their standard
//! starting points, with both damping forms and both linear solvers: each
//! reaches its published minimum (MGH's `f = Σ f_i²`, given there to 6
//! digits).

use nalgebra::DVector;
use sonoservo_estimation::{Damping, LinearSolver, LmOptions, minimize};
use sonoservo_tests::problems::{Minimum, mgh_problems};

fn close(x: &[f64], want: &[f64], rel: f64) -> bool {
    x.iter()
        .zip(want)
        .all(|(a, b)| (a - b).abs() <= rel * b.abs().max(1e-6))
}

/// A zero minimum is reached when Σf² fell by 24 orders of magnitude from
/// the start (Brown badly scaled stops at x₁ = 1e6 − 7.7e-9, 0.06 ulp-scale
/// relative error, Σf² = 5.9e-17 from 1e12).
fn reaches(sumsq: f64, initial: f64, x: &[f64], value: f64, point: &Option<Vec<f64>>) -> bool {
    let value_ok = if value == 0.0 {
        sumsq <= 1e-24 * initial.max(1.0)
    } else {
        ((sumsq - value) / value).abs() <= 1e-5
    };
    // Published points have 4–6 digits.
    value_ok && point.as_ref().is_none_or(|p| close(x, p, 1e-3))
}

#[test]
fn every_mgh_problem_reaches_its_published_minimum() {
    for (damping, solver) in [
        (Damping::Identity, LinearSolver::Qr),
        (Damping::Marquardt, LinearSolver::Qr),
        (Damping::Identity, LinearSolver::NormalEquations),
        (Damping::Marquardt, LinearSolver::NormalEquations),
    ] {
        let opts = LmOptions {
            max_iterations: 2000,
            damping,
            solver,
            ..LmOptions::default()
        };
        for mut p in mgh_problems() {
            let r = minimize(&mut p.problem, DVector::from_vec(p.x0.clone()), &opts)
                .unwrap_or_else(|e| panic!("{}: {e}", p.name));
            let sumsq = 2.0 * r.cost;
            let x = r.x.as_slice();
            let ok = match &p.minimum {
                Minimum::SumOfSquares(v, point) => {
                    reaches(sumsq, 2.0 * r.initial_cost, x, *v, point)
                }
                Minimum::AnyOf(list) => list
                    .iter()
                    .any(|(v, point)| reaches(sumsq, 2.0 * r.initial_cost, x, *v, point)),
            };
            assert!(
                ok,
                "{} ({damping:?}, {solver:?}): sum of squares {sumsq:e} at {x:?}",
                p.name
            );
            // Powell singular's Jacobian is singular at its minimum: the
            // normal equations (cond(J)²) reach the minimum's value but no
            // stopping test within 2000 iterations; the QR does.
            let singular_at_minimum = p.name.starts_with("Powell singular");
            assert!(
                r.termination.converged()
                    != (solver == LinearSolver::NormalEquations && singular_at_minimum),
                "{} ({damping:?}, {solver:?}): {:?}",
                p.name,
                r.termination
            );
            println!(
                "{:<30} {damping:?}: {sumsq:.6e} in {} iterations",
                p.name, r.iterations
            );
        }
    }
}
