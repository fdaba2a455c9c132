//! Pose estimation from contour points instead of fitted coefficients.
//!
//! The paper's residuals compare the 9 features fitted to each image with
//! the model's. With 20 noisy points that fit is ill-conditioned: ±1 px
//! gives feature errors of several units (`docs/features.md`). Here each
//! contour point `p` (image plane, m) of a view taken at `sMb` is mapped into
//! the object frame, `oP = (sMb·bMo)⁻¹·[p; 0]`, and its residual is the
//! first-order distance to the egg's surface, `f(oP)/‖∇f(oP₀)‖` (m), with
//! the normaliser taken at `oP₀`, the point at the estimate before the
//! update (as Huber's weights are). This is a well-conditioned problem, like
//! registering points to a known surface.
//!
//! With `bP = sMb⁻¹·[p; 0]` fixed and `bMo = (R(θu), t)`, `oP = Rᵀ(bP − t)`,
//! `∂oP/∂t = −Rᵀ` and `∂oP/∂θu = Rᵀ·[bP − t]×·J_l(θu)`, and the residual's
//! gradient in `oP` is `∇f(oP)/‖∇f(oP₀)‖`: the Jacobian is exact. (A
//! normaliser that moves with `oP`, its derivative dropped, is exact on the
//! surface only. Noisy points lie off it, so at the noise floor the
//! solver's steps aim beside the minimum and it rejects step after step up
//! to its iteration limit, about 8 residual evaluations per Jacobian. The derivative itself, `−(f/g³)·H·∇f`, is no remedy: it grows
//! without bound towards the egg's centre, where `∇f → 0`, and with it the
//! 200-start basin sweep arrived from 87.9 % of its starts instead of
//! 99.5 %.)

use nalgebra::{Dyn, Isometry3, Matrix3, OMatrix, OVector, Point2, Point3, U6, Vector3, Vector6};
use sonoservo_geometry::{Egg, pose::so3_left_jacobian};
use sonoservo_interaction::{params_from_pose, pose_from_params};

use crate::lm::{LeastSquaresProblem, LmReport, Undefined, minimize_in};
use crate::pose::{EstimatorOptions, PoseEstimate, Window, count_distinct_sorted, estimate_report};
use crate::{EstimationError, Linearised, MultiStart};

mod buffers;
mod linearised;
mod restarts;
use buffers::Buffers;
use linearised::{Linear, Prior, Quadratic};

/// One image for the contour estimator: the robot pose and the contour
/// points (image plane, m) seen there, in a buffer made once.
#[derive(Debug, Clone)]
pub struct ContourView {
    /// The robot base in the probe frame.
    pub s_m_b: Isometry3<f64>,
    /// The same points in the base frame, `sMb⁻¹·[p; 0]`; the first
    /// `count` are this view's.
    points_b: Vec<Point3<f64>>,
    count: usize,
    /// √w per point: 1 for plain least squares, Huber's otherwise.
    sqrt_w: Vec<f64>,
    /// `√(n·w)/‖∇f(oP₀)‖` per point, at the estimate before the update:
    /// the residual is `f(oP)·scale`, its Jacobian exactly `∇f(oP)·scale`.
    scale: Vec<f64>,
    /// Where the probe was at the view's first image, and the images `n`
    /// averaged into its points since ([`crate::KeyframeAverage`]).
    anchor: Isometry3<f64>,
    images: usize,
    /// The order the view came in: the estimator's count of views then.
    serial: u64,
    /// With [`crate::Linearised`], an older view's quadratic, in the sum.
    quad: Option<Quadratic>,
}

