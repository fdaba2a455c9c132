//! The contour estimator's older views as one Gauss–Newton quadratic
//! ([`crate::Linearised`]).
//!
//! A view's residuals `rᵢ(x)` near `x₀` are `rᵢ + Jᵢ·δ`, `δ = x − x₀`, so
//! its cost is `cᵢ + 2gᵢᵀδ + δᵀHᵢδ` with `Hᵢ = JᵢᵀJᵢ`, `gᵢ = Jᵢᵀrᵢ`,
//! `cᵢ = ‖rᵢ‖²`. Summed over the older views, all taken at one `x₀`, it
//! enters the solver as six rows: with `H = Σ Hᵢ = V·Λ·Vᵀ`, the rows
//! `√λₖ·vₖᵀ·δ + vₖᵀg/√λₖ` (the directions with `λₖ > 0`) have the squared
//! norm `δᵀHδ + 2gᵀδ + gᵀH⁺g`, the quadratic less a constant. `g` lies in
//! `H`'s range (`g = Σ Jᵢᵀrᵢ`), so no direction is lost. An
//! eigendecomposition rather than a Cholesky factor, since a few views
//! need not fix all six parameters.

use nalgebra::{Matrix6, SymmetricEigen, Vector6};

/// A view's (or a sum of views') quadratic at one estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Quadratic {
    /// `JᵀJ`.
    pub(crate) h: Matrix6<f64>,
    /// `Jᵀr`.
    pub(crate) g: Vector6<f64>,
    /// `‖r‖²`.
    pub(crate) c: f64,
}

impl Quadratic {
    pub(crate) fn zero() -> Self {
        Self {
            h: Matrix6::zeros(),
            g: Vector6::zeros(),
            c: 0.0,
        }
    }

    /// Adds `w` times `q` (±1: a view into the sum or out of it).
    pub(crate) fn add_times(&mut self, q: &Quadratic, w: f64) {
        self.h += q.h * w;
        self.g += q.g * w;
        self.c += q.c * w;
    }

    /// Adds one residual `r` with its Jacobian row `j`.
    pub(crate) fn add_row(&mut self, r: f64, j: &Vector6<f64>) {
        self.h += j * j.transpose();
        self.g += j * r;
        self.c += r * r;
    }
}

/// The six rows that stand for the older views in a solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Prior {
    /// Where the quadratic was made.
    pub(crate) x: Vector6<f64>,
    /// `√λₖ·vₖᵀ` per row (zero for `λₖ ≈ 0`).
    pub(crate) rows: Matrix6<f64>,
    /// `vₖᵀg/√λₖ`.
    pub(crate) offset: Vector6<f64>,
    /// `c − ‖offset‖²`: the quadratic is this plus the rows' squared norm.
    pub(crate) constant: f64,
}

impl Prior {
    fn of(sum: &Quadratic, x: Vector6<f64>) -> Self {
        let e = SymmetricEigen::new(sum.h);
        let max = e.eigenvalues.max();
        let mut rows = Matrix6::zeros();
        let mut offset = Vector6::zeros();
        for k in 0..6 {
            let l = e.eigenvalues[k];
            // Below this a direction is H's rounding, not information.
            if l > 1e-12 * max && l > 0.0 {
                let s = l.sqrt();
                let v = e.eigenvectors.column(k);
                rows.row_mut(k).copy_from(&(v.transpose() * s));
                offset[k] = v.dot(&sum.g) / s;
            }
        }
        Self {
            x,
            rows,
            offset,
            constant: sum.c - offset.norm_squared(),
        }
    }

    /// The rows' residuals at `x`.
    pub(crate) fn residuals(&self, x: &Vector6<f64>) -> Vector6<f64> {
        self.rows * (x - self.x) + self.offset
    }
}

/// The estimator's state for [`crate::Linearised`].
#[derive(Debug, Clone)]
pub(crate) struct Linear {
    /// Where the older views' quadratic is made, once made.
    pub(crate) at: Option<Vector6<f64>>,
    pub(crate) sum: Quadratic,
    prior: Option<Prior>,
    /// Views so far: the next view's serial number.
    pub(crate) next_serial: u64,
}

impl Linear {
    pub(crate) fn new() -> Self {
        Self {
            at: None,
            sum: Quadratic::zero(),
            prior: None,
            next_serial: 0,
        }
    }

    /// Starts the quadratic again at `x`, with no view in it.
    pub(crate) fn restart_at(&mut self, x: Vector6<f64>) {
        self.at = Some(x);
        self.sum = Quadratic::zero();
        self.prior = None;
    }

