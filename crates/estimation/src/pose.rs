//! The paper's pose estimator (eq. 14–18): the constant, unknown `bMo` from
//! features measured at known robot poses `sMb`.

use nalgebra::{Dyn, Isometry3, Matrix6, OMatrix, OVector, U6, Vector6};
use serde::{Deserialize, Serialize};
use sonoservo_features::{FeatureOptions, Features, features_from_cubic};
use sonoservo_geometry::{Egg, PlaneMap};
use sonoservo_interaction::{PoseParameters, SectionModel, params_from_pose, pose_from_params};

use crate::EstimationError;

mod options;
pub use self::options::{
    EstimatorOptions, KeyframeAverage, KeyframeSpacing, Linearised, MultiStart,
};

use crate::lm::{LeastSquaresProblem, LmReport, Termination, Undefined, Workspace, minimize_in};

/// One image of the window: where the robot held the probe, and what it saw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct View {
    /// The robot base in the probe frame, from the robot's kinematics.
    pub s_m_b: Isometry3<f64>,
    /// The features measured in that image (SI units).
    pub features: Features,
}

impl View {
    fn is_finite(&self) -> bool {
        self.features.iter().all(|v| v.is_finite())
            && sonoservo_geometry::pose::is_finite(&self.s_m_b)
    }
}

/// Residuals `g = p_measured − m(x)` stacked over the views (eq. 17).
struct PoseProblem<'a> {
    egg: &'a Egg,
    views: &'a [View],
    opts: FeatureOptions,
    /// Row weights `k^(i+j−3)`: the residuals in the features' length unit.
    weights: [f64; 9],
    /// The parameters of the last residuals and their `bMo(x)`, once
    /// every view's residuals were made there.
    last: Option<(Vector6<f64>, Isometry3<f64>)>,
    /// Each view's section at `last` (empty: not kept).
    models: &'a mut [Option<SectionModel>],
}

impl LeastSquaresProblem for PoseProblem<'_> {
    type N = U6;
    type M = Dyn;

    fn dims(&self) -> (U6, Dyn) {
        (U6, Dyn(9 * self.views.len()))
    }

    fn residuals(&mut self, x: &Vector6<f64>, r: &mut OVector<f64, Dyn>) -> Result<(), Undefined> {
        self.last = None;
        let b_m_o = pose_from_params(x);
        let rows = r.as_mut_slice().chunks_exact_mut(9);
        for (k, (v, r)) in self.views.iter().zip(rows).enumerate() {
            let s_m_o = v.s_m_b * b_m_o;
            // The section kept in its slot for the Jacobian, or only the
            // features when there is no slot.
            let m = match self.models.get_mut(k) {
                Some(Some(model)) => {
                    model
                        .set(self.egg, &s_m_o, &self.opts)
                        .map_err(|_| Undefined)?;
                    *model.features()
                }
                Some(slot) => {
                    let model = SectionModel::new(self.egg, &s_m_o, &self.opts);
                    *slot.insert(model.map_err(|_| Undefined)?).features()
                }
                None => {
                    let map = PlaneMap::new(&s_m_o).map_err(|_| Undefined)?;
                    features_from_cubic(&map.coefficients(self.egg), &self.opts)
                        .map_err(|_| Undefined)?
                }
            };
            for i in 0..9 {
                r[i] = (v.features[i] - m[i]) * self.weights[i];
            }
        }
        self.last = Some((*x, b_m_o));
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &Vector6<f64>,
        j: &mut OMatrix<f64, Dyn, U6>,
    ) -> Result<(), Undefined> {
        // The solver asks for the Jacobian where it last accepted a trial,
        // whose residuals made `bMo(x)` and the sections already (the same
        // numbers).
        let (p, kept) = match self.last {
            Some((lx, b_m_o)) if lx == *x => (
                PoseParameters::with_pose(x, b_m_o),
                self.models.len() >= self.views.len(),
            ),
            _ => (PoseParameters::new(x), false),
        };
        let m = j.nrows();
        let j = j.as_mut_slice();
        // The residuals are (s − ŝ)·w: their Jacobian is ∂ŝ/∂x·(−w), the
        // same products as −(∂ŝ/∂x)·w.
        let scale = self.weights.map(|w| -w);
        for (k, v) in self.views.iter().enumerate() {
            let block = j.get_mut(9 * k..).ok_or(Undefined)?;
            match (kept, self.models.get(k)) {
                (true, Some(Some(model))) => {
                    model.scaled_parameter_jacobian_into(self.egg, &v.s_m_b, &p, &scale, block, m)
                }
                _ => SectionModel::new(self.egg, &(v.s_m_b * p.b_m_o), &self.opts).and_then(
                    |model| {
                        model.scaled_parameter_jacobian_into(
                            self.egg, &v.s_m_b, &p, &scale, block, m,
                        )
                    },
                ),
            }
            .map_err(|_| Undefined)?;
        }
        Ok(())
    }
}

