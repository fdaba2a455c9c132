//! The moments servo closing the loop on the exact sections of objects
//! that are not eggs: a small start, the rates on the study's draws, and
//! the estimated normals' accuracy. The study itself is an example:
//! `cargo run --release -p sonoservo-tests --example moments_study`.

use nalgebra::Vector6;
use sonoservo_control::InteractionChoice;
use sonoservo_control::moments::MomentServoOptions;
use sonoservo_estimation::normals::{NormalEstimator, NormalOptions};
use sonoservo_geometry::pose::se3_exp;
use sonoservo_geometry::shape::section_samples;
use sonoservo_sim::moments::Body;
use sonoservo_tests::Rng;
use sonoservo_tests::moments_loop::{
    Config, Kind, Noisy, PERIOD, RAYS, basin, model_free, run, start,
};
use sonoservo_tests::shapes::{random_cutting_pose, random_harmonic};

#[test]
fn a_lesion_is_reached_from_a_small_start() {
    let mut rng = Rng::new(22);
    let shape = random_harmonic(&mut rng);
    let view = random_cutting_pose(&mut rng, &shape, RAYS).expect("a view");
    let d = start(&mut rng, 0.005, 5f64.to_radians());
    let end = run(
        &Body::Shape(shape),
        &view,
        &d,
        MomentServoOptions::default(),
        400,
    )
    .expect("the desired view cuts");
    assert!(!end.stopped);
    assert!(
        end.translation < 0.0005 && end.rotation < 0.5f64.to_radians(),
        "{} m, {} rad",
        end.translation,
        end.rotation
    );
}

/// The default servo with exact normals, and the model-free one (the
/// mean with normals estimated on line and `L*` from a sweep at the
/// desired view), on the study's 60 draws (seed 2010): at least 95 % and
/// 80 % of the runs at the goal (measured: 50 and 43 of 52; on another
/// seed, 7, the exact-normal servo reached 12 of 14).
#[test]
fn random_lesions_are_reached() {
    let exact = basin(
        60,
        2010,
        Kind::Harmonic,
        Config::Exact(MomentServoOptions::default()),
    );
    assert!(exact.arrived * 100 >= exact.runs * 95, "{exact:?}");
    let free = basin(
        60,
        2010,
        Kind::Harmonic,
        Config::ModelFree(model_free(
            InteractionChoice::Mean,
            0.0,
            NormalOptions::default(),
        )),
    );
    assert!(free.arrived * 100 >= free.runs * 80, "{free:?}");
}

/// The estimator's normals after the model-free run's sweep (1.5 mm out of
/// the plane and back), against the lesion's: median and worst angle over
/// the rays of 10 lesions and views, from exact contours and from contours
/// with ±0.1 mm of uniform noise per point (±1 px at 0.1 mm per pixel).
fn normal_errors(noise: f64, opts: NormalOptions) -> (f64, f64) {
    let mut rng = Rng::new(4);
    let mut errors = Vec::new();
    for _ in 0..10 {
        let shape = random_harmonic(&mut rng);
        let view = random_cutting_pose(&mut rng, &shape, RAYS).expect("a view");
        let mut est = NormalEstimator::new(RAYS, opts).expect("options");
        let mut b_m_s = view.inverse();
        let mut last = None;
        for step in 0..30 {
            let cut = section_samples(&shape, &b_m_s.inverse(), RAYS).expect("the lesion in view");
            let points: Vec<_> = cut
                .samples
                .iter()
                .map(|s| {
                    s.point
                        + nalgebra::Vector2::new(rng.range(-noise, noise), rng.range(-noise, noise))
                })
                .collect();
            est.update(&b_m_s, &points).expect("one point per ray");
            last = Some(cut);
            let vz = if step < 15 { 0.0025 } else { -0.0025 };
            if step < 29 {
                b_m_s *= se3_exp(&(Vector6::new(0.0, 0.0, vz, 0.0, 0.0, 0.0) * PERIOD));
            }
        }
        let cut = last.expect("30 frames");
        let mut normals = vec![nalgebra::Vector3::zeros(); RAYS];
        est.normals_into(&b_m_s, &mut normals);
        for (n, s) in normals.iter().zip(&cut.samples) {
            errors.push(if n.x.is_finite() {
                n.dot(&s.normal).clamp(-1.0, 1.0).acos().to_degrees()
            } else {
                180.0
            });
        }
    }
    errors.sort_by(f64::total_cmp);
    (errors[errors.len() / 2], errors[errors.len() * 95 / 100])
}

/// Contours with ±0.1 mm of noise per point (±1 px at 0.1 mm), exact
/// normals, on the study's 60 draws: the default servo (the invariants,
/// then the weighted moments) brings at least 80 % of the runs within
/// 0.05 cm and 0.5° with `s*` the mean of 25 frames of the desired view,
/// and at least 90 % with 400 (measured 43 and 48 of 52,
/// `docs/moments.md`, "In the loop"): what is left of `s*`'s own noise
/// stays in the end.
#[test]
fn noisy_contours_are_reached_on_the_weighted_moments() {
    for (desired_frames, percent) in [(25, 80), (400, 90)] {
        let noisy = Noisy {
            noise: 1e-4,
            desired_frames,
        };
        let t = basin(
            60,
            2010,
            Kind::Harmonic,
            Config::Noisy(MomentServoOptions::default(), noisy),
        );
        assert!(
            t.arrived * 100 >= t.runs * percent,
            "{desired_frames}: {t:?}"
        );
    }
}

