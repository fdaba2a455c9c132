//! A frame as a pipeline of rows: each row is scattered once into a ring
//! as tall as the axial kernel, the ring gives the row's axial PSF pass,
//! the lateral pass follows at once, then envelope and log compression.
//! The working set is a few rows, so it stays in the cache, where the
//! passes over whole frames went to memory. Bands of rows are independent
//! (each scatters the few rows above and below it again), so they run on
//! all cores with the same result.

use std::ops::Range;

use super::kernels::db_of_power;
use super::lattice::{Dirs, ELEVATION_SAMPLES, LANES, Path, Phantom, scatter_row};

/// One row of the frame (or of the polar grid): its elevation paths, the
/// columns to scatter (the rest are zero) and the two-way phase of its
/// depth `(cos, sin)`.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct RowPlan {
    pub paths: [Path; ELEVATION_SAMPLES],
    pub from: usize,
    pub to: usize,
    pub phase: (f32, f32),
}

/// What every band reads.
pub(super) struct Plan<'a> {
    /// The rows already scattered (the points model's splat, `stride`
    /// apart), or none: the rows' lattice paths.
    pub source: Option<(&'a [f32], &'a [f32])>,
    pub phantom: &'a Phantom,
    pub rows: &'a [RowPlan],
    pub dirs: &'a Dirs,
    pub axial: &'a [f32],
    /// One lateral kernel, or one per row (convex arrays).
    pub lateral: &'a [Vec<f32>],
    pub cols: usize,
    /// Columns rendered beyond each side (the widest lateral half-length).
    pub margin: usize,
    /// The row stride of the scratch rows: `cols + 2·margin` and a chunk.
    pub stride: usize,
    /// White, dB of power, and the dynamic range.
    pub top_db: f32,
    pub dr: f32,
    /// The depth gain: `g·(r/(rows − 1) − ½)` dB as `(g/(rows − 1), g/2)`.
    pub gain: (f32, f32),
}

/// One band's buffers, made once.
#[derive(Debug, Clone, Default)]
pub(super) struct Scratch {
    ring_re: Vec<f32>,
    ring_im: Vec<f32>,
    ax_re: Vec<f32>,
    ax_im: Vec<f32>,
    lat_re: Vec<f32>,
    lat_im: Vec<f32>,
    levels: Vec<f32>,
    /// The axial taps that reach inside the frame: (weight, ring slot).
    taps: Vec<(f32, usize)>,
}

impl Scratch {
    pub(super) fn new(axial_len: usize, stride: usize, cols: usize) -> Self {
        let ring = axial_len * stride;
        let colsp = cols.div_ceil(LANES) * LANES;
        Self {
            ring_re: vec![0.0; ring],
            ring_im: vec![0.0; ring],
            ax_re: vec![0.0; stride],
            ax_im: vec![0.0; stride],
            lat_re: vec![0.0; colsp],
            lat_im: vec![0.0; colsp],
            levels: vec![0.0; cols],
            taps: Vec::with_capacity(axial_len),
        }
    }
}

/// The row stride for `wide` columns: room for the last chunk.
pub(super) fn stride(wide: usize) -> usize {
    (wide + LANES).div_ceil(LANES) * LANES
}

