//! The estimators' options: the window, keyframes, Huber's weights, and the
//! contour estimator's restarts and averaging of images.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use sonoservo_features::FeatureOptions;

use crate::EstimationError;
use crate::lm::{Damping, LinearSolver, LmOptions};

/// Options of the pose estimator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorOptions {
    /// Images in the window (the paper: 2, the current and the previous).
    pub window: usize,
    /// Solver options; `max_iterations` is the per-call budget (the paper:
    /// 10). Default: identity damping, normal equations.
    pub lm: LmOptions,
    /// Options of the features' `a30` guard in the model.
    pub features: FeatureOptions,
    /// Above this condition number of `JᵀJ` the estimate is ill-conditioned.
    pub max_condition: f64,
    /// Two probe poses closer than this (m and rad) count as one view.
    pub distinct_tolerance: f64,
    /// The length unit (m) of the feature residuals. The features have
    /// different units (`p_ij` in m^(3−i−j)), so the unit decides their
    /// weights in the least squares: in metres `a00` would count 10⁶ times
    /// less than in cm. Default 0.01, the paper's centimetres (measured in
    /// the convergence sweep, `docs/robustness.md`).
    pub feature_unit: f64,
    /// Keyframes instead of a plain sliding window (default: off, the
    /// paper's window of the latest images). With a spacing, a new image
    /// replaces the newest one unless that one is at least this far from
    /// the keyframe before it; so the window holds the newest image and
    /// `window − 1` keyframes spread along the probe's path. Images of one
    /// pose repeat one speckle pattern, so their errors do not average;
    /// keyframes bring other patterns.
    pub keyframes: Option<KeyframeSpacing>,
    /// Huber's threshold (m) on the contour residuals (absent: plain least
    /// squares). Points farther from the surface than this weigh
    /// `threshold/distance`, the weights taken at the estimate before each
    /// update (one reweighting per image).
    pub huber: Option<f64>,
    /// Restarts of the contour estimator from other orientations, to leave
    /// a second minimum of the fit (default: off).
    pub multi_start: Option<MultiStart>,
    /// The contour estimator averages the images taken near its newest
    /// view into it (default: off, each image replaces it).
    pub keyframe_average: Option<KeyframeAverage>,
    /// The contour estimator solves its newest views only, the older ones
    /// taken as one quadratic (default: off, every view in every solve).
    pub linearised: Option<Linearised>,
}

/// The contour estimator's older views as their Gauss–Newton quadratic.
/// Every update solves the newest `live` views' residuals, and for the
/// others the sum of their `JᵢᵀJᵢ` and `Jᵢᵀrᵢ` taken at one estimate (six
/// rows in the solve, the same normal equations to first order), so that
/// a window of hundreds of views costs an update about what `live` views
/// cost. The quadratic is made again at the estimate before an update
/// once the estimate has moved `translation` or `rotation` from where it
/// was made, and a view that leaves the window leaves it. The rounds of
/// [`MultiStart`] solve `restart_views` of the views, spread over the
/// window, from each start, and a start that halves their cost is solved
/// on every view and taken if it halves the window's. A view's residuals
/// are smooth in the pose: over the thresholds' move the quadratic's error
/// is second order (`docs/estimation.md`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Linearised {
    /// The newest views solved as they are (at least 1: the newest image
    /// changes every update).
    pub live: usize,
    /// How far the estimate's translation may move from where the
    /// quadratic was made, m.
    pub translation: f64,
    /// How far the estimate's rotation may turn from where the quadratic
    /// was made, rad.
    pub rotation: f64,
    /// The most views a round of restarts solves from each start (at
    /// least 1).
    pub restart_views: usize,
}

impl Default for Linearised {
    /// 4 views, 0.1 mm and 0.1°; restarts on 32 views.
    fn default() -> Self {
        Self {
            live: 4,
            translation: 1e-4,
            rotation: 0.1f64.to_radians(),
            restart_views: 32,
        }
    }
}

