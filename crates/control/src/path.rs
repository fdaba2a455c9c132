//! The planned path: instead of regulating `s − s*` from a start far from
//! the goal, the servo tracks the features the model predicts along a
//! planned probe path to the desired pose, `s*(t)` (Mezouar & Chaumette,
//! path planning for robust image-based control, IEEE T-RA 18(4), 2002).
//!
//! The path is the SE(3) geodesic from the pose of the first step, `bMs₀`,
//! to the desired robot pose `bMs*`: `bMs(t) = bMs₀·exp(τ(t)·ξ)` with
//! `ξ = log(bMs₀⁻¹·bMs*)` and the quintic time law
//! `τ(u) = 10u³ − 15u⁴ + 6u⁵`, `u = t/T` (zero speed and acceleration at
//! both ends). `T` is the shortest duration whose peak path speed
//! (`1.875·|ξ|/T`) stays within the stated speeds. The law's target at
//! step k is the path pose's features and `L*(t)` there; the path's own
//! twist is fed forward. Once `t ≥ T` the target is `s*` itself and the law
//! is the chosen one, unchanged.

use nalgebra::{Isometry3, Vector6};
use serde::{Deserialize, Serialize};
use sonoservo_geometry::pose::{se3_exp, se3_log};

use crate::ControlError;

/// How the servo reaches the desired view.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Strategy {
    /// The paper's: the image-based law regulates `s − s*` from the first
    /// step.
    Direct,
    /// Track `s*(t)` along the planned geodesic path (module doc).
    PlannedPath {
        /// The path's peak translational speed, m/s.
        linear_speed: f64,
        /// The path's peak rotational speed, rad/s.
        angular_speed: f64,
        /// The control period, s (the path's clock advances by one period
        /// per step).
        period: f64,
    },
}

impl Strategy {
    /// The recommended planned path: peaks of 1 cm/s and 10°/s (half of
    /// `Saturation::PROBE_ON_TISSUE`, so feedback keeps room within the
    /// limits), 25 frames a second.
    pub const PLANNED_PATH: Self = Self::PlannedPath {
        linear_speed: 0.01,
        angular_speed: 10.0 * std::f64::consts::PI / 180.0,
        period: 0.04,
    };

    /// Checks the speeds and the period: finite and positive.
    pub fn validate(&self) -> Result<(), ControlError> {
        if let Strategy::PlannedPath {
            linear_speed,
            angular_speed,
            period,
        } = *self
        {
            for (name, v) in [
                ("path linear_speed", linear_speed),
                ("path angular_speed", angular_speed),
                ("path period", period),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(ControlError::InvalidOption {
                        name,
                        value: v,
                        reason: "must be finite and positive",
                    });
                }
            }
        }
        Ok(())
    }
}

/// A planned path in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Path {
    start: Isometry3<f64>,
    xi: Vector6<f64>,
    duration: f64,
    period: f64,
    step: usize,
}

/// Where the path is at one step: the pose to track and its twist there.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PathPoint {
    /// `bMs(t)`.
    pub(crate) b_m_s: Isometry3<f64>,
    /// The path's twist in the probe frame at the current pose, m/s, rad/s.
    pub(crate) feedforward: Vector6<f64>,
}

impl Path {
    /// The path from `start` to `goal` for the strategy (None for `Direct`).
    pub(crate) fn plan(
        strategy: &Strategy,
        start: &Isometry3<f64>,
        goal: &Isometry3<f64>,
    ) -> Option<Self> {
        let Strategy::PlannedPath {
            linear_speed,
            angular_speed,
            period,
        } = *strategy
        else {
            return None;
        };
        let xi = se3_log(&(start.inverse() * goal));
        let lin = xi.fixed_rows::<3>(0).norm() / linear_speed;
        let ang = xi.fixed_rows::<3>(3).norm() / angular_speed;
        Some(Self {
            start: *start,
            xi,
            duration: (1.875 * lin.max(ang)).max(period),
            period,
            step: 0,
        })
    }

    /// The path's point for this step, the clock advanced; None once the
    /// path has ended. `b_m_s` is the probe's pose now (for the
    /// feedforward's frame).
    pub(crate) fn next(&mut self, b_m_s: &Isometry3<f64>) -> Option<PathPoint> {
        let t = self.step as f64 * self.period;
        if t >= self.duration {
            return None;
        }
        self.step += 1;
        let u = t / self.duration;
        let tau = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        let rate = 30.0 * u * u * (1.0 - u) * (1.0 - u) / self.duration;
        let target = self.start * se3_exp(&(self.xi * tau));
        // The path's body twist ξ·τ' is in the path pose's frame; moved to
        // the probe's frame by the adjoint of sMs(t).
        let body = self.xi * rate;
        let rel = b_m_s.inverse() * target;
        let (r, p) = (rel.rotation, rel.translation.vector);
        let w = r * body.fixed_rows::<3>(3).into_owned();
        let v = r * body.fixed_rows::<3>(0).into_owned() + p.cross(&w);
        Some(PathPoint {
            b_m_s: target,
            feedforward: Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sonoservo_geometry::pose::pose_from_rpy;

    #[test]
    fn the_path_ends_at_the_goal_within_its_speeds() {
        let start = pose_from_rpy(
            &nalgebra::Vector3::new(0.01, -0.02, 0.005),
            &nalgebra::Vector3::new(0.1, -0.2, 0.3),
        );
        let goal = pose_from_rpy(
            &nalgebra::Vector3::new(-0.01, 0.0, 0.01),
            &nalgebra::Vector3::new(-0.2, 0.1, 0.0),
        );
        let mut p = Path::plan(&Strategy::PLANNED_PATH, &start, &goal).unwrap_or_else(|| {
            panic!("a planned path");
        });
        let (mut last, mut n) = (start, 0);
        let mut pose = start;
        while let Some(pt) = p.next(&pose) {
            let f = pt.feedforward;
            assert!(f.fixed_rows::<3>(0).norm() <= 0.01 * (1.0 + 1e-9), "{f}");
            assert!(f.fixed_rows::<3>(3).norm() <= 10f64.to_radians() * (1.0 + 1e-9));
            // Following the feedforward from the path's own pose stays on it.
            pose = pt.b_m_s * se3_exp(&(f * 0.04));
            last = pt.b_m_s;
            n += 1;
        }
        assert!(n > 10);
        let d = last.inverse() * goal;
        assert!(d.translation.vector.norm() < 1e-5 && d.rotation.angle() < 1e-4);
        assert!(Path::plan(&Strategy::Direct, &start, &goal).is_none());
    }
}
