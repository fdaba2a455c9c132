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

/// The moments servo's step, model-free (normal update, moments and `L̂`
/// from the polygon into caller-owned buffers, the law), along a traced
/// run: nothing on the heap once warmed up. The sections are traced into
/// a buffer made before, as a tracker's contour would arrive.
#[test]
fn moments_servo_steps_allocate_nothing() {
    use nalgebra::{Point2, Vector6};
    use sonoservo_control::moments::{MomentServo, MomentServoOptions, WeightedPhase};
    use sonoservo_estimation::normals::{NormalEstimator, NormalOptions};
    use sonoservo_geometry::shape::{SectionSample, section_samples, section_samples_from};
    use sonoservo_interaction::moments::MomentInteraction;
    const RAYS: usize = 60;
    let mut rng = sonoservo_tests::Rng::new(3);
    let lesion = sonoservo_tests::shapes::random_harmonic(&mut rng);
    let view =
        sonoservo_tests::shapes::random_cutting_pose(&mut rng, &lesion, RAYS).expect("a view");
    let mut est = NormalEstimator::new(RAYS, NormalOptions::default()).expect("options");
    let mut traced = vec![SectionSample::default(); RAYS];
    let mut points = vec![Point2::origin(); RAYS];
    let centre = section_samples(&lesion, &view, RAYS)
        .expect("the view")
        .centre;
    // Toward a view 1 mm and 1° away, on the invariants, then the
    // weighted moments.
    let near = view * se3_exp(&Vector6::new(0.001, 0.0, 0.0, 0.0, 0.0175, 0.0));
    let desired = MomentInteraction::exact(&lesion, &near, RAYS).expect("the near view");
    let contour: Vec<_> = section_samples(&lesion, &near, RAYS)
        .expect("the near view")
        .samples
        .iter()
        .map(|s| s.point)
        .collect();
    let mut servo = Some(
        MomentServo::with_weights(&desired, &contour, MomentServoOptions::default())
            .expect("servo"),
    );
    let mut b_m_s = view.inverse();
    let mut step =
        |k: usize, b_m_s: &mut nalgebra::Isometry3<f64>, servo: &mut Option<MomentServo>| {
            section_samples_from(&lesion, &b_m_s.inverse(), &centre, &mut traced).expect("in view");
            for (p, s) in points.iter_mut().zip(&traced) {
                *p = s.point;
            }
            let measured = est
                .moment_interaction(b_m_s, &points)
                .expect("one point per ray");
            let twist = match (k < 30, measured) {
                (false, Some(i)) => {
                    let s = servo.as_mut().expect("made before the loop");
                    s.command_moments(Some(&i)).twist
                }
                _ => Vector6::new(
                    0.0,
                    0.0,
                    if k < 15 { 0.0025 } else { -0.0025 },
                    0.0,
                    0.0,
                    0.0,
                ),
            };
            *b_m_s *= se3_exp(&(twist * 0.04));
        };
    for k in 0..40 {
        step(k, &mut b_m_s, &mut servo);
    }
    let ((), allocations) = sonoservo_tests::count_allocations(|| {
        for k in 40..240 {
            step(k, &mut b_m_s, &mut servo);
        }
    });
    assert_eq!(
        allocations, 0,
        "heap allocations in 200 moments servo steps"
    );
    let phase = servo.as_ref().map(MomentServo::phase);
    assert_eq!(phase, Some(WeightedPhase::Weighted), "the weighted law ran");
}
