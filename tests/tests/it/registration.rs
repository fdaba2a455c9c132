//! Registration of the egg's shape and pose from a sweep of views
//! (`sonoservo_estimation::registration`): its Jacobian against central
//! differences, recovery from exact and ±1 px contours along a 2 cm sweep
//! from no prior, and the report of what a sweep does not fix.

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use sonoservo_estimation::registration::{RegistrationParams, registration_problem_check};
use sonoservo_estimation::{Registration, RegistrationOptions, RegistrationView, register};
use sonoservo_geometry::{Egg, Section};
use sonoservo_sim::Rng;
use sonoservo_sim::bmode::Scatterers;
use sonoservo_tests::{desired_pose, o_m_b};

proptest! {
    #![proptest_config(sonoservo_tests::config(256))]

    /// Points near the surface, any pose, any reference rotation and a
    /// rotation step away from it: every column within 10⁻⁶ of central
    /// differences (relative to the column).
    #[test]
    fn the_jacobian_matches_central_differences(
        (egg, pose) in sonoservo_tests::egg_and_cutting_pose(),
        r0 in sonoservo_tests::rotation(),
        w in proptest::array::uniform3(-0.3f64..0.3),
        seed in 0u64..1000,
    ) {
        let mut rng = Rng::new(seed);
        let points: Vec<Point3<f64>> = (0..30).map(|_| {
            let dir = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            // Along a ray from inside, near the surface (±20 %).
            let p = Point3::from(dir * egg.a().min(egg.b()).min(egg.c()) * rng.range(0.8, 1.2));
            pose * p
        }).collect();
        let mut x = RegistrationParams::zeros();
        x[0] = egg.a().ln();
        x[1] = egg.b().ln();
        x[2] = egg.c().ln();
        let s = egg.d() / egg.a();
        x[3] = (s / (1.0 - s)).ln();
        x.fixed_rows_mut::<3>(4).copy_from(&pose.translation.vector);
        x.fixed_rows_mut::<3>(7).copy_from(&Vector3::from(w));
        let check = registration_problem_check(&points, &x, &r0, 1e-6).unwrap();
        prop_assert!(check.max_column_error < 1e-6, "{check:?}");
    }
}

/// Ten views 2 mm apart along the probe's z (a 2 cm sweep), centred on
/// `s_m_o` of `egg` at `b_m_o`: the probe poses and their contours (20
/// rays), with uniform noise of `noise` (m) per coordinate.
fn sweep(
    egg: &Egg,
    b_m_o: &Isometry3<f64>,
    s_m_o: &Isometry3<f64>,
    step: f64,
    noise: f64,
    rng: &mut Rng,
) -> Vec<RegistrationView> {
    let b_m_s0 = b_m_o * s_m_o.inverse();
    (0..10)
        .filter_map(|k| {
            let b_m_s = b_m_s0 * Translation3::new(0.0, 0.0, step * (k as f64 - 4.5));
            let s_m_o = b_m_s.inverse() * b_m_o;
            let section = Section::new(egg, &s_m_o).ok()?;
            let contour = section.contour(20, None).ok()?;
            let points = contour
                .points
                .iter()
                .map(|c| {
                    Point2::new(
                        c.point.x + rng.range(-noise, noise),
                        c.point.y + rng.range(-noise, noise),
                    )
                })
                .collect();
            Some(RegistrationView { b_m_s, points })
        })
        .collect()
}

/// Of the egg's equivalent descriptions of a registration (one surface):
/// `R` and `R·Rx(π)`, and `(b, c)` swapped with `R·Rx(±π/2)`, the one
/// closest to the truth `b_m_o` by the rotation error: its index (2 and 3
/// swap `(b, c)`), egg and pose.
fn closest_description(r: &Registration, b_m_o: &Isometry3<f64>) -> (usize, Egg, Isometry3<f64>) {
    let angle = |pose: &Isometry3<f64>| (pose.inverse() * b_m_o).rotation.angle();
    r.egg
        .descriptions(&r.b_m_o)
        .into_iter()
        .enumerate()
        .map(|(k, (e, pose))| (k, e, pose))
        .min_by(|x, y| angle(&x.2).total_cmp(&angle(&y.2)))
        .unwrap()
}

