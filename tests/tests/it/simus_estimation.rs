//! `bMo` from SIMUS frames of one egg at known probe poses: the sweep
//! (`tests/data/simus/sweep-*`, parallel planes 1 mm apart, the contours
//! tracked along it) and the same egg from other orientations (`tilt-*`,
//! each contour from a seed). The on-line estimator (the egg known) from
//! starts off the truth, and the registration (the egg's shape too, from
//! its own start); beside them, our synthesiser's frames of the same views.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sonoservo_estimation::{
    EstimatorOptions, OnlineContourEstimator, RegistrationOptions, RegistrationView, register,
};
use sonoservo_features::image::{ExtractOptions, GrayImage};
use sonoservo_geometry::{Egg, Section};
use sonoservo_sim::Rng;
use sonoservo_sim::bmode::BModeOptions;

use crate::registration::errors_swap;
use crate::simus::{SimusFrame, SimusSet, simus_set};
use crate::simus_speckle::{matched_to, rendered};

/// Where the egg sits in the robot's base: the probe was at
/// `bMs = bMo·sMo⁻¹` for each frame's `sMo`.
fn b_m_o() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.01, -0.02, 0.005),
        UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
    )
}

/// Where the contours come from.
#[derive(Clone, Copy)]
enum Source {
    /// The exact sections, 20 points each, with uniform noise of this
    /// many pixels (of the frame) per coordinate, seeded: the control,
    /// and the floor of these views' geometry at a given noise.
    Exact(f64),
    /// The SIMUS frames of a set.
    Simus(SimusSet),
    /// Our frames of the same views.
    Ours(BModeOptions),
}

/// The sweep's and the tilts' views and each one's contour, with the
/// probe pose `bMs`.
fn views(source: Source) -> (Egg, Vec<RegistrationView>) {
    let set = match source {
        Source::Simus(set) => set,
        _ => SimusSet::WholeAperture,
    };
    let frames: Vec<SimusFrame> = simus_set(set)
        .into_iter()
        .filter(|f| f.base().starts_with("sweep-") || f.base().starts_with("tilt-"))
        .map(|f| match source {
            Source::Ours(opts) => rendered(&f, opts),
            _ => f,
        })
        .collect();
    let mut tracker = crate::simus::tracker(ExtractOptions::weak_edges().weak_edge_db);
    let mut rng = Rng::new(25);
    let views = frames
        .iter()
        .map(|frame| {
            if frame.base().starts_with("tilt-") {
                tracker.forget();
            }
            let image = GrayImage::new(frame.width, frame.height, &frame.data).unwrap();
            let section = Section::new(&frame.egg, &frame.s_m_o).unwrap();
            let points = match source {
                Source::Exact(noise) => {
                    let px = noise * frame.mapping.sx().abs();
                    let mut jitter = || rng.range(-px, px);
                    let points = section.contour(20, None).unwrap().positions();
                    points
                        .into_iter()
                        .map(|p| p + nalgebra::Vector2::new(jitter(), jitter()))
                        .collect()
                }
                _ => tracker
                    .find(&image, &frame.mapping, || {
                        Ok::<_, sonoservo_features::FeatureError>(section.interior_point())
                    })
                    .unwrap()
                    .to_vec(),
            };
            RegistrationView {
                b_m_s: b_m_o() * frame.s_m_o.inverse(),
                points,
            }
        })
        .collect();
    (frames[0].egg, views)
}

/// The error (mm, degrees) of an estimate of `bMo`.
fn error(estimate: &Isometry3<f64>) -> (f64, f64) {
    let d = estimate.inverse() * b_m_o();
    (
        d.translation.vector.norm() * 1e3,
        d.rotation.angle().to_degrees(),
    )
}

