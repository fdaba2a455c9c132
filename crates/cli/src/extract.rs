//! `sonoservo extract IMAGE`: the contour, the fitted cubic's features and
//! an overlay from one 8-bit grayscale frame (PNG or PGM).

use std::path::{Path, PathBuf};

use nalgebra::Point2;
use sonoservo_features::image::{
    ExtractOptions, GrayImage, extract_contour, flatten_depth_gain, seed_candidates,
};
use sonoservo_features::{FEATURE_NAMES, convert_length_unit, features, gradient_one_fit_ordered};
use sonoservo_geometry::PixelMapping;
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_sim::image_io::{GrayFrame, overlay_png, read_image};
use sonoservo_sim::report::write_atomic;

use crate::args::list;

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
    /// The pixel the rays start from (default: the frame's own seeds, the
    /// contour with the most rays kept; docs/bmode.md).
    #[arg(long, value_parser = list::<2>, value_name = "COL,ROW")]
    at: Option<[f64; 2]>,
    /// Rays, 10 to 360.
    #[arg(long, value_parser = clap::value_parser!(u16).range(10..=360))]
    rays: Option<u16>,
    /// The overlay PNG (default IMAGE-overlay.png in the current directory).
    #[arg(long, value_name = "FILE.png")]
    overlay: Option<PathBuf>,
    /// Take a display gain that changes with depth (along the rows) out of
    /// the frame first (`flatten_depth_gain`); for a linear array's frame
    /// whose brightness changes with depth.
    #[arg(long)]
    flatten: bool,
    /// The first pass alone: no second look, on the rays that found no
    /// edge, where the other rays put the boundary
    /// (`ExtractOptions::weak_edge_db`).
    #[arg(long)]
    no_weak_edges: bool,
    /// JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Whole rays from `seed`, again from the contour's centroid (the seed may
/// sit off centre), then tracked from that contour: the band around it
/// keeps the rays off speckle edges far inside. The points found and the
/// rays' last origin.
fn contour_from(
    gray: &GrayImage<'_>,
    mapping: &PixelMapping,
    seed: &Point2<f64>,
    opts: &ExtractOptions,
    points: &mut [Point2<f64>],
) -> Result<(usize, Point2<f64>), sonoservo_features::FeatureError> {
    let mut n = extract_contour(gray, mapping, seed, opts, points)?;
    let mut centre = *seed;
    if n >= 3 {
        let c = points[..n]
            .iter()
            .fold(nalgebra::Vector2::zeros(), |s, p| s + p.coords)
            / n as f64;
        centre = Point2::from(c);
        n = extract_contour(gray, mapping, &centre, opts, points)?;
    }
    if n >= 3 {
        let previous = points[..n].to_vec();
        n = sonoservo_features::image::track_contour(gray, mapping, &previous, opts, points)?;
    }
    Ok((n, centre))
}

/// Extracts the contour and writes the overlay.
pub(crate) fn run(args: ExtractArgs) -> Result<(), String> {
    let ExtractArgs {
        image,
        mapping,
        at,
        rays,
        overlay,
        flatten,
        no_weak_edges,
        json,
    } = args;
    let at_px = at.map(|v| Point2::new(v[0], v[1]));
    // One frame looked at, not a loop: the weak-edge pass finds the rays a
    // faint arc loses (on the SIMUS frames, docs/simus.md), and adds none
    // where the first pass found its edges.
    let mut opts = if no_weak_edges {
        ExtractOptions::default()
    } else {
        ExtractOptions::weak_edges()
    };
    if let Some(n) = rays {
        opts.rays = usize::from(n);
    }
    let mut frame = read_image(&image).map_err(|e| e.to_string())?;
    let mapping = frame_mapping(mapping, &frame, &image)?;
    // The gain removed, dB per cm of depth.
    let removed_db_per_cm = if flatten {
        let gray =
            GrayImage::new(frame.width, frame.height, &frame.data).map_err(|e| e.to_string())?;
        let mut flat = vec![0; frame.data.len()];
        let slope = flatten_depth_gain(&gray, &mut flat).map_err(|e| e.to_string())?;
        frame.data = flat;
        Some(slope * opts.dynamic_range_db / 255.0 / (mapping.sy().abs() * 100.0))
    } else {
        None
    };
    let gray = GrayImage::new(frame.width, frame.height, &frame.data).map_err(|e| e.to_string())?;
    let err = |e: sonoservo_features::FeatureError| format!("{}: {e}", image.display());
    // From the click, or from each of the largest dark regions' deepest
    // points, keeping the contour with the most rays (the first of
    // equals): a band of background darkened by the gain can be the
    // largest region (convex SIMUS frames, docs/simus.md).
    let seeds = match at_px {
        Some(p) => vec![mapping.to_metric(&p)],
        None => seed_candidates(&gray, &mapping),
    };
    let mut points = vec![Point2::origin(); opts.rays];
    let (mut n, mut centre) = (0, seeds[0]);
    let mut trial = vec![Point2::origin(); opts.rays];
    for (k, seed) in seeds.iter().enumerate() {
        let (m, c) = contour_from(&gray, &mapping, seed, &opts, &mut trial).map_err(err)?;
        if k == 0 || m > n {
            (n, centre) = (m, c);
            points.copy_from_slice(&trial);
        }
        if n == opts.rays {
            break;
        }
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
            "depth_gain_removed_db_per_cm": removed_db_per_cm,
            "overlay": overlay.display().to_string(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?
        );
    } else {
        if let Some(g) = removed_db_per_cm {
            println!("depth gain removed: {g:+.2} dB/cm");
        }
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
