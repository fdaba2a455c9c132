//! The B-mode synthesiser against speckle theory and the exact geometry.

use nalgebra::{Isometry3, Point2, Translation3};
use sonoservo_geometry::{Egg, Section};
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_tests::desired_pose;

fn stats(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
    (m, s)
}

/// Fully developed speckle: the envelope is Rayleigh, mean/std = √(π/(4−π))
/// = 1.913, and 20·log10 of it has a standard deviation of 5.57 dB.
/// Measured over a whole homogeneous frame (the plane 10 cm from the egg):
/// see the printed values; both within the bounds below.
/// The envelope of a frame whose plane misses the egg (homogeneous
/// speckle), away from the borders where the kernels are cut.
fn homogeneous_envelope(opts: BModeOptions) -> Vec<f64> {
    let mut b = BMode::new(opts).unwrap();
    let mut f = b.frame();
    let far = Translation3::new(0.0, 0.0, 0.1) * desired_pose();
    b.render(&Egg::paper(), &Isometry3::from(far), &mut f)
        .unwrap();
    let (rows, cols) = (f.rows, f.cols);
    let env = b.envelope();
    let mut e = Vec::new();
    for r in 20..rows - 20 {
        for c in 40..cols - 40 {
            e.push(env[r * cols + c] as f64);
        }
    }
    e
}

#[test]
fn homogeneous_speckle_is_rayleigh() {
    let e = homogeneous_envelope(BModeOptions::default());
    let (m, s) = stats(&e);
    let db: Vec<f64> = e.iter().map(|x| 20.0 * x.log10()).collect();
    let (_, sdb) = stats(&db);
    println!("envelope mean/std {:.3}, log std {:.3} dB", m / s, sdb);
    assert!((m / s - 1.913).abs() <= 0.1, "mean/std {}", m / s);
    assert!((sdb - 5.57).abs() <= 0.25, "log std {sdb} dB");
}

#[test]
fn a_fixed_seed_gives_the_same_frame() {
    let opts = BModeOptions {
        rows: 96,
        cols: 128,
        ..BModeOptions::default()
    };
    let egg = Egg::paper();
    let (mut a, mut b) = (BMode::new(opts).unwrap(), BMode::new(opts).unwrap());
    let (mut fa, mut fb) = (a.frame(), b.frame());
    a.render(&egg, &desired_pose(), &mut fa).unwrap();
    b.render(&egg, &desired_pose(), &mut fb).unwrap();
    assert_eq!(fa, fb);
    let mut p = BMode::new(opts).unwrap().with_all_cores();
    let mut fp = p.frame();
    p.render(&egg, &desired_pose(), &mut fp).unwrap();
    assert_eq!(fa, fp, "all cores give the same frame");
    let mut c = BMode::new(BModeOptions { seed: 2, ..opts }).unwrap();
    let mut fc = c.frame();
    c.render(&egg, &desired_pose(), &mut fc).unwrap();
    assert_ne!(fa.data, fc.data);
}

