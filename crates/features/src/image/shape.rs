//! The previous contour's shape, which the tracked strips follow.

use nalgebra::{Point2, Vector2};

/// Harmonics of [`Shape`]: 9 coefficients, fitted to 20 points in the loop.
pub(super) const SHAPE_HARMONICS: usize = 4;

/// A contour's radius about the rays' centre as a short Fourier series,
/// `r(φ) = c₀ + Σₖ cₖ cos kφ + sₖ sin kφ`: smooth where the previous
/// points are noisy, so the strips follow the boundary and not the
/// speckle of the last frame.
#[derive(Debug, Clone, Copy)]
pub(super) struct Shape {
    pub(super) cos: [f64; SHAPE_HARMONICS + 1],
    pub(super) sin: [f64; SHAPE_HARMONICS + 1],
    pub(super) harmonics: usize,
}

impl Shape {
    /// The circle about the centre: the strips are arcs.
    pub(super) const CIRCLE: Self = Self {
        cos: [0.0; SHAPE_HARMONICS + 1],
        sin: [0.0; SHAPE_HARMONICS + 1],
        harmonics: 0,
    };

    /// Least squares on the points' radii, then three passes reweighted
    /// by Huber's weights at 0.5 mm (a whole-ray search can leave a point
    /// centimetres off, which would bend every strip); as many harmonics
    /// as the points allow (two points per harmonic and one more), the
    /// circle if the fit fails.
    pub(super) fn fit(points: &[Point2<f64>], centre: &Point2<f64>) -> Self {
        Self::fit_up_to(points, centre, SHAPE_HARMONICS)
    }

    /// [`Self::fit`] with at most `max` harmonics.
    pub(super) fn fit_up_to(points: &[Point2<f64>], centre: &Point2<f64>, max: usize) -> Self {
        const HUBER: f64 = 0.5e-3;
        let harmonics = ((points.len().saturating_sub(1)) / 2).min(max.min(SHAPE_HARMONICS));
        let mut shape = Self::CIRCLE;
        for pass in 0..4 {
            let weight = |u: &Vector2<f64>, r: f64| {
                if pass == 0 {
                    return 1.0;
                }
                let e = (r - shape.cos[0] - shape.relative_radius(u)).abs();
                if e > HUBER { HUBER / e } else { 1.0 }
            };
            match Self::fit_weighted(points, centre, harmonics, weight) {
                Some(s) => shape = s,
                None => return Self::CIRCLE,
            }
        }
        shape
    }

    pub(super) fn fit_weighted(
        points: &[Point2<f64>],
        centre: &Point2<f64>,
        harmonics: usize,
        weight: impl Fn(&Vector2<f64>, f64) -> f64,
    ) -> Option<Self> {
        use nalgebra::{SMatrix, SVector};
        const N: usize = 2 * SHAPE_HARMONICS + 1;
        let (mut a, mut b) = (SMatrix::<f64, N, N>::zeros(), SVector::<f64, N>::zeros());
        for p in points {
            let d = p - centre;
            let r = d.norm();
            if r == 0.0 {
                continue;
            }
            // The point's direction and radius, shared by its weight and
            // its row.
            let u = d / r;
            let w = weight(&u, r);
            let basis = Self::basis(&u, harmonics);
            // a += (basis·basisᵀ)·w on the used block's upper triangle:
            // each entry's product in that order, as the matrix
            // expression makes it, without its two 9 × 9 temporaries.
            // (The rest of `a` would gain only ±0 and stays +0.)
            let k = 2 * harmonics + 1;
            for col in 0..k {
                for row in 0..=col {
                    a[(row, col)] += (basis[row] * basis[col]) * w;
                }
            }
            b += basis * (w * r);
        }
        for col in 0..N {
            for row in col + 1..N {
                a[(row, col)] = a[(col, row)];
            }
        }
        // Unused harmonics: identity rows, zero coefficients.
        for c in 2 * harmonics + 1..N {
            a[(c, c)] = 1.0;
        }
        let x = a.cholesky()?.solve(&b);
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        let mut shape = Self {
            harmonics,
            ..Self::CIRCLE
        };
        shape.cos[0] = x[0];
        for k in 1..=harmonics {
            shape.cos[k] = x[2 * k - 1];
            shape.sin[k] = x[2 * k];
        }
        Some(shape)
    }

    /// `(1, cos φ, sin φ, …, cos Kφ, sin Kφ)` along the unit direction
    /// `u = (cos φ, sin φ)`, by the angle-addition recurrence.
    pub(super) fn basis(
        u: &Vector2<f64>,
        harmonics: usize,
    ) -> nalgebra::SVector<f64, { 2 * SHAPE_HARMONICS + 1 }> {
        let mut v = nalgebra::SVector::<f64, { 2 * SHAPE_HARMONICS + 1 }>::zeros();
        v[0] = 1.0;
        let (mut s, mut c) = (u.y, u.x);
        for k in 1..=harmonics {
            v[2 * k - 1] = c;
            v[2 * k] = s;
            (s, c) = (s * u.x + c * u.y, c * u.x - s * u.y);
        }
        v
    }

    /// The radius along the unit direction `u`.
    pub(super) fn radius(&self, u: &Vector2<f64>) -> f64 {
        self.cos[0] + self.relative_radius(u)
    }

    /// The radius along the unit direction `u = (cos φ, sin φ)`, less its
    /// constant term (only differences are used).
    pub(super) fn relative_radius(&self, u: &Vector2<f64>) -> f64 {
        // cos kφ, sin kφ by the angle-addition recurrence from u.
        let (s1, c1) = (u.y, u.x);
        let (mut s, mut c, mut r) = (s1, c1, 0.0);
        for k in 1..=self.harmonics {
            r += self.cos[k] * c + self.sin[k] * s;
            (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        }
        r
    }
}

pub(super) fn ray_direction(k: usize, rays: usize) -> Vector2<f64> {
    let angle = std::f64::consts::TAU * k as f64 / rays as f64;
    Vector2::new(angle.cos(), angle.sin())
}

/// Distance from `centre` along `dir` to the farthest crossing of the
/// closed polygon `poly`; `None` if the ray misses it.
pub(super) fn polygon_crossing(
    poly: &[Point2<f64>],
    centre: &Point2<f64>,
    dir: &Vector2<f64>,
) -> Option<f64> {
    let mut best: Option<f64> = None;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = b - a;
        // centre + t·dir = a + u·e
        let den = dir.x * (-e.y) + dir.y * e.x;
        if den.abs() < 1e-300 {
            continue;
        }
        let w = a - centre;
        let t = (w.x * (-e.y) + w.y * e.x) / den;
        let u = (dir.x * w.y - dir.y * w.x) / den;
        // A little slack: the rays often aim at the previous points
        // themselves, and rounding must not let them pass between edges.
        if t >= 0.0 && (-1e-9..=1.0 + 1e-9).contains(&u) {
            best = Some(best.map_or(t, |b: f64| b.max(t)));
        }
    }
    best
}
