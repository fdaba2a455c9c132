//! `sonoservo extract IMAGE`: the contour, the fitted cubic's features and
//! an overlay from one 8-bit grayscale frame (PNG or PGM).

use std::path::{Path, PathBuf};

use nalgebra::Point2;
use sonoservo_features::image::{ExtractOptions, GrayImage, extract_contour};
use sonoservo_features::{FEATURE_NAMES, convert_length_unit, features, gradient_one_fit_ordered};
use sonoservo_geometry::PixelMapping;
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_sim::image_io::{GrayFrame, overlay_png, read_image};
use sonoservo_sim::report::write_atomic;

use crate::args::list;

/// The centre of the darkest 2 × 2 mm square (a hypoechoic target), by
/// integral images over a grid of 4-pixel steps. Squares holding black
/// (0) pixels are skipped: outside a convex probe's sector, not tissue.
pub(crate) fn darkest_point(frame: &GrayFrame, map: &PixelMapping) -> Point2<f64> {
    let (w, h) = (frame.width, frame.height);
    let mut integral = vec![0u64; (w + 1) * (h + 1)];
    let mut zeros = vec![0u64; (w + 1) * (h + 1)];
    for r in 0..h {
        let (mut row, mut zrow) = (0u64, 0u64);
        for c in 0..w {
            row += frame.data[r * w + c] as u64;
            zrow += u64::from(frame.data[r * w + c] == 0);
            integral[(r + 1) * (w + 1) + c + 1] = integral[r * (w + 1) + c + 1] + row;
            zeros[(r + 1) * (w + 1) + c + 1] = zeros[r * (w + 1) + c + 1] + zrow;
        }
    }
    let boxed = |t: &[u64], r0: usize, r1: usize, c0: usize, c1: usize| {
        t[r1 * (w + 1) + c1] + t[r0 * (w + 1) + c0] - t[r0 * (w + 1) + c1] - t[r1 * (w + 1) + c0]
    };
    let o = map.to_pixel(&Point2::origin());
    let one_mm = map.to_pixel(&Point2::new(1e-3, 1e-3)) - o;
    let (hx, hy) = (
        (one_mm.x.abs().round() as usize).clamp(1, w / 2),
        (one_mm.y.abs().round() as usize).clamp(1, h / 2),
    );
    let (mut best, mut at) = (f64::INFINITY, (w / 2, h / 2));
    for r in (hy..h - hy).step_by(4) {
        for c in (hx..w - hx).step_by(4) {
            let (r0, r1, c0, c1) = (r - hy, r + hy, c - hx, c + hx);
            if boxed(&zeros, r0, r1, c0, c1) > 0 {
                continue;
            }
            let s = boxed(&integral, r0, r1, c0, c1);
            let mean = s as f64 / ((r1 - r0) * (c1 - c0)) as f64;
            if mean < best {
                best = mean;
                at = (c, r);
            }
        }
    }
    map.to_metric(&Point2::new(at.0 as f64, at.1 as f64))
}

/// The pixel mapping of `frame` (read from `path`): `--mapping` (mm per
/// pixel along columns and rows, the probe origin's pixel), else the
/// synthesiser's when the frame has its size, else an error that asks for
/// `--mapping`.
pub(crate) fn frame_mapping(
    mapping: Option<[f64; 4]>,
    frame: &GrayFrame,
    path: &Path,
) -> Result<PixelMapping, String> {
    if let Some(v) = mapping {
        return PixelMapping::new(v[0] * 1e-3, v[1] * 1e-3, v[2], v[3])
            .map_err(|e| format!("--mapping: {e}"));
    }
    let synth = BModeOptions::default();
    if (frame.height, frame.width) == (synth.rows, synth.cols) {
        return Ok(BMode::new(synth).map_err(|e| e.to_string())?.mapping());
    }
    Err(format!(
        "{}: {} × {} pixels is not the synthesiser's 768 × 576; give --mapping SX,SY,IXC,IYC (mm per pixel, centre in pixels)",
        path.display(),
        frame.width,
        frame.height
    ))
}

/// `sonoservo extract`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct ExtractArgs {
    /// The frame: an 8-bit grayscale PNG or PGM.
    image: PathBuf,
    /// The pixel mapping (eq. 1): mm per pixel along columns and rows, and
    /// the pixel of the probe origin (default: the synthesiser's 576x768
    /// frame).
    #[arg(long, value_parser = list::<4>, value_name = "SX,SY,IXC,IYC", allow_hyphen_values = true)]
    mapping: Option<[f64; 4]>,
    /// The pixel the rays start from (default: the darkest 2 mm square).
    #[arg(long, value_parser = list::<2>, value_name = "COL,ROW")]
    at: Option<[f64; 2]>,
    /// Rays, 10 to 360.
    #[arg(long, value_parser = clap::value_parser!(u16).range(10..=360))]
    rays: Option<u16>,
    /// The overlay PNG (default IMAGE-overlay.png in the current directory).
    #[arg(long, value_name = "FILE.png")]
    overlay: Option<PathBuf>,
    /// JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Extracts the contour and writes the overlay.
