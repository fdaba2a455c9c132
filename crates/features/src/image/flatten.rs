//! A display gain that changes with depth, estimated from the frame and
//! taken out before the extraction.
//!
//! Why: real frames are brighter or darker with depth (attenuation, a
//! time-gain compensation that does not fully cancel it). Over a short
//! field the change across one refinement window can equal a faint arc's
//! contrast (measured on SIMUS frames 3 cm tall, 20 dB from top to
//! bottom: `docs/bmode.md`), and the step fit cannot tell the ramp from
//! the edge.

use super::*;

/// Row groups the slope is estimated from: their pairs fit on the stack.
const GROUPS: usize = 64;

/// Estimates the display level's change with depth, linear in grey
/// levels (linear in dB on a log-compressed frame) along the rows, and
/// writes into `out` (as long as the image) the frame with it removed
/// about the middle row, clipped to 0–255. Returns the slope removed,
/// grey levels per row. For frames whose rows are depths (a linear
/// array); a scan-converted sector's depth is along its beams.
///
/// The level of a row is its 75th percentile, so that the dark lesion
/// counts only where it fills most of the row, and the slope is the
/// Theil–Sen median of the slopes between groups of rows at least a
/// quarter of the frame apart, so that the rows through the lesion (a dip
/// in the middle) do not tilt it. Allocates nothing.
pub fn flatten_depth_gain(image: &GrayImage<'_>, out: &mut [u8]) -> Result<f64, FeatureError> {
    let (w, h) = (image.width, image.height);
    if out.len() != image.data.len() {
        return Err(FeatureError::InvalidImage {
            width: w,
            height: h,
            len: out.len(),
        });
    }
    // Each group's mean row and mean level.
    let groups = GROUPS.min(h);
    let mut level = [(0.0f64, 0.0f64); GROUPS];
    for (g, slot) in level.iter_mut().enumerate().take(groups) {
        let (r0, r1) = (g * h / groups, (g + 1) * h / groups);
        let mut sum = 0.0;
        for r in r0..r1 {
            let mut hist = [0u32; 256];
            for v in &image.data[r * w..(r + 1) * w] {
                hist[*v as usize] += 1;
            }
            let (target, mut seen) = ((3 * w).div_ceil(4) as u32, 0);
            let mut q = 255;
            for (v, n) in hist.iter().enumerate() {
                seen += n;
                if seen >= target {
                    q = v;
                    break;
                }
            }
            sum += q as f64;
        }
        let n = (r1 - r0) as f64;
        *slot = ((r0 + r1 - 1) as f64 / 2.0, sum / n);
    }
    let mut slopes = [0.0f64; GROUPS * (GROUPS - 1) / 2];
    let mut count = 0;
    let apart = h as f64 / 4.0;
    for i in 0..groups {
        for j in i + 1..groups {
            let (ri, vi) = level[i];
            let (rj, vj) = level[j];
            if rj - ri >= apart {
                slopes[count] = (vj - vi) / (rj - ri);
                count += 1;
            }
        }
    }
    let slope = if count == 0 {
        0.0
    } else {
        let s = &mut slopes[..count];
        let mid = count / 2;
        *s.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    let middle = (h as f64 - 1.0) / 2.0;
    for r in 0..h {
        let shift = slope * (r as f64 - middle);
        for (o, v) in out[r * w..(r + 1) * w]
            .iter_mut()
            .zip(&image.data[r * w..(r + 1) * w])
        {
            *o = (*v as f64 - shift).round().clamp(0.0, 255.0) as u8;
        }
    }
    Ok(slope)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame of pseudo-random speckle-like grey levels with a dark disc
    /// in the middle third of its rows and a ramp of 0.2 grey levels per
    /// row: the slope comes back within 5 %, and the flattened frame's
    /// top and bottom rows have the same mean.
    #[test]
    fn a_ramp_is_found_and_removed_despite_a_lesion() {
        let (w, h) = (200usize, 300usize);
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let data: Vec<u8> = (0..w * h)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let (r, c) = ((i / w) as f64, (i % w) as f64);
                let noise = (state >> 58) as f64; // 0..63
                let inside = (r - 150.0).powi(2) + (c - 100.0).powi(2) < 60.0f64.powi(2);
                let base = if inside { 100.0 } else { 150.0 };
                (base + noise + 0.2 * (r - 150.0)).round().clamp(0.0, 255.0) as u8
            })
            .collect();
        let image = GrayImage::new(w, h, &data).unwrap();
        let mut out = vec![0u8; w * h];
        let slope = flatten_depth_gain(&image, &mut out).unwrap();
        assert!((slope - 0.2).abs() < 0.01, "slope {slope}");
        let mean = |rows: std::ops::Range<usize>| {
            let n = rows.len() * w;
            rows.flat_map(|r| out[r * w..(r + 1) * w].to_vec())
                .map(f64::from)
                .sum::<f64>()
                / n as f64
        };
        let (top, bottom) = (mean(0..40), mean(260..300));
        assert!((top - bottom).abs() < 1.5, "top {top}, bottom {bottom}");
        assert!(flatten_depth_gain(&image, &mut out[1..]).is_err());
    }
}
