//! A scenario's values in SI units, with the recommended configuration
//! for every key the file leaves out.

use sonoservo_control::{
    AccelerationLimit, Exploration, Gain, Residuals, Saturation, SectionGuard, TaskFeatures,
};
use sonoservo_estimation::{KeyframeAverage, KeyframeSpacing, Linearised, MultiStart};
use sonoservo_geometry::Egg;

use super::{MeasurementSpec, OrNone, Scenario, StrategyName};

/// The configuration a scenario runs with, every key resolved (SI units):
/// what `run.json` records next to the file's own keys.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Resolved {
    /// `bMo` estimated on line.
    pub online: bool,
    /// What the estimator fits.
    pub residuals: Residuals,
    /// Images in the estimator's window.
    pub window: usize,
    /// The keyframes' spacing (None: the latest images).
    pub keyframes: Option<KeyframeSpacing>,
    /// The task function's features.
    pub task_features: TaskFeatures,
    /// The section guard.
    pub section_guard: Option<SectionGuard>,
    /// The strategy.
    pub strategy: sonoservo_control::Strategy,
    /// The velocity limits.
    pub saturation: Saturation,
    /// The acceleration bound.
    pub acceleration: Option<AccelerationLimit>,
    /// The gain.
    pub gain: Gain,
    /// The contour's pixel size, m.
    pub pixel_size: f64,
    /// The contour estimator's restarts.
    pub multi_start: Option<MultiStart>,
    /// The contour estimator's averaging of the images of each keyframe.
    pub keyframe_average: Option<KeyframeAverage>,
    /// The contour estimator's older views as one quadratic.
    pub linearised: Option<Linearised>,
    /// The exploration before the law.
    pub exploration: Option<Exploration>,
    /// The most control steps: the exploration's and the law's.
    pub steps: usize,
}

impl Scenario {
    /// Every key resolved.
    pub fn resolved(&self) -> Resolved {
        Resolved {
            online: self.online(),
            residuals: self.residuals(),
            window: self.window(),
            keyframes: self.keyframes(),
            task_features: self.task_features(),
            section_guard: self.section_guard(),
            strategy: self.strategy(),
            saturation: self.saturation(),
            acceleration: self.acceleration(),
            gain: self.gain(),
            pixel_size: self.pixel_size(),
            multi_start: self.multi_start(),
            keyframe_average: self.keyframe_average(),
            linearised: self.linearised(),
            exploration: self.exploration(),
            steps: self.steps(),
        }
    }

    /// The scenario with every key that chooses the method left to the
    /// recommended defaults: the strategy, limits, acceleration bound,
    /// watchdog, section guard, exploration, the estimator's window,
    /// keyframes, restarts and averaging. The object, views, start, initial estimate,
    /// measurement, law, gain and iteration counts stay as stated.
    pub fn recommended(mut self) -> Self {
        let (c, e) = (&mut self.control, &mut self.estimation);
        (c.strategy, c.limits, c.acceleration) = (None, None, None);
        (c.watchdog, c.section_guard, c.exploration) = (None, None, None);
        (e.window, e.keyframes) = (None, None);
        (e.multi_start, e.keyframe_average, e.linearised) = (None, None, None);
        self
    }

    /// The control steps a run takes at most: the exploration's
    /// ([`Exploration::steps`], when the servo explores) and then
    /// `control.max_iterations` of the law, so that a file's step count
    /// means the same with an exploration and without one.
    pub fn steps(&self) -> usize {
        self.control.max_iterations.get() + self.exploration().map_or(0, |x| x.steps())
    }

    /// Whether `bMo` is estimated on line: as stated, or else exactly when
    /// an initial estimate is given.
    pub fn online(&self) -> bool {
        self.estimation
            .online
            .unwrap_or(self.estimation.initial.is_some())
    }

    /// What the estimator fits: as stated, or else contour residuals when
    /// the measurement gives contour points and `bMo` is estimated (the
    /// robust method, `docs/robustness.md`), feature residuals otherwise.
    pub fn residuals(&self) -> Residuals {
        self.estimation
            .residuals
            .unwrap_or(match (self.online(), &self.measurement) {
                (true, MeasurementSpec::NoisyContour { .. } | MeasurementSpec::Bmode { .. }) => {
                    Residuals::Contour
                }
                _ => Residuals::Features,
            })
    }

    /// Images in the estimator's window: as stated, or else 20 with
    /// contour residuals and 2 (the paper's) with feature residuals. With
    /// an exploration, its views ([`Exploration::views`] with the
    /// keyframes) and a ring of 20 or a third of them, whichever is more:
    /// the servo pins up to three quarters of the window, so all of them
    /// stay to the goal.
    pub fn window(&self) -> usize {
        self.estimation.window.map_or(
            match (self.residuals(), self.exploration()) {
                (Residuals::Contour, Some(x)) => {
                    let n = x.views(self.keyframes().as_ref());
                    n + n.div_ceil(3).max(20)
                }
                (Residuals::Contour, None) => 20,
                (Residuals::Features, _) => 2,
            },
            |w| w.get(),
        )
    }