/// How far the window's data determine the pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Posedness {
    /// At least two distinct views and a well-conditioned normal matrix.
    WellPosed,
    /// Fewer than two distinct probe poses in the window: one image can be
    /// explained by more than one pose (SPEC.md), so the estimate may be a
    /// false minimum however small its residual.
    SingleView,
    /// The normal matrix `JᵀJ` is (nearly) singular: some direction of the
    /// parameters is not seen by the data.
    IllConditioned,
}

/// An estimate of `bMo` and how far to trust it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseEstimate {
    /// The estimate of `bMo`.
    pub b_m_o: Isometry3<f64>,
    /// Its parameters `x = [bto (m); θu (rad)]`, `|θ| ≤ π`.
    pub x: Vector6<f64>,
    /// `‖g(x)‖`, the residual norm over the window.
    pub residual_norm: f64,
    /// The residual norm at the start of this solve.
    pub initial_residual_norm: f64,
    /// Solver iterations used.
    pub iterations: usize,
    /// Why the solver stopped.
    pub termination: Termination,
    /// Views in the window, and how many of them are distinct poses.
    pub views: usize,
    /// Distinct probe poses among the views.
    pub distinct_views: usize,
    /// Condition number of the normal matrix `JᵀJ`, estimated as
    /// `(‖R‖_F·‖R⁻¹‖_F)²` from its triangular factor: at least the 2-norm
    /// condition number and at most 36 times it (∞ if singular).
    pub normal_condition: f64,
    /// Approximate covariance `σ²·(JᵀJ)⁻¹`, `σ² = ‖g‖²/(m − 6)` for `m`
    /// residuals (9 per view for features); `None`
    /// when there are not more residuals than parameters or `JᵀJ` is singular.
    pub covariance: Option<Matrix6<f64>>,
    /// Whether the data determine the pose.
    pub posedness: Posedness,
}

/// Whether two probe poses count as one view (both errors within `tol`).
fn same_view(u: &Isometry3<f64>, v: &Isometry3<f64>, tol: f64) -> bool {
    let d = u.inverse() * v;
    d.translation.vector.norm() <= tol && d.rotation.angle() <= tol
}

/// Number of pairwise-distinct probe poses among `items`: those not the
/// same view as an earlier one. Every pair: for the feature estimators'
/// few views.
pub(crate) fn count_distinct<T>(
    items: &[T],
    pose: impl Fn(&T) -> &Isometry3<f64>,
    tol: f64,
) -> usize {
    let mut count = 0;
    for (i, v) in items.iter().enumerate() {
        if !items[..i].iter().any(|u| same_view(pose(u), pose(v), tol)) {
            count += 1;
        }
    }
    count
}

