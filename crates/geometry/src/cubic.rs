//! Bivariate polynomials of degree at most 3: the image curve
//! `F(x, y) = Σ_{i+j≤3} a_ij·xⁱ·yʲ` of eq. 6.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Number of coefficients of a bivariate cubic.
pub const N_COEFFS: usize = 10;

/// The exponents `(i, j)` of each stored coefficient `a_ij`, in storage order:
/// graded by total degree, then by decreasing power of x:
/// `a00, a10, a01, a20, a11, a02, a30, a21, a12, a03`.
pub const MONOMIALS: [(usize, usize); N_COEFFS] = [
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

/// Storage index of `a_ij` (requires `i + j ≤ 3`).
#[inline]
pub const fn index(i: usize, j: usize) -> usize {
    let deg = i + j;
    // Start of degree `deg` is deg·(deg+1)/2; within it, decreasing i.
    deg * (deg + 1) / 2 + (deg - i)
}

/// A bivariate polynomial of degree ≤ 3 with coefficients in [`MONOMIALS`]
/// order. With lengths in metres, `a_ij` has unit m^-(i+j) when `F` is
/// dimensionless.
///
/// ```
/// use sonoservo_geometry::Cubic;
/// // F = x³ + y − 2
/// let mut f = Cubic::zero();
/// *f.coeff_mut(3, 0) = 1.0;
/// *f.coeff_mut(0, 1) = 1.0;
/// *f.coeff_mut(0, 0) = -2.0;
/// assert_eq!(f.eval(1.0, 1.0), 0.0);
/// assert_eq!(f.gradient(1.0, 1.0), nalgebra::Vector2::new(3.0, 1.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cubic {
    /// Coefficients in [`MONOMIALS`] order.
    pub coeffs: [f64; N_COEFFS],
}

impl Default for Cubic {
    fn default() -> Self {
        Self::zero()
    }
}

impl Cubic {
    /// The zero polynomial.
    pub const fn zero() -> Self {
        Self {
            coeffs: [0.0; N_COEFFS],
        }
    }

    /// From coefficients in [`MONOMIALS`] order.
    pub const fn new(coeffs: [f64; N_COEFFS]) -> Self {
        Self { coeffs }
    }

    /// The constant polynomial `c`.
    #[inline]
    pub fn constant(c: f64) -> Self {
        let mut p = Self::zero();
        p.coeffs[0] = c;
        p
    }

    /// The affine polynomial `cx·x + cy·y + c0`.
    #[inline]
    pub fn affine(cx: f64, cy: f64, c0: f64) -> Self {
        let mut p = Self::zero();
        p.coeffs[0] = c0;
        p.coeffs[1] = cx;
        p.coeffs[2] = cy;
        p
    }

    /// The coefficient `a_ij`.
    #[inline]
    pub fn coeff(&self, i: usize, j: usize) -> f64 {
        self.coeffs[index(i, j)]
    }

    /// A mutable reference to `a_ij`.
    #[inline]
    pub fn coeff_mut(&mut self, i: usize, j: usize) -> &mut f64 {
        &mut self.coeffs[index(i, j)]
    }

