//! The image formation's kernels: the elevation profile, the separable
//! PSF passes, the rows on all cores, and the display's log compression.

use super::*;

pub(super) fn elevation_offset(k: usize) -> f64 {
    // −1.5σ … 1.5σ in equal steps.
    -1.5 + 3.0 * k as f64 / (ELEVATION_SAMPLES - 1) as f64
}

pub(super) fn elevation_weight(k: usize) -> f64 {
    (-0.5 * elevation_offset(k).powi(2)).exp()
}

pub(super) fn convolve_columns(src: &[f32], dst: &mut [f32], rows: usize, cols: usize, k: &[f32]) {
    let half = (k.len() / 2) as isize;
    for r in 0..rows as isize {
        let row = &mut dst[r as usize * cols..(r as usize + 1) * cols];
        row.fill(0.0);
        for (t, w) in k.iter().enumerate() {
            let rr = r + t as isize - half;
            if rr < 0 || rr >= rows as isize {
                continue;
            }
            let s = &src[rr as usize * cols..(rr as usize + 1) * cols];
            for (d, v) in row.iter_mut().zip(s) {
                *d += w * v;
            }
        }
    }
}

pub(super) fn convolve_rows(src: &[f32], dst: &mut [f32], rows: usize, cols: usize, k: &[f32]) {
    convolve_rows_with(src, dst, rows, cols, |_| k)
}

/// Row `r` convolved with `kernel(r)`.
pub(super) fn convolve_rows_with<'k>(
    src: &[f32],
    dst: &mut [f32],
    rows: usize,
    cols: usize,
    kernel: impl Fn(usize) -> &'k [f32],
) {
    for r in 0..rows {
        let k = kernel(r);
        let half = k.len() / 2;
        let s = &src[r * cols..(r + 1) * cols];
        let d = &mut dst[r * cols..(r + 1) * cols];
        d.fill(0.0);
        // Tap by tap, a shifted multiply-add over the row: vectorises.
        for (t, w) in k.iter().enumerate() {
            // d[c] += w·s[c + t − half] for the c where the source exists.
            let (d_from, s_from) = if t >= half {
                (0, t - half)
            } else {
                (half - t, 0)
            };
            let len = cols - d_from.max(s_from);
            for (o, v) in d[d_from..d_from + len]
                .iter_mut()
                .zip(&s[s_from..s_from + len])
            {
                *o += w * v;
            }
        }
    }
}

/// `row(r, re_r, im_r)` for every row of the two buffers, on all cores
/// (rayon) or on one; the rows are independent, so the result is the same.
pub(super) fn each_row(
    re: &mut [f32],
    im: &mut [f32],
    cols: usize,
    parallel: bool,
    row: impl Fn(usize, &mut [f32], &mut [f32]) + Sync,
) {
    if parallel {
        use rayon::prelude::*;
        re.par_chunks_mut(cols)
            .zip(im.par_chunks_mut(cols))
            .enumerate()
            .for_each(|(r, (a, b))| row(r, a, b));
    } else {
        for (r, (a, b)) in re.chunks_mut(cols).zip(im.chunks_mut(cols)).enumerate() {
            row(r, a, b);
        }
    }
}

/// `10·log10(p)` for a power `p` (floored at 1e-30), without libm: the
/// exponent from the bits, `ln` of the mantissa `m ∈ [1, 2)` by the series
/// in `t = (m − 1)/(m + 1)` to `t⁷` (measured: |error| < 1e-4 dB, against the
/// display's 0.2 dB per grey level). It is 8 % of a frame through libm.
#[inline]
pub(super) fn db_of_power(p: f32) -> f32 {
    let bits = p.max(1e-30).to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let t = (m - 1.0) / (m + 1.0);
    let t2 = t * t;
    let ln_m = 2.0 * t * (1.0 + t2 * (1.0 / 3.0 + t2 * (0.2 + t2 * (1.0 / 7.0))));
    // 10·log10(p) = (10/ln 10)·(e·ln 2 + ln m)
    4.342_944_8 * (exponent as f32 * std::f32::consts::LN_2 + ln_m)
}

/// The envelope of the IQ image (rows `cols + 2·margin` wide) into
/// `envelope` (`cols` wide), and each sample's display level, 0–255 as a
/// float, to `put(index, level)`. White is 15 dB above the background's
/// RMS envelope (the bright tail of its speckle), black `dynamic_range_db`
/// below white, so the background sits at mid-grey. Row by row, so that
/// the margin's offset needs no division per sample.
pub(super) fn display_levels(
    (re, im): (&[f32], &[f32]),
    envelope: &mut [f32],
    (rows, cols, margin): (usize, usize, usize),
    (background_rms, dr): (f32, f32),
    gain: impl Fn(usize) -> f32,
    mut put: impl FnMut(usize, f32),
) {
    // 20·log10(e/top) as 10·log10(e²) − 20·log10(top): one logarithm, no
    // hypot.
    let top_db = 20.0 * (background_rms * 10f32.powf(15.0 / 20.0)).log10();
    for (row, env) in envelope.chunks_exact_mut(cols).take(rows).enumerate() {
        let first = row * (cols + 2 * margin) + margin;
        let (re, im) = (&re[first..first + cols], &im[first..first + cols]);
        let top_db = top_db - gain(row);
        for (c, ((e, r), m)) in env.iter_mut().zip(re).zip(im).enumerate() {
            let e2 = r * r + m * m;
            *e = e2.sqrt();
            let db = db_of_power(e2) - top_db;
            put(row * cols + c, ((db + dr) / dr * 255.0).clamp(0.0, 255.0));
        }
    }
}

/// The display gain of row `r` of `rows`, dB: `g·(r/(rows − 1) − ½)`.
pub(super) fn depth_gain(g: f32, rows: usize) -> impl Fn(usize) -> f32 {
    let per_row = g / (rows.max(2) - 1) as f32;
    move |r| per_row * r as f32 - 0.5 * g
}

/// `floor(v)` as an integer without libm. For `|v| < 2⁵¹` (every lattice
/// coordinate) by the float's bits: adding 1.5·2⁵² leaves `round(v)` in
/// the low bits of the sum, then one correction. That skips the saturating
/// cast's checks, which were a quarter of `Scatter::at`. Otherwise the
/// truncation, corrected below 0.
#[inline]
pub(super) fn floor_i64(v: f64) -> i64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    if v.abs() < 2_251_799_813_685_248.0 {
        let t = v + MAGIC;
        let r = (t.to_bits() as i64).wrapping_sub(MAGIC.to_bits() as i64);
        r - i64::from(t - MAGIC > v)
    } else {
        let i = v as i64;
        if (i as f64) > v { i - 1 } else { i }
    }
}