/// Where the image puts the boundary, free of speckle: the half-way level
/// of the expected intensity (`BMode::expected_intensity`) along the
/// outward normal at 36 exact contour points.
fn boundary_errors_px(
    intensity: &[f64],
    opts: &BModeOptions,
    map: &sonoservo_geometry::PixelMapping,
    points: usize,
) -> Vec<f64> {
    let egg = Egg::paper();
    let section = Section::new(&egg, &desired_pose()).unwrap();
    let contour = section.contour(points, None).unwrap();
    let (rows, cols) = (opts.rows, opts.cols);
    // Bilinear sample of the intensity at an image point.
    let at = |p: &Point2<f64>| {
        let px = map.to_pixel(p);
        let (c0, r0) = (px.x.floor(), px.y.floor());
        let (fc, fr) = (px.x - c0, px.y - r0);
        let (c0, r0) = (c0 as isize, r0 as isize);
        if r0 < 0 || c0 < 0 || r0 + 1 >= rows as isize || c0 + 1 >= cols as isize {
            return f64::NAN;
        }
        let g = |r: isize, c: isize| intensity[r as usize * cols + c as usize];
        (1.0 - fr) * ((1.0 - fc) * g(r0, c0) + fc * g(r0, c0 + 1))
            + fr * ((1.0 - fc) * g(r0 + 1, c0) + fc * g(r0 + 1, c0 + 1))
    };
    contour
        .points
        .iter()
        .map(|cp| {
            let dir = cp.normal;
            let inside = at(&(cp.point - dir * 2.5e-3));
            let outside = at(&(cp.point + dir * 2.5e-3));
            let mid = 0.5 * (inside + outside);
            let step = 0.002e-3;
            let mut best = f64::INFINITY;
            let mut prev = at(&(cp.point - dir * 1.5e-3)) - mid;
            let mut d = -1.5e-3 + step;
            while d <= 1.5e-3 {
                let cur = at(&(cp.point + dir * d)) - mid;
                if prev.signum() != cur.signum() && d.abs() < best.abs() {
                    best = d;
                }
                prev = cur;
                d += step;
            }
            (map.to_pixel(&(cp.point + dir * best)) - map.to_pixel(&cp.point)).norm()
        })
        .collect()
}

/// The egg's boundary in the image against the exact section (the issue's
/// goal: within 1 px). Measured at 36 points: all within 0.29 px. (One was
/// at 1.07 px while the lateral convolution was truncated at the frame's
/// edge: the point is 2.6 mm from it, and the darkened edge columns moved
/// the half-way level. The synthesiser now renders a margin.)
#[test]
fn the_boundary_lies_on_the_exact_section() {
    let opts = BModeOptions::default();
    let mut b = BMode::new(opts).unwrap();
    let expected: Vec<f64> = b
        .expected_intensity(&Egg::paper(), &desired_pose())
        .unwrap()
        .into_iter()
        .map(f64::from)
        .collect();
    let mut errs = boundary_errors_px(&expected, &opts, &b.mapping(), 36);
    errs.sort_by(f64::total_cmp);
    println!(
        "expected intensity: boundary errors up to {:.2} px (second worst {:.2} px) over 36 points",
        errs[35], errs[34]
    );
    assert!(errs[35] <= 1.0, "the goal, 1 px: {errs:?}");
    assert!(errs[35] <= 0.35, "measured 0.29 px: {errs:?}");
    // The rendered frames agree with it: averaged over 24 seeds, the median
    // error stays within a pixel (residual speckle makes single points
    // scatter by a few pixels).
    let mut mean = vec![0.0f64; opts.rows * opts.cols];
    let mut f = b.frame();
    for seed in 1..=24 {
        let mut bs = BMode::new(BModeOptions { seed, ..opts }).unwrap();
        bs.render(&Egg::paper(), &desired_pose(), &mut f).unwrap();
        for (m, e) in mean.iter_mut().zip(bs.envelope()) {
            *m += (*e as f64).powi(2) / 24.0;
        }
    }
    let mut errs = boundary_errors_px(&mean, &opts, &b.mapping(), 36);
    errs.sort_by(f64::total_cmp);
    println!(
        "24 rendered frames: median boundary error {:.2} px, max {:.2} px",
        errs[18], errs[35]
    );
    assert!(errs[18] <= 1.0, "median {}", errs[18]);
}

#[test]
fn bad_options_are_errors() {
    for o in [
        BModeOptions {
            rows: 1,
            ..Default::default()
        },
        BModeOptions {
            axial_sigma: 0.0,
            ..Default::default()
        },
        BModeOptions {
            sound_speed: f64::NAN,
            ..Default::default()
        },
        BModeOptions {
            inside_echogenicity: -1.0,
            ..Default::default()
        },
        BModeOptions {
            x_range: (0.0, 0.0),
            ..Default::default()
        },
    ] {
        assert!(BMode::new(o).is_err(), "{o:?}");
    }
    let mut b = BMode::new(BModeOptions {
        rows: 8,
        cols: 8,
        ..Default::default()
    })
    .unwrap();
    let mut f = b.frame();
    let mut bad = desired_pose();
    bad.translation.vector.x = f64::NAN;
    assert!(b.render(&Egg::paper(), &bad, &mut f).is_err());
    let mut small = BMode::new(BModeOptions {
        rows: 4,
        cols: 4,
        ..Default::default()
    })
    .unwrap()
    .frame();
    assert!(
        b.render(&Egg::paper(), &desired_pose(), &mut small)
            .is_err()
    );
}

