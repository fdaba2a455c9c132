//! The synthesised speckle under probe motion: it moves with the tissue
//! in the plane, and decorrelates as the plane leaves the slice it saw:
//! within a spacing for the lattice, over the slice's thickness for the
//! points model, as the elevation profile's overlap predicts.
//! Measured on homogeneous speckle (the plane 10 cm from the egg), as the
//! envelope's correlation between two frames, the second one aligned on
//! the first by the in-plane motion (whole pixels).
//! `cargo test -p sonoservo-tests --test it bmode_motion -- --nocapture`
//! prints the values.

use nalgebra::{Isometry3, Translation3, Vector3};
use sonoservo_geometry::Egg;
use sonoservo_sim::bmode::{BMode, BModeOptions, Scatterers};
use sonoservo_tests::desired_pose;
use sonoservo_tests::speckle::shifted_correlation as correlation;

fn far() -> Isometry3<f64> {
    Isometry3::from(Translation3::new(0.0, 0.0, 0.1)) * desired_pose()
}

fn envelope(b: &mut BMode, s_m_o: &Isometry3<f64>) -> Vec<f64> {
    let mut f = b.frame();
    b.render(&Egg::paper(), s_m_o, &mut f).unwrap();
    b.envelope().iter().map(|v| *v as f64).collect()
}

/// The probe moved by `d` in its own frame: `s'Mo = T(−d)·sMo`.
fn moved(d: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from(Translation3::from(-d)) * far()
}

#[test]
fn speckle_moves_with_the_tissue_in_the_plane() {
    let opts = BModeOptions::default();
    let mut b = BMode::new(opts).unwrap();
    let dims = (opts.rows, opts.cols);
    let sx = b.mapping().sx();
    let a = envelope(&mut b, &far());
    // Whole-pixel lateral shifts: the tissue's scatterers land on the
    // same samples, so the speckle follows the probe.
    let mut rho = Vec::new();
    for k in [1isize, 5, 20] {
        let moved = envelope(&mut b, &moved(Vector3::new(k as f64 * sx, 0.0, 0.0)));
        rho.push((k, correlation(&a, &moved, dims, k)));
    }
    println!("lateral shift (px, correlation): {rho:?}");
    for (k, r) in rho {
        assert!(r >= 0.95, "a shift of {k} px: correlation {r}");
    }
    // Unaligned, the frames are different speckle (beyond the lateral
    // PSF's reach: σ is 3.8 px).
    let moved = envelope(&mut b, &moved(Vector3::new(20.0 * sx, 0.0, 0.0)));
    let unaligned = correlation(&a, &moved, dims, 0);
    println!("unaligned: {unaligned}");
    assert!(unaligned.abs() < 0.3, "unaligned correlation {unaligned}");
}

#[test]
fn speckle_decorrelates_out_of_plane() {
    let opts = BModeOptions::default();
    let mut b = BMode::new(opts).unwrap();
    let dims = (opts.rows, opts.cols);
    let a = envelope(&mut b, &far());
    let mut curve = Vec::new();
    for mm in [0.01, 0.05, 0.2, 1.0, 3.0] {
        let moved = envelope(&mut b, &moved(Vector3::new(0.0, 0.0, mm * 1e-3)));
        curve.push((mm, correlation(&a, &moved, dims, 0)));
    }
    println!("elevation shift (mm, correlation): {curve:?}");
    // Each elevation sample takes the one lattice node it falls in, so the
    // speckle decorrelates within a lattice spacing (0.05 mm): half at
    // 10 µm, gone at 50 µm. Physical speckle decorrelates over the slice
    // thickness (σ 0.8 mm); docs/bmode.md states the difference. These
    // bounds hold the model's behaviour, whatever the kernels' speed.
    assert!((0.3..=0.7).contains(&curve[0].1), "10 µm: {curve:?}");
    for (mm, rho) in &curve[1..] {
        assert!(rho.abs() <= 0.1, "{mm} mm: {curve:?}");
    }
}

fn points() -> BModeOptions {
    BModeOptions {
        scatterers: Scatterers::Points { spacing: 0.3e-3 },
        ..BModeOptions::default()
    }
}

