//! The synthesiser against SIMUS at the same views: speckle sizes (FWHM
//! of the envelope's autocorrelation, axial and lateral, at 2–3 cm depth),
//! the envelope's mean/std, and the lesion's contrast, whole and by
//! halves (above and below its centroid). Both frames' 8-bit grey levels
//! are turned back into envelope amplitude over their 50 dB.

use nalgebra::{Point2, Point3};
use sonoservo_geometry::Section;
use sonoservo_sim::bmode::{BMode, BModeOptions};

use crate::simus::{SimusFrame, SimusSet, simus_set};

/// What is compared, in mm and dB.
#[derive(Debug, Clone, Copy)]
struct Speckle {
    axial_mm: f64,
    lateral_mm: f64,
    mean_over_std: f64,
    contrast_db: f64,
    upper_db: f64,
    lower_db: f64,
    /// Axial and lateral sizes (mm) in the depth bands [`DEPTH_BANDS`].
    by_depth: [(f64, f64); 3],
}

/// The depth bands (m) of the speckle's size against depth.
const DEPTH_BANDS: [(f64, f64); 3] = [(0.012, 0.02), (0.02, 0.03), (0.03, 0.038)];

fn analyse(
    data: &[u8],
    width: usize,
    height: usize,
    frame: &SimusFrame,
    mapping: &sonoservo_geometry::PixelMapping,
) -> Speckle {
    let section = Section::new(&frame.egg, &frame.s_m_o).unwrap();
    let contour = section.contour(720, None).unwrap().positions();
    let inv = frame.s_m_o.inverse();
    let n = width * height;
    let (mut inside, mut dist) = (vec![false; n], vec![0.0; n]);
    for r in 0..height {
        for c in 0..width {
            let p = mapping.to_metric(&Point2::new(c as f64, r as f64));
            inside[r * width + c] = frame.egg.contains(&(inv * Point3::new(p.x, p.y, 0.0)));
            dist[r * width + c] = contour
                .iter()
                .map(|q| (q - p).norm())
                .fold(f64::INFINITY, f64::min);
        }
    }
    let amp: Vec<f64> = data
        .iter()
        .map(|g| 10f64.powf((*g as f64 / 255.0 - 1.0) * 50.0 / 20.0))
        .collect();
    let band = background_band(&inside, &dist, width, height, mapping, (0.02, 0.03));
    let (axial_mm, lateral_mm, mean, var) = speckle_size(&amp, &band, width, height, mapping);
    let by_depth = DEPTH_BANDS.map(|b| {
        let band = background_band(&inside, &dist, width, height, mapping, b);
        let (a, l, _, _) = speckle_size(&amp, &band, width, height, mapping);
        (a, l)
    });
    // Contrast: mean intensity 1.5 mm inside the boundary against the ring
    // 1.5–5 mm outside it; the halves split at the centroid's depth.
    let cy = contour.iter().map(|p| p.y).sum::<f64>() / contour.len() as f64;
    let mean_intensity = |keep: &dyn Fn(usize) -> bool| {
        let (mut s, mut k) = (0.0, 0.0);
        for i in (0..n).filter(|i| keep(*i)) {
            s += amp[i] * amp[i];
            k += 1.0;
        }
        s / k
    };
    let y = |i: usize| mapping.to_metric(&Point2::new(0.0, (i / width) as f64)).y;
    let ring = mean_intensity(&|i| !inside[i] && dist[i] > 1.5e-3 && dist[i] < 5e-3);
    let db = |v: f64| 10.0 * (v / ring).log10();
    Speckle {
        axial_mm,
        lateral_mm,
        mean_over_std: mean / var.sqrt(),
        contrast_db: db(mean_intensity(&|i| inside[i] && dist[i] > 1.5e-3)),
        upper_db: db(mean_intensity(&|i| {
            inside[i] && dist[i] > 1.5e-3 && y(i) > cy
        })),
        lower_db: db(mean_intensity(&|i| {
            inside[i] && dist[i] > 1.5e-3 && y(i) <= cy
        })),
        by_depth,
    }
}

