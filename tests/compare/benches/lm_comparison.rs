//! Our Levenberg–Marquardt against the `levenberg-marquardt` crate (a MINPACK
//! port) on the same problems, side by side in one run: time by criterion,
//! and a table of iterations, evaluations and final cost printed first.
//!
//! `cargo bench -p sonoservo-compare --bench lm_comparison`
//!
//! Both solvers call the same residual and Jacobian code. For the other
//! crate the results are copied into nalgebra 0.34 types, one copy per
//! evaluation: small next to the evaluation itself.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use levenberg_marquardt::{LeastSquaresProblem as TheirProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, OMatrix, U6, Vector6};
use nalgebra034 as na34;
use sonoservo_estimation::{
    Damping, DampingUpdate, LeastSquaresProblem, LinearSolver, LmOptions, Undefined, minimize,
};
use sonoservo_features::{Features, features};
use sonoservo_geometry::{Egg, section_coefficients};
use sonoservo_interaction::{parameter_jacobian, params_from_pose, pose_from_params};
use sonoservo_tests::problems::{AdProblem, mgh_problems};
use sonoservo_tests::{desired_pose, o_m_b, o_m_b_initial_estimate, task2_displacement};

// ---- MGH problems through AD -------------------------------------------------

struct Theirs<'a> {
    p: &'a AdProblem,
    x: na34::DVector<f64>,
}

impl TheirProblem<f64, na34::Dyn, na34::Dyn> for Theirs<'_> {
    type ResidualStorage = na34::storage::Owned<f64, na34::Dyn>;
    type JacobianStorage = na34::storage::Owned<f64, na34::Dyn, na34::Dyn>;
    type ParameterStorage = na34::storage::Owned<f64, na34::Dyn>;
    fn set_params(&mut self, x: &na34::DVector<f64>) {
        self.x.copy_from(x);
    }
    fn params(&self) -> na34::DVector<f64> {
        self.x.clone()
    }
    fn residuals(&self) -> Option<na34::DVector<f64>> {
        let d = self.p.eval_slice(self.x.as_slice());
        Some(na34::DVector::from_iterator(d.len(), d.iter().map(|v| v.v)))
    }
    fn jacobian(&self) -> Option<na34::DMatrix<f64>> {
        let d = self.p.eval_slice(self.x.as_slice());
        Some(na34::DMatrix::from_fn(d.len(), self.p.n, |r, c| d[r].d[c]))
    }
}

// ---- The pose problem (2 views, task-2 start) ------------------------------------

struct Pose {
    egg: Egg,
    views: Vec<(nalgebra::Isometry3<f64>, Features)>,
}

impl Pose {
    fn task2() -> Self {
        let egg = Egg::paper();
        let views = [task2_displacement() * desired_pose(), desired_pose()]
            .iter()
            .map(|s_m_o| {
                (
                    s_m_o * o_m_b(),
                    features(&section_coefficients(&egg, s_m_o).unwrap()).unwrap(),
                )
            })
            .collect();
        Self { egg, views }
    }
    fn res(&self, x: &Vector6<f64>, out: &mut [f64]) -> Option<()> {
        let b_m_o = pose_from_params(x);
        for (k, (s_m_b, f)) in self.views.iter().enumerate() {
            let m = features(&section_coefficients(&self.egg, &(s_m_b * b_m_o)).ok()?).ok()?;
            for i in 0..9 {
                out[9 * k + i] = f[i] - m[i];
            }
        }
        Some(())
    }
    fn jac(&self, x: &Vector6<f64>, mut put: impl FnMut(usize, usize, f64)) -> Option<()> {
        for (k, (s_m_b, _)) in self.views.iter().enumerate() {
            let (_, j) = parameter_jacobian(&self.egg, s_m_b, x, &Default::default()).ok()?;
            for i in 0..9 {
                for c in 0..6 {
                    put(9 * k + i, c, -j[(i, c)]);
                }
            }
        }
        Some(())
    }
}

