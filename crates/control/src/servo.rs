//! One control step: measured features and robot pose in, twist out.

use nalgebra::Point2;
use nalgebra::{Isometry3, SMatrix, Vector6};
use serde::{Deserialize, Serialize};
use sonoservo_estimation::{
    EstimationError, EstimatorOptions, OnlineContourEstimator, OnlineEstimator, PoseEstimate,
};
use sonoservo_features::{FEATURE_MONOMIALS, FeatureOptions, Features, convert_length_unit};
use sonoservo_geometry::Egg;
use sonoservo_interaction::{InteractionMatrix, SectionModel};

use crate::ControlError;
use crate::explore::Exploration;
use crate::law::{
    AccelerationLimit, Gain, InteractionChoice, Saturation, combination_matrix, task_function,
    twist,
};
use crate::path::{Path, Strategy};

/// The view to reach.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Desired {
    /// `s*`, the desired image's features (SI units).
    pub features: Features,
    /// The robot pose `bMs*` at which `s*` is seen: with the estimate of
    /// `bMo` it gives the desired pose `sMo*` for `L*` (SPEC.md).
    pub b_m_s: Isometry3<f64>,
}

/// Which features the task function compares with `s*`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskFeatures {
    /// The features measured in the newest image (the paper).
    #[default]
    Measured,
    /// The features the model predicts at the current robot pose with the
    /// estimated `bMo`, `ŝ = m(sMb·bMo_est)`: the estimator, fed by every
    /// image of its window, acts as a filter of the measurement noise.
    Predicted,
}

/// What the on-line estimator fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Residuals {
    /// Measured minus modelled features, 9 per image (the paper, eq. 17):
    /// [`Servo::step`].
    #[default]
    Features,
    /// Distances of the contour points to the egg's surface
    /// (`sonoservo_estimation::OnlineContourEstimator`): [`Servo::step_contour`].
    Contour,
}

mod safety;
pub use self::safety::{Command, SectionGuard, StopReason, Watchdog};

/// Options of [`Servo`].
///
/// `ServoOptions::default()` is the recommended, safe configuration: the ESM
/// law with on-line estimation, tracking a planned path of features
/// ([`Strategy::PLANNED_PATH`]), velocity limits of 2 cm/s and 20°/s
/// ([`Saturation::PROBE_ON_TISSUE`]), a bound on the twist's change
/// ([`AccelerationLimit::PROBE_ON_TISSUE`]) and the watchdog acting on
/// them. [`ServoOptions::paper`] is the paper's setting (the direct law,
/// unlimited), an explicit opt-out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoOptions {
    /// Which interaction matrix the law inverts. Default: `Mean` (ESM, eq. 21).
    pub interaction: InteractionChoice,
    /// The gain. Default: constant 0.64 s⁻¹ (SPEC.md).
    pub gain: Gain,
    /// Velocity limits. Default: [`Saturation::PROBE_ON_TISSUE`].
    pub saturation: Saturation,
    /// The bound on the twist's change per period (None: unbounded).
    /// Default: [`AccelerationLimit::PROBE_ON_TISSUE`].
    pub acceleration: Option<AccelerationLimit>,
    /// Estimate `bMo` on line (eq. 14–18); if false, the initial `bMo` is
    /// taken as known and kept.
    pub estimate_online: bool,
    /// The on-line estimator's options.
    pub estimator: EstimatorOptions,
    /// Options of the features' `a30` guard at the estimated poses.
    pub features: FeatureOptions,
    /// `‖e‖` below which the step reports convergence.
    pub convergence_threshold: f64,
    /// The length unit (m) in which the law sees the features. The features
    /// have different units (`p_ij` in m^(3−i−j)), so the pseudo-inverse
    /// `C = L*⁺`, a least-squares weighting of the 9 rows, depends on it:
    /// in metres `p00` (m³) would weigh a million times less than in cm.
    /// Default 0.01, the paper's centimetres. (The twist's units do not
    /// matter: they cancel in `(C·L)⁻¹·C`.)
    pub feature_unit: f64,
    /// Measured or predicted features in the task function.
    pub task_features: TaskFeatures,
    /// What the on-line estimator fits.
    pub residuals: Residuals,
    /// Contour points per image for [`Residuals::Contour`].
    pub contour_points: usize,
    /// The divergence watchdog of [`Servo::command`].
    pub watchdog: Watchdog,
    /// Halve twists that would take the plane out of the object (off by
    /// default).
    pub section_guard: Option<SectionGuard>,
    /// How the desired view is reached: a planned path of features
    /// (default, [`Strategy::PLANNED_PATH`]) or the paper's direct law
    /// ([`Strategy::Direct`]).
    pub strategy: Strategy,
    /// A motion out of the image plane before the law takes over, that
    /// shows the on-line estimator views of other speckle (default: none;
    /// [`Exploration::IMAGES`] for B-mode frames). The estimator runs on
    /// its frames as on any, and keeps them to the end (pinned in its
    /// window, up to three quarters of it); the path is planned from
    /// where it ends.
    pub exploration: Option<Exploration>,
}

