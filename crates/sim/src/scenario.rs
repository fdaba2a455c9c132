//! Scenario files: TOML, with the units stated in the file.

use std::num::NonZeroUsize;
use std::path::Path;

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};
use sonoservo_control::{AccelerationLimit, Gain, InteractionChoice, Saturation};
use sonoservo_geometry::{Egg, pose::pose_from_rpy};

use crate::SimError;

/// A finite, strictly positive number; rejected at parse time (with the
/// file's line) otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Positive(pub f64);

impl<'de> Deserialize<'de> for Positive {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f64::deserialize(d)?;
        if v.is_finite() && v > 0.0 {
            Ok(Self(v))
        } else {
            Err(serde::de::Error::custom(format!(
                "{v} must be a finite number greater than 0"
            )))
        }
    }
}

/// A table of settings, or the word `"none"` to switch them off
/// (`limits = "none"`: the paper's unlimited servo).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OrNone<T> {
    /// `"none"`.
    None,
    /// The settings.
    Some(T),
}

impl<T: Serialize> Serialize for OrNone<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            OrNone::None => s.serialize_str("none"),
            OrNone::Some(t) => t.serialize(s),
        }
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for OrNone<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for V<T> {
            type Value = OrNone<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a table or \"none\"")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
                if v == "none" {
                    Ok(OrNone::None)
                } else {
                    Err(E::custom(format!(
                        "expected a table or \"none\", found \"{v}\""
                    )))
                }
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                m: A,
            ) -> Result<Self::Value, A::Error> {
                T::deserialize(serde::de::value::MapAccessDeserializer::new(m)).map(OrNone::Some)
            }
        }
        d.deserialize_any(V(std::marker::PhantomData))
    }
}

/// Length unit of a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LengthUnit {
    /// Centimetres (the paper's).
    Cm,
    /// Millimetres.
    Mm,
    /// Metres.
    M,
}

impl LengthUnit {
    /// Metres per unit.
    pub fn metres(self) -> f64 {
        match self {
            Self::Cm => 0.01,
            Self::Mm => 0.001,
            Self::M => 1.0,
        }
    }
}

/// Angle unit of a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleUnit {
    /// Degrees (the paper's).
    Deg,
    /// Radians.
    Rad,
}

impl AngleUnit {
    /// Radians per unit.
    pub fn radians(self) -> f64 {
        match self {
            Self::Deg => std::f64::consts::PI / 180.0,
            Self::Rad => 1.0,
        }
    }
}

/// The units every length and angle of the file is in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Units {
    /// Lengths (egg, translations, pixel size).
    pub length: LengthUnit,
    /// Angles (roll-pitch-yaw).
    pub angle: AngleUnit,
}

/// A pose as a translation and roll-pitch-yaw `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Translation, in the file's length unit.
    pub translation: [f64; 3],
    /// Roll, pitch, yaw, in the file's angle unit.
    pub rpy: [f64; 3],
}

impl PoseSpec {
    /// The pose in SI units.
    pub fn to_isometry(&self, u: &Units) -> Isometry3<f64> {
        pose_from_rpy(
            &(Vector3::from(self.translation) * u.length.metres()),
            &(Vector3::from(self.rpy) * u.angle.radians()),
        )
    }
}

/// The egg's parameters in the file's length unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EggSpec {
    /// Half-length along the axis.
    pub a: f64,
    /// Half-width along oy.
    pub b: f64,
    /// Half-width along oz.
    pub c: f64,
    /// Asymmetry.
    pub d: f64,
}

/// How `bMo` is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimationSpec {
    /// Estimate `bMo` on line (eq. 14–18); if false it is known exactly.
    pub online: bool,
    /// The initial estimate of `oMb` (required when `online`).
    #[serde(default)]
    pub initial: Option<PoseSpec>,
    /// Images in the estimation window.
    #[serde(default = "two")]
    pub window: NonZeroUsize,
    /// Levenberg–Marquardt iterations per control step.
    #[serde(default = "ten")]
    pub max_iterations: NonZeroUsize,
    /// What the estimator fits: `features` (the paper, eq. 17) or `contour`
    /// (the contour points' distances to the egg; needs `noisy_contour`).
    #[serde(default)]
    pub residuals: sonoservo_control::Residuals,
    /// The solver's damping: `identity` (Nielsen, the paper) or `marquardt`
    /// (scaled). Default: identity for features, marquardt for contour
    /// residuals, whose Jacobian columns (m/m against m/rad) differ by ~50×:
    /// unscaled, 10 iterations do not even halve the first residual.
    #[serde(default)]
    pub damping: Option<sonoservo_estimation::Damping>,
    /// How the damping changes: `nielsen` (the paper's rule, the default) or
    /// `trust_region` (Moré's, as MINPACK: fewer steps on badly scaled
    /// problems, more linear solves per step).
    #[serde(default)]
    pub damping_update: sonoservo_estimation::DampingUpdate,
    /// Keep keyframes this far apart (file units: length and angle) in the
    /// window instead of the latest images (absent: the latest images).
    #[serde(default)]
    pub keyframes: Option<ArrivalSpec>,
    /// Huber's threshold on the contour residuals, file length unit
    /// (absent: plain least squares).
    #[serde(default)]
    pub huber: Option<Positive>,
}

