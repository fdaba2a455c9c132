//! Image moments of a section, and the six moment features of the
//! model-free method (after Mebarki, Krupa & Chaumette, IEEE T-RO 2010).
//!
//! [`Moments`] holds `m_ij = ∬_S x^i·y^j dx dy` for `i + j ≤ 3` (m^(i+j+2)),
//! exactly for a polygon ([`Moments::of_polygon`], Green's theorem edge by
//! edge), by the trapezoid rule for a smooth contour traced by rays at
//! equal angles ([`Moments::of_samples`], exponentially accurate there),
//! or exactly for a binary section, pixel by pixel ([`Moments::of_mask`]).
//! [`moment_features`] maps them to
//! `s = (x_g, y_g, α, √a, φ₁, φ₂)`: centroid (m), orientation (rad),
//! the square root of the area (m), and two invariants to in-plane
//! translation, rotation and scale,
//! `φ₁ = ((μ20 − μ02)² + 4μ11²)/(μ20 + μ02)²` (elongation) and
//! `φ₂ = ((μ30 + μ12)² + (μ21 + μ03)²)/m00⁵` (skewness), with `μ` the
//! central moments; [`moment_features_jacobian`] gives `∂s/∂m` exactly
//! (forward-mode dual numbers). The derivation is in `docs/moments.md`.

use nalgebra::{Point2, SMatrix, Vector6};
use sonoservo_geometry::shape::SectionSample;

use crate::FeatureError;

mod mask;
mod noise;
pub use noise::{MomentMatrix, loops_moment_covariance, polygon_moment_covariance, recentring};

/// How many moments a [`Moments`] holds.
pub const N_MOMENTS: usize = 10;

/// `(i, j)` of each moment, in storage order.
pub const MOMENT_ORDERS: [(usize, usize); N_MOMENTS] = [
    (0, 0),
    (1, 0),
    (0, 1),
    (2, 0),
    (1, 1),
    (0, 2),
    (3, 0),
    (2, 1),
    (1, 2),
    (0, 3),
];

/// How many moment features there are.
pub const N_MOMENT_FEATURES: usize = 6;

/// The features' names, in order.
pub const MOMENT_FEATURE_NAMES: [&str; N_MOMENT_FEATURES] =
    ["xg", "yg", "alpha", "sqrt_a", "phi1", "phi2"];

/// The storage index of `m_ij`, if `i + j ≤ 3`.
pub const fn moment_index(i: usize, j: usize) -> Option<usize> {
    match i + j {
        0 => Some(0),
        1 => Some(1 + j),
        2 => Some(3 + j),
        3 => Some(6 + j),
        _ => None,
    }
}

/// The moments `m_ij`, `i + j ≤ 3`, of a region of the image plane, in
/// the order of [`MOMENT_ORDERS`].
///
/// ```
/// use sonoservo_features::moments::Moments;
/// use nalgebra::Point2;
/// // The unit square [0, 1]²: m00 = 1, m10 = 1/2, m21 = 1/6.
/// let sq = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(x, y)| Point2::new(x, y));
/// let m = Moments::of_polygon(&sq)?;
/// assert!((m.get(0, 0) - 1.0).abs() < 1e-15);
/// assert!((m.get(1, 0) - 0.5).abs() < 1e-15);
/// assert!((m.get(2, 1) - 1.0 / 6.0).abs() < 1e-15);
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments(pub [f64; N_MOMENTS]);

/// Binomial coefficients up to 6.
const fn binomial(n: usize, k: usize) -> f64 {
    let mut r = 1.0;
    let mut i = 0;
    while i < k {
        r = r * (n - i) as f64 / (i + 1) as f64;
        i += 1;
    }
    r
}

/// `C(k+l, l)·C(p−k+q−l, q−l)` for each moment `(p, q)` of
/// [`MOMENT_ORDERS`] and each `k ≤ p`, `l ≤ q`: the polygon formula's
/// weights, tabled at compile time (computed in the loop they were half
/// of a model-free servo step).
const POLYGON_WEIGHTS: [[[f64; 4]; 4]; N_MOMENTS] = {
    let mut w = [[[0.0; 4]; 4]; N_MOMENTS];
    let mut r = 0;
    while r < N_MOMENTS {
        let (p, q) = MOMENT_ORDERS[r];
        let mut k = 0;
        while k <= p {
            let mut l = 0;
            while l <= q {
                w[r][k][l] = binomial(k + l, l) * binomial(p - k + q - l, q - l);
                l += 1;
            }
            k += 1;
        }
        r += 1;
    }
    w
};