/// [`count_distinct`] for windows of hundreds of keyframes, where every
/// pair took about a fifth of a step's estimation: the views sorted by their
/// translation's `x` in `order` (reused, so that a window's capacity
/// allocates nothing), each compared only with its neighbours within
/// `2·tol` in `x` (two views within `tol` are that close in `x`, with
/// room for rounding). O(n log n); the same count.
pub(crate) fn count_distinct_sorted<T>(
    items: &[T],
    pose: impl Fn(&T) -> &Isometry3<f64>,
    tol: f64,
    order: &mut Vec<usize>,
) -> usize {
    let x = |i: usize| pose(&items[i]).translation.vector.x;
    order.clear();
    order.extend(0..items.len());
    order.sort_unstable_by(|&a, &b| x(a).total_cmp(&x(b)).then(a.cmp(&b)));
    let slack = 2.0 * tol;
    let mut repeated = 0;
    for (k, &v) in order.iter().enumerate() {
        let xv = x(v);
        let earlier = |u: &&usize| **u < v && same_view(pose(&items[**u]), pose(&items[v]), tol);
        let below = order[..k].iter().rev().take_while(|&&u| xv - x(u) <= slack);
        let above = order[k + 1..].iter().take_while(|&&u| x(u) - xv <= slack);
        if below.chain(above).any(|u| earlier(&u)) {
            repeated += 1;
        }
    }
    items.len() - repeated
}

fn quality(report: &LmReport<U6>, views: &[View], opts: &EstimatorOptions) -> PoseEstimate {
    let distinct = count_distinct(views, |v| &v.s_m_b, opts.distinct_tolerance);
    estimate_report(report, views.len(), 9 * views.len(), distinct, opts)
}

pub(crate) fn estimate_report(
    report: &LmReport<U6>,
    views: usize,
    m: usize,
    distinct: usize,
    opts: &EstimatorOptions,
) -> PoseEstimate {
    let x = params_from_pose(&pose_from_params(&report.x));
    let r: Matrix6<f64> = report.r_factor;
    // JᵀJ = RᵀR. R⁻¹ by triangular solves (cheap), then the Frobenius-norm
    // condition κ_F(R) = ‖R‖_F·‖R⁻¹‖_F, which bounds the 2-norm one within a
    // factor √6·√6; an SVD would cost more than the rest of a warm update.
    let r_inv = r
        .solve_upper_triangular(&Matrix6::identity())
        .filter(|m| m.iter().all(|v| v.is_finite()));
    let normal_condition = match &r_inv {
        Some(inv) => (r.norm() * inv.norm()).powi(2),
        None => f64::INFINITY,
    };
    let covariance = match &r_inv {
        Some(inv) if m > 6 && normal_condition.is_finite() => {
            let sigma2 = 2.0 * report.cost / (m - 6) as f64;
            Some(inv * inv.transpose() * sigma2)
        }
        _ => None,
    };
    let posedness = if distinct < 2 {
        Posedness::SingleView
    } else if !(normal_condition <= opts.max_condition) {
        Posedness::IllConditioned
    } else {
        Posedness::WellPosed
    };
    PoseEstimate {
        b_m_o: pose_from_params(&x),
        x,
        residual_norm: (2.0 * report.cost).sqrt(),
        initial_residual_norm: (2.0 * report.initial_cost).sqrt(),
        iterations: report.iterations,
        termination: report.termination,
        views,
        distinct_views: distinct,
        normal_condition,
        covariance,
        posedness,
    }
}

/// `models`: a slot per view to keep the sections in between the
/// residuals and the Jacobian, or empty to make them again.
fn solve(
    egg: &Egg,
    views: &[View],
    x0: &Vector6<f64>,
    opts: &EstimatorOptions,
    ws: &mut Workspace<U6, Dyn>,
    models: &mut [Option<SectionModel>],
) -> Result<PoseEstimate, EstimationError> {
    let mut problem = PoseProblem {
        egg,
        views,
        opts: opts.features,
        weights: std::array::from_fn(|n| {
            let (i, j) = sonoservo_features::FEATURE_MONOMIALS[n];
            opts.feature_unit.powi(i as i32 + j as i32 - 3)
        }),
        last: None,
        models,
    };
    let report = minimize_in(&mut problem, *x0, &opts.lm, ws)?;
    Ok(quality(&report, views, opts))
}

fn check_views(views: &[View]) -> Result<(), EstimationError> {
    if views.is_empty() {
        return Err(EstimationError::EmptyWindow);
    }
    if let Some(i) = views.iter().position(|v| !v.is_finite()) {
        return Err(EstimationError::NonFiniteView { index: i });
    }
    Ok(())
}

