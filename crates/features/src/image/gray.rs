//! The borrowed 8-bit image and its sampling along rays and strips.

use nalgebra::{Point2, Vector2};

use super::*;

/// An 8-bit grayscale image, row-major, borrowed.
#[derive(Debug, Clone, Copy)]
pub struct GrayImage<'a> {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width·height` pixels, row by row.
    pub data: &'a [u8],
}

impl<'a> GrayImage<'a> {
    /// Checks the size; an error for an empty or inconsistent image.
    pub fn new(width: usize, height: usize, data: &'a [u8]) -> Result<Self, FeatureError> {
        if width < 3 || height < 3 || width.checked_mul(height) != Some(data.len()) {
            return Err(FeatureError::InvalidImage {
                width,
                height,
                len: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Mean of the `(2r+1)²` pixels around `(x, y)` (pixel units), clipped
    /// to the image; `None` outside it.
    #[inline]
    pub(super) fn smoothed(&self, x: f64, y: f64, r: usize) -> Option<f64> {
        // Rounding as `(v + 0.5) as usize` once `v ≥ −0.5` is known: `round`
        // is a libm call on baseline x86-64 (2 % of the extraction).
        if !(x >= -0.5 && y >= -0.5) {
            return None;
        }
        let (cx, cy) = ((x + 0.5) as usize, (y + 0.5) as usize);
        if cx >= self.width || cy >= self.height {
            return None;
        }
        let (x0, x1) = (cx.saturating_sub(r), (cx + r).min(self.width - 1));
        let (y0, y1) = (cy.saturating_sub(r), (cy + r).min(self.height - 1));
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let sum = self
            .box_sum_swar(x0, y0, w, h)
            .unwrap_or_else(|| self.box_sum(x0, y0, w, h));
        Some(sum as f64 / (w * h) as f64)
    }

    /// The sum of the `w × h` pixels from `(x0, y0)`, one at a time.
    pub(super) fn box_sum(&self, x0: usize, y0: usize, w: usize, h: usize) -> u32 {
        (y0..y0 + h)
            .map(|y| {
                let row = y * self.width + x0;
                self.data[row..row + w]
                    .iter()
                    .map(|&v| u32::from(v))
                    .sum::<u32>()
            })
            .sum()
    }

    /// [`Self::box_sum`] eight pixels at a time in a `u64` (SWAR), for boxes
    /// 9–16 pixels wide of at most 256 pixels (the sum then fits the four
    /// 16-bit lanes' total); `None` otherwise, or where the 16 bytes read
    /// per row would pass the image's end. The same integer sum: the
    /// default 11 × 11 box byte by byte was a fifth of the extraction.
    #[inline]
    pub(super) fn box_sum_swar(&self, x0: usize, y0: usize, w: usize, h: usize) -> Option<u32> {
        const LANES: u64 = 0x00ff_00ff_00ff_00ff;
        if !(9..=16).contains(&w) || w * h > 256 {
            return None;
        }
        // The bytes of the second word past the box's width are masked off.
        let keep = u64::MAX >> (8 * (16 - w));
        let last = (y0 + h - 1) * self.width + x0;
        self.data.get(last..last + 16)?;
        let mut acc = 0u64;
        for y in y0..y0 + h {
            let row = y * self.width + x0;
            let bytes = &self.data[row..row + 16];
            let word = |k: usize| {
                let mut b = [0u8; 8];
                b.copy_from_slice(&bytes[k..k + 8]);
                u64::from_le_bytes(b)
            };
            let (lo, hi) = (word(0), word(8) & keep);
            // Pairs of bytes into 16-bit lanes: at most 4·255 per lane a row.
            acc += (lo & LANES) + ((lo >> 8) & LANES) + (hi & LANES) + ((hi >> 8) & LANES);
        }
        // The four lanes' sum in the top lane.
        Some((acc.wrapping_mul(0x0001_0001_0001_0001) >> 48) as u32)
    }

    /// Adds `lut[pixel]`, bilinearly interpolated at `n` points on the
    /// straight walk `p + i·dp` (pixel units), to `sums[i]`; `false` (and
    /// nothing added) if the walk leaves the image.
    ///
    /// The walk is in fixed point, 2⁻²⁰ px (its truncation drifts by under
    /// 2e-3 px over 2048 steps): each sample costs two integer adds and one
    /// bounds check instead of two checked float-to-index conversions
    /// (the checked version was about 80 instructions a sample).
    #[inline]
    pub(super) fn add_walk(
        &self,
        p: Point2<f64>,
        dp: Vector2<f64>,
        lut: &[f64; 256],
        sums: &mut [f64],
    ) -> bool {
        const FRAC: f64 = (1u64 << WALK_BITS) as f64;
        const MASK: i64 = (1 << WALK_BITS) - 1;
        let n = sums.len();
        if n == 0 {
            return true;
        }
        let (x, y, dx, dy) = (p.x * FRAC, p.y * FRAC, dp.x * FRAC, dp.y * FRAC);
        let (lx, ly) = (
            (self.width - 1) as f64 * FRAC,
            (self.height - 1) as f64 * FRAC,
        );
        let last = (n - 1) as f64;
        // In f64 first, before any conversion, so that a huge or NaN input
        // cannot wrap: the start inside, the end near the image.
        let near = |v: f64, limit: f64| v >= -FRAC && v <= limit + FRAC;
        if !(x >= 0.0
            && x < lx
            && y >= 0.0
            && y < ly
            && near(x + last * dx, lx)
            && near(y + last * dy, ly))
        {
            return false;
        }
        // Truncated: `round` is a libm call.
        let (mut x, mut y, dx, dy) = (x as i64, y as i64, dx as i64, dy as i64);
        // Both ends inside (the cell's far corner too) means every sample
        // is: the walk is a straight line.
        let (xe, ye) = (x + (n as i64 - 1) * dx, y + (n as i64 - 1) * dy);
        let (wx, wy) = (
            ((self.width - 1) as i64) << WALK_BITS,
            ((self.height - 1) as i64) << WALK_BITS,
        );
        if !(xe >= 0 && xe < wx && ye >= 0 && ye < wy) {
            return false;
        }
        let w = self.width;
        for sum in sums.iter_mut() {
            let i = (y >> WALK_BITS) as usize * w + (x >> WALK_BITS) as usize;
            let (fx, fy) = (
                (x & MASK) as f64 * (1.0 / FRAC),
                (y & MASK) as f64 * (1.0 / FRAC),
            );
            // One bounds check for the 2×2 cell.
            let cell = &self.data[i..i + w + 2];
            let v = |k: usize| lut[cell[k] as usize];
            let top = v(0) * (1.0 - fx) + v(1) * fx;
            let bottom = v(w) * (1.0 - fx) + v(w + 1) * fx;
            *sum += top * (1.0 - fy) + bottom * fy;
            x += dx;
            y += dy;
        }
        true
    }
}

/// Fractional bits of [`GrayImage::add_walk`]'s fixed point.
pub(super) const WALK_BITS: u32 = 20;