    /// The keyframes' spacing in SI units: as stated (`"none"`: the latest
    /// images), or else 0.5 mm or 0.5° with contour residuals.
    pub fn keyframes(&self) -> Option<KeyframeSpacing> {
        let (k, a) = (self.units.length.metres(), self.units.angle.radians());
        match self.estimation.keyframes {
            Some(OrNone::None) => None,
            Some(OrNone::Some(s)) => Some(KeyframeSpacing {
                translation: s.translation.0 * k,
                rotation: s.rotation.0 * a,
            }),
            None => (self.residuals() == Residuals::Contour).then_some(KeyframeSpacing {
                translation: 5e-4,
                rotation: 0.5f64.to_radians(),
            }),
        }
    }

    /// The contour estimator's restarts: as stated, or else on with contour
    /// residuals; with turns of 34° and 69° ([`MultiStart::wide`]) when
    /// the servo explores, one of 34° otherwise.
    pub fn multi_start(&self) -> Option<MultiStart> {
        let restarts = if self.exploration().is_some() {
            MultiStart::wide()
        } else {
            MultiStart::default()
        };
        self.on_with_contour(self.estimation.multi_start)
            .then_some(restarts)
    }

    /// The contour estimator's averaging of the images of each keyframe:
    /// as stated, or else on with contour residuals.
    pub fn keyframe_average(&self) -> Option<KeyframeAverage> {
        self.on_with_contour(self.estimation.keyframe_average)
            .then(KeyframeAverage::default)
    }

    /// The contour estimator's older views as one quadratic: as stated
    /// (with contour residuals), or else on exactly when the servo
    /// explores, whose window holds hundreds of views: solving them all
    /// costs an update about 25 times what the quadratic does
    /// (`docs/estimation.md`).
    pub fn linearised(&self) -> Option<Linearised> {
        let contour = self.residuals() == Residuals::Contour;
        let on = self
            .estimation
            .linearised
            .unwrap_or(self.exploration().is_some());
        (contour && on).then(Linearised::default)
    }

    /// A switch as stated, or else on exactly with contour residuals.
    fn on_with_contour(&self, stated: Option<bool>) -> bool {
        stated.unwrap_or(self.residuals() == Residuals::Contour)
    }

    /// The task function's features: as stated, or else predicted with
    /// contour residuals and measured with feature residuals.
    pub fn task_features(&self) -> TaskFeatures {
        self.control
            .task_features
            .unwrap_or(match self.residuals() {
                Residuals::Contour => TaskFeatures::Predicted,
                Residuals::Features => TaskFeatures::Measured,
            })
    }

    /// The section guard: as stated (`"none"`: no guard), or else
    /// `min_depth = 0.05` when `bMo` is estimated, none when it is known.
    pub fn section_guard(&self) -> Option<SectionGuard> {
        let period = self.control.dt.0;
        match self.control.section_guard {
            Some(OrNone::None) => None,
            Some(OrNone::Some(g)) => Some(SectionGuard {
                period,
                min_depth: g.min_depth.0,
                halvings: g.halvings,
            }),
            None => self.online().then_some(SectionGuard {
                period,
                min_depth: 0.05,
                halvings: 6,
            }),
        }
    }

    /// The exploration before the law, in SI units: as stated, or else
    /// [`Exploration::IMAGES`] on B-mode frames with the contour estimator.
    pub fn exploration(&self) -> Option<Exploration> {
        let period = self.control.dt.0;
        match self.control.exploration {
            Some(OrNone::None) => None,
            Some(OrNone::Some(x)) => Some(Exploration {
                translation: x.translation.0 * self.units.length.metres(),
                rotation: x.rotation.0 * self.units.angle.radians(),
                duration: x.duration.0,
                period,
            }),
            None => (self.online()
                && self.residuals() == Residuals::Contour
                && matches!(self.measurement, MeasurementSpec::Bmode { .. }))
            .then_some(Exploration {
                period,
                ..Exploration::IMAGES
            }),
        }
    }

    /// The pixel size of a noisy contour, m: as stated, or else the paper's
    /// 0.01 cm.
    pub fn pixel_size(&self) -> f64 {
        match self.measurement {
            MeasurementSpec::NoisyContour {
                pixel_size: Some(p),
                ..
            } => p.0 * self.units.length.metres(),
            _ => 1e-4,
        }
    }
    /// The egg the servo knows: the model's, else the true one.
    pub fn model_egg(&self) -> Result<Egg, sonoservo_geometry::GeometryError> {
        let k = self.units.length.metres();
        match self.model.and_then(|m| m.egg) {
            Some(e) => Egg::new(e.a * k, e.b * k, e.c * k, e.d * k),
            None => self.egg(),
        }
    }

