//! The features layer against the exact geometry.

use nalgebra::Point2;
use proptest::prelude::*;
use sonoservo_features::{
    Features, GradientForm, GradientOneOptions, algebraic_fit, convert_length_unit, features,
    gradient_one_fit, gradient_one_fit_ordered,
};
use sonoservo_geometry::{Egg, Section};
use sonoservo_tests::{DESIRED_FEATURES_CM, Rng, cutting_pose, desired_pose, egg_and_cutting_pose};

#[test]
fn check_value_at_the_desired_pose() {
    let section = Section::new(&Egg::paper(), &desired_pose()).unwrap();
    let s = convert_length_unit(&features(section.cubic()).unwrap(), 0.01);
    for (k, want) in DESIRED_FEATURES_CM.iter().enumerate() {
        assert!(
            (s[k] - want).abs() <= 1e-6,
            "feature {k}: {} vs {want}",
            s[k]
        );
    }
}

fn rel(a: &Features, b: &Features) -> f64 {
    (a - b).norm() / b.norm()
}

proptest! {
    #![proptest_config(sonoservo_tests::config(256))]

    /// Gradient-one on 20 exact contour points recovers s to 1e-6 relative,
    /// with exact normals and with normals estimated from the ordered points.
    #[test]
    fn gradient_one_recovers_exact_features((e, m) in egg_and_cutting_pose()) {
        let section = Section::new(&e, &m).unwrap();
        let truth = features(section.cubic()).unwrap();
        let c = section.contour(20, None).unwrap();
        let pts: Vec<_> = c.points.iter().map(|p| p.point).collect();
        let nrm: Vec<_> = c.points.iter().map(|p| p.normal).collect();
        let opts = GradientOneOptions::default();
        let with_normals = features(&gradient_one_fit(&pts, &nrm, &opts).unwrap().cubic).unwrap();
        prop_assert!(rel(&with_normals, &truth) < 1e-6, "{}", rel(&with_normals, &truth));
        let ordered = features(&gradient_one_fit_ordered(&pts, &opts).unwrap().cubic).unwrap();
        prop_assert!(rel(&ordered, &truth) < 1e-6, "{}", rel(&ordered, &truth));
    }

    /// The algebraic baseline on the paper's egg. (On near-elliptic eggs its
    /// null vector is less well separated than Gradient-one's solution: at
    /// `a = b = 1, c = 1.7, d = 0.2` cm it reaches only 1.7e-6.)
    #[test]
    fn algebraic_fit_recovers_exact_features(m in cutting_pose(Egg::paper())) {
        let section = Section::new(&Egg::paper(), &m).unwrap();
        let truth = features(section.cubic()).unwrap();
        let c = section.contour(20, None).unwrap();
        let pts: Vec<_> = c.points.iter().map(|p| p.point).collect();
        let alg = features(&algebraic_fit(&pts).unwrap().cubic).unwrap();
        prop_assert!(rel(&alg, &truth) < 1e-6, "{}", rel(&alg, &truth));
    }
}

/// Feature error of fits to 20 contour points perturbed by ±1 px (uniform in
/// each coordinate, 1 px = 0.01 cm), over 400 seeded trials at the desired
/// pose, as ‖Δs‖ in the paper's cm units (‖s*‖ = 45.6).
fn noisy_errors(fit: impl Fn(&[Point2<f64>]) -> Option<Features>) -> Vec<f64> {
    let section = Section::new(&Egg::paper(), &desired_pose()).unwrap();
    let truth = convert_length_unit(&features(section.cubic()).unwrap(), 0.01);
    let contour = section.contour(20, None).unwrap();
    let mut rng = Rng::new(2006);
    let mut errs: Vec<f64> = (0..400)
        .map(|_| {
            let noisy: Vec<_> = contour
                .points
                .iter()
                .map(|p| {
                    Point2::new(
                        p.point.x + rng.range(-1e-4, 1e-4),
                        p.point.y + rng.range(-1e-4, 1e-4),
                    )
                })
                .collect();
            fit(&noisy).map_or(f64::INFINITY, |s| {
                (convert_length_unit(&s, 0.01) - truth).norm()
            })
        })
        .collect();
    errs.sort_by(f64::total_cmp);
    errs
}

/// The measured distribution (seed 2006 of `sonoservo_sim::Rng`, 400
/// trials): Gradient-one (default options) median 4.0, 90th percentile 8.7,
/// the feature noise of several units that SPEC.md warns of; the algebraic
/// baseline median 4.0, p90 8.8; Tasdizen's full form with μ = 1 median 861
/// (its bias). The bounds are the measured values with a margin for the
/// sampling spread, both ways: more error means the fit got worse, much less
/// means the noise was not applied.
#[test]
fn gradient_one_under_one_pixel_noise() {
    let opts = GradientOneOptions::default();
    let errs = noisy_errors(|p| features(&gradient_one_fit_ordered(p, &opts).ok()?.cubic).ok());
    let (median, p90) = (errs[200], errs[360]);
    println!("gradient-one ±1 px: median {median:.3}, p90 {p90:.3}");
    assert!((3.4..4.6).contains(&median), "median {median}");
    assert!((7.5..10.5).contains(&p90), "p90 {p90}");
    assert!(errs.iter().all(|e| e.is_finite()), "every fit succeeded");

    let alg = noisy_errors(|p| features(&algebraic_fit(p).ok()?.cubic).ok());
    println!(
        "algebraic ±1 px: median {:.3}, p90 {:.3}",
        alg[200], alg[360]
    );
    assert!(
        (3.3..4.5).contains(&alg[200]),
        "algebraic median {}",
        alg[200]
    );

    let full = GradientOneOptions {
        mu: 1.0,
        form: GradientForm::Full,
        ..opts
    };
    let biased = noisy_errors(|p| features(&gradient_one_fit_ordered(p, &full).ok()?.cubic).ok());
    println!("full form, mu = 1, ±1 px: median {:.3}", biased[200]);
    assert!(
        biased[200] > 300.0,
        "the full form's bias at mu = 1: {}",
        biased[200]
    );
}
