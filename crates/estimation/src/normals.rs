//! On-line estimation of the object's surface normals along the contour,
//! from successive contours and the probe's known poses: what the
//! model-free moments servo needs in place of an object model.
//!
//! The contour is sampled by rays at fixed angles (the same ray indices
//! frame after frame, as the extraction and the exact section give them).
//! Each ray keeps its last [`NormalOptions::keyframes`] points in the base
//! frame, a new one whenever the point has moved at least
//! [`NormalOptions::min_step`] from the last kept one (so the history keeps
//! its spread when the probe slows down). The normal at ray `k` is across
//! two tangents of the surface there: the contour's (a central difference
//! of the neighbouring rays' points) and the curve the ray's point drew on
//! the surface as the probe swept it (the derivative, at the current
//! plane, of a least-squares polynomial, with its intercept, through the
//! ray's kept points and its current one, as functions of their distance
//! to that plane). It is trusted only when the kept points spread at least
//! [`NormalOptions::min_spread`] across the plane; otherwise the ray keeps
//! its previous estimate, or has none. Oriented outward: its in-plane part
//! along the contour's outward normal.
//!
//! This is our variant of the local estimation of Mebarki, Krupa &
//! Chaumette (2010), which fits local surface parameters by recursive least
//! squares; `docs/moments.md` says what is measured.

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use sonoservo_features::moments::Moments;
use sonoservo_geometry::shape::SectionSample;
use sonoservo_interaction::InteractionError;
use sonoservo_interaction::moments::MomentInteraction;

use crate::EstimationError;

/// Options of the normal estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalOptions {
    /// Points kept per ray. Default 6.
    pub keyframes: usize,
    /// The motion of a ray's point (m) after which a new one is kept.
    /// Default 0.2 mm.
    pub min_step: f64,
    /// The spread across the contour (m, standard deviation along the
    /// second principal axis) below which a fit is not trusted. Default
    /// 0.15 mm.
    pub min_spread: f64,
    /// Rays each side over which the contour's tangent is differenced and
    /// the sweep's direction averaged (against noise). 0: the tangent from
    /// the two neighbours, the direction of the ray alone. Default 2.
    pub smoothing: usize,
    /// Fit the sweep's direction by a quadratic (true) or a line (false,
    /// default). Smoothing 0 with the quadratic is the most accurate on
    /// exact contours (median 0.14° against 2.75°), smoothing 2 with the
    /// line on contours with ±0.1 mm of noise (2.90° against 9.34°), and in
    /// the model-free loop it gives up one run of 52 on exact contours and
    /// doubles the arrivals on noisy ones (`docs/moments.md`).
    pub quadratic: bool,
}

impl Default for NormalOptions {
    fn default() -> Self {
        Self {
            keyframes: 6,
            min_step: 2e-4,
            min_spread: 1.5e-4,
            smoothing: 2,
            quadratic: false,
        }
    }
}

/// The estimator's state: per ray, a ring of kept points and the last
/// normal (base frame). Allocates at construction only.
#[derive(Debug, Clone)]
pub struct NormalEstimator {
    opts: NormalOptions,
    rays: usize,
    /// `rays × keyframes` points, ray-major; NaN where empty.
    kept: Vec<Point3<f64>>,
    /// Next slot to overwrite, per ray.
    next: Vec<usize>,
    /// Current points (base frame), NaN where the ray found none.
    current: Vec<Point3<f64>>,
    /// Last trusted normal per ray (base frame, unit); NaN if none.
    normal: Vec<Vector3<f64>>,
    /// This frame's sweep direction per ray ([`Self::along`]), NaN where
    /// none: each is averaged over up to `2·smoothing + 1` rays.
    sweep_dir: Vec<Vector3<f64>>,
    /// The samples [`Self::moment_interaction`] builds, and the polygon
    /// of the rays with points (kept: no allocation per frame).
    samples: Vec<SectionSample>,
    polygon: Vec<Point2<f64>>,
}

