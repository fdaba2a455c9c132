//! The synthesised speckle under probe motion: it moves with the tissue
//! in the plane, and decorrelates as the plane leaves the slice it saw.
//! Measured on homogeneous speckle (the plane 10 cm from the egg), as the
//! envelope's correlation between two frames, the second one aligned on
//! the first by the in-plane motion (whole pixels).
//! `cargo test -p sonoservo-tests --test it bmode_motion -- --nocapture`
//! prints the values.

use nalgebra::{Isometry3, Translation3, Vector3};
use sonoservo_geometry::Egg;
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_tests::desired_pose;

fn far() -> Isometry3<f64> {
    Isometry3::from(Translation3::new(0.0, 0.0, 0.1)) * desired_pose()
}

fn envelope(b: &mut BMode, s_m_o: &Isometry3<f64>) -> Vec<f64> {
    let mut f = b.frame();
    b.render(&Egg::paper(), s_m_o, &mut f).unwrap();
    b.envelope().iter().map(|v| *v as f64).collect()
}

/// Pearson correlation of `a[r][c + dc]` with `b[r][c]` over the frame's
/// inner part.
fn correlation(a: &[f64], b: &[f64], (rows, cols): (usize, usize), dc: isize) -> f64 {
    let (mut pairs, margin) = (Vec::new(), 60isize);
    for r in 30..rows - 30 {
        for c in margin..cols as isize - margin {
            pairs.push((a[r * cols + (c + dc) as usize], b[r * cols + c as usize]));
        }
    }
    let n = pairs.len() as f64;
    let (ma, mb) = pairs
        .iter()
        .fold((0.0, 0.0), |(x, y), (a, b)| (x + a / n, y + b / n));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (a, b) in &pairs {
        sab += (a - ma) * (b - mb);
        saa += (a - ma).powi(2);
        sbb += (b - mb).powi(2);
    }
    sab / (saa * sbb).sqrt()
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
