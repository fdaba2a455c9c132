//! Registration of the model from images: the egg's shape `(a, b, c, d)`
//! and its pose `bMo` from contour points seen in many views at known
//! probe poses (a freehand-like sweep), by robust Levenberg–Marquardt.
//!
//! Each point `p` (image plane, m) of a view taken at `bMs` is put in the
//! base frame, `bP = bMs·[p; 0]`, and in the object frame, `oP =
//! bMo⁻¹·bP`; its residual is the first-order distance to the surface,
//! `√w·f(oP)/‖∇f(oP₀)‖` (m), the normaliser and the robust weight `w`
//! (Huber or Cauchy) frozen within a round at the last estimate, as in
//! the contour estimator ([`crate::OnlineContourEstimator`]), and renewed
//! between rounds.
//!
//! The 10 parameters keep the egg valid by construction: `a = e^α`,
//! `b = e^β`, `c = e^γ`, `d = a·σ(δ)` with the logistic `σ` (so
//! `0 < d < a`), the translation `t` of `bMo`, and its rotation as `exp(ω)·R₀`
//! about the round's reference `R₀` (no singularity at any orientation).
//! The Jacobian is analytic (`tests/tests/it/registration.rs` checks it
//! against central differences). The covariance of `(a, b, c, d, t, θ)`
//! is `σ²·(JᵀJ)⁻¹` at the solution, widened for the errors' correlation
//! along each frame's contour (`covariance.rs`); which parameters the
//! views do not fix comes from the singular values of the Jacobian with
//! unit-norm columns.

use nalgebra::{
    Const, Dyn, Isometry3, Matrix3, OMatrix, OVector, Point2, Point3, SMatrix, SVector,
    Translation3, UnitQuaternion, Vector3,
};
use sonoservo_geometry::{
    Egg,
    pose::{rotation_from_theta_u, so3_left_jacobian},
};

use crate::EstimationError;
use crate::lm::{LeastSquaresProblem, LmOptions, Undefined, Workspace, minimize_in};

mod covariance;
mod guesses;
pub use guesses::initial_guesses;

/// Parameters: `α, β, γ, δ`, then `t` (3), then `ω` (3).
pub type RegistrationParams = SVector<f64, 10>;

/// An egg and its pose `bMo`.
type Model = (Egg, Isometry3<f64>);

/// The names of the physical parameters, in the covariance's order.
pub const PARAMETER_NAMES: [&str; 10] = ["a", "b", "c", "d", "tx", "ty", "tz", "rx", "ry", "rz"];

/// One view: the probe pose and the contour points seen there.
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrationView {
    /// The probe pose `bMs` when the image was taken.
    pub b_m_s: Isometry3<f64>,
    /// The contour points, image plane (m).
    pub points: Vec<Point2<f64>>,
}

/// The robust loss on the points' distances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Robust {
    /// Plain least squares.
    None,
    /// Huber's, with this threshold (m).
    Huber(f64),
    /// Cauchy's, with this scale (m).
    Cauchy(f64),
}

impl Robust {
    fn weight(self, r: f64) -> f64 {
        match self {
            Robust::None => 1.0,
            Robust::Huber(k) if r.abs() > k => k / r.abs(),
            Robust::Huber(_) => 1.0,
            Robust::Cauchy(k) => 1.0 / (1.0 + (r / k).powi(2)),
        }
    }
}

/// How to register.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegistrationOptions {
    /// The loss. Default Huber at 0.3 mm (three pixels of 0.1 mm).
    pub robust: Robust,
    /// Rounds of (normalisers and weights, then a solve). Default 6.
    pub rounds: usize,
    /// The solver's options per round. Default: 100 iterations, step and
    /// cost tolerances 10⁻¹⁰.
    pub lm: LmOptions,
    /// A singular value of the unit-column Jacobian below this fraction
    /// of the largest marks a direction the views do not fix. Default
    /// 2·10⁻³.
    pub weak_threshold: f64,
    /// A view whose RMS distance exceeds this many times the views'
    /// median (and the loss's threshold) is reported as an outlier.
    /// Default 3.
    pub outlier_factor: f64,
    /// Neighbouring points along a view's contour whose errors may be
    /// correlated, for the covariance (Newey–West's over each view's
    /// contour): 0 takes every point's error as independent
    /// (`σ²·(JᵀJ)⁻¹`). Default 6, measured on B-mode sweeps of 40 rays
    /// (`docs/registration.md`).
    pub covariance_lags: usize,
}