impl NormalEstimator {
    /// An estimator for contours of `rays` rays.
    pub fn new(rays: usize, opts: NormalOptions) -> Result<Self, EstimationError> {
        let bad = |name, value: f64, reason| EstimationError::InvalidOption {
            name,
            value,
            reason,
        };
        if rays < 3 {
            return Err(bad("rays", rays as f64, "at least 3"));
        }
        if opts.keyframes < 2 {
            return Err(bad("keyframes", opts.keyframes as f64, "at least 2"));
        }
        if !(opts.min_step > 0.0 && opts.min_step.is_finite()) {
            return Err(bad("min_step", opts.min_step, "positive and finite"));
        }
        if !(opts.min_spread > 0.0 && opts.min_spread.is_finite()) {
            return Err(bad("min_spread", opts.min_spread, "positive and finite"));
        }
        let nan = Point3::new(f64::NAN, f64::NAN, f64::NAN);
        Ok(Self {
            opts,
            rays,
            kept: vec![nan; rays * opts.keyframes],
            next: vec![0; rays],
            current: vec![nan; rays],
            normal: vec![Vector3::repeat(f64::NAN); rays],
            sweep_dir: vec![Vector3::repeat(f64::NAN); rays],
            samples: vec![SectionSample::default(); rays],
            polygon: vec![Point2::origin(); rays],
        })
    }

    /// Forgets everything.
    pub fn reset(&mut self) {
        let nan = Point3::new(f64::NAN, f64::NAN, f64::NAN);
        self.kept.fill(nan);
        self.next.fill(0);
        self.current.fill(nan);
        self.normal.fill(Vector3::repeat(f64::NAN));
        self.sweep_dir.fill(Vector3::repeat(f64::NAN));
    }

    /// Takes one frame: the contour's points by ray (image plane, m; NaN
    /// where a ray found no edge) at the probe pose `bMs`. Updates every
    /// ray's normal that the points now determine.
    pub fn update(
        &mut self,
        b_m_s: &Isometry3<f64>,
        points: &[Point2<f64>],
    ) -> Result<(), EstimationError> {
        if points.len() != self.rays {
            return Err(EstimationError::InvalidOption {
                name: "points (one per ray)",
                value: points.len() as f64,
                reason: "must equal the estimator's ray count",
            });
        }
        let kf = self.opts.keyframes;
        for (k, p) in points.iter().enumerate() {
            let b = if p.x.is_finite() && p.y.is_finite() {
                b_m_s * Point3::new(p.x, p.y, 0.0)
            } else {
                Point3::new(f64::NAN, f64::NAN, f64::NAN)
            };
            self.current[k] = b;
            if !b.x.is_finite() {
                continue;
            }
            let last = self.kept[k * kf + (self.next[k] + kf - 1) % kf];
            if !last.x.is_finite() || (b - last).norm() >= self.opts.min_step {
                self.kept[k * kf + self.next[k]] = b;
                self.next[k] = (self.next[k] + 1) % kf;
            }
        }
        let z = b_m_s.rotation * Vector3::z();
        for k in 0..self.rays {
            self.sweep_dir[k] = self.along(k, &z).unwrap_or(Vector3::repeat(f64::NAN));
        }
        for k in 0..self.rays {
            if let Some(n) = self.fit(k, points, b_m_s, &z) {
                self.normal[k] = n;
            }
        }
        Ok(())
    }

    /// The direction the sweep follows the surface at ray `j`'s current
    /// point: the derivative at the current plane of a least-squares
    /// polynomial with intercept (quadratic with four points or more and
    /// [`NormalOptions::quadratic`] on, else linear) through the ray's kept
    /// points and its current one, as functions of their distance to that
    /// plane. None if they do not spread [`NormalOptions::min_spread`]
    /// across the plane.
    fn along(&self, j: usize, z: &Vector3<f64>) -> Option<Vector3<f64>> {
        let kf = self.opts.keyframes;
        let here = self.current[j];
        if !here.x.is_finite() {
            return None;
        }
        // Least squares P − P₀ = a + b·h (+ c·h²), h the distance to the
        // plane, over the kept points and the current one (h = 0): the
        // intercept is fitted, so the current point's noise is averaged
        // with the others' rather than pinning the curve.
        let mut sh = [0.0f64; 5];
        let mut r = [Vector3::zeros(); 3];
        let mut count = 0usize;
        let mut add = |d: Vector3<f64>, h: f64| {
            let mut hk = 1.0;
            for v in sh.iter_mut() {
                *v += hk;
                hk *= h;
            }
            r[0] += d;
            r[1] += d * h;
            r[2] += d * (h * h);
            count += 1;
        };
        add(Vector3::zeros(), 0.0);
        for p in self.kept[j * kf..(j + 1) * kf]
            .iter()
            .filter(|p| p.x.is_finite() && **p != here)
        {
            let d = p - here;
            add(d, d.dot(z));
        }
        if count < 3 {
            return None;
        }
        let n = count as f64;
        let mean = sh[1] / n;
        let spread = (sh[2] / n - mean * mean).max(0.0).sqrt();
        if !(spread >= self.opts.min_spread) {
            return None;
        }
        let linear = || (r[1] * n - r[0] * sh[1]) / (n * sh[2] - sh[1] * sh[1]);
        if !(self.opts.quadratic && count >= 4) {
            return Some(linear());
        }
        let a = nalgebra::Matrix3::new(
            sh[0], sh[1], sh[2], sh[1], sh[2], sh[3], sh[2], sh[3], sh[4],
        );
        // Scale by the spread so that the 3 × 3 is well conditioned.
        let (k1, k2) = (1.0 / spread, 1.0 / (spread * spread));
        let d = nalgebra::Matrix3::from_diagonal(&Vector3::new(1.0, k1, k2));
        match (d * a * d).try_inverse() {
            Some(inv) => {
                let row = inv.row(1) * k1;
                Some(r[0] * row[0] + r[1] * (row[1] * k1) + r[2] * (row[2] * k2))
            }
            None => Some(linear()),
        }
    }

