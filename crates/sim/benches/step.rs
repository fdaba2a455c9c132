//! The whole control step, measurement to twist, and how its cost grows
//! with the number of rays and the estimation window: from a B-mode frame
//! (contour tracking in a caller-owned frame, then the servo), and from the
//! contour points as an extraction delivers them.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Vector3};
use sonoservo_control::{Desired, Residuals, Servo, ServoOptions, TaskFeatures};
use sonoservo_estimation::{Damping, Linearised};
use sonoservo_features::features;
use sonoservo_geometry::{Egg, pose::pose_from_rpy, section_coefficients};
use sonoservo_sim::measure::Measurement;
use sonoservo_sim::scenario::Noise;
use std::hint::black_box;

fn deg(r: f64, p: f64, y: f64) -> Vector3<f64> {
    Vector3::new(r, p, y).map(f64::to_radians)
}

struct Setup {
    egg: Egg,
    b_m_o: Isometry3<f64>,
    desired: Desired,
    b_m_s: Isometry3<f64>,
}

fn setup() -> Setup {
    let egg = Egg::paper();
    let b_m_o = pose_from_rpy(
        &Vector3::new(-0.01, -0.01, -0.01),
        &deg(-10.0, -10.0, -10.0),
    )
    .inverse();
    let s_m_o_star = pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &deg(-20.0, 30.0, -40.0),
    );
    let b_m_s_star = b_m_o * s_m_o_star.inverse();
    let desired = Desired {
        features: features(&section_coefficients(&egg, &s_m_o_star).unwrap()).unwrap(),
        b_m_s: b_m_s_star,
    };
    // Near the task-2 start, where the servo is busy.
    let d = pose_from_rpy(&Vector3::new(0.016, -0.005, -0.004), &deg(10.0, 20.0, 15.0));
    Setup {
        egg,
        b_m_o,
        desired,
        b_m_s: b_m_s_star * d.inverse(),
    }
}

fn servo(s: &Setup, residuals: Residuals, window: usize, rays: usize) -> Servo {
    let mut opts = ServoOptions {
        residuals,
        contour_points: rays,
        task_features: if residuals == Residuals::Contour {
            TaskFeatures::Predicted
        } else {
            TaskFeatures::Measured
        },
        ..ServoOptions::default()
    };
    opts.estimator.window = window;
    if residuals == Residuals::Contour {
        opts.estimator.lm.damping = Damping::Marquardt;
    }
    Servo::new(s.egg, s.desired, &s.b_m_o, opts).unwrap()
}