/// Estimates `bMo` from all `views` at once (batch mode), starting at `b_m_o0`.
///
/// ```
/// use sonoservo_estimation::{EstimatorOptions, View, estimate_pose};
/// use sonoservo_features::features;
/// use sonoservo_geometry::{Egg, section_coefficients, pose::pose_from_rpy};
/// use nalgebra::Vector3;
/// let egg = Egg::paper();
/// let deg = |r: f64, p: f64, y: f64| Vector3::new(r, p, y).map(f64::to_radians);
/// let o_m_b = pose_from_rpy(&Vector3::new(-0.01, -0.01, -0.01), &deg(-10.0, -10.0, -10.0));
/// let desired = pose_from_rpy(&Vector3::new(-0.010, -0.040, 0.003), &deg(-20.0, 30.0, -40.0));
/// let start = pose_from_rpy(&Vector3::new(0.016, -0.005, -0.004), &deg(10.0, 20.0, 15.0)) * desired;
/// // Two views (probe poses sMo), with sMb = sMo·oMb from the robot.
/// let mut views = Vec::new();
/// for s_m_o in [desired, start] {
///     let features = features(&section_coefficients(&egg, &s_m_o)?)?;
///     views.push(View { s_m_b: s_m_o * o_m_b, features });
/// }
/// let guess = pose_from_rpy(&Vector3::new(-0.005, -0.005, -0.005), &deg(5.0, 10.0, 20.0)).inverse();
/// let mut opts = EstimatorOptions::default();
/// opts.lm.max_iterations = 100; // batch mode: no per-step budget
/// let est = estimate_pose(&egg, &views, &guess, &opts)?;
/// assert!((est.b_m_o.translation.vector - o_m_b.inverse().translation.vector).norm() < 1e-10);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn estimate_pose(
    egg: &Egg,
    views: &[View],
    b_m_o0: &Isometry3<f64>,
    opts: &EstimatorOptions,
) -> Result<PoseEstimate, EstimationError> {
    opts.validate()?;
    check_views(views)?;
    let x0 = params_from_pose(b_m_o0);
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(EstimationError::NonFiniteParameter { index: 0 });
    }
    let mut ws = Workspace::new(U6, Dyn(9 * views.len()));
    let mut models = vec![None; views.len()];
    solve(egg, views, &x0, opts, &mut ws, &mut models)
}

/// [`estimate_pose`] in the caller's buffers (made by
/// `Workspace::new(U6, Dyn(9 * views.len()))`): no heap allocation. (It
/// makes each Jacobian's sections again; [`OnlineEstimator`] keeps them
/// from the residuals, in a buffer of its own.)
pub fn estimate_pose_in(
    egg: &Egg,
    views: &[View],
    b_m_o0: &Isometry3<f64>,
    opts: &EstimatorOptions,
    ws: &mut Workspace<U6, Dyn>,
) -> Result<PoseEstimate, EstimationError> {
    opts.validate()?;
    check_views(views)?;
    let x0 = params_from_pose(b_m_o0);
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(EstimationError::NonFiniteParameter { index: 0 });
    }
    solve(egg, views, &x0, opts, ws, &mut [])
}

/// Pairs robot poses with the features measured there; an error if the two
/// lists differ in length or are empty.
pub fn views_from(
    s_m_b: &[Isometry3<f64>],
    features: &[Features],
) -> Result<Vec<View>, EstimationError> {
    if s_m_b.len() != features.len() {
        return Err(EstimationError::WindowMismatch {
            poses: s_m_b.len(),
            features: features.len(),
        });
    }
    if s_m_b.is_empty() {
        return Err(EstimationError::EmptyWindow);
    }
    Ok(s_m_b
        .iter()
        .zip(features)
        .map(|(p, f)| View {
            s_m_b: *p,
            features: *f,
        })
        .collect())
}