/// The envelopes' correlation coefficient of two circular Gaussian fields
/// whose complex correlation has modulus² `c`:
/// `(π/4)(₂F₁(−½, −½; 1; c) − 1) / (1 − π/4)` (Goodman, *Speckle
/// phenomena in optics*, 2007, §3.4).
fn envelope_correlation(c: f64) -> f64 {
    let (mut term, mut f) = (1.0, 1.0);
    for n in 0..200 {
        let a = -0.5 + n as f64;
        term *= a * a / ((n + 1) as f64).powi(2) * c;
        f += term;
    }
    std::f64::consts::FRAC_PI_4 * (f - 1.0) / (1.0 - std::f64::consts::FRAC_PI_4)
}

#[test]
fn point_speckle_decorrelates_as_the_elevation_profiles_overlap() {
    let opts = points();
    let sigma = opts.elevation_sigma;
    let mut b = BMode::new(opts).unwrap().with_all_cores();
    let dims = (opts.rows, opts.cols);
    let a = envelope(&mut b, &far());
    // A Gaussian profile of σ shifted by δ overlaps itself by
    // exp(−δ²/4σ²): the fields' complex correlation.
    let mut worst: f64 = 0.0;
    for mm in [0.05, 0.2, 0.4, 0.8, 1.6, 3.0] {
        let moved = envelope(&mut b, &moved(Vector3::new(0.0, 0.0, mm * 1e-3)));
        let rho = correlation(&a, &moved, dims, 0);
        let delta = mm * 1e-3;
        let want = envelope_correlation((-delta * delta / (2.0 * sigma * sigma)).exp());
        println!("elevation {mm} mm: correlation {rho:.3}, the profiles' {want:.3}");
        worst = worst.max((rho - want).abs());
    }
    // Measured 0.008 at 1.6 mm; the estimate's own spread over this
    // frame's some 10⁴ independent speckle cells is about 0.01.
    assert!(worst < 0.025, "worst departure {worst}");
}

#[test]
fn point_speckle_moves_with_the_tissue_in_the_plane() {
    let opts = points();
    let mut b = BMode::new(opts).unwrap().with_all_cores();
    let dims = (opts.rows, opts.cols);
    let sx = b.mapping().sx();
    let a = envelope(&mut b, &far());
    for k in [1isize, 20] {
        let moved = envelope(&mut b, &moved(Vector3::new(k as f64 * sx, 0.0, 0.0)));
        let (aligned, unaligned) = (
            correlation(&a, &moved, dims, k),
            correlation(&a, &moved, dims, 0),
        );
        println!("lateral {k} px: aligned {aligned:.4}, unaligned {unaligned:.3}");
        assert!(aligned >= 0.99, "{k} px: {aligned}");
        if k == 20 {
            assert!(unaligned.abs() < 0.3, "{unaligned}");
        }
    }
    // A fraction of a pixel moves the scatterers within the PSF (σ 3.8
    // px laterally): the speckle barely changes (measured 0.998 and
    // 0.990), where the lattice's nearest nodes change (0.10 and 0.01).
    for k in [0.25, 0.5] {
        let moved = envelope(&mut b, &moved(Vector3::new(k * sx, 0.0, 0.0)));
        let rho = correlation(&a, &moved, dims, 0);
        println!("lateral {k} px, as it is: {rho:.3}");
        assert!(rho >= 0.98, "{k} px: {rho}");
    }
}

/// A convex array turned about its centre of curvature by whole beams sees
/// the same scatterers along other beams: the speckle shifts by as many
/// beams (the envelope is the beams' grid).
#[test]
fn point_speckle_turns_with_a_convex_array() {
    use nalgebra::UnitQuaternion;
    let c = sonoservo_sim::bmode::ConvexArray::default();
    let opts = BModeOptions {
        convex: Some(c),
        ..points()
    };
    let d_theta = c.sector / (opts.cols - 1) as f64;
    let mut b = BMode::new(opts).unwrap().with_all_cores();
    let dims = (opts.rows, opts.cols);
    let a = envelope(&mut b, &far());
    for k in [1isize, 5] {
        let about = Translation3::new(0.0, c.radius, 0.0);
        let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, k as f64 * d_theta);
        let s_m_s2 = about * turn * about.inverse();
        let turned = envelope(&mut b, &(s_m_s2.inverse() * far()));
        let rho = correlation(&a, &turned, dims, k);
        println!("turned {k} beams: correlation {rho:.4}");
        assert!(rho >= 0.99, "{k} beams: {rho}");
    }
}