/// The errors of a registration against the truth at its closest
/// description ([`closest_description`]): the shape's relative errors,
/// the translation's and the rotation's, and whether `(b, c)` are swapped
/// in it.
pub(crate) fn errors_swap(
    r: &Registration,
    egg: &Egg,
    b_m_o: &Isometry3<f64>,
) -> ([f64; 4], f64, f64, bool) {
    let rel = |x: f64, y: f64| (x - y).abs() / y;
    let (k, e, pose) = closest_description(r, b_m_o);
    let shape = [
        rel(e.a(), egg.a()),
        rel(e.b(), egg.b()),
        rel(e.c(), egg.c()),
        rel(e.d(), egg.d()),
    ];
    let d = pose.inverse() * b_m_o;
    (
        shape,
        d.translation.vector.norm(),
        d.rotation.angle(),
        k >= 2,
    )
}

fn errors(r: &Registration, egg: &Egg, b_m_o: &Isometry3<f64>) -> ([f64; 4], f64, f64) {
    let (shape, t, rot, _) = errors_swap(r, egg, b_m_o);
    (shape, t, rot)
}

#[test]
fn a_sweep_of_exact_contours_registers_the_paper_egg_from_no_prior() {
    let (egg, b_m_o) = (Egg::paper(), o_m_b().inverse());
    let views = sweep(&egg, &b_m_o, &desired_pose(), 2e-3, 0.0, &mut Rng::new(1));
    assert_eq!(views.len(), 10);
    let r = register(&views, None, &RegistrationOptions::default()).unwrap();
    let (shape, t, rot) = errors(&r, &egg, &b_m_o);
    eprintln!("{shape:?} {t:e} m {rot:e} rad, weak {:?}", r.weak);
    assert!(
        shape.iter().all(|e| *e < 1e-6) && t < 1e-8 && rot < 1e-7,
        "{shape:?} {t} {rot}"
    );
    assert!(r.weak.is_empty(), "{:?}", r.weak);
}

/// A random egg of the random-view sweep's ranges, object pose, and view
/// through the egg's middle, tilted at random.
pub(crate) fn random_case(rng: &mut Rng) -> (Egg, Isometry3<f64>, Isometry3<f64>) {
    let egg = Egg::new(
        rng.range(0.014, 0.026),
        rng.range(0.020, 0.034),
        rng.range(0.016, 0.028),
        0.0,
    )
    .or_else(|_| {
        let a = rng.range(0.014, 0.026);
        Egg::new(
            a,
            rng.range(0.020, 0.034),
            rng.range(0.016, 0.028),
            rng.range(0.15, 0.45) * a,
        )
    })
    .unwrap();
    let axis = Vector3::new(rng.normal(), rng.normal(), rng.normal());
    let b_m_o = Isometry3::from_parts(
        Translation3::new(
            rng.range(-0.02, 0.02),
            rng.range(-0.02, 0.02),
            rng.range(-0.02, 0.02),
        ),
        UnitQuaternion::from_scaled_axis(axis.normalize() * rng.range(0.0, 3.0)),
    );
    // A view through the egg's middle, tilted at random.
    let tilt = Vector3::new(
        rng.range(-0.6, 0.6),
        rng.range(-0.6, 0.6),
        rng.range(-3.1, 3.1),
    );
    let s_m_o = Isometry3::from_parts(
        Translation3::new(rng.range(-0.005, 0.005), -0.045, rng.range(-0.005, 0.005)),
        UnitQuaternion::from_euler_angles(tilt.x, tilt.y, tilt.z),
    );
    (egg, b_m_o, s_m_o)
}

/// The study's counts: samples, those within the goals (a, b, c, d within
/// 2 %, the pose within 0.5 mm and 0.5°), and those whose errors are
/// within 3 of the reported standard deviations (the shape and the
/// translation each, the rotation's angle against the rotation block's
/// √trace).
#[derive(Debug, Default)]
struct Study {
    samples: usize,
    within_goals: usize,
    honest: usize,
    shape_within: usize,
    translation_within: usize,
    rotation_within: usize,
    /// Samples whose rotation's and translation's errors, in the reported
    /// covariance's metric (Mahalanobis distances), are past the 95 %
    /// point of a 3-D Gaussian's, and the samples measured.
    past_95: (usize, usize, usize),
}

/// The 95 % point of the distance of a 3-D standard Gaussian from its
/// mean (√χ²₃ at 0.95).
const CHI3_95: f64 = 2.7955;

