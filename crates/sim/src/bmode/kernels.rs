//! The image formation's small kernels: the elevation profile, the
//! whole-frame PSF passes of the speckle-free frames, and the display's
//! log compression.

use super::*;

pub(super) fn elevation_offset(k: usize) -> f64 {
    // −1.5σ … 1.5σ in equal steps.
    -1.5 + 3.0 * k as f64 / (ELEVATION_SAMPLES - 1) as f64
}

pub(super) fn elevation_weight(k: usize) -> f64 {
    (-0.5 * elevation_offset(k).powi(2)).exp()
}

/// A Gaussian of σ `sigma_px` samples, to ±3σ (at least one sample each
/// side), peak 1.
pub(super) fn gaussian_kernel(sigma_px: f64) -> Vec<f32> {
    let half = (3.0 * sigma_px).ceil().max(1.0) as i64;
    (-half..=half)
        .map(|k| (-(k as f64).powi(2) / (2.0 * sigma_px * sigma_px)).exp() as f32)
        .collect()
}

/// `k` scaled to unit energy, so that speckle is as bright at every depth
/// whatever the kernel's width there.
pub(super) fn unit_energy(k: Vec<f32>) -> Vec<f32> {
    let e = k.iter().map(|v| v * v).sum::<f32>().sqrt();
    k.iter().map(|v| v / e).collect()
}

/// The beam's lateral σ at `depth` below the face, m.
pub(super) fn lateral_sigma_at(opts: &BModeOptions, depth: f64) -> f64 {
    opts.lateral_sigma
        .hypot(opts.lateral_sigma_growth * depth.max(0.0))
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
    let half = k.len() / 2;
    for r in 0..rows {
        let s = &src[r * cols..(r + 1) * cols];
        let d = &mut dst[r * cols..(r + 1) * cols];
        d.fill(0.0);
        // Tap by tap, a shifted multiply-add over the row.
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

/// `10·log10(p)` for a power `p` (floored at 1e-30), without libm: the
/// exponent from the bits, `ln` of the mantissa `m ∈ [1, 2)` by the series
/// in `t = (m − 1)/(m + 1)` to `t⁷` (measured: |error| < 1e-4 dB, against the
/// display's 0.2 dB per grey level). It is 8 % of a frame through libm.
#[inline(always)]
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

/// The display gain of row `r` of `rows`, dB: `g·(r/(rows − 1) − ½)`.
pub(super) fn depth_gain(g: f32, rows: usize) -> impl Fn(usize) -> f32 {
    let per_row = g / (rows.max(2) - 1) as f32;
    move |r| per_row * r as f32 - 0.5 * g
}
