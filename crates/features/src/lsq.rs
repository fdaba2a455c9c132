//! Row-by-row least squares by Givens rotations, on the stack.
//!
//! A fit's design matrix has one row per constraint and only 10 columns, so
//! it is never stored: each row is rotated into a 10×10 upper-triangular
//! factor `R` and its right-hand side. This is as accurate as a Householder
//! QR of the full matrix (no normal equations: the cubic fit is
//! ill-conditioned and squaring its condition number would lose the
//! features), and allocates nothing.

use nalgebra::{SMatrix, SVector};

/// Columns of the fits.
const N: usize = 10;

/// Accumulates `min ‖A·a − b‖²` one row at a time.
#[derive(Debug, Clone)]
pub(crate) struct RowQr {
    r: [[f64; N]; N],
    z: [f64; N],
    rss: f64,
    rows: usize,
}

impl RowQr {
    pub(crate) fn new() -> Self {
        Self {
            r: [[0.0; N]; N],
            z: [0.0; N],
            rss: 0.0,
            rows: 0,
        }
    }

    /// Adds the row `row·a = rhs`.
    pub(crate) fn push(&mut self, mut row: [f64; N], mut rhs: f64) {
        self.rows += 1;
        for k in 0..N {
            let x = row[k];
            if x == 0.0 {
                continue;
            }
            let rk = self.r[k][k];
            let h = sonoservo_geometry::fast_hypot(rk, x);
            let (c, s) = (rk / h, x / h);
            self.r[k][k] = h;
            row[k] = 0.0;
            for (rj, xj) in self.r[k][k + 1..].iter_mut().zip(row[k + 1..].iter_mut()) {
                let (a, b) = (*rj, *xj);
                *rj = c * a + s * b;
                *xj = -s * a + c * b;
            }
            let (a, b) = (self.z[k], rhs);
            self.z[k] = c * a + s * b;
            rhs = -s * a + c * b;
        }
        self.rss += rhs * rhs;
    }

    /// Smallest over largest |diagonal| of `R`: a cheap reciprocal condition estimate.
    pub(crate) fn rcond(&self) -> f64 {
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for k in 0..N {
            let d = self.r[k][k].abs();
            lo = lo.min(d);
            hi = hi.max(d);
        }
        if hi > 0.0 { lo / hi } else { 0.0 }
    }

    /// The least-squares solution by back-substitution.
    pub(crate) fn solve(&self) -> [f64; N] {
        let mut a = [0.0; N];
        for k in (0..N).rev() {
            let tail: f64 = self.r[k][k + 1..]
                .iter()
                .zip(a[k + 1..].iter())
                .map(|(r, x)| r * x)
                .sum();
            a[k] = (self.z[k] - tail) / self.r[k][k];
        }
        a
    }

    /// The unit vector minimising `‖A·a‖` (right singular vector of `R` for
    /// its smallest singular value), and that singular value.
    pub(crate) fn null_vector(&self) -> ([f64; N], f64) {
        let r = SMatrix::<f64, N, N>::from_fn(|i, j| self.r[i][j]);
        let svd = r.svd(false, true);
        let (k, sv) =
            svd.singular_values
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |best, (k, &s)| if s < best.1 { (k, s) } else { best },
                );
        let mut out = [0.0; N];
        if let Some(vt) = svd.v_t {
            let v: SVector<f64, N> = vt.row(k).transpose();
            out.copy_from_slice(v.as_slice());
        }
        (out, sv)
    }

    /// Residual sum of squares of the least-squares solution.
    pub(crate) fn rss(&self) -> f64 {
        self.rss
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_an_overdetermined_system_like_the_normal_equations() {
        let mut qr = RowQr::new();
        let mut ata = SMatrix::<f64, N, N>::zeros();
        let mut atb = SVector::<f64, N>::zeros();
        let mut seed = 1u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..40 {
            let row: [f64; N] = std::array::from_fn(|_| next());
            let rhs = next();
            let v = SVector::<f64, N>::from_column_slice(&row);
            ata += v * v.transpose();
            atb += v * rhs;
            qr.push(row, rhs);
        }
        let x = SVector::<f64, N>::from_column_slice(&qr.solve());
        let x_ne = ata.lu().solve(&atb).unwrap();
        assert!((x - x_ne).norm() < 1e-10);
        assert!(qr.rcond() > 1e-3);
    }
}