/// One point's Jacobian row at `bMo = (R, t)` (`rt = Rᵀ`, `jl = J_l(θu)`),
/// with the residual's scale.
fn jacobian_row(
    egg: &Egg,
    (rt, t, jl): (&Matrix3<f64>, &Vector3<f64>, &Matrix3<f64>),
    bp: &Point3<f64>,
    scale: f64,
) -> Vector6<f64> {
    let d = bp.coords - t;
    let op = Point3::from(rt * d);
    let n = egg.gradient(&op) * scale;
    // With m = R·n: ∂/∂t = (−Rᵀ)ᵀn = −m, and ∂/∂θu = (Rᵀ[d]×J_l)ᵀn =
    // J_lᵀ·[d]×ᵀ·m = J_lᵀ·(m × d): matrix-vector products only (the 3×3
    // products were most of the Jacobian's loop).
    let m = rt.transpose() * n;
    let dr = jl.tr_mul(&m.cross(&d));
    Vector6::new(-m.x, -m.y, -m.z, dr.x, dr.y, dr.z)
}

/// `(Rᵀ, t, J_l(θu))` of the parameters `x`, for [`jacobian_row`].
fn frame_of(x: &Vector6<f64>) -> (Matrix3<f64>, Vector3<f64>, Matrix3<f64>) {
    let b_m_o = pose_from_params(x);
    let rt = b_m_o.rotation.inverse().to_rotation_matrix().into_inner();
    let jl = so3_left_jacobian(&x.fixed_rows::<3>(3).into_owned());
    (rt, b_m_o.translation.vector, jl)
}

/// The view's normalisers, and Huber's weights of the first-order
/// distance `f/‖∇f‖`, at the estimate `oMb`.
fn normalise(
    v: &mut ContourView,
    egg: &Egg,
    o_m_b: &Isometry3<f64>,
    huber: Option<f64>,
) -> Result<(), EstimationError> {
    let n = (v.images.max(1) as f64).sqrt();
    for k in 0..v.count {
        let op = o_m_b * v.points_b[k];
        let g = egg.gradient(&op).norm();
        if !(g > 0.0) {
            return Err(EstimationError::UndefinedAtStart);
        }
        if let Some(delta) = huber {
            let d = (egg.value(&op) / g).abs();
            v.sqrt_w[k] = if d > delta { (delta / d).sqrt() } else { 1.0 };
        }
        v.scale[k] = n * v.sqrt_w[k] / g;
    }
    Ok(())
}

/// The view's quadratic at `x` (its normalisers taken there).
fn quadratic(egg: &Egg, v: &ContourView, x: &Vector6<f64>) -> Quadratic {
    let o_m_b = pose_from_params(x).inverse();
    let (rt, t, jl) = frame_of(x);
    let mut q = Quadratic::zero();
    for (k, bp) in v.points_b[..v.count].iter().enumerate() {
        let r = v.scale[k] * egg.value(&(o_m_b * bp));
        q.add_row(r, &jacobian_row(egg, (&rt, &t, &jl), bp, v.scale[k]));
    }
    q
}

/// Every view owns `per_view` rows; a view with fewer points (rays
/// dropped in its image) leaves its last rows zero in the residuals and
/// the Jacobian, which changes nothing in the least-squares solution and
/// keeps one workspace size per window length.
///
/// With a prior (the older views' quadratic), the views with a quadratic
/// are left out and the prior's six rows come last.
struct ContourProblem<'a> {
    egg: &'a Egg,
    views: &'a [ContourView],
    per_view: usize,
    prior: Option<Prior>,
    /// Every `stride`-th of the views solved (1: all of them).
    stride: usize,
}

impl<'a> ContourProblem<'a> {
    /// Every view solved as it is.
    fn every_view(egg: &'a Egg, views: &'a [ContourView], per_view: usize) -> Self {
        Self {
            egg,
            views,
            per_view,
            prior: None,
            stride: 1,
        }
    }

    /// The views solved as they are.
    fn solved(&self) -> impl Iterator<Item = &ContourView> {
        let all = self.prior.is_none();
        self.views
            .iter()
            .filter(move |v| all || v.quad.is_none())
            .step_by(self.stride)
    }
}