/// The `sMb` of every step of `scenario`'s exploration from `s_m_b`.
fn exploration_poses(
    scenario: &sonoservo_sim::Scenario,
    s_m_b: &Isometry3<f64>,
) -> Vec<Isometry3<f64>> {
    let e = scenario
        .exploration()
        .expect("the recommended method explores");
    let mut b_m_s = s_m_b.inverse();
    (0..=e.steps())
        .map(|k| {
            let s_m_b = b_m_s.inverse();
            b_m_s *= sonoservo_geometry::pose::se3_exp(&(e.twist(k) * e.period));
            s_m_b
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let s = setup();
    let s_m_b = s.b_m_s.inverse();
    let s_m_o = s_m_b * s.b_m_o;
    // Paper's chain: contour (20 rays, ±1 px) → Gradient-one → features → servo.
    {
        let mut m = Measurement::noisy_contour(20, 1e-4, Noise::Uniform, 1);
        let mut sv = servo(&s, Residuals::Features, 2, 20);
        for _ in 0..3 {
            let f = m.measure(&s.egg, &s_m_o).unwrap();
            sv.command(Some(&f), None, &s_m_b);
        }
        c.bench_function(
            "whole step: contour, fit, features estimation, ESM (paper's chain)",
            |b| {
                b.iter(|| {
                    let f = m.measure(&s.egg, black_box(&s_m_o)).unwrap();
                    sv.command(Some(&f), None, &s_m_b)
                })
            },
        );
    }
    // The recommended configuration on frames and its exploration's poses.
    let recommended = sonoservo_sim::Scenario::builtin("task2-bmode.toml")
        .unwrap()
        .recommended();
    let explored = exploration_poses(&recommended, &s_m_b);
    // From a frame: tracking (20 rays, refined) → contour estimator →
    // predicted features → ESM. The frame is the scanner's buffer, made
    // before; the window is the paper's 2 images, and 25 keyframes with
    // Huber weights as in scenarios/task2-bmode.toml (filled from 25 poses, then the newest
    // replaced each step).
    {
        use sonoservo_features::image::{ContourExtractor, ExtractOptions, GrayImage};
        use sonoservo_sim::bmode::{BMode, BModeOptions};
        let mut synth = BMode::new(BModeOptions::default()).unwrap();
        let mut frame = synth.frame();
        synth.render(&s.egg, &s_m_o, &mut frame).unwrap();
        let image = GrayImage::new(frame.cols, frame.rows, &frame.data).unwrap();
        let mut extractor = ContourExtractor::new(ExtractOptions::default()).unwrap();
        let seed = sonoservo_geometry::Section::new(&s.egg, &s_m_o)
            .unwrap()
            .interior_point();
        let mut previous = [nalgebra::Point2::origin(); 20];
        let n0 = extractor
            .extract(&image, &frame.mapping, &seed, &mut previous)
            .unwrap();
        let first = previous;
        let n0 = extractor
            .track(&image, &frame.mapping, &first[..n0], &mut previous)
            .unwrap();
        let mut points = [nalgebra::Point2::origin(); 20];
        // (name, window, keyframes: None, or 1 mm with Huber weights as
        // task2-bmode.toml; or the recommended estimator as the scenarios
        // run it on frames: 311 views filled along the exploration with
        // the contour seen at each, 0.5 mm keyframes averaging their
        // images, the older views linearised and the restarts (two turns)
        // every 25 updates on 32 of the views; criterion times batches of steps, so
        // its medians carry the rounds averaged in)
        for (name, window, keyframes) in [
            (
                "whole step from a 576x768 frame: track, contour estimation (window 2), ESM",
                2,
                None,
            ),
            (
                "whole step from a 576x768 frame: track, contour estimation (25 keyframes), ESM",
                25,
                Some(false),
            ),
            (
                "whole step from a 576x768 frame: track, recommended contour estimation (311 views, linearised), ESM",
                recommended.window(),
                Some(true),
            ),
        ] {
            let mut sv = servo(&s, Residuals::Contour, window, 20);
            if let Some(recommended_estimator) = keyframes {
                let mut opts = *sv.options();
                if recommended_estimator {
                    let r = &recommended;
                    opts.estimator.keyframes = r.keyframes();
                    opts.estimator.keyframe_average = r.keyframe_average();
                    opts.estimator.multi_start = r.multi_start();
                    opts.estimator.linearised = r.linearised();
                    opts.estimator.huber =
                        r.estimation.huber.map(|h| h.0 * r.units.length.metres());
                } else {
                    opts.estimator.keyframes = Some(sonoservo_estimation::KeyframeSpacing {
                        translation: 1e-3,
                        rotation: 1f64.to_radians(),
                    });
                    opts.estimator.huber = Some(5e-5);
                }
                sv = Servo::new(s.egg, s.desired, &s.b_m_o, opts).unwrap();
                if recommended_estimator {
                    let mut m = Measurement::noisy_contour(20, 1e-4, Noise::Uniform, 1);
                    for at in &explored {
                        let p = m.contour_points(&s.egg, &(at * s.b_m_o)).unwrap();
                        sv.command(None, Some(p), at);
                        sv.reset();
                    }
                } else {
                    // Views 2 mm apart fill the window.
                    for k in 0..window {
                        let moved = Isometry3::translation(2e-3 * k as f64, 0.0, 0.0) * s_m_b;
                        sv.command(None, Some(&previous[..n0]), &moved);
                    }
                }
            }
            for _ in 0..3 {
                sv.command(None, Some(&previous[..n0]), &s_m_b);
            }
            c.bench_function(name, |b| {
                b.iter(|| {
                    let n = extractor
                        .track(
                            black_box(&image),
                            &frame.mapping,
                            &previous[..n0],
                            &mut points,
                        )
                        .unwrap();
                    let cmd = sv.command(None, Some(&points[..n]), &s_m_b);
                    sv.reset();
                    cmd
                })
            });
        }
    }
    // Robust chain: contour points → contour estimator → predicted features → servo.
    let mut g = c.benchmark_group("whole step, contour estimation: rays");
    for rays in [20usize, 45, 90, 180, 360] {
        let mut m = Measurement::noisy_contour(rays, 1e-4, Noise::Uniform, 1);
        let mut sv = servo(&s, Residuals::Contour, 2, rays);
        for _ in 0..3 {
            let p = m.contour_points(&s.egg, &s_m_o).unwrap().to_vec();
            sv.command(None, Some(&p), &s_m_b);
        }
        g.bench_with_input(BenchmarkId::from_parameter(rays), &rays, |b, _| {
            b.iter(|| {
                let p = m.contour_points(&s.egg, black_box(&s_m_o)).unwrap();
                let cmd = sv.command(None, Some(p), &s_m_b);
                sv.reset();
                cmd
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("whole step, contour estimation, 20 rays: window");
    // The last: the window of the recommended configuration on B-mode
    // frames, the exploration's views and the path's ring. The images are
    // taken along the exploration, round and round, each with the contour
    // seen there, so that the window holds distinct views as it does on
    // a run. Then the same with the older views as their quadratic
    // (`Linearised`, its defaults), and with that quadratic made again at
    // every update (thresholds 0: the estimate moves every update with
    // noise), the worst case of an update.
    let frames = recommended.window();
    let every_update = Linearised {
        translation: 0.0,
        rotation: 0.0,
        ..Linearised::default()
    };
    let sizes = [2usize, 5, 10, 25, 50, frames].map(|w| (w, None, String::new()));
    let linearised = [
        (Some(Linearised::default()), " linearised"),
        (Some(every_update), " linearised, made every update"),
    ]
    .map(|(l, name)| (frames, l, name.to_string()));
    for (window, linearised, suffix) in sizes.into_iter().chain(linearised) {
        let mut m = Measurement::noisy_contour(20, 1e-4, Noise::Uniform, 1);
        let mut sv = servo(&s, Residuals::Contour, window, 20);
        if linearised.is_some() {
            let mut opts = *sv.options();
            opts.estimator.linearised = linearised;
            sv = Servo::new(s.egg, s.desired, &s.b_m_o, opts).unwrap();
        }
        let mut k = 0;
        let mut step = |sv: &mut Servo| {
            let at = explored[k % explored.len()];
            k += 1;
            let p = m
                .contour_points(&s.egg, black_box(&(at * s.b_m_o)))
                .unwrap();
            let cmd = sv.command(None, Some(p), &at);
            sv.reset();
            cmd
        };
        for _ in 0..window + 1 {
            step(&mut sv);
        }
        let id = format!("{window}{suffix}");
        g.bench_with_input(BenchmarkId::from_parameter(id), &window, |b, _| {
            b.iter(|| step(&mut sv))
        });
    }
    g.finish();
    let mut g = c.benchmark_group("whole step, features estimation: window");
    for window in [2usize, 5, 10, 25, 50] {
        let mut m = Measurement::noisy_contour(20, 1e-4, Noise::Uniform, 1);
        let mut sv = servo(&s, Residuals::Features, window, 20);
        for _ in 0..window + 1 {
            let f = m.measure(&s.egg, &s_m_o).unwrap();
            sv.command(Some(&f), None, &s_m_b);
        }
        g.bench_with_input(BenchmarkId::from_parameter(window), &window, |b, _| {
            b.iter(|| {
                let f = m.measure(&s.egg, black_box(&s_m_o)).unwrap();
                let cmd = sv.command(Some(&f), None, &s_m_b);
                sv.reset();
                cmd
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
