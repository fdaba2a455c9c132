//! What a scenario file says, in its own units.

use std::num::NonZeroUsize;

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};
use sonoservo_control::InteractionChoice;
use sonoservo_geometry::pose::pose_from_rpy;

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
    /// `m` (SI) in the units `u`: the inverse of [`PoseSpec::to_isometry`].
    pub fn from_isometry(m: &Isometry3<f64>, u: &Units) -> Self {
        let t = m.translation.vector / u.length.metres();
        let r = sonoservo_geometry::pose::rpy_from_rotation(&m.rotation) / u.angle.radians();
        Self {
            translation: [t.x, t.y, t.z],
            rpy: [r.x, r.y, r.z],
        }
    }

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

impl EggSpec {
    /// `egg` (SI) in the units `u`.
    pub fn from_egg(egg: &sonoservo_geometry::Egg, u: &Units) -> Self {
        let k = u.length.metres();
        Self {
            a: egg.a() / k,
            b: egg.b() / k,
            c: egg.c() / k,
            d: egg.d() / k,
        }
    }
}

/// What the servo knows of the object when it is not the truth (a
/// registered model, a prior from another modality): the egg it servos
/// with and the object pose `oMb` it takes as known (or as the initial
/// estimate, when `bMo` is estimated and no other is given). The desired
/// features are then the model's at the desired probe pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// The servo's egg (default: the true one).
    #[serde(default)]
    pub egg: Option<EggSpec>,
    /// The servo's `oMb` (default: the true one).
    #[serde(default)]
    pub object: Option<PoseSpec>,
}

/// How `bMo` is obtained. Every key is optional; what a key left out means
/// is the recommended configuration (`Scenario`'s accessors say which).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimationSpec {
    /// Estimate `bMo` on line (eq. 14–18); if false it is known exactly.
    /// Absent: on line exactly when an initial estimate is given.
    #[serde(default)]
    pub online: Option<bool>,
    /// The initial estimate of `oMb` (required when `online`).
    #[serde(default)]
    pub initial: Option<PoseSpec>,
    /// Images in the estimation window. Absent: 10 with contour residuals,
    /// 2 (the paper's) with feature residuals.
    #[serde(default)]
    pub window: Option<NonZeroUsize>,
    /// Levenberg–Marquardt iterations per control step.
    #[serde(default = "ten")]
    pub max_iterations: NonZeroUsize,
    /// What the estimator fits: `features` (the paper, eq. 17) or `contour`
    /// (the contour points' distances to the egg; needs `noisy_contour` or
    /// `bmode`). Absent: contour when the measurement gives points and
    /// `bMo` is estimated, features otherwise.
    #[serde(default)]
    pub residuals: Option<sonoservo_control::Residuals>,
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
    /// window instead of the latest images; `"none"`: the latest images.
    /// Absent: 0.5 mm or 0.5° apart with contour residuals (views spread along
    /// the path observe `bMo` better), the latest images otherwise.
    #[serde(default)]
    pub keyframes: Option<OrNone<ArrivalSpec>>,
    /// Huber's threshold on the contour residuals, file length unit
    /// (absent: plain least squares).
    #[serde(default)]
    pub huber: Option<Positive>,
    /// Restart the contour estimator from other orientations every second
    /// (`sonoservo_estimation::MultiStart`). Absent: on with contour
    /// residuals (it acts once the window holds 5 views).
    #[serde(default)]
    pub multi_start: Option<bool>,
    /// Average the images of a probe at rest into the contour estimator's
    /// newest view (`sonoservo_estimation::KeyframeAverage`). Absent: on with
    /// contour residuals.
    #[serde(default)]
    pub keyframe_average: Option<bool>,
    /// Solve the contour estimator's newest views only and its older ones
    /// as one quadratic (`sonoservo_estimation::Linearised`, its defaults).
    /// Absent: on with contour residuals and an exploration (a window of
    /// hundreds of views), else off.
    #[serde(default)]
    pub linearised: Option<bool>,
}

impl Default for EstimationSpec {
    fn default() -> Self {
        Self {
            online: None,
            initial: None,
            window: None,
            max_iterations: ten(),
            residuals: None,
            damping: None,
            damping_update: Default::default(),
            keyframes: None,
            huber: None,
            multi_start: None,
            keyframe_average: None,
            linearised: None,
        }
    }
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

/// The controller. Every key is optional; what a key left out means is the
/// recommended configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpec {
    /// The law (default `esm`, eq. 21).
    #[serde(default = "esm")]
    pub law: Law,
    /// Constant gain λ, 1/s (or use `adaptive_gain`; neither: 0.64).
    #[serde(default)]
    pub gain: Option<Positive>,
    /// ViSP's adaptive gain instead of a constant one.
    #[serde(default)]
    pub adaptive_gain: Option<AdaptiveGainSpec>,
    /// Control period, s (default 0.04: 25 frames a second).
    #[serde(default = "period")]
    pub dt: Positive,
    /// Most steps of the law (default 1000), after the exploration's when
    /// the servo explores first: a run takes at most [`super::Scenario::steps`].
    #[serde(default = "thousand")]
    pub max_iterations: NonZeroUsize,
    /// Stop when `‖e‖` (SI feature units) falls below this (default 1e-11).
    #[serde(default = "tiny")]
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
    /// from the estimated `bMo`. Absent: predicted with contour residuals,
    /// measured otherwise.
    #[serde(default)]
    pub task_features: Option<sonoservo_control::TaskFeatures>,
    /// The divergence watchdog (default: a law asking for 50× a velocity
    /// limit stops the servo; the growth test is off, see
    /// `sonoservo_control::Watchdog`).
    #[serde(default)]
    pub watchdog: Option<sonoservo_control::Watchdog>,
    /// Halve twists that would take the image plane out of the egg within
    /// one period; `"none"`: no guard (the paper). The period is `dt`.
    /// Absent: `{ min_depth = 0.05 }` when `bMo` is estimated, none when it
    /// is known.
    #[serde(default)]
    pub section_guard: Option<OrNone<SectionGuardSpec>>,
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
    /// A motion out of the image plane and back before the law takes over
    /// (`sonoservo_control::Exploration`): the elevation translation's and
    /// the tilts' amplitudes in the file's length and angle units, the
    /// duration in seconds. Absent: `Exploration::IMAGES` (8 mm, 8°, 16 s)
    /// on B-mode frames with the contour estimator, none otherwise;
    /// `"none"`: none.
    #[serde(default)]
    pub exploration: Option<OrNone<ExplorationSpec>>,
}