impl Default for RegistrationOptions {
    fn default() -> Self {
        Self {
            robust: Robust::Huber(3e-4),
            rounds: 6,
            // Each round's weights are frozen: its solve need not resolve
            // the parameters beyond 10⁻¹⁰ of themselves.
            lm: LmOptions {
                max_iterations: 100,
                step_tolerance: 1e-10,
                cost_tolerance: 1e-10,
                ..LmOptions::default()
            },
            weak_threshold: 2e-3,
            outlier_factor: 3.0,
            covariance_lags: 6,
        }
    }
}

/// A view's fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewFit {
    /// Points.
    pub points: usize,
    /// RMS of the points' distances to the fitted surface, m.
    pub rms: f64,
    /// The largest distance, m.
    pub max: f64,
    /// Whether the view is an outlier (see [`RegistrationOptions`]).
    pub outlier: bool,
}

/// A direction of the parameters the views do not fix.
#[derive(Debug, Clone, PartialEq)]
pub struct WeakDirection {
    /// Its singular value over the largest.
    pub relative: f64,
    /// The parameters in it (`|component| ≥ 0.3` of the unit vector), by
    /// name, with their components.
    pub parameters: Vec<(&'static str, f64)>,
}

/// The registered model.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// The egg.
    pub egg: Egg,
    /// Its pose in the base frame.
    pub b_m_o: Isometry3<f64>,
    /// Covariance of `(a, b, c, d, t, θ)` (m², rad²; θ a small rotation
    /// of `bRo` on the left).
    pub covariance: SMatrix<f64, 10, 10>,
    /// The residuals' standard deviation, m.
    pub sigma: f64,
    /// Per view.
    pub views: Vec<ViewFit>,
    /// Singular values of the unit-column Jacobian, largest first.
    pub singular_values: SVector<f64, 10>,
    /// The directions the views do not fix (empty when all are fixed).
    pub weak: Vec<WeakDirection>,
    /// Solver iterations over all rounds (and starts).
    pub iterations: usize,
}

impl Registration {
    /// The standard deviation of each of [`PARAMETER_NAMES`].
    pub fn std_dev(&self) -> [f64; 10] {
        std::array::from_fn(|i| self.covariance[(i, i)].max(0.0).sqrt())
    }

    /// Whether parameter `name` is in a weak direction.
    pub fn is_weak(&self, name: &str) -> bool {
        self.weak
            .iter()
            .any(|w| w.parameters.iter().any(|(n, _)| *n == name))
    }
}

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The parameters of an egg and a pose, about the rotation `r0`.
fn params_of(egg: &Egg, t: &Vector3<f64>) -> RegistrationParams {
    let s = egg.d() / egg.a();
    let mut x = RegistrationParams::zeros();
    x[0] = egg.a().ln();
    x[1] = egg.b().ln();
    x[2] = egg.c().ln();
    x[3] = (s / (1.0 - s)).ln();
    x.fixed_rows_mut::<3>(4).copy_from(t);
    x
}

/// The egg and the pose of `x` about `r0`; `None` when the egg is not
/// valid in floating point (an overflow).
fn model_of(x: &RegistrationParams, r0: &UnitQuaternion<f64>) -> Option<(Egg, Isometry3<f64>)> {
    model_within(x, r0, f64::INFINITY)
}

/// As [`model_of`], `None` also for an axis over `max_size` (m): the
/// solver's steps toward an egg far larger than the points are refused
/// (a band of sections also fits, nearly, an elliptic cylinder: the egg
/// with `a → ∞`).
fn model_within(
    x: &RegistrationParams,
    r0: &UnitQuaternion<f64>,
    max_size: f64,
) -> Option<(Egg, Isometry3<f64>)> {
    if x.iter().take(3).any(|l| l.exp() > max_size) {
        return None;
    }
    let a = x[0].exp();
    let egg = Egg::new(a, x[1].exp(), x[2].exp(), a * logistic(x[3])).ok()?;
    let w = x.fixed_rows::<3>(7).into_owned();
    let rot = rotation_from_theta_u(&w) * r0;
    let t = Vector3::new(x[4], x[5], x[6]);
    Some((egg, Isometry3::from_parts(Translation3::from(t), rot)))
}

