//! Cost of the exact contour and of the fits, against the number of points.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use sonoservo_features::{GradientOneOptions, algebraic_fit, gradient_one_fit_ordered};
use sonoservo_geometry::{ContourPoint, Egg, Section, pose::pose_from_rpy};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let egg = Egg::paper();
    let s_m_o = pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
    );
    let section = Section::new(&egg, &s_m_o).unwrap();
    let mut g = c.benchmark_group("contour and fit");
    for rays in [20usize, 45, 90, 180, 360] {
        let mut buf = vec![ContourPoint::default(); rays];
        g.bench_with_input(BenchmarkId::new("exact contour", rays), &rays, |b, _| {
            b.iter(|| section.contour_into(None, black_box(&mut buf)).unwrap())
        });
        let pts: Vec<_> = section.contour(rays, None).unwrap().positions();
        let opts = GradientOneOptions::default();
        g.bench_with_input(BenchmarkId::new("gradient-one fit", rays), &rays, |b, _| {
            b.iter(|| gradient_one_fit_ordered(black_box(&pts), &opts).unwrap())
        });
        g.bench_with_input(BenchmarkId::new("algebraic fit", rays), &rays, |b, _| {
            b.iter(|| algebraic_fit(black_box(&pts)).unwrap())
        });
    }
    g.finish();
    c.bench_function("section (depth, interior point)", |b| {
        b.iter(|| Section::new(&egg, black_box(&s_m_o)).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
