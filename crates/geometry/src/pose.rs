//! Rotations and rigid motions: roll-pitch-yaw, θu, and the SE(3)
//! exponential and logarithm of a velocity screw.
//!
//! Conventions (SPEC.md): `[roll, pitch, yaw]` means
//! `R = Rz(yaw)·Ry(pitch)·Rx(roll)`; θu is the rotation vector with
//! `θ ∈ [0, π]`; a screw is `ξ = [v; ω]` (translation first), expressed in the
//! moving frame, so that a probe moved with screw `v` for `dt` seconds goes
//! from `bMs` to `bMs·exp(dt·v)`.

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6};

/// Whether every number of a pose (translation and quaternion) is finite.
///
/// ```
/// use nalgebra::Isometry3;
/// assert!(sonoservo_geometry::pose::is_finite(&Isometry3::identity()));
/// assert!(!sonoservo_geometry::pose::is_finite(&Isometry3::translation(f64::NAN, 0.0, 0.0)));
/// ```
pub fn is_finite(m: &Isometry3<f64>) -> bool {
    m.translation
        .vector
        .iter()
        .chain(m.rotation.coords.iter())
        .all(|v| v.is_finite())
}

/// The skew-symmetric matrix `[v]×`, so that `[v]×·w = v × w`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The rotation `Rz(yaw)·Ry(pitch)·Rx(roll)`, angles in radians.
///
/// ```
/// use sonoservo_geometry::pose::{rotation_from_rpy, rpy_from_rotation};
/// use nalgebra::Vector3;
/// let rpy = Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians);
/// let r = rotation_from_rpy(&rpy);
/// assert!((rpy_from_rotation(&r) - rpy).norm() < 1e-12);
/// ```
pub fn rotation_from_rpy(rpy: &Vector3<f64>) -> UnitQuaternion<f64> {
    let half = rpy * 0.5;
    let qx = UnitQuaternion::from_quaternion(Quaternion::new(half.x.cos(), half.x.sin(), 0.0, 0.0));
    let qy = UnitQuaternion::from_quaternion(Quaternion::new(half.y.cos(), 0.0, half.y.sin(), 0.0));
    let qz = UnitQuaternion::from_quaternion(Quaternion::new(half.z.cos(), 0.0, 0.0, half.z.sin()));
    qz * qy * qx
}

/// `[roll, pitch, yaw]` of a rotation, with `pitch ∈ [−π/2, π/2]`.
///
/// At gimbal lock (`|pitch| = π/2`) roll and yaw are not separable; roll is
/// then set to 0 and the whole rotation about the vertical is put in yaw.
pub fn rpy_from_rotation(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let r = q.to_rotation_matrix();
    let m = r.matrix();
    let cos_pitch = m[(2, 1)].hypot(m[(2, 2)]);
    let pitch = (-m[(2, 0)]).atan2(cos_pitch);
    if cos_pitch < 1e-12 {
        // Gimbal lock: R = Rz(yaw ∓ roll)·Ry(±π/2); keep roll = 0.
        let yaw = (-m[(0, 1)]).atan2(m[(1, 1)]);
        return Vector3::new(0.0, pitch, yaw);
    }
    let roll = m[(2, 1)].atan2(m[(2, 2)]);
    let yaw = m[(1, 0)].atan2(m[(0, 0)]);
    Vector3::new(roll, pitch, yaw)
}

/// The rotation vector θu of a rotation, with `θ ∈ [0, π]`.
///
/// Computed from the quaternion, which stays accurate near θ = 0 and θ = π
/// where formulas through the rotation matrix's trace lose digits.
///
/// ```
/// use sonoservo_geometry::pose::{rotation_from_theta_u, theta_u};
/// use nalgebra::Vector3;
/// let tu = Vector3::new(0.0, 0.0, 3.0);
/// assert!((theta_u(&rotation_from_theta_u(&tu)) - tu).norm() < 1e-14);
/// ```
pub fn theta_u(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let mut w = q.w;
    let mut v = q.imag();
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let n = v.norm();
    // θu = v·θ/sin(θ/2) with θ = 2·atan2(n, w); series below n ≈ 1e-4.
    let k = if n < 1e-4 {
        let r = n / w;
        (2.0 / w) * (1.0 - r * r / 3.0)
    } else {
        2.0 * n.atan2(w) / n
    };
    v * k
}

/// The rotation of rotation vector θu (the SO(3) exponential).
pub fn rotation_from_theta_u(theta_u: &Vector3<f64>) -> UnitQuaternion<f64> {
    let theta = theta_u.norm();
    let half = 0.5 * theta;
    // sin(θ/2)/θ, with its series for small θ.
    let s = if theta < 1e-4 {
        0.5 * (1.0 - half * half / 6.0)
    } else {
        half.sin() / theta
    };
    let v = theta_u * s;
    UnitQuaternion::new_normalize(Quaternion::new(half.cos(), v.x, v.y, v.z))
}

