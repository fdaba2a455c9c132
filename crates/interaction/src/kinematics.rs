//! Eq. 12: how `sMo` changes under the probe's velocity screw.
//!
//! With `v = [v; ω]` the probe's screw in its own frame `Rs`:
//! `d(sRo)/dt = −[ω]×·sRo` and `d(sto)/dt = −v + [sto]×·ω`. Over a finite
//! period `dt` with a constant screw the exact motion is
//! `sMo ← exp(−dt·v)·sMo` (equivalently `bMs ← bMs·exp(dt·v)`).

use nalgebra::{Isometry3, Matrix3, Vector3, Vector6};
use sonoservo_geometry::pose::{se3_exp, skew};

/// The time derivative of `sMo` under the probe screw `v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRate {
    /// `d(sRo)/dt`.
    pub rotation: Matrix3<f64>,
    /// `d(sto)/dt`.
    pub translation: Vector3<f64>,
}

/// Eq. 12 at `sMo` for the probe screw `v` (m/s, rad/s).
///
/// ```
/// use sonoservo_interaction::kinematics::{pose_rate, move_probe};
/// use nalgebra::{Isometry3, Vector6};
/// let s_m_o = Isometry3::translation(0.0, -0.04, 0.0);
/// let v = Vector6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.2);
/// let rate = pose_rate(&s_m_o, &v);
/// let h = 1e-6;
/// let fd = (move_probe(&s_m_o, &v, h).translation.vector - move_probe(&s_m_o, &v, -h).translation.vector) / (2.0 * h);
/// assert!((fd - rate.translation).norm() < 1e-9);
/// ```
pub fn pose_rate(s_m_o: &Isometry3<f64>, v: &Vector6<f64>) -> PoseRate {
    let lin = Vector3::new(v[0], v[1], v[2]);
    let ang = Vector3::new(v[3], v[4], v[5]);
    let r = s_m_o.rotation.to_rotation_matrix().into_inner();
    let t = s_m_o.translation.vector;
    PoseRate {
        rotation: -skew(&ang) * r,
        translation: -lin + skew(&t) * ang,
    }
}

/// `sMo` after the probe held the screw `v` for `dt` seconds: `exp(−dt·v)·sMo`.
pub fn move_probe(s_m_o: &Isometry3<f64>, v: &Vector6<f64>, dt: f64) -> Isometry3<f64> {
    se3_exp(&(v * -dt)) * s_m_o
}
