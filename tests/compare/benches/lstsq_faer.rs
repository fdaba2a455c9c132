//! Our in-place least squares (the LM's Householder QR,
//! `sonoservo_estimation::solve_linear_in`) against faer's dense QR and
//! nalgebra's, on the tall, six-column systems of the pose estimators
//! (m = 18: the paper's 2-image window; 40: 2 contours of 20 points; 500:
//! 25 contours; 2000). Same matrix, same right-hand side, side by side.
//!
//! `cargo bench -p sonoservo-compare --bench lstsq_faer -- --warm-up-time 1 --measurement-time 2`
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::prelude::*;
use nalgebra::{Dyn, OMatrix, OVector, U6};
use sonoservo_estimation::{Workspace, solve_linear_in};
use std::hint::black_box;

fn system(m: usize) -> (OMatrix<f64, Dyn, U6>, OVector<f64, Dyn>) {
    let a = OMatrix::<f64, Dyn, U6>::from_fn(m, |r, c| {
        ((r * 7 + c * 13) % 11) as f64 - 5.0 + 0.1 * (r as f64 + c as f64).sin()
    });
    let b = OVector::<f64, Dyn>::from_fn(m, |r, _| (r as f64 * 0.37).cos());
    (a, b)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("least squares m x 6");
    for m in [18usize, 40, 500, 2000] {
        let (a, b) = system(m);
        let mut ws = Workspace::new(U6, Dyn(m));
        let ours = *solve_linear_in(&a, &b, &mut ws).unwrap();
        g.bench_with_input(BenchmarkId::new("sonoservo (in place)", m), &m, |bch, _| {
            bch.iter(|| *solve_linear_in(black_box(&a), &b, &mut ws).unwrap())
        });
        let fa = Mat::<f64>::from_fn(m, 6, |r, c| a[(r, c)]);
        let fb = Mat::<f64>::from_fn(m, 1, |r, _| b[r]);
        let theirs = fa.qr().solve_lstsq(&fb);
        let diff = (0..6)
            .map(|k| (theirs[(k, 0)] - ours[k]).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-10 * ours.norm(), "faer and ours differ by {diff}");
        g.bench_with_input(BenchmarkId::new("faer QR", m), &m, |bch, _| {
            bch.iter(|| black_box(&fa).qr().solve_lstsq(&fb))
        });
        g.bench_with_input(BenchmarkId::new("nalgebra QR", m), &m, |bch, _| {
            bch.iter(|| {
                let qr = black_box(&a).clone().qr();
                let mut qtb = b.clone();
                qr.q_tr_mul(&mut qtb);
                let r: nalgebra::Matrix6<f64> = qr.r().fixed_rows::<6>(0).into_owned();
                r.solve_upper_triangular(&qtb.fixed_rows::<6>(0).into_owned())
                    .unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
