//! The servo's safety: the section guard, the watchdog, and why a command
//! is zero.

use nalgebra::{Isometry3, Vector6};
use serde::{Deserialize, Serialize};
use sonoservo_geometry::Egg;

use super::StepOutput;
use crate::ControlError;

/// Keeps the image plane in the object: before a twist is returned, the
/// probe's pose one period later is predicted with the estimated `bMo`, and
/// while the plane would cut the egg less deeply than `min_depth` (or
/// miss it) the twist is halved, at most `halvings` times. Off by default
/// (the paper has no such guard); measured in `docs/robustness.md`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectionGuard {
    /// The control period the twist is applied for, s.
    pub period: f64,
    /// The shallowest section accepted ([`sonoservo_geometry::Section::depth`]:
    /// 1 through the widest section's centre, 0 tangent). A step from a
    /// shallower section must not make it shallower still.
    pub min_depth: f64,
    /// The most halvings of the twist.
    pub halvings: u32,
}

impl SectionGuard {
    /// The twist `v` at the robot pose `sMb` with the estimate `bMo`,
    /// halved until the plane one period later keeps its depth; and the
    /// factor applied.
    pub fn apply(
        &self,
        egg: &Egg,
        s_m_b: &Isometry3<f64>,
        b_m_o: &Isometry3<f64>,
        v: Vector6<f64>,
    ) -> (Vector6<f64>, f64) {
        let depth = |s_m_o: &Isometry3<f64>| {
            sonoservo_geometry::Section::new(egg, s_m_o).map_or(0.0, |s| s.depth())
        };
        let floor = self.min_depth.min(depth(&(s_m_b * b_m_o)));
        let (mut v, mut f) = (v, 1.0);
        for _ in 0..self.halvings {
            // bMs' = bMs·exp(v·dt), so sMb' = exp(−v·dt)·sMb.
            let next = sonoservo_geometry::pose::se3_exp(&(-v * self.period)) * s_m_b * b_m_o;
            if depth(&next) >= floor {
                break;
            }
            v *= 0.5;
            f *= 0.5;
        }
        (v, f)
    }
}

/// The divergence watchdog of [`Servo::command`](super::Servo::command).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Watchdog {
    /// Stop when `‖e‖` has grown for this many consecutive steps (0: off).
    ///
    /// Default 0 (off). Measured on the 200-start sweep: with 25 steps
    /// (1 s at 25 fps) it stops 31 of the 160 runs of the on-line ESM servo
    /// that would have arrived. While the estimate of `bMo` is wrong, `e`
    /// (computed with `C = L*⁺` at the estimate) can grow for a while on the
    /// way to the goal. Use it when `bMo` is known, or with a larger count.
    pub growth_steps: usize,
    /// Stop when the law asks for more than this multiple of a velocity
    /// limit (before saturation): a law that far outside its envelope is
    /// diverging, not accelerating. It acts whenever a limit is set, as it
    /// is by default ([`Saturation::PROBE_ON_TISSUE`](crate::Saturation::PROBE_ON_TISSUE)).
    ///
    /// Default 50. Against the default limits the paper's task 2 asks for
    /// 10.4× in its first step (the initial estimate of `bMo` is 0.9 cm and
    /// 39° off) and task 1's classical law for 18.3×, and both then
    /// converge; runs that diverge ask for hundreds.
    pub max_overshoot: f64,
    /// On a failed step (no features in the image or where the model
    /// predicts them, a singular law, a failed estimate, …) command zero
    /// and hold, for up to this many consecutive frames, before stopping
    /// (0: stop at once).
    /// The estimator still takes the held frames, so a prediction that
    /// failed at a wrong estimate recovers when the estimate does; a path
    /// is planned again from where the probe holds.
    ///
    /// During the exploration and on a planned path the servo does not
    /// hold still but follows the planned motion without the image
    /// ([`StopReason::Coasting`]).
    ///
    /// Default 25 (1 s at 25 fps). Measured on 200 random views
    /// (`docs/robustness.md` §6), the recommended on-line configuration:
    /// with 0, 186 of 190 runs arrive (one stops at step 9, at an estimate
    /// 33° off where the predicted section has `a30 ≈ 0`); with 25, 189.
    pub hold_frames: usize,
}

impl Default for Watchdog {
    fn default() -> Self {
        Self {
            growth_steps: 0,
            max_overshoot: 50.0,
            hold_frames: 25,
        }
    }
}

/// Why [`Servo::command`](super::Servo::command) commanded zero velocity.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum StopReason {
    /// The step failed (lost or degenerate features, singular law, …).
    Error(ControlError),
    /// `‖e‖` grew for this many consecutive steps.
    Diverging {
        /// Consecutive steps of growth.
        steps: usize,
    },
    /// The law asked for this multiple of a velocity limit.
    VelocityPeak {
        /// Requested over allowed.
        factor: f64,
    },
    /// The servo had stopped before; [`Servo::reset`](super::Servo::reset) re-arms it.
    Stopped,
    /// The step failed and the servo holds still for this frame, the
    /// `frames`-th in a row ([`Watchdog::hold_frames`]); it is not stopped.
    Holding {
        /// Why the step failed.
        error: ControlError,
        /// Consecutive frames held, this one included.
        frames: usize,
    },
    /// The step failed during the exploration or on a planned path: for
    /// this frame the servo follows the exploration's or the path's pose
    /// without the image (the twist is not zero), the `frames`-th in a row
    /// ([`Watchdog::hold_frames`]); it is not stopped. A motion that
    /// crosses `a30 ≈ 0`, where the features do not exist, is crossed so.
    Coasting {
        /// Why the step failed.
        error: ControlError,
        /// Consecutive frames held, this one included.
        frames: usize,
    },
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::Error(e) => write!(f, "{e}"),
            StopReason::Diverging { steps } => {
                write!(f, "diverging: |e| grew for {steps} consecutive steps")
            }
            StopReason::VelocityPeak { factor } => {
                write!(
                    f,
                    "velocity peak: the law asked for {factor:.1}x a velocity limit"
                )
            }
            StopReason::Stopped => write!(f, "stopped earlier (reset to re-arm)"),
            StopReason::Holding { error, frames } => {
                write!(f, "holding still ({frames} frames in a row): {error}")
            }
            StopReason::Coasting { error, frames } => {
                write!(
                    f,
                    "following the planned motion without the image ({frames} frames in a row): {error}"
                )
            }
        }
    }
}

/// What to command for the next period: the twist, always within the
/// limits, and zero whenever the servo stops.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// The twist to send to the robot.
    pub twist: Vector6<f64>,
    /// The step's details, when it ran.
    pub output: Option<StepOutput>,
    /// Why the twist is not the law's: [`StopReason::Holding`] (zero) and
    /// [`StopReason::Coasting`] (the planned motion's) for this frame only,
    /// any other reason (zero) until [`Servo::reset`](super::Servo::reset).
    pub stop: Option<StopReason>,
}