/// Contour points tracked (as section V.B) on frames of `opts` at four
/// poses along the task-2 path (from the start to the desired view), the
/// previous contour the exact one 1 mm away, `seeds` seeds each: per
/// extraction method, the unsigned errors (px) against the exact section
/// along the same rays, the signed outward errors, the rays dropped in
/// all and in the worst frame.
fn tracked_errors(
    opts: BModeOptions,
    seeds: u64,
    methods: &[sonoservo_features::image::ExtractOptions],
) -> Vec<(Vec<f64>, Vec<f64>, usize, usize)> {
    use sonoservo_features::image::{GrayImage, track_contour};
    use sonoservo_tests::task2_displacement;
    let egg = Egg::paper();
    let mut results = vec![(vec![], vec![], 0usize, 0usize); methods.len()];
    let start = task2_displacement() * desired_pose();
    let poses: Vec<Isometry3<f64>> = [0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0]
        .iter()
        .map(|s| start.lerp_slerp(&desired_pose(), *s))
        .collect();
    for (k, pose) in poses.iter().enumerate() {
        let section = Section::new(&egg, pose).unwrap();
        let previous: Vec<Point2<f64>> =
            Section::new(&egg, &(Isometry3::translation(1e-3, 0.0, 0.0) * pose))
                .unwrap()
                .contour(20, None)
                .unwrap()
                .positions();
        let origin = Point2::from(
            previous
                .iter()
                .map(|p| p.coords)
                .sum::<nalgebra::Vector2<f64>>()
                / 20.0,
        );
        for seed in 1..=seeds {
            let mut b = BMode::new(BModeOptions {
                seed: seed + 10 * k as u64,
                ..opts
            })
            .unwrap();
            let mut f = b.frame();
            b.render(&egg, pose, &mut f).unwrap();
            let img = GrayImage::new(f.cols, f.rows, &f.data).unwrap();
            for (method, (errs, signed, dropped, worst)) in methods.iter().zip(results.iter_mut()) {
                let mut pts = [Point2::origin(); 20];
                let n = track_contour(&img, &f.mapping, &previous, method, &mut pts).unwrap();
                *dropped += 20 - n;
                *worst = (*worst).max(20 - n);
                for p in &pts[..n] {
                    let d = p - origin;
                    let exact = section.ray(&origin, d.y.atan2(d.x), 0).unwrap().point;
                    let e = (f.mapping.to_pixel(p) - f.mapping.to_pixel(&exact)).norm();
                    errs.push(e);
                    signed.push(((p - origin).norm() - (exact - origin).norm()).signum() * e);
                }
            }
        }
    }
    results
}

