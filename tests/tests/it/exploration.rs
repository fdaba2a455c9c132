//! The exploration before the servo (`sonoservo_control::Exploration`):
//! its twists come first and within the limits, the law takes over from
//! where it ends, scenarios resolve it, and on B-mode frames it is what
//! brings the recommended method's end within the goal.

use crate::bmode_loop::{assert_median_within_goal_of, on_phantoms, with_phantom};
use nalgebra::{Isometry3, Point2};
use sonoservo_control::{Exploration, Residuals, ServoOptions, TaskFeatures};
use sonoservo_estimation::{EstimatorOptions, KeyframeSpacing, OnlineContourEstimator};
use sonoservo_geometry::{Egg, Section, pose::se3_exp};
use sonoservo_sim::scenario::{MeasurementSpec, OrNone};
use sonoservo_sim::{Outcome, Scenario};
use sonoservo_tests::o_m_b;

fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle())
}

fn contour(b_m_s: &Isometry3<f64>) -> Vec<Point2<f64>> {
    let s_m_o = b_m_s.inverse() * o_m_b().inverse();
    Section::new(&Egg::paper(), &s_m_o)
        .expect("the plane cuts the egg")
        .contour(20, None)
        .expect("a contour")
        .positions()
}

/// Exact contours, the task-2 start and its wrong initial estimate: for
/// `Exploration::steps` steps the servo commands the exploration's twist
/// itself (the limits never bind on it), the probe comes back near the
/// start, and the law then brings it to the desired view.
#[test]
fn the_exploration_comes_first_and_the_law_takes_over_where_it_ends() {
    let x = Exploration::IMAGES;
    let mut opts = ServoOptions {
        residuals: Residuals::Contour,
        task_features: TaskFeatures::Predicted,
        exploration: Some(x),
        ..ServoOptions::default()
    };
    opts.estimator.window = 60;
    let (mut servo, start) = sonoservo_tests::task2_servo(opts);
    let mut b_m_s = start;
    for k in 0..x.steps() {
        let cmd = servo.command(None, Some(&contour(&b_m_s)), &b_m_s.inverse());
        let out = cmd.output.expect("a step");
        assert!(cmd.stop.is_none() && !out.converged && !out.on_path);
        assert!(
            (cmd.twist - x.twist(k)).norm() < 1e-12,
            "step {k}: {:?} against {:?}",
            cmd.twist,
            x.twist(k)
        );
        b_m_s *= se3_exp(&(cmd.twist * x.period));
    }
    // Back at the start: the twists are the increments of a pose path.
    let (t, r) = pose_error(&b_m_s, &start);
    assert!(t < 1e-12 && r < 1e-12, "{t} m, {r} rad");
    let desired = servo.desired().b_m_s;
    let mut on_path = false;
    for _ in 0..1000 {
        let cmd = servo.command(None, Some(&contour(&b_m_s)), &b_m_s.inverse());
        on_path |= cmd.output.as_ref().is_some_and(|o| o.on_path);
        b_m_s *= se3_exp(&(cmd.twist * x.period));
    }
    assert!(on_path, "the path is planned once the exploration ends");
    let (t, r) = pose_error(&b_m_s, &desired);
    assert!(t < 1e-6 && r < 1e-5, "{t} m, {r} rad from the goal");
}

/// `Exploration::views` counts what the contour estimator holds after the
/// exploration's images, from a start far from the base, with the
/// scenarios' keyframes and with none.
#[test]
fn the_exploration_leaves_the_views_it_counts() {
    let x = Exploration::IMAGES;
    let start = sonoservo_tests::task2_servo(ServoOptions::default()).1;
    let b_m_s0 = Isometry3::translation(0.4, -0.3, 0.2) * start;
    let b_m_o = Isometry3::translation(0.4, -0.3, 0.2) * o_m_b().inverse();
    let spacing = KeyframeSpacing {
        translation: 5e-4,
        rotation: 0.5f64.to_radians(),
    };
    for keyframes in [Some(spacing), None] {
        let opts = EstimatorOptions {
            window: 1000,
            keyframes,
            ..EstimatorOptions::default()
        };
        let mut est =
            OnlineContourEstimator::new(Egg::paper(), &b_m_o, 20, opts).expect("an estimator");
        let mut b_m_s = b_m_s0;
        for k in 0..=x.steps() {
            let s_m_o = b_m_s.inverse() * b_m_o;
            let points = Section::new(&Egg::paper(), &s_m_o)
                .expect("the plane cuts the egg")
                .contour(20, None)
                .expect("a contour")
                .positions();
            est.update(&b_m_s.inverse(), &points).expect("an update");
            b_m_s *= se3_exp(&(x.twist(k) * x.period));
        }
        let n = x.views(keyframes.as_ref());
        println!("{keyframes:?}: {n} views");
        assert_eq!(est.pin_views(), n);
    }
}

