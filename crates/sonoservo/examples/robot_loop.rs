//! A downstream robot loop: each period the robot gives its pose `sMb` and
//! the image processing gives the contour points; sonoservo gives the
//! twist. A lost frame makes the servo stop with a zero twist in that very
//! period; the loop shows how to resume.
//!
//! `cargo run -p sonoservo --example robot_loop`

use nalgebra::{Isometry3, Point2, Vector3};
use sonoservo::prelude::*;

/// Stand-in for the user's robot: integrates the commanded twist.
struct Robot {
    b_m_s: Isometry3<f64>,
}

impl Robot {
    fn s_m_b(&self) -> Isometry3<f64> {
        self.b_m_s.inverse()
    }
    fn send(&mut self, twist: &nalgebra::Vector6<f64>, dt: f64) {
        self.b_m_s *= se3_exp(&(twist * dt));
    }
}

/// Stand-in for the user's image processing: the contour of the section
/// (here from the simulator's geometry, with the true object pose).
fn contour(egg: &Egg, s_m_o: &Isometry3<f64>) -> Option<Vec<Point2<f64>>> {
    Some(
        Section::new(egg, s_m_o)
            .ok()?
            .contour(20, None)
            .ok()?
            .positions(),
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let deg = |r: f64, p: f64, y: f64| Vector3::new(r, p, y).map(f64::to_radians);
    let egg = Egg::paper();
    let b_m_o_true = pose_from_rpy(
        &Vector3::new(-0.01, -0.01, -0.01),
        &deg(-10.0, -10.0, -10.0),
    )
    .inverse();
    // The desired view, recorded earlier: its features and robot pose.
    let s_m_o_star = pose_from_rpy(&Vector3::new(-0.01, -0.04, 0.003), &deg(-20.0, 30.0, -40.0));
    let desired = Desired {
        features: features(Section::new(&egg, &s_m_o_star)?.cubic())?,
        b_m_s: b_m_o_true * s_m_o_star.inverse(),
    };
    // A rough prior on bMo (0.5 cm, 15° off), refined on line from the contours.
    let prior =
        pose_from_rpy(&Vector3::new(-0.005, -0.005, -0.005), &deg(5.0, 10.0, 20.0)).inverse();
    let opts = ServoOptions {
        residuals: Residuals::Contour,
        task_features: TaskFeatures::Predicted,
        saturation: Saturation {
            max_linear_norm: 0.02,  // 2 cm/s
            max_angular_norm: 0.35, // 20°/s
            ..Saturation::default()
        },
        ..ServoOptions::default()
    };
    let mut estimator_opts = opts.estimator;
    estimator_opts.lm.damping = sonoservo::estimation::Damping::Marquardt;
    let mut servo = Servo::new(
        egg,
        desired,
        &prior,
        ServoOptions {
            estimator: estimator_opts,
            ..opts
        },
    )?;
    let start = pose_from_rpy(&Vector3::new(0.016, -0.005, -0.004), &deg(10.0, 20.0, 15.0));
    let mut robot = Robot {
        b_m_s: desired.b_m_s * start.inverse(),
    };
    let dt = 0.04;
    for k in 0..600 {
        let s_m_b = robot.s_m_b();
        // Frame 100 is lost (the probe lifted off the skin, say).
        let points = if k == 100 {
            None
        } else {
            contour(&egg, &(s_m_b * b_m_o_true))
        };
        let cmd = match &points {
            Some(p) => servo.command(None, Some(p), &s_m_b),
            None => servo.command(None, None, &s_m_b),
        };
        robot.send(&cmd.twist, dt); // zero whenever the servo stopped
        if let Some(reason) = cmd.stop {
            println!("period {k}: servo stopped ({reason}); twist = 0");
            // The application decides; here, resume on the next good frame.
            servo.reset();
        }
        if k % 100 == 0 {
            let err = (robot.b_m_s.translation.vector - desired.b_m_s.translation.vector).norm();
            println!(
                "period {k}: probe {:.4} cm from the desired pose",
                err * 100.0
            );
        }
    }
    let err = (robot.b_m_s.translation.vector - desired.b_m_s.translation.vector).norm();
    println!(
        "after 600 periods: {:.2e} cm from the desired pose",
        err * 100.0
    );
    assert!(err < 1e-5, "the servo reached the view");
    Ok(())
}
