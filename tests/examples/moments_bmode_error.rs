//! How the moments' error on B-mode frames changes with the probe's pose:
//! at the desired views of the moments study's first lesions (seed 2010),
//! the contour is tracked (until it settles, as the desired view is
//! recorded) in frames at the view and at the view moved out of its plane
//! (along the probe's z) or across it (along x), and its ten moments are
//! compared with the true section's at the same pose. The error is whitened
//! as the servo's weighted phase whitens it (`WeightedMoments`, σ = 0.1 mm
//! per point coordinate). Its change from the error at the view itself is
//! what the features tell a servo there beyond the true offset, read as
//! the pose that change reports, `(W·L_m)⁺·(r − r(view))`. A calibration
//! row gives the same for the exact contour with ±0.1 mm of uniform noise.
//!
//! `cargo run --release -p sonoservo-tests --example moments_bmode_error [DRAWS] [points]`
//! (default 24 draws, about 20 s; `points`: the frames of scatterers at
//! points, 0.3 mm cells, whose speckle stays correlated over the slice's
//! thickness, about 12 times slower).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use nalgebra::{Isometry3, SVector, Translation3};
use sonoservo_features::moments::N_MOMENTS;
use sonoservo_interaction::moments::WeightedMoments;
use sonoservo_sim::bmode::{BMode, BModeOptions, Scatterers};
use sonoservo_tests::Rng;
use sonoservo_tests::moments_bmode::settled;
use sonoservo_tests::moments_loop::{Kind, RAYS, draw, start};

type Residual = SVector<f64, N_MOMENTS>;

