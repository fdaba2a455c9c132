//! Scenario files: TOML, with the units stated in the file.
//!
//! - [`spec`]'s types are what a file says, in its own units;
//! - [`Scenario`]'s accessors (`resolve.rs`) turn them into SI values and
//!   fill in the recommended configuration for every key a file leaves out.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::SimError;

mod ranges;
mod resolve;
pub mod spec;

pub use ranges::MAX_STEPS;

pub use resolve::Resolved;
pub use spec::*;

/// A scenario file's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (file names of the outputs).
    pub name: String,
    /// Title for reports (default: the name).
    #[serde(default)]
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
    /// How `bMo` is known or estimated (default: known, unless an initial
    /// estimate is given).
    #[serde(default)]
    pub estimation: EstimationSpec,
    /// The controller (default: the recommended one).
    #[serde(default)]
    pub control: ControlSpec,
    /// How features are measured.
    pub measurement: MeasurementSpec,
    /// What the servo knows of the object, when not the truth (default:
    /// the truth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<ModelSpec>,
}

impl Scenario {
    /// The built-in scenario `file` (a name of [`builtin`], such as
    /// `"task2-bmode.toml"`), parsed; an error for an unknown name.
    pub fn builtin(file: &str) -> Result<Self, SimError> {
        let (name, text) = builtin()
            .into_iter()
            .find(|(n, _)| *n == file)
            .ok_or_else(|| SimError::Invalid(format!("no built-in scenario {file}")))?;
        Self::from_toml(name, text)
    }

    /// Parses TOML text; `origin` names it in errors.
    pub fn from_toml(origin: &str, text: &str) -> Result<Self, SimError> {
        let mut s: Scenario = toml::from_str(text).map_err(|e| SimError::Scenario {
            file: origin.to_string(),
            message: one_line(&e, text),
        })?;
        if s.title.is_empty() {
            s.title = s.name.clone();
        }
        s.validate(origin)?;
        s.check_ranges()
            .map_err(|(key, message)| SimError::Scenario {
                file: origin.to_string(),
                message: match ranges::line_of(text, key) {
                    Some(line) => format!("line {line}: {key}: {message}"),
                    None => format!("{key}: {message}"),
                },
            })?;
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
        if self.online() && self.estimation.initial.is_none() {
            return Err(fail(
                "estimation.initial",
                "required when estimation.online = true".into(),
            ));
        }
        if self.control.gain.is_some() && self.control.adaptive_gain.is_some() {
            return Err(fail(
                "control.gain",
                "give gain or adaptive_gain, not both".into(),
            ));
        }
        self.gain()
            .validate()
            .map_err(|e| fail("control.adaptive_gain", e.to_string()))?;
        if self.estimation.residuals == Some(sonoservo_control::Residuals::Contour)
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
}

/// A TOML error as one line: `line L, column C: message (at `the line`)`.
pub(crate) fn one_line(e: &toml::de::Error, text: &str) -> String {
    let message = compact_numbers(&e.message().replace('\n', " "));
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

/// `message` with every number of more than 16 characters written short
/// (the TOML parser spells `1e308` out in 309 digits).
fn compact_numbers(message: &str) -> String {
    let mut out = String::new();
    let mut token = String::new();
    let flush = |token: &mut String, out: &mut String| {
        match token.parse::<f64>() {
            Ok(v) if token.len() > 16 => out.push_str(&sonoservo_geometry::Compact(v).to_string()),
            _ => out.push_str(token),
        }
        token.clear();
    };
    for ch in message.chars() {
        if ch.is_ascii_digit() || (ch == '.' && !token.is_empty()) {
            token.push(ch);
        } else {
            flush(&mut token, &mut out);
            out.push(ch);
        }
    }
    flush(&mut token, &mut out);
    out
}

/// The paper's scenarios (SPEC.md), as shipped in `scenarios/`.
pub fn builtin() -> Vec<(&'static str, &'static str)> {
    vec![
        (
            "task1-classical.toml",
            include_str!("../../scenarios/task1-classical.toml"),
        ),
        (
            "task1-esm.toml",
            include_str!("../../scenarios/task1-esm.toml"),
        ),
        (
            "task2-esm-estimation.toml",
            include_str!("../../scenarios/task2-esm-estimation.toml"),
        ),
        (
            "task3-noise.toml",
            include_str!("../../scenarios/task3-noise.toml"),
        ),
        (
            "task3-robust.toml",
            include_str!("../../scenarios/task3-robust.toml"),
        ),
        (
            "task2-bmode.toml",
            include_str!("../../scenarios/task2-bmode.toml"),
        ),
        (
            "task2-bmode-convex.toml",
            include_str!("../../scenarios/task2-bmode-convex.toml"),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_scenarios_parse_by_name_and_unknown_names_are_errors() {
        for (name, _) in builtin() {
            let s = Scenario::builtin(name).unwrap();
            assert!(!s.name.is_empty(), "{name}");
        }
        let err = Scenario::builtin("task9.toml").unwrap_err().to_string();
        assert!(err.contains("task9.toml"), "{err}");
    }
}
