//! An exploration before the servo: a short motion out of the image plane
//! that shows the on-line estimator views of other speckle.
//!
//! On B-mode frames the speckle is fixed in the tissue, so every frame of
//! one pose repeats one contour error, and views a fraction of the
//! elevation beam apart repeat much of it. The loop's end is the estimate's
//! error, and the views a path to the goal gives are too few and too alike
//! to average it (`docs/bmode.md`, "The basin on images"). Identification
//! by a motion that excites what is to be estimated is the robot
//! engineer's usual answer: here the probe translates along its elevation
//! axis and tilts about its lateral and beam axes, each by a smooth profile
//! that starts and ends at rest at the start pose, and the servo plans its
//! path from where the exploration ends. The exploration's views are then
//! pinned in the estimator's window (`OnlineContourEstimator::pin_views`):
//! the images of a probe at rest at the goal would otherwise push them out
//! one by one, and the estimate, and the probe with it, would drift back
//! to the bias of the path's views.

use nalgebra::{Isometry3, Vector6};
use serde::{Deserialize, Serialize};
use sonoservo_estimation::{KeyframeSpacing, keyframes_kept};
use sonoservo_geometry::pose::{se3_exp, se3_log};

use crate::ControlError;

/// The exploration's size and duration ([`crate::ServoOptions::exploration`]).
///
/// The pose's exponential coordinates in the start's frame follow
/// `p_k(t) = sin(kωt) − sin(2kωt)/2` with `ω = 2π/T` (`k` = 1 for the
/// elevation translation, 2 and 3 for the tilts about the lateral and the
/// beam axis): zero velocity at both ends, back at the start pose at `T`,
/// and a peak of about 1.3 times the amplitude. The twists
/// stay within [`crate::Saturation::PROBE_ON_TISSUE`] and
/// [`crate::AccelerationLimit::PROBE_ON_TISSUE`] for [`Exploration::IMAGES`]
/// (peaks 6.3 mm/s and 18.8°/s in norm, changes of 3.6 mm/s² and 32°/s²), and the servo applies its
/// limits and section guard to them as to any twist.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Exploration {
    /// The elevation translation's amplitude, m.
    pub translation: f64,
    /// The tilts' amplitude, rad.
    pub rotation: f64,
    /// How long it lasts, s.
    pub duration: f64,
    /// The control period the twists are held for, s.
    pub period: f64,
}

impl Exploration {
    /// For B-mode frames: 8 mm and 8° over 16 s at 25 frames a second,
    /// about ten elevation beam widths (the synthesiser's σ is 0.8 mm),
    /// measured on the image sweep (`docs/bmode.md`: half this size over
    /// half the time leaves the steady end short of the goal on the convex
    /// probe). Twice the size over twice the time keeps the peak speeds and
    /// halves the accelerations.
    pub const IMAGES: Self = Self {
        translation: 8e-3,
        rotation: 8.0 * std::f64::consts::PI / 180.0,
        duration: 16.0,
        period: 0.04,
    };

    /// Checks that the amplitudes are finite and non-negative and the
    /// duration and period positive and finite.
    pub fn validate(&self) -> Result<(), ControlError> {
        for (name, v, positive) in [
            ("exploration.translation", self.translation, false),
            ("exploration.rotation", self.rotation, false),
            ("exploration.duration", self.duration, true),
            ("exploration.period", self.period, true),
        ] {
            let ok = v.is_finite() && if positive { v > 0.0 } else { v >= 0.0 };
            if !ok {
                return Err(ControlError::InvalidOption {
                    name,
                    value: v,
                    reason: if positive {
                        "must be positive and finite"
                    } else {
                        "must be non-negative and finite"
                    },
                });
            }
        }
        Ok(())
    }

    /// The control steps it takes.
    pub fn steps(&self) -> usize {
        (self.duration / self.period).round() as usize
    }

