//! The moments of a binary section: a region given pixel by pixel (a
//! segmented image), each pixel the rectangle it covers in the image
//! plane. The integral over each rectangle is exact, so the moments are
//! those of the union of the pixels' rectangles, as
//! [`Moments::of_polygon`] gives them for a polygon.

use sonoservo_geometry::PixelMapping;

use super::{MOMENT_ORDERS, Moments, N_MOMENTS};
use crate::FeatureError;

impl Moments {
    /// The moments of the pixels of `mask` (row-major, `cols × rows`, a
    /// pixel inside where its byte is non-zero), pixel `(col, row)`
    /// covering the image-plane rectangle of half-width `|Sx|/2`,
    /// half-height `|Sy|/2` about `mapping.to_metric((col, row))`.
    ///
    /// Errors: `InvalidImage` when the mask is not `cols × rows` bytes of
    /// at least 3 × 3, `DegenerateSection` when no pixel is inside.
    ///
    /// ```
    /// use nalgebra::Point2;
    /// use sonoservo_features::moments::Moments;
    /// use sonoservo_geometry::PixelMapping;
    /// // 0.1 mm pixels; columns 2..6 and rows 1..3 of an 8 × 4 mask.
    /// let map = PixelMapping::new(1e-4, 1e-4, 0.0, 0.0)?;
    /// let mut mask = [0u8; 32];
    /// for r in 1..3 {
    ///     mask[r * 8 + 2..r * 8 + 6].fill(1);
    /// }
    /// let m = Moments::of_mask(&mask, 8, 4, &map)?;
    /// // The rectangle x ∈ [0.15, 0.55] mm, y ∈ [0.05, 0.25] mm.
    /// let corners = [(1.5e-4, 0.5e-4), (5.5e-4, 0.5e-4), (5.5e-4, 2.5e-4), (1.5e-4, 2.5e-4)];
    /// let poly = Moments::of_polygon(&corners.map(|(x, y)| Point2::new(x, y)))?;
    /// for (a, b) in m.0.iter().zip(&poly.0) {
    ///     assert!((a - b).abs() <= 1e-12 * b.abs());
    /// }
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn of_mask(
        mask: &[u8],
        cols: usize,
        rows: usize,
        mapping: &PixelMapping,
    ) -> Result<Self, FeatureError> {
        if cols < 3 || rows < 3 || cols.checked_mul(rows) != Some(mask.len()) {
            return Err(FeatureError::InvalidImage {
                width: cols,
                height: rows,
                len: mask.len(),
            });
        }
        let (hx, hy) = (mapping.sx().abs(), mapping.sy().abs());
        let mut m = [0.0; N_MOMENTS];
        for (r, row) in mask.chunks_exact(cols).enumerate() {
            // ∫ t^i over a row's or a column's extent, about its centre.
            let y = mapping.to_metric(&nalgebra::Point2::new(0.0, r as f64)).y;
            let ys = centred_powers(y, hy);
            let mut xs = [0.0; 4];
            for (c, _) in row.iter().enumerate().filter(|(_, v)| **v != 0) {
                let x = mapping.to_metric(&nalgebra::Point2::new(c as f64, 0.0)).x;
                let p = centred_powers(x, hx);
                for (a, b) in xs.iter_mut().zip(p) {
                    *a += b;
                }
            }
            for (slot, &(i, j)) in m.iter_mut().zip(&MOMENT_ORDERS) {
                *slot += xs[i] * ys[j];
            }
        }
        if !(m[0] > 0.0) {
            return Err(FeatureError::DegenerateSection {
                area: m[0],
                reason: "no pixel of the mask is inside",
            });
        }
        Ok(Self(m))
    }
}

/// `∫ t^i dt` over `[c − h/2, c + h/2]` for `i = 0..3`, from the centre
/// (no cancellation between the ends' powers).
fn centred_powers(c: f64, h: f64) -> [f64; 4] {
    let h3 = h * h * h;
    [
        h,
        h * c,
        h * c * c + h3 / 12.0,
        h * c * c * c + h3 * c / 4.0,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point2;

    /// An L of two rectangles on a 40 × 30 mask, and its outline.
    fn l_shape() -> (Vec<u8>, Vec<(usize, usize)>) {
        let (cols, rows) = (40, 30);
        let mut mask = vec![0u8; cols * rows];
        for r in 5..25 {
            for c in 10..16 {
                mask[r * cols + c] = 255;
            }
        }
        for r in 19..25 {
            for c in 16..33 {
                mask[r * cols + c] = 1;
            }
        }
        // Pixel-edge corners (col, row), counter-clockwise in pixels.
        let outline = vec![(10, 5), (10, 25), (33, 25), (33, 19), (16, 19), (16, 5)];
        (mask, outline)
    }

    fn check(mapping: PixelMapping) {
        let (mask, outline) = l_shape();
        let m = Moments::of_mask(&mask, 40, 30, &mapping).unwrap();
        // A pixel edge at column c lies at c − ½ in pixel coordinates.
        let corners: Vec<_> = outline
            .iter()
            .map(|&(c, r)| mapping.to_metric(&Point2::new(c as f64 - 0.5, r as f64 - 0.5)))
            .collect();
        let poly = Moments::of_polygon(&corners).unwrap();
        for (k, (a, b)) in m.0.iter().zip(&poly.0).enumerate() {
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1e-30),
                "m[{k}]: {a} against {b}"
            );
        }
    }

    #[test]
    fn a_mask_has_the_moments_of_its_pixels_outline() {
        check(PixelMapping::new(1e-4, 1.4e-4, 20.0, 3.0).unwrap());
    }

    #[test]
    fn a_flipped_axis_changes_nothing_but_the_coordinates() {
        // Rows growing downwards while y points up, as the B-mode frames.
        check(PixelMapping::new(1.04e-4, -1.39e-4, 384.0, 0.0).unwrap());
    }

    #[test]
    fn bad_masks_are_refused() {
        let map = PixelMapping::new(1e-4, 1e-4, 0.0, 0.0).unwrap();
        assert!(matches!(
            Moments::of_mask(&[1; 11], 4, 3, &map),
            Err(FeatureError::InvalidImage { .. })
        ));
        assert!(matches!(
            Moments::of_mask(&[1; 4], 2, 2, &map),
            Err(FeatureError::InvalidImage { .. })
        ));
        assert!(matches!(
            Moments::of_mask(&[0; 12], 4, 3, &map),
            Err(FeatureError::DegenerateSection { .. })
        ));
    }
}