    /// The normal of ray `k`: across the contour's tangent (a central
    /// difference over [`NormalOptions::smoothing`] rays each side, at
    /// least one) and the sweep's direction (averaged over as many rays
    /// each side).
    fn fit(
        &self,
        k: usize,
        points: &[Point2<f64>],
        b_m_s: &Isometry3<f64>,
        z: &Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        let n = self.rays;
        let w = self.opts.smoothing.min((n - 1) / 2);
        let mut along = Vector3::zeros();
        for d in 0..=2 * w {
            let a = self.sweep_dir[(k + n + d - w) % n];
            if !a.x.is_finite() {
                return None;
            }
            along += a;
        }
        let span = w.max(1);
        let (a, c) = (points[(k + n - span) % n], points[(k + span) % n]);
        if !(a.x.is_finite() && c.x.is_finite()) {
            return None;
        }
        let t_image = c - a;
        let tangent = b_m_s.rotation * Vector3::new(t_image.x, t_image.y, 0.0);
        let normal = tangent.cross(&along);
        let norm = normal.norm();
        if !(norm > 0.0 && norm.is_finite()) {
            return None;
        }
        let normal = normal / norm;
        // Outward: the in-plane part along the contour's outward normal
        // (counter-clockwise rays).
        let out = b_m_s.rotation * Vector3::new(t_image.y, -t_image.x, 0.0);
        let s = normal.dot(&out);
        if !(s.abs() > 1e-3 * out.norm()) || normal.dot(z).abs() > 0.999 {
            return None;
        }
        Some(if s > 0.0 { normal } else { -normal })
    }

    /// Takes one frame (as [`Self::update`]) and gives what the model-free
    /// moments servo steps with: the moment features and `L̂` of the
    /// contour, its moments from the polygon through the rays' points
    /// (exact for it), the normals estimated here and the tangents by
    /// central differences. Rays without a point (NaN, an edge the image
    /// did not show) are left out: the polygon and the differences run
    /// through the rays that have one. `Ok(None)` while a ray with a point
    /// has no normal yet (before the probe has swept out of its plane), or
    /// fewer than 3 rays have a point. Allocates nothing.
    pub fn moment_interaction(
        &mut self,
        b_m_s: &Isometry3<f64>,
        points: &[Point2<f64>],
    ) -> Result<Option<MomentInteraction>, EstimationError> {
        self.update(b_m_s, points)?;
        let r = b_m_s.rotation.inverse();
        let n = self.rays;
        let present = |k: &usize| points[*k].x.is_finite() && points[*k].y.is_finite();
        // Every ray has a point (exact sections, most frames): the
        // neighbours are the next rays and the polygon is `points`.
        let all = (0..n).all(|k| present(&k));
        let mut count = 0;
        for k in (0..n).filter(present) {
            let normal = self.normal[k];
            if !normal.x.is_finite() {
                return Ok(None);
            }
            // The nearest rays with points on either side.
            let (before, after) = if all {
                ((k + n - 1) % n, (k + 1) % n)
            } else {
                (
                    (1..n).map(|j| (k + n - j) % n).find(present).unwrap_or(k),
                    (1..n).map(|j| (k + j) % n).find(present).unwrap_or(k),
                )
            };
            self.samples[count] = SectionSample {
                point: points[k],
                normal: r * normal,
                tangent: (points[after] - points[before]) / 2.0,
            };
            self.polygon[count] = points[k];
            count += 1;
        }
        if count < 3 {
            return Ok(None);
        }
        let polygon = if all { points } else { &self.polygon[..count] };
        let m = Moments::of_polygon(polygon).map_err(InteractionError::from)?;
        Ok(Some(MomentInteraction::new(&m, &self.samples[..count])?))
    }