impl Moments {
    /// `m_ij` (0 beyond order 3).
    pub fn get(&self, i: usize, j: usize) -> f64 {
        moment_index(i, j).map_or(0.0, |k| self.0[k])
    }

    /// The area `m00`, m².
    pub fn area(&self) -> f64 {
        self.0[0]
    }

    /// The centroid `(m10/m00, m01/m00)`, m.
    pub fn centroid(&self) -> Point2<f64> {
        Point2::new(self.0[1] / self.0[0], self.0[2] / self.0[0])
    }

    /// The exact moments of the polygon through `points` (closed, either
    /// orientation: the area comes out positive). Errors: fewer than 3
    /// points, non-finite points, or an area below 1e-12 of the squared
    /// extent (a degenerate polygon).
    pub fn of_polygon(points: &[Point2<f64>]) -> Result<Self, FeatureError> {
        Self::of_polygons(points, &[points.len()])
    }

    /// The exact moments of a region bounded by several closed polygons,
    /// one after the other in `points`, each ending (exclusive) at its
    /// entry of `loop_ends`: a hole is a loop run the other way from the
    /// outer one (as a mesh's section gives them). The sum's orientation
    /// is taken as a whole (the area comes out positive). Errors as for
    /// [`Self::of_polygon`], for each loop's size, and ends that do not
    /// rise to `points.len()`.
    pub fn of_polygons(points: &[Point2<f64>], loop_ends: &[usize]) -> Result<Self, FeatureError> {
        let mut start = 0;
        for &end in loop_ends {
            if end < start + 3 || end > points.len() {
                return Err(FeatureError::TooFewPoints {
                    got: end.saturating_sub(start),
                    min: 3,
                });
            }
            start = end;
        }
        if start != points.len() {
            return Err(FeatureError::TooFewPoints {
                got: points.len(),
                min: 3,
            });
        }
        if !points.iter().all(|p| p.x.is_finite() && p.y.is_finite()) {
            return Err(FeatureError::NonFinite {
                what: "a polygon point",
            });
        }
        // Green's theorem on each edge (x0, y0) → (x1, y1):
        // m_pq = Σ cross·Σ_kl C(k+l, l)·C(p−k+q−l, q−l)·x0^k x1^(p−k) y0^l y1^(q−l)
        //        / ((p+q+2)(p+q+1)·C(p+q, p)).
        let mut m = [0.0; N_MOMENTS];
        let mut start = 0;
        for &end in loop_ends {
            let ring = &points[start..end];
            for (e, a) in ring.iter().enumerate() {
                let b = &ring[(e + 1) % ring.len()];
                let cross = a.x * b.y - b.x * a.y;
                let px = |p: &Point2<f64>| [1.0, p.x, p.x * p.x, p.x * p.x * p.x];
                let py = |p: &Point2<f64>| [1.0, p.y, p.y * p.y, p.y * p.y * p.y];
                let (x0, x1, y0, y1) = (px(a), px(b), py(a), py(b));
                for ((slot, &(p, q)), w) in m.iter_mut().zip(&MOMENT_ORDERS).zip(&POLYGON_WEIGHTS) {
                    let mut s = 0.0;
                    for k in 0..=p {
                        for l in 0..=q {
                            s += w[k][l] * x0[k] * x1[p - k] * y0[l] * y1[q - l];
                        }
                    }
                    *slot += cross * s;
                }
            }
            start = end;
        }
        for (slot, &(p, q)) in m.iter_mut().zip(&MOMENT_ORDERS) {
            let n = p + q;
            *slot /= ((n + 2) * (n + 1)) as f64 * binomial(n, p);
        }
        let extent = extent2(points.iter().copied());
        Self::oriented(m, extent)
    }

    /// The moments of the region inside a smooth contour traced by rays
    /// at equal angles (such as [`sonoservo_geometry::shape::section_samples`]
    /// gives): the trapezoid rule on Green's line integrals
    /// `m_ij = ½∮(x^(i+1)y^j/(i+1) dy − x^i y^(j+1)/(j+1) dx)` with the
    /// samples' tangents. Errors as for [`Self::of_polygon`].
    pub fn of_samples(samples: &[SectionSample]) -> Result<Self, FeatureError> {
        if samples.len() < 3 {
            return Err(FeatureError::TooFewPoints {
                got: samples.len(),
                min: 3,
            });
        }
        let finite = samples.iter().all(|s| {
            s.point
                .coords
                .iter()
                .chain(s.tangent.iter())
                .all(|v| v.is_finite())
        });
        if !finite {
            return Err(FeatureError::NonFinite {
                what: "a contour sample",
            });
        }
        let mut m = [0.0; N_MOMENTS];
        for s in samples {
            let (x, y) = (s.point.x, s.point.y);
            let xp = [1.0, x, x * x, x * x * x, x * x * x * x];
            let yp = [1.0, y, y * y, y * y * y, y * y * y * y];
            for (slot, &(i, j)) in m.iter_mut().zip(&MOMENT_ORDERS) {
                *slot += 0.5
                    * (xp[i + 1] * yp[j] / (i + 1) as f64 * s.tangent.y
                        - xp[i] * yp[j + 1] / (j + 1) as f64 * s.tangent.x);
            }
        }
        Self::oriented(m, extent2(samples.iter().map(|s| s.point)))
    }

