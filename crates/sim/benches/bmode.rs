//! Cost of one synthesised B-mode frame (576×768, one core).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use sonoservo_geometry::{Egg, pose::pose_from_rpy};
use sonoservo_sim::bmode::{BMode, BModeOptions};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let egg = Egg::paper();
    let s_m_o = pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
    );
    for (name, rows, cols) in [
        ("B-mode frame 288x384", 288, 384),
        ("B-mode frame 576x768", 576, 768),
        ("B-mode frame 1152x1536", 1152, 1536),
    ] {
        let mut b = BMode::new(BModeOptions {
            rows,
            cols,
            ..BModeOptions::default()
        })
        .unwrap();
        let mut f = b.frame();
        c.bench_function(name, |bch| {
            bch.iter(|| b.render(&egg, black_box(&s_m_o), &mut f).unwrap())
        });
    }
    // Scatterers at points (0.3 mm cells), each weighted at its own
    // elevation, against the lattice's 576x768 row above; and on both
    // cores, as the runner renders.
    for (name, convex, all) in [
        ("B-mode frame 576x768, points 0.3 mm", None, false),
        ("B-mode frame 576x768, points 0.3 mm, all cores", None, true),
        (
            "B-mode frame 576x768, convex array, points 0.3 mm",
            Some(sonoservo_sim::bmode::ConvexArray::default()),
            false,
        ),
    ] {
        let mut b = BMode::new(BModeOptions {
            convex,
            scatterers: sonoservo_sim::bmode::Scatterers::Points { spacing: 0.3e-3 },
            ..BModeOptions::default()
        })
        .unwrap();
        if all {
            b = b.with_all_cores();
        }
        let mut f = b.frame();
        c.bench_function(name, |bch| {
            bch.iter(|| b.render(&egg, black_box(&s_m_o), &mut f).unwrap())
        });
    }
    // An object that is not an egg: the sections of the elevation planes
    // traced and crossed row by row, then the same lattice and kernels.
    {
        use sonoservo_geometry::shape::{HARMONIC_TERMS, Harmonic, Shape};
        use sonoservo_sim::moments::Body;
        let k: [f64; HARMONIC_TERMS] = std::array::from_fn(|i| 0.06 * (1.3 * i as f64).sin());
        let lesion = Body::Shape(Shape::Harmonic(Harmonic::new(0.011, k).unwrap()));
        for (name, convex) in [
            ("B-mode frame 576x768, spherical-harmonic lesion", None),
            (
                "B-mode frame 576x768, convex array, spherical-harmonic lesion",
                Some(sonoservo_sim::bmode::ConvexArray::default()),
            ),
        ] {
            let mut b = BMode::new(BModeOptions {
                convex,
                ..BModeOptions::default()
            })
            .unwrap();
            let mut f = b.frame();
            c.bench_function(name, |bch| {
                bch.iter(|| b.render_body(&lesion, black_box(&s_m_o), &mut f).unwrap())
            });
        }
    }
    // Section V.B on a synthesised frame, 20 rays: the paper's search of
    // whole rays, the same with the step refinement, and tracking (the
    // loop's case: a band around the previous contour, refined).
    {
        use sonoservo_features::image::{
            ContourExtractor, ExtractOptions, GrayImage, extract_contour, track_contour,
        };
        let mut b = BMode::new(BModeOptions::default()).unwrap();
        let mut f = b.frame();
        b.render(&egg, &s_m_o, &mut f).unwrap();
        let section = sonoservo_geometry::Section::new(&egg, &s_m_o).unwrap();
        let centre = section.interior_point();
        let previous: Vec<_> = section.contour(20, None).unwrap().positions();
        let img = GrayImage::new(f.cols, f.rows, &f.data).unwrap();
        let mut pts = [nalgebra::Point2::origin(); 20];
        for (name, opts) in [
            (
                "contour extraction, paper, whole rays (20)",
                ExtractOptions::paper(),
            ),
            (
                "contour extraction, refined, whole rays (20)",
                ExtractOptions::default(),
            ),
        ] {
            c.bench_function(name, |bch| {
                bch.iter(|| {
                    extract_contour(&img, &f.mapping, black_box(&centre), &opts, &mut pts).unwrap()
                })
            });
        }
        for (name, opts) in [
            (
                "contour extraction, refined, tracked (20)",
                ExtractOptions::default(),
            ),
            (
                "contour extraction, refined, tracked, arcs of 2 mm (20)",
                ExtractOptions {
                    follow_contour: false,
                    refine_strip: 2e-3,
                    ..ExtractOptions::default()
                },
            ),
            (
                "contour extraction, refined, tracked, shaped 2 mm (20)",
                ExtractOptions {
                    refine_strip: 2e-3,
                    ..ExtractOptions::default()
                },
            ),
            (
                "contour extraction, refined, tracked, shaped 6 mm (20)",
                ExtractOptions {
                    refine_strip: 6e-3,
                    ..ExtractOptions::default()
                },
            ),
        ] {
            // The loop's extractor keeps its tables and working arrays.
            let mut extractor = ContourExtractor::new(opts).unwrap();
            c.bench_function(name, |bch| {
                bch.iter(|| {
                    extractor
                        .track(&img, &f.mapping, black_box(&previous), &mut pts)
                        .unwrap()
                })
            });
        }
        // The free function makes them on each call.
        let opts = ExtractOptions::default();
        c.bench_function(
            "contour extraction, refined, tracked, free function (20)",
            |bch| {
                bch.iter(|| {
                    track_contour(&img, &f.mapping, black_box(&previous), &opts, &mut pts).unwrap()
                })
            },
        );
    }
    {
        let mut b = BMode::new(BModeOptions {
            convex: Some(sonoservo_sim::bmode::ConvexArray::default()),
            ..BModeOptions::default()
        })
        .unwrap();
        let mut f = b.frame();
        c.bench_function("B-mode frame 576x768, convex array, one core", |bch| {
            bch.iter(|| b.render(&egg, black_box(&s_m_o), &mut f).unwrap())
        });
    }
    let mut b = BMode::new(BModeOptions::default())
        .unwrap()
        .with_all_cores();
    let mut f = b.frame();
    c.bench_function("B-mode frame 576x768, all cores", |bch| {
        bch.iter(|| b.render(&egg, black_box(&s_m_o), &mut f).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