impl Default for ServoOptions {
    fn default() -> Self {
        Self {
            interaction: InteractionChoice::Mean,
            gain: Gain::Constant { lambda: 0.64 },
            saturation: Saturation::PROBE_ON_TISSUE,
            acceleration: Some(AccelerationLimit::PROBE_ON_TISSUE),
            estimate_online: true,
            estimator: EstimatorOptions::default(),
            features: FeatureOptions::default(),
            convergence_threshold: 1e-12,
            feature_unit: 0.01,
            task_features: TaskFeatures::Measured,
            residuals: Residuals::Features,
            contour_points: 20,
            watchdog: Watchdog::default(),
            section_guard: None,
            strategy: Strategy::PLANNED_PATH,
            exploration: None,
        }
    }
}

impl ServoOptions {
    /// The paper's setting: the defaults with the direct law and without
    /// velocity limits or the acceleration bound (so the watchdog's
    /// velocity test never acts).
    /// For reproducing the paper, not for a probe on a patient.
    pub fn paper() -> Self {
        Self {
            saturation: Saturation::UNLIMITED,
            acceleration: None,
            strategy: Strategy::Direct,
            ..Self::default()
        }
    }
}

/// What one step computed.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// The twist to command for the next period (after limits).
    pub twist: Vector6<f64>,
    /// The law's twist before limits.
    pub unlimited: Vector6<f64>,
    /// The factor the limits applied (1 = none).
    pub saturation_factor: f64,
    /// The factor the section guard applied (1 = none, or no guard).
    pub section_factor: f64,
    /// The factor the acceleration bound applied to the twist's change
    /// (1 = none, or no bound).
    pub acceleration_factor: f64,
    /// The task function `e = C·(s − s*)`, features in
    /// [`ServoOptions::feature_unit`].
    pub e: Vector6<f64>,
    /// The gain used.
    pub lambda: f64,
    /// `‖e‖` is below the convergence threshold (and the planned path, if
    /// any, has ended).
    pub converged: bool,
    /// The step tracked a planned path's point, not `s*` itself.
    pub on_path: bool,
    /// The estimate of `bMo` used for this step.
    pub b_m_o: Isometry3<f64>,
    /// The estimator's report, when it ran and succeeded.
    pub estimate: Option<PoseEstimate>,
    /// The estimator's error, when it failed: the step then used the last
    /// good estimate.
    pub estimation_error: Option<EstimationError>,
    /// `L̂`, the interaction matrix at the current pose with the estimate
    /// (rows for features in [`ServoOptions::feature_unit`]).
    pub l_current: InteractionMatrix,
    /// A lower bound on `L*`'s smallest over largest singular value, at
    /// most 6× below it ([`crate::law::combination_matrix`]), as a
    /// conditioning measure.
    pub desired_relative_sigma: f64,
}

/// The planned path's state.
#[derive(Debug, Clone, Copy)]
enum PathState {
    /// Not planned yet: planned at the next step from where the probe is.
    Unplanned,
    Active(Path),
    /// Ended (or the strategy is direct).
    Done,
}