    /// The probe's pose at step `k` in the start's frame: the profiles are
    /// its exponential coordinates, so the last step's pose is the start
    /// itself.
    fn pose(&self, k: usize) -> Isometry3<f64> {
        if k >= self.steps() {
            return Isometry3::identity();
        }
        let w = std::f64::consts::TAU / self.duration;
        let t = k as f64 * self.period;
        let p = |n: f64| (n * w * t).sin() - (2.0 * n * w * t).sin() / 2.0;
        se3_exp(&Vector6::new(
            0.0,
            0.0,
            self.translation * p(1.0),
            self.rotation * p(2.0),
            self.rotation * p(3.0),
            0.0,
        ))
    }

    /// The twist (probe frame, m/s and rad/s) of step `k`: held for one
    /// period it takes the probe from the profiles' pose at step `k` to
    /// the one at `k + 1`, so the steps compose back to the start pose
    /// (to rounding) rather than drift by the bracket of the tilts and
    /// the translation; zero from [`Exploration::steps`] on.
    pub fn twist(&self, k: usize) -> Vector6<f64> {
        if k >= self.steps() {
            return Vector6::zeros();
        }
        se3_log(&(self.pose(k).inverse() * self.pose(k + 1))) / self.period
    }

    /// The views its images leave in an on-line estimator's window with
    /// keyframes `spacing` (with none, every image): the images of steps
    /// 0 to [`Exploration::steps`], the last at the end pose before the
    /// servo pins them, counted by the window's own rule
    /// ([`keyframes_kept`]). A window that is to keep them all needs this
    /// many slots besides the path's.
    pub fn views(&self, spacing: Option<&KeyframeSpacing>) -> usize {
        // The spacing is the probe's own motion, so the count is the same
        // from any start pose.
        let mut b_m_s = Isometry3::identity();
        let poses = (0..=self.steps()).map(|step| {
            let s_m_b = b_m_s.inverse();
            b_m_s *= se3_exp(&(self.twist(step) * self.period));
            s_m_b
        });
        keyframes_kept(spacing, poses)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{AccelerationLimit, Saturation};

    #[test]
    fn it_returns_to_the_start_at_rest_within_the_limits() {
        let x = Exploration::IMAGES;
        let n = x.steps();
        assert_eq!(n, 400);
        let mut pose = Isometry3::identity();
        let mut prev = Vector6::zeros();
        let (mut lin, mut ang, mut dv, mut dw) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let (mut z, mut zmax) = (0.0f64, 0.0f64);
        for k in 0..=n {
            let v = x.twist(k);
            pose *= se3_exp(&(v * x.period));
            z += v[2] * x.period;
            zmax = zmax.max(z.abs());
            lin = lin.max(v.fixed_rows::<3>(0).norm());
            ang = ang.max(v.fixed_rows::<3>(3).norm());
            dv = dv.max((v - prev).fixed_rows::<3>(0).norm() / x.period);
            dw = dw.max((v - prev).fixed_rows::<3>(3).norm() / x.period);
            prev = v;
        }
        // Back at the start pose, to rounding.
        let back = se3_log(&pose);
        assert!(back.norm() < 1e-12, "{back:?}");
        assert_eq!(x.twist(n), Vector6::zeros());
        let (s, a) = (
            Saturation::PROBE_ON_TISSUE,
            AccelerationLimit::PROBE_ON_TISSUE,
        );
        assert!(
            lin < s.max_linear_norm && ang < s.max_angular_norm,
            "{lin} {ang}"
        );
        assert!(dv < a.max_linear && dw < a.max_angular, "{dv} {dw}");
        // A peak of about 1.3 amplitudes: the excursion is the size asked.
        assert!((zmax / x.translation - 1.299).abs() < 0.01, "{zmax}");
    }

    #[test]
    fn bad_sizes_are_refused() {
        let x = Exploration::IMAGES;
        assert!(x.validate().is_ok());
        for bad in [
            Exploration {
                translation: -1e-3,
                ..x
            },
            Exploration {
                rotation: f64::NAN,
                ..x
            },
            Exploration { duration: 0.0, ..x },
            Exploration {
                period: f64::INFINITY,
                ..x
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
