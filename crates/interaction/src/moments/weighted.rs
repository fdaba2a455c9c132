//! The ten moments weighted by how contour noise reaches them.
//!
//! Near the goal the six invariants of [`moment_features`] waste most of
//! what a noisy contour says about the pose: with ±0.1 mm per point, the
//! pose they pin from one frame is four times as uncertain as the
//! Cramér–Rao bound of the contour itself, while the generalised least
//! squares (GLS) estimate from the ten moments is at the bound
//! (`docs/moments.md`, "Weighted moments"). With `Σ = R·Rᵀ` the moments'
//! first-order covariance at the desired view (in the coordinates of
//! [`recentring`] `T`), the whitened residual is `r = R⁻¹·T·(m − m*)`, of
//! identity covariance, so `‖r‖` is a Mahalanobis distance; its rate is
//! `R⁻¹·T·L_m·v`. The law that minimises `‖r‖²` step by step
//! (`v = −λ·(LᵀL)⁻¹Lᵀr`, `L` whitened) is, at the goal, the GLS step.
//!
//! [`moment_features`]: sonoservo_features::moments::moment_features

use nalgebra::{Point2, SMatrix, SVector};
use sonoservo_features::moments::{
    MomentMatrix, Moments, N_MOMENTS, loops_moment_covariance, recentring,
};

use super::MomentInteractionMatrix;
use crate::InteractionError;

/// The whitened residual of the ten moments to their desired values
/// (module doc). Copy, fixed once the desired view is recorded; applying
/// it allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightedMoments {
    /// `R⁻¹·T`.
    whitening: MomentMatrix,
    m_star: SVector<f64, N_MOMENTS>,
}

impl WeightedMoments {
    /// At the desired view: the contour polygon found there (`points`, as
    /// the edge search gives them), the desired moments `m*` (for example
    /// averaged over frames), their `L_m*`, and the per-point noise
    /// `sigma` (m, each coordinate) in whose units the residual is.
    ///
    /// Errors: a degenerate contour or non-finite input, and a covariance
    /// or a whitened `L_m*` of rank below full (a view whose ten moments
    /// do not pin six degrees of freedom).
    pub fn new(
        points: &[Point2<f64>],
        m_star: &Moments,
        lm_star: &MomentInteractionMatrix,
        sigma: f64,
    ) -> Result<Self, InteractionError> {
        Self::of_loops(points, &[points.len()], m_star, lm_star, sigma)
    }

    /// As [`Self::new`] for a contour of several loops (a mesh's section of
    /// separate parts or holes), one after the other in `points`, each
    /// ending (exclusive) at its entry of `loop_ends`.
    pub fn of_loops(
        points: &[Point2<f64>],
        loop_ends: &[usize],
        m_star: &Moments,
        lm_star: &MomentInteractionMatrix,
        sigma: f64,
    ) -> Result<Self, InteractionError> {
        let finite = m_star.0.iter().chain(lm_star.iter()).all(|v| v.is_finite());
        if !finite || !(m_star.area() > 0.0) {
            return Err(InteractionError::NonFinite {
                what: "the desired moments (positive area) and their interaction matrix",
            });
        }
        let (c, rho) = (m_star.centroid(), m_star.area().sqrt());
        let cov = loops_moment_covariance(points, loop_ends, c, rho, sigma)?;
        let singular = |what| InteractionError::Singular { what };
        let l = cov
            .cholesky()
            .ok_or(singular("the moments' noise covariance"))?
            .l();
        let whitening = l
            .solve_lower_triangular(&recentring(c, rho))
            .ok_or(singular("the moments' noise covariance"))?;
        let u = (whitening * lm_star).qr().r();
        let diag = u.diagonal().map(f64::abs);
        if !(diag.min() > 1e-9 * diag.max()) {
            return Err(singular("the whitened moment interaction matrix"));
        }
        Ok(Self {
            whitening,
            m_star: SVector::from(m_star.0),
        })
    }

    /// `r = R⁻¹·T·(m − m*)`.
    pub fn residual(&self, m: &Moments) -> SVector<f64, N_MOMENTS> {
        self.whitening * (SVector::from(m.0) - self.m_star)
    }

    /// The residual's interaction matrix `R⁻¹·T·L_m`.
    pub fn whiten(&self, lm: &MomentInteractionMatrix) -> SMatrix<f64, N_MOMENTS, 6> {
        self.whitening * lm
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::moments::moment_interaction;
    use nalgebra::{Isometry3, Vector3};
    use sonoservo_geometry::shape::{Superellipsoid, section_samples};

    fn view() -> (Vec<Point2<f64>>, Moments, MomentInteractionMatrix) {
        let body = Superellipsoid::new(0.012, 0.008, 0.01, 0.8, 0.9).unwrap();
        let pose = Isometry3::new(
            Vector3::new(0.001, -0.002, 0.003),
            Vector3::new(0.3, -0.2, 0.5),
        );
        let cut = section_samples(&body, &pose, 60).unwrap();
        let m = Moments::of_samples(&cut.samples).unwrap();
        let lm = moment_interaction(&m, &cut.samples).unwrap();
        (cut.samples.iter().map(|s| s.point).collect(), m, lm)
    }

    #[test]
    fn the_step_at_the_goal_is_the_gls_step() {
        let (points, m, lm) = view();
        let sigma = 1e-4;
        let w = WeightedMoments::new(&points, &m, &lm, sigma).unwrap();
        assert!(w.residual(&m).norm() < 1e-12);
        // (LᵀL)⁻¹Lᵀ·R⁻¹T = (L'ᵀΣ⁻¹L')⁻¹L'ᵀΣ⁻¹·T with L' = T·L_m.
        let (c, rho) = (m.centroid(), m.area().sqrt());
        let t = recentring(c, rho);
        let cov =
            sonoservo_features::moments::polygon_moment_covariance(&points, c, rho, sigma).unwrap();
        let lp = t * lm;
        let si = cov.try_inverse().unwrap();
        let gls = (lp.transpose() * si * lp).try_inverse().unwrap() * lp.transpose() * si * t;
        let l = w.whiten(&lm);
        let ours = (l.transpose() * l).try_inverse().unwrap() * l.transpose() * w.whitening;
        let rel = (ours - gls).norm() / gls.norm();
        assert!(rel < 1e-6, "{rel}");
        // R⁻¹ maps Σ (the covariance of T·m) to I.
        let wt = w.whitening * t.try_inverse().unwrap();
        let white = wt * cov * wt.transpose();
        assert!((white - MomentMatrix::identity()).norm() < 1e-8, "{white}");
    }

    #[test]
    fn bad_inputs_are_refused() {
        let (points, m, lm) = view();
        assert!(WeightedMoments::new(&points, &m, &lm, 0.0).is_err());
        assert!(WeightedMoments::new(&points[..2], &m, &lm, 1e-4).is_err());
        let mut nan = lm;
        nan[(3, 2)] = f64::NAN;
        assert!(WeightedMoments::new(&points, &m, &nan, 1e-4).is_err());
        // A zero column: the section does not see that motion.
        let mut blind = lm;
        blind.set_column(2, &nalgebra::SVector::zeros());
        assert!(matches!(
            WeightedMoments::new(&points, &m, &blind, 1e-4),
            Err(InteractionError::Singular { .. })
        ));
    }
}
