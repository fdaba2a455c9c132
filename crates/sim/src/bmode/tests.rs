//! The synthesiser's own checks; its speckle statistics are in
//! `tests/tests/it/bmode.rs`.

use super::*;

#[test]
fn db_of_power_matches_libm() {
    let mut worst = 0.0f64;
    let mut p = 1e-30f64;
    while p < 1e8 {
        let exact = 10.0 * p.log10();
        let err = (db_of_power(p as f32) as f64 - exact).abs();
        worst = worst.max(err);
        p *= 1.0137;
    }
    // Measured 7.1e-5 dB, mostly the f32 rounding of the large terms.
    println!("worst error {worst} dB");
    assert!(worst < 2e-4, "worst error {worst} dB");
    assert_eq!(db_of_power(0.0), db_of_power(1e-30));
}

mod floor {
    use super::lattice::floor_i32;

    #[test]
    fn floor_by_bits_is_floor() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // Values from ±1e-3 to ±4e6 (the kernel's range is 2²²), and
            // halves and integers exactly.
            let m = (x >> 40) as f32 / (1u32 << 24) as f32;
            let e = ((x & 0xff) % 10) as i32 - 3;
            let sign = if x & 0x100 == 0 { 1.0 } else { -1.0 };
            for v in [
                sign * m * 10f32.powi(e) * 0.6,
                (sign * m * 1e4).round() * 0.5,
            ] {
                assert_eq!(floor_i32(v), v.floor() as i32, "{v}");
            }
        }
        for v in [
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.5,
            -2.5,
            4_194_303.5,
            -4_194_303.5,
            1e-30,
            -1e-30,
        ] {
            assert_eq!(floor_i32(v), v.floor() as i32, "{v}");
        }
    }
}

/// A view of the paper's egg that cuts it near its middle.
fn egg_view() -> Isometry3<f64> {
    sonoservo_geometry::pose::pose_from_rpy(
        &nalgebra::Vector3::new(-0.010, -0.040, 0.003),
        &nalgebra::Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
    )
}

/// Small frames (200 × 260) over the default field, on either array.
fn frames_200x260(convex: Option<ConvexArray>) -> BModeOptions {
    BModeOptions {
        rows: 200,
        cols: 260,
        convex,
        ..BModeOptions::default()
    }
}

/// The CPU's widest build of the kernels and the baseline one give the same bytes
/// (no operation is fused or reordered between them), linear and convex.
#[test]
fn every_cpu_gives_the_same_frame() {
    let egg = Egg::paper();
    let s_m_o = egg_view();
    for convex in [None, Some(ConvexArray::default())] {
        let opts = frames_200x260(convex);
        let mut portable = BMode::new(opts).unwrap();
        portable.isa = pipeline::Isa::Baseline;
        let mut b = portable.frame();
        portable.render(&egg, &s_m_o, &mut b).unwrap();
        assert!(b.data.iter().any(|v| *v != b.data[0]));
        let mut builds = vec![pipeline::Isa::detect()];
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            builds.push(pipeline::Isa::Avx2);
        }
        for isa in builds {
            let mut fast = BMode::new(opts).unwrap();
            fast.isa = isa;
            let mut a = fast.frame();
            fast.render(&egg, &s_m_o, &mut a).unwrap();
            assert_eq!(a, b, "{isa:?}, convex: {}", convex.is_some());
            assert_eq!(fast.envelope(), portable.envelope(), "{isa:?}");
        }
    }
}

mod bodies {
    use super::*;
    use nalgebra::Vector3;
    use sonoservo_geometry::pose::pose_from_rpy;
    use sonoservo_geometry::shape::{HARMONIC_TERMS, Harmonic, Surface};

    fn view() -> Isometry3<f64> {
        pose_from_rpy(
            &Vector3::new(-0.004, -0.040, 0.002),
            &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
        )
    }

    fn small() -> BModeOptions {
        BModeOptions {
            rows: 200,
            cols: 260,
            x_range: (-0.026, 0.026),
            y_range: (-0.02, -0.06),
            ..BModeOptions::default()
        }
    }

