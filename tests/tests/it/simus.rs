//! The contour extraction on frames no code of ours made: SIMUS (pymust)
//! B-mode frames of egg sections (`tests/data/simus`, made by
//! `tools/simus/make_frames.py`), against the true sections in their JSON
//! sidecars: rays that found an edge, the largest gap between found rays,
//! the points' distances to the true section (pixels of the frame), and
//! the fitted cubic's largest distance from it.
//!
//! The goals (an edge on 19 of 20 rays, no gap over 2 ray spacings, the
//! fitted section within 0.5 mm) are not met on these frames yet
//! (`docs/bmode.md`); this test holds the extraction to what it does now,
//! so that a change that makes it worse on them is seen.

use std::path::Path;

use nalgebra::{Point2, Vector3};
use sonoservo_features::image::{ContourTracker, ExtractOptions, GrayImage};
use sonoservo_features::{GradientOneOptions, gradient_one_fit_ordered};
use sonoservo_geometry::pose::pose_from_rpy;
use sonoservo_geometry::{Egg, PixelMapping, Section};
use sonoservo_sim::image_io::read_image;

struct FrameResult {
    name: String,
    found: usize,
    max_gap_rays: usize,
    median_px: f64,
    p95_px: f64,
    fit_max_mm: f64,
}

fn frames() -> Vec<(String, serde_json::Value)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/simus");
    let mut out: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            (p.extension()? == "json").then_some(p)
        })
        .map(|p| {
            let v = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            (p.file_stem().unwrap().to_string_lossy().into_owned(), v)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn measure(name: &str, meta: &serde_json::Value) -> FrameResult {
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let m = &meta["pixel_mapping"];
    let mapping = PixelMapping::new(f(&m["sx"]), f(&m["sy"]), f(&m["ixc"]), f(&m["iyc"])).unwrap();
    let e = &meta["egg_m"];
    let egg = Egg::new(f(&e["a"]), f(&e["b"]), f(&e["c"]), f(&e["d"])).unwrap();
    let t = &meta["s_m_o"]["translation_m"];
    let r = &meta["s_m_o"]["rpy_rad"];
    let s_m_o = pose_from_rpy(
        &Vector3::new(f(&t[0]), f(&t[1]), f(&t[2])),
        &Vector3::new(f(&r[0]), f(&r[1]), f(&r[2])),
    );
    let section = Section::new(&egg, &s_m_o).unwrap();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/simus");
    let frame = read_image(&dir.join(format!("{name}.png"))).unwrap();
    let image = GrayImage::new(frame.width, frame.height, &frame.data).unwrap();
    let rays = 20;
    let mut tracker = ContourTracker::new(ExtractOptions {
        rays,
        ..ExtractOptions::default()
    })
    .unwrap();
    let centre = section.interior_point();
    let points: Vec<Point2<f64>> = tracker
        .find(&image, &mapping, || {
            Ok::<_, sonoservo_features::FeatureError>(centre)
        })
        .map(|p| p.to_vec())
        .unwrap_or_default();
    // Angles of the found points about the seed, in ray spacings.
    let step = std::f64::consts::TAU / rays as f64;
    let mut angles: Vec<f64> = points
        .iter()
        .map(|p| {
            (p.y - centre.y)
                .atan2(p.x - centre.x)
                .rem_euclid(std::f64::consts::TAU)
        })
        .collect();
    angles.sort_by(f64::total_cmp);
    let max_gap = angles
        .windows(2)
        .map(|w| w[1] - w[0])
        .chain(
            angles
                .first()
                .zip(angles.last())
                .map(|(a, b)| a + std::f64::consts::TAU - b),
        )
        .fold(0.0, f64::max);
    let truth = section.contour(720, None).unwrap();
    let px = mapping.sx().abs().max(mapping.sy().abs());
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| {
            truth
                .points
                .iter()
                .map(|c| (c.point - p).norm())
                .fold(f64::INFINITY, f64::min)
                / px
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let q = |x: f64| {
        d.get(((d.len() as f64 - 1.0) * x).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let fit_max_mm = gradient_one_fit_ordered(&points, &GradientOneOptions::default())
        .map(|fit| {
            truth
                .points
                .iter()
                .map(|c| {
                    let g = fit.cubic.gradient(c.point.x, c.point.y).norm().max(1e-12);
                    (fit.cubic.eval(c.point.x, c.point.y) / g).abs()
                })
                .fold(0.0, f64::max)
                * 1e3
        })
        .unwrap_or(f64::INFINITY);
    FrameResult {
        name: name.to_string(),
        found: points.len(),
        max_gap_rays: (max_gap / step).round() as usize,
        median_px: q(0.5),
        p95_px: q(0.95),
        fit_max_mm,
    }
}

#[test]
fn extraction_on_simus_frames() {
    let all = frames();
    assert!(!all.is_empty(), "no SIMUS frames in tests/data/simus");
    for (name, meta) in &all {
        let r = measure(name, meta);
        eprintln!(
            "{}: {} of 20 rays, widest gap {} rays, median {:.2} px, p95 {:.2} px, fitted section within {:.2} mm",
            r.name, r.found, r.max_gap_rays, r.median_px, r.p95_px, r.fit_max_mm
        );
        // What the found points do meet: the distance goals.
        assert!(r.median_px <= 1.0 && r.p95_px <= 3.0, "{}", r.name);
        // Where they stand against the others (measured: 14 rays, a gap
        // of 5, 1.57 mm).
        assert!(
            r.found >= 14 && r.max_gap_rays <= 5 && r.fit_max_mm < 2.0,
            "{}",
            r.name
        );
    }
}
