//! How well one frame's contour pins the pose, on the moments study's
//! lesions (seed 2010) at their desired views: the spread of the pose
//! that the six invariants, the ten weighted moments and the contour
//! itself (the Cramér–Rao bound) determine, to first order, when each of
//! the 60 contour points moves by uniform noise within ±0.1 mm per
//! coordinate. The invariants' spread is also drawn by Monte Carlo (200
//! frames), to check the first order. `docs/moments.md` holds the table.
//!
//! `cargo run --release -p sonoservo-tests --example moments_noise_floor`
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use nalgebra::{Matrix6, Point2, Vector3, Vector6};
use sonoservo_features::moments::{
    Moments, moment_features, moment_features_jacobian, polygon_moment_covariance, recentring,
};
use sonoservo_geometry::shape::section_samples;
use sonoservo_interaction::moments::{WeightedMoments, moment_interaction};
use sonoservo_sim::moments::Body;
use sonoservo_tests::Rng;
use sonoservo_tests::moments_loop::{Kind, Noise, RAYS, draw, measure, start};

/// √(trace) of the translation and rotation blocks: mm, degrees.
fn spread(cov: &Matrix6<f64>) -> (f64, f64) {
    let t = (cov[(0, 0)] + cov[(1, 1)] + cov[(2, 2)]).sqrt() * 1e3;
    let r = (cov[(3, 3)] + cov[(4, 4)] + cov[(5, 5)])
        .sqrt()
        .to_degrees();
    (t, r)
}

fn main() {
    let half = 1e-4;
    let sigma = half / 3f64.sqrt();
    let mut rng = Rng::new(2010);
    let mut noise = Noise {
        half,
        rng: Rng::new(99),
    };
    let mut rows = Vec::new();
    println!("pose spread from one frame, ±0.1 mm per point (translation mm, rotation °):");
    println!("invariants | invariants (Monte Carlo) | weighted moments | Cramér–Rao bound");
    for _ in 0..60 {
        let Some((body, view)) = draw(&mut rng, Kind::Harmonic) else {
            continue;
        };
        // The study's start, drawn to keep the draws in step.
        let d = start(&mut rng, 0.02, 20f64.to_radians());
        if measure(&body, &(d * view)).is_none() {
            continue;
        }
        let Body::Shape(shape) = &body else { continue };
        let cut = section_samples(shape, &view, RAYS).unwrap();
        let points: Vec<Point2<f64>> = cut.samples.iter().map(|s| s.point).collect();
        let m = Moments::of_polygon(&points).unwrap();
        let lm = moment_interaction(&m, &cut.samples).unwrap();
        // The moments' covariance about the origin: T⁻¹·Σ'·T⁻ᵀ.
        let (c, rho) = (m.centroid(), m.area().sqrt());
        let t_inv = recentring(c, rho).try_inverse().unwrap();
        let cov_m =
            t_inv * polygon_moment_covariance(&points, c, rho, sigma).unwrap() * t_inv.transpose();
        // The invariants: δp = L_s⁻¹·J·δm.
        let (s0, j) = moment_features_jacobian(&m).unwrap();
        let Some(ls_inv) = (j * lm).try_inverse() else {
            continue;
        };
        let g = ls_inv * j;
        let inv = spread(&(g * cov_m * g.transpose()));
        let mut mc = Matrix6::zeros();
        for _ in 0..200 {
            let noisy: Vec<_> = points.iter().map(|p| p + noise.draw()).collect();
            let dp =
                ls_inv * (moment_features(&Moments::of_polygon(&noisy).unwrap()).unwrap() - s0);
            mc += dp * dp.transpose() / 200.0;
        }
        let inv_mc = spread(&mc);
        // The weighted moments: (L̃ᵀL̃)⁻¹, L̃ whitened with the true noise.
        let w = WeightedMoments::new(&points, &m, &lm, sigma).unwrap();
        let l = w.whiten(&lm);
        let gls = spread(&(l.transpose() * l).try_inverse().unwrap());
        // The bound: each point's normal displacement is [N; p × N]ᵀ·v / |N_xy|.
        let mut info = Matrix6::zeros();
        for s in &cut.samples {
            let n = s.normal;
            let p = Vector3::new(s.point.x, s.point.y, 0.0);
            let w = p.cross(&n);
            let row = Vector6::new(n.x, n.y, n.z, w.x, w.y, w.z) / n.xy().norm();
            info += row * row.transpose() / (sigma * sigma);
        }
        let bound = spread(&info.try_inverse().unwrap());
        println!(
            "{:7.3} {:7.2} | {:7.3} {:7.2} | {:7.3} {:7.2} | {:7.3} {:7.2}",
            inv.0, inv.1, inv_mc.0, inv_mc.1, gls.0, gls.1, bound.0, bound.1
        );
        rows.push([inv, inv_mc, gls, bound]);
    }
    let mut ratio: Vec<f64> = rows.iter().map(|r| r[2].1 / r[3].1).collect();
    ratio.sort_by(f64::total_cmp);
    println!(
        "weighted moments / bound, rotation, per lesion: min {:.3}, median {:.3}, max {:.3}",
        ratio[0],
        ratio[ratio.len() / 2],
        ratio[ratio.len() - 1]
    );
    let names = [
        "invariants",
        "invariants (Monte Carlo)",
        "weighted moments",
        "Cramér–Rao bound",
    ];
    println!("over {} lesions:", rows.len());
    for (k, name) in names.iter().enumerate() {
        let mut t: Vec<f64> = rows.iter().map(|r| r[k].0).collect();
        let mut r: Vec<f64> = rows.iter().map(|r| r[k].1).collect();
        t.sort_by(f64::total_cmp);
        r.sort_by(f64::total_cmp);
        let (n, p90) = (t.len(), t.len() * 9 / 10);
        println!(
            "{name}: median {:.3} mm {:.2}°, 90th percentile {:.3} mm {:.2}°",
            t[n / 2],
            r[n / 2],
            t[p90],
            r[p90]
        );
    }
}