fn two() -> NonZeroUsize {
    NonZeroUsize::MIN.saturating_add(1)
}
fn ten() -> NonZeroUsize {
    NonZeroUsize::MIN.saturating_add(9)
}

/// The control law as named in files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// Eq. 20: `L̂` at the current pose.
    Classical,
    /// Eq. 21: the mean of `L̂` and `L*`.
    Esm,
    /// `L*` only.
    Desired,
}

impl Law {
    /// The interaction choice of the law.
    pub fn choice(self) -> InteractionChoice {
        match self {
            Law::Classical => InteractionChoice::Current,
            Law::Esm => InteractionChoice::Mean,
            Law::Desired => InteractionChoice::Desired,
        }
    }
}

/// The controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpec {
    /// The law.
    pub law: Law,
    /// Constant gain λ, 1/s (or use `adaptive_gain`).
    #[serde(default)]
    pub gain: Option<Positive>,
    /// ViSP's adaptive gain instead of a constant one.
    #[serde(default)]
    pub adaptive_gain: Option<AdaptiveGainSpec>,
    /// Control period, s.
    pub dt: Positive,
    /// Most control steps.
    pub max_iterations: NonZeroUsize,
    /// Stop when `‖e‖` (SI feature units) falls below this.
    pub convergence: Positive,
    /// Velocity limits, in the file's length unit per second and angle unit
    /// per second. Absent: the recommended 2 cm/s and 20°/s in norm
    /// (`Saturation::PROBE_ON_TISSUE`); a table overrides the limits it
    /// names; `"none"`: no limits (the paper's setting).
    #[serde(default)]
    pub limits: Option<OrNone<LimitsSpec>>,
    /// The bound on the twist's change, in the file's length and angle
    /// units per second squared. Absent: the recommended 10 cm/s² and
    /// 100°/s² (`AccelerationLimit::PROBE_ON_TISSUE`); `"none"`: unbounded
    /// (the paper's setting).
    #[serde(default)]
    pub acceleration: Option<OrNone<AccelerationSpec>>,
    /// Features in the task function: `measured` (the paper) or `predicted`
    /// from the estimated `bMo`.
    #[serde(default)]
    pub task_features: sonoservo_control::TaskFeatures,
    /// The divergence watchdog (default: a law asking for 50× a velocity
    /// limit stops the servo; the growth test is off, see
    /// `sonoservo_control::Watchdog`).
    #[serde(default)]
    pub watchdog: Option<sonoservo_control::Watchdog>,
    /// Halve twists that would take the image plane out of the egg within
    /// one period (absent: no guard, the paper). The period is `dt`.
    #[serde(default)]
    pub section_guard: Option<SectionGuardSpec>,
    /// How the desired view is reached: `"planned_path"` (track the
    /// features predicted along the geodesic to the desired pose;
    /// `sonoservo_control::path`) or `"direct"` (the paper's law from the
    /// first step). Absent: the planned path, the recommended strategy.
    #[serde(default)]
    pub strategy: Option<StrategyName>,
    /// The planned path's peak speeds, in the file's length and angle units
    /// per second (default 1 cm/s and 10°/s).
    #[serde(default)]
    pub path_speed: Option<ArrivalSpec>,
    /// How close to the desired probe pose counts as arrived, in the file's
    /// units (default 0.05 cm and 0.5°): a run whose `e` vanishes farther
    /// away is a false convergence, not a success.
    #[serde(default)]
    pub arrival: Option<ArrivalSpec>,
}