#[derive(Debug, Clone)]
enum Pose {
    Known(Isometry3<f64>),
    Estimated(Box<OnlineEstimator>),
    FromContour(Box<OnlineContourEstimator>),
}

/// The visual servo: desired features, the (estimated) object pose, and one
/// control step at a time.
///
/// A step that returns an error produces no twist: command zero velocity.
#[derive(Debug, Clone)]
pub struct Servo {
    egg: Egg,
    desired: Desired,
    opts: ServoOptions,
    pose: Pose,
    /// `L*` and `C = L*⁺` for the `bMo` they were computed with: with a
    /// known (or unchanged) estimate they are not made again.
    cache: Option<DesiredCache>,
    /// `k^(i+j−3)` per feature row, `k` the feature unit: the law's rows
    /// and features in that unit.
    row_weights: [f64; 9],
    /// `s*` in the feature unit.
    s_star_k: Features,
    /// The twist last returned (zero after a stop): the acceleration
    /// bound's reference.
    last_twist: Vector6<f64>,
    /// `‖e‖` of the last step and how many steps in a row it grew.
    last_e: Option<f64>,
    growth: usize,
    /// Steps of the exploration made ([`ServoOptions::exploration`]).
    explored: usize,
    /// Its views are pinned in the estimator's window.
    pinned: bool,
    stopped: bool,
    /// Consecutive frames held after failed steps.
    held: usize,
    path: PathState,
}

#[derive(Debug, Clone, Copy)]
struct DesiredCache {
    b_m_o: Isometry3<f64>,
    l_desired: InteractionMatrix,
    c: SMatrix<f64, 6, 9>,
    rel: f64,
}