/// The derivatives of `f(P)` in `(a, b, c, d)`.
fn shape_gradient(egg: &Egg, p: &Point3<f64>) -> [f64; 4] {
    let (a, b, c, d) = (egg.a(), egg.b(), egg.c(), egg.d());
    let (a2, a3) = (a * a, a * a * a);
    let q = p.y * p.y / (b * b) + p.z * p.z / (c * c);
    let u = 1.0 + (d * d + 2.0 * d * p.x) / a2;
    [
        -2.0 * p.x * p.x / a3 - 2.0 * q * (d * d + 2.0 * d * p.x) / a3,
        -2.0 * p.y * p.y / (b * b * b) * u,
        -2.0 * p.z * p.z / (c * c * c) * u,
        q * (2.0 * d + 2.0 * p.x) / a2,
    ]
}

/// The least-squares problem of one round: the points in the base frame,
/// their frozen scales (`√w/‖∇f(oP₀)‖`), and the reference rotation.
struct Problem<'a> {
    points: &'a [Point3<f64>],
    scale: &'a [f64],
    r0: UnitQuaternion<f64>,
    max_size: f64,
}

impl LeastSquaresProblem for Problem<'_> {
    type N = Const<10>;
    type M = Dyn;

    fn dims(&self) -> (Const<10>, Dyn) {
        (Const, Dyn(self.points.len()))
    }

    fn residuals(
        &mut self,
        x: &RegistrationParams,
        r: &mut OVector<f64, Dyn>,
    ) -> Result<(), Undefined> {
        let (egg, b_m_o) = model_within(x, &self.r0, self.max_size).ok_or(Undefined)?;
        let o_m_b = b_m_o.inverse();
        for (k, bp) in self.points.iter().enumerate() {
            r[k] = self.scale[k] * egg.value(&(o_m_b * bp));
        }
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &RegistrationParams,
        j: &mut OMatrix<f64, Dyn, Const<10>>,
    ) -> Result<(), Undefined> {
        let (egg, b_m_o) = model_within(x, &self.r0, self.max_size).ok_or(Undefined)?;
        let rot: Matrix3<f64> = b_m_o.rotation.to_rotation_matrix().into_inner();
        let t = b_m_o.translation.vector;
        let jl = so3_left_jacobian(&x.fixed_rows::<3>(7).into_owned());
        let (a, s) = (egg.a(), egg.d() / egg.a());
        for (k, bp) in self.points.iter().enumerate() {
            let d = bp.coords - t;
            let op = Point3::from(rot.tr_mul(&d));
            let sc = self.scale[k];
            let [fa, fb, fc, fd] = shape_gradient(&egg, &op);
            j[(k, 0)] = sc * (fa * a + fd * egg.d());
            j[(k, 1)] = sc * fb * egg.b();
            j[(k, 2)] = sc * fc * egg.c();
            j[(k, 3)] = sc * fd * a * s * (1.0 - s);
            // As the contour estimator: with m = R·∇f, ∂/∂t = −m and
            // ∂/∂ω = J_l(ω)ᵀ·(m × d).
            let m = rot * (egg.gradient(&op) * sc);
            let dr = jl.tr_mul(&m.cross(&d));
            for c in 0..3 {
                j[(k, 4 + c)] = -m[c];
                j[(k, 7 + c)] = dr[c];
            }
        }
        Ok(())
    }
}

/// The base-frame points of the views, and the view of each point.
pub(super) fn base_points(views: &[RegistrationView]) -> (Vec<Point3<f64>>, Vec<usize>) {
    let mut pts = Vec::new();
    let mut owner = Vec::new();
    for (i, v) in views.iter().enumerate() {
        for p in &v.points {
            pts.push(v.b_m_s * Point3::new(p.x, p.y, 0.0));
            owner.push(i);
        }
    }
    (pts, owner)
}