/// The on-line estimator over every view from `b_m_o0`: the window holds
/// as many images as there are views, and the views are fed round and
/// round, 20 times, so that each update fits all of them (repeating one
/// view would push the others out of the window, and one plane does not
/// fix a pose).
fn online(egg: Egg, views: &[RegistrationView], b_m_o0: &Isometry3<f64>) -> (f64, f64) {
    let opts = EstimatorOptions {
        window: views.len(),
        huber: Some(0.05e-3),
        ..EstimatorOptions::default()
    };
    let mut estimator = OnlineContourEstimator::new(egg, b_m_o0, 20, opts).unwrap();
    for v in views.iter().cycle().take(20 * views.len()) {
        estimator.update(&v.b_m_s.inverse(), &v.points).unwrap();
    }
    error(&estimator.estimate())
}

/// From exact contours both recover `bMo` (a check of the views' poses
/// and of the symmetries the errors are taken over). From the frames'
/// contours the goal's position (0.5 mm) is met, from both sets, on line
/// and registered; its orientation (0.5°) is not: the frames' points
/// scatter by about a pixel, with errors correlated along each contour,
/// and end 1.0–2.7° off, where the same exact contours with ±1 px of
/// independent noise end 0.41° off on line (`docs/simus.md` has the
/// numbers). Asserted: both starts of the on-line estimator end at one
/// estimate; the SIMUS errors under 0.5 mm, and under 3° (a guard at the
/// measured state, not the goal).
#[test]
fn b_m_o_from_simus_frames() {
    let offs = [(1e-3, 2.0f64), (3e-3, 5.0)].map(|(dt, dr)| {
        Isometry3::from_parts(
            Translation3::from(Vector3::new(1.0, -1.0, 1.0).normalize() * dt),
            UnitQuaternion::from_scaled_axis(
                Vector3::new(1.0, 1.0, -1.0).normalize() * dr.to_radians(),
            ),
        )
    });
    for (what, source) in [
        ("exact contours", Source::Exact(0.0)),
        ("exact contours, ±1 px", Source::Exact(1.0)),
        ("SIMUS", Source::Simus(SimusSet::WholeAperture)),
        ("SIMUS, dynamic aperture", Source::Simus(SimusSet::Dynamic)),
        ("ours, default", Source::Ours(BModeOptions::default())),
        (
            "ours, task2-bmode-simus",
            Source::Ours(matched_to(SimusSet::WholeAperture).1),
        ),
        (
            "ours, task2-bmode-simus-dynamic",
            Source::Ours(matched_to(SimusSet::Dynamic).1),
        ),
    ] {
        let (egg, views) = views(source);
        let ends: Vec<(f64, f64)> = offs
            .iter()
            .map(|off| {
                let (t, r) = online(egg, &views, &(b_m_o() * off));
                println!(
                    "{what}, {} frames, on-line from {:.0} mm and {:.0}° off: bMo within {t:.3} mm, {r:.3}°",
                    views.len(),
                    off.translation.vector.norm() * 1e3,
                    off.rotation.angle().to_degrees()
                );
                (t, r)
            })
            .collect();
        let reg = register(&views, None, &RegistrationOptions::default()).unwrap();
        // Over the egg's equivalent descriptions of one surface.
        let (shape, t, r, _) = errors_swap(&reg, &egg, &b_m_o());
        let (t, r) = (t * 1e3, r.to_degrees());
        println!(
            "{what}, registered: bMo within {t:.3} mm, {r:.3}°; a, b, c, d within {:.1}, {:.1}, {:.1}, {:.1} %; {} weak directions",
            shape[0] * 100.0,
            shape[1] * 100.0,
            shape[2] * 100.0,
            shape[3] * 100.0,
            reg.weak.len()
        );
        let (t0, r0) = ends[0];
        assert!(
            ends.iter()
                .all(|(t, r)| (t - t0).abs() < 0.01 && (r - r0).abs() < 0.01),
            "{what}: the starts end apart: {ends:?}"
        );
        match source {
            Source::Exact(0.0) => {
                assert!(t0 < 1e-3 && r0 < 1e-2 && t < 1e-3 && r < 1e-2, "{what}")
            }
            Source::Exact(_) => {}
            Source::Simus(_) => assert!(t0 < 0.5 && r0 < 3.0 && t < 0.5 && r < 3.0, "{what}"),
            Source::Ours(_) => {}
        }
    }
}
