//! Safe stops of the servo: the commanded twist is zero in the very step
//! that fails, limits hold on every output, the watchdog stops divergence,
//! and an estimator failure keeps the last good estimate.

use nalgebra::{Isometry3, Point2, Vector6};
use sonoservo_control::Gain;
use sonoservo_control::{
    Desired, Residuals, Saturation, Servo, ServoOptions, StopReason, Watchdog,
};
use sonoservo_features::{Features, features};
use sonoservo_geometry::{Egg, Section, pose::se3_exp, section_coefficients};
use sonoservo_tests::{desired_pose, o_m_b};

fn servo(opts: ServoOptions) -> (Servo, Isometry3<f64>) {
    sonoservo_tests::task2_servo(opts)
}

fn seen(b_m_s: &Isometry3<f64>) -> Features {
    let s_m_o = b_m_s.inverse() * o_m_b().inverse();
    features(&section_coefficients(&Egg::paper(), &s_m_o).unwrap()).unwrap()
}

#[test]
fn feature_loss_gives_zero_twist_in_that_step_and_latches() {
    let (mut sv, b_m_s) = servo(ServoOptions::default());
    let ok = sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse());
    assert!(ok.stop.is_none() && ok.twist.norm() > 0.0);
    let lost = sv.command(Some(&Features::repeat(f64::NAN)), None, &b_m_s.inverse());
    assert_eq!(lost.twist, Vector6::zeros());
    assert!(
        matches!(lost.stop, Some(StopReason::Error(_))),
        "{:?}",
        lost.stop
    );
    // Still stopped on good data until reset.
    let after = sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse());
    assert_eq!(after.twist, Vector6::zeros());
    assert_eq!(after.stop, Some(StopReason::Stopped));
    sv.reset();
    assert!(
        sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse())
            .stop
            .is_none()
    );
    // No measurement at all is a stop too.
    let none = sv.command(None, None, &b_m_s.inverse());
    assert_eq!(none.twist, Vector6::zeros());
}

#[test]
fn degenerate_features_or_a_singular_law_stop_with_zero_twist() {
    // The desired view has a30 = 0 (image x axis along the egg axis): L*
    // cannot be normalised, the law does not exist.
    let egg = Egg::paper();
    let b_m_o = o_m_b().inverse();
    let aligned = Isometry3::identity();
    let b_m_s_star = b_m_o * aligned.inverse();
    let s_ok = features(&section_coefficients(&egg, &desired_pose()).unwrap()).unwrap();
    let mut sv = Servo::new(
        egg,
        Desired {
            features: s_ok,
            b_m_s: b_m_s_star,
        },
        &b_m_o,
        ServoOptions {
            estimate_online: false,
            ..Default::default()
        },
    )
    .unwrap();
    let b_m_s = b_m_o * desired_pose().inverse();
    let cmd = sv.command(Some(&s_ok), None, &b_m_s.inverse());
    assert_eq!(cmd.twist, Vector6::zeros());
    assert!(
        matches!(cmd.stop, Some(StopReason::Error(_))),
        "{:?}",
        cmd.stop
    );
}

#[test]
fn limits_hold_on_every_output_whatever_the_gain() {
    let limits = Saturation {
        max_linear_component: 0.002,
        max_angular_component: 0.05,
        max_linear_norm: 0.003,
        max_angular_norm: 0.08,
    };
    for lambda in [0.64, 10.0, 1000.0] {
        let opts = ServoOptions {
            gain: Gain::Constant { lambda },
            saturation: limits,
            watchdog: Watchdog {
                growth_steps: 0,
                max_overshoot: f64::INFINITY,
            },
            ..Default::default()
        };
        let (mut sv, mut b_m_s) = servo(opts);
        for _ in 0..200 {
            let cmd = sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse());
            let v = cmd.twist;
            assert!(
                v.fixed_rows::<3>(0).amax() <= 0.002 * (1.0 + 1e-12),
                "λ={lambda}: {v}"
            );
            assert!(v.fixed_rows::<3>(3).amax() <= 0.05 * (1.0 + 1e-12));
            assert!(v.fixed_rows::<3>(0).norm() <= 0.003 * (1.0 + 1e-12));
            assert!(v.fixed_rows::<3>(3).norm() <= 0.08 * (1.0 + 1e-12));
            if let Some(o) = &cmd.output {
                // Direction kept.
                assert!((o.unlimited * o.saturation_factor - v).norm() <= 1e-15 + 1e-12 * v.norm());
            }
            b_m_s *= se3_exp(&(v * 0.04));
        }
    }
    // A law asking for far more than the limits is stopped (zero twist).
    let opts = ServoOptions {
        gain: Gain::Constant { lambda: 1000.0 },
        saturation: limits,
        ..Default::default()
    };
    let (mut sv, b_m_s) = servo(opts);
    let cmd = sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse());
    assert_eq!(cmd.twist, Vector6::zeros());
    assert!(
        matches!(cmd.stop, Some(StopReason::VelocityPeak { .. })),
        "{:?}",
        cmd.stop
    );
}

