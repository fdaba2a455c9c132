//! The Levenberg–Marquardt solver alone, on a user's problem: fit a circle
//! (centre and radius) to noisy points. Fixed sizes, so nothing is
//! allocated; the Jacobian is checked against central differences first.
//!
//! `cargo run -p sonoservo --example lm_alone`

use nalgebra::{Const, OMatrix, OVector, Vector3};
use sonoservo::estimation::{
    LeastSquaresProblem, LmOptions, Undefined, check_jacobian_fd, minimize,
};

/// Residuals `‖p_i − c‖ − r` for 12 points.
struct Circle {
    points: [[f64; 2]; 12],
}

impl LeastSquaresProblem for Circle {
    type N = Const<3>;
    type M = Const<12>;
    fn dims(&self) -> (Const<3>, Const<12>) {
        (Const, Const)
    }
    fn residuals(
        &mut self,
        x: &Vector3<f64>,
        r: &mut OVector<f64, Const<12>>,
    ) -> Result<(), Undefined> {
        for (i, p) in self.points.iter().enumerate() {
            r[i] = (p[0] - x[0]).hypot(p[1] - x[1]) - x[2];
        }
        Ok(())
    }
    fn jacobian(
        &mut self,
        x: &Vector3<f64>,
        j: &mut OMatrix<f64, Const<12>, Const<3>>,
    ) -> Result<(), Undefined> {
        for (i, p) in self.points.iter().enumerate() {
            let d = (p[0] - x[0]).hypot(p[1] - x[1]);
            if d == 0.0 {
                return Err(Undefined); // the centre on a point: no gradient
            }
            j[(i, 0)] = -(p[0] - x[0]) / d;
            j[(i, 1)] = -(p[1] - x[1]) / d;
            j[(i, 2)] = -1.0;
        }
        Ok(())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let noise = [
        0.01, -0.02, 0.015, 0.0, -0.01, 0.02, -0.015, 0.005, 0.01, -0.005, 0.0, 0.02,
    ];
    let points = std::array::from_fn(|i| {
        let t = std::f64::consts::TAU * i as f64 / 12.0;
        let r = 2.0 + noise[i];
        [1.0 + r * t.cos(), -0.5 + r * t.sin()]
    });
    let mut problem = Circle { points };
    let x0 = Vector3::new(0.0, 0.0, 1.0);
    let check = check_jacobian_fd(&mut problem, &x0, 1e-6)?;
    println!(
        "Jacobian check: worst column error {:.1e}",
        check.max_column_error
    );
    assert!(check.max_column_error < 1e-6);
    let report = minimize(&mut problem, x0, &LmOptions::default())?;
    println!(
        "centre ({:.4}, {:.4}), radius {:.4}: {:?} after {} iterations, cost {:.3e}",
        report.x[0], report.x[1], report.x[2], report.termination, report.iterations, report.cost
    );
    assert!(report.termination.converged());
    assert!((report.x - Vector3::new(1.0, -0.5, 2.0)).norm() < 0.02);
    Ok(())
}