/// Section V.B on synthesised frames: contour points tracked from the
/// previous contour (the exact one 1 mm away) against the exact section
/// along the same rays, for the paper's strongest gradient and for the
/// default refinement (strips bent along the previous contour's shape).
/// The goal (median ≤ 1 px, 95th percentile ≤ 3 px) is asserted.
/// Measured on these 16 frames (4 poses along the task-2 path × 4 seeds,
/// 320 rays): median 0.71 px, p95 2.50 px; on 32 frames (`extract_study`,
/// `docs/bmode.md`): 0.73 px and 2.57 px. The refinement must also remove
/// the paper's inward bias.
#[test]
fn extracted_contour_points_match_the_exact_section() {
    use sonoservo_features::image::ExtractOptions;
    let mut results = tracked_errors(
        BModeOptions::default(),
        4,
        &[ExtractOptions::paper(), ExtractOptions::default()],
    );
    let mut summary = vec![];
    for (name, (errs, signed, dropped, _)) in ["paper", "refined"].iter().zip(results.iter_mut()) {
        errs.sort_by(f64::total_cmp);
        signed.sort_by(f64::total_cmp);
        let (median, p95, bias) = (
            errs[errs.len() / 2],
            errs[errs.len() * 95 / 100],
            signed[signed.len() / 2],
        );
        println!(
            "{name}: {} points ({dropped} rays dropped), median {median:.2} px, p95 {p95:.2} px, max {:.2} px, median outward error {bias:.2} px",
            errs.len(),
            errs[errs.len() - 1]
        );
        assert!(*dropped <= 2, "{name}: {dropped} rays dropped");
        summary.push((median, p95, bias));
    }
    let (paper, refined) = (summary[0], summary[1]);
    // The strongest gradient of the log image sits on the dark side.
    assert!(
        paper.2 < -1.0,
        "paper's bias {} px (measured -1.6)",
        paper.2
    );
    assert!(
        refined.2.abs() < 0.5,
        "refined bias {} px (measured ~0)",
        refined.2
    );
    assert!(
        refined.0 < paper.0,
        "refined median {} px, paper {} px",
        refined.0,
        paper.0
    );
    assert!(
        refined.0 <= 1.0,
        "refined median {} px (goal 1 px, measured 0.71)",
        refined.0
    );
    assert!(
        refined.1 <= 3.0,
        "refined p95 {} px (goal 3 px, measured 2.50)",
        refined.1
    );
}

/// The same frames with the display gain changing by ±20 dB from the top
/// to the bottom row (`BModeOptions::depth_gain_db`: ±10 dB about the
/// middle, the attenuation a time-gain compensation leaves), both ways:
/// the goals per frame, an edge on at least 19 of the 20 rays, and over
/// the frames a median error ≤ 1 px and a p95 ≤ 3 px.
#[test]
fn extraction_holds_under_a_depth_dependent_gain() {
    use sonoservo_features::image::ExtractOptions;
    for gain in [20.0, -20.0] {
        let opts = BModeOptions {
            depth_gain_db: gain,
            ..BModeOptions::default()
        };
        let mut r = tracked_errors(opts, 2, &[ExtractOptions::default()]);
        let (errs, _, dropped, worst) = &mut r[0];
        errs.sort_by(f64::total_cmp);
        let (median, p95) = (errs[errs.len() / 2], errs[errs.len() * 95 / 100]);
        println!(
            "gain {gain} dB: {} points ({dropped} rays dropped, at most {worst} in a frame), median {median:.2} px, p95 {p95:.2} px",
            errs.len()
        );
        assert!(*worst <= 1, "{gain} dB: {worst} rays dropped in a frame");
        assert!(
            median <= 1.0 && p95 <= 3.0,
            "{gain} dB: median {median}, p95 {p95}"
        );
    }
}

