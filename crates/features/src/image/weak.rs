//! The second pass: rays the strongest-gradient search left without an
//! edge, searched again where the other rays (or the previous contour)
//! put the boundary.
//!
//! Why: a boundary's contrast is not the same all round. In SIMUS frames
//! beamformed with the whole aperture (`tests/data/simus`, where the
//! clutter fills the lesions in) the lesion's upper arc is 3–4 dB above its
//! inside, the lower arc 8–11 dB: the gradient of an 11 × 11 box along
//! one ray is then no larger than the speckle's, and the strongest-gradient
//! search drops a run of rays. Averaged across a strip that follows the
//! boundary, the step stands out of the speckle again, but only where the
//! boundary is known to be, so the second pass looks only there.

use nalgebra::Point2;

use super::*;

/// Where the boundary is expected on a ray without a point.
pub(super) enum Expect<'p> {
    /// Where the ray crosses this contour (tracking: the previous one).
    Contour(&'p [Point2<f64>]),
    /// Where the shape puts it.
    Shape,
}

impl Rays<'_, '_> {
    /// Completes `points[..found]` (the contour points of the rays that
    /// found an edge, in ray order, on rays from `centre`): each ray
    /// without a point, where `expect` puts the boundary on it, is
    /// refined there ([`Self::refine_with_contrast`], strips bent along
    /// `shape`) and takes the step if it lies within `tolerance` (m) of
    /// that and is at least [`ExtractOptions::weak_edge_db`] of contrast.
    /// Returns the new count; the points stay in ray order. `points`
    /// holds at least `opts.rays`.
    pub(super) fn weak_rays(
        &mut self,
        centre: &Point2<f64>,
        points: &mut [Point2<f64>],
        found: usize,
        shape: &Shape,
        tolerance: f64,
        expect: Expect<'_>,
    ) -> usize {
        let opts = self.opts;
        let rays = opts.rays;
        if !opts.weak_pass() || found >= rays {
            return found;
        }
        let min_ratio = 10f64.powf(opts.weak_edge_db / 10.0);
        // Each point to its ray's slot, from the last (a ray's slot is at
        // or after its point's place), the empty slots marked NaN.
        let gap = Point2::new(f64::NAN, f64::NAN);
        let mut next = rays;
        for j in (0..found).rev() {
            let k = ray_index(&points[j], centre, rays).clamp(j, next - 1);
            let p = points[j];
            points[k + 1..next].fill(gap);
            points[k] = p;
            next = k;
        }
        points[..next].fill(gap);
        for (k, slot) in points.iter_mut().enumerate().take(rays) {
            if !slot.x.is_nan() {
                continue;
            }
            let dir = ray_direction(k, rays);
            let expected = match expect {
                Expect::Contour(contour) => polygon_crossing(contour, centre, &dir),
                Expect::Shape => Some(shape.radius(&dir)),
            };
            let Some(r) = expected.filter(|r| *r > 0.0 && *r < opts.max_radius) else {
                continue;
            };
            if let Some((t, ratio)) = self.refine_with_contrast(centre, &dir, r, shape)
                && (t - r).abs() <= tolerance
                && ratio >= min_ratio
            {
                *slot = centre + dir * t;
            }
        }
        let mut count = 0;
        for k in 0..rays {
            if !points[k].x.is_nan() {
                points[count] = points[k];
                count += 1;
            }
        }
        count
    }

    /// [`Self::extract`]'s second pass, round after round while it gains
    /// points: the shape of the points found, with the harmonics the
    /// widest run of rays without a point allows (a harmonic's half
    /// period spans it, so the series cannot swing in it); the points more
    /// than [`OFF_SHAPE`] off it dropped once that is all
    /// [`SHAPE_HARMONICS`], more than the tracking band before; then the
    /// rays without a point searched where the shape puts the boundary,
    /// within the same distance. Each round's points narrow the runs, so
    /// the next shape may take more harmonics. Only with a third of the
    /// rays found (measured on a SIMUS frame whose first pass found 9 of
    /// 20: 13 with a third, 9 with half).
    pub(super) fn complete_from_shape(
        &mut self,
        centre: &Point2<f64>,
        points: &mut [Point2<f64>],
        mut found: usize,
    ) -> usize {
        let rays = self.opts.rays;
        if !self.opts.weak_pass() {
            return found;
        }
        for _ in 0..rays {
            if 3 * found < rays {
                break;
            }
            let gap = widest_gap(&points[..found], centre, rays);
            let harmonics = rays / (2 * gap).max(1);
            let shape = Shape::fit_up_to(&points[..found], centre, harmonics);
            // A shape with fewer harmonics bends less than the boundary:
            // it is trusted only to the tracking band.
            let tolerance = if harmonics >= SHAPE_HARMONICS {
                OFF_SHAPE
            } else {
                self.opts.track_band
            };
            let kept = drop_off_shape(points, found, centre, &shape, tolerance);
            let now = self.weak_rays(centre, points, kept, &shape, tolerance, Expect::Shape);
            let settled = now == found;
            found = now;
            if settled {
                break;
            }
        }
        found
    }
}

/// How far (m) a point may lie from the shape of a whole contour
/// ([`SHAPE_HARMONICS`] harmonics): measured on a SIMUS frame, the points
/// on the boundary within 0.3 mm of it, a speckle edge on the lesion's
/// faint arc 1.26 mm out.
const OFF_SHAPE: f64 = 1.0e-3;

/// Keeps the points of `points[..found]` within `tolerance` (m) of
/// `shape` (in order); returns how many.
fn drop_off_shape(
    points: &mut [Point2<f64>],
    found: usize,
    centre: &Point2<f64>,
    shape: &Shape,
    tolerance: f64,
) -> usize {
    let mut kept = 0;
    for j in 0..found {
        let d = points[j] - centre;
        let r = d.norm();
        if r > 0.0 && (r - shape.radius(&(d / r))).abs() <= tolerance {
            points[kept] = points[j];
            kept += 1;
        }
    }
    kept
}

/// The longest run of rays without a point (of `rays` from `centre`;
/// `points` in ray order, at least one), going round.
fn widest_gap(points: &[Point2<f64>], centre: &Point2<f64>, rays: usize) -> usize {
    let index = |p| ray_index(p, centre, rays);
    let (first, last) = (index(&points[0]), index(&points[points.len() - 1]));
    let mut widest = first + rays - last - 1;
    for w in points.windows(2) {
        widest = widest.max(index(&w[1]).saturating_sub(index(&w[0]) + 1));
    }
    widest
}

/// The ray (of `rays` from `centre`) that `p` lies on.
pub(super) fn ray_index(p: &Point2<f64>, centre: &Point2<f64>, rays: usize) -> usize {
    let d = p - centre;
    let turn = d.y.atan2(d.x).rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
    ((turn * rays as f64).round() as usize) % rays
}