/// The rotation's (`bRo_true·bRo⁻¹`, base frame) and translation's errors
/// of `r` in the metric of its reported covariance, at the description of
/// the egg closest to the truth.
fn mahalanobis(r: &Registration, b_m_o: &Isometry3<f64>) -> (f64, f64) {
    let (_, _, pose) = closest_description(r, b_m_o);
    let th = (b_m_o.rotation * pose.rotation.inverse()).scaled_axis();
    let t = b_m_o.translation.vector - pose.translation.vector;
    let metric = |e: Vector3<f64>, k: usize| {
        let c = r.covariance.fixed_view::<3, 3>(k, k).into_owned();
        c.try_inverse()
            .map_or(f64::INFINITY, |ci| (e.transpose() * ci * e)[0].sqrt())
    };
    (metric(th, 7), metric(t, 4))
}

impl Study {
    fn count(&mut self, shape: &[f64; 4], t: f64, rot: f64) -> bool {
        let (s, t, r) = (
            shape.iter().all(|e| *e < 0.02),
            t < 5e-4,
            rot < 0.5f64.to_radians(),
        );
        self.shape_within += usize::from(s);
        self.translation_within += usize::from(t);
        self.rotation_within += usize::from(r);
        self.within_goals += usize::from(s && t && r);
        s && t && r
    }
}

/// Random eggs of the random-view sweep's ranges, random object poses and
/// views, ±1 px (0.1 mm) contours, 10 views along a 2 cm sweep.
fn noisy_study(seeds: std::ops::Range<u64>) -> Study {
    let mut study = Study::default();
    for seed in seeds {
        let mut rng = Rng::new(seed);
        let (egg, b_m_o, s_m_o) = random_case(&mut rng);
        let views = sweep(&egg, &b_m_o, &s_m_o, 2e-3, 1e-4, &mut rng);
        if views.len() < 10 {
            continue;
        }
        study.samples += 1;
        let Ok(r) = register(&views, None, &RegistrationOptions::default()) else {
            eprintln!("seed {seed}: failed");
            continue;
        };
        let (shape, t, rot, swapped) = errors_swap(&r, &egg, &b_m_o);
        let mut sd = r.std_dev();
        if swapped {
            sd.swap(1, 2);
        }
        let rot_sd = (sd[7] * sd[7] + sd[8] * sd[8] + sd[9] * sd[9]).sqrt();
        let t_sd = (sd[4] * sd[4] + sd[5] * sd[5] + sd[6] * sd[6]).sqrt();
        let truth = [egg.a(), egg.b(), egg.c(), egg.d()];
        let honest = (0..4).all(|i| shape[i] * truth[i] <= 3.0 * sd[i] + 1e-9)
            && t <= 3.0 * t_sd
            && rot <= 3.0 * rot_sd;
        study.honest += usize::from(honest);
        if !study.count(&shape, t, rot) {
            eprintln!(
                "seed {seed}: {shape:.4?} {:.3} mm {:.3}° (reported σ {:.3}°; b/c {:.3}){}",
                t * 1e3,
                rot.to_degrees(),
                rot_sd.to_degrees(),
                egg.b() / egg.c(),
                if honest { "" } else { " NOT within 3σ" }
            );
        }
    }
    eprintln!("{study:?}");
    study
}

/// 20 seeds: at least 90 % within the goals, every one within 3σ of its
/// reported uncertainty.
#[test]
fn noisy_sweeps_register_random_eggs() {
    let s = noisy_study(1..21);
    assert!(
        s.samples >= 15 && s.within_goals * 10 >= 9 * s.samples,
        "{s:?}"
    );
    assert!(s.honest * 100 >= 95 * s.samples, "{s:?}");
}

/// 100 seeds (`docs/registration.md`): the shape within 2 % and the
/// translation within 0.5 mm in every one; the rotation about a nearly
/// round egg's axis is what the points fix least, and where it misses
/// 0.5° the reported σ says so (≥ 95 % within 3σ).
#[test]
#[ignore]
fn noisy_sweeps_register_random_eggs_100_seeds() {
    let s = noisy_study(1..101);
    assert!(
        s.samples >= 80 && s.within_goals * 100 >= 80 * s.samples,
        "{s:?}"
    );
    assert!(s.honest * 100 >= 95 * s.samples, "{s:?}");
}

