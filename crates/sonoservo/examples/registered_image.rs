//! Reaching a registered view from its **image**: the desired view is a
//! B-mode frame recorded on an earlier date (here synthesised and saved as
//! PNG). Today the frame is loaded, its contour extracted, the egg
//! registered to it (the view's pose relative to the object, from that one
//! image), and s* taken from the registered model. Then the servo works on
//! today's frames, with the object's pose unknown and estimated on line.
//!
//! `cargo run --release -p sonoservo --example registered_image`

use nalgebra::{Isometry3, Point2, Vector3};
use sonoservo::features::image::{ExtractOptions, GrayImage, extract_contour, track_contour};
use sonoservo::prelude::*;
use sonoservo::sim::bmode::{BMode, BModeOptions, png_bytes};
use sonoservo::sim::image_io::read_image;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let deg = |r: f64, p: f64, y: f64| Vector3::new(r, p, y).map(f64::to_radians);
    let egg = Egg::paper();
    let xo = ExtractOptions::default();
    // The scanner: frames of the phantom (the truth stays inside it).
    let mut scanner = BMode::new(BModeOptions::default())?;
    let b_m_o = pose_from_rpy(
        &Vector3::new(-0.01, -0.01, -0.01),
        &deg(-10.0, -10.0, -10.0),
    )
    .inverse();
    let s_m_o_then = pose_from_rpy(&Vector3::new(-0.01, -0.04, 0.003), &deg(-20.0, 30.0, -40.0));

    // The earlier examination: its frame, saved as PNG.
    let file =
        std::env::temp_dir().join(format!("sonoservo-registered-{}.png", std::process::id()));
    let mut frame = scanner.frame();
    scanner.render(&egg, &s_m_o_then, &mut frame)?;
    std::fs::write(&file, png_bytes(&frame)?)?;

    // Today: load it, extract the contour from the operator's click inside
    // the tumour (here the section's interior point), track it once.
    let then = read_image(&file)?;
    let image = GrayImage::new(then.width, then.height, &then.data)?;
    let mapping = scanner.mapping();
    let click = Section::new(&egg, &s_m_o_then)?.interior_point();
    let mut first = [Point2::origin(); 20];
    let n = extract_contour(&image, &mapping, &click, &xo, &mut first)?;
    let mut points = [Point2::origin(); 20];
    let n = track_contour(&image, &mapping, &first[..n], &xo, &mut points)?;
    // Register the egg to that one contour: the object's pose in the
    // view's probe frame (the probe frame as the base), from a rough guess.
    let guess =
        pose_from_rpy(&Vector3::new(0.002, -0.002, 0.002), &deg(3.0, -3.0, 3.0)) * s_m_o_then;
    let mut registration = OnlineContourEstimator::new(
        egg,
        &guess,
        20,
        EstimatorOptions {
            lm: LmOptions {
                max_iterations: 200,
                ..LmOptions::default()
            },
            ..EstimatorOptions::default()
        },
    )?;
    registration.update(&Isometry3::identity(), &points[..n])?;
    let s_m_o_star = registration.estimate();
    let s_star = features(Section::new(&egg, &s_m_o_star)?.cubic())?;
    let (dt, dr) = (
        (s_m_o_star.translation.vector - s_m_o_then.translation.vector).norm(),
        s_m_o_star.rotation.angle_to(&s_m_o_then.rotation),
    );
    println!(
        "registered {n} contour points of the saved frame: view pose off by {:.3} cm, {:.2} deg",
        dt * 100.0,
        dr.to_degrees()
    );

    // The servo, on today's frames: the object's pose in the robot base
    // is estimated on line from a wrong guess, and the velocities limited.
    let b_m_s_then = b_m_o * s_m_o_then.inverse();
    let mut opts = ServoOptions {
        residuals: Residuals::Contour,
        task_features: TaskFeatures::Predicted,
        saturation: Saturation {
            max_linear_norm: 0.02,
            max_angular_norm: 20f64.to_radians(),
            ..Saturation::default()
        },
        // The first estimates of bMo are wrong by centimetres, so the raw
        // law asks for more than 10x the limits (11x here), which the
        // default watchdog takes for divergence; the limits handle it.
        watchdog: Watchdog {
            max_overshoot: 1000.0,
            ..Watchdog::default()
        },
        ..ServoOptions::default()
    };
    opts.estimator.window = 25;
    opts.estimator.keyframes = Some(sonoservo::estimation::KeyframeSpacing {
        translation: 1e-3,
        rotation: 1f64.to_radians(),
    });
    opts.estimator.huber = Some(5e-5);
    opts.estimator.lm.damping = sonoservo::estimation::Damping::Marquardt;
    let b_m_o_guess =
        pose_from_rpy(&Vector3::new(-0.005, -0.005, -0.005), &deg(5.0, 10.0, 20.0)).inverse();
    let desired = Desired {
        features: s_star,
        b_m_s: b_m_s_then, // used for reports only; the law sees s*
    };
    let mut servo = Servo::new(egg, desired, &b_m_o_guess, opts)?;
    let mut b_m_s = b_m_s_then
        * pose_from_rpy(&Vector3::new(0.01, 0.003, -0.002), &deg(8.0, -10.0, 5.0)).inverse();
    let mut previous: Option<([Point2<f64>; 20], usize)> = None;
    for _ in 0..300 {
        let s_m_b = b_m_s.inverse();
        scanner.render(&egg, &(s_m_b * b_m_o), &mut frame)?; // the robot's new frame
        let image = GrayImage::new(frame.cols, frame.rows, &frame.data)?;
        let mut found = [Point2::origin(); 20];
        let n = match previous {
            Some((prev, m)) => track_contour(&image, &mapping, &prev[..m], &xo, &mut found)?,
            None => {
                let click = Section::new(&egg, &(s_m_b * b_m_o))?.interior_point();
                extract_contour(&image, &mapping, &click, &xo, &mut found)?
            }
        };
        previous = Some((found, n));
        let cmd = servo.command(None, Some(&found[..n]), &s_m_b);
        if let Some(reason) = cmd.stop {
            return Err(format!("servo stopped: {reason}").into());
        }
        b_m_s *= se3_exp(&(cmd.twist * 0.04));
    }
    let d = b_m_s.inverse() * b_m_s_then;
    println!(
        "after 300 frames: {:.3} cm and {:.2} deg from the registered view",
        d.translation.vector.norm() * 100.0,
        d.rotation.angle().to_degrees()
    );
    let _ = std::fs::remove_file(&file);
    Ok(())
}