    /// The rows' spans render an egg as its equation does, but for the
    /// samples within the traced polygon's chord error of the boundary:
    /// measured 97 of 52 000 pixels differ with the 180 rays traced, 15
    /// with 720 (the error falls as the chords shorten); on the convex
    /// array, whose rows are arcs, 28 of 52 000.
    #[test]
    fn spans_render_an_egg_as_its_equation_does() {
        let egg = Egg::paper();
        let s_m_o = egg_view();
        for convex in [None, Some(ConvexArray::default())] {
            let opts = frames_200x260(convex);
            let mut a = BMode::new(opts).unwrap();
            let mut fa = a.frame();
            a.render(&egg, &s_m_o, &mut fa).unwrap();
            let mut b = BMode::new(opts).unwrap();
            let mut fb = b.frame();
            let body = Body::Shape(Shape::Egg(egg));
            b.render_region(Region::Body(&body), &s_m_o, &mut fb)
                .unwrap();
            let differ = fa.data.iter().zip(&fb.data).filter(|(x, y)| x != y).count();
            // The section is in the frame (a comparison of two frames
            // without it would prove nothing): the same egg as echogenic
            // as the background changes many pixels.
            let mut c = BMode::new(BModeOptions {
                inside_echogenicity: 1.0,
                ..opts
            })
            .unwrap();
            let mut blank = c.frame();
            c.render(&egg, &s_m_o, &mut blank).unwrap();
            let shown = fa
                .data
                .iter()
                .zip(&blank.data)
                .filter(|(x, y)| x != y)
                .count();
            println!(
                "convex {}: {differ} of {} pixels differ; the section changes {shown}",
                convex.is_some(),
                fa.data.len()
            );
            assert!(shown > 500, "the section changes {shown} pixels");
            assert!(differ * 200 < fa.data.len(), "{differ} pixels differ");
            // The public entry takes the egg's own path.
            let mut fc = b.frame();
            b.render_body(&body, &s_m_o, &mut fc).unwrap();
            assert_eq!(fa, fc);
        }
    }

    /// A lesion that is not an egg: its section dark (the inside's
    /// echogenicity), the rest as bright as the background.
    #[test]
    fn a_lesion_renders_dark_inside_its_section() {
        let k: [f64; HARMONIC_TERMS] = std::array::from_fn(|i| 0.06 * (1.3 * i as f64).sin());
        let lesion = Shape::Harmonic(Harmonic::new(0.011, k).unwrap());
        let s_m_o = view();
        for scatterers in [Scatterers::Lattice, Scatterers::Points { spacing: 0.3e-3 }] {
            let opts = BModeOptions {
                scatterers,
                ..small()
            };
            lesion_is_dark(&lesion, &s_m_o, opts);
        }
    }

    fn lesion_is_dark(lesion: &Shape, s_m_o: &Isometry3<f64>, opts: BModeOptions) {
        let mut bm = BMode::new(opts).unwrap();
        let mut f = bm.frame();
        bm.render_body(&Body::Shape(lesion.clone()), s_m_o, &mut f)
            .unwrap();
        let map = PlaneMap::new(s_m_o).unwrap();
        // Inside (or outside) with a 1.5 mm margin: the PSF's reach.
        let side = |p: Point2<f64>| {
            let m = 0.0015;
            let probes = [(0.0, 0.0), (m, 0.0), (-m, 0.0), (0.0, m), (0.0, -m)];
            let ins = probes
                .iter()
                .filter(|(dx, dy)| {
                    lesion.contains(&map.to_object(&Point2::new(p.x + dx, p.y + dy)))
                })
                .count();
            (ins == probes.len(), ins == 0)
        };
        let (mut inside, mut outside) = ((0.0, 0usize), (0.0, 0usize));
        for r in 0..opts.rows {
            for c in 0..opts.cols {
                let e = bm.envelope()[r * opts.cols + c] as f64;
                match side(bm.pixel_point(r as f64, c as f64)) {
                    (true, _) => inside = (inside.0 + e, inside.1 + 1),
                    (_, true) => outside = (outside.0 + e, outside.1 + 1),
                    _ => {}
                }
            }
        }
        assert!(inside.1 > 1000, "{} pixels inside", inside.1);
        let ratio = (inside.0 / inside.1 as f64) / (outside.0 / outside.1 as f64);
        println!(
            "{:?}: inside/outside envelope: {ratio:.3} ({} and {} pixels)",
            opts.scatterers, inside.1, outside.1
        );
        let want = opts.inside_echogenicity;
        assert!(
            (ratio - want).abs() < 0.1 * want,
            "ratio {ratio}, echogenicity {want}"
        );
    }

