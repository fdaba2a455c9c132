//! Cost of one step of the model-free moments servo on a 60-point
//! contour: the normal estimator's update, the moments, features and
//! `L̂` from the polygon and the estimated normals, and the law, on the
//! invariants and on the weighted moments.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point2, Vector3, Vector6};
use sonoservo_control::moments::{MomentServo, MomentServoOptions, WeightedPhase};
use sonoservo_estimation::normals::{NormalEstimator, NormalOptions};
use sonoservo_features::moments::Moments;
use sonoservo_geometry::pose::{pose_from_rpy, se3_exp};
use sonoservo_geometry::shape::{HARMONIC_TERMS, Harmonic, section_samples};
use sonoservo_interaction::moments::MomentInteraction;
use std::hint::black_box;

const RAYS: usize = 60;

fn bench(c: &mut Criterion) {
    let mut k = [0.0; HARMONIC_TERMS];
    for (i, v) in k.iter_mut().enumerate() {
        *v = 0.05 * ((i as f64) * 1.3).sin();
    }
    let lesion = Harmonic::new(0.011, k).unwrap();
    let view = pose_from_rpy(
        &Vector3::new(0.002, -0.040, 0.003),
        &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
    );
    // The estimator after the model-free sweep (1.5 mm out and back).
    let mut est = NormalEstimator::new(RAYS, NormalOptions::default()).unwrap();
    let mut b_m_s: Isometry3<f64> = view.inverse();
    let mut contours = Vec::new();
    for step in 0..30 {
        let cut = section_samples(&lesion, &b_m_s.inverse(), RAYS).unwrap();
        let points: Vec<Point2<f64>> = cut.samples.iter().map(|s| s.point).collect();
        est.update(&b_m_s, &points).unwrap();
        contours.push((b_m_s, points));
        let vz = if step < 15 { 0.0025 } else { -0.0025 };
        b_m_s *= se3_exp(&(Vector6::new(0.0, 0.0, vz, 0.0, 0.0, 0.0) * 0.04));
    }
    let (pose, points) = contours.last().cloned().unwrap();
    let i = est.moment_interaction(&pose, &points).unwrap().unwrap();
    let mut servo =
        MomentServo::new(i.features * 1.01, i.matrix, MomentServoOptions::default()).unwrap();
    let m = Moments(i.moments.0.map(|v| v * 1.001));
    let desired = MomentInteraction::with_moment_matrix(&m, &i.moment_matrix).unwrap();
    let mut weighted =
        MomentServo::with_weights(&desired, &points, MomentServoOptions::default()).unwrap();
    // One step: the estimator's section, then the law that `law` runs.
    let mut bench_step = |name: &str, law: &mut dyn FnMut(&MomentInteraction) -> Vector6<f64>| {
        c.bench_function(name, |b| {
            b.iter(|| {
                let i = est
                    .moment_interaction(black_box(&pose), black_box(&points))
                    .unwrap()
                    .unwrap();
                law(&i)
            })
        });
    };
    bench_step(
        "moments servo step, 60 points (normals, features, L^, law)",
        &mut |i| {
            let cmd = servo.command(Some((&i.features, &i.matrix)));
            servo.reset();
            cmd.twist
        },
    );
    // The weighted law once switched (the first command switches).
    weighted.command_moments(Some(&i));
    assert_eq!(weighted.phase(), WeightedPhase::Weighted);
    bench_step(
        "moments servo step, 60 points, weighted moments (normals, moments, L^, law)",
        &mut |i| weighted.command_moments(Some(i)).twist,
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
