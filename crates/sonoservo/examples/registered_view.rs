//! Reaching a registered view: the desired view is known only by the
//! contour extracted from an image recorded on an earlier date (here a CSV
//! of contour points, in metres); s* comes from fitting it; then the servo
//! brings the probe back to that view.
//!
//! `cargo run -p sonoservo --example registered_view`

use nalgebra::{Point2, Vector3};
use sonoservo::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let deg = |r: f64, p: f64, y: f64| Vector3::new(r, p, y).map(f64::to_radians);
    let egg = Egg::paper();
    let b_m_o = pose_from_rpy(
        &Vector3::new(-0.01, -0.01, -0.01),
        &deg(-10.0, -10.0, -10.0),
    )
    .inverse();
    let s_m_o_then = pose_from_rpy(&Vector3::new(-0.01, -0.04, 0.003), &deg(-20.0, 30.0, -40.0));

    // The earlier examination: its contour, saved as x,y per line (m), and
    // the robot pose at that time.
    let file = std::env::temp_dir().join("sonoservo-registered-view.csv");
    let saved: String = Section::new(&egg, &s_m_o_then)?
        .contour(36, None)?
        .points
        .iter()
        .map(|p| format!("{:e},{:e}\n", p.point.x, p.point.y))
        .collect();
    std::fs::write(&file, saved)?;
    let b_m_s_then = b_m_o * s_m_o_then.inverse();

    // Today: load the registered contour, fit it, and servo.
    let text = std::fs::read_to_string(&file)?;
    let mut points = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let (x, y) = line
            .split_once(',')
            .ok_or(format!("line {}: expected x,y", n + 1))?;
        points.push(Point2::new(
            x.trim().parse::<f64>()?,
            y.trim().parse::<f64>()?,
        ));
    }
    let fit = gradient_one_fit_ordered(&points, &GradientOneOptions::default())?;
    let s_star = features(&fit.cubic)?;
    println!(
        "s* from {} registered points (cm units): {:.4}",
        points.len(),
        convert_length_unit(&s_star, 0.01).transpose()
    );

    let desired = Desired {
        features: s_star,
        b_m_s: b_m_s_then,
    };
    let mut servo = Servo::new(
        egg,
        desired,
        &b_m_o,
        ServoOptions {
            estimate_online: false,
            ..Default::default()
        },
    )?;
    let mut b_m_s = b_m_s_then
        * pose_from_rpy(&Vector3::new(0.01, 0.003, -0.002), &deg(8.0, -10.0, 5.0)).inverse();
    for _ in 0..1200 {
        let s_m_b = b_m_s.inverse();
        let s = features(Section::new(&egg, &(s_m_b * b_m_o))?.cubic())?;
        let cmd = servo.command(Some(&s), None, &s_m_b);
        if let Some(reason) = cmd.stop {
            return Err(format!("servo stopped: {reason}").into());
        }
        if cmd.output.as_ref().is_some_and(|o| o.converged) {
            break;
        }
        b_m_s *= se3_exp(&(cmd.twist * 0.04));
    }
    let err = (b_m_s.translation.vector - b_m_s_then.translation.vector).norm();
    println!("back at the registered view within {:.2e} cm", err * 100.0);
    assert!(err < 1e-6);
    let _ = std::fs::remove_file(&file);
    Ok(())
}
