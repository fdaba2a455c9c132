//! B-mode frames of objects that are not eggs: the synthesiser renders a
//! spherical-harmonic lesion, a superellipsoid and the lesion mesh, on the
//! linear and the convex array, and the contour extraction (the egg
//! method's, from a seed) finds their true sections in them.

use nalgebra::{Isometry3, Point2, Vector3};
use sonoservo_features::image::{ExtractOptions, GrayImage, extract_contour};
use sonoservo_geometry::pose::pose_from_rpy;
use sonoservo_geometry::shape::{
    HARMONIC_TERMS, Harmonic, Mesh, Shape, Superellipsoid, section_samples,
};
use sonoservo_sim::bmode::{BMode, BModeOptions, ConvexArray};
use sonoservo_sim::moments::{BUILTIN_LESION, Body};

/// The exact section's polygon (traced by 720 rays, or the mesh's).
fn truth(body: &Body, s_m_o: &Isometry3<f64>) -> Vec<Point2<f64>> {
    match body {
        Body::Shape(s) => section_samples(s, s_m_o, 720)
            .expect("the view cuts")
            .samples
            .iter()
            .map(|s| s.point)
            .collect(),
        Body::Mesh(m) => m.section(s_m_o).expect("the view cuts").points,
    }
}

/// Distance from `p` to the closed polygon.
fn distance(p: &Point2<f64>, polygon: &[Point2<f64>]) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|k| {
            let (a, b) = (polygon[k], polygon[(k + 1) % n]);
            let t = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
            (p - (a + (b - a) * t)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Every ray finds an edge, within 2 px of the true section at the median
/// (3 px on the convex array) and 5 px at the 95th percentile. Measured,
/// median / p95: linear 0.59 / 1.88 px on the lesion, 1.41 / 3.89 on the
/// superellipsoid, 1.20 / 3.05 on the mesh; convex 1.09 / 3.55, 1.30 /
/// 2.61, 2.17 / 4.39. Pixels of 0.10 × 0.14 mm, the paper's 20 rays; on
/// eggs, our frames at the SIMUS views give medians of 0.54–2.52 px
/// (`docs/bmode.md`).
#[test]
fn the_extraction_finds_the_sections_of_rendered_bodies() {
    let k: [f64; HARMONIC_TERMS] = std::array::from_fn(|i| 0.06 * (1.3 * i as f64).sin());
    let bodies = [
        (
            "lesion",
            Body::Shape(Shape::Harmonic(Harmonic::new(0.011, k).expect("lesion"))),
        ),
        (
            "superellipsoid",
            Body::Shape(Shape::Superellipsoid(
                Superellipsoid::new(0.012, 0.009, 0.015, 0.6, 0.8).expect("superellipsoid"),
            )),
        ),
        (
            "mesh",
            Body::Mesh(Mesh::from_obj(BUILTIN_LESION).expect("the mesh")),
        ),
    ];
    let s_m_o = pose_from_rpy(
        &Vector3::new(-0.004, -0.040, 0.002),
        &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
    );
    for convex in [None, Some(ConvexArray::default())] {
        let mut bm = BMode::new(BModeOptions {
            convex,
            ..BModeOptions::default()
        })
        .expect("options");
        let array = if convex.is_some() { "convex" } else { "linear" };
        let opts = ExtractOptions::default();
        for (name, body) in &bodies {
            let mut frame = bm.frame();
            bm.render_body(body, &s_m_o, &mut frame).expect("rendered");
            let image = GrayImage::new(frame.cols, frame.rows, &frame.data).expect("image");
            let polygon = truth(body, &s_m_o);
            let centre = sonoservo_tests::moments_bmode::vertex_mean(&polygon);
            let mut points = vec![Point2::origin(); opts.rays];
            let found = extract_contour(&image, &frame.mapping, &centre, &opts, &mut points)
                .expect("extraction");
            let px = frame.mapping.sx().abs().min(frame.mapping.sy().abs());
            let mut d: Vec<f64> = points[..found]
                .iter()
                .map(|p| distance(p, &polygon) / px)
                .collect();
            d.sort_by(f64::total_cmp);
            let (median, p95) = (d[d.len() / 2], d[(d.len() * 95).div_ceil(100) - 1]);
            println!(
                "{array}, {name}: {found} of {} rays, median {median:.2} px, p95 {p95:.2} px",
                opts.rays
            );
            assert_eq!(found, opts.rays, "{array}, {name}");
            // The convex frames are scan-converted from beams 0.14 mm
            // apart at this depth, against the linear array's 0.10 mm
            // columns: a coarser bound on the median.
            let bound = if convex.is_some() { 3.0 } else { 2.0 };
            assert!(
                median < bound && p95 < 5.0,
                "{array}, {name}: {median} px, {p95} px"
            );
        }
    }
}
