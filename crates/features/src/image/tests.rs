//! The extraction on synthetic discs and speckle.

use nalgebra::{Point2, Vector2};
use sonoservo_geometry::PixelMapping;

use super::*;

/// A dark disc of radius `r` (m) centred at the origin, its linear
/// intensity (0.09 inside, 1 outside) blurred radially by a Gaussian
/// of σ = `blur` (m), log-compressed over 50 dB; 0.1 mm pixels.
fn blurred_disc(r: f64, blur: f64) -> (Vec<u8>, PixelMapping) {
    let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0).unwrap();
    let phi = |x: f64| 0.5 * (1.0 + erf(x / std::f64::consts::SQRT_2));
    let data = (0..400 * 400)
        .map(|i| {
            let p = map.to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64));
            let intensity = 0.09 + 0.91 * phi((p.coords.norm() - r) / blur);
            let db = 10.0 * intensity.log10();
            ((db + 50.0) / 50.0 * 255.0).round() as u8
        })
        .collect();
    (data, map)
}

/// Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7): enough for a test image.
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.3275911 * x.abs());
    let y = 1.0
        - t * (0.254829592
            + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))))
            * (-x * x).exp();
    y.copysign(x)
}

#[test]
fn the_step_fit_removes_the_log_images_inward_bias() {
    let (data, map) = blurred_disc(0.01, 0.4e-3);
    let image = GrayImage::new(400, 400, &data).unwrap();
    let mut pts = [Point2::origin(); 20];
    let radius = |opts: &ExtractOptions, pts: &mut [Point2<f64>]| {
        let n = extract_contour(&image, &map, &Point2::origin(), opts, pts).unwrap();
        assert_eq!(n, 20);
        pts.iter().map(|p| p.coords.norm()).sum::<f64>() / 20.0
    };
    let paper = radius(&ExtractOptions::paper(), &mut pts);
    let refined = radius(&ExtractOptions::default(), &mut pts);
    // The log steepens the dark half: the strongest gradient is inside.
    assert!(paper < 0.01 - 0.2e-3, "paper's edge at {paper}");
    assert!(
        (refined - 0.01).abs() < 0.05e-3,
        "refined edge at {refined}"
    );
}

#[test]
fn tracking_searches_near_the_previous_contour_only() {
    // Two dark discs' edges, radii 6 mm and 12 mm: tracking from a
    // contour at 11 mm finds the outer one, whatever the inner edge.
    let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0).unwrap();
    let data: Vec<u8> = (0..400 * 400)
        .map(|i| {
            let r = map
                .to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64))
                .coords
                .norm();
            if r < 0.006 {
                20
            } else if r < 0.012 {
                120
            } else {
                180
            }
        })
        .collect();
    let image = GrayImage::new(400, 400, &data).unwrap();
    let previous: Vec<Point2<f64>> = (0..20)
        .map(|k| Point2::from(ray_direction(k, 20) * 0.011))
        .collect();
    let mut pts = [Point2::origin(); 20];
    let n = track_contour(
        &image,
        &map,
        &previous,
        &ExtractOptions::default(),
        &mut pts,
    )
    .unwrap();
    assert_eq!(n, 20);
    for p in &pts {
        assert!(
            (p.coords.norm() - 0.012).abs() < 0.05e-3,
            "{}",
            p.coords.norm()
        );
    }
}

#[test]
fn polygon_crossing_of_a_square() {
    let sq = [
        Point2::new(1.0, 1.0),
        Point2::new(-1.0, 1.0),
        Point2::new(-1.0, -1.0),
        Point2::new(1.0, -1.0),
    ];
    let t = polygon_crossing(&sq, &Point2::origin(), &Vector2::new(1.0, 0.0)).unwrap();
    assert!((t - 1.0).abs() < 1e-15);
    let d = Vector2::new(1.0, 1.0).normalize();
    let t = polygon_crossing(&sq, &Point2::origin(), &d).unwrap();
    assert!((t - 2f64.sqrt()).abs() < 1e-12);
    assert!(polygon_crossing(&sq, &Point2::new(5.0, 0.0), &Vector2::new(1.0, 0.0)).is_none());
}

