//! The control step from a B-mode frame allocates nothing once warmed up:
//! contour tracking in a caller-owned frame, the contour estimator (window
//! of 10 keyframes and Huber weights, as `scenarios/task2-bmode.toml`) and the law, 1000
//! steps under a counting global allocator. An exploration runs through
//! the first 80 steps, so that its end and the pinning of its views in the
//! window fall within the counted steps.

use nalgebra::{Isometry3, Point2};
use sonoservo_control::{Exploration, Residuals, ServoOptions, TaskFeatures};
use sonoservo_estimation::{Damping, KeyframeSpacing, Linearised};
use sonoservo_features::image::{ExtractOptions, GrayImage, extract_contour, track_contour};
use sonoservo_geometry::{Egg, Section};
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_tests::{desired_pose, o_m_b};

#[test]
fn a_thousand_steps_from_frames_allocate_nothing() {
    assert_frames_allocate_nothing(None);
}

/// The same with the estimator's older views as their quadratic, as the
/// recommended configuration has them after an exploration.
#[test]
fn a_thousand_steps_from_frames_with_a_linearised_window_allocate_nothing() {
    assert_frames_allocate_nothing(Some(Linearised::default()));
}

fn assert_frames_allocate_nothing(linearised: Option<Linearised>) {
    let egg = Egg::paper();
    let b_m_o = o_m_b().inverse();
    let mut opts = ServoOptions {
        residuals: Residuals::Contour,
        task_features: TaskFeatures::Predicted,
        contour_points: 20,
        // The test's poses are fixed: the exploration's twists are not
        // applied, only its code runs.
        exploration: Some(Exploration {
            duration: 3.2,
            ..Exploration::IMAGES
        }),
        ..ServoOptions::default()
    };
    opts.estimator.window = 10;
    opts.estimator.keyframes = Some(KeyframeSpacing {
        translation: 1e-3,
        rotation: 1f64.to_radians(),
    });
    opts.estimator.lm.damping = Damping::Marquardt;
    opts.estimator.huber = Some(5e-5);
    opts.estimator.linearised = linearised;
    // The estimator's restarts too: 40 rounds of six solves in the 1000
    // steps, in the same workspace (from 2 views, so that the four frames'
    // window surely holds enough).
    opts.estimator.multi_start = Some(sonoservo_estimation::MultiStart {
        min_views: 2,
        ..Default::default()
    });
    let (mut servo, start) = sonoservo_tests::task2_servo(opts);
    let b_m_s_star = b_m_o * desired_pose().inverse();
    // Four frames along the task-2 path, rendered beforehand: the
    // scanner's buffers.
    let poses: Vec<Isometry3<f64>> = (0..4)
        .map(|k| start.lerp_slerp(&b_m_s_star, k as f64 / 4.0))
        .collect();
    let mut synth = BMode::new(BModeOptions::default()).unwrap();
    let frames: Vec<_> = poses
        .iter()
        .map(|b_m_s| {
            let mut f = synth.frame();
            synth
                .render(&egg, &(b_m_s.inverse() * b_m_o), &mut f)
                .unwrap();
            f
        })
        .collect();
    let xo = ExtractOptions::default();
    // Each frame is tracked from its own last contour (the frames are
    // 4 mm and more apart, beyond one frame's tracking band).
    let mut previous = [[Point2::origin(); 20]; 4];
    let mut counts = [0usize; 4];
    for (k, f) in frames.iter().enumerate() {
        let image = GrayImage::new(f.cols, f.rows, &f.data).unwrap();
        let seed = Section::new(&egg, &(poses[k].inverse() * b_m_o))
            .unwrap()
            .interior_point();
        counts[k] = extract_contour(&image, &f.mapping, &seed, &xo, &mut previous[k]).unwrap();
    }
    let mut points = [Point2::origin(); 20];
    let mut step = |k: usize| {
        let (i, f) = (k % 4, &frames[k % 4]);
        let image = GrayImage::new(f.cols, f.rows, &f.data).unwrap();
        let n = track_contour(
            &image,
            &f.mapping,
            &previous[i][..counts[i]],
            &xo,
            &mut points,
        )
        .unwrap();
        let cmd = servo.command(None, Some(&points[..n]), &poses[i].inverse());
        // A stopped servo would allocate nothing trivially: it must run.
        assert!(cmd.stop.is_none() && n >= 15, "step {k}: {n} points");
        previous[i] = points;
        counts[i] = n;
        cmd.twist.norm()
    };
    // Warm-up: the window fills to its 10 keyframes, buffers are made.
    for k in 0..40 {
        step(k);
    }
    let (acc, allocations) = sonoservo_tests::count_allocations(|| {
        let mut acc = 0.0;
        for k in 0..1000 {
            acc += step(k);
        }
        acc
    });
    assert!(acc.is_finite() && acc > 0.0);
    assert!(sonoservo_tests::count_allocations(|| Vec::<u8>::with_capacity(8)).1 >= 1);
    assert_eq!(allocations, 0, "heap allocations in 1000 steps from frames");
}
