//! Cost of one on-line estimation call (2 images, ≤ 10 LM iterations).
#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Dyn, U6, Vector3};
use sonoservo_estimation::{
    EstimatorOptions, LinearSolver, LmOptions, OnlineEstimator, View, Workspace, estimate_pose_in,
};
use sonoservo_features::features;
use sonoservo_geometry::{Egg, pose::pose_from_rpy, section_coefficients};
use std::hint::black_box;

fn deg(r: f64, p: f64, y: f64) -> Vector3<f64> {
    Vector3::new(r, p, y).map(f64::to_radians)
}

fn bench(c: &mut Criterion) {
    let egg = Egg::paper();
    let o_m_b = pose_from_rpy(
        &Vector3::new(-0.01, -0.01, -0.01),
        &deg(-10.0, -10.0, -10.0),
    );
    let b_m_o = o_m_b.inverse();
    let desired = pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &deg(-20.0, 30.0, -40.0),
    );
    let d2 = pose_from_rpy(&Vector3::new(0.016, -0.005, -0.004), &deg(10.0, 20.0, 15.0));
    let view = |s_m_o: nalgebra::Isometry3<f64>| {
        let s_m_b = s_m_o * o_m_b;
        View {
            s_m_b,
            features: features(&section_coefficients(&egg, &s_m_o).unwrap()).unwrap(),
        }
    };
    // Two views a control period apart near the task-2 start, and the
    // task-2 initial estimate error: the worst case, all 10 iterations.
    let step = pose_from_rpy(&Vector3::new(0.0004, -0.0001, 0.0), &deg(0.3, 0.5, 0.2));
    let views = [view(d2 * desired), view(step * d2 * desired)];
    let start =
        pose_from_rpy(&Vector3::new(-0.005, -0.005, -0.005), &deg(5.0, 10.0, 20.0)).inverse();
    let opts = EstimatorOptions::default();
    let mut ws = Workspace::new(U6, Dyn(18));
    c.bench_function(
        "pose estimation, 2 images, from the task-2 initial error (10 iterations)",
        |b| {
            b.iter(|| {
                estimate_pose_in(&egg, black_box(&views), black_box(&start), &opts, &mut ws)
                    .unwrap()
            })
        },
    );
    // The same with the QR solver, side by side (the default is the
    // normal equations).
    let qr = EstimatorOptions {
        lm: LmOptions {
            solver: LinearSolver::Qr,
            ..opts.lm
        },
        ..opts
    };
    c.bench_function(
        "pose estimation, 2 images, from the task-2 initial error (10 iterations), QR",
        |b| {
            b.iter(|| {
                estimate_pose_in(&egg, black_box(&views), black_box(&start), &qr, &mut ws).unwrap()
            })
        },
    );
    // Steady state: warm-started at the truth, a new image each call.
    let mut online = OnlineEstimator::new(egg, &b_m_o, opts).unwrap();
    online.update(&views[0].s_m_b, &views[0].features).unwrap();
    let mut k = 0usize;
    c.bench_function("on-line update, 2-image window, warm", |b| {
        b.iter(|| {
            k += 1;
            let v = &views[k % 2];
            online
                .update(black_box(&v.s_m_b), black_box(&v.features))
                .unwrap()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