impl LeastSquaresProblem for ContourProblem<'_> {
    type N = U6;
    type M = Dyn;

    fn dims(&self) -> (U6, Dyn) {
        let prior = if self.prior.is_some() { 6 } else { 0 };
        (U6, Dyn(self.solved().count() * self.per_view + prior))
    }

    fn residuals(&mut self, x: &Vector6<f64>, r: &mut OVector<f64, Dyn>) -> Result<(), Undefined> {
        let o_m_b = pose_from_params(x).inverse();
        r.fill(0.0);
        let mut rows = 0;
        for (i, v) in self.solved().enumerate() {
            for (k, bp) in v.points_b[..v.count].iter().enumerate() {
                let f = self.egg.value(&(o_m_b * bp));
                r[i * self.per_view + k] = v.scale[k] * f;
            }
            rows = (i + 1) * self.per_view;
        }
        if let Some(p) = &self.prior {
            r.rows_mut(rows, 6).copy_from(&p.residuals(x));
        }
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &Vector6<f64>,
        j: &mut OMatrix<f64, Dyn, U6>,
    ) -> Result<(), Undefined> {
        let (rt, t, jl) = frame_of(x);
        j.fill(0.0);
        let mut rows = 0;
        for (i, v) in self.solved().enumerate() {
            for (p, bp) in v.points_b[..v.count].iter().enumerate() {
                let k = i * self.per_view + p;
                let row = jacobian_row(self.egg, (&rt, &t, &jl), bp, v.scale[p]);
                for c in 0..6 {
                    j[(k, c)] = row[c];
                }
            }
            rows = (i + 1) * self.per_view;
        }
        if let Some(p) = &self.prior {
            j.rows_mut(rows, 6).copy_from(&p.rows);
        }
        Ok(())
    }
}

/// The on-line estimator of `bMo` from contour points: as
/// [`crate::OnlineEstimator`], a sliding window warm-started each control
/// step, with point-to-surface residuals. Every view holds up to
/// `points_per_view` points (e.g. the rays; fewer where an image's rays
/// found no edge), so that buffers are made once per window length and a
/// full window's update allocates nothing.
#[derive(Debug, Clone)]
pub struct OnlineContourEstimator {
    egg: Egg,
    opts: EstimatorOptions,
    points_per_view: usize,
    x: Vector6<f64>,
    window: Window<ContourView>,
    last: Option<PoseEstimate>,
    /// Updates so far, the clock of [`crate::MultiStart`].
    updates: usize,
    /// The views' order for counting the distinct ones, made once.
    order: Vec<usize>,
    /// The older views' quadratic ([`crate::Linearised`]).
    linear: Linear,
    /// Solver buffers of the problems on part of the window (the
    /// linearised solve, the restarts' rounds on a spread of the views).
    buffers: Buffers,
}