#[test]
fn normals_from_a_short_sweep_match_the_surface() {
    // Unsmoothed with the quadratic: the most accurate on exact contours.
    let precise = NormalOptions {
        smoothing: 0,
        quadratic: true,
        ..NormalOptions::default()
    };
    let (median, p95) = normal_errors(0.0, precise);
    println!("exact contours, unsmoothed, quadratic: median {median:.2}°, p95 {p95:.2}°");
    assert!(median < 0.5 && p95 < 1.0, "median {median}°, p95 {p95}°");
    // The default (smoothed over 2 rays each side, linear) on ±0.1 mm.
    let (median, p95) = normal_errors(1e-4, NormalOptions::default());
    println!("±0.1 mm, default: median {median:.2}°, p95 {p95:.2}°");
    assert!(median < 4.0 && p95 < 8.0, "median {median}°, p95 {p95}°");
    for smoothing in [0, 2, 4] {
        for quadratic in [true, false] {
            let o = NormalOptions {
                smoothing,
                quadratic,
                ..NormalOptions::default()
            };
            let (m0, p0) = normal_errors(0.0, o);
            let (m1, p1) = normal_errors(1e-4, o);
            println!(
                "smoothing {smoothing}, quadratic {quadratic}: exact {m0:.2}° / {p0:.2}°, ±0.1 mm {m1:.2}° / {p1:.2}°"
            );
        }
    }
}

/// The built-in superellipsoid (exponents 0.6, 0.8, 60 rays) from a start
/// of its sweep (seed 1, start 4) where the weighted law settles at a
/// false equilibrium, `‖r‖` 0.2, 4.0 mm and 5.3° from the goal, when the
/// stall test is off; with it (the default) the law returns to the
/// invariants and arrives.
#[test]
fn a_stalled_weighted_law_returns_to_the_invariants() {
    use nalgebra::{Isometry3, Translation3};
    use sonoservo_geometry::pose::pose_from_rpy;
    use sonoservo_sim::moments::{MomentsScenario, builtin, run_moments_from};
    let text = builtin()
        .into_iter()
        .find(|(n, _)| *n == "moments-superellipsoid.toml")
        .expect("built in")
        .1;
    let mut sc = MomentsScenario::from_toml("superellipsoid", text).expect("valid");
    let body = sc.object(None).expect("the shape");
    let d: Isometry3<f64> = pose_from_rpy(
        &Translation3::new(4.332_458e-3, 5.819_433e-3, 3.688_719e-3).vector,
        &nalgebra::Vector3::new(-4.192_557e-2, 1.499_356e-2, 1.861_999e-2),
    );
    let end = |sc: &MomentsScenario| {
        let run = run_moments_from(sc, &body, &d).expect("runs");
        let last = run.records.last().expect("steps").pose_error;
        (last[0], last[1].to_degrees())
    };
    let with = end(&sc);
    sc.control.servo.stall_frames = 0;
    let without = end(&sc);
    println!(
        "with the stall test {:.3} mm {:.2}°, without {:.3} mm {:.2}°",
        with.0 * 1e3,
        with.1,
        without.0 * 1e3,
        without.1
    );
    assert!(with.0 < 0.0005 && with.1 < 0.5, "{with:?}");
    assert!(without.0 > 0.002, "{without:?}");
}

/// A desired section of two loops, a lumpy torus cut across its hole (a
/// round one is the same image turned about its axis): the servo
/// weighs both loops' vertices, switches to the weighted moments and
/// arrives from a start 3 mm and 3° off
/// (`sonoservo_sim::moments::moment_servo`).
#[test]
fn a_section_with_a_hole_is_reached_on_the_weighted_moments() {
    use nalgebra::{Isometry3, UnitQuaternion, Vector3};
    let torus = Body::Mesh(sonoservo_tests::shapes::lumpy_torus(
        0.012,
        0.005,
        (24, 12),
        0.15,
    ));
    let view = Isometry3::from_parts(
        Vector3::new(0.001, -0.002, 0.0008).into(),
        UnitQuaternion::from_euler_angles(0.05, -0.04, 0.3),
    );
    let d = Isometry3::from_parts(
        Vector3::new(0.002, -0.0015, 0.0015).into(),
        UnitQuaternion::from_euler_angles(0.03, 0.03, -0.03),
    );
    let end = run(&torus, &view, &d, MomentServoOptions::default(), 750).expect("in view");
    assert!(!end.stopped, "{:?}", end.reason);
    assert!(end.weighted, "ended on the invariants");
    assert!(
        end.translation < 5e-4 && end.rotation < 0.5f64.to_radians(),
        "{} mm, {} deg",
        end.translation * 1e3,
        end.rotation.to_degrees()
    );
}