impl Servo {
    /// A servo towards `desired`, with `b_m_o` the initial estimate (or the
    /// known pose when `opts.estimate_online` is false).
    pub fn new(
        egg: Egg,
        desired: Desired,
        b_m_o: &Isometry3<f64>,
        opts: ServoOptions,
    ) -> Result<Self, ControlError> {
        opts.gain.validate()?;
        opts.saturation.validate()?;
        opts.strategy.validate()?;
        if let Some(a) = &opts.acceleration {
            a.validate()?;
        }
        if let Some(x) = &opts.exploration {
            x.validate()?;
        }
        if !(opts.convergence_threshold.is_finite() && opts.convergence_threshold >= 0.0) {
            return Err(ControlError::InvalidOption {
                name: "convergence_threshold",
                value: opts.convergence_threshold,
                reason: "must be finite and non-negative",
            });
        }
        if !(opts.feature_unit.is_finite() && opts.feature_unit > 0.0) {
            return Err(ControlError::InvalidOption {
                name: "feature_unit",
                value: opts.feature_unit,
                reason: "must be finite and positive",
            });
        }
        if desired.features.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::NonFinite {
                what: "desired features",
            });
        }
        let pose =
            match (opts.estimate_online, opts.residuals) {
                (false, _) => Pose::Known(*b_m_o),
                (true, Residuals::Features) => {
                    Pose::Estimated(Box::new(OnlineEstimator::new(egg, b_m_o, opts.estimator)?))
                }
                (true, Residuals::Contour) => Pose::FromContour(Box::new(
                    OnlineContourEstimator::new(egg, b_m_o, opts.contour_points, opts.estimator)?,
                )),
            };
        let row_weights = std::array::from_fn(|r| {
            let (i, j) = FEATURE_MONOMIALS[r];
            opts.feature_unit.powi(i as i32 + j as i32 - 3)
        });
        Ok(Self {
            egg,
            s_star_k: convert_length_unit(&desired.features, opts.feature_unit),
            desired,
            opts,
            pose,
            row_weights,
            cache: None,
            last_twist: Vector6::zeros(),
            last_e: None,
            growth: 0,
            explored: 0,
            pinned: false,
            stopped: false,
            held: 0,
            path: PathState::Unplanned,
        })
    }

    /// The current estimate (or known value) of `bMo`.
    pub fn b_m_o(&self) -> Isometry3<f64> {
        match &self.pose {
            Pose::Known(m) => *m,
            Pose::Estimated(e) => e.estimate(),
            Pose::FromContour(e) => e.estimate(),
        }
    }

    /// The options.
    pub fn options(&self) -> &ServoOptions {
        &self.opts
    }

    /// The desired view.
    pub fn desired(&self) -> &Desired {
        &self.desired
    }

    /// The safe control step: [`Servo::step`] (or [`Servo::step_contour`]
    /// when `points` are given) behind the watchdog. The twist is zero in
    /// the very step that fails or stops, and stays zero until
    /// [`Servo::reset`]; it is within the velocity limits otherwise.
    pub fn command(
        &mut self,
        s: Option<&Features>,
        points: Option<&[Point2<f64>]>,
        s_m_b: &Isometry3<f64>,
    ) -> Command {
        let stop = |servo: &mut Self, reason| {
            servo.last_twist = Vector6::zeros();
            Command {
                twist: Vector6::zeros(),
                output: None,
                stop: Some(reason),
            }
        };
        if self.stopped {
            return stop(self, StopReason::Stopped);
        }
        let result = match (points, s) {
            (Some(p), _) => self.step_contour(p, s_m_b),
            (None, Some(s)) => self.step(s, s_m_b),
            (None, None) => Err(ControlError::NoMeasurement),
        };
        let out = match result {
            Ok(o) => o,
            Err(e) if self.held < self.opts.watchdog.hold_frames => {
                self.held += 1;
                let frames = self.held;
                if let Some(twist) = self.coast(s_m_b) {
                    return Command {
                        twist,
                        output: None,
                        stop: Some(StopReason::Coasting { error: e, frames }),
                    };
                }
                // Start again from rest: a new path, no growth history.
                self.reset();
                self.held = frames;
                return stop(self, StopReason::Holding { error: e, frames });
            }
            Err(e) => {
                self.stopped = true;
                return stop(self, StopReason::Error(e));
            }
        };
        self.held = 0;
        let e = out.e.norm();
        self.growth = match self.last_e {
            Some(prev) if e > prev => self.growth + 1,
            _ => 0,
        };
        self.last_e = Some(e);
        let w = self.opts.watchdog;
        if w.growth_steps > 0 && self.growth >= w.growth_steps {
            self.stopped = true;
            return stop(self, StopReason::Diverging { steps: self.growth });
        }
        let factor = 1.0 / out.saturation_factor;
        if factor > w.max_overshoot {
            self.stopped = true;
            return stop(self, StopReason::VelocityPeak { factor });
        }
        Command {
            twist: out.twist,
            output: Some(out),
            stop: None,
        }
    }

    /// During the exploration, its next twist; on a planned path, the
    /// twist that follows the path's pose for one period without the
    /// image: the path's twist fed forward and the pose error to the
    /// path's point (the robot knows `sMb`). Within the limits, the
    /// acceleration bound and the section guard. None when neither is
    /// active. (The exploration is a motion planned before the image is
    /// needed: holding it where a step fails, e.g. where the current
    /// view's `a30 ≈ 0`, would keep the probe there until the servo
    /// stops.)
    fn coast(&mut self, s_m_b: &Isometry3<f64>) -> Option<Vector6<f64>> {
        let b_m_o = self.cache.map(|d| d.b_m_o);
        if let Some(x) = self.opts.exploration.filter(|x| self.explored < x.steps()) {
            let unlimited = x.twist(self.explored);
            self.explored += 1;
            return Some(self.limited(&unlimited, s_m_b, b_m_o.as_ref()).0);
        }
        let PathState::Active(path) = &mut self.path else {
            return None;
        };
        let b_m_s = s_m_b.inverse();
        let Some(point) = path.next(&b_m_s) else {
            self.path = PathState::Done;
            return None;
        };
        let error = sonoservo_geometry::pose::se3_log(&(s_m_b * point.b_m_s));
        let unlimited = point.feedforward + error * self.opts.gain.value(0.0);
        Some(self.limited(&unlimited, s_m_b, b_m_o.as_ref()).0)
    }

    /// `unlimited` within the velocity limits, then within the
    /// acceleration bound from the last twist, then slowed by the section
    /// guard (with `b_m_o`, when there is an estimate); kept as the last
    /// twist. Returns it with the saturation, acceleration and section
    /// factors.
    fn limited(
        &mut self,
        unlimited: &Vector6<f64>,
        s_m_b: &Isometry3<f64>,
        b_m_o: Option<&Isometry3<f64>>,
    ) -> (Vector6<f64>, f64, f64, f64) {
        let (twist, saturation_factor) = self.opts.saturation.apply(unlimited);
        // From the last twist within the bound, then the guard, which only
        // slows the probe down (toward rest, never past the limits).
        let (twist, acceleration_factor) = match &self.opts.acceleration {
            Some(a) => a.apply(&self.last_twist, &twist),
            None => (twist, 1.0),
        };
        let (twist, section_factor) = match (self.opts.section_guard, b_m_o) {
            (Some(g), Some(b_m_o)) => g.apply(&self.egg, s_m_b, b_m_o, twist),
            _ => (twist, 1.0),
        };
        self.last_twist = twist;
        (
            twist,
            saturation_factor,
            acceleration_factor,
            section_factor,
        )
    }

    /// Re-arms the servo after a stop (the estimate is kept); the next
    /// twist starts from rest, and a planned path is planned again from
    /// where the probe is.
    pub fn reset(&mut self) {
        self.stopped = false;
        self.held = 0;
        self.path = PathState::Unplanned;
        self.last_twist = Vector6::zeros();
        self.growth = 0;
        self.last_e = None;
    }

    /// Whether the servo has stopped (see [`Servo::command`]).
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// One control step from the features `s` measured in the newest image,
    /// taken at the robot pose `sMb` (the base in the probe frame).
    pub fn step(
        &mut self,
        s: &Features,
        s_m_b: &Isometry3<f64>,
    ) -> Result<StepOutput, ControlError> {
        if s.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::NonFinite {
                what: "measured features",
            });
        }
        check_pose(s_m_b)?;
        let (estimate, estimation_error) = match &mut self.pose {
            Pose::Known(_) | Pose::FromContour(_) => (None, None),
            Pose::Estimated(est) => split(est.update(s_m_b, s)),
        };
        self.law(Some(s), s_m_b, estimate, estimation_error)
    }

    /// One control step from the contour points (image plane, m) found in
    /// the newest image at `sMb`: the contour estimator is updated with them
    /// (when [`Residuals::Contour`] is chosen) and the task function uses the
    /// features predicted from the estimate.
    pub fn step_contour(
        &mut self,
        points: &[Point2<f64>],
        s_m_b: &Isometry3<f64>,
    ) -> Result<StepOutput, ControlError> {
        check_pose(s_m_b)?;
        let (estimate, estimation_error) = match &mut self.pose {
            Pose::FromContour(est) => split(est.update(s_m_b, points)),
            Pose::Known(_) | Pose::Estimated(_) => (None, None),
        };
        self.law(None, s_m_b, estimate, estimation_error)
    }

    fn law(
        &mut self,
        s: Option<&Features>,
        s_m_b: &Isometry3<f64>,
        estimate: Option<PoseEstimate>,
        estimation_error: Option<EstimationError>,
    ) -> Result<StepOutput, ControlError> {
        let b_m_o = self.b_m_o();
        let w = self.row_weights;
        // L's rows for the features in the feature unit (the twist's units
        // unchanged): row ij times k^(i+j−3), as the features themselves.
        let interaction = |model: &SectionModel| -> Result<InteractionMatrix, ControlError> {
            let l = model.matrix(&self.egg)?;
            Ok(InteractionMatrix::from_fn(|r, c| l[(r, c)] * w[r]))
        };
        let section =
            |s_m_o: &Isometry3<f64>| SectionModel::new(&self.egg, s_m_o, &self.opts.features);
        // The current section gives L̂ and, when asked for, the predicted
        // features (one section, not two).
        let current = section(&(s_m_b * b_m_o))?;
        let l_current = interaction(&current)?;
        let cached = self.cache.filter(|c| c.b_m_o == b_m_o);
        let d = match cached {
            Some(d) => d,
            None => {
                let l_desired = interaction(&section(&(self.desired.b_m_s.inverse() * b_m_o))?)?;
                let (c, rel) = combination_matrix(&l_desired)?;
                let d = DesiredCache {
                    b_m_o,
                    l_desired,
                    c,
                    rel,
                };
                self.cache = Some(d);
                d
            }
        };
        // The exploration's twist while it lasts; the path is planned
        // from where it ends.
        let exploring = self
            .opts
            .exploration
            .filter(|x| self.explored < x.steps())
            .map(|x| x.twist(self.explored));
        if exploring.is_some() {
            self.explored += 1;
        } else if self.opts.exploration.is_some() && !self.pinned {
            // The exploration's views stay in the estimator's window to
            // the goal; images taken at rest there would push them out.
            self.pinned = true;
            match &mut self.pose {
                Pose::Estimated(e) => _ = e.pin_views(),
                Pose::FromContour(e) => _ = e.pin_views(),
                Pose::Known(_) => {}
            }
        }
        // The planned path's point, when one is active: its features, L*
        // and C there, and its twist fed forward. A point whose section or
        // law does not exist (the plane off the egg, a30 ≈ 0 there) is
        // skipped for s* itself.
        if let (PathState::Unplanned, None) = (self.path, exploring) {
            self.path = match Path::plan(&self.opts.strategy, &s_m_b.inverse(), &self.desired.b_m_s)
            {
                Some(p) => PathState::Active(p),
                None => PathState::Done,
            };
        }
        let point = match (&mut self.path, exploring) {
            (_, Some(_)) => None,
            (PathState::Active(p), None) => p.next(&s_m_b.inverse()),
            _ => None,
        };
        if point.is_none() && exploring.is_none() {
            self.path = PathState::Done;
        }
        let on_path = point.and_then(|pt| {
            let model = section(&(pt.b_m_s.inverse() * b_m_o)).ok()?;
            let l = interaction(&model).ok()?;
            let (c, rel) = combination_matrix(&l).ok()?;
            let s_k = Features::from_fn(|r, _| model.features()[r] * w[r]);
            Some((c, rel, l, s_k, pt.feedforward))
        });
        let (c, rel, l_desired, s_star_k, feedforward) = match on_path {
            Some(t) => t,
            None => (d.c, d.rel, d.l_desired, self.s_star_k, Vector6::zeros()),
        };
        let s_used = match (self.opts.task_features, s) {
            (TaskFeatures::Measured, Some(s)) => *s,
            _ => *current.features(),
        };
        // The same numbers as convert_length_unit, without its powers.
        let s_k = Features::from_fn(|r, _| s_used[r] * w[r]);
        let e = task_function(&c, &s_k, &s_star_k);
        let lambda = self.opts.gain.value(e.norm());
        let unlimited = match exploring {
            Some(t) => t,
            None => {
                twist(
                    &c,
                    &l_current,
                    &l_desired,
                    self.opts.interaction,
                    lambda,
                    &e,
                )? + feedforward
            }
        };
        let (twist, saturation_factor, acceleration_factor, section_factor) =
            self.limited(&unlimited, s_m_b, Some(&b_m_o));
        Ok(StepOutput {
            twist,
            unlimited,
            saturation_factor,
            section_factor,
            acceleration_factor,
            converged: exploring.is_none()
                && on_path.is_none()
                && e.norm() <= self.opts.convergence_threshold,
            on_path: on_path.is_some(),
            e,
            lambda,
            b_m_o,
            estimate,
            estimation_error,
            l_current,
            desired_relative_sigma: rel,
        })
    }
}

fn check_pose(s_m_b: &Isometry3<f64>) -> Result<(), ControlError> {
    if !sonoservo_geometry::pose::is_finite(s_m_b) {
        return Err(ControlError::NonFinite {
            what: "robot pose sMb",
        });
    }
    Ok(())
}

fn split(
    r: Result<PoseEstimate, EstimationError>,
) -> (Option<PoseEstimate>, Option<EstimationError>) {
    match r {
        Ok(e) => (Some(e), None),
        Err(e) => (None, Some(e)),
    }
}