    /// Flips a clockwise result and refuses a degenerate one.
    fn oriented(mut m: [f64; N_MOMENTS], extent2: f64) -> Result<Self, FeatureError> {
        if m[0] < 0.0 {
            m.iter_mut().for_each(|v| *v = -*v);
        }
        if !(m[0] > 1e-12 * extent2) || !m.iter().all(|v| v.is_finite()) {
            return Err(FeatureError::DegenerateSection {
                area: m[0],
                reason: "the contour encloses (almost) no area",
            });
        }
        Ok(Self(m))
    }
}

/// The squared diagonal of the points' bounding box.
fn extent2(points: impl Iterator<Item = Point2<f64>>) -> f64 {
    let (mut lo, mut hi) = (
        Point2::new(f64::MAX, f64::MAX),
        Point2::new(f64::MIN, f64::MIN),
    );
    for p in points {
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    }
    (hi - lo).norm_squared()
}

/// What the feature map needs of a number: a field with `sqrt` and `atan2`.
trait Real:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
{
    fn constant(v: f64) -> Self;
    fn sqrt(self) -> Self;
    fn atan2(self, x: Self) -> Self;
}

impl Real for f64 {
    fn constant(v: f64) -> Self {
        v
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
}

/// A value and its partial derivatives with respect to the ten moments.
#[derive(Clone, Copy)]
struct Dual {
    v: f64,
    d: [f64; N_MOMENTS],
}

impl Dual {
    fn map(self, v: f64, dv: f64) -> Self {
        Self {
            v,
            d: self.d.map(|x| x * dv),
        }
    }
    fn combine(self, o: Self, v: f64, ds: f64, dos: f64) -> Self {
        Self {
            v,
            d: std::array::from_fn(|k| self.d[k] * ds + o.d[k] * dos),
        }
    }
}

impl std::ops::Add for Dual {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        self.combine(o, self.v + o.v, 1.0, 1.0)
    }
}
impl std::ops::Sub for Dual {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        self.combine(o, self.v - o.v, 1.0, -1.0)
    }
}
impl std::ops::Mul for Dual {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        self.combine(o, self.v * o.v, o.v, self.v)
    }
}
impl std::ops::Div for Dual {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        let q = self.v / o.v;
        self.combine(o, q, 1.0 / o.v, -q / o.v)
    }
}

impl Real for Dual {
    fn constant(v: f64) -> Self {
        Self {
            v,
            d: [0.0; N_MOMENTS],
        }
    }
    fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        self.map(r, 0.5 / r)
    }
    fn atan2(self, x: Self) -> Self {
        let r2 = x.v * x.v + self.v * self.v;
        self.combine(x, self.v.atan2(x.v), x.v / r2, -self.v / r2)
    }
}

/// The feature map, for any [`Real`].
fn features_of<T: Real>(m: &[T; N_MOMENTS]) -> [T; N_MOMENT_FEATURES] {
    let c = T::constant;
    let [m00, m10, m01, m20, m11, m02, m30, m21, m12, m03] = *m;
    let (xg, yg) = (m10 / m00, m01 / m00);
    let mu20 = m20 - xg * m10;
    let mu11 = m11 - xg * m01;
    let mu02 = m02 - yg * m01;
    let mu30 = m30 - c(3.0) * xg * m20 + c(2.0) * xg * xg * m10;
    let mu21 = m21 - c(2.0) * xg * m11 - yg * m20 + c(2.0) * xg * xg * m01;
    let mu12 = m12 - c(2.0) * yg * m11 - xg * m02 + c(2.0) * yg * yg * m10;
    let mu03 = m03 - c(3.0) * yg * m02 + c(2.0) * yg * yg * m01;
    let diff = mu20 - mu02;
    let trace = mu20 + mu02;
    let alpha = c(0.5) * (c(2.0) * mu11).atan2(diff);
    let phi1 = (diff * diff + c(4.0) * mu11 * mu11) / (trace * trace);
    let (re, im) = (mu30 + mu12, mu21 + mu03);
    let m00_2 = m00 * m00;
    let phi2 = (re * re + im * im) / (m00_2 * m00_2 * m00);
    [xg, yg, alpha, m00.sqrt(), phi1, phi2]
}

