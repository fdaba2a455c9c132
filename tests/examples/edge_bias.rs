//! The extraction's edge bias, behind `docs/bmode.md` ("What moves that
//! accuracy"): the signed distance of the tracked contour points to the
//! exact section (positive outside), in the mean, the median and the
//! spread of the per-frame means, on the linear probe with and without
//! speckle and on the convex probe, in frames of 12 phantoms at three
//! poses of the task-2 path (the contour searched from the section's
//! interior point, then tracked three times in the same frame).
//!
//! `cargo run --release -p sonoservo-tests --example edge_bias`

use nalgebra::{Isometry3, Point2};
use sonoservo_features::FeatureError;
use sonoservo_features::image::{ContourTracker, ExtractOptions, GrayImage};
use sonoservo_geometry::{Egg, Section};
use sonoservo_sim::bmode::{BMode, BModeOptions, ConvexArray};
use sonoservo_tests::{desired_pose, task2_displacement};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let egg = Egg::paper();
    // The convex array renders speckled frames only.
    for (convex, speckle, phantoms) in [(false, false, 1), (false, true, 12), (true, true, 12)] {
        let (mut all, mut means) = (Vec::new(), Vec::new());
        for seed in 1..=phantoms {
            for s in [0.0, 0.1, 0.3] {
                let pose: Isometry3<f64> =
                    desired_pose().lerp_slerp(&(task2_displacement() * desired_pose()), s);
                let mut bm = BMode::new(BModeOptions {
                    seed,
                    speckle,
                    convex: convex.then(ConvexArray::default),
                    ..BModeOptions::default()
                })?;
                let mut f = bm.frame();
                bm.render(&egg, &pose, &mut f)?;
                let section = Section::new(&egg, &pose)?;
                let dense: Vec<Point2<f64>> = section.contour(3600, None)?.positions();
                let img = GrayImage::new(f.cols, f.rows, &f.data)?;
                let mut tracker = ContourTracker::new(ExtractOptions::default())?;
                let click =
                    || -> Result<Point2<f64>, FeatureError> { Ok(section.interior_point()) };
                for _ in 0..3 {
                    tracker.find(&img, &f.mapping, click)?;
                }
                let pts = tracker.find(&img, &f.mapping, click)?;
                let mut mean = 0.0;
                for p in pts {
                    let d = dense
                        .iter()
                        .map(|q| (q - p).norm())
                        .fold(f64::INFINITY, f64::min);
                    let signed = if section.contains(p) { -d } else { d };
                    all.push(signed);
                    mean += signed / pts.len() as f64;
                }
                means.push(mean);
            }
        }
        let n = all.len() as f64;
        let mean = all.iter().sum::<f64>() / n;
        all.sort_by(f64::total_cmp);
        let median = all[all.len() / 2];
        let spread =
            (means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / means.len() as f64).sqrt();
        println!(
            "{}, {}: mean {:+.4} mm, median {:+.4} mm, per-frame mean's spread {:.4} mm ({} points)",
            if convex { "convex" } else { "linear" },
            if speckle { "speckle" } else { "speckle-free" },
            mean * 1e3,
            median * 1e3,
            spread * 1e3,
            all.len()
        );
    }
    Ok(())
}