fn main() {
    let draws: usize = std::env::args()
        .nth(1)
        .map_or(Ok(24), |s| s.parse())
        .expect("DRAWS: an integer");
    let scatterers = match std::env::args().nth(2).as_deref() {
        Some("points") => Scatterers::Points { spacing: 0.3e-3 },
        None => Scatterers::Lattice,
        Some(other) => panic!("{other}: the second argument is `points` or nothing"),
    };
    let mut rng = Rng::new(2010);
    let mut bm = BMode::new(BModeOptions {
        scatterers,
        ..BModeOptions::default()
    })
    .unwrap()
    .with_all_cores();
    // Offsets of the probe (m) in its own frame: out of the plane, across it.
    let offsets: Vec<(&str, f64)> = [0.0, 0.1, 0.2, 0.4, 0.8, 1.6, 3.2]
        .iter()
        .map(|&z| ("z", z * 1e-3))
        .chain([0.1, 0.4, 1.6].iter().map(|&x| ("x", x * 1e-3)))
        .collect();
    // Per offset, by draw: the residual, its change from the view's, the
    // pose that change reports (m, rad) and the contour's RMS distance to
    // the section (m).
    let mut r_at: Vec<Vec<Residual>> = vec![Vec::new(); offsets.len()];
    let mut pose_at: Vec<Vec<(f64, f64)>> = vec![Vec::new(); offsets.len()];
    let mut rms_at: Vec<Vec<f64>> = vec![Vec::new(); offsets.len()];
    let mut dr_at: Vec<Vec<Residual>> = vec![Vec::new(); offsets.len()];
    let mut calib = Vec::new();
    // The pose the B-mode contour's error reports at the view (mm, °).
    let mut at_view = Vec::new();
    // The share of the contour's signed error in its harmonics 0–3 along
    // the contour (what moments of order ≤ 3 see most), at the view.
    let (mut low_bmode, mut low_noise) = (Vec::new(), Vec::new());
    let mut noise = Rng::new(99);
    let mut used = 0;
    while used < draws {
        let (body, view) = draw(&mut rng, Kind::Harmonic).unwrap();
        // The study's start, drawn to keep the draws in step.
        let _ = start(&mut rng, 0.02, 20f64.to_radians());
        let b_m_s_star = view.inverse();
        let mut row = Vec::new();
        for &(axis, o) in &offsets {
            let shift = if axis == "z" {
                Translation3::new(0.0, 0.0, o)
            } else {
                Translation3::new(o, 0.0, 0.0)
            };
            let b_m_s: Isometry3<f64> = b_m_s_star * shift;
            let Some((m, points, truth)) = settled(&body, &b_m_s.inverse(), &mut bm, RAYS) else {
                break;
            };
            let section = sonoservo_sim::moments::section_exact(&body, &b_m_s.inverse(), RAYS)
                .map(|(_, c)| c)
                .unwrap();
            let signed = signed_errors(&section, &points);
            let rms = (signed.iter().map(|d| d * d).sum::<f64>() / signed.len() as f64).sqrt();
            if o == 0.0 {
                low_bmode.push(low_share(&signed));
            }
            let exact = section.points.clone();
            let w =
                WeightedMoments::new(&exact, &truth.moments, &truth.moment_matrix, 1e-4).unwrap();
            let r = w.residual(&m);
            let wl = w.whiten(&truth.moment_matrix);
            // The error against the one at the view itself: what the
            // features tell a servo there beyond the true offset.
            let r0 = row
                .first()
                .map_or(r, |f: &(Residual, Residual, (f64, f64), f64)| f.0);
            let d = wl.svd(true, true).solve(&(r - r0), 1e-12).unwrap();
            let reported = (d.fixed_rows::<3>(0).norm(), d.fixed_rows::<3>(3).norm());
            row.push((r, r - r0, reported, rms));
            if o == 0.0 {
                let x = wl.svd(true, true).solve(&r, 1e-12).unwrap();
                at_view.push((
                    x.fixed_rows::<3>(0).norm() * 1e3,
                    x.fixed_rows::<3>(3).norm().to_degrees(),
                ));
                // The calibration: the exact contour with uniform noise of
                // ±0.1 mm per coordinate.
                let noisy: Vec<_> = exact
                    .iter()
                    .map(|p| {
                        p + nalgebra::Vector2::new(
                            noise.range(-1e-4, 1e-4),
                            noise.range(-1e-4, 1e-4),
                        )
                    })
                    .collect();
                low_noise.push(low_share(&signed_errors(&section, &noisy)));
                let mn = sonoservo_features::moments::Moments::of_polygon(&noisy).unwrap();
                let rn = w.residual(&mn);
                let xn = wl.svd(true, true).solve(&rn, 1e-12).unwrap();
                calib.push((
                    rn.norm(),
                    xn.fixed_rows::<3>(0).norm() * 1e3,
                    xn.fixed_rows::<3>(3).norm().to_degrees(),
                ));
            }
        }
        if row.len() < offsets.len() {
            continue;
        }
        for (k, (r, dr, p, d)) in row.into_iter().enumerate() {
            r_at[k].push(r);
            dr_at[k].push(dr);
            pose_at[k].push(p);
            rms_at[k].push(d);
        }
        used += 1;
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "{used} lesions. The calibration, the exact contour with ±0.1 mm uniform noise per coordinate: median ‖r‖ {:.2}, pose {:.2} mm, {:.2}°",
        med(calib.iter().map(|c| c.0).collect()),
        med(calib.iter().map(|c| c.1).collect()),
        med(calib.iter().map(|c| c.2).collect())
    );
    println!(
        "B-mode at the view: median ‖r‖ {:.2}, pose {:.2} mm, {:.2}°",
        med(r_at[0].iter().map(|r| r.norm()).collect()),
        med(at_view.iter().map(|c: &(f64, f64)| c.0).collect()),
        med(at_view.iter().map(|c| c.1).collect())
    );
    for (name, shares) in [("B-mode", &low_bmode), ("the noisy contour", &low_noise)] {
        let by = |k: usize| med(shares.iter().map(|s: &[f64; 4]| s[k]).collect());
        println!(
            "{name}: median share of the contour's signed error in its harmonics 0-3 along the contour {:.2} (0: {:.2}, 1: {:.2}, 2: {:.2}, 3: {:.2})",
            med(shares.iter().map(|s| s.iter().sum()).collect()),
            by(0),
            by(1),
            by(2),
            by(3)
        );
    }
    println!(
        "| probe offset | contour's RMS distance to the section | median ‖r‖ | median cosine of r with r at the view | median ‖r − r(view)‖ | median pose that reports |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    for (k, &(axis, o)) in offsets.iter().enumerate() {
        let cosines = r_at[k]
            .iter()
            .zip(&r_at[0])
            .map(|(a, b)| a.dot(b) / (a.norm() * b.norm()))
            .collect();
        println!(
            "| {axis} {:.1} mm | {:.3} mm | {:.2} | {:.2} | {:.2} | {:.2} mm, {:.2}° |",
            o * 1e3,
            med(rms_at[k].clone()) * 1e3,
            med(r_at[k].iter().map(|r| r.norm()).collect()),
            med(cosines),
            med(dr_at[k].iter().map(|r| r.norm()).collect()),
            med(pose_at[k].iter().map(|p| p.0 * 1e3).collect()),
            med(pose_at[k].iter().map(|p| p.1.to_degrees()).collect()),
        );
    }
}

/// Each point's signed distance to the section (m, negative inside).
fn signed_errors(
    section: &sonoservo_sim::moments::Contour,
    points: &[nalgebra::Point2<f64>],
) -> Vec<f64> {
    points
        .iter()
        .map(|p| {
            let d = section.edge_distance(p);
            if section.contains(p) { -d } else { d }
        })
        .collect()
}

/// The shares of `d`'s energy (its points taken as equally spaced around
/// the contour) in the harmonics 0, 1, 2 and 3 (each with its negative).
fn low_share(d: &[f64]) -> [f64; 4] {
    let n = d.len() as f64;
    let total: f64 = d.iter().map(|v| v * v).sum::<f64>() * n;
    let mut share = [0.0; 4];
    for k in -3i32..=3 {
        let (mut re, mut im) = (0.0, 0.0);
        for (j, v) in d.iter().enumerate() {
            let a = 2.0 * std::f64::consts::PI * f64::from(k) * j as f64 / n;
            re += v * a.cos();
            im -= v * a.sin();
        }
        share[k.unsigned_abs() as usize] += (re * re + im * im) / total;
    }
    share
}
