//! How contour noise reaches the moments: the moments in centred, scaled
//! coordinates (where the ten are of one size), and their first-order
//! covariance when a polygon's vertices move by independent noise. The
//! moments servo weighs its error by it (`docs/moments.md`, "Weighted
//! features").

use nalgebra::{Point2, SMatrix, Vector2};

use super::{MOMENT_ORDERS, N_MOMENTS, binomial};
use crate::FeatureError;

/// A 10 × 10 matrix over the moments, in the order of [`MOMENT_ORDERS`].
pub type MomentMatrix = SMatrix<f64, N_MOMENTS, N_MOMENTS>;

/// `T` such that `T·m` are the moments of the same region in the
/// coordinates `u = (p − c)/ρ` (dimensionless):
/// `m'_ij = ρ^−(i+j+2) Σ_ab C(i,a) C(j,b) (−c_x)^(i−a) (−c_y)^(j−b) m_ab`.
/// About the centroid and with `ρ = √area`, the ten are of order one,
/// where about the probe's origin they span twelve decades.
pub fn recentring(c: Point2<f64>, rho: f64) -> MomentMatrix {
    MomentMatrix::from_fn(|r, s| {
        let ((i, j), (a, b)) = (MOMENT_ORDERS[r], MOMENT_ORDERS[s]);
        if a > i || b > j {
            return 0.0;
        }
        let pow = |v: f64, n: usize| (0..n).fold(1.0, |acc, _| acc * v);
        binomial(i, a) * binomial(j, b) * pow(-c.x, i - a) * pow(-c.y, j - b) / pow(rho, i + j + 2)
    })
}

/// The first-order covariance of the moments of the polygon through
/// `points`, in the coordinates `u = (p − c)/ρ` of [`recentring`], when
/// each vertex coordinate has independent noise of standard deviation
/// `sigma` (m), as the points an edge search finds along its rays.
///
/// Moving vertex `k` by `δ` moves its two edges by the hat function `φ_k`,
/// so `δm_ij = Σ_edges ∫ u^i v^j φ_k (δ·n) ds`; the integrands are
/// polynomials of degree ≤ 4 along an edge, integrated exactly by
/// three-point Gauss–Legendre. Errors: fewer than 3 points, non-finite
/// inputs, `ρ` or `σ` not positive.
pub fn polygon_moment_covariance(
    points: &[Point2<f64>],
    c: Point2<f64>,
    rho: f64,
    sigma: f64,
) -> Result<MomentMatrix, FeatureError> {
    let n = points.len();
    if n < 3 {
        return Err(FeatureError::TooFewPoints { got: n, min: 3 });
    }
    let finite = points.iter().all(|p| p.x.is_finite() && p.y.is_finite());
    if !finite || !c.x.is_finite() || !c.y.is_finite() {
        return Err(FeatureError::NonFinite {
            what: "a polygon point or the centre",
        });
    }
    if !(rho > 0.0 && rho.is_finite() && sigma > 0.0 && sigma.is_finite()) {
        return Err(FeatureError::NonFinite {
            what: "the scale and the noise (positive)",
        });
    }
    let u = |k: usize| (points[k % n] - c) / rho;
    // Three-point Gauss–Legendre on [0, 1].
    let h = 0.5 * (0.6f64).sqrt();
    let gauss = [
        (0.5 - h, 5.0 / 18.0),
        (0.5, 8.0 / 18.0),
        (0.5 + h, 5.0 / 18.0),
    ];
    // ∫₀¹ u(t)^i v(t)^j · w(t) dt along a → b, for each moment.
    let along = |a: Vector2<f64>, b: Vector2<f64>, rising: bool| {
        let mut out = [0.0; N_MOMENTS];
        for (t, w) in gauss {
            let p = a + (b - a) * t;
            let hat = if rising { t } else { 1.0 - t };
            let (px, py) = (
                [1.0, p.x, p.x * p.x, p.x * p.x * p.x],
                [1.0, p.y, p.y * p.y, p.y * p.y * p.y],
            );
            for (slot, &(i, j)) in out.iter_mut().zip(&MOMENT_ORDERS) {
                *slot += w * hat * px[i] * py[j];
            }
        }
        out
    };
    let perp = |e: Vector2<f64>| Vector2::new(e.y, -e.x);
    let mut cov = MomentMatrix::zeros();
    for k in 0..n {
        let (prev, here, next) = (u(k + n - 1), u(k), u(k + 1));
        let (into, out_of) = (along(prev, here, true), along(here, next, false));
        let (n_in, n_out) = (perp(here - prev), perp(next - here));
        // ∂m'/∂u_k, 10 × 2.
        let g =
            SMatrix::<f64, N_MOMENTS, 2>::from_fn(|r, d| into[r] * n_in[d] + out_of[r] * n_out[d]);
        cov += g * g.transpose();
    }
    Ok(cov * (sigma / rho).powi(2))
}