/// The background pixels at depths `from..to` (m), 1.5 mm from the lesion
/// and 10 px from the sides.
fn background_band(
    inside: &[bool],
    dist: &[f64],
    width: usize,
    height: usize,
    mapping: &sonoservo_geometry::PixelMapping,
    (from, to): (f64, f64),
) -> Vec<bool> {
    let depth = |r: usize| -mapping.to_metric(&Point2::new(0.0, r as f64)).y;
    (0..width * height)
        .map(|i| {
            let (r, c) = (i / width, i % width);
            !inside[i]
                && dist[i] > 1.5e-3
                && (from..to).contains(&depth(r))
                && c >= 10
                && c + 10 < width
        })
        .collect()
}

/// The speckle's axial and lateral sizes (mm: FWHM of the envelope's
/// autocorrelation) over the pixels `bg`, and the envelope's mean and
/// variance there.
fn speckle_size(
    amp: &[f64],
    bg: &[bool],
    width: usize,
    height: usize,
    mapping: &sonoservo_geometry::PixelMapping,
) -> (f64, f64, f64, f64) {
    let picked: Vec<f64> = (0..amp.len()).filter(|i| bg[*i]).map(|i| amp[i]).collect();
    let mean = picked.iter().sum::<f64>() / picked.len() as f64;
    let var = picked.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / picked.len() as f64;
    // The lag (pixels) where the autocorrelation falls to 1/2, by linear
    // interpolation, along rows (lateral) or columns (axial).
    let half_lag = |dr: usize, dc: usize| {
        let mut prev = 1.0;
        for l in 1..40 {
            let (mut s, mut k) = (0.0, 0usize);
            for r in 0..height - l * dr {
                for c in 0..width - l * dc {
                    let (i, j) = (r * width + c, (r + l * dr) * width + c + l * dc);
                    if bg[i] && bg[j] {
                        s += (amp[i] - mean) * (amp[j] - mean);
                        k += 1;
                    }
                }
            }
            let rho = s / k as f64 / var;
            if rho < 0.5 {
                return (l - 1) as f64 + (prev - 0.5) / (prev - rho);
            }
            prev = rho;
        }
        f64::NAN
    };
    (
        2.0 * half_lag(1, 0) * mapping.sy().abs() * 1e3,
        2.0 * half_lag(0, 1) * mapping.sx().abs() * 1e3,
        mean,
        var,
    )
}

/// Our frame of `frame`'s view: its field, pixels, egg and pose, `opts`'
/// PSF and contrast.
pub(crate) fn rendered(frame: &SimusFrame, opts: BModeOptions) -> SimusFrame {
    let m = frame.mapping;
    let x = |c: f64| m.to_metric(&Point2::new(c, 0.0)).x;
    let y = |r: f64| m.to_metric(&Point2::new(0.0, r)).y;
    let mut b = BMode::new(BModeOptions {
        rows: frame.height,
        cols: frame.width,
        x_range: (x(0.0), x((frame.width - 1) as f64)),
        y_range: (y(0.0), y((frame.height - 1) as f64)),
        convex: frame.convex,
        ..opts
    })
    .unwrap();
    let mut f = b.frame();
    b.render(&frame.egg, &frame.s_m_o, &mut f).unwrap();
    SimusFrame {
        name: frame.name.clone(),
        width: f.cols,
        height: f.rows,
        data: f.data,
        mapping: f.mapping,
        egg: frame.egg,
        s_m_o: frame.s_m_o,
        convex: frame.convex,
    }
}

fn ours(frame: &SimusFrame, opts: BModeOptions) -> Speckle {
    let f = rendered(frame, opts);
    analyse(&f.data, f.width, f.height, frame, &f.mapping)
}

fn row(what: &str, s: &Speckle) {
    println!(
        "| {what} | {:.3} | {:.3} | {:.3} | {:.1} | {:.1} | {:.1} |",
        s.axial_mm, s.lateral_mm, s.mean_over_std, s.contrast_db, s.upper_db, s.lower_db
    );
    let d = s.by_depth;
    println!(
        "by depth | {what} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} |",
        d[0].0, d[0].1, d[1].0, d[1].1, d[2].0, d[2].1
    );
}

