//! Every Jacobian of the interaction layer against central finite
//! differences of the exact geometry, the probe moved by the SE(3) exponential.

use nalgebra::{Isometry3, SMatrix, Vector6};
use proptest::prelude::*;
use sonoservo_features::{Features, features};
use sonoservo_geometry::{Cubic, Egg, N_COEFFS, section_coefficients};
use sonoservo_interaction::{
    Interaction, kinematics::move_probe, parameter_jacobian, params_from_pose, pose_from_params,
};
use sonoservo_tests::{egg_and_cutting_pose, pose};

const H: f64 = 1e-6;

fn unit(k: usize) -> Vector6<f64> {
    let mut v = Vector6::zeros();
    v[k] = 1.0;
    v
}

fn s_at(egg: &Egg, m: &Isometry3<f64>) -> Features {
    features(&section_coefficients(egg, m).unwrap()).unwrap()
}

fn a_at(egg: &Egg, m: &Isometry3<f64>) -> Cubic {
    section_coefficients(egg, m).unwrap()
}

/// Largest column-wise error relative to the column's norm.
fn worst_column_error<const R: usize>(
    analytic: &SMatrix<f64, R, 6>,
    fd: &SMatrix<f64, R, 6>,
) -> f64 {
    (0..6)
        .map(|c| {
            let norm = analytic.column(c).norm().max(fd.column(c).norm());
            if norm == 0.0 {
                0.0
            } else {
                (analytic.column(c) - fd.column(c)).norm() / norm
            }
        })
        .fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(sonoservo_tests::config(512))]

    /// L_s against (s(exp(−hv)·sMo) − s(exp(hv)·sMo))/2h, column by column.
    #[test]
    fn interaction_matrix_matches_finite_differences((egg, m) in egg_and_cutting_pose()) {
        let i = Interaction::new(&egg, &m).unwrap();
        let fd = SMatrix::<f64, 9, 6>::from_columns(&std::array::from_fn::<_, 6, _>(|k| {
            let plus = s_at(&egg, &move_probe(&m, &unit(k), H));
            let minus = s_at(&egg, &move_probe(&m, &unit(k), -H));
            (plus - minus) / (2.0 * H)
        }));
        let err = worst_column_error(&i.matrix, &fd);
        prop_assert!(err <= 1e-6, "relative column error {err:e}");
    }

    /// The raw coefficients' rate matrix, the same way.
    #[test]
    fn raw_matrix_matches_finite_differences((egg, m) in egg_and_cutting_pose()) {
        let i = Interaction::new(&egg, &m).unwrap();
        let fd = SMatrix::<f64, N_COEFFS, 6>::from_columns(&std::array::from_fn::<_, 6, _>(|k| {
            let plus = a_at(&egg, &move_probe(&m, &unit(k), H));
            let minus = a_at(&egg, &move_probe(&m, &unit(k), -H));
            SMatrix::<f64, N_COEFFS, 1>::from_fn(|r, _| (plus.coeffs[r] - minus.coeffs[r]) / (2.0 * H))
        }));
        let err = worst_column_error(&i.raw, &fd);
        prop_assert!(err <= 1e-6, "relative column error {err:e}");
    }

    /// ∂s/∂x for x = [bto, θu(bRo)], at a random robot pose sMb.
    #[test]
    fn parameter_jacobian_matches_finite_differences((egg, m) in egg_and_cutting_pose(), s_m_b in pose()) {
        let b_m_o = s_m_b.inverse() * m;
        let x = params_from_pose(&b_m_o);
        // θu is a chart: keep away from its edge at θ = π.
        prop_assume!(x.fixed_rows::<3>(3).norm() < 3.0);
        let opts = Default::default();
        let (i, j) = parameter_jacobian(&egg, &s_m_b, &x, &opts).unwrap();
        prop_assert!((i.features - s_at(&egg, &m)).norm() <= 1e-9 * i.features.norm());
        let fd = SMatrix::<f64, 9, 6>::from_columns(&std::array::from_fn::<_, 6, _>(|k| {
            let plus = s_at(&egg, &(s_m_b * pose_from_params(&(x + unit(k) * H))));
            let minus = s_at(&egg, &(s_m_b * pose_from_params(&(x - unit(k) * H))));
            (plus - minus) / (2.0 * H)
        }));
        let err = worst_column_error(&j, &fd);
        prop_assert!(err <= 1e-6, "relative column error {err:e}");
    }
}