/// A pose from a translation and roll-pitch-yaw angles (m, rad).
///
/// ```
/// use sonoservo_geometry::pose::pose_from_rpy;
/// use nalgebra::{Point3, Vector3};
/// let m = pose_from_rpy(&Vector3::new(0.01, 0.0, 0.0), &Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
/// // Rotate x onto y, then translate.
/// assert!((m * Point3::new(1.0, 0.0, 0.0) - Point3::new(0.01, 1.0, 0.0)).norm() < 1e-15);
/// ```
pub fn pose_from_rpy(translation: &Vector3<f64>, rpy: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(*translation), rotation_from_rpy(rpy))
}

/// A pose from a translation and a rotation vector θu (m, rad).
pub fn pose_from_theta_u(translation: &Vector3<f64>, theta_u: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(*translation),
        rotation_from_theta_u(theta_u),
    )
}

/// Coefficients `B = (1 − cos θ)/θ²` and `C = (θ − sin θ)/θ³` of the left
/// Jacobian `V = I + B·[ω]× + C·[ω]×²`, with series near 0.
fn v_coefficients(theta: f64) -> (f64, f64) {
    let t2 = theta * theta;
    if theta < 0.1 {
        let b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0 - t2 * t2 * t2 / 40320.0;
        let c = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2 * t2 * t2 / 362880.0
            + t2 * t2 * t2 * t2 / 39916800.0;
        (b, c)
    } else {
        let s = (0.5 * theta).sin();
        (2.0 * s * s / t2, (theta - theta.sin()) / (t2 * theta))
    }
}

/// The left Jacobian of SO(3) at `φ = θu`: `J = I + B·[φ]× + C·[φ]×²`, so
/// that `R(φ + δ) ≈ exp([J·δ]×)·R(φ)` for small `δ`.
///
/// ```
/// use sonoservo_geometry::pose::{rotation_from_theta_u, so3_left_jacobian};
/// use nalgebra::Vector3;
/// let phi = Vector3::new(0.3, -0.5, 0.8);
/// let delta = Vector3::new(1e-7, 2e-7, -1e-7);
/// let lhs = rotation_from_theta_u(&(phi + delta));
/// let rhs = rotation_from_theta_u(&(so3_left_jacobian(&phi) * delta)) * rotation_from_theta_u(&phi);
/// assert!(lhs.angle_to(&rhs) < 1e-13);
/// ```
pub fn so3_left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (b, c) = v_coefficients(phi.norm());
    let k = skew(phi);
    Matrix3::identity() + k * b + k * k * c
}

/// The SE(3) exponential of a screw `ξ = [v; ω]` (m, rad):
/// `exp(ξ) = (exp([ω]×), V·v)` with `V = I + B·[ω]× + C·[ω]×²`.
///
/// Exact for any screw (a constant screw applied for unit time), not a
/// first-order step.
///
/// ```
/// use sonoservo_geometry::pose::{se3_exp, se3_log};
/// use nalgebra::Vector6;
/// let xi = Vector6::new(0.01, -0.02, 0.005, 0.3, -0.1, 0.2);
/// assert!((se3_log(&se3_exp(&xi)) - xi).norm() < 1e-14);
/// ```
pub fn se3_exp(xi: &Vector6<f64>) -> Isometry3<f64> {
    let v = Vector3::new(xi[0], xi[1], xi[2]);
    let w = Vector3::new(xi[3], xi[4], xi[5]);
    let (b, c) = v_coefficients(w.norm());
    let wx = skew(&w);
    let t = v + wx * v * b + wx * (wx * v) * c;
    Isometry3::from_parts(Translation3::from(t), rotation_from_theta_u(&w))
}