impl LeastSquaresProblem for Pose {
    type N = U6;
    type M = Dyn;
    fn dims(&self) -> (U6, Dyn) {
        (U6, Dyn(9 * self.views.len()))
    }
    fn residuals(&mut self, x: &Vector6<f64>, r: &mut DVector<f64>) -> Result<(), Undefined> {
        self.res(x, r.as_mut_slice()).ok_or(Undefined)
    }
    fn jacobian(
        &mut self,
        x: &Vector6<f64>,
        j: &mut OMatrix<f64, Dyn, U6>,
    ) -> Result<(), Undefined> {
        self.jac(x, |r, c, v| j[(r, c)] = v).ok_or(Undefined)
    }
}

struct TheirPose<'a> {
    p: &'a Pose,
    x: na34::Vector6<f64>,
}

impl TheirProblem<f64, na34::Dyn, na34::U6> for TheirPose<'_> {
    type ResidualStorage = na34::storage::Owned<f64, na34::Dyn>;
    type JacobianStorage = na34::storage::Owned<f64, na34::Dyn, na34::U6>;
    type ParameterStorage = na34::storage::Owned<f64, na34::U6>;
    fn set_params(&mut self, x: &na34::Vector6<f64>) {
        self.x.copy_from(x);
    }
    fn params(&self) -> na34::Vector6<f64> {
        self.x
    }
    fn residuals(&self) -> Option<na34::DVector<f64>> {
        let x = Vector6::from_column_slice(self.x.as_slice());
        let mut out = na34::DVector::zeros(9 * self.p.views.len());
        self.p.res(&x, out.as_mut_slice())?;
        Some(out)
    }
    fn jacobian(&self) -> Option<na34::OMatrix<f64, na34::Dyn, na34::U6>> {
        let x = Vector6::from_column_slice(self.x.as_slice());
        let mut out = na34::OMatrix::<f64, na34::Dyn, na34::U6>::zeros(9 * self.p.views.len());
        self.p.jac(&x, |r, c, v| out[(r, c)] = v)?;
        Some(out)
    }
}

fn ours_opts() -> LmOptions {
    LmOptions {
        max_iterations: 2000,
        ..LmOptions::default()
    }
}

/// Moré's trust region (MINPACK's damping update) with our QR.
fn trust_opts() -> LmOptions {
    LmOptions {
        update: DampingUpdate::TrustRegion,
        ..ours_opts()
    }
}

fn theirs() -> LevenbergMarquardt<f64> {
    // Tolerances as tight as ours, so both stop at the same accuracy.
    LevenbergMarquardt::new()
        .with_ftol(1e-14)
        .with_xtol(1e-12)
        .with_gtol(1e-12)
        .with_patience(2000)
}