/// The strategies as named in files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StrategyName {
    /// The paper's law toward `s*` from the first step.
    Direct,
    /// The planned path of features.
    PlannedPath,
}

/// A distance between two probe poses, in translation and rotation: the
/// arrival tolerance, or the spacing of keyframes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArrivalSpec {
    /// Translation, file length unit.
    pub translation: Positive,
    /// Rotation, file angle unit.
    pub rotation: Positive,
}

/// The section guard's parameters (`sonoservo_control::SectionGuard`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectionGuardSpec {
    /// The shallowest section depth accepted (0 tangent … 1 through the
    /// widest section's centre).
    pub min_depth: Positive,
    /// The most halvings of a twist (default 6).
    #[serde(default = "six")]
    pub halvings: u32,
}

fn six() -> u32 {
    6
}

/// The adaptive gain's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveGainSpec {
    /// λ at zero error, 1/s.
    pub at_zero: Positive,
    /// λ for large errors, 1/s.
    pub at_infinity: Positive,
    /// Slope at zero error.
    pub slope_at_zero: f64,
}

/// Velocity limits in file units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsSpec {
    /// Largest translational component.
    pub linear_component: Option<Positive>,
    /// Largest rotational component.
    pub angular_component: Option<Positive>,
    /// Largest translational norm.
    pub linear_norm: Option<Positive>,
    /// Largest rotational norm.
    pub angular_norm: Option<Positive>,
}

/// The acceleration bound in file units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelerationSpec {
    /// Largest ‖dv/dt‖, file length unit per s².
    pub linear: Positive,
    /// Largest ‖dω/dt‖, file angle unit per s².
    pub angular: Positive,
}

/// Noise distribution of the contour points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    /// Uniform in `[−k, k]` pixels per coordinate.
    Uniform,
    /// Gaussian with standard deviation `k` pixels per coordinate.
    Gaussian,
}

/// How features are measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MeasurementSpec {
    /// Exact features from the geometry.
    Exact,
    /// Contour points found by rays from the previous centroid, perturbed
    /// by noise, then a Gradient-one fit (the paper's task 3).
    NoisyContour {
        /// Rays per image.
        rays: NonZeroUsize,
        /// Noise amplitude, pixels.
        noise_px: f64,
        /// Pixel size, in the file's length unit.
        pixel_size: Positive,
        /// Noise distribution.
        distribution: Noise,
        /// Seed of the noise.
        seed: u64,
    },
    /// Synthesised B-mode frames (`crate::bmode`, default options: the
    /// paper's 576 × 768 capture over 8 × 8 cm), contour points extracted
    /// from each (section V.B, tracked, refined), then a Gradient-one fit
    /// for the features.
    Bmode {
        /// Rays per image (default 20).
        #[serde(default = "default_rays")]
        rays: NonZeroUsize,
        /// Seed of the scatterer phantom.
        seed: u64,
        /// Speckle (default true); false renders the expected envelope, the
        /// same blur without speckle noise (`BModeOptions::speckle`).
        #[serde(default = "yes")]
        speckle: bool,
        /// A curvilinear array (60 mm radius, 60° sector, as the paper's
        /// probe) instead of the linear one (default false).
        #[serde(default)]
        convex: bool,
    },
}

fn yes() -> bool {
    true
}

fn default_rays() -> NonZeroUsize {
    NonZeroUsize::new(20).unwrap_or(NonZeroUsize::MIN)
}

/// A scenario file's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (file names of the outputs).
    pub name: String,
    /// Title for reports.
    pub title: String,
    /// The units of every length and angle below.
    pub units: Units,
    /// The object.
    pub egg: EggSpec,
    /// `sMo*`, the desired view.
    pub desired: PoseSpec,
    /// `oMb`, the robot base in the object frame (the truth).
    pub object: PoseSpec,
    /// `D`, the desired probe pose in the initial probe frame:
    /// `bMs* = bMs₀·D`.
    pub displacement: PoseSpec,
    /// How `bMo` is known or estimated.
    pub estimation: EstimationSpec,
    /// The controller.
    pub control: ControlSpec,
    /// How features are measured.
    pub measurement: MeasurementSpec,
}

impl Scenario {
    /// Parses TOML text; `origin` names it in errors.
    pub fn from_toml(origin: &str, text: &str) -> Result<Self, SimError> {
        let s: Scenario = toml::from_str(text).map_err(|e| SimError::Scenario {
            file: origin.to_string(),
            message: one_line(&e, text),
        })?;
        s.validate(origin)?;
        Ok(s)
    }