/// Refuses moments the features are not defined for.
fn check(m: &Moments) -> Result<(), FeatureError> {
    if !m.0.iter().all(|v| v.is_finite()) {
        return Err(FeatureError::NonFinite { what: "a moment" });
    }
    let c = m.centroid();
    let trace = m.get(2, 0) + m.get(0, 2) - m.area() * (c.x * c.x + c.y * c.y);
    if !(m.area() > 0.0) || !(trace > 0.0) || !c.x.is_finite() || !c.y.is_finite() {
        return Err(FeatureError::DegenerateSection {
            area: m.area(),
            reason: "the moments describe no region (area or spread not positive)",
        });
    }
    Ok(())
}

/// The six moment features `(x_g, y_g, α, √a, φ₁, φ₂)` of `m` (module doc).
///
/// ```
/// use sonoservo_features::moments::{Moments, moment_features};
/// use nalgebra::Point2;
/// // A 2 × 1 rectangle centred at (3, 0) along x: α = 0, φ₁ = (3/5)².
/// let r = [(2.0, -0.5), (4.0, -0.5), (4.0, 0.5), (2.0, 0.5)].map(|(x, y)| Point2::new(x, y));
/// let s = moment_features(&Moments::of_polygon(&r)?)?;
/// assert!((s[0] - 3.0).abs() < 1e-12 && s[1].abs() < 1e-12 && s[2].abs() < 1e-12);
/// assert!((s[3] - 2f64.sqrt()).abs() < 1e-12);
/// assert!((s[4] - 0.36).abs() < 1e-12 && s[5].abs() < 1e-12);
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub fn moment_features(m: &Moments) -> Result<Vector6<f64>, FeatureError> {
    check(m)?;
    Ok(Vector6::from(features_of(&m.0)))
}