    /// Speckle-free frames are the linear array's only, for eggs and other
    /// objects alike.
    #[test]
    fn convex_arrays_refuse_speckle_free_frames() {
        let opts = BModeOptions {
            convex: Some(ConvexArray::default()),
            speckle: false,
            ..small()
        };
        assert!(BMode::new(opts).is_err());
    }
}

/// The half-width (columns) at which the envelope's autocorrelation along
/// the rows `rows` falls to ½: the lateral speckle size.
fn lateral_correlation_half_width(env: &[f32], cols: usize, rows: std::ops::Range<usize>) -> f64 {
    let pick = |r: usize| &env[r * cols..(r + 1) * cols];
    let values: Vec<f64> = rows
        .clone()
        .flat_map(|r| pick(r).iter().map(|v| *v as f64))
        .collect();
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len() as f64;
    let mut prev = 1.0;
    for lag in 1..cols / 4 {
        let (mut s, mut n) = (0.0, 0.0);
        for r in rows.clone() {
            let row = pick(r);
            for c in 0..cols - lag {
                s += (row[c] as f64 - mean) * (row[c + lag] as f64 - mean);
                n += 1.0;
            }
        }
        let rho = s / n / var;
        if rho < 0.5 {
            return (lag - 1) as f64 + (prev - 0.5) / (prev - rho);
        }
        prev = rho;
    }
    f64::NAN
}

/// With `lateral_sigma_growth` the beam widens with depth, on either
/// array: speckle in a homogeneous field (no egg in view) is wider at the
/// bottom than at the top, about as the σ's ratio says; without it, as wide.
#[test]
fn the_lateral_psf_widens_with_depth_when_asked() {
    // The paper's egg far off to the side: the frame is background.
    let away = sonoservo_geometry::pose::pose_from_rpy(
        &nalgebra::Vector3::new(0.5, -0.04, 0.0),
        &nalgebra::Vector3::zeros(),
    );
    let egg = Egg::paper();
    for convex in [None, Some(ConvexArray::default())] {
        let sizes = |growth: f64| {
            let opts = BModeOptions {
                rows: 240,
                cols: 320,
                x_range: (-0.012, 0.012),
                y_range: (-0.01, -0.05),
                lateral_sigma: 0.05e-3,
                lateral_sigma_growth: growth,
                convex,
                ..BModeOptions::default()
            };
            let mut b = BMode::new(opts).unwrap();
            let mut f = b.frame();
            b.render(&egg, &away, &mut f).unwrap();
            let env = b.envelope().to_vec();
            (
                lateral_correlation_half_width(&env, 320, 20..60),
                lateral_correlation_half_width(&env, 320, 180..220),
            )
        };
        let (top, bottom) = sizes(0.0);
        assert!((bottom / top - 1.0).abs() < 0.1, "{top} {bottom}");
        // The σ's ratio between the bands' middle rows (40 and 200, 1.67
        // and 4.35 cm deep): hypot(0.05 mm, 0.01·z), 2.51. Measured: 2.48
        // linear, 2.51 convex.
        let depth = |r: f64| 0.01 + 0.04 * r / 239.0;
        let want = 0.05e-3f64.hypot(0.01 * depth(200.0)) / 0.05e-3f64.hypot(0.01 * depth(40.0));
        let (top_g, bottom_g) = sizes(0.01);
        let ratio = (bottom_g / top_g) / (bottom / top);
        assert!(
            (ratio / want - 1.0).abs() < 0.1,
            "convex {}: {top_g} → {bottom_g} columns, against {top} → {bottom}; want ×{want}",
            convex.is_some()
        );
    }
}

