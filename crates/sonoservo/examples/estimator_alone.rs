//! The pose estimator alone: `bMo` from features measured at known robot
//! poses, batch and on line, with its quality report.
//!
//! `cargo run -p sonoservo --example estimator_alone`

use nalgebra::Vector3;
use sonoservo::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let deg = |r: f64, p: f64, y: f64| Vector3::new(r, p, y).map(f64::to_radians);
    let egg = Egg::paper();
    let o_m_b = pose_from_rpy(
        &Vector3::new(-0.01, -0.01, -0.01),
        &deg(-10.0, -10.0, -10.0),
    );
    let view = |s_m_o: nalgebra::Isometry3<f64>| -> Result<View, Box<dyn std::error::Error>> {
        Ok(View {
            s_m_b: s_m_o * o_m_b,
            features: features(Section::new(&egg, &s_m_o)?.cubic())?,
        })
    };
    let a = pose_from_rpy(&Vector3::new(-0.01, -0.04, 0.003), &deg(-20.0, 30.0, -40.0));
    let b = pose_from_rpy(&Vector3::new(0.016, -0.005, -0.004), &deg(10.0, 20.0, 15.0)) * a;
    let guess =
        pose_from_rpy(&Vector3::new(-0.005, -0.005, -0.005), &deg(5.0, 10.0, 20.0)).inverse();

    // Batch: two views, up to 100 iterations.
    let mut opts = EstimatorOptions::default();
    opts.lm.max_iterations = 100;
    let est = estimate_pose(&egg, &[view(a)?, view(b)?], &guess, &opts)?;
    println!(
        "batch: {:?} after {} iterations, residual {:.1e}, {:?}, cond(JᵀJ) ≈ {:.1e}",
        est.termination, est.iterations, est.residual_norm, est.posedness, est.normal_condition
    );
    let err = (est.b_m_o.translation.vector - o_m_b.inverse().translation.vector).norm();
    println!(
        "        translation error {err:.1e} m; σ(bto_x) ≈ {:.1e} m",
        est.covariance.map_or(f64::NAN, |c| c[(0, 0)].sqrt())
    );

    // One view only: the report says it cannot be trusted.
    let single = estimate_pose(&egg, &[view(a)?], &guess, &opts)?;
    println!(
        "one view: {:?} (residual {:.1e})",
        single.posedness, single.residual_norm
    );
    assert_eq!(single.posedness, Posedness::SingleView);

    // On line: the paper's mode, 10 iterations per image, window of 2, while
    // the probe moves from view b to view a in 40 images.
    let path = se3_log(&(a * b.inverse()));
    let mut online = OnlineEstimator::new(egg, &guess, EstimatorOptions::default())?;
    for k in 0..=40 {
        let v = view(se3_exp(&(path * (k as f64 / 40.0))) * b)?;
        let r = online.update(&v.s_m_b, &v.features)?;
        if k % 10 == 0 {
            println!(
                "on line, image {k}: {} iterations, residual {:.1e}, {:?}",
                r.iterations, r.residual_norm, r.posedness
            );
        }
    }
    let err = (online.estimate().translation.vector - o_m_b.inverse().translation.vector).norm();
    println!("on line: translation error {err:.1e} m after 41 images");
    assert!(err < 1e-9);
    Ok(())
}