/// The features and their Jacobian `∂s/∂m` (6 × 10, columns in the order
/// of [`MOMENT_ORDERS`]).
pub fn moment_features_jacobian(
    m: &Moments,
) -> Result<(Vector6<f64>, SMatrix<f64, N_MOMENT_FEATURES, N_MOMENTS>), FeatureError> {
    check(m)?;
    let duals: [Dual; N_MOMENTS] = std::array::from_fn(|k| {
        let mut d = [0.0; N_MOMENTS];
        d[k] = 1.0;
        Dual { v: m.0[k], d }
    });
    let s = features_of(&duals);
    Ok((
        Vector6::from_fn(|r, _| s[r].v),
        SMatrix::from_fn(|r, c| s[r].d[c]),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth, lumpy contour of `n` points (also the noise module's).
    pub(super) fn lumpy_polygon(n: usize) -> Vec<Point2<f64>> {
        (0..n)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / n as f64;
                let r = 0.01 * (1.0 + 0.2 * (2.0 * t).cos() + 0.1 * (3.0 * t + 0.4).sin());
                Point2::new(0.003 + r * t.cos(), -0.02 + r * t.sin())
            })
            .collect()
    }

    #[test]
    fn polygon_moments_match_the_explicit_formulas() {
        // A triangle's moments by the textbook vertex formulas.
        let t = [
            Point2::new(0.1, 0.2),
            Point2::new(1.3, -0.4),
            Point2::new(0.7, 1.1),
        ];
        let m = Moments::of_polygon(&t).unwrap();
        let (mut m00, mut m20, mut m11, mut m21) = (0.0, 0.0, 0.0, 0.0);
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            let c = a.x * b.y - b.x * a.y;
            m00 += c / 2.0;
            m20 += c * (a.x * a.x + a.x * b.x + b.x * b.x) / 12.0;
            m11 += c * (a.x * b.y + 2.0 * a.x * a.y + 2.0 * b.x * b.y + b.x * a.y) / 24.0;
            m21 += c
                * (a.x * a.x * (3.0 * a.y + b.y)
                    + 2.0 * a.x * b.x * (a.y + b.y)
                    + b.x * b.x * (a.y + 3.0 * b.y))
                / 60.0;
        }
        for (got, want) in [
            (m.get(0, 0), m00),
            (m.get(2, 0), m20),
            (m.get(1, 1), m11),
            (m.get(2, 1), m21),
        ] {
            assert!((got - want).abs() < 1e-14, "{got} vs {want}");
        }
        // Clockwise gives the same moments.
        let cw = [t[2], t[1], t[0]];
        let back = Moments::of_polygon(&cw).unwrap();
        for k in 0..N_MOMENTS {
            assert!((back.0[k] - m.0[k]).abs() < 1e-15, "moment {k}");
        }
    }

    #[test]
    fn a_disc_has_its_closed_form_moments() {
        // m20 of a disc of radius r about its centre is π r⁴/4; m30 about
        // an offset centre follows from the binomial expansion.
        let n = 4000;
        let (r, cx, cy) = (0.02, 0.01, -0.03);
        let pts: Vec<_> = (0..n)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / n as f64;
                Point2::new(cx + r * t.cos(), cy + r * t.sin())
            })
            .collect();
        let m = Moments::of_polygon(&pts).unwrap();
        let pi = std::f64::consts::PI;
        let a = pi * r * r;
        let i2 = pi * r.powi(4) / 4.0;
        let want = [
            a,
            a * cx,
            a * cy,
            i2 + a * cx * cx,
            a * cx * cy,
            i2 + a * cy * cy,
            3.0 * cx * i2 + a * cx.powi(3),
            cy * i2 + a * cx * cx * cy,
            cx * i2 + a * cx * cy * cy,
            3.0 * cy * i2 + a * cy.powi(3),
        ];
        for k in 0..N_MOMENTS {
            let scale = a * 0.05f64.powi((MOMENT_ORDERS[k].0 + MOMENT_ORDERS[k].1) as i32);
            assert!((m.0[k] - want[k]).abs() < 2e-6 * scale, "moment {k}");
        }
    }

    #[test]
    fn features_are_invariant_where_they_should_be() {
        let p = lumpy_polygon(200);
        let s = moment_features(&Moments::of_polygon(&p).unwrap()).unwrap();
        // Rotate by 0.3 rad about a point and scale by 1.7.
        let (c, sn) = (0.3f64.cos(), 0.3f64.sin());
        let q: Vec<_> = p
            .iter()
            .map(|v| {
                Point2::new(
                    1.7 * (c * v.x - sn * v.y) + 0.02,
                    1.7 * (sn * v.x + c * v.y) - 0.01,
                )
            })
            .collect();
        let t = moment_features(&Moments::of_polygon(&q).unwrap()).unwrap();
        assert!((t[2] - s[2] - 0.3).abs() < 1e-12);
        assert!((t[3] / s[3] - 1.7).abs() < 1e-12);
        assert!((t[4] - s[4]).abs() < 1e-12 * s[4]);
        assert!((t[5] - s[5]).abs() < 1e-10 * s[5]);
        assert!(s[5] > 0.0 && s[4] > 0.0);
    }

    #[test]
    fn the_jacobian_matches_central_differences() {
        let m = Moments::of_polygon(&lumpy_polygon(60)).unwrap();
        let (s, j) = moment_features_jacobian(&m).unwrap();
        assert_eq!(s, moment_features(&m).unwrap());
        for k in 0..N_MOMENTS {
            let h = 1e-6 * m.0[k].abs().max(1e-12);
            let mut p = m;
            let mut q = m;
            p.0[k] += h;
            q.0[k] -= h;
            let fd = (moment_features(&p).unwrap() - moment_features(&q).unwrap()) / (2.0 * h);
            let col = j.column(k);
            let err = (fd - col).norm() / col.norm().max(fd.norm()).max(1e-300);
            assert!(err < 1e-6, "column {k}: {err:e}");
        }
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let line = [
            Point2::new(0.0, 0.0),
            Point2::new(1.0, 1.0),
            Point2::new(2.0, 2.0),
        ];
        assert!(matches!(
            Moments::of_polygon(&line),
            Err(FeatureError::DegenerateSection { .. })
        ));
        assert!(Moments::of_polygon(&line[..2]).is_err());
        let nan = [
            Point2::new(0.0, 0.0),
            Point2::new(f64::NAN, 1.0),
            Point2::new(2.0, 0.0),
        ];
        assert!(matches!(
            Moments::of_polygon(&nan),
            Err(FeatureError::NonFinite { .. })
        ));
        assert!(moment_features(&Moments([0.0; N_MOMENTS])).is_err());
        let mut m = Moments::of_polygon(&lumpy_polygon(30)).unwrap();
        m.0[4] = f64::INFINITY;
        assert!(moment_features(&m).is_err());
        assert_eq!(moment_index(2, 2), None);
        for (k, &(i, j)) in MOMENT_ORDERS.iter().enumerate() {
            assert_eq!(moment_index(i, j), Some(k));
        }
    }
}