/// The growth is range-checked.
#[test]
fn a_lateral_growth_out_of_range_is_refused() {
    for g in [-0.001, 1.5, f64::NAN, f64::INFINITY] {
        let opts = BModeOptions {
            lateral_sigma_growth: g,
            ..frames_200x260(None)
        };
        assert!(BMode::new(opts).is_err(), "{g}");
    }
}

mod points {
    use super::*;
    use nalgebra::Translation3;

    fn points(convex: Option<ConvexArray>) -> BModeOptions {
        BModeOptions {
            scatterers: Scatterers::Points { spacing: 0.3e-3 },
            ..frames_200x260(convex)
        }
    }

    /// The splat's parts are summed in one order whatever the cores.
    #[test]
    fn a_frame_is_the_same_on_one_core_or_all() {
        let (egg, s_m_o) = (Egg::paper(), egg_view());
        for convex in [None, Some(ConvexArray::default())] {
            let mut one = BMode::new(points(convex)).unwrap();
            let mut all = BMode::new(points(convex)).unwrap().with_all_cores();
            let (mut a, mut b) = (one.frame(), all.frame());
            one.render(&egg, &s_m_o, &mut a).unwrap();
            all.render(&egg, &s_m_o, &mut b).unwrap();
            assert!(a.data.iter().any(|v| *v != a.data[0]));
            assert_eq!(a, b, "convex: {}", convex.is_some());
        }
    }

    /// The display's calibration holds: the RMS envelope of homogeneous
    /// speckle (the plane 10 cm from the egg) is the background level the
    /// synthesiser computes from its kernels, to 3 %, as the lattice's is.
    #[test]
    fn the_background_sits_where_the_display_expects_it() {
        let far = Isometry3::from(Translation3::new(0.0, 0.0, 0.1)) * egg_view();
        for convex in [None, Some(ConvexArray::default())] {
            let ratio = |opts: BModeOptions| {
                let mut b = BMode::new(opts).unwrap();
                let mut f = b.frame();
                b.render(&Egg::paper(), &far, &mut f).unwrap();
                let e = b.envelope();
                let (rows, cols) = (opts.rows, opts.cols);
                // Away from the first and last rows and beams, where the
                // PSF reaches past the scattered samples.
                let inner: Vec<f64> = (10..rows - 10)
                    .flat_map(|r| (20..cols - 20).map(move |c| e[r * cols + c] as f64))
                    .collect();
                let rms = (inner.iter().map(|v| v * v).sum::<f64>() / inner.len() as f64).sqrt();
                rms / b.background_rms as f64
            };
            let (p, l) = (ratio(points(convex)), ratio(frames_200x260(convex)));
            println!(
                "convex {}: RMS envelope / expected: points {p:.4}, lattice {l:.4}",
                convex.is_some()
            );
            assert!((p - 1.0).abs() < 0.03, "points {p}, lattice {l}");
        }
    }

    #[test]
    fn what_the_points_cannot_render_is_refused() {
        for spacing in [0.0, -1e-4, f64::NAN, f64::INFINITY] {
            let opts = BModeOptions {
                scatterers: Scatterers::Points { spacing },
                ..frames_200x260(None)
            };
            assert!(BMode::new(opts).is_err(), "spacing {spacing}");
        }
        // A spacing so fine that a frame would visit 10¹³ cells.
        let opts = BModeOptions {
            scatterers: Scatterers::Points { spacing: 1e-7 },
            ..frames_200x260(None)
        };
        let mut b = BMode::new(opts).unwrap();
        let mut f = b.frame();
        let e = b.render(&Egg::paper(), &egg_view(), &mut f).unwrap_err();
        assert!(e.to_string().contains("too fine"), "{e}");
        // Meshes: a winding number per scatterer would take seconds.
        let mesh =
            sonoservo_geometry::shape::Mesh::from_obj(crate::moments::BUILTIN_LESION).unwrap();
        let mut b = BMode::new(points(None)).unwrap();
        let e = b
            .render_body(&Body::Mesh(mesh), &egg_view(), &mut f)
            .unwrap_err();
        assert!(e.to_string().contains("lattice"), "{e}");
    }
}
