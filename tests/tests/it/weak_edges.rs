//! What the extraction's second pass (`ExtractOptions::weak_edge_db`)
//! takes from speckle alone: tracked contours laid where there is no
//! boundary, the first pass switched off (`min_gradient` out of reach), so
//! every point found is the second pass's, and false.

use nalgebra::{Isometry3, Point2, Translation3, Vector2};
use sonoservo_features::image::{ExtractOptions, GrayImage, track_contour};
use sonoservo_geometry::{Egg, PixelMapping, Section};
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_tests::desired_pose;

/// Points found of the rays tried, tracking 20-ray circles `(centre, radius)`.
fn false_edges(
    image: &GrayImage,
    mapping: &PixelMapping,
    circles: &[(Point2<f64>, f64)],
    weak_edge_db: f64,
) -> (usize, usize) {
    let opts = ExtractOptions {
        min_gradient: f64::MAX,
        weak_edge_db,
        track_weak_edges: true,
        ..ExtractOptions::default()
    };
    let mut found = 0;
    for (c, r) in circles {
        let previous: Vec<Point2<f64>> = (0..20)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 20.0;
                c + Vector2::new(a.cos(), a.sin()) * *r
            })
            .collect();
        let mut points = [Point2::origin(); 20];
        found += track_contour(image, mapping, &previous, &opts, &mut points).unwrap();
    }
    (found, 20 * circles.len())
}

/// Homogeneous speckle (the plane 10 cm from the egg; 16 circles of 5–9 mm
/// radius over the frame) and the egg's dark inside (3 circles), 3 seeds:
/// at `ExtractOptions::weak_edges`' 2 dB, measured 8.5 % of 960 rays in the bright speckle
/// and 6.7 % of 180 in the dark (`-- --nocapture` prints each threshold).
/// Held below 12 %: the second pass searches only where the boundary is
/// expected and only rays the first pass dropped, so a false point is one
/// of the few rays that have no clear edge, and within 3 mm of it.
#[test]
fn speckle_alone_rarely_passes_for_a_weak_edge() {
    let thresholds = [1.0, 1.5, 2.0, 3.0];
    let (mut bright, mut dark) = ([(0, 0); 4], [(0, 0); 4]);
    for seed in 1..=3 {
        let mut b = BMode::new(BModeOptions {
            seed,
            ..BModeOptions::default()
        })
        .unwrap();
        let mut f = b.frame();
        let far = Translation3::new(0.0, 0.0, 0.1) * desired_pose();
        b.render(&Egg::paper(), &Isometry3::from(far), &mut f)
            .unwrap();
        let image = GrayImage::new(f.cols, f.rows, &f.data).unwrap();
        let circles: Vec<_> = (0..16)
            .map(|i| {
                let (u, v) = ((i % 4) as f64, (i / 4) as f64);
                let centre = Point2::new(-0.025 + 0.017 * u, -0.015 - 0.017 * v);
                (centre, 0.005 + 0.001 * ((i % 4 + i / 4) % 5) as f64)
            })
            .collect();
        let mut g = b.frame();
        b.render(&Egg::paper(), &desired_pose(), &mut g).unwrap();
        let inside = GrayImage::new(g.cols, g.rows, &g.data).unwrap();
        let c = Section::new(&Egg::paper(), &desired_pose())
            .unwrap()
            .interior_point();
        let dark_circles = [
            (c, 0.006),
            (c + Vector2::new(0.005, 0.0), 0.005),
            (c + Vector2::new(-0.005, 0.003), 0.005),
        ];
        for (k, db) in thresholds.iter().enumerate() {
            let (n, of) = false_edges(&image, &f.mapping, &circles, *db);
            bright[k] = (bright[k].0 + n, bright[k].1 + of);
            let (n, of) = false_edges(&inside, &g.mapping, &dark_circles, *db);
            dark[k] = (dark[k].0 + n, dark[k].1 + of);
        }
    }
    for (k, db) in thresholds.iter().enumerate() {
        println!(
            "{db} dB: {} of {} rays in bright speckle, {} of {} in the dark inside",
            bright[k].0, bright[k].1, dark[k].0, dark[k].1
        );
    }
    let default = ExtractOptions::weak_edges().weak_edge_db;
    let k = thresholds.iter().position(|t| *t == default).unwrap();
    for (what, (n, of)) in [("bright", bright[k]), ("dark", dark[k])] {
        assert!(
            (n as f64) < 0.12 * of as f64,
            "{what}: {n} of {of} rays took speckle for an edge"
        );
    }
}