#[test]
fn the_watchdog_stops_a_diverging_servo() {
    let opts = ServoOptions {
        estimate_online: false,
        watchdog: Watchdog {
            growth_steps: 5,
            max_overshoot: 10.0,
        },
        ..Default::default()
    };
    let (mut sv, mut b_m_s) = servo(opts);
    // The robot does the opposite of what is commanded: e grows.
    let mut stopped_at = None;
    for k in 0..50 {
        let cmd = sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse());
        if let Some(reason) = cmd.stop {
            assert_eq!(cmd.twist, Vector6::zeros());
            assert!(
                matches!(reason, StopReason::Diverging { steps: 5 }),
                "{reason:?}"
            );
            stopped_at = Some(k);
            break;
        }
        b_m_s *= se3_exp(&(-cmd.twist * 0.04));
    }
    assert_eq!(stopped_at, Some(5), "stopped after 5 steps of growth");
}

#[test]
fn an_estimator_failure_keeps_the_last_good_estimate_and_says_so() {
    let opts = ServoOptions {
        residuals: Residuals::Contour,
        contour_points: 20,
        ..Default::default()
    };
    let (mut sv, b_m_s) = servo(opts);
    let s_m_o = b_m_s.inverse() * o_m_b().inverse();
    let pts: Vec<Point2<f64>> = Section::new(&Egg::paper(), &s_m_o)
        .unwrap()
        .contour(20, None)
        .unwrap()
        .positions();
    let good = sv.step_contour(&pts, &b_m_s.inverse()).unwrap();
    assert!(good.estimate.is_some() && good.estimation_error.is_none());
    let before = sv.b_m_o();
    // More points than the estimator holds: it fails, the servo goes on.
    let too_many = [pts.clone(), pts[..1].to_vec()].concat();
    let out = sv.step_contour(&too_many, &b_m_s.inverse()).unwrap();
    assert!(out.estimation_error.is_some(), "the failure is reported");
    assert!(out.estimate.is_none());
    assert_eq!(out.b_m_o, before, "the last good estimate is used");
    assert_eq!(sv.b_m_o(), before);
}

#[test]
fn the_section_guard_halves_twists_that_leave_the_egg() {
    use sonoservo_control::SectionGuard;
    let egg = Egg::paper();
    let b_m_o = o_m_b().inverse();
    let guard = SectionGuard {
        period: 0.04,
        min_depth: 0.05,
        halvings: 6,
    };
    let depth =
        |s_m_b: &Isometry3<f64>| Section::new(&egg, &(s_m_b * b_m_o)).map_or(0.0, |s| s.depth());
    // Slide the desired view along the probe's z until the plane is shallow.
    let s_m_b0 = desired_pose() * o_m_b();
    let mut dz = 0.0;
    let s_m_b = loop {
        let p = Isometry3::translation(0.0, 0.0, dz) * s_m_b0;
        if depth(&p) < 0.08 {
            break p;
        }
        dz += 2e-4;
    };
    let d0 = depth(&s_m_b);
    assert!(d0 > 0.03, "a shallow section ({d0})");
    // The direction along the probe's z that makes the section shallower.
    let away = {
        let v = Vector6::new(0.0, 0.0, 0.05, 0.0, 0.0, 0.0);
        let next = sonoservo_geometry::pose::se3_exp(&(-v * 0.04)) * s_m_b;
        if depth(&next) < d0 { v } else { -v }
    };
    let (v, f) = guard.apply(&egg, &s_m_b, &b_m_o, away);
    assert!(f < 1.0, "halved ({f})");
    assert_eq!(v, away * f);
    let next = sonoservo_geometry::pose::se3_exp(&(-v * 0.04)) * s_m_b;
    assert!(
        depth(&next) >= d0.min(0.05) || f == 0.5f64.powi(6),
        "{}",
        depth(&next)
    );
    // Towards the egg, nothing changes.
    let (v, f) = guard.apply(&egg, &s_m_b, &b_m_o, -away);
    assert_eq!((v, f), (-away, 1.0));
}