#[test]
fn bad_inputs_are_errors() {
    let data = [128u8; 100];
    let image = GrayImage::new(10, 10, &data).unwrap();
    let map = PixelMapping::new(1e-4, -1e-4, 5.0, 5.0).unwrap();
    let mut pts = [Point2::origin(); 20];
    let o = Point2::origin();
    for bad in [
        ExtractOptions {
            rays: 2,
            ..Default::default()
        },
        ExtractOptions {
            step: 0.0,
            ..Default::default()
        },
        ExtractOptions {
            step: f64::NAN,
            ..Default::default()
        },
        ExtractOptions {
            max_radius: 1.0,
            ..Default::default()
        },
        ExtractOptions {
            ray_sigma: -1.0,
            ..Default::default()
        },
        ExtractOptions {
            min_gradient: f64::INFINITY,
            ..Default::default()
        },
        ExtractOptions {
            track_band: 0.0,
            ..Default::default()
        },
        ExtractOptions {
            refine_window: f64::NAN,
            ..Default::default()
        },
        ExtractOptions {
            refine_strip: -1e-3,
            ..Default::default()
        },
        ExtractOptions {
            dynamic_range_db: 1e3,
            ..Default::default()
        },
    ] {
        let e = extract_contour(&image, &map, &o, &bad, &mut pts).unwrap_err();
        assert!(matches!(e, FeatureError::InvalidOption { .. }), "{e}");
    }
    let opts = ExtractOptions::default();
    assert!(extract_contour(&image, &map, &o, &opts, &mut pts[..3]).is_err());
    assert!(extract_contour(&image, &map, &Point2::new(f64::NAN, 0.0), &opts, &mut pts).is_err());
    assert!(track_contour(&image, &map, &[o, o], &opts, &mut pts).is_err());
    let nan = [o, o, Point2::new(0.0, f64::NAN)];
    assert!(track_contour(&image, &map, &nan, &opts, &mut pts).is_err());
    // A flat image: no edge anywhere, every ray dropped.
    assert_eq!(
        extract_contour(&image, &map, &o, &opts, &mut pts).unwrap(),
        0
    );
    assert!(GrayImage::new(usize::MAX, 2, &data).is_err());
}

/// An elongated section makes the rays from its centroid cross the
/// boundary obliquely: an arc about the centre then cuts across the
/// edge and smears it, a strip bent along the previous contour does
/// not. On an ellipse (18 × 9 mm semi-axes) with i.i.d. exponential
/// speckle, the shaped strips' RMS error must be well below the arcs'.
#[test]
fn strips_along_the_previous_contour_beat_arcs_on_oblique_edges() {
    let map = PixelMapping::new(1e-4, -1e-4, 250.0, 150.0).unwrap();
    let (a, b) = (0.018, 0.009);
    let inside = |p: &Point2<f64>| (p.x / a).powi(2) + (p.y / b).powi(2) < 1.0;
    // The ellipse's radius along the angle `phi`.
    let radius = |phi: f64| 1.0 / ((phi.cos() / a).powi(2) + (phi.sin() / b).powi(2)).sqrt();
    let previous: Vec<Point2<f64>> = (0..20)
        .map(|k| {
            let d = ray_direction(k, 20);
            Point2::from(d * radius(d.y.atan2(d.x)))
        })
        .collect();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let mut sq = [0.0f64; 2];
    for _ in 0..4 {
        let data: Vec<u8> = (0..500 * 300)
            .map(|i| {
                let p = map.to_metric(&Point2::new((i % 500) as f64, (i / 500) as f64));
                let mean = if inside(&p) { 0.09 } else { 1.0 };
                let db = 10.0 * (-mean * uniform().ln()).log10();
                ((db + 40.0) / 50.0 * 255.0).round().clamp(0.0, 255.0) as u8
            })
            .collect();
        let image = GrayImage::new(500, 300, &data).unwrap();
        for (err, follow) in sq.iter_mut().zip([false, true]) {
            let opts = ExtractOptions {
                follow_contour: follow,
                ..ExtractOptions::default()
            };
            let mut pts = [Point2::origin(); 20];
            let n = track_contour(&image, &map, &previous, &opts, &mut pts).unwrap();
            assert!(n >= 18, "{n} rays");
            for p in &pts[..n] {
                *err += (p.coords.norm() - radius(p.y.atan2(p.x))).powi(2) / n as f64;
            }
        }
    }
    let (arc, shaped) = ((sq[0] / 4.0).sqrt(), (sq[1] / 4.0).sqrt());
    assert!(
        shaped < 0.5 * arc && shaped < 0.15e-3,
        "RMS error: arcs {arc}, shaped strips {shaped} (m; measured 5.7e-4, 1.0e-4)"
    );
}

