//! Cost of the control law and of a whole servo step (estimation + law).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use sonoservo_control::{Desired, Servo, ServoOptions, law};
use sonoservo_features::features;
use sonoservo_geometry::{Egg, pose::pose_from_rpy, section_coefficients};
use sonoservo_interaction::Interaction;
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
    let current = d2 * desired;
    let s_star = features(&section_coefficients(&egg, &desired).unwrap()).unwrap();
    let s = features(&section_coefficients(&egg, &current).unwrap()).unwrap();
    let l_star = Interaction::new(&egg, &desired).unwrap().matrix;
    let l_cur = Interaction::new(&egg, &current).unwrap().matrix;
    c.bench_function("law: C = L*+ (QR), e, ESM twist", |b| {
        b.iter(|| {
            let (cm, _) = law::combination_matrix(black_box(&l_star)).unwrap();
            let e = law::task_function(&cm, &s, &s_star);
            law::twist(
                &cm,
                &l_cur,
                &l_star,
                sonoservo_control::InteractionChoice::Mean,
                0.64,
                &e,
            )
            .unwrap()
        })
    });
    // A servo to the desired view from the estimate `b_m_o0` of bMo.
    let servo_from = |b_m_o0: &nalgebra::Isometry3<f64>, online: bool| {
        let opts = ServoOptions {
            estimate_online: online,
            ..ServoOptions::default()
        };
        let desired = Desired {
            features: s_star,
            b_m_s: b_m_o * desired.inverse(),
        };
        Servo::new(egg, desired, b_m_o0, opts).unwrap()
    };
    for (name, online) in [
        ("servo step, bMo known", false),
        ("servo step, on-line estimation (warm)", true),
    ] {
        let mut servo = servo_from(&b_m_o, online);
        let s_m_b = current * o_m_b;
        servo.step(&s, &s_m_b).unwrap();
        c.bench_function(name, |b| {
            b.iter(|| servo.step(black_box(&s), black_box(&s_m_b)).unwrap())
        });
    }
    // The control side's worst case, measured whole: the estimator has
    // taken one view from the task-2 initial error, the new image makes two
    // (the estimation bench's pair), and the step runs all 10 LM
    // iterations; then L̂, L* and C = L*⁺ again (the estimate moved), the
    // ESM law and the limits. Each timed step starts from a clone made
    // outside the timing.
    let start = pose_from_rpy(&Vector3::new(-0.005, -0.005, -0.005), &deg(5.0, 10.0, 20.0));
    let mut cold = servo_from(&start.inverse(), true);
    let step = pose_from_rpy(&Vector3::new(0.0004, -0.0001, 0.0), &deg(0.3, 0.5, 0.2));
    let next = step * current;
    let s_next = features(&section_coefficients(&egg, &next).unwrap()).unwrap();
    let (s_m_b, s_m_b_next) = (current * o_m_b, next * o_m_b);
    cold.step(&s, &s_m_b).unwrap();
    let probe = cold.clone().step(&s_next, &s_m_b_next).unwrap();
    let iterations = probe.estimate.map(|e| e.iterations);
    assert_eq!(
        iterations,
        Some(10),
        "the measured step must use every iteration"
    );
    c.bench_function(
        "servo step, on-line estimation, 2 views, 10 LM iterations (cold)",
        |b| {
            b.iter_batched(
                || cold.clone(),
                |mut servo| {
                    let out = servo
                        .step(black_box(&s_next), black_box(&s_m_b_next))
                        .unwrap();
                    (servo, out)
                },
                BatchSize::SmallInput,
            )
        },
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
