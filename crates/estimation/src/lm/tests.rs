//! The solver on small problems with known minima.

use super::*;
use nalgebra::{DMatrix, DVector, Dyn};

#[test]
fn normal_equations_6_is_bit_identical() {
    let mut rng = crate::test_rng::Lcg::new(11);
    let mut next = || {
        let seed = rng.next_u64();
        let u = (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        // Signed zeros and a wide range of magnitudes, as well as
        // plain values, so that any change of order shows.
        match seed >> 60 {
            0 => 0.0,
            1 => -0.0,
            2 => u * 1e-9,
            3 => u * 1e9,
            _ => u,
        }
    };
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for m in [1, 2, 3, 4, 5, 6, 7, 8, 9, 17, 18, 19, 20, 36, 54, 101] {
        for _ in 0..20 {
            let j = DMatrix::from_fn(m, 6, |_, _| next());
            let r = DVector::from_fn(m, |_, _| next());
            let mut a = Workspace::new(nalgebra::U6, Dyn(m));
            a.j.copy_from(&j);
            a.r.copy_from(&r);
            normal_equations(&mut a);
            let mut b = Workspace::new(Dyn(6), Dyn(m));
            b.j.copy_from(&j);
            b.r.copy_from(&r);
            normal_equations_by_columns(&mut b);
            assert_eq!(
                bits(a.ata.as_slice()),
                bits(b.ata.as_slice()),
                "JᵀJ, m = {m}"
            );
            assert_eq!(bits(a.g.as_slice()), bits(b.g.as_slice()), "Jᵀr, m = {m}");
            assert_eq!(
                bits(a.cn.as_slice()),
                bits(b.cn.as_slice()),
                "norms, m = {m}"
            );
            // And the same as the textbook sums, to rounding.
            let jtj = j.transpose() * &j;
            let scale = jtj.amax().max(f64::MIN_POSITIVE);
            assert!(
                (jtj - DMatrix::from_column_slice(6, 6, a.ata.as_slice())).amax() <= 1e-12 * scale
            );
        }
    }
}

#[test]
fn householder_factor_reproduces_the_normal_equations() {
    let (m, n) = (11, 4);
    let mut rng = crate::test_rng::Lcg::new(3);
    let mut next = || rng.uniform() - 0.5;
    let j = DMatrix::from_fn(m, n, |_, _| next());
    let r = DVector::from_fn(m, |_, _| next());
    let mut ws = Workspace::new(Dyn(n), Dyn(m));
    ws.j.copy_from(&j);
    ws.r.copy_from(&r);
    factor(&mut ws);
    let jtj = j.transpose() * &j;
    let rtr = ws.rf.transpose() * &ws.rf;
    assert!((&jtj - rtr).norm() < 1e-12, "RᵀR ≠ JᵀJ");
    let jtr = j.transpose() * &r;
    assert!((jtr - &ws.g).norm() < 1e-12, "g ≠ Jᵀr");
    // Upper triangular.
    for a in 0..n {
        for b in 0..a {
            assert_eq!(ws.rf[(a, b)], 0.0);
        }
    }
    // The normal equations' report factor: Cholesky of the same JᵀJ.
    ws.j.copy_from(&j);
    normal_equations(&mut ws);
    assert!(gram_factor(&mut ws));
    let chol = ws.rf.transpose() * &ws.rf;
    assert!((&jtj - chol).norm() < 1e-12, "RᵀR ≠ JᵀJ (Cholesky)");
    for a in 0..n {
        assert!(ws.rf[(a, a)] > 0.0);
        for b in 0..a {
            assert_eq!(ws.rf[(a, b)], 0.0);
        }
    }
    // A rank-deficient JᵀJ is refused (the QR is used instead).
    ws.ata.fill(1.0);
    assert!(!gram_factor(&mut ws));
}

#[test]
fn linear_least_squares_matches_the_svd() {
    use nalgebra::{Dyn, U6};
    // A tall, well-conditioned system with a non-zero residual.
    let m = 40;
    let a = OMatrix::<f64, Dyn, U6>::from_fn(m, |r, c| {
        ((r * 7 + c * 13) % 11) as f64 - 5.0 + 0.1 * (r as f64).sin()
    });
    let b = OVector::<f64, Dyn>::from_fn(m, |r, _| (r as f64 * 0.37).cos());
    let mut ws = Workspace::new(U6, Dyn(m));
    let x = *solve_linear_in(&a, &b, &mut ws).unwrap();
    let svd = a.clone().svd(true, true);
    let reference = svd.solve(&b, 1e-12).unwrap();
    assert!(
        (x - reference).norm() < 1e-12 * reference.norm(),
        "{x} vs {reference}"
    );
    // Rank-deficient: two equal columns.
    let mut bad = a.clone();
    let c0 = bad.column(0).into_owned();
    bad.set_column(1, &c0);
    assert!(matches!(
        solve_linear_in(&bad, &b, &mut ws),
        Err(EstimationError::SingularSystem)
    ));
    let short = OVector::<f64, Dyn>::zeros(m - 1);
    assert!(solve_linear_in(&a, &short, &mut ws).is_err());
    let mut nan = a.clone();
    nan[(3, 2)] = f64::NAN;
    assert!(solve_linear_in(&nan, &b, &mut ws).is_err());
}