/// With keyframes, the contour estimator's newest view is replaced by each
/// image until the probe has moved a keyframe's spacing: every keyframe
/// then holds one image's noise, and a probe at rest fits its pose to that
/// frozen noise. Instead, while the probe stays within `translation` and
/// `rotation` of where the newest view began and the image has as many
/// points, the image is averaged into that view point by point (the rays
/// of consecutive images are nearly the same rays, and the points are
/// averaged in the robot's base frame, where the egg does not move), and
/// the view weighs as the `n` images it holds (`√n` on its residuals): the
/// maximum-likelihood combination of images with independent noise. A
/// point averaged over a motion `δ` lies off the surface by about
/// `δ²·κ/8` (`κ` its curvature: 0.0125 mm for 1 mm on a 1 cm radius),
/// under a pixel. `n` stops growing at `max_images` (an exponential
/// average from then on), so an image noise that repeats (the speckle of
/// one pose) weighs at most that much. Measured on 200 random views:
/// `docs/robustness.md` §6.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyframeAverage {
    /// How far the probe origin may move from the view's first image, m.
    pub translation: f64,
    /// How far the probe may turn from the view's first image, rad.
    pub rotation: f64,
    /// The most images a view's weight counts.
    pub max_images: usize,
}

impl Default for KeyframeAverage {
    /// 1 mm and 1°, and 1000 images (40 s at 25 frames a second): the
    /// best of the settings measured in `docs/robustness.md` §6.
    fn default() -> Self {
        Self {
            translation: 1e-3,
            rotation: 1f64.to_radians(),
            max_images: 1000,
        }
    }
}

impl KeyframeAverage {
    /// Whether a probe at `b` is still near where a view began at `a`
    /// (both `sMb`).
    pub fn within(&self, a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
        let (t, r) = probe_motion(a, b);
        t <= self.translation && r <= self.rotation
    }
}

/// The distance between the probe origins and the angle between the
/// probes, from the views' `sMb`: `sMb_a·bMs_b` is probe `b` in probe
/// `a`'s frame, the same wherever the robot's base is.
fn probe_motion(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a * b.inverse();
    (d.translation.vector.norm(), d.rotation.angle())
}

/// Every `every` updates, once the window holds `min_views` views, the
/// contour estimator solves the window again from its estimate turned by
/// ±`angle`, ±2·`angle`, …, ±`turns`·`angle` about each of the object's
/// axes (six starts per turn), and takes a solution whose cost is under
/// half its own. With views spread along the
/// probe's path (keyframes), a wrong minimum of the contour fit costs more
/// than the true pose, and the restarts find it. Measured on 200 random
/// views: `docs/robustness.md` §6.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MultiStart {
    /// Updates between two rounds of restarts.
    pub every: usize,
    /// The turn of each start, rad.
    pub angle: f64,
    /// The fewest views in the window for a round.
    pub min_views: usize,
    /// The multiples of `angle` tried per axis and sense (at least 1).
    #[serde(default = "one")]
    pub turns: usize,
    /// The fewest views in the window for the turns past the first: over
    /// a few close views a pose far from the estimate can fit better than
    /// the true one, and a start that far would take it.
    #[serde(default = "fifty")]
    pub wide_from: usize,
}

fn one() -> usize {
    1
}

fn fifty() -> usize {
    50
}

impl Default for MultiStart {
    /// Every 25 updates (1 s at 25 frames a second), ±0.6 rad (34°, about
    /// the largest initial error the sweeps draw), one turn, from 5 views
    /// (further turns from 50).
    fn default() -> Self {
        Self {
            every: 25,
            angle: 0.6,
            min_views: 5,
            turns: one(),
            wide_from: fifty(),
        }
    }
}

impl MultiStart {
    /// The turns a round takes with `views` in the window: all `turns`
    /// from `wide_from` views on, the first alone before.
    pub fn turns_at(&self, views: usize) -> usize {
        if views >= self.wide_from {
            self.turns
        } else {
            1
        }
    }