/// The sliding window of the on-line estimators: the last `capacity` views
/// in a ring, and one solver workspace per window length, made when the
/// window first reaches it (so a full window's update allocates nothing).
/// The first `pinned` slots are out of the ring ([`Window::pin`]).
#[derive(Debug, Clone)]
pub(crate) struct Window<V> {
    views: Vec<V>,
    next: usize,
    capacity: usize,
    pinned: usize,
    workspaces: Vec<Option<Workspace<U6, Dyn>>>,
}

impl<V> Window<V> {
    pub(crate) fn new(capacity: usize) -> Self {
        Self {
            views: Vec::with_capacity(capacity),
            next: 0,
            capacity,
            pinned: 0,
            workspaces: (0..capacity).map(|_| None).collect(),
        }
    }

    /// Every view.
    pub(crate) fn views(&self) -> &[V] {
        &self.views
    }

    /// Every view, to update in place.
    pub(crate) fn views_mut(&mut self) -> &mut [V] {
        &mut self.views
    }

    /// Keeps the views held now, up to all but a quarter of the capacity
    /// (at least one slot stays in the ring), out of the ring for good:
    /// later views replace only each other. Returns how many are kept.
    pub(crate) fn pin(&mut self) -> usize {
        if self.pinned > 0 {
            return self.pinned;
        }
        let ring = (self.capacity / 4).max(1);
        if self.views.len() == self.capacity {
            // Oldest first, so that the ring is the newest views at the
            // end and its next slot the oldest of them.
            self.views.rotate_left(self.next);
            self.pinned = self.capacity - ring;
            self.next = self.pinned;
        } else {
            self.pinned = self.views.len().min(self.capacity - ring);
        }
        self.pinned
    }

    /// The ring slot after and before `slot` (a full window).
    fn after(&self, slot: usize) -> usize {
        if slot + 1 >= self.capacity {
            self.pinned
        } else {
            slot + 1
        }
    }
    fn before(&self, slot: usize) -> usize {
        if slot <= self.pinned {
            self.capacity - 1
        } else {
            slot - 1
        }
    }

    /// The newest and the one before it, if any.
    fn last_two(&self) -> (Option<&V>, Option<&V>) {
        let len = self.views.len();
        if len == 0 {
            return (None, None);
        }
        let newest = if len < self.capacity {
            len - 1
        } else {
            self.before(self.next)
        };
        let before = (len >= 2).then(|| {
            if len < self.capacity {
                len - 2
            } else {
                self.before(newest)
            }
        });
        (Some(&self.views[newest]), before.map(|i| &self.views[i]))
    }

    /// The slot for a new view at `pose` (of the view, by `pose_of`): with
    /// keyframes, the newest slot again unless the newest view is `spacing`
    /// apart from the one before it; else as [`Window::newest`]. The flag
    /// says whether the slot is the newest view again (`true`) or a new one.
    pub(crate) fn newest_keyframed(
        &mut self,
        spacing: Option<KeyframeSpacing>,
        pose_of: impl Fn(&V) -> Isometry3<f64>,
        make: impl FnOnce() -> V,
    ) -> (&mut V, bool) {
        if let (Some(k), (Some(newest), Some(before))) = (spacing, self.last_two())
            && self.capacity > 1
            && !k.apart(&pose_of(newest), &pose_of(before))
        {
            let len = self.views.len();
            let slot = if len < self.capacity {
                len - 1
            } else {
                self.before(self.next)
            };
            return (&mut self.views[slot], true);
        }
        (self.newest(make), false)
    }

    /// The slot of the newest view: a new one made by `make` while the
    /// window grows, else the oldest in the ring, overwritten by the caller.
    pub(crate) fn newest(&mut self, make: impl FnOnce() -> V) -> &mut V {
        let slot = if self.views.len() < self.capacity {
            self.views.push(make());
            self.views.len() - 1
        } else {
            self.next
        };
        self.next = self.after(slot);
        &mut self.views[slot]
    }

    /// The views and the workspace for `rows_per_view` residuals each.
    pub(crate) fn parts(&mut self, rows_per_view: usize) -> (&[V], &mut Workspace<U6, Dyn>) {
        let len = self.views.len().max(1);
        let ws = self.workspaces[len - 1]
            .get_or_insert_with(|| Workspace::new(U6, Dyn(rows_per_view * len)));
        (&self.views, ws)
    }
}

