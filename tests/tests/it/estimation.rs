//! The pose estimator (eq. 14–18) on exact features.

use nalgebra::{Isometry3, Vector3};
use sonoservo_estimation::{
    Damping, EstimationError, EstimatorOptions, LmOptions, OnlineEstimator, Posedness, View,
    estimate_pose, views_from,
};
use sonoservo_features::{Features, features};
use sonoservo_geometry::{Egg, pose::se3_log, section_coefficients};
use sonoservo_interaction::params_from_pose;
use sonoservo_tests::{desired_pose, o_m_b, o_m_b_initial_estimate, task2_displacement};

fn view(s_m_o: &Isometry3<f64>) -> View {
    let s_m_b = s_m_o * o_m_b();
    View {
        s_m_b,
        features: features(&section_coefficients(&Egg::paper(), s_m_o).unwrap()).unwrap(),
    }
}

fn errors(est: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    let d = est.inverse() * truth;
    (
        (est.translation.vector - truth.translation.vector).norm(),
        d.rotation.angle(),
    )
}

fn batch(damping: Damping) -> EstimatorOptions {
    EstimatorOptions {
        lm: LmOptions {
            max_iterations: 200,
            damping,
            ..LmOptions::default()
        },
        ..EstimatorOptions::default()
    }
}

#[test]
fn two_distinct_views_give_the_true_pose_from_the_task2_estimate() {
    let views = [
        view(&(task2_displacement() * desired_pose())),
        view(&desired_pose()),
    ];
    let truth = o_m_b().inverse();
    for damping in [Damping::Identity, Damping::Marquardt] {
        let est = estimate_pose(
            &Egg::paper(),
            &views,
            &o_m_b_initial_estimate().inverse(),
            &batch(damping),
        )
        .unwrap();
        let (dt, dr) = errors(&est.b_m_o, &truth);
        println!(
            "{damping:?}: {} iterations, {:?}, |dt| = {dt:.2e} m, angle = {dr:.2e} rad, residual {:.2e}",
            est.iterations, est.termination, est.residual_norm
        );
        assert!(dt < 1e-10, "translation error {dt:e} m (1e-8 cm = 1e-10 m)");
        assert!(dr < 1e-8, "rotation error {dr:e} rad");
        assert_eq!(est.posedness, Posedness::WellPosed);
        assert_eq!(est.distinct_views, 2);
        assert!(est.normal_condition.is_finite() && est.covariance.is_some());
        assert!((params_from_pose(&est.b_m_o) - est.x).norm() < 1e-15);
    }
}

#[test]
fn one_image_or_two_identical_images_are_reported_as_ill_posed() {
    let v = view(&(task2_displacement() * desired_pose()));
    let start = o_m_b_initial_estimate().inverse();
    for views in [vec![v], vec![v, v]] {
        let est = estimate_pose(&Egg::paper(), &views, &start, &batch(Damping::Identity)).unwrap();
        assert_eq!(
            est.posedness,
            Posedness::SingleView,
            "{} views",
            views.len()
        );
        assert_eq!(est.distinct_views, 1);
        // What it converged to: report it, the test's point is the flag.
        let (dt, dr) = errors(&est.b_m_o, &o_m_b().inverse());
        println!(
            "{} view(s): residual {:.2e}, pose error {dt:.2e} m / {dr:.2e} rad",
            views.len(),
            est.residual_norm
        );
    }
}

#[test]
fn the_online_estimator_converges_along_a_trajectory() {
    // The probe moves from the task-2 start to the desired pose in 60 steps
    // (along the SE(3) geodesic); the estimate starts from the task-2 error.
    let start = task2_displacement() * desired_pose();
    let xi = se3_log(&(desired_pose() * start.inverse()));
    let mut online = OnlineEstimator::new(
        Egg::paper(),
        &o_m_b_initial_estimate().inverse(),
        EstimatorOptions::default(),
    )
    .unwrap();
    let mut last = None;
    for k in 0..=60 {
        let s_m_o = sonoservo_geometry::pose::se3_exp(&(xi * (k as f64 / 60.0))) * start;
        let v = view(&s_m_o);
        let est = online.update(&v.s_m_b, &v.features).unwrap();
        assert!(est.iterations <= 10);
        last = Some(est);
    }
    let est = last.unwrap();
    let (dt, dr) = errors(&online.estimate(), &o_m_b().inverse());
    assert!(dt < 1e-10 && dr < 1e-8, "{dt:e} m, {dr:e} rad");
    assert_eq!(est.views, 2);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let egg = Egg::paper();
    let v = view(&desired_pose());
    let start = o_m_b_initial_estimate().inverse();
    let opts = EstimatorOptions::default();
    assert!(matches!(
        estimate_pose(&egg, &[], &start, &opts),
        Err(EstimationError::EmptyWindow)
    ));
    let mut nan = v;
    nan.features[3] = f64::NAN;
    assert!(matches!(
        estimate_pose(&egg, &[v, nan], &start, &opts),
        Err(EstimationError::NonFiniteView { index: 1 })
    ));
    let mut online = OnlineEstimator::new(egg, &start, opts).unwrap();
    let before = online.estimate();
    assert!(
        online
            .update(&v.s_m_b, &Features::repeat(f64::INFINITY))
            .is_err()
    );
    assert_eq!(
        online.estimate(),
        before,
        "a failed update keeps the estimate"
    );
    assert!(matches!(
        views_from(&[v.s_m_b, v.s_m_b], &[v.features]),
        Err(EstimationError::WindowMismatch {
            poses: 2,
            features: 1
        })
    ));
    assert!(matches!(
        views_from(&[], &[]),
        Err(EstimationError::EmptyWindow)
    ));
    let mut bad = start;
    bad.translation.vector = Vector3::new(f64::NAN, 0.0, 0.0);
    assert!(estimate_pose(&egg, &[v], &bad, &opts).is_err());
    let zero_window = EstimatorOptions { window: 0, ..opts };
    assert!(matches!(
        OnlineEstimator::new(egg, &start, zero_window),
        Err(EstimationError::InvalidOption { .. })
    ));
    let zero_iter = EstimatorOptions {
        lm: LmOptions {
            max_iterations: 0,
            ..opts.lm
        },
        ..opts
    };
    assert!(matches!(
        estimate_pose(&egg, &[v], &start, &zero_iter),
        Err(EstimationError::InvalidOption { .. })
    ));
}
