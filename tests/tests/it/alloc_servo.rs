//! A control step allocates nothing on the heap once warmed up: 1000 steps
//! of task 2 (on-line estimation, ESM) under a counting global allocator,
//! measurement by a noisy contour into caller-owned buffers included.

use sonoservo_control::ServoOptions;
use sonoservo_estimation::DampingUpdate;
use sonoservo_geometry::{Egg, pose::se3_exp};
use sonoservo_sim::measure::Measurement;
use sonoservo_sim::scenario::Noise;
use sonoservo_tests::o_m_b;

#[test]
fn a_thousand_servo_steps_allocate_nothing() {
    assert_no_allocations(ServoOptions::default());
}

/// The same with the estimator's LM on Moré's trust region, whose μ search
/// works in the solver's workspace too.
#[test]
fn a_thousand_servo_steps_with_the_trust_region_allocate_nothing() {
    let mut opts = ServoOptions::default();
    opts.estimator.lm.update = DampingUpdate::TrustRegion;
    assert_no_allocations(opts);
}

fn assert_no_allocations(opts: ServoOptions) {
    let egg = Egg::paper();
    let b_m_o = o_m_b().inverse();
    let (mut servo, mut b_m_s) = sonoservo_tests::task2_servo(opts);
    let mut exact = Measurement::Exact;
    let mut noisy = Measurement::noisy_contour(20, 1e-6, Noise::Uniform, 7);
    let mut step = |b_m_s: &mut nalgebra::Isometry3<f64>, m: &mut Measurement| {
        let s_m_b = b_m_s.inverse();
        let s = m.measure(&egg, &(s_m_b * b_m_o)).unwrap();
        let out = servo.step(&s, &s_m_b).unwrap();
        *b_m_s *= se3_exp(&(out.twist * 0.04));
        out.e.norm()
    };
    // Warm-up: the estimator's window fills, buffers are made.
    for _ in 0..5 {
        step(&mut b_m_s, &mut exact);
        step(&mut b_m_s, &mut noisy);
    }
    let (acc, allocations) = sonoservo_tests::count_allocations(|| {
        let mut acc = 0.0;
        for k in 0..1000 {
            acc += if k % 2 == 0 {
                step(&mut b_m_s, &mut exact)
            } else {
                step(&mut b_m_s, &mut noisy)
            };
        }
        acc
    });
    assert!(acc.is_finite());
    // The counter does see allocations on this thread.
    assert!(sonoservo_tests::count_allocations(|| Vec::<u8>::with_capacity(8)).1 >= 1);
    assert_eq!(allocations, 0, "heap allocations in 1000 control steps");
}
