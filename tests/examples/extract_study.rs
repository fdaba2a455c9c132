//! The measurements behind `docs/bmode.md`'s extraction section and the
//! defaults of `ExtractOptions`: contour-point error against the exact
//! section on synthesised B-mode frames, for the paper's strongest
//! gradient and for the step refinement in several intensity domains,
//! searching the whole ray or tracking the previous contour.
//!
//! `cargo run --release -p sonoservo-tests --example extract_study [FRAMES]`

use nalgebra::{Isometry3, Point2, Vector2};
use sonoservo_features::image::{ExtractOptions, GrayImage, extract_contour, track_contour};
use sonoservo_geometry::{Egg, Section};
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_tests::{Rng, desired_pose, task2_displacement};

fn main() {
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(32);
    let egg = Egg::paper();
    let d = ExtractOptions::default();
    let variants: Vec<(&str, ExtractOptions, bool)> = vec![
        ("paper (strongest gradient)", ExtractOptions::paper(), false),
        ("paper, tracked", ExtractOptions::paper(), true),
        (
            "step, grey levels (log)",
            ExtractOptions {
                dynamic_range_db: 0.0,
                ..d
            },
            true,
        ),
        (
            "step, amplitude",
            ExtractOptions {
                dynamic_range_db: 25.0,
                ..d
            },
            true,
        ),
        (
            "step, intensity^0.75",
            ExtractOptions {
                dynamic_range_db: 37.5,
                ..d
            },
            true,
        ),
        (
            "arc about the centre, strip 2 mm",
            ExtractOptions {
                follow_contour: false,
                refine_strip: 2e-3,
                ..d
            },
            true,
        ),
        (
            "arc about the centre, strip 4 mm",
            ExtractOptions {
                follow_contour: false,
                refine_strip: 4e-3,
                ..d
            },
            true,
        ),
        (
            "shaped strip 2 mm",
            ExtractOptions {
                refine_strip: 2e-3,
                ..d
            },
            true,
        ),
        (
            "shaped strip 3 mm",
            ExtractOptions {
                refine_strip: 3e-3,
                ..d
            },
            true,
        ),
        (
            "shaped strip 4 mm",
            ExtractOptions {
                refine_strip: 4e-3,
                ..d
            },
            true,
        ),
        (
            "shaped strip 6 mm",
            ExtractOptions {
                refine_strip: 6e-3,
                ..d
            },
            true,
        ),
        (
            "step, intensity, window 1 mm",
            ExtractOptions {
                refine_window: 1e-3,
                ..d
            },
            true,
        ),
        (
            "samples every 0.15 mm",
            ExtractOptions { step: 0.15e-3, ..d },
            true,
        ),
        (
            "samples every 0.2 mm",
            ExtractOptions { step: 0.2e-3, ..d },
            true,
        ),
        (
            "coarse box 7 x 7",
            ExtractOptions {
                smoothing_radius: 3,
                ..d
            },
            true,
        ),
        (
            "coarse box 7 x 7, samples every 0.2 mm",
            ExtractOptions {
                smoothing_radius: 3,
                step: 0.2e-3,
                ..d
            },
            true,
        ),
        ("step, intensity, untracked", d, false),
        ("default: step, intensity, tracked", d, true),
    ];
    let n_v = variants.len();
    let (mut along, mut signed, mut dist) =
        (vec![vec![]; n_v], vec![vec![]; n_v], vec![vec![]; n_v]);
    let mut dropped = vec![0usize; n_v];
    let mut rng = Rng::new(7);
    for i in 0..frames {
        // Poses along the task-2 path, a new phantom each frame.
        let s = rng.range(0.0, 1.0);
        let pose: Isometry3<f64> =
            desired_pose().lerp_slerp(&(task2_displacement() * desired_pose()), s);
        let mut b = BMode::new(BModeOptions {
            seed: 100 + i as u64,
            ..BModeOptions::default()
        })
        .unwrap();
        let mut f = b.frame();
        b.render(&egg, &pose, &mut f).unwrap();
        let section = Section::new(&egg, &pose).unwrap();
        // The previous contour: the exact one 1 mm away (one frame of motion).
        let prev: Vec<Point2<f64>> =
            Section::new(&egg, &(Isometry3::translation(1e-3, 0.0, 0.0) * pose))
                .unwrap()
                .contour(20, None)
                .unwrap()
                .positions();
        let prev_centre = Point2::from(prev.iter().map(|p| p.coords).sum::<Vector2<f64>>() / 20.0);
        let centre = section.contour(20, None).unwrap().centroid();
        // The exact section, densely, in pixels: the distance to the curve.
        let dense: Vec<Point2<f64>> = section
            .contour(3600, None)
            .unwrap()
            .points
            .iter()
            .map(|c| f.mapping.to_pixel(&c.point))
            .collect();
        let img = GrayImage::new(f.cols, f.rows, &f.data).unwrap();
        for (v, (_, opts, tracked)) in variants.iter().enumerate() {
            let mut pts = [Point2::origin(); 20];
            let (n, origin) = if *tracked {
                (
                    track_contour(&img, &f.mapping, &prev, opts, &mut pts).unwrap(),
                    prev_centre,
                )
            } else {
                (
                    extract_contour(&img, &f.mapping, &centre, opts, &mut pts).unwrap(),
                    centre,
                )
            };
            dropped[v] += 20 - n;
            for p in &pts[..n] {
                let dp = p - origin;
                let Ok(exact) = section.ray(&origin, dp.y.atan2(dp.x), 0) else {
                    continue;
                };
                let e = (f.mapping.to_pixel(p) - f.mapping.to_pixel(&exact.point)).norm();
                along[v].push(e);
                signed[v].push(((p - origin).norm() - (exact.point - origin).norm()).signum() * e);
                let q = f.mapping.to_pixel(p);
                dist[v].push(
                    dense
                        .iter()
                        .map(|d| (d - q).norm())
                        .fold(f64::INFINITY, f64::min),
                );
            }
        }
    }
    println!(
        "{frames} frames on the task-2 path, 20 rays each, px (tracked: from the exact contour 1 mm away)"
    );
    println!(
        "{:<36} | {:>21} | {:>7} | {:>21} | {:>7}",
        "variant",
        "along the ray: median p95 max",
        "bias",
        "to the curve: median p95 max",
        "dropped"
    );
    let q = |v: &mut Vec<f64>, p: usize| {
        v.sort_by(f64::total_cmp);
        v[(v.len() * p / 100).min(v.len() - 1)]
    };
    for (v, (name, _, _)) in variants.iter().enumerate() {
        println!(
            "{:<36} | {:>7.2} {:>7.2} {:>7.2} | {:>7.2} | {:>7.2} {:>7.2} {:>7.2} | {:>7}",
            name,
            q(&mut along[v], 50),
            q(&mut along[v], 95),
            q(&mut along[v], 100),
            q(&mut signed[v], 50),
            q(&mut dist[v], 50),
            q(&mut dist[v], 95),
            q(&mut dist[v], 100),
            dropped[v]
        );
    }
}
