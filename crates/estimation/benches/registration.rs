//! Cost of a registration: 10 views × 20 contour points (±1 px, 0.1 mm)
//! along a 2 cm sweep through the paper's egg at its desired view, from no
//! prior and from a start 2 mm / 5° and 5 % off.
#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Point2, Translation3, Vector3};
use sonoservo_estimation::{RegistrationOptions, RegistrationView, register};
use sonoservo_geometry::{Egg, Section, pose::pose_from_rpy};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let egg = Egg::paper();
    let deg = |r: f64, p: f64, y: f64| Vector3::new(r, p, y).map(f64::to_radians);
    let b_m_o = pose_from_rpy(
        &Vector3::new(-0.01, -0.01, -0.01),
        &deg(-10.0, -10.0, -10.0),
    )
    .inverse();
    let desired = pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &deg(-20.0, 30.0, -40.0),
    );
    let b_m_s0 = b_m_o * desired.inverse();
    // A fixed pseudo-random ±0.1 mm per coordinate.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2e-4 - 1e-4
    };
    let views: Vec<RegistrationView> = (0..10)
        .map(|k| {
            let b_m_s = b_m_s0 * Translation3::new(0.0, 0.0, 2e-3 * (k as f64 - 4.5));
            let section = Section::new(&egg, &(b_m_s.inverse() * b_m_o)).unwrap();
            let points = section
                .contour(20, None)
                .unwrap()
                .points
                .iter()
                .map(|p| Point2::new(p.point.x + noise(), p.point.y + noise()))
                .collect();
            RegistrationView { b_m_s, points }
        })
        .collect();
    let opts = RegistrationOptions::default();
    c.bench_function("registration, 10 views x 20 points, no prior", |b| {
        b.iter(|| register(black_box(&views), None, &opts).unwrap())
    });
    let start_egg = Egg::new(0.021, 0.0315, 0.02375, 0.0075).unwrap();
    let start_pose = b_m_o * pose_from_rpy(&Vector3::new(0.002, 0.0, 0.0), &deg(5.0, 0.0, 0.0));
    c.bench_function("registration, 10 views x 20 points, from a start", |b| {
        b.iter(|| register(black_box(&views), Some((start_egg, start_pose)), &opts).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