#[test]
fn scenarios_explore_on_frames_by_default_and_as_stated() {
    let mut s = Scenario::builtin("task2-bmode.toml").expect("built in");
    // The shipped file opts out: its rows in docs/bmode.md are without.
    assert_eq!(s.exploration(), None);
    assert_eq!(s.window(), 25);
    let r = s.clone().recommended();
    assert_eq!(r.exploration(), Some(Exploration::IMAGES));
    // The exploration's views, all pinned (three quarters at most), and
    // a ring of a third of them for the path.
    let n = Exploration::IMAGES.views(r.keyframes().as_ref());
    assert_eq!(r.window(), n + n.div_ceil(3));
    assert!(n > 60 && 4 * n <= 3 * r.window(), "{n} views");
    // The file's steps are the law's, after the exploration's.
    assert_eq!((s.steps(), r.steps()), (300, 300 + 400));
    assert_eq!(r.resolved().steps, 700);
    // Stated, in the file's units (cm, degrees).
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/task2-bmode.toml"),
    )
    .expect("the scenario file");
    let stated = text.replace(
        "exploration = \"none\"",
        "exploration = { translation = 0.3, rotation = 2.0, duration = 4.0 }",
    );
    let t = Scenario::from_toml("stated", &stated).expect("a valid scenario");
    let e = t.exploration().expect("stated");
    assert!((e.translation - 3e-3).abs() < 1e-15);
    assert!((e.rotation - 2f64.to_radians()).abs() < 1e-15);
    assert_eq!((e.duration, e.period, e.steps()), (4.0, 0.04, 100));
    assert_eq!(t.steps(), 300 + 100);
    for bad in [
        "translation = -0.3",
        "translation = 0.0",
        "translation = 5.0",
        "duration = 0",
    ] {
        let field = bad.split(' ').next().unwrap_or_default();
        let broken = stated.replace(
            &format!(
                "{field} = {}",
                if field == "duration" { "4.0" } else { "0.3" }
            ),
            bad,
        );
        assert!(Scenario::from_toml("bad", &broken).is_err(), "{bad}");
    }
    // Never without the contour estimator on frames.
    s.measurement = MeasurementSpec::Exact;
    s.control.exploration = None;
    s.estimation.residuals = None;
    assert_eq!(s.exploration(), None);
    s.control.exploration = Some(OrNone::None);
    assert_eq!(s.exploration(), None);
}

/// The recommended method on `file`'s frames, phantoms `1..=n` from the
/// task-2 start (1.72 cm and 25.9° away): the 16 s of the exploration,
/// then the file's 300 steps of the law (12 s), 700 in all. Every run
/// settles within twice the goal (0.05 cm, 0.5°) and the speed limit, and
/// the median run within the goal, as in `bmode_loop`'s studies.
fn assert_recommended_within_goal(file: &str, n: u64) {
    let runs = on_phantoms(n, |seed| with_phantom(file, seed).recommended());
    for (seed, s) in &runs {
        println!("{file}, phantom {seed}: {s:?}");
        assert_eq!(s.outcome, Outcome::Settled, "{:?}", s.outcome);
        assert_eq!(s.iterations, 700);
        assert!(
            s.final_translation_error_cm <= 0.1 && s.final_rotation_error_deg <= 1.0,
            "{} cm, {}°",
            s.final_translation_error_cm,
            s.final_rotation_error_deg
        );
        assert!(
            s.peak_linear_cm_s <= 2.0 + 1e-9,
            "{} cm/s",
            s.peak_linear_cm_s
        );
    }
    assert_median_within_goal_of(&runs);
}

/// Phantoms 1–3: 0.014, 0.017, 0.025 cm and 0.24, 0.27, 0.34°.
#[test]
fn the_recommended_method_explores_and_arrives_on_linear_frames() {
    assert_recommended_within_goal("task2-bmode.toml", 3);
}

/// Phantoms 1–3: 0.014, 0.028, 0.019 cm and 0.21, 0.39, 0.29°.
#[test]
fn the_recommended_method_explores_and_arrives_on_convex_frames() {
    assert_recommended_within_goal("task2-bmode-convex.toml", 3);
}