/// `control.exploration`: its amplitudes and duration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExplorationSpec {
    /// The elevation translation's amplitude, file length unit.
    pub translation: Positive,
    /// The tilts' amplitude, file angle unit.
    pub rotation: Positive,
    /// Its duration, s.
    pub duration: Positive,
}

impl Default for ControlSpec {
    fn default() -> Self {
        Self {
            law: esm(),
            gain: None,
            adaptive_gain: None,
            dt: period(),
            max_iterations: thousand(),
            convergence: tiny(),
            limits: None,
            acceleration: None,
            task_features: None,
            watchdog: None,
            section_guard: None,
            strategy: None,
            path_speed: None,
            arrival: None,
            exploration: None,
        }
    }
}

fn esm() -> Law {
    Law::Esm
}
fn period() -> Positive {
    Positive(0.04)
}
fn thousand() -> NonZeroUsize {
    NonZeroUsize::new(1000).unwrap_or(NonZeroUsize::MIN)
}
fn tiny() -> Positive {
    Positive(1e-11)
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

pub use crate::measure::Noise;

/// How features are measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MeasurementSpec {
    /// Exact features from the geometry.
    Exact,
    /// Contour points found by rays from the previous centroid, perturbed
    /// by noise, then a Gradient-one fit (the paper's task 3).
    NoisyContour {
        /// Rays per image (default 20, the paper's).
        #[serde(default = "default_rays")]
        rays: NonZeroUsize,
        /// Noise amplitude, pixels.
        noise_px: f64,
        /// Pixel size, in the file's length unit (default: 0.01 cm, the
        /// paper's).
        #[serde(default)]
        pixel_size: Option<Positive>,
        /// Noise distribution (default uniform, the paper's).
        #[serde(default = "uniform")]
        distribution: Noise,
        /// Seed of the noise (default 1).
        #[serde(default = "one")]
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
        /// Seed of the scatterer phantom (default 1).
        #[serde(default = "one")]
        seed: u64,
        /// Speckle (default true); false renders the expected envelope, the
        /// same blur without speckle noise (`BModeOptions::speckle`).
        #[serde(default = "yes")]
        speckle: bool,
        /// A curvilinear array (60 mm radius, 60° sector, as the paper's
        /// probe) instead of the linear one (default false).
        #[serde(default)]
        convex: bool,
        /// The display gain's change from the top to the bottom of the
        /// frame, dB (`BModeOptions::depth_gain_db`; default 0).
        #[serde(default)]
        depth_gain_db: f64,
        /// The point-spread function's σ, in the file's length unit
        /// (default `BModeOptions`': 0.15 mm axial, 0.4 mm lateral).
        #[serde(default)]
        psf: Option<PsfSpec>,
        /// The scattering amplitude inside the egg relative to outside,
        /// in (0, 1] (`BModeOptions::inside_echogenicity`; default 0.3).
        #[serde(default)]
        inside_echogenicity: Option<Positive>,
        /// Scatterers at random points, one per cube of this edge, in the
        /// file's length unit (`BModeOptions::scatterers`): speckle that
        /// stays correlated over the slice's thickness, as a scanner's.
        /// Default none, the lattice.
        #[serde(default)]
        point_scatterers: Option<Positive>,
    },
}

/// `measurement.psf`: the σ of the synthesiser's point-spread function.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PsfSpec {
    /// Along the beam (the pulse envelope).
    pub axial: Positive,
    /// Across the beam (at the face, with `lateral_growth`).
    pub lateral: Positive,
    /// The lateral σ's growth with depth, σ per unit depth (no unit):
    /// `BModeOptions::lateral_sigma_growth`. Default 0, one width.
    #[serde(default)]
    pub lateral_growth: f64,
}

fn uniform() -> Noise {
    Noise::Uniform
}

fn one() -> u64 {
    1
}

fn yes() -> bool {
    true
}

fn default_rays() -> NonZeroUsize {
    NonZeroUsize::new(20).unwrap_or(NonZeroUsize::MIN)
}