/// Registers the egg and its pose to the views' points, from `start` (or,
/// without one, from [`initial_guesses`]: two rounds from each, the three
/// whose surfaces lie closest to the points to the end, the closest of
/// those). An error for fewer than 12 points, non-finite input, or a solve
/// that fails.
pub fn register(
    views: &[RegistrationView],
    start: Option<(Egg, Isometry3<f64>)>,
    opts: &RegistrationOptions,
) -> Result<Registration, EstimationError> {
    opts.lm.validate()?;
    let (pts, owner) = base_points(views);
    if pts.iter().any(|p| !p.coords.iter().all(|v| v.is_finite())) {
        return Err(EstimationError::NonFiniteParameter { index: 0 });
    }
    if pts.len() < 12 {
        return Err(EstimationError::EmptyProblem);
    }
    let mut ws = Workspace::new(Const::<10>, Dyn(pts.len()));
    let mut iterations = 0;
    let model = match start {
        Some(s) => {
            let (m, _, it) = rounds(&pts, s, opts, &mut ws)?;
            iterations += it;
            m
        }
        None => {
            // Two rounds from each guess; the three closest to the points
            // (median distance, unweighted) to the end; the closest wins.
            // Short solves rank the guesses; the best three go on to the end.
            let quick = RegistrationOptions {
                rounds: 2,
                lm: LmOptions {
                    max_iterations: opts.lm.max_iterations.min(8),
                    ..opts.lm
                },
                ..*opts
            };
            let mut scored: Vec<(f64, (Egg, Isometry3<f64>))> = Vec::new();
            for guess in initial_guesses(views) {
                if let Ok((m, _, it)) = rounds(&pts, guess, &quick, &mut ws) {
                    iterations += it;
                    scored.push((median_distance(&pts, &m), m));
                }
            }
            scored.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut best: Option<(f64, (Egg, Isometry3<f64>))> = None;
            for (_, m) in scored.into_iter().take(3) {
                if let Ok((m, _, it)) = rounds(&pts, m, opts, &mut ws) {
                    iterations += it;
                    let score = median_distance(&pts, &m);
                    if best.as_ref().is_none_or(|(b, _)| score < *b) {
                        best = Some((score, m));
                    }
                }
            }
            best.ok_or(EstimationError::UndefinedAtStart)?.1
        }
    };
    summarise(&pts, &owner, views.len(), model, opts, iterations)
}

/// The median of the points' first-order distances to the model's
/// surface, m.
fn median_distance(pts: &[Point3<f64>], (egg, b_m_o): &(Egg, Isometry3<f64>)) -> f64 {
    let o_m_b = b_m_o.inverse();
    let mut d: Vec<f64> = pts
        .iter()
        .map(|bp| {
            let op = o_m_b * bp;
            (egg.value(&op) / egg.gradient(&op).norm().max(1e-12)).abs()
        })
        .collect();
    d.sort_by(f64::total_cmp);
    d.get(d.len() / 2).copied().unwrap_or(f64::INFINITY)
}

/// The largest egg axis the solver may reach: ten times the points'
/// largest distance from their centroid.
fn max_size(pts: &[Point3<f64>]) -> f64 {
    let n = pts.len().max(1) as f64;
    let c = pts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    10.0 * pts
        .iter()
        .map(|p| (p.coords - c).norm())
        .fold(0.0, f64::max)
}

/// The frozen scales at a model: `√w/‖∇f(oP)‖` per point.
fn scales(pts: &[Point3<f64>], (egg, b_m_o): &(Egg, Isometry3<f64>), robust: Robust) -> Vec<f64> {
    let o_m_b = b_m_o.inverse();
    pts.iter()
        .map(|bp| {
            let op = o_m_b * bp;
            let g = egg
                .gradient(&op)
                .norm()
                .max(1.0 / egg.a().max(egg.b()).max(egg.c()));
            let dist = egg.value(&op) / g;
            robust.weight(dist).sqrt() / g
        })
        .collect()
}

/// `opts.rounds` rounds from `model`: its result, cost and iterations.
fn rounds(
    pts: &[Point3<f64>],
    mut model: (Egg, Isometry3<f64>),
    opts: &RegistrationOptions,
    ws: &mut Workspace<Const<10>, Dyn>,
) -> Result<(Model, f64, usize), EstimationError> {
    let mut cost = f64::INFINITY;
    let mut iterations = 0;
    for _ in 0..opts.rounds.max(1) {
        let scale = scales(pts, &model, opts.robust);
        let r0 = model.1.rotation;
        let mut p = Problem {
            points: pts,
            scale: &scale,
            r0,
            max_size: max_size(pts),
        };
        let report = minimize_in(
            &mut p,
            params_of(&model.0, &model.1.translation.vector),
            &opts.lm,
            ws,
        )?;
        iterations += report.iterations;
        cost = report.cost;
        model = model_of(&report.x, &r0).ok_or(EstimationError::UndefinedAtStart)?;
    }
    Ok((model, cost, iterations))
}

