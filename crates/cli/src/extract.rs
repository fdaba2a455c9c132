//! `sonoservo extract IMAGE`: the contour, the fitted cubic's features and
//! an overlay from one 8-bit grayscale frame (PNG or PGM).

use std::path::{Path, PathBuf};

use nalgebra::Point2;
use sonoservo_features::image::{ExtractOptions, GrayImage, extract_contour, flatten_depth_gain};
use sonoservo_features::{FEATURE_NAMES, convert_length_unit, features, gradient_one_fit_ordered};
use sonoservo_geometry::PixelMapping;
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_sim::image_io::{GrayFrame, overlay_png, read_image};
use sonoservo_sim::report::write_atomic;

use crate::args::list;

/// A point deep inside the frame's hypoechoic target: the frame's 2 mm
/// squares' means on a grid of 4-pixel steps (integral images), the dark
/// ones (below Otsu's threshold of their histogram: a target of any size;
/// half-way between the 10th and 90th percentiles put the threshold in the
/// background's own spread when the target covered less than a tenth of
/// the frame), their
/// largest 4-connected region, and its cell farthest from the region's
/// border. The darkest square alone is a random point of a uniformly dark
/// target, often next to its edge, where the rays miss the far side.
/// Squares holding black (0) pixels are skipped: outside a convex probe's
/// sector, not tissue.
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
    // The grid of squares: their means (NaN where a square holds black).
    let (rows, cols): (Vec<usize>, Vec<usize>) = (
        (hy..h - hy).step_by(4).collect(),
        (hx..w - hx).step_by(4).collect(),
    );
    let (gh, gw) = (rows.len(), cols.len());
    let centre = map.to_metric(&Point2::new((w / 2) as f64, (h / 2) as f64));
    if gh == 0 || gw == 0 {
        return centre;
    }
    let mut mean = vec![f64::NAN; gh * gw];
    for (i, &r) in rows.iter().enumerate() {
        for (j, &c) in cols.iter().enumerate() {
            let (r0, r1, c0, c1) = (r - hy, r + hy, c - hx, c + hx);
            if boxed(&zeros, r0, r1, c0, c1) == 0 {
                let s = boxed(&integral, r0, r1, c0, c1);
                mean[i * gw + j] = s as f64 / ((r1 - r0) * (c1 - c0)) as f64;
            }
        }
    }
    let mut sorted: Vec<f64> = mean.iter().copied().filter(|v| !v.is_nan()).collect();
    if sorted.is_empty() {
        return centre;
    }
    sorted.sort_by(f64::total_cmp);
    let threshold = otsu(&sorted);
    let dark: Vec<bool> = mean.iter().map(|v| *v < threshold).collect();
    // The largest 4-connected dark region.
    let mut label = vec![0u32; gh * gw];
    let (mut best_label, mut best_size, mut next) = (0u32, 0usize, 0u32);
    let mut stack = Vec::new();
    for start in 0..gh * gw {
        if !dark[start] || label[start] != 0 {
            continue;
        }
        next += 1;
        label[start] = next;
        stack.push(start);
        let mut size = 0;
        while let Some(k) = stack.pop() {
            size += 1;
            let (i, j) = (k / gw, k % gw);
            let neighbours = [
                (i > 0).then(|| k - gw),
                (i + 1 < gh).then(|| k + gw),
                (j > 0).then(|| k - 1),
                (j + 1 < gw).then(|| k + 1),
            ];
            for n in neighbours.into_iter().flatten() {
                if dark[n] && label[n] == 0 {
                    label[n] = next;
                    stack.push(n);
                }
            }
        }
        if size > best_size {
            (best_label, best_size) = (next, size);
        }
    }
    if best_size == 0 {
        return centre;
    }
    // City-block distance to the region's border (two chamfer passes; the
    // grid's edge counts as border), and its farthest cell.
    let inside = |k: usize| label[k] == best_label;
    let mut dist: Vec<u32> = (0..gh * gw)
        .map(|k| if inside(k) { u32::MAX / 2 } else { 0 })
        .collect();
    for i in 0..gh {
        for j in 0..gw {
            let k = i * gw + j;
            if dist[k] == 0 {
                continue;
            }
            let up = if i > 0 { dist[k - gw] } else { 0 };
            let left = if j > 0 { dist[k - 1] } else { 0 };
            dist[k] = dist[k].min(up.min(left) + 1);
        }
    }
    for i in (0..gh).rev() {
        for j in (0..gw).rev() {
            let k = i * gw + j;
            let down = if i + 1 < gh { dist[k + gw] } else { 0 };
            let right = if j + 1 < gw { dist[k + 1] } else { 0 };
            dist[k] = dist[k].min(down.min(right) + 1);
        }
    }
    let k = (0..gh * gw).max_by_key(|k| dist[*k]).unwrap_or(0);
    map.to_metric(&Point2::new(cols[k % gw] as f64, rows[k / gw] as f64))
}