    /// Whether every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.coeffs.iter().all(|c| c.is_finite())
    }

    /// The monomials `xⁱyʲ` at `(x, y)`, in [`MONOMIALS`] order.
    #[inline]
    pub fn monomials(x: f64, y: f64) -> [f64; N_COEFFS] {
        let (x2, y2) = (x * x, y * y);
        [1.0, x, y, x2, x * y, y2, x2 * x, x2 * y, x * y2, y2 * y]
    }

    /// The partial derivatives of the monomials with respect to x and y.
    #[inline]
    pub fn monomial_gradients(x: f64, y: f64) -> ([f64; N_COEFFS], [f64; N_COEFFS]) {
        let (x2, y2, xy) = (x * x, y * y, x * y);
        (
            [0.0, 1.0, 0.0, 2.0 * x, y, 0.0, 3.0 * x2, 2.0 * xy, y2, 0.0],
            [0.0, 0.0, 1.0, 0.0, x, 2.0 * y, 0.0, x2, 2.0 * xy, 3.0 * y2],
        )
    }

    /// `F(x, y)`.
    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        let m = Self::monomials(x, y);
        self.coeffs.iter().zip(m.iter()).map(|(a, b)| a * b).sum()
    }

    /// `∇F(x, y)`.
    #[inline]
    pub fn gradient(&self, x: f64, y: f64) -> Vector2<f64> {
        let (gx, gy) = Self::monomial_gradients(x, y);
        let dot = |g: &[f64; N_COEFFS]| self.coeffs.iter().zip(g.iter()).map(|(a, b)| a * b).sum();
        Vector2::new(dot(&gx), dot(&gy))
    }

    /// The total degree of the highest non-zero coefficient (0 for the zero polynomial).
    pub fn degree(&self) -> usize {
        MONOMIALS
            .iter()
            .zip(self.coeffs.iter())
            .filter(|(_, c)| **c != 0.0)
            .map(|((i, j), _)| i + j)
            .max()
            .unwrap_or(0)
    }

    /// `self · other`, for factors whose degrees add up to at most 3.
    ///
    /// Terms of higher degree do not fit the type and are dropped; callers
    /// in this crate only multiply factors whose degrees add up to ≤ 3 by
    /// construction (the public [`Cubic::checked_mul`] checks it).
    pub(crate) fn mul_low(&self, other: &Self) -> Self {
        let mut out = Self::zero();
        for (ka, &(ia, ja)) in MONOMIALS.iter().enumerate() {
            let ca = self.coeffs[ka];
            if ca == 0.0 {
                continue;
            }
            for (kb, &(ib, jb)) in MONOMIALS.iter().enumerate() {
                let cb = other.coeffs[kb];
                if cb == 0.0 || ia + ib + ja + jb > 3 {
                    continue;
                }
                out.coeffs[index(ia + ib, ja + jb)] += ca * cb;
            }
        }
        out
    }

    /// `self · (cx·x + cy·y + c0)` for `self` of degree ≤ 2 (the product's
    /// degree-4 terms do not exist then). The hot path of the section
    /// coefficients: a fixed 6×3 update instead of [`Cubic::checked_mul`]'s
    /// 10×10 loop with branches.
    #[inline]
    pub(crate) fn mul_affine(&self, cx: f64, cy: f64, c0: f64) -> Self {
        // Storage index of x·m_k and y·m_k for the 6 monomials of degree ≤ 2.
        const TIMES_X: [usize; 6] = [1, 3, 4, 6, 7, 8];
        const TIMES_Y: [usize; 6] = [2, 4, 5, 7, 8, 9];
        // Precondition (all callers: affine or quadratic factors): no
        // degree-3 terms in `self`, whose products with x or y would not fit.
        // Not asserted: with non-finite inputs (rejected later by the callers'
        // finiteness checks) the zero slots hold NaN.
        let mut out = self.scale(c0);
        for k in 0..6 {
            let a = self.coeffs[k];
            out.coeffs[TIMES_X[k]] += a * cx;
            out.coeffs[TIMES_Y[k]] += a * cy;
        }
        out
    }

    /// `self · other`, or `None` if the product's degree exceeds 3.
    pub fn checked_mul(&self, other: &Self) -> Option<Self> {
        (self.degree() + other.degree() <= 3).then(|| self.mul_low(other))
    }

    /// `x · self`, or `None` if `self` has terms of degree 3.
    pub fn mul_x(&self) -> Option<Self> {
        self.checked_mul(&Self::affine(1.0, 0.0, 0.0))
    }

    /// `y · self`, or `None` if `self` has terms of degree 3.
    pub fn mul_y(&self) -> Option<Self> {
        self.checked_mul(&Self::affine(0.0, 1.0, 0.0))
    }

    /// `∂F/∂x` as a polynomial.
    #[inline]
    pub fn dx(&self) -> Self {
        let mut out = Self::zero();
        for (k, &(i, j)) in MONOMIALS.iter().enumerate() {
            if i > 0 {
                out.coeffs[index(i - 1, j)] += i as f64 * self.coeffs[k];
            }
        }
        out
    }

    /// `∂F/∂y` as a polynomial.
    #[inline]
    pub fn dy(&self) -> Self {
        let mut out = Self::zero();
        for (k, &(i, j)) in MONOMIALS.iter().enumerate() {
            if j > 0 {
                out.coeffs[index(i, j - 1)] += j as f64 * self.coeffs[k];
            }
        }
        out
    }

    /// `self + other`.
    #[inline]
    pub fn add(&self, other: &Self) -> Self {
        let mut out = *self;
        for (o, b) in out.coeffs.iter_mut().zip(other.coeffs.iter()) {
            *o += b;
        }
        out
    }

    /// `k · self`.
    #[inline]
    pub fn scale(&self, k: f64) -> Self {
        let mut out = *self;
        for o in out.coeffs.iter_mut() {
            *o *= k;
        }
        out
    }

    /// The polynomial `G(x, y) = F(s·x + tx, s·y + ty)`: a change of image
    /// coordinates by a uniform scale and a shift (used to undo a fit's
    /// normalisation).
    pub fn substitute_affine(&self, s: f64, tx: f64, ty: f64) -> Self {
        let xs = Self::affine(s, 0.0, tx);
        let ys = Self::affine(0.0, s, ty);
        let xp = [
            Self::constant(1.0),
            xs,
            xs.mul_low(&xs),
            xs.mul_low(&xs).mul_low(&xs),
        ];
        let yp = [
            Self::constant(1.0),
            ys,
            ys.mul_low(&ys),
            ys.mul_low(&ys).mul_low(&ys),
        ];
        let mut out = Self::zero();
        for (k, &(i, j)) in MONOMIALS.iter().enumerate() {
            if self.coeffs[k] != 0.0 {
                out = out.add(&xp[i].mul_low(&yp[j]).scale(self.coeffs[k]));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn index_matches_monomial_table() {
        for (k, &(i, j)) in MONOMIALS.iter().enumerate() {
            assert_eq!(index(i, j), k);
        }
    }

    #[test]
    fn gradient_matches_differences() {
        let f = Cubic::new([0.3, -1.0, 2.0, 0.5, -0.7, 1.1, 2.0, -0.4, 0.9, -1.3]);
        let (x, y, h) = (0.37, -0.81, 1e-6);
        let g = f.gradient(x, y);
        assert_relative_eq!(
            g.x,
            (f.eval(x + h, y) - f.eval(x - h, y)) / (2.0 * h),
            max_relative = 1e-8
        );
        assert_relative_eq!(
            g.y,
            (f.eval(x, y + h) - f.eval(x, y - h)) / (2.0 * h),
            max_relative = 1e-8
        );
    }

    #[test]
    fn affine_substitution_evaluates_consistently() {
        let f = Cubic::new([0.3, -1.0, 2.0, 0.5, -0.7, 1.1, 2.0, -0.4, 0.9, -1.3]);
        let (s, tx, ty) = (2.5, -0.3, 0.7);
        let g = f.substitute_affine(s, tx, ty);
        for (x, y) in [(0.0, 0.0), (1.0, -2.0), (-0.4, 0.25)] {
            assert_relative_eq!(
                g.eval(x, y),
                f.eval(s * x + tx, s * y + ty),
                max_relative = 1e-13
            );
        }
    }

    #[test]
    fn derivatives_and_shifts() {
        let f = Cubic::new([0.3, -1.0, 2.0, 0.5, -0.7, 1.1, 2.0, -0.4, 0.9, -1.3]);
        let (x, y) = (0.37, -0.81);
        assert_relative_eq!(f.dx().eval(x, y), f.gradient(x, y).x, max_relative = 1e-14);
        assert_relative_eq!(f.dy().eval(x, y), f.gradient(x, y).y, max_relative = 1e-14);
        let q = f.dx();
        assert_relative_eq!(
            q.mul_x().unwrap().eval(x, y),
            x * q.eval(x, y),
            max_relative = 1e-14
        );
        assert_relative_eq!(
            q.mul_y().unwrap().eval(x, y),
            y * q.eval(x, y),
            max_relative = 1e-14
        );
        assert!(f.mul_x().is_none());
        assert!(f.checked_mul(&q).is_none());
    }

    #[test]
    fn mul_affine_matches_the_general_product() {
        let q = Cubic::new([0.3, -1.0, 2.0, 0.5, -0.7, 1.1, 0.0, 0.0, 0.0, 0.0]);
        let l = Cubic::affine(0.4, -1.3, 2.2);
        let a = q.mul_affine(0.4, -1.3, 2.2);
        let b = q.checked_mul(&l).unwrap();
        for (x, y) in a.coeffs.iter().zip(b.coeffs.iter()) {
            assert_relative_eq!(x, y, max_relative = 1e-15);
        }
    }

    #[test]
    fn product_of_low_degree_factors() {
        let l = Cubic::affine(1.0, 2.0, 3.0);
        let q = l.mul_low(&l);
        let c = q.mul_low(&l);
        assert_eq!(c.degree(), 3);
        assert_relative_eq!(
            c.eval(0.5, -1.0),
            (0.5f64 - 2.0 + 3.0).powi(3),
            max_relative = 1e-15
        );
    }
}