/// The covariance, the per-view fits and the observability at the
/// solution.
fn summarise(
    pts: &[Point3<f64>],
    owner: &[usize],
    n_views: usize,
    model: (Egg, Isometry3<f64>),
    opts: &RegistrationOptions,
    iterations: usize,
) -> Result<Registration, EstimationError> {
    let scale = scales(pts, &model, opts.robust);
    let mut p = Problem {
        points: pts,
        scale: &scale,
        r0: model.1.rotation,
        max_size: f64::INFINITY,
    };
    let x = params_of(&model.0, &model.1.translation.vector);
    let mut r = OVector::<f64, Dyn>::zeros(pts.len());
    let mut j = OMatrix::<f64, Dyn, Const<10>>::zeros(pts.len());
    p.residuals(&x, &mut r)
        .map_err(|_| EstimationError::UndefinedAtStart)?;
    p.jacobian(&x, &mut j)
        .map_err(|_| EstimationError::UndefinedAtStart)?;
    // The residuals' variance, and the covariance in the parameters x.
    let dof = (pts.len() as f64 - 10.0).max(1.0);
    let sigma2 = r.norm_squared() / dof;
    let cov_x = covariance::covariance_x(&j, &r, owner, opts.covariance_lags);
    // To (a, b, c, d, t, θ): a = e^α, …, d = a·σ(δ).
    let (egg, _) = model;
    let (a, s) = (egg.a(), egg.d() / egg.a());
    let mut g = SMatrix::<f64, 10, 10>::identity();
    g[(0, 0)] = a;
    g[(1, 1)] = egg.b();
    g[(2, 2)] = egg.c();
    g[(3, 0)] = egg.d();
    g[(3, 3)] = a * s * (1.0 - s);
    let covariance = g * cov_x * g.transpose();
    // Observability: the Jacobian in the physical parameters, unit columns.
    let g_inv = g.try_inverse().unwrap_or_else(SMatrix::identity);
    let mut jp = &j * g_inv;
    for mut col in jp.column_iter_mut() {
        let n = col.norm();
        if n > 0.0 {
            col /= n;
        }
    }
    let svd = jp.svd(false, true);
    let mut order: Vec<usize> = (0..10).collect();
    order.sort_by(|&i, &k| svd.singular_values[k].total_cmp(&svd.singular_values[i]));
    let singular_values = SVector::<f64, 10>::from_fn(|i, _| svd.singular_values[order[i]]);
    let top = singular_values[0].max(f64::MIN_POSITIVE);
    let mut weak = Vec::new();
    if let Some(v_t) = &svd.v_t {
        for &i in &order {
            let rel = svd.singular_values[i] / top;
            if rel < opts.weak_threshold {
                let row = v_t.row(i);
                let parameters = (0..10)
                    .filter(|&c| row[c].abs() >= 0.3)
                    .map(|c| (PARAMETER_NAMES[c], row[c]))
                    .collect();
                weak.push(WeakDirection {
                    relative: rel,
                    parameters,
                });
            }
        }
    }
    // Per-view distances (unweighted).
    let o_m_b = model.1.inverse();
    let mut sums = vec![(0usize, 0.0f64, 0.0f64); n_views];
    for (bp, &v) in pts.iter().zip(owner) {
        let op = o_m_b * bp;
        let dist = (egg.value(&op) / egg.gradient(&op).norm().max(1e-12)).abs();
        let e = &mut sums[v];
        *e = (e.0 + 1, e.1 + dist * dist, e.2.max(dist));
    }
    let rms: Vec<f64> = sums
        .iter()
        .map(|&(n, s2, _)| if n > 0 { (s2 / n as f64).sqrt() } else { 0.0 })
        .collect();
    let mut sorted = rms.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    let floor = match opts.robust {
        Robust::Huber(k) | Robust::Cauchy(k) => k,
        Robust::None => 0.0,
    };
    let views = sums
        .iter()
        .zip(&rms)
        .map(|(&(n, _, max), &rms)| ViewFit {
            points: n,
            rms,
            max,
            outlier: rms > opts.outlier_factor * median && rms > floor,
        })
        .collect();
    Ok(Registration {
        egg,
        b_m_o: model.1,
        covariance,
        sigma: sigma2.sqrt(),
        views,
        singular_values,
        weak,
        iterations,
    })
}

/// The registration problem at `x` about `r0`, for checks of its Jacobian:
/// residuals and Jacobian of the points with unit scales.
pub fn registration_problem_check(
    points: &[Point3<f64>],
    x: &RegistrationParams,
    r0: &UnitQuaternion<f64>,
    h: f64,
) -> Result<crate::JacobianCheck, EstimationError> {
    let scale = vec![1.0; points.len()];
    let mut p = Problem {
        points,
        scale: &scale,
        r0: *r0,
        max_size: f64::INFINITY,
    };
    crate::check_jacobian_fd(&mut p, x, h)
}