/// Otsu's threshold of sorted values: the split that maximises the
/// between-class variance, `n₀·n₁·(μ₀ − μ₁)²`, over every split point.
fn otsu(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    let total: f64 = sorted.iter().sum();
    let (mut best, mut at, mut below) = (f64::NEG_INFINITY, sorted[0], 0.0);
    for k in 1..n {
        below += sorted[k - 1];
        // Equal values stay on one side.
        if sorted[k] == sorted[k - 1] {
            continue;
        }
        let (n0, n1) = (k as f64, (n - k) as f64);
        let d = below / n0 - (total - below) / n1;
        let v = n0 * n1 * d * d;
        if v > best {
            (best, at) = (v, 0.5 * (sorted[k - 1] + sorted[k]));
        }
    }
    at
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
    /// The pixel the rays start from (default: the deepest point of the
    /// largest dark region).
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
        flatten,
        json,
    } = args;
    let at_px = at.map(|v| Point2::new(v[0], v[1]));
    let mut opts = ExtractOptions::default();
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

#[cfg(test)]
mod tests {
    use super::*;

    /// On speckle-like noise, a large dark ellipse and a small darker
    /// blob: the seed is deep inside the ellipse, not in the blob and not
    /// at the ellipse's edge.
    #[test]
    fn the_seed_is_deep_in_the_largest_dark_region() {
        let (w, h) = (400, 300);
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut noise = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 58) as i32 - 32
        };
        let mut data = vec![0u8; w * h];
        for r in 0..h {
            for c in 0..w {
                let (x, y) = (c as f64 - 150.0, r as f64 - 160.0);
                let ellipse = (x / 90.0).powi(2) + (y / 60.0).powi(2) < 1.0;
                let blob = (c as f64 - 330.0).hypot(r as f64 - 60.0) < 12.0;
                let level = if blob {
                    30
                } else if ellipse {
                    90
                } else {
                    170
                };
                data[r * w + c] = (level + noise()).clamp(1, 255) as u8;
            }
        }
        let frame = GrayFrame {
            width: w,
            height: h,
            data,
        };
        let map = PixelMapping::new(1e-4, -1e-4, 0.0, 0.0).unwrap();
        let p = map.to_pixel(&darkest_point(&frame, &map));
        let (x, y) = (p.x - 150.0, p.y - 160.0);
        let depth = 1.0 - ((x / 90.0).powi(2) + (y / 60.0).powi(2)).sqrt();
        assert!(
            depth > 0.6,
            "seed at ({:.0}, {:.0}), depth {depth:.2}",
            p.x,
            p.y
        );
    }

    /// Otsu's threshold splits two clusters whatever their sizes: a
    /// minority of 5 % (a small target) as well as an even split.
    #[test]
    fn otsu_splits_a_small_cluster_from_a_large_one() {
        for dark in [5usize, 50] {
            let mut v: Vec<f64> = (0..100)
                .map(|k| {
                    let wobble = (k as f64 * 0.7).sin();
                    if k < dark {
                        60.0 + wobble
                    } else {
                        120.0 + 3.0 * wobble
                    }
                })
                .collect();
            v.sort_by(f64::total_cmp);
            let t = otsu(&v);
            assert!(t > 62.0 && t < 116.0, "{dark} %: threshold {t}");
            assert_eq!(v.iter().filter(|x| **x < t).count(), dark);
        }
    }
}
