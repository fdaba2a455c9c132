//! The LM solver on the Moré–Garbow–Hillstrom problems from their standard
//! starting points, with both damping forms, both linear solvers and both
//! damping updates: each reaches its published minimum (MGH's
//! `f = Σ f_i²`, given there to 6 digits).

use nalgebra::DVector;
use sonoservo_estimation::{Damping, DampingUpdate, LinearSolver, LmOptions, minimize};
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
    let combinations = [
        (Damping::Identity, LinearSolver::Qr),
        (Damping::Marquardt, LinearSolver::Qr),
        (Damping::Identity, LinearSolver::NormalEquations),
        (Damping::Marquardt, LinearSolver::NormalEquations),
    ];
    let updates = [DampingUpdate::Nielsen, DampingUpdate::TrustRegion];
    for (update, (damping, solver)) in updates
        .iter()
        .flat_map(|u| combinations.iter().map(move |c| (*u, *c)))
    {
        let opts = LmOptions {
            max_iterations: 2000,
            damping,
            solver,
            update,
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
            // Powell singular's Jacobian is singular at its minimum: the
            // normal equations (cond(J)²) reach the minimum's value but not
            // a stopping test, in 2000 iterations with Nielsen's rule
            // (its point too) or by stalling in the trust region (x about
            // 5e-9 from 0); the QR does both.
            let singular_at_minimum = p.name.starts_with("Powell singular");
            let normal_on_singular = solver == LinearSolver::NormalEquations && singular_at_minimum;
            let value_reached = sumsq <= 1e-24 * 2.0 * r.initial_cost;
            assert!(
                ok || (normal_on_singular && update == DampingUpdate::TrustRegion && value_reached),
                "{} ({damping:?}, {solver:?}, {update:?}): sum of squares {sumsq:e} at {x:?}",
                p.name
            );
            assert!(
                r.termination.converged() != normal_on_singular,
                "{} ({damping:?}, {solver:?}, {update:?}): {:?}",
                p.name,
                r.termination
            );
            println!(
                "{:<30} {damping:?} {solver:?} {update:?}: {sumsq:.6e} in {} iterations, {} evaluations, {:?}",
                p.name, r.iterations, r.residual_evaluations, r.termination
            );
        }
    }
}

/// Moré's trust region follows Powell's badly scaled valley as MINPACK
/// does (19 evaluations in the `levenberg-marquardt` crate); Nielsen's rule
/// needs 74.
#[test]
fn the_trust_region_crosses_powells_badly_scaled_valley_quickly() {
    let mut p = mgh_problems()
        .into_iter()
        .find(|p| p.name.starts_with("Powell badly scaled"))
        .expect("in the set");
    let mut evaluations = |update| {
        let opts = LmOptions {
            update,
            ..LmOptions::default()
        };
        let r = minimize(&mut p.problem, DVector::from_vec(p.x0.clone()), &opts).unwrap();
        assert!(
            r.termination.converged() && 2.0 * r.cost < 1e-25,
            "{update:?}: {r:?}"
        );
        r.residual_evaluations
    };
    let (nielsen, trust) = (
        evaluations(DampingUpdate::Nielsen),
        evaluations(DampingUpdate::TrustRegion),
    );
    assert!(
        trust <= 20 && nielsen > 3 * trust,
        "{nielsen} against {trust}"
    );
}