/// The build of the kernels that runs: the widest vectors the CPU has, or
/// the baseline one. They perform the same operations in the same order
/// (nothing fused), so a frame is the same bytes on every CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Isa {
    Baseline,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Isa {
    /// The widest build this CPU runs (detected once by std, then cached).
    pub(super) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Self::Avx2;
            }
        }
        Self::Baseline
    }

    /// Runs `f` compiled for this build (`f` and what it inlines).
    #[allow(unsafe_code)]
    #[inline(always)]
    fn run<R>(self, f: impl FnOnce() -> R) -> R {
        match self {
            Self::Baseline => f(),
            // SAFETY: `Isa::Avx2` and `Isa::Avx512` are made only by
            // `detect`, after std found the features on this CPU.
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => unsafe { with_avx2(f) },
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => unsafe { with_avx512(f) },
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn with_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// Renders the rows `rows` of the frame: each row's envelope into `env`
/// (the band's rows, `cols` wide) and its display levels (0–255) to
/// `store(local_row, levels)`.
pub(super) fn run_band(
    plan: &Plan<'_>,
    rows: Range<usize>,
    s: &mut Scratch,
    env: &mut [f32],
    isa: Isa,
    store: impl FnMut(usize, &[f32]),
) {
    isa.run(
        #[inline(always)]
        || band(plan, rows, s, env, store),
    )
}

/// The scan conversion of a convex array, per pixel: the polar sample
/// below-left of it and its bilinear weights (pixels outside the sector
/// point at a black sample, with no branch).
#[derive(Debug, Clone, Default)]
pub(super) struct ScanTable {
    index: Vec<u32>,
    fr: Vec<f32>,
    fc: Vec<f32>,
}

impl ScanTable {
    pub(super) fn with_capacity(n: usize) -> Self {
        Self {
            index: Vec::with_capacity(n),
            fr: Vec::with_capacity(n),
            fc: Vec::with_capacity(n),
        }
    }

    pub(super) fn push(&mut self, index: u32, fr: f32, fc: f32) {
        self.index.push(index);
        self.fr.push(fr);
        self.fc.push(fc);
    }
}

/// Bilinear scan conversion of the display levels `polar` (`cols` beams
/// wide, then a black row and two samples) into `out`.
pub(super) fn scan_convert(polar: &[f32], cols: usize, t: &ScanTable, out: &mut [u8], isa: Isa) {
    isa.run(
        #[inline(always)]
        || scan(polar, cols, t, out),
    )
}

#[inline(always)]
fn scan(p: &[f32], cols: usize, t: &ScanTable, out: &mut [u8]) {
    let last = p.len().saturating_sub(cols + 2);
    for (px, ((&i, &fr), &fc)) in out.iter_mut().zip(t.index.iter().zip(&t.fr).zip(&t.fc)) {
        // Clamped, for the compiler (every index is ≤ `last` by
        // construction).
        let i = (i as usize).min(last);
        let top = p[i] * (1.0 - fc) + p[i + 1] * fc;
        let bottom = p[i + cols] * (1.0 - fc) + p[i + cols + 1] * fc;
        // Non-negative: adding ½ and truncating rounds.
        *px = (top * (1.0 - fr) + bottom * fr + 0.5) as u8;
    }
}

#[inline(always)]
fn band(
    plan: &Plan<'_>,
    rows: Range<usize>,
    s: &mut Scratch,
    env: &mut [f32],
    mut store: impl FnMut(usize, &[f32]),
) {
    let (n_rows, cols, stride) = (plan.rows.len(), plan.cols, plan.stride);
    let slots = plan.axial.len();
    let ha = slots / 2;
    let mut next = rows.start.saturating_sub(ha);
    for r in rows.clone() {
        // The rows the axial kernel reaches, scattered once each.
        while next <= (r + ha).min(n_rows - 1) {
            let rp = &plan.rows[next];
            let slot = (next % slots) * stride;
            let (re, im) = (
                &mut s.ring_re[slot..slot + stride],
                &mut s.ring_im[slot..slot + stride],
            );
            match plan.source {
                Some((sr, si)) => {
                    re.copy_from_slice(&sr[next * stride..(next + 1) * stride]);
                    im.copy_from_slice(&si[next * stride..(next + 1) * stride]);
                }
                None => scatter_row(
                    plan.phantom,
                    &rp.paths,
                    plan.dirs,
                    (rp.from, rp.to),
                    rp.phase,
                    re,
                    im,
                ),
            }
            re[..rp.from].fill(0.0);
            im[..rp.from].fill(0.0);
            re[rp.to..].fill(0.0);
            im[rp.to..].fill(0.0);
            next += 1;
        }
        // Axial: the taps inside the frame, in order (those outside see no
        // tissue).
        s.taps.clear();
        for (t, &w) in plan.axial.iter().enumerate() {
            if let Some(rr) = (r + t).checked_sub(ha).filter(|rr| *rr < n_rows) {
                s.taps.push((w, (rr % slots) * stride));
            }
        }
        convolve_axial(&s.ring_re, &s.taps, &mut s.ax_re);
        convolve_axial(&s.ring_im, &s.taps, &mut s.ax_im);
        // Lateral, only for the displayed columns.
        let k = &plan.lateral[if plan.lateral.len() == 1 { 0 } else { r }];
        let off = plan.margin - k.len() / 2;
        convolve_lateral(&s.ax_re[off..], k, &mut s.lat_re);
        convolve_lateral(&s.ax_im[off..], k, &mut s.lat_im);
        let local = r - rows.start;
        let top_db = plan.top_db - (plan.gain.0 * r as f32 - plan.gain.1);
        let dr = plan.dr;
        let env = &mut env[local * cols..(local + 1) * cols];
        for ((e, l), (re, im)) in env
            .iter_mut()
            .zip(s.levels.iter_mut())
            .zip(s.lat_re.iter().zip(&s.lat_im))
        {
            let e2 = re * re + im * im;
            *e = e2.sqrt();
            *l = ((db_of_power(e2) - top_db + dr) / dr * 255.0).clamp(0.0, 255.0);
        }
        store(local, &s.levels);
    }
}

/// `dst[c] = Σ_t w_t·ring[slot_t + c]`, the taps in order.
#[inline(always)]
fn convolve_axial(ring: &[f32], taps: &[(f32, usize)], dst: &mut [f32]) {
    // Four chunks at a time, then one: independent sums in flight hide the
    // adds' latency.
    let wide = dst.len() / (4 * LANES) * (4 * LANES);
    let (head, tail) = dst.split_at_mut(wide);
    axial_blocks::<{ 4 * LANES }>(ring, taps, head, 0);
    axial_blocks::<LANES>(ring, taps, tail, wide);
}

#[inline(always)]
fn axial_blocks<const N: usize>(ring: &[f32], taps: &[(f32, usize)], dst: &mut [f32], c0: usize) {
    for (b, out) in dst.chunks_exact_mut(N).enumerate() {
        let c = c0 + b * N;
        let mut acc = [0f32; N];
        for &(w, slot) in taps {
            let src = &ring[slot + c..slot + c + N];
            for i in 0..N {
                acc[i] += w * src[i];
            }
        }
        out.copy_from_slice(&acc);
    }
}

/// `dst[c] = Σ_t k_t·src[c + t]`, the taps in order (`src` holds
/// `dst.len() + k.len() − 1` values or more).
#[inline(always)]
fn convolve_lateral(src: &[f32], k: &[f32], dst: &mut [f32]) {
    let wide = dst.len() / (4 * LANES) * (4 * LANES);
    let (head, tail) = dst.split_at_mut(wide);
    lateral_blocks::<{ 4 * LANES }>(src, k, head, 0);
    lateral_blocks::<LANES>(src, k, tail, wide);
}

#[inline(always)]
fn lateral_blocks<const N: usize>(src: &[f32], k: &[f32], dst: &mut [f32], c0: usize) {
    for (b, out) in dst.chunks_exact_mut(N).enumerate() {
        let c = c0 + b * N;
        let mut acc = [0f32; N];
        for (t, &w) in k.iter().enumerate() {
            let s = &src[c + t..c + t + N];
            for i in 0..N {
                acc[i] += w * s[i];
            }
        }
        out.copy_from_slice(&acc);
    }
}