/// How many views the on-line estimators' window keeps of images taken at
/// the probe poses `s_m_b` (each view's `sMb`, in order) with keyframes
/// `spacing` (with none, every image), if it never fills: the window's own
/// rule, the newest replaced until it is `spacing` from the one before.
/// For sizing a window that is to keep a planned motion's views, such as
/// an exploration's (`sonoservo_control::Exploration::views`).
pub fn keyframes_kept(
    spacing: Option<&KeyframeSpacing>,
    s_m_b: impl IntoIterator<Item = Isometry3<f64>>,
) -> usize {
    let poses: Vec<_> = s_m_b.into_iter().collect();
    let mut w = Window::new(poses.len().max(1));
    for p in poses {
        *w.newest_keyframed(spacing.copied(), |v| *v, || p).0 = p;
    }
    w.views.len()
}

/// The paper's on-line estimator: at each control step the newest image
/// joins a sliding window (default: current and previous), and at most
/// `lm.max_iterations` (default 10) Levenberg–Marquardt iterations start
/// from the previous estimate.
///
/// Buffers are allocated when the window first reaches each length; once
/// the window is full, an update allocates nothing. A failed update keeps
/// the last good estimate.
#[derive(Debug, Clone)]
pub struct OnlineEstimator {
    egg: Egg,
    opts: EstimatorOptions,
    x: Vector6<f64>,
    window: Window<View>,
    last: Option<PoseEstimate>,
    /// A slot per view of the window for the solver's sections.
    models: Vec<Option<SectionModel>>,
}

impl OnlineEstimator {
    /// An estimator for `egg` starting from the estimate `b_m_o0`.
    pub fn new(
        egg: Egg,
        b_m_o0: &Isometry3<f64>,
        opts: EstimatorOptions,
    ) -> Result<Self, EstimationError> {
        opts.validate()?;
        let x = params_from_pose(b_m_o0);
        if x.iter().any(|v| !v.is_finite()) {
            return Err(EstimationError::NonFiniteParameter { index: 0 });
        }
        Ok(Self {
            egg,
            x,
            window: Window::new(opts.window),
            last: None,
            models: vec![None; opts.window],
            opts,
        })
    }

    /// Keeps the views the window holds now for good, up to three
    /// quarters of its length: later images replace only each other. For
    /// views that should not age out, such as an exploration's
    /// (`sonoservo_control::Exploration`). Returns how many are kept.
    pub fn pin_views(&mut self) -> usize {
        self.window.pin()
    }

    /// The current estimate of `bMo`.
    pub fn estimate(&self) -> Isometry3<f64> {
        pose_from_params(&self.x)
    }

    /// The current parameters `x`.
    pub fn params(&self) -> Vector6<f64> {
        self.x
    }

    /// The report of the last successful update.
    pub fn last_report(&self) -> Option<&PoseEstimate> {
        self.last.as_ref()
    }

    /// The options.
    pub fn options(&self) -> &EstimatorOptions {
        &self.opts
    }

    /// Adds the newest image and refines the estimate. On error the window
    /// keeps the image only if it was valid, and the estimate is unchanged.
    pub fn update(
        &mut self,
        s_m_b: &Isometry3<f64>,
        features: &Features,
    ) -> Result<PoseEstimate, EstimationError> {
        let view = View {
            s_m_b: *s_m_b,
            features: *features,
        };
        if !view.is_finite() {
            return Err(EstimationError::NonFiniteView { index: 0 });
        }
        *self
            .window
            .newest_keyframed(self.opts.keyframes, |v| v.s_m_b, || view)
            .0 = view;
        let (views, ws) = self.window.parts(9);
        let est = solve(&self.egg, views, &self.x, &self.opts, ws, &mut self.models)?;
        self.x = est.x;
        self.last = Some(est);
        Ok(est)
    }
}

#[cfg(test)]
mod tests;