    /// The egg in SI units.
    pub fn egg(&self) -> Result<Egg, sonoservo_geometry::GeometryError> {
        let k = self.units.length.metres();
        Egg::new(
            self.egg.a * k,
            self.egg.b * k,
            self.egg.c * k,
            self.egg.d * k,
        )
    }

    /// The gain.
    pub fn gain(&self) -> Gain {
        match (self.control.gain, self.control.adaptive_gain) {
            (_, Some(a)) => Gain::Adaptive {
                at_zero: a.at_zero.0,
                at_infinity: a.at_infinity.0,
                slope_at_zero: a.slope_at_zero,
            },
            (Some(g), None) => Gain::Constant { lambda: g.0 },
            (None, None) => Gain::Constant { lambda: 0.64 },
        }
    }

    /// The arrival tolerance in SI units (m, rad).
    pub fn arrival(&self) -> (f64, f64) {
        match self.control.arrival {
            Some(a) => (
                a.translation.0 * self.units.length.metres(),
                a.rotation.0 * self.units.angle.radians(),
            ),
            None => (5e-4, 0.5f64.to_radians()),
        }
    }

    /// The velocity limits in SI units.
    pub fn saturation(&self) -> Saturation {
        let mut s = Saturation::PROBE_ON_TISSUE;
        if let Some(OrNone::None) = self.control.limits {
            return Saturation::UNLIMITED;
        }
        if let Some(OrNone::Some(l)) = self.control.limits {
            let (k, a) = (self.units.length.metres(), self.units.angle.radians());
            if let Some(v) = l.linear_component {
                s.max_linear_component = v.0 * k;
            }
            if let Some(v) = l.angular_component {
                s.max_angular_component = v.0 * a;
            }
            if let Some(v) = l.linear_norm {
                s.max_linear_norm = v.0 * k;
            }
            if let Some(v) = l.angular_norm {
                s.max_angular_norm = v.0 * a;
            }
        }
        s
    }

    /// The velocity limits, the acceleration bound and the strategy in
    /// words, for reports: the paper's unlimited setting is named as the
    /// opt-out it is.
    pub fn safety_text(&self) -> String {
        let sat = self.saturation();
        let limits = if sat.is_limited() {
            let mut parts = Vec::new();
            let (cm, deg) = (100.0, 180.0 / std::f64::consts::PI);
            for (name, v, k, unit) in [
                ("|v|", sat.max_linear_norm, cm, "cm/s"),
                ("|ω|", sat.max_angular_norm, deg, "°/s"),
                ("each v component", sat.max_linear_component, cm, "cm/s"),
                ("each ω component", sat.max_angular_component, deg, "°/s"),
            ] {
                if v.is_finite() {
                    parts.push(format!("{name} ≤ {} {unit}", v * k));
                }
            }
            format!("velocity limits {}", parts.join(", "))
        } else {
            "no velocity limits (the paper's setting, an explicit opt-out)".to_string()
        };
        let acceleration = match self.acceleration() {
            Some(a) => format!(
                "acceleration ≤ {} cm/s² and {} °/s²",
                a.max_linear * 100.0,
                a.max_angular.to_degrees()
            ),
            None => "no acceleration bound".to_string(),
        };
        let strategy = match self.strategy() {
            sonoservo_control::Strategy::Direct => "the direct law (the paper's)".to_string(),
            sonoservo_control::Strategy::PlannedPath {
                linear_speed,
                angular_speed,
                ..
            } => format!(
                "a planned path at up to {} cm/s and {} °/s",
                linear_speed * 100.0,
                angular_speed.to_degrees()
            ),
        };
        format!("{limits}; {acceleration}; strategy: {strategy}")
    }

    /// The strategy in SI units, over the scenario's period.
    pub fn strategy(&self) -> sonoservo_control::Strategy {
        match self.control.strategy {
            Some(StrategyName::Direct) => sonoservo_control::Strategy::Direct,
            None | Some(StrategyName::PlannedPath) => {
                let (lin, ang) = match self.control.path_speed {
                    Some(p) => (
                        p.translation.0 * self.units.length.metres(),
                        p.rotation.0 * self.units.angle.radians(),
                    ),
                    None => (0.01, 10f64.to_radians()),
                };
                sonoservo_control::Strategy::PlannedPath {
                    linear_speed: lin,
                    angular_speed: ang,
                    period: self.control.dt.0,
                }
            }
        }
    }

    /// The acceleration bound in SI units, over the scenario's period.
    pub fn acceleration(&self) -> Option<AccelerationLimit> {
        let period = self.control.dt.0;
        match self.control.acceleration {
            None => Some(AccelerationLimit {
                period,
                ..AccelerationLimit::PROBE_ON_TISSUE
            }),
            Some(OrNone::None) => None,
            Some(OrNone::Some(a)) => Some(AccelerationLimit {
                max_linear: a.linear.0 * self.units.length.metres(),
                max_angular: a.angular.0 * self.units.angle.radians(),
                period,
            }),
        }
    }
}