    pub(crate) fn add(&mut self, q: &Quadratic) {
        self.sum.add_times(q, 1.0);
        self.prior = None;
    }

    pub(crate) fn remove(&mut self, q: &Quadratic) {
        self.sum.add_times(q, -1.0);
        self.prior = None;
    }

    /// The rows of the current sum (made again only after it changed), if
    /// the quadratic has been made.
    pub(crate) fn prior(&mut self) -> Option<Prior> {
        let at = self.at?;
        let sum = &self.sum;
        Some(*self.prior.get_or_insert_with(|| Prior::of(sum, at)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::Lcg;
    use crate::{EstimatorOptions, Linearised, OnlineContourEstimator};
    use nalgebra::{Isometry3, Point2, Vector3};
    use sonoservo_geometry::{Egg, Section};

    /// The rows' squared norm plus the constant is the quadratic, for any
    /// `x`, whether `H` is full rank or not.
    #[test]
    fn the_rows_give_the_quadratic() {
        let mut rng = Lcg::new(7);
        for rank in [6, 3, 1] {
            let mut q = Quadratic::zero();
            let x0 = Vector6::from_fn(|_, _| 2.0 * rng.uniform() - 1.0);
            // Rows in the span of the first `rank` axes.
            for _ in 0..20 {
                let j = Vector6::from_fn(|i, _| {
                    if i < rank {
                        2.0 * rng.uniform() - 1.0
                    } else {
                        0.0
                    }
                });
                q.add_row(2.0 * rng.uniform() - 1.0, &j);
            }
            let p = Prior::of(&q, x0);
            for _ in 0..10 {
                let x = Vector6::from_fn(|_, _| 2.0 * rng.uniform() - 1.0);
                let d = x - x0;
                let want = q.c + 2.0 * q.g.dot(&d) + (d.transpose() * q.h * d)[0];
                let got = p.residuals(&x).norm_squared() + p.constant;
                assert!(
                    (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                    "rank {rank}: {got} vs {want}"
                );
            }
        }
    }

    type Views = Vec<(Isometry3<f64>, Vec<Point2<f64>>)>;

    /// Views of the paper's egg along a motion from one pose to another,
    /// with ±0.1 mm on each point.
    fn motion(n: usize, seed: u64) -> (Egg, Isometry3<f64>, Views) {
        let egg = Egg::paper();
        let b_m_o = Isometry3::new(
            Vector3::new(0.01, 0.01, 0.01),
            Vector3::new(0.17, 0.17, 0.17),
        );
        let desired = Isometry3::new(
            Vector3::new(-0.010, -0.040, 0.003),
            Vector3::new(-0.35, 0.52, -0.70),
        );
        let step = Isometry3::new(
            Vector3::new(0.012, -0.004, -0.003),
            Vector3::new(0.17, 0.35, 0.26),
        );
        let mut rng = Lcg::new(seed);
        let views = (0..n)
            .map(|i| {
                let s = i as f64 / (n - 1) as f64;
                let d =
                    Isometry3::new(step.translation.vector * s, step.rotation.scaled_axis() * s);
                let s_m_o = d * desired;
                let pts = Section::new(&egg, &s_m_o)
                    .unwrap()
                    .contour(20, None)
                    .unwrap()
                    .positions()
                    .iter()
                    .map(|p| {
                        Point2::new(
                            p.x + (rng.uniform() - 0.5) * 2e-4,
                            p.y + (rng.uniform() - 0.5) * 2e-4,
                        )
                    })
                    .collect();
                (s_m_o * b_m_o.inverse(), pts)
            })
            .collect();
        (egg, b_m_o, views)
    }

    fn options(window: usize, linearised: Option<Linearised>) -> EstimatorOptions {
        EstimatorOptions {
            window,
            keyframes: Some(crate::KeyframeSpacing {
                translation: 5e-4,
                rotation: 0.5f64.to_radians(),
            }),
            huber: Some(2e-4),
            linearised,
            lm: crate::LmOptions {
                damping: crate::Damping::Marquardt,
                ..EstimatorOptions::default().lm
            },
            ..EstimatorOptions::default()
        }
    }

    /// Along a motion from 5 mm and 10° off, then at rest: with the
    /// older views as their quadratic, the estimate follows the one that
    /// solves every view (measured: within 1.6 µm and 0.0034° from the
    /// 20th image on, against 13 µm and 0.025° if views that leave the
    /// window stayed in the quadratic); and the quadratic is the sum of
    /// its views'.
    #[test]
    fn the_linearised_window_follows_the_full_one() {
        let (egg, b_m_o, views) = motion(40, 3);
        let start =
            Isometry3::new(Vector3::new(0.005, 0.0, 0.0), Vector3::new(0.0, 0.17, 0.0)) * b_m_o;
        let mut full = OnlineContourEstimator::new(egg, &start, 20, options(16, None)).unwrap();
        let lin = Some(Linearised::default());
        let mut fast = OnlineContourEstimator::new(egg, &start, 20, options(16, lin)).unwrap();
        let at_rest = std::iter::repeat_n(views.last().unwrap(), 40);
        for (k, (s_m_b, pts)) in views.iter().chain(at_rest).enumerate() {
            let (a, b) = (
                full.update(s_m_b, pts).unwrap(),
                fast.update(s_m_b, pts).unwrap(),
            );
            let dt = (a.b_m_o.translation.vector - b.b_m_o.translation.vector).norm();
            let dr = a.b_m_o.rotation.angle_to(&b.b_m_o.rotation);
            assert!(
                k < 20 || (dt < 5e-6 && dr < 2e-4),
                "image {k}: {dt} m, {dr} rad"
            );
        }
        let mut sum = Quadratic::zero();
        for q in fast.window.views().iter().filter_map(|v| v.quad) {
            sum.add_times(&q, 1.0);
        }
        let kept = fast.linear.sum;
        assert!((kept.h - sum.h).norm() <= 1e-9 * sum.h.norm());
        assert!((kept.g - sum.g).norm() <= 1e-9 * sum.g.norm().max(1e-12));
    }

    /// From 74.5° off about the object's z axis, the contour fit settles
    /// 82° from the pose without restarts; the restarts' rounds find it,
    /// and with the older views linearised a round on every fourth view
    /// (`restart_views` 4 of 16) finds it too.
    #[test]
    fn a_round_on_spread_views_finds_the_pose() {
        let (egg, b_m_o, views) = motion(40, 5);
        let start = b_m_o * Isometry3::rotation(Vector3::z() * 1.3);
        let restarts = crate::MultiStart {
            every: 10,
            ..crate::MultiStart::default()
        };
        let end = |multi_start: Option<crate::MultiStart>, linearised: Option<Linearised>| {
            let opts = EstimatorOptions {
                multi_start,
                ..options(16, linearised)
            };
            let mut e = OnlineContourEstimator::new(egg, &start, 20, opts).unwrap();
            let mut last = None;
            for (s_m_b, pts) in &views {
                last = Some(e.update(s_m_b, pts).unwrap());
            }
            last.unwrap()
                .b_m_o
                .rotation
                .angle_to(&b_m_o.rotation)
                .to_degrees()
        };
        let spread = Some(Linearised {
            restart_views: 4,
            ..Linearised::default()
        });
        assert!(end(None, None) > 10.0);
        assert!(end(None, spread) > 10.0);
        assert!(end(Some(restarts), None) < 0.5);
        assert!(end(Some(restarts), spread) < 0.5);
    }

    /// From 109° off about the object's y axis, the rounds of one turn
    /// (34°) settle 94° from the pose; with the second turn (69°,
    /// [`crate::MultiStart::wide`]) they find it (measured 0.13°, the
    /// noisy contours' own error), but not while the window holds fewer
    /// views than `wide_from`.
    #[test]
    fn a_second_turn_reaches_an_estimate_the_first_cannot() {
        let (egg, b_m_o, views) = motion(40, 5);
        let start = b_m_o * Isometry3::rotation(Vector3::y() * 1.9);
        let end = |turns: usize, wide_from: usize| {
            let opts = EstimatorOptions {
                multi_start: Some(crate::MultiStart {
                    every: 10,
                    turns,
                    wide_from,
                    ..crate::MultiStart::wide()
                }),
                ..options(16, Some(Linearised::default()))
            };
            let mut e = OnlineContourEstimator::new(egg, &start, 20, opts).unwrap();
            let mut last = None;
            for (s_m_b, pts) in &views {
                last = Some(e.update(s_m_b, pts).unwrap());
            }
            let b = last.unwrap().b_m_o;
            b.rotation.angle_to(&b_m_o.rotation).to_degrees()
        };
        let (one, two) = (end(1, 8), end(2, 8));
        assert!(one > 10.0, "one turn: {one}°");
        assert!(two < 0.5, "two turns: {two}°");
        // The window holds 16 views at most.
        let late = end(2, 17);
        assert!(late > 10.0, "two turns from 17 views: {late}°");
    }
}