/// The synthesiser matched to a set of SIMUS frames: its scenario file
/// and that file's options.
pub(crate) fn matched_to(set: SimusSet) -> (&'static str, BModeOptions) {
    let file = match set {
        SimusSet::WholeAperture => "task2-bmode-simus",
        SimusSet::Dynamic => "task2-bmode-simus-dynamic",
    };
    (file, matched(&format!("{file}.toml")))
}

/// The synthesiser as `scenarios/FILE` configures it.
fn matched(file: &str) -> BModeOptions {
    use sonoservo_sim::scenario::{MeasurementSpec, Scenario};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(file);
    let scenario = Scenario::load(&path).unwrap();
    let k = scenario.units.length.metres();
    let MeasurementSpec::Bmode {
        psf: Some(psf),
        inside_echogenicity: Some(e),
        ..
    } = scenario.measurement
    else {
        panic!("{file} sets no PSF or echogenicity");
    };
    BModeOptions {
        axial_sigma: psf.axial.0 * k,
        lateral_sigma: psf.lateral.0 * k,
        lateral_sigma_growth: psf.lateral_growth,
        inside_echogenicity: e.0,
        ..BModeOptions::default()
    }
}

/// Each SIMUS frame against ours at its view, with the default PSF and
/// contrast and with `task2-bmode-simus.toml`'s; asserted for the latter
/// (the goal): speckle sizes within 25 % of SIMUS's at 2–3 cm
/// and in each depth band of [`DEPTH_BANDS`], contrast within 2 dB.
/// SIMUS's lateral speckle grows with depth (0.126, 0.158, 0.235 mm
/// over the bands, the mean of 16 frames), as a full receive aperture's
/// beam does; the file's lateral σ grows with it (0.121, 0.174, 0.247
/// mm), where one width (σ 0.075 mm) gave 0.160 mm in every band, 27 %
/// and 32 % off at the ends. Convex frames are compared with the default
/// only (the file matches the linear L11-5v). Measured: the default's speckle is 2.0–2.4×
/// SIMUS's axially and 5.4–6.1× laterally, its contrast 2.4–4.7 dB deeper.
#[test]
fn the_synthesiser_against_simus() {
    println!(
        "| frame | axial FWHM, mm | lateral FWHM, mm | mean/std | contrast, dB | upper half | lower half |"
    );
    for (set, frame) in [SimusSet::WholeAperture, SimusSet::Dynamic]
        .into_iter()
        .flat_map(|set| simus_set(set).into_iter().map(move |f| (set, f)))
    {
        let simus = analyse(
            &frame.data,
            frame.width,
            frame.height,
            &frame,
            &frame.mapping,
        );
        row(&format!("{} SIMUS", frame.name), &simus);
        row(
            &format!("{} ours, default", frame.name),
            &ours(&frame, BModeOptions::default()),
        );
        if frame.convex.is_some() {
            // The scenarios are the linear L11-5v's matches.
            continue;
        }
        let (file, opts) = matched_to(set);
        let like = ours(&frame, opts);
        row(&format!("{} ours, {file}", frame.name), &like);
        let mut sizes = vec![
            ("axial", like.axial_mm, simus.axial_mm),
            ("lateral", like.lateral_mm, simus.lateral_mm),
        ];
        for (l, s) in like.by_depth.iter().zip(&simus.by_depth) {
            sizes.push(("axial, by depth", l.0, s.0));
            sizes.push(("lateral, by depth", l.1, s.1));
        }
        for (what, a, b) in sizes {
            assert!(
                (a / b - 1.0).abs() <= 0.25,
                "{}: {what} {a} mm against {b}",
                frame.name
            );
        }
        assert!(
            (like.contrast_db - simus.contrast_db).abs() <= 2.0,
            "{}: contrast {} dB against {}",
            frame.name,
            like.contrast_db,
            simus.contrast_db
        );
    }
}