    /// Reads a scenario file.
    pub fn load(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml(&path.display().to_string(), &text)
    }

    fn validate(&self, origin: &str) -> Result<(), SimError> {
        let fail = |field: &str, message: String| SimError::Scenario {
            file: origin.to_string(),
            message: format!("field {field}: {message}"),
        };
        self.egg().map_err(|e| fail("egg", e.to_string()))?;
        if self.estimation.online && self.estimation.initial.is_none() {
            return Err(fail(
                "estimation.initial",
                "required when estimation.online = true".into(),
            ));
        }
        match (self.control.gain, self.control.adaptive_gain) {
            (Some(_), Some(_)) => {
                return Err(fail(
                    "control.gain",
                    "give gain or adaptive_gain, not both".into(),
                ));
            }
            (None, None) => {
                return Err(fail(
                    "control.gain",
                    "a gain (or adaptive_gain) is required".into(),
                ));
            }
            _ => {}
        }
        self.gain()
            .validate()
            .map_err(|e| fail("control.adaptive_gain", e.to_string()))?;
        if self.estimation.residuals == sonoservo_control::Residuals::Contour
            && matches!(self.measurement, MeasurementSpec::Exact)
        {
            return Err(fail(
                "estimation.residuals",
                "contour residuals need measurement.kind = \"noisy_contour\" (noise_px may be 0) or \"bmode\""
                    .into(),
            ));
        }
        if let MeasurementSpec::Bmode { rays, .. } = self.measurement
            && !(sonoservo_features::MIN_FIT_POINTS..=crate::measure::MAX_RAYS)
                .contains(&rays.get())
        {
            return Err(fail(
                "measurement.rays",
                format!(
                    "{} rays: {} to {} are supported",
                    rays,
                    sonoservo_features::MIN_FIT_POINTS,
                    crate::measure::MAX_RAYS
                ),
            ));
        }
        if let MeasurementSpec::NoisyContour { rays, noise_px, .. } = self.measurement {
            if rays.get() < sonoservo_features::MIN_FIT_POINTS {
                return Err(fail(
                    "measurement.rays",
                    format!(
                        "at least {} rays are needed",
                        sonoservo_features::MIN_FIT_POINTS
                    ),
                ));
            }
            if !(noise_px.is_finite() && noise_px >= 0.0) {
                return Err(fail(
                    "measurement.noise_px",
                    format!("{noise_px} must be finite and ≥ 0"),
                ));
            }
        }
        for (name, p) in [
            ("desired", &self.desired),
            ("object", &self.object),
            ("displacement", &self.displacement),
        ] {
            if p.translation
                .iter()
                .chain(p.rpy.iter())
                .any(|v| !v.is_finite())
            {
                return Err(fail(name, "must be finite".into()));
            }
        }
        Ok(())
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
            (None, None) => Gain::Constant { lambda: f64::NAN },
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
}

impl Scenario {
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

/// A TOML error as one line: `line L, column C: message (at `the line`)`.
fn one_line(e: &toml::de::Error, text: &str) -> String {
    let message = e.message().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let start = span.start.min(text.len());
            let before = &text[..start];
            let line = before.matches('\n').count() + 1;
            let col = start - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            let src = text.lines().nth(line - 1).unwrap_or("").trim();
            format!("line {line}, column {col}: {message} (at `{src}`)")
        }
        None => message,
    }
}

/// The paper's scenarios (SPEC.md), as shipped in `scenarios/`.
pub fn builtin() -> Vec<(&'static str, &'static str)> {
    vec![
        (
            "task1-classical.toml",
            include_str!("../scenarios/task1-classical.toml"),
        ),
        (
            "task1-esm.toml",
            include_str!("../scenarios/task1-esm.toml"),
        ),
        (
            "task2-esm-estimation.toml",
            include_str!("../scenarios/task2-esm-estimation.toml"),
        ),
        (
            "task3-noise.toml",
            include_str!("../scenarios/task3-noise.toml"),
        ),
        (
            "task3-robust.toml",
            include_str!("../scenarios/task3-robust.toml"),
        ),
        (
            "task2-bmode.toml",
            include_str!("../scenarios/task2-bmode.toml"),
        ),
        (
            "task2-bmode-convex.toml",
            include_str!("../scenarios/task2-bmode-convex.toml"),
        ),
    ]
}
