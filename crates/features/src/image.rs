//! Contour points from a B-mode image (section V.B of the paper): rays
//! from the previous contour's centroid, the image smoothed against
//! speckle around each ray sample, a second Gaussian along the ray, a
//! one-directional gradient (dark inside to bright outside), and the
//! strongest edge per ray. Rays without a clear edge are dropped.

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};
use sonoservo_geometry::PixelMapping;

use crate::error::FeatureError;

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
        if width < 3 || height < 3 || data.len() != width * height {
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
    fn smoothed(&self, x: f64, y: f64, r: isize) -> Option<f64> {
        let (cx, cy) = (x.round() as isize, y.round() as isize);
        if cx < 0 || cy < 0 || cx >= self.width as isize || cy >= self.height as isize {
            return None;
        }
        let (mut sum, mut n) = (0u32, 0u32);
        for yy in (cy - r).max(0)..=(cy + r).min(self.height as isize - 1) {
            let row = &self.data[yy as usize * self.width..(yy as usize + 1) * self.width];
            for v in
                &row[(cx - r).max(0) as usize..=((cx + r).min(self.width as isize - 1)) as usize]
            {
                sum += *v as u32;
                n += 1;
            }
        }
        Some(sum as f64 / n as f64)
    }
}

/// Options of [`extract_contour`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExtractOptions {
    /// Rays at equal angles. Default 20 (the paper).
    pub rays: usize,
    /// Farthest search along a ray, m. Default 3.5 cm.
    pub max_radius: f64,
    /// Step along a ray, m. Default 0.1 mm (about a pixel; measured: the
    /// same accuracy as 0.05 mm at 0.36 of the cost).
    pub step: f64,
    /// Half-size (pixels) of the square averaged around each ray sample,
    /// against speckle. Default 5 (11×11, about 1.1 × 1.5 mm).
    pub smoothing_radius: usize,
    /// σ of the Gaussian along the ray, m. Default 1 mm (measured: at
    /// 0.4 mm speckle gradients beat the boundary on some rays).
    pub ray_sigma: f64,
    /// Smallest accepted edge: grey-level rise per mm. Default 8.
    pub min_gradient: f64,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        Self {
            rays: 20,
            max_radius: 0.035,
            step: 0.1e-3,
            smoothing_radius: 5,
            ray_sigma: 1.0e-3,
            min_gradient: 8.0,
        }
    }
}

/// The most samples along one ray ([`ExtractOptions::max_radius`] / step).
const MAX_SAMPLES: usize = 2048;

/// Finds up to `opts.rays` contour points (image plane, m) into `points`,
/// searching from `centre` (m; e.g. the previous contour's centroid).
/// Returns how many rays found an edge; the points are in ray order.
/// Allocates nothing.
pub fn extract_contour(
    image: &GrayImage<'_>,
    mapping: &PixelMapping,
    centre: &Point2<f64>,
    opts: &ExtractOptions,
    points: &mut [Point2<f64>],
) -> Result<usize, FeatureError> {
    let samples = (opts.max_radius / opts.step).ceil() as usize;
    if opts.rays < 3
        || points.len() < opts.rays
        || !(opts.step > 0.0)
        || !(opts.max_radius > 0.0)
        || samples > MAX_SAMPLES
        || !(opts.ray_sigma > 0.0)
        || !opts.min_gradient.is_finite()
    {
        return Err(FeatureError::InvalidOption {
            name: "extract options",
            value: opts.rays as f64,
            reason: "rays ≥ 3 (and a buffer that big), step, max_radius, ray_sigma positive, ≤ 2048 samples per ray",
        });
    }
    if !(centre.x.is_finite() && centre.y.is_finite()) {
        return Err(FeatureError::NonFinite { what: "ray origin" });
    }
    let mut profile = [0.0f64; MAX_SAMPLES];
    let mut smooth = [0.0f64; MAX_SAMPLES];
    // The Gaussian along the ray, in samples.
    let sig = opts.ray_sigma / opts.step;
    let half = (3.0 * sig).ceil() as usize;
    if 2 * half + 1 > MAX_SAMPLES {
        return Err(FeatureError::InvalidOption {
            name: "ray_sigma",
            value: opts.ray_sigma,
            reason: "at most 341 steps (6σ must fit the sample buffer)",
        });
    }
    let mut kernel = [0.0f64; MAX_SAMPLES];
    for (j, w) in kernel.iter_mut().enumerate().take(2 * half + 1) {
        *w = (-((j as f64 - half as f64).powi(2)) / (2.0 * sig * sig)).exp();
    }
    let mut found = 0;
    for k in 0..opts.rays {
        let angle = std::f64::consts::TAU * k as f64 / opts.rays as f64;
        let dir = Vector2::new(angle.cos(), angle.sin());
        // Sample the smoothed image along the ray until it leaves the image.
        let mut n = 0;
        while n < samples {
            let p = centre + dir * (n as f64 * opts.step);
            let px = mapping.to_pixel(&p);
            match image.smoothed(px.x, px.y, opts.smoothing_radius as isize) {
                Some(v) => profile[n] = v,
                None => break,
            }
            n += 1;
        }
        if n < 2 * half + 3 {
            continue;
        }
        for i in 0..n {
            let (mut s, mut w) = (0.0, 0.0);
            for j in i.saturating_sub(half)..(i + half + 1).min(n) {
                let g = kernel[j + half - i];
                s += g * profile[j];
                w += g;
            }
            smooth[i] = s / w;
        }
        // One-directional gradient: dark inside to bright outside.
        let (mut best, mut at) = (0.0, 0);
        for i in 1..n - 1 {
            let g = (smooth[i + 1] - smooth[i - 1]) / (2.0 * opts.step * 1e3); // per mm
            if g > best {
                best = g;
                at = i;
            }
        }
        if best >= opts.min_gradient {
            points[found] = centre + dir * (at as f64 * opts.step);
            found += 1;
        }
    }
    Ok(found)
}