impl OnlineContourEstimator {
    /// An estimator for `egg` from the estimate `b_m_o0`, for views of
    /// `points_per_view` contour points.
    pub fn new(
        egg: Egg,
        b_m_o0: &Isometry3<f64>,
        points_per_view: usize,
        opts: EstimatorOptions,
    ) -> Result<Self, EstimationError> {
        opts.validate()?;
        if points_per_view == 0 {
            return Err(EstimationError::InvalidOption {
                name: "points_per_view",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        let x = params_from_pose(b_m_o0);
        if x.iter().any(|v| !v.is_finite()) {
            return Err(EstimationError::NonFiniteParameter { index: 0 });
        }
        Ok(Self {
            egg,
            points_per_view,
            x,
            window: Window::new(opts.window),
            last: None,
            updates: 0,
            order: Vec::with_capacity(opts.window),
            linear: Linear::new(),
            buffers: Buffers::default(),
            opts,
        })
    }

    /// The current estimate of `bMo`.
    pub fn estimate(&self) -> Isometry3<f64> {
        pose_from_params(&self.x)
    }

    /// Keeps the views the window holds now for good, up to three
    /// quarters of its length: later images replace only each other. For
    /// views that should not age out, such as an exploration's
    /// (`sonoservo_control::Exploration`). Returns how many are kept.
    pub fn pin_views(&mut self) -> usize {
        self.window.pin()
    }

    /// The report of the last successful update.
    pub fn last_report(&self) -> Option<&PoseEstimate> {
        self.last.as_ref()
    }

    /// Adds the newest image's contour points (image plane, m; 1 to
    /// `points_per_view`) taken at `sMb` and refines the estimate; on error
    /// the estimate is unchanged.
    pub fn update(
        &mut self,
        s_m_b: &Isometry3<f64>,
        points: &[Point2<f64>],
    ) -> Result<PoseEstimate, EstimationError> {
        if points.is_empty() || points.len() > self.points_per_view {
            return Err(EstimationError::PointCount {
                got: points.len(),
                max: self.points_per_view,
            });
        }
        if !sonoservo_geometry::pose::is_finite(s_m_b)
            || points.iter().any(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(EstimationError::NonFiniteView { index: 0 });
        }
        let b_m_s = s_m_b.inverse();
        let per_view = self.points_per_view;
        let serial = self.linear.next_serial;
        let (v, again) = self.window.newest_keyframed(
            self.opts.keyframes,
            |v| v.s_m_b,
            || ContourView {
                s_m_b: *s_m_b,
                points_b: vec![Point3::origin(); per_view],
                count: 0,
                sqrt_w: vec![1.0; per_view],
                scale: vec![0.0; per_view],
                anchor: *s_m_b,
                images: 0,
                serial,
                quad: None,
            },
        );
        if !again {
            // A new view, or the oldest of the ring overwritten: what the
            // old one added to the quadratic leaves with it.
            if let Some(q) = v.quad.take() {
                self.linear.remove(&q);
            }
            v.serial = serial;
            self.linear.next_serial += 1;
        }
        let average = self.opts.keyframe_average.filter(|r| {
            again && v.images >= 1 && v.count == points.len() && r.within(&v.anchor, s_m_b)
        });
        v.s_m_b = *s_m_b;
        v.count = points.len();
        if let Some(r) = average {
            // The running mean of n images, then (n capped) an
            // exponential one.
            v.images = (v.images + 1).min(r.max_images);
            let w = 1.0 / v.images as f64;
            for (q, p) in v.points_b.iter_mut().zip(points) {
                let p = b_m_s * Point3::new(p.x, p.y, 0.0);
                *q += (p - *q) * w;
            }
        } else {
            v.anchor = *s_m_b;
            v.images = 1;
            for (q, p) in v.points_b.iter_mut().zip(points) {
                *q = b_m_s * Point3::new(p.x, p.y, 0.0);
            }
        }
        let len = self.window.views().len();
        let restarts = self
            .opts
            .multi_start
            .filter(|m| (self.updates + 1).is_multiple_of(m.every) && len >= m.min_views);
        let linearised = self.opts.linearised.filter(|l| len > l.live);
        let report = match linearised {
            Some(l) => self.solve_linearised(&l, restarts)?,
            None => self.solve_all(restarts)?,
        };
        self.updates += 1;
        let (views, rows) = (self.window.views(), points_in(self.window.views()));
        let distinct = count_distinct_sorted(
            views,
            |v| &v.s_m_b,
            self.opts.distinct_tolerance,
            &mut self.order,
        );
        let est = estimate_report(&report, len, rows, distinct, &self.opts);
        self.x = est.x;
        self.last = Some(est);
        Ok(est)
    }

    /// Every view solved as it is, with its normalisers at the estimate
    /// before the update; then, when `restarts` is given, the restarts.
    fn solve_all(&mut self, restarts: Option<MultiStart>) -> Result<LmReport<U6>, EstimationError> {
        let o_m_b = pose_from_params(&self.x).inverse();
        for v in self.window.views_mut() {
            normalise(v, &self.egg, &o_m_b, self.opts.huber)?;
        }
        let (views, ws) = self.window.parts(self.points_per_view);
        let n = views.len();
        let mut problem = ContourProblem::every_view(&self.egg, views, self.points_per_view);
        let mut report = minimize_in(&mut problem, self.x, &self.opts.lm, ws)?;
        if let Some(m) = restarts {
            let turns = m.turns_at(n);
            report = restarts::best_of(&mut problem, report, &m, turns, &self.opts.lm, ws);
        }
        Ok(report)
    }

    /// The newest `l.live` views solved as they are, the others as their
    /// quadratic: made again at the estimate before the update once that
    /// has moved past `l`'s thresholds, else kept, with the views that
    /// have aged out of the live ones since added at its estimate.
    /// With `restarts`, then a round of them on `l.restart_views` of the
    /// views spread over the window, a start that wins there solved on
    /// every view and taken if it halves the window's cost.
    fn solve_linearised(
        &mut self,
        l: &Linearised,
        restarts: Option<MultiStart>,
    ) -> Result<LmReport<U6>, EstimationError> {
        let moved = self.linear.at.is_none_or(|at| {
            let (a, b) = (pose_from_params(&at), pose_from_params(&self.x));
            (a.translation.vector - b.translation.vector).norm() > l.translation
                || a.rotation.angle_to(&b.rotation) > l.rotation
        });
        if moved {
            self.linear.restart_at(self.x);
            for v in self.window.views_mut() {
                v.quad = None;
            }
        }
        let at = self.linear.at.unwrap_or(self.x);
        let live_from = self.linear.next_serial.saturating_sub(l.live as u64);
        let (o_m_b, o_m_b_at) = (
            pose_from_params(&self.x).inverse(),
            pose_from_params(&at).inverse(),
        );
        let (egg, huber) = (&self.egg, self.opts.huber);
        for v in self.window.views_mut() {
            if v.serial >= live_from {
                normalise(v, egg, &o_m_b, huber)?;
            } else if v.quad.is_none() {
                normalise(v, egg, &o_m_b_at, huber)?;
                let q = quadratic(egg, v, &at);
                self.linear.add(&q);
                v.quad = Some(q);
            }
        }
        let prior = self.linear.prior();
        let views = self.window.views();
        let mut problem = ContourProblem {
            egg,
            views,
            per_view: self.points_per_view,
            prior,
            stride: 1,
        };
        // Buffers for every count of views solved up to `live`, made at
        // once: the count drops below it at times (pinned views), and a
        // buffer made then would be an allocation in a running loop.
        self.buffers
            .make((0..=l.live).map(|k| k * self.points_per_view + 6));
        let ws = self.buffers.get(&problem);
        let mut report = minimize_in(&mut problem, self.x, &self.opts.lm, ws)?;
        // The costs as the whole window's: the quadratic's constant back.
        let c = 0.5 * prior.map_or(0.0, |p| p.constant);
        report.cost += c;
        report.initial_cost += c;
        if let Some(m) = restarts {
            report = self.round_on_spread(report, &m, l)?;
        }
        Ok(report)
    }
}

/// The contour points the views hold.
fn points_in(views: &[ContourView]) -> usize {
    views.iter().map(|v| v.count).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check_jacobian_fd;
    use nalgebra::Vector3;
    use sonoservo_geometry::{Section, pose::pose_from_rpy};

    fn deg(r: f64, p: f64, y: f64) -> Vector3<f64> {
        Vector3::new(r, p, y).map(f64::to_radians)
    }

    type Views = Vec<(Isometry3<f64>, Vec<Point2<f64>>)>;

    fn setup() -> (Egg, Isometry3<f64>, Views) {
        let egg = Egg::paper();
        let o_m_b = pose_from_rpy(
            &Vector3::new(-0.01, -0.01, -0.01),
            &deg(-10.0, -10.0, -10.0),
        );
        let desired = pose_from_rpy(
            &Vector3::new(-0.010, -0.040, 0.003),
            &deg(-20.0, 30.0, -40.0),
        );
        let start =
            pose_from_rpy(&Vector3::new(0.016, -0.005, -0.004), &deg(10.0, 20.0, 15.0)) * desired;
        let views = [desired, start]
            .iter()
            .map(|s_m_o| {
                let pts = Section::new(&egg, s_m_o)
                    .unwrap()
                    .contour(20, None)
                    .unwrap()
                    .positions();
                (s_m_o * o_m_b, pts)
            })
            .collect();
        (egg, o_m_b.inverse(), views)
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let (egg, b_m_o, views) = setup();
        let cv: Vec<ContourView> = views
            .iter()
            .map(|(s_m_b, pts)| ContourView {
                s_m_b: *s_m_b,
                points_b: pts
                    .iter()
                    .map(|p| s_m_b.inverse() * Point3::new(p.x, p.y, 0.0))
                    .collect(),
                count: pts.len(),
                sqrt_w: vec![1.0; pts.len()],
                // The normalisers at a pose off the truth, as before an
                // update from an estimate.
                scale: pts
                    .iter()
                    .map(|p| {
                        let o_m_s = (s_m_b * b_m_o).inverse();
                        let op =
                            pose_from_rpy(&Vector3::new(1e-3, 0.0, -1e-3), &deg(2.0, -1.0, 1.0))
                                * (o_m_s * Point3::new(p.x, p.y, 0.0));
                        1.0 / egg.gradient(&op).norm()
                    })
                    .collect(),
                anchor: *s_m_b,
                images: 1,
                serial: 0,
                quad: None,
            })
            .collect();
        let mut problem = ContourProblem::every_view(&egg, &cv, 20);
        // Exact at the solution (f = 0) and away from it (f ≠ 0), near and
        // far (with the normaliser moving and its derivative dropped, the
        // second pose gave column errors of 1e-2).
        let truth = params_from_pose(&b_m_o);
        for dx in [
            Vector6::zeros(),
            Vector6::new(1e-4, -2e-4, 1e-4, 2e-3, -1e-3, 1e-3),
            Vector6::new(-3e-3, 2e-3, 3e-3, 0.1, 0.05, -0.1),
        ] {
            let check = check_jacobian_fd(&mut problem, &(truth + dx), 1e-7).unwrap();
            assert!(check.max_column_error < 1e-6, "{dx:?}: {check:?}");
        }
    }

    #[test]
    fn exact_points_give_the_true_pose_from_the_task2_estimate() {
        let (egg, b_m_o, views) = setup();
        let start =
            pose_from_rpy(&Vector3::new(-0.005, -0.005, -0.005), &deg(5.0, 10.0, 20.0)).inverse();
        let mut est =
            OnlineContourEstimator::new(egg, &start, 20, EstimatorOptions::default()).unwrap();
        for _ in 0..5 {
            for (s_m_b, pts) in &views {
                est.update(s_m_b, pts).unwrap();
            }
        }
        let e = est.estimate();
        assert!((e.translation.vector - b_m_o.translation.vector).norm() < 1e-10);
        assert!(e.rotation.angle_to(&b_m_o.rotation) < 1e-8);
        assert!(est.update(&views[0].0, &[]).is_err());
        let too_many = [views[0].1.clone(), views[0].1.clone()].concat();
        assert!(est.update(&views[0].0, &too_many).is_err());
    }

    #[test]
    fn views_with_dropped_rays_still_give_the_true_pose() {
        // As if some rays found no edge: 20, 13 and 7 points per view.
        let (egg, b_m_o, views) = setup();
        let start =
            pose_from_rpy(&Vector3::new(-0.005, -0.005, -0.005), &deg(5.0, 10.0, 20.0)).inverse();
        let opts = EstimatorOptions {
            window: 3,
            ..EstimatorOptions::default()
        };
        let mut est = OnlineContourEstimator::new(egg, &start, 20, opts).unwrap();
        for round in 0..6 {
            for (i, (s_m_b, pts)) in views.iter().enumerate() {
                let keep = [20, 13, 7][(round + i) % 3];
                let some: Vec<_> = pts.iter().step_by(20 / keep).take(keep).copied().collect();
                est.update(s_m_b, &some).unwrap();
            }
        }
        let e = est.estimate();
        assert!((e.translation.vector - b_m_o.translation.vector).norm() < 1e-10);
        assert!(e.rotation.angle_to(&b_m_o.rotation) < 1e-8);
    }

    #[test]
    fn averaging_a_keyframes_images_fits_the_view_at_rest_better() {
        // One image at the start pose, then 100 at the desired pose with
        // ±0.1 mm noise each: the fit's distance from the exact points of
        // the desired view, averaged or each image replacing the last.
        let (egg, b_m_o, views) = setup();
        let mut rng = crate::test_rng::Lcg::new(12345);
        let mut noise = move || (rng.uniform() * 2.0 - 1.0) * 1e-4;
        let mut error = |average: Option<crate::KeyframeAverage>| {
            let opts = EstimatorOptions {
                window: 3,
                keyframes: Some(crate::KeyframeSpacing {
                    translation: 1e-3,
                    rotation: 1f64.to_radians(),
                }),
                keyframe_average: average,
                ..EstimatorOptions::default()
            };
            let mut est = OnlineContourEstimator::new(egg, &b_m_o, 20, opts).unwrap();
            let (start, rest) = (&views[1], &views[0]);
            est.update(&start.0, &start.1).unwrap();
            for _ in 0..100 {
                let pts: Vec<_> = rest
                    .1
                    .iter()
                    .map(|p| Point2::new(p.x + noise(), p.y + noise()))
                    .collect();
                est.update(&rest.0, &pts).unwrap();
            }
            let o_m_s = est.estimate().inverse() * rest.0.inverse();
            let d2: f64 = rest
                .1
                .iter()
                .map(|p| {
                    let op = o_m_s * Point3::new(p.x, p.y, 0.0);
                    (egg.value(&op) / egg.gradient(&op).norm()).powi(2)
                })
                .sum();
            (d2 / rest.1.len() as f64).sqrt()
        };
        let (last, averaged) = (error(None), error(Some(crate::KeyframeAverage::default())));
        // Measured: 3.2 times closer (the start image keeps its noise).
        assert!(
            averaged < last / 2.0,
            "last image {last} m, averaged {averaged} m"
        );
        let bad = crate::KeyframeAverage {
            max_images: 0,
            ..crate::KeyframeAverage::default()
        };
        let opts = EstimatorOptions {
            keyframe_average: Some(bad),
            ..EstimatorOptions::default()
        };
        assert!(opts.validate().is_err());
    }

    #[test]
    fn huber_weights_resist_an_outlying_point() {
        // Two exact views, one point of each pushed 3 mm off its section.
        let (egg, b_m_o, mut views) = setup();
        for (_, pts) in views.iter_mut() {
            pts[3].x += 3e-3;
        }
        let error = |huber: Option<f64>| {
            let opts = EstimatorOptions {
                huber,
                ..EstimatorOptions::default()
            };
            let mut est = OnlineContourEstimator::new(egg, &b_m_o, 20, opts).unwrap();
            for _ in 0..20 {
                for (s_m_b, pts) in &views {
                    est.update(s_m_b, pts).unwrap();
                }
            }
            let e = est.estimate();
            (e.translation.vector - b_m_o.translation.vector).norm()
        };
        let (plain, robust) = (error(None), error(Some(5e-5)));
        assert!(robust < plain / 5.0, "plain {plain} m, Huber {robust} m");
        assert!(
            EstimatorOptions {
                huber: Some(-1.0),
                ..EstimatorOptions::default()
            }
            .validate()
            .is_err()
        );
    }
}