/// The curvilinear array (the paper's probe kind): speckle statistics in
/// the beams' grid, black outside the sector after scan conversion, the
/// same frame on one core or all, and the contour found in it.
#[test]
fn convex_frames_scan_convert_the_beams() {
    use sonoservo_features::image::{ExtractOptions, GrayImage, track_contour};
    use sonoservo_sim::bmode::ConvexArray;
    let opts = BModeOptions {
        convex: Some(ConvexArray::default()),
        ..BModeOptions::default()
    };
    let egg = Egg::paper();
    // Homogeneous speckle, in the polar envelope.
    let (m, s) = stats(&homogeneous_envelope(opts));
    println!("convex: envelope mean/std {:.3}", m / s);
    assert!((m / s - 1.913).abs() <= 0.1, "mean/std {}", m / s);
    // Outside the 60° sector (the top corners) black, inside not.
    let mut b = BMode::new(opts).unwrap();
    let mut f = b.frame();
    let (rows, cols) = (f.rows, f.cols);
    b.render(&egg, &desired_pose(), &mut f).unwrap();
    assert_eq!(f.data[0], 0);
    assert_eq!(f.data[cols - 1], 0);
    let centre = f.data[(rows / 2) * cols + cols / 2];
    assert!(centre > 0, "inside the sector");
    let mut p = BMode::new(opts).unwrap().with_all_cores();
    let mut fp = p.frame();
    p.render(&egg, &desired_pose(), &mut fp).unwrap();
    assert_eq!(f, fp, "all cores give the same frame");
    // The contour, tracked from the exact one 1 mm away.
    let section = Section::new(&egg, &desired_pose()).unwrap();
    let previous = Section::new(
        &egg,
        &(Isometry3::translation(1e-3, 0.0, 0.0) * desired_pose()),
    )
    .unwrap()
    .contour(20, None)
    .unwrap()
    .positions();
    let img = GrayImage::new(f.cols, f.rows, &f.data).unwrap();
    let mut pts = [Point2::origin(); 20];
    let n = track_contour(
        &img,
        &f.mapping,
        &previous,
        &ExtractOptions::default(),
        &mut pts,
    )
    .unwrap();
    let dense: Vec<Point2<f64>> = section
        .contour(3600, None)
        .unwrap()
        .positions()
        .iter()
        .map(|p| f.mapping.to_pixel(p))
        .collect();
    let mut errs: Vec<f64> = pts[..n]
        .iter()
        .map(|p| {
            let q = f.mapping.to_pixel(p);
            dense
                .iter()
                .map(|d| (d - q).norm())
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    errs.sort_by(f64::total_cmp);
    println!(
        "convex: {n} of 20 points, distance to the section median {:.2} px, max {:.2} px",
        errs[errs.len() / 2],
        errs[errs.len() - 1]
    );
    assert!(n >= 16, "{n} points");
    assert!(
        errs[errs.len() / 2] <= 2.0,
        "median {} px",
        errs[errs.len() / 2]
    );
}

/// The frame's edge columns see tissue on both sides, as the middle ones
/// do: no darkening from a truncated lateral convolution. Free of speckle
/// (the expected intensity of a homogeneous slice) every column is equal;
/// on the convex array the edge beams' mean intensity matches the middle's.
#[test]
fn the_frame_edges_are_not_darkened() {
    let opts = BModeOptions::default();
    let mut b = BMode::new(opts).unwrap();
    let far = Isometry3::from(Translation3::new(0.0, 0.0, 0.1) * desired_pose());
    let e = b.expected_intensity(&Egg::paper(), &far).unwrap();
    let (rows, cols) = (opts.rows, opts.cols);
    let mid = e[rows / 2 * cols + cols / 2];
    for r in 10..rows - 10 {
        for c in [0, 1, 2, cols / 2, cols - 3, cols - 2, cols - 1] {
            let v = e[r * cols + c];
            assert!(
                (v / mid - 1.0).abs() < 1e-4,
                "row {r} column {c}: {v} against {mid}"
            );
        }
    }
    let (mut edge, mut middle) = (0.0f64, 0.0f64);
    for seed in 1..=4 {
        let mut c = BMode::new(BModeOptions {
            seed,
            convex: Some(sonoservo_sim::bmode::ConvexArray::default()),
            ..opts
        })
        .unwrap();
        let mut f = c.frame();
        c.render(&Egg::paper(), &far, &mut f).unwrap();
        // The envelope of the convex array is in its beams' grid.
        let env = c.envelope();
        for r in 0..rows {
            for b in [0, 1, 2, cols - 3, cols - 2, cols - 1] {
                edge += (env[r * cols + b] as f64).powi(2);
            }
            for b in cols / 2 - 3..cols / 2 + 3 {
                middle += (env[r * cols + b] as f64).powi(2);
            }
        }
    }
    let ratio = edge / middle;
    println!("convex: edge beams' mean intensity / middle's {ratio:.3}");
    assert!((ratio - 1.0).abs() < 0.15, "edge / middle {ratio}");
}