fn table() {
    println!(
        "{:<30} | {:>28} | {:>28}",
        "problem", "ours: cost / evals (r+J)", "levenberg-marquardt: cost / evals"
    );
    for mut p in mgh_problems() {
        let ours = minimize(
            &mut p.problem,
            DVector::from_vec(p.x0.clone()),
            &ours_opts(),
        )
        .unwrap();
        let normal = minimize(
            &mut p.problem,
            DVector::from_vec(p.x0.clone()),
            &LmOptions {
                solver: LinearSolver::NormalEquations,
                ..ours_opts()
            },
        )
        .unwrap();
        let trust = minimize(
            &mut p.problem,
            DVector::from_vec(p.x0.clone()),
            &trust_opts(),
        )
        .unwrap();
        let (_, rep) = theirs().minimize(Theirs {
            p: &p.problem,
            x: na34::DVector::from_vec(p.x0.clone()),
        });
        println!(
            "{:<30} | {:>14.6e} / {:>4}+{:<4} | normal equations {:>14.6e} / {:>4}+{:<4} {:?} | trust region {:>14.6e} / {:>4}+{:<4} {:?} | {:>14.6e} / {:>4} {:?}",
            p.name,
            ours.cost,
            ours.residual_evaluations,
            ours.jacobian_evaluations,
            normal.cost,
            normal.residual_evaluations,
            normal.jacobian_evaluations,
            normal.termination,
            trust.cost,
            trust.residual_evaluations,
            trust.jacobian_evaluations,
            trust.termination,
            rep.objective_function,
            rep.number_of_evaluations,
            rep.termination
        );
    }
    let mut pose = Pose::task2();
    let x0 = params_from_pose(&o_m_b_initial_estimate().inverse());
    for (damping, update) in [
        (Damping::Identity, DampingUpdate::Nielsen),
        (Damping::Marquardt, DampingUpdate::Nielsen),
        (Damping::Marquardt, DampingUpdate::TrustRegion),
    ] {
        let opts = LmOptions {
            damping,
            update,
            ..ours_opts()
        };
        let ours = minimize(&mut pose, x0, &opts).unwrap();
        println!(
            "pose, task 2, 2 views, ours {damping:?} {update:?}: cost {:.3e}, {}+{} evaluations",
            ours.cost, ours.residual_evaluations, ours.jacobian_evaluations
        );
    }
    let (_, rep) = theirs().minimize(TheirPose {
        p: &pose,
        x: na34::Vector6::from_column_slice(x0.as_slice()),
    });
    println!(
        "pose, task 2, 2 views, levenberg-marquardt: cost {:.3e}, {} evaluations {:?}",
        rep.objective_function, rep.number_of_evaluations, rep.termination
    );
}

fn bench(c: &mut Criterion) {
    table();
    let mut group = c.benchmark_group("lm");
    for p in mgh_problems() {
        let x0 = DVector::from_vec(p.x0.clone());
        let mut prob = p.problem;
        group.bench_function(format!("ours/{}", p.name), |b| {
            b.iter(|| minimize(&mut prob, x0.clone(), &ours_opts()).unwrap())
        });
        let normal = LmOptions {
            solver: LinearSolver::NormalEquations,
            ..ours_opts()
        };
        group.bench_function(format!("ours, normal equations/{}", p.name), |b| {
            b.iter(|| minimize(&mut prob, x0.clone(), &normal).unwrap())
        });
        group.bench_function(format!("ours, trust region/{}", p.name), |b| {
            b.iter(|| minimize(&mut prob, x0.clone(), &trust_opts()).unwrap())
        });
        let x34 = na34::DVector::from_vec(p.x0.clone());
        group.bench_function(format!("levenberg-marquardt/{}", p.name), |b| {
            b.iter(|| {
                theirs().minimize(Theirs {
                    p: &prob,
                    x: x34.clone(),
                })
            })
        });
    }
    let mut pose = Pose::task2();
    let x0 = params_from_pose(&o_m_b_initial_estimate().inverse());
    let id = LmOptions {
        damping: Damping::Identity,
        ..ours_opts()
    };
    group.bench_function("ours/pose task 2 (Identity)", |b| {
        b.iter(|| minimize(&mut pose, x0, &id).unwrap())
    });
    group.bench_function("ours/pose task 2 (Marquardt)", |b| {
        b.iter(|| minimize(&mut pose, x0, &ours_opts()).unwrap())
    });
    let id_normal = LmOptions {
        solver: LinearSolver::NormalEquations,
        ..id
    };
    group.bench_function("ours/pose task 2 (Identity, normal equations)", |b| {
        b.iter(|| minimize(&mut pose, x0, &id_normal).unwrap())
    });
    group.bench_function("ours/pose task 2 (Marquardt, trust region)", |b| {
        b.iter(|| minimize(&mut pose, x0, &trust_opts()).unwrap())
    });
    let x34 = na34::Vector6::from_column_slice(x0.as_slice());
    group.bench_function("levenberg-marquardt/pose task 2", |b| {
        b.iter(|| theirs().minimize(TheirPose { p: &pose, x: x34 }))
    });
    group.finish();
    let _ = DMatrix::<f64>::zeros(0, 0);
}

criterion_group!(benches, bench);
criterion_main!(benches);