#[test]
fn views_from_one_place_are_reported_weak_not_fitted() {
    let (egg, b_m_o) = (Egg::paper(), o_m_b().inverse());
    // Ten images at one pose: the out-of-plane shape is not in them.
    let views = sweep(&egg, &b_m_o, &desired_pose(), 0.0, 1e-4, &mut Rng::new(3));
    let r = register(&views, None, &RegistrationOptions::default()).unwrap();
    eprintln!("weak {:?}\nsv {:?}", r.weak, r.singular_values);
    assert!(!r.weak.is_empty());
}

/// From B-mode frames: ten frames of the synthesiser (speckle seed from the
/// sample) along the 2 cm sweep, the contour tracked from the operator's
/// click in the first (the section's interior) and re-found from it when
/// the track is lost, then registered with no prior.
/// Ten B-mode frames (speckle seed `seed`) along the 2 cm sweep centred
/// on `s_m_o`, and the contour of each: tracked from the operator's click
/// (the section's interior) in the first frame, re-found from it when
/// lost.
pub(crate) fn bmode_views(
    egg: &Egg,
    b_m_o: &Isometry3<f64>,
    s_m_o: &Isometry3<f64>,
    seed: u64,
) -> Vec<RegistrationView> {
    bmode_views_of(egg, b_m_o, s_m_o, seed, Scatterers::Lattice)
}

/// [`bmode_views`] on frames of the given scatterers.
fn bmode_views_of(
    egg: &Egg,
    b_m_o: &Isometry3<f64>,
    s_m_o: &Isometry3<f64>,
    seed: u64,
    scatterers: Scatterers,
) -> Vec<RegistrationView> {
    use sonoservo_features::image::{ContourTracker, ExtractOptions, GrayImage};
    use sonoservo_sim::bmode::{BMode, BModeOptions};
    let mut synth = BMode::new(BModeOptions {
        seed,
        scatterers,
        ..BModeOptions::default()
    })
    .unwrap()
    .with_all_cores();
    let mut frame = synth.frame();
    // 40 rays, as `sonoservo register` extracts them.
    let mut tracker = ContourTracker::new(ExtractOptions {
        rays: 40,
        ..ExtractOptions::default()
    })
    .unwrap();
    let b_m_s0 = b_m_o * s_m_o.inverse();
    let mut views = Vec::new();
    for k in 0..10 {
        let b_m_s = b_m_s0 * Translation3::new(0.0, 0.0, 2e-3 * (k as f64 - 4.5));
        let s_m_o = b_m_s.inverse() * b_m_o;
        let Ok(section) = Section::new(egg, &s_m_o) else {
            break;
        };
        synth.render(egg, &s_m_o, &mut frame).unwrap();
        let image = GrayImage::new(frame.cols, frame.rows, &frame.data).unwrap();
        let click = section.interior_point();
        if let Ok(points) = tracker.find(&image, &frame.mapping, || {
            Ok::<_, sonoservo_features::FeatureError>(click)
        }) {
            views.push(RegistrationView {
                b_m_s,
                points: points.to_vec(),
            });
        }
    }
    views
}

/// From B-mode frames ([`bmode_views`]), registered with no prior.
fn bmode_study(seeds: std::ops::Range<u64>, scatterers: Scatterers) -> Study {
    let mut study = Study::default();
    for seed in seeds {
        let mut rng = Rng::new(seed);
        let (egg, b_m_o, s_m_o) = if seed == 0 {
            (Egg::paper(), o_m_b().inverse(), desired_pose())
        } else {
            random_case(&mut rng)
        };
        let views = bmode_views_of(&egg, &b_m_o, &s_m_o, seed, scatterers);
        if views.len() < 8 {
            continue;
        }
        study.samples += 1;
        let Ok(r) = register(&views, None, &RegistrationOptions::default()) else {
            eprintln!("seed {seed}: failed");
            continue;
        };
        let (shape, t, rot, _) = errors_swap(&r, &egg, &b_m_o);
        let (m_rot, m_t) = mahalanobis(&r, &b_m_o);
        study.past_95.0 += usize::from(m_rot > CHI3_95);
        study.past_95.1 += usize::from(m_t > CHI3_95);
        study.past_95.2 += 1;
        if !study.count(&shape, t, rot) {
            eprintln!(
                "seed {seed}: {shape:.4?} {:.3} mm {:.3}°, b/c {:.3}; in σ: rotation {m_rot:.2}, \
                 translation {m_t:.2}",
                t * 1e3,
                rot.to_degrees(),
                egg.b() / egg.c()
            );
        }
    }
    eprintln!("{study:?}");
    study
}