/// The SE(3) logarithm: the screw `ξ = [v; ω]` with `exp(ξ) = M`, `|ω| ≤ π`.
pub fn se3_log(m: &Isometry3<f64>) -> Vector6<f64> {
    let w = theta_u(&m.rotation);
    let theta = w.norm();
    // V⁻¹ = I − ½[ω]× + D·[ω]×², D = (1 − (θ/2)·cot(θ/2))/θ².
    let d = if theta < 0.1 {
        let t2 = theta * theta;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2 * t2 * t2 / 1209600.0
    } else {
        let h = 0.5 * theta;
        (1.0 - h * h.cos() / h.sin()) / (theta * theta)
    };
    let wx = skew(&w);
    let t = m.translation.vector;
    let v = t - wx * t * 0.5 + wx * (wx * t) * d;
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Rotation3;
    use proptest::prelude::*;

    #[test]
    fn rpy_matches_the_product_of_elementary_rotations() {
        let rpy = Vector3::new(0.3, -0.7, 1.9);
        let expected = Rotation3::from_axis_angle(&Vector3::z_axis(), rpy.z)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), rpy.y)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), rpy.x);
        let got = rotation_from_rpy(&rpy).to_rotation_matrix();
        assert_relative_eq!(got.matrix(), expected.matrix(), epsilon = 1e-15);
        // nalgebra's own Euler convention agrees with ours.
        let na = UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z);
        assert!(
            got.matrix()
                .relative_eq(na.to_rotation_matrix().matrix(), 1e-14, 1e-14)
        );
    }

    #[test]
    fn rpy_at_gimbal_lock_reproduces_the_rotation() {
        for pitch in [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2] {
            let q = rotation_from_rpy(&Vector3::new(0.4, pitch, -0.9));
            let back = rotation_from_rpy(&rpy_from_rotation(&q));
            assert!(q.angle_to(&back) < 1e-7);
        }
    }

    #[test]
    fn theta_u_near_zero_and_pi() {
        for theta in [
            0.0,
            1e-12,
            1e-6,
            1e-3,
            1.0,
            3.0,
            std::f64::consts::PI - 1e-9,
        ] {
            let tu = Vector3::new(1.0, -2.0, 0.5).normalize() * theta;
            let q = rotation_from_theta_u(&tu);
            assert_relative_eq!(theta_u(&q), tu, epsilon = 1e-13);
            let na = UnitQuaternion::from_scaled_axis(tu);
            assert!(q.angle_to(&na) < 1e-14);
        }
        let q = rotation_from_theta_u(&Vector3::new(0.0, 0.0, std::f64::consts::PI));
        assert_relative_eq!(theta_u(&q).norm(), std::f64::consts::PI, epsilon = 1e-15);
    }

    #[test]
    fn exp_of_a_pure_translation_and_small_screws() {
        let m = se3_exp(&Vector6::new(1.0, 2.0, 3.0, 0.0, 0.0, 0.0));
        assert_relative_eq!(m.translation.vector, Vector3::new(1.0, 2.0, 3.0));
        // Series branch agrees with the closed form at the threshold.
        for theta in [0.0999999, 0.1000001] {
            let (b, c) = v_coefficients(theta);
            let s = (0.5f64 * theta).sin();
            assert_relative_eq!(b, 2.0 * s * s / (theta * theta), max_relative = 1e-13);
            assert_relative_eq!(
                c,
                (theta - theta.sin()) / theta.powi(3),
                max_relative = 1e-11
            );
        }
    }

    #[test]
    fn exp_matches_integrated_motion() {
        // Integrate dM/dt = M·ξ^ with many small steps; compare with exp(ξ).
        let xi = Vector6::new(0.02, -0.01, 0.03, 0.4, 0.2, -0.3);
        let n = 200_000;
        let h = 1.0 / n as f64;
        let mut m = Isometry3::identity();
        let w = Vector3::new(xi[3], xi[4], xi[5]);
        let v = Vector3::new(xi[0], xi[1], xi[2]);
        for _ in 0..n {
            let step = Isometry3::from_parts(
                Translation3::from(v * h),
                UnitQuaternion::from_scaled_axis(w * h),
            );
            m *= step;
        }
        let e = se3_exp(&xi);
        assert!((e.translation.vector - m.translation.vector).norm() < 1e-6);
        assert!(e.rotation.angle_to(&m.rotation) < 1e-9);
    }

    fn screw() -> impl Strategy<Value = Vector6<f64>> {
        (
            proptest::array::uniform3(-0.5f64..0.5),
            proptest::array::uniform3(-1.0f64..1.0),
            prop_oneof![Just(1e-9), Just(1e-4), Just(0.05), Just(1.0), 0.0f64..3.1],
        )
            .prop_map(|(v, w, theta)| {
                let w = Vector3::from(w);
                let w = if w.norm() < 1e-6 {
                    Vector3::x()
                } else {
                    w.normalize()
                } * theta;
                Vector6::new(v[0], v[1], v[2], w.x, w.y, w.z)
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 512,
            rng_seed: proptest::test_runner::RngSeed::Fixed(7),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]
        #[test]
        fn log_of_exp_is_identity(xi in screw()) {
            let back = se3_log(&se3_exp(&xi));
            prop_assert!((back - xi).norm() <= 1e-12 * (1.0 + xi.norm()), "{xi} -> {back}");
        }

        #[test]
        fn exp_of_log_is_identity(xi in screw()) {
            let m = se3_exp(&xi);
            let back = se3_exp(&se3_log(&m));
            prop_assert!((back.translation.vector - m.translation.vector).norm() < 1e-13);
            prop_assert!(back.rotation.angle_to(&m.rotation) < 1e-13);
        }

        #[test]
        fn rpy_round_trip(r in -3.1f64..3.1, p in -1.5f64..1.5, y in -3.1f64..3.1) {
            let rpy = Vector3::new(r, p, y);
            prop_assert!((rpy_from_rotation(&rotation_from_rpy(&rpy)) - rpy).norm() < 1e-10);
        }
    }
}