/// [`polygon_moment_covariance`] of a region bounded by several loops, one
/// after the other in `points`, each ending (exclusive) at its entry of
/// `loop_ends`: the loops' vertices are independent, so their covariances
/// add. Errors as for one polygon, for each loop, and ends that do not
/// rise to `points.len()`.
pub fn loops_moment_covariance(
    points: &[Point2<f64>],
    loop_ends: &[usize],
    c: Point2<f64>,
    rho: f64,
    sigma: f64,
) -> Result<MomentMatrix, FeatureError> {
    if loop_ends.last() != Some(&points.len()) {
        return Err(FeatureError::TooFewPoints {
            got: points.len(),
            min: 3,
        });
    }
    let mut start = 0;
    let mut sum: Option<MomentMatrix> = None;
    for &end in loop_ends {
        let ring = points
            .get(start..end)
            .ok_or(FeatureError::TooFewPoints { got: 0, min: 3 })?;
        let cov = polygon_moment_covariance(ring, c, rho, sigma)?;
        sum = Some(sum.map_or(cov, |s| s + cov));
        start = end;
    }
    sum.ok_or(FeatureError::TooFewPoints { got: 0, min: 3 })
}

#[cfg(test)]
mod tests {
    use super::super::Moments;
    use super::*;

    use super::super::tests::lumpy_polygon as lumpy;

    #[test]
    fn recentring_gives_the_moments_of_the_mapped_polygon() {
        let p = lumpy(40);
        let (c, rho) = (Point2::new(0.002, 0.041), 0.017);
        let mapped: Vec<_> = p.iter().map(|q| Point2::from((q - c) / rho)).collect();
        let m = nalgebra::SVector::from(Moments::of_polygon(&p).unwrap().0);
        let want = nalgebra::SVector::from(Moments::of_polygon(&mapped).unwrap().0);
        let got = recentring(c, rho) * m;
        assert!((got - want).norm() < 1e-10 * want.norm(), "{got} {want}");
    }

    #[test]
    fn the_covariance_is_the_polygon_moments_linearised() {
        // Against central differences of the exact polygon moments.
        let p = lumpy(30);
        let m = Moments::of_polygon(&p).unwrap();
        let (c, rho, sigma) = (m.centroid(), m.area().sqrt(), 1e-4);
        let t = recentring(c, rho);
        let moments =
            |q: &[Point2<f64>]| t * nalgebra::SVector::from(Moments::of_polygon(q).unwrap().0);
        let mut want = MomentMatrix::zeros();
        let step = 1e-7;
        for k in 0..p.len() {
            let mut g = SMatrix::<f64, N_MOMENTS, 2>::zeros();
            for d in 0..2 {
                let (mut a, mut b) = (p.clone(), p.clone());
                a[k][d] += step;
                b[k][d] -= step;
                g.set_column(d, &((moments(&a) - moments(&b)) / (2.0 * step)));
            }
            want += g * g.transpose() * sigma * sigma;
        }
        let got = polygon_moment_covariance(&p, c, rho, sigma).unwrap();
        assert!(
            (got - want).norm() < 1e-6 * want.norm(),
            "{}",
            (got - want).norm() / want.norm()
        );
    }

    /// Two loops: the sum of their covariances; one loop: the polygon's.
    #[test]
    fn the_covariance_of_loops_adds_theirs() {
        let (a, b) = (lumpy(20), lumpy(12));
        let both: Vec<_> = a.iter().chain(&b).copied().collect();
        let (c, rho, sigma) = (Point2::new(0.001, 0.04), 0.01, 1e-4);
        let got = loops_moment_covariance(&both, &[20, 32], c, rho, sigma).unwrap();
        let want = polygon_moment_covariance(&a, c, rho, sigma).unwrap()
            + polygon_moment_covariance(&b, c, rho, sigma).unwrap();
        assert_eq!(got, want);
        let one = loops_moment_covariance(&a, &[20], c, rho, sigma).unwrap();
        assert_eq!(one, polygon_moment_covariance(&a, c, rho, sigma).unwrap());
        assert!(loops_moment_covariance(&both, &[20, 31], c, rho, sigma).is_err());
        assert!(loops_moment_covariance(&both, &[2, 32], c, rho, sigma).is_err());
    }

    #[test]
    fn bad_inputs_are_refused() {
        let p = lumpy(10);
        let c = Point2::origin();
        assert!(polygon_moment_covariance(&p[..2], c, 1.0, 1.0).is_err());
        assert!(polygon_moment_covariance(&p, c, 0.0, 1.0).is_err());
        assert!(polygon_moment_covariance(&p, c, 1.0, f64::NAN).is_err());
        assert!(polygon_moment_covariance(&p, Point2::new(f64::INFINITY, 0.0), 1.0, 1.0).is_err());
    }
}