/// A dark disc of radius 1 cm, 10.5 dB below the background, except where
/// the background above y = 3 mm is 6.5 dB darker (a brightness that
/// changes with depth): there the boundary is only 4 dB, as the faint arc
/// of a SIMUS frame, and its gradient along one ray (6.7 grey levels per
/// mm, smoothed as the search does) is below
/// [`ExtractOptions::min_gradient`], so the strongest-gradient search
/// drops the upper rays; the second pass finds them where the rest of the
/// contour puts the boundary, from a seed and tracking.
#[test]
fn the_second_pass_finds_a_faint_arc() {
    let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0).unwrap();
    let phi = |x: f64| 0.5 * (1.0 + erf(x / std::f64::consts::SQRT_2));
    let data: Vec<u8> = (0..400 * 400)
        .map(|i| {
            let p = map.to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64));
            let outside = if p.y > 0.003 { 10f64.powf(-0.65) } else { 1.0 };
            let intensity = 0.09 + (outside - 0.09) * phi((p.coords.norm() - 0.01) / 0.6e-3);
            ((10.0 * intensity.log10() + 50.0) / 50.0 * 255.0).round() as u8
        })
        .collect();
    let image = GrayImage::new(400, 400, &data).unwrap();
    let seed = Point2::new(0.0, -0.002);
    let off = ExtractOptions {
        weak_edge_db: 0.0,
        ..ExtractOptions::default()
    };
    let mut pts = [Point2::origin(); 20];
    let without = extract_contour(&image, &map, &seed, &off, &mut pts).unwrap();
    assert!(without <= 13, "{without} rays without the second pass");
    let on = ExtractOptions::weak_edges();
    let n = extract_contour(&image, &map, &seed, &on, &mut pts).unwrap();
    assert_eq!(n, 20);
    // Within 2 px; the worst (measured 0.18 mm) are the rays by the
    // backgrounds' seam, whose strips straddle both.
    let worst = pts
        .iter()
        .map(|p| (p.coords.norm() - 0.01).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.2e-3, "from a seed: {worst} m off");
    // Tracking from a contour 1 mm too large.
    let previous: Vec<Point2<f64>> = (0..20)
        .map(|k| Point2::from(ray_direction(k, 20) * 0.011))
        .collect();
    let tracked = track_contour(&image, &map, &previous, &off, &mut pts).unwrap();
    assert!(
        tracked <= 13,
        "{tracked} rays tracked without the second pass"
    );
    let n = track_contour(&image, &map, &previous, &on, &mut pts).unwrap();
    assert_eq!(n, 20);
    let worst = pts
        .iter()
        .map(|p| (p.coords.norm() - 0.01).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.2e-3, "tracked: {worst} m off");
}

/// The tracker's points by ray: each on its own ray from the rays' origin
/// (the seed, then the previous points' mean), NaN where a ray found none,
/// and a wrong slot count refused.
#[test]
fn the_tracker_gives_its_points_by_ray() {
    let (data, map) = blurred_disc(0.01, 2e-4);
    let image = GrayImage::new(400, 400, &data).unwrap();
    let opts = ExtractOptions {
        rays: 24,
        ..ExtractOptions::default()
    };
    let mut tracker = ContourTracker::new(opts).unwrap();
    let seed = Point2::new(0.002, -0.001);
    let mut by_ray = vec![Point2::origin(); 24];
    let mut centre = seed;
    for _ in 0..2 {
        let found = tracker
            .find(&image, &map, || Ok::<_, FeatureError>(seed))
            .unwrap()
            .to_vec();
        tracker.points_by_ray(&mut by_ray).unwrap();
        let present = by_ray.iter().filter(|p| p.x.is_finite()).count();
        assert_eq!(present, found.len());
        for (k, p) in by_ray.iter().enumerate().filter(|(_, p)| p.x.is_finite()) {
            assert!(found.contains(p));
            let angle = std::f64::consts::TAU * k as f64 / 24.0;
            let d = (p - centre).normalize();
            assert!(
                (d - Vector2::new(angle.cos(), angle.sin())).norm() < 1e-9,
                "ray {k}"
            );
        }
        // The next frame's rays start at these points' mean.
        centre =
            Point2::from(found.iter().map(|p| p.coords).sum::<Vector2<f64>>() / found.len() as f64);
    }
    assert!(tracker.points_by_ray(&mut by_ray[..23]).is_err());
}