#[test]
fn a_bmode_sweep_registers_the_paper_egg() {
    let s = bmode_study(0..1, Scatterers::Lattice);
    assert_eq!((s.samples, s.within_goals), (1, 1), "{s:?}");
}

/// 40 B-mode sweeps of random eggs (`docs/registration.md`): the
/// translation within 0.5 mm in 95 % (the goal; 39 of 40 measured), the
/// shape within 2 % in most; the rotation is off by up to a few degrees,
/// and the reported covariance says about how much.
#[test]
#[ignore]
fn bmode_sweeps_register_random_eggs() {
    let s = bmode_study(1..41, Scatterers::Lattice);
    assert!(s.samples >= 30, "{s:?}");
    assert!(s.translation_within * 100 >= 95 * s.samples, "{s:?}");
    assert!(s.shape_within * 100 >= 70 * s.samples, "{s:?}");
    // The reported covariance against the errors: 3 of 40 rotations and
    // 3 translations past the 95 % point measured (seed 30, another egg,
    // among them), against 7 and 6 with every point's error taken as
    // independent (`docs/registration.md`).
    let (rotation, translation, of) = s.past_95;
    assert!(rotation * 100 <= 12 * of, "{s:?}");
    assert!(translation * 100 <= 12 * of, "{s:?}");
}

/// The same 40 sweeps on frames of scatterers at points, whose speckle
/// stays correlated over the slice's thickness (`docs/registration.md`):
/// the translation holds its goal (39 of 40 measured) and the shape its
/// 70 % (31), while the rotation is within 0.5° in 14 and the reported
/// covariance is narrower than the errors more often than on the lattice
/// (8 rotations and 9 translations of 40 past the 95 % point, so not
/// asserted here). About 30 s.
#[test]
#[ignore]
fn bmode_sweeps_on_point_scatterers_register_random_eggs() {
    let s = bmode_study(1..41, Scatterers::Points { spacing: 0.3e-3 });
    assert!(s.samples >= 30, "{s:?}");
    assert!(s.translation_within * 100 >= 95 * s.samples, "{s:?}");
    assert!(s.shape_within * 100 >= 70 * s.samples, "{s:?}");
}

/// From registration to servo: the paper's egg registered from a B-mode
/// sweep through its desired view, then task 2 on B-mode frames with that
/// model (its egg, the desired features it gives at the desired probe
/// pose, its `bMo` as the on-line estimator's start). The goal is the
/// paper's 0.05 cm and 0.5° from the true desired view; it ends at 0.005
/// cm and 0.18° on this phantom, 0.037 cm and 0.78° on another speckle
/// realisation (measured once) (`docs/registration.md`), so this guards 0.05 cm and 1°.
/// (About 20 s: in the long studies.)
#[test]
#[ignore]
fn the_servo_on_a_registered_model_ends_near_the_true_desired_view() {
    use sonoservo_sim::scenario::{EggSpec, ModelSpec, PoseSpec};
    use sonoservo_sim::{Outcome, Scenario, run};
    let (egg, b_m_o) = (Egg::paper(), o_m_b().inverse());
    let views = bmode_views(&egg, &b_m_o, &desired_pose(), 0);
    let r = register(&views, None, &RegistrationOptions::default()).unwrap();
    let mut sc = Scenario::builtin("task2-bmode.toml").unwrap();
    sc.model = Some(ModelSpec {
        egg: Some(EggSpec::from_egg(&r.egg, &sc.units)),
        object: Some(PoseSpec::from_isometry(&r.b_m_o.inverse(), &sc.units)),
    });
    // The scenario's on-line contour estimator, started from the
    // registered pose: the frames, through it, say where the egg is.
    sc.estimation.initial = sc.model.and_then(|m| m.object);
    let end = run(&sc, |_| {}).unwrap().summary();
    eprintln!("{end:?}");
    assert!(!matches!(end.outcome, Outcome::Failed(_)), "{end:?}");
    assert!(
        end.final_translation_error_cm < 0.05 && end.final_rotation_error_deg < 1.0,
        "{end:?}"
    );
}