    /// [`Self::default`] with turns of 0.6 and 1.2 rad (34° and 69°), the
    /// second once the window holds 50 views: for a window filled along
    /// an exploration, whose first views can carry the estimate 70–120°
    /// from the object, out of one turn's reach (`docs/estimation.md`,
    /// "Restarts").
    pub fn wide() -> Self {
        Self {
            turns: 2,
            ..Self::default()
        }
    }
}

/// How far apart (either test) two probe poses are for both to be kept.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyframeSpacing {
    /// Distance between the probe origins, m.
    pub translation: f64,
    /// Angle between the probe orientations, rad.
    pub rotation: f64,
}

impl KeyframeSpacing {
    /// Whether the probes of two views (their `sMb`) are far enough apart.
    pub fn apart(&self, a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
        let (t, r) = probe_motion(a, b);
        t >= self.translation || r >= self.rotation
    }
}

impl Default for EstimatorOptions {
    fn default() -> Self {
        Self {
            window: 2,
            lm: LmOptions {
                max_iterations: 10,
                damping: Damping::Identity,
                // 6 parameters, well conditioned (checked below): a third
                // of the QR's cost per iteration (docs/estimation.md).
                solver: LinearSolver::NormalEquations,
                ..LmOptions::default()
            },
            features: FeatureOptions::default(),
            max_condition: 1e12,
            distinct_tolerance: 1e-9,
            feature_unit: 0.01,
            keyframes: None,
            huber: None,
            multi_start: None,
            keyframe_average: None,
            linearised: None,
        }
    }
}

impl EstimatorOptions {
    pub(crate) fn validate(&self) -> Result<(), EstimationError> {
        self.lm.validate()?;
        if let Some(m) = &self.multi_start
            && !(m.every >= 1
                && m.min_views >= 1
                && m.turns >= 1
                && m.angle.is_finite()
                && m.angle > 0.0)
        {
            return Err(EstimationError::InvalidOption {
                name: "multi_start",
                value: m.angle,
                reason: "every, min_views and turns at least 1, angle finite and positive",
            });
        }
        if self.window == 0 {
            return Err(EstimationError::InvalidOption {
                name: "window",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        for (name, v) in [
            ("max_condition", self.max_condition),
            ("distinct_tolerance", self.distinct_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EstimationError::InvalidOption {
                    name,
                    value: v,
                    reason: "must be finite and positive",
                });
            }
        }
        if let Some(h) = self.huber
            && !(h.is_finite() && h > 0.0)
        {
            return Err(EstimationError::InvalidOption {
                name: "huber",
                value: h,
                reason: "must be finite and positive",
            });
        }
        if let Some(r) = &self.keyframe_average
            && !(r.max_images >= 1
                && [r.translation, r.rotation]
                    .iter()
                    .all(|v| v.is_finite() && *v >= 0.0))
        {
            return Err(EstimationError::InvalidOption {
                name: "keyframe_average",
                value: r.translation,
                reason: "translation and rotation finite and non-negative, max_images at least 1",
            });
        }
        if let Some(l) = &self.linearised
            && !(l.live >= 1
                && l.restart_views >= 1
                && [l.translation, l.rotation]
                    .iter()
                    .all(|v| v.is_finite() && *v >= 0.0))
        {
            return Err(EstimationError::InvalidOption {
                name: "linearised",
                value: l.translation,
                reason: "live and restart_views at least 1, translation and rotation finite and non-negative",
            });
        }
        if let Some(k) = self.keyframes {
            for (name, v) in [
                ("keyframes.translation", k.translation),
                ("keyframes.rotation", k.rotation),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(EstimationError::InvalidOption {
                        name,
                        value: v,
                        reason: "must be finite and non-negative",
                    });
                }
            }
        }
        Ok(())
    }
}