pub(crate) fn run(args: ExtractArgs) -> Result<(), String> {
    let ExtractArgs {
        image,
        mapping,
        at,
        rays,
        overlay,
        json,
    } = args;
    let at_px = at.map(|v| Point2::new(v[0], v[1]));
    let mut opts = ExtractOptions::default();
    if let Some(n) = rays {
        opts.rays = usize::from(n);
    }
    let frame = read_image(&image).map_err(|e| e.to_string())?;
    let mapping = frame_mapping(mapping, &frame, &image)?;
    let centre = match at_px {
        Some(p) => mapping.to_metric(&p),
        None => darkest_point(&frame, &mapping),
    };
    let gray = GrayImage::new(frame.width, frame.height, &frame.data).map_err(|e| e.to_string())?;
    // Whole rays from the seed, again from the contour's centroid (the
    // seed may sit off centre), then tracked from that contour: the band
    // around it keeps the rays off speckle edges far inside.
    let err = |e: sonoservo_features::FeatureError| format!("{}: {e}", image.display());
    let mut points = vec![Point2::origin(); opts.rays];
    let mut n = extract_contour(&gray, &mapping, &centre, &opts, &mut points).map_err(err)?;
    let mut centre = centre;
    if n >= 3 {
        let c = points[..n]
            .iter()
            .fold(nalgebra::Vector2::zeros(), |s, p| s + p.coords)
            / n as f64;
        centre = Point2::from(c);
        n = extract_contour(&gray, &mapping, &centre, &opts, &mut points).map_err(err)?;
    }
    if n >= 3 {
        let previous = points[..n].to_vec();
        n = sonoservo_features::image::track_contour(
            &gray,
            &mapping,
            &previous,
            &opts,
            &mut points,
        )
        .map_err(err)?;
    }
    points.truncate(n);
    let fit = gradient_one_fit_ordered(&points, &Default::default());
    let s = fit
        .as_ref()
        .map_err(|e| e.to_string())
        .and_then(|f| features(&f.cubic).map_err(|e| e.to_string()));
    let overlay = overlay.unwrap_or_else(|| {
        let stem = image
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("frame");
        Path::new(&format!("{stem}-overlay.png")).to_path_buf()
    });
    let bytes = overlay_png(
        &frame,
        &mapping,
        &points,
        fit.as_ref().ok().map(|f| &f.cubic),
    )
    .map_err(|e| e.to_string())?;
    write_atomic(&overlay, &bytes).map_err(|e| e.to_string())?;
    let px: Vec<Point2<f64>> = points.iter().map(|p| mapping.to_pixel(p)).collect();
    if json {
        let doc = serde_json::json!({
            "image": image.display().to_string(),
            "width": frame.width,
            "height": frame.height,
            "rays": opts.rays,
            "found": n,
            "origin_m": [centre.x, centre.y],
            "points_m": points.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
            "points_px": px.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
            "features_cm": s.as_ref().ok().map(|s| convert_length_unit(s, 0.01).iter().copied().collect::<Vec<_>>()),
            "fit_error": s.as_ref().err(),
            "overlay": overlay.display().to_string(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "{}: {} × {}, rays from ({:.3}, {:.3}) cm: {n} of {} found an edge",
            image.display(),
            frame.width,
            frame.height,
            centre.x * 100.0,
            centre.y * 100.0,
            opts.rays
        );
        println!(
            "{:>4} {:>9} {:>9} {:>9} {:>9}",
            "ray", "col", "row", "x cm", "y cm"
        );
        for (k, (p, q)) in points.iter().zip(&px).enumerate() {
            println!(
                "{k:>4} {:>9.2} {:>9.2} {:>9.4} {:>9.4}",
                q.x,
                q.y,
                p.x * 100.0,
                p.y * 100.0
            );
        }
        match &s {
            Ok(s) => {
                println!("features (cm units), Gradient-one fit:");
                for (name, v) in FEATURE_NAMES
                    .iter()
                    .zip(convert_length_unit(s, 0.01).iter())
                {
                    println!("  {name:>4} {v:>12.6}");
                }
            }
            Err(e) => println!("no features: {e}"),
        }
        println!("overlay: {}", overlay.display());
    }
    if n < sonoservo_features::MIN_FIT_POINTS {
        return Err(format!(
            "{}: only {n} of {} rays found an edge",
            image.display(),
            opts.rays
        ));
    }
    Ok(())
}