    /// The current normals in the probe frame of `bMs` (unit; NaN for rays
    /// without an estimate) written into `out`; the count of rays with one.
    pub fn normals_into(&self, b_m_s: &Isometry3<f64>, out: &mut [Vector3<f64>]) -> usize {
        let r = b_m_s.rotation.inverse();
        let mut known = 0;
        for (o, n) in out.iter_mut().zip(&self.normal) {
            *o = r * n;
            known += usize::from(n.x.is_finite());
        }
        known
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    /// A probe sweeping a sphere of radius 1 cm centred at the base's
    /// origin along its z axis: the contour is a circle whose normals are
    /// known.
    #[test]
    fn a_swept_sphere_gives_its_normals() {
        let rays = 24;
        let mut est = NormalEstimator::new(rays, NormalOptions::default()).unwrap();
        let r0: f64 = 0.01;
        let mut probe = Isometry3::identity();
        let mut out = vec![Vector3::zeros(); rays];
        for frame in 0..12 {
            let z = 0.002 + 0.0003 * frame as f64;
            probe = Isometry3::from_parts(
                Translation3::new(0.0, 0.0, z),
                nalgebra::UnitQuaternion::identity(),
            );
            let rho = (r0 * r0 - z * z).sqrt();
            let pts: Vec<_> = (0..rays)
                .map(|k| {
                    let t = std::f64::consts::TAU * k as f64 / rays as f64;
                    Point2::new(rho * t.cos(), rho * t.sin())
                })
                .collect();
            est.update(&probe, &pts).unwrap();
        }
        let known = est.normals_into(&probe, &mut out);
        assert_eq!(known, rays);
        let z = probe.translation.vector.z;
        let rho = (r0 * r0 - z * z).sqrt();
        for (k, n) in out.iter().enumerate() {
            let t = std::f64::consts::TAU * k as f64 / rays as f64;
            let truth = Vector3::new(rho * t.cos(), rho * t.sin(), z).normalize();
            assert!(n.dot(&truth) > 0.99, "ray {k}: {n} vs {truth}");
        }
        // Rays without an edge in a frame (NaN) are left out of the
        // polygon: the area is the polygon's through the others, the
        // interaction matrix close to the whole contour's; under 3, none.
        let circle: Vec<_> = (0..rays)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / rays as f64;
                Point2::new(rho * t.cos(), rho * t.sin())
            })
            .collect();
        let whole = est.moment_interaction(&probe, &circle).unwrap().unwrap();
        let mut holed = circle.clone();
        for k in [3, 4, 11] {
            holed[k] = Point2::new(f64::NAN, f64::NAN);
        }
        let part = est.moment_interaction(&probe, &holed).unwrap().unwrap();
        let kept: Vec<_> = holed.iter().copied().filter(|p| p.x.is_finite()).collect();
        let want = Moments::of_polygon(&kept).unwrap();
        assert!((part.moments.area() - want.area()).abs() < 1e-15);
        let rel = (part.moment_matrix - whole.moment_matrix).norm() / whole.moment_matrix.norm();
        assert!(rel < 0.05, "{rel}");
        let mut sparse = vec![Point2::new(f64::NAN, f64::NAN); rays];
        sparse[..2].copy_from_slice(&circle[..2]);
        assert!(est.moment_interaction(&probe, &sparse).unwrap().is_none());
    }

    #[test]
    fn no_sweep_no_normals_and_bad_inputs_are_refused() {
        let rays = 12;
        let mut est = NormalEstimator::new(rays, NormalOptions::default()).unwrap();
        let pts: Vec<_> = (0..rays)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / rays as f64;
                Point2::new(0.01 * t.cos(), 0.01 * t.sin())
            })
            .collect();
        for _ in 0..5 {
            est.update(&Isometry3::identity(), &pts).unwrap();
        }
        let mut out = vec![Vector3::zeros(); rays];
        assert_eq!(est.normals_into(&Isometry3::identity(), &mut out), 0);
        assert!(est.update(&Isometry3::identity(), &pts[..3]).is_err());
        assert!(NormalEstimator::new(2, NormalOptions::default()).is_err());
        let bad = NormalOptions {
            min_step: f64::NAN,
            ..NormalOptions::default()
        };
        assert!(NormalEstimator::new(12, bad).is_err());
    }
}
