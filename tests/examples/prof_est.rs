//! A profiling driver for the cold pose estimation (10 iterations).
use nalgebra::{Dyn, U6, Vector3};
use sonoservo_estimation::{EstimatorOptions, View, Workspace, estimate_pose_in};
use sonoservo_features::features;
use sonoservo_geometry::{Egg, pose::pose_from_rpy, section_coefficients};
fn deg(r: f64, p: f64, y: f64) -> Vector3<f64> {
    Vector3::new(r, p, y).map(f64::to_radians)
}
fn main() {
    let egg = Egg::paper();
    let o_m_b = pose_from_rpy(
        &Vector3::new(-0.01, -0.01, -0.01),
        &deg(-10.0, -10.0, -10.0),
    );
    let desired = pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &deg(-20.0, 30.0, -40.0),
    );
    let d2 = pose_from_rpy(&Vector3::new(0.016, -0.005, -0.004), &deg(10.0, 20.0, 15.0));
    let view = |s_m_o: nalgebra::Isometry3<f64>| View {
        s_m_b: s_m_o * o_m_b,
        features: features(&section_coefficients(&egg, &s_m_o).unwrap()).unwrap(),
    };
    let step = pose_from_rpy(&Vector3::new(0.0004, -0.0001, 0.0), &deg(0.3, 0.5, 0.2));
    let views = [view(d2 * desired), view(step * d2 * desired)];
    let start =
        pose_from_rpy(&Vector3::new(-0.005, -0.005, -0.005), &deg(5.0, 10.0, 20.0)).inverse();
    // `prof_est normal`: the normal-equations solver.
    let mut opts = EstimatorOptions::default();
    if std::env::args().nth(1).as_deref() == Some("normal") {
        opts.lm.solver = sonoservo_estimation::LinearSolver::NormalEquations;
    }
    let mut ws = Workspace::new(U6, Dyn(18));
    let mut acc = 0.0;
    for _ in 0..40000 {
        acc += estimate_pose_in(&egg, &views, &start, &opts, &mut ws)
            .unwrap()
            .residual_norm;
    }
    println!("{acc}");
}
