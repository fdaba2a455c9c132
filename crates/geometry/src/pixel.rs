//! Eq. 1: the map between image-plane coordinates (m) and pixel coordinates.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::error::{GeometryError, finite};

/// `ix = x/Sx + ixc`, `iy = y/Sy + iyc` (eq. 1 in its general form).
///
/// `Sx`, `Sy` are the pixel's size in metres along each axis; a negative
/// scale flips that axis (e.g. image rows that grow downwards while the
/// probe's y points up). The paper's simplification is
/// [`PixelMapping::identity`].
///
/// ```
/// use sonoservo_geometry::PixelMapping;
/// use nalgebra::Point2;
/// // 0.1 mm pixels, rows growing downwards, image centre at (384, 0).
/// let map = PixelMapping::new(1e-4, -1e-4, 384.0, 0.0)?;
/// let px = map.to_pixel(&Point2::new(0.01, -0.04));
/// assert!((px - Point2::new(484.0, 400.0)).norm() < 1e-9);
/// assert!((map.to_metric(&px) - Point2::new(0.01, -0.04)).norm() < 1e-15);
/// # Ok::<(), sonoservo_geometry::GeometryError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PixelMapping {
    sx: f64,
    sy: f64,
    ixc: f64,
    iyc: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PixelParams {
    sx: f64,
    sy: f64,
    ixc: f64,
    iyc: f64,
}

impl<'de> Deserialize<'de> for PixelMapping {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let p = PixelParams::deserialize(deserializer)?;
        PixelMapping::new(p.sx, p.sy, p.ixc, p.iyc).map_err(serde::de::Error::custom)
    }
}

impl PixelMapping {
    /// A mapping with pixel sizes `sx`, `sy` (m, non-zero, sign = axis
    /// direction) and image centre `(ixc, iyc)` in pixels.
    pub fn new(sx: f64, sy: f64, ixc: f64, iyc: f64) -> Result<Self, GeometryError> {
        if !(sx.is_finite() && sy.is_finite() && sx != 0.0 && sy != 0.0) {
            return Err(GeometryError::InvalidPixelScale { sx, sy });
        }
        finite("image centre ixc", ixc)?;
        finite("image centre iyc", iyc)?;
        Ok(Self { sx, sy, ixc, iyc })
    }

    /// `Sx = Sy = 1`, centre at 0: pixel and metric coordinates coincide.
    pub fn identity() -> Self {
        Self {
            sx: 1.0,
            sy: 1.0,
            ixc: 0.0,
            iyc: 0.0,
        }
    }

    /// Pixel size along x, m (signed).
    pub fn sx(&self) -> f64 {
        self.sx
    }
    /// Pixel size along y, m (signed).
    pub fn sy(&self) -> f64 {
        self.sy
    }
    /// Image centre, pixels.
    pub fn centre(&self) -> Point2<f64> {
        Point2::new(self.ixc, self.iyc)
    }

    /// Metric image point → pixel coordinates.
    #[inline]
    pub fn to_pixel(&self, p: &Point2<f64>) -> Point2<f64> {
        Point2::new(p.x / self.sx + self.ixc, p.y / self.sy + self.iyc)
    }

    /// Pixel coordinates → metric image point.
    #[inline]
    pub fn to_metric(&self, px: &Point2<f64>) -> Point2<f64> {
        Point2::new((px.x - self.ixc) * self.sx, (px.y - self.iyc) * self.sy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_degenerate_scales() {
        for (sx, sy) in [
            (0.0, 1.0),
            (1.0, 0.0),
            (f64::NAN, 1.0),
            (1.0, f64::INFINITY),
        ] {
            assert!(matches!(
                PixelMapping::new(sx, sy, 0.0, 0.0),
                Err(GeometryError::InvalidPixelScale { .. })
            ));
        }
        assert!(matches!(
            PixelMapping::new(1.0, 1.0, f64::NAN, 0.0),
            Err(GeometryError::NonFinite { .. })
        ));
    }

    #[test]
    fn identity_is_identity() {
        let p = Point2::new(0.3, -0.2);
        assert_eq!(PixelMapping::identity().to_pixel(&p), p);
    }

    #[test]
    fn round_trip_with_flipped_axis() {
        let m = PixelMapping::new(-2e-4, 1e-4, 10.0, -3.0).unwrap();
        let p = Point2::new(0.012, -0.034);
        assert!((m.to_metric(&m.to_pixel(&p)) - p).norm() < 1e-16);
    }
}
