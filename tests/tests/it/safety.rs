//! Safe stops of the servo: the commanded twist is zero in the very step
//! that fails, limits hold on every output, the watchdog stops divergence,
//! and an estimator failure keeps the last good estimate.

use nalgebra::{Isometry3, Point2, Vector6};
use sonoservo_control::Gain;
use sonoservo_control::{
    AccelerationLimit, Desired, Residuals, Saturation, Servo, ServoOptions, StopReason, Watchdog,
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
    // Without a hold (the default's is tested below), the first failure
    // stops the servo.
    let (mut sv, b_m_s) = servo(ServoOptions {
        watchdog: Watchdog {
            hold_frames: 0,
            ..Watchdog::default()
        },
        ..ServoOptions::default()
    });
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
fn the_defaults_are_safe_and_the_paper_opts_out() {
    let d = ServoOptions::default();
    assert_eq!(d.saturation, Saturation::PROBE_ON_TISSUE);
    assert!(d.saturation.max_linear_norm <= 0.02 && d.saturation.max_angular_norm <= 0.35);
    assert_eq!(d.acceleration, Some(AccelerationLimit::PROBE_ON_TISSUE));
    assert!(d.watchdog.max_overshoot.is_finite());
    assert_eq!(Saturation::default(), Saturation::PROBE_ON_TISSUE);
    let p = ServoOptions::paper();
    assert!(!p.saturation.is_limited() && p.acceleration.is_none());
}

/// With the defaults, every twist of the paper's task 2 (on-line
/// estimation from its wrong initial estimate) and of higher gains stays
/// within the limits, and changes by at most the bound from one period to
/// the next, from rest. A stop (the watchdog's, at high gains) is zero.
#[test]
fn default_twists_stay_within_the_limits_and_the_acceleration_bound() {
    for lambda in [0.64, 2.0, 5.0, 40.0] {
        let opts = ServoOptions {
            gain: Gain::Constant { lambda },
            ..ServoOptions::default()
        };
        let (lim, acc) = (opts.saturation, AccelerationLimit::PROBE_ON_TISSUE);
        let (mut sv, mut b_m_s) = servo(opts);
        let mut previous = Vector6::zeros();
        let mut moved = 0.0;
        for k in 0..300 {
            let cmd = sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse());
            let v = cmd.twist;
            if cmd.stop.is_some() {
                assert_eq!(v, Vector6::zeros());
                assert!(lambda > 1.0, "λ={lambda} step {k}: {:?}", cmd.stop);
                break;
            }
            assert!(lim.admits(&v, 1e-12), "λ={lambda} step {k}: {v}");
            let d = v - previous;
            let slack = 1.0 + 1e-12;
            assert!(
                d.fixed_rows::<3>(0).norm() <= acc.max_linear * acc.period * slack,
                "λ={lambda} step {k}: Δv {d}"
            );
            assert!(d.fixed_rows::<3>(3).norm() <= acc.max_angular * acc.period * slack);
            moved += v.norm();
            previous = v;
            b_m_s *= se3_exp(&(v * 0.04));
        }
        if lambda < 1.0 {
            assert!(moved > 0.0, "λ={lambda}: the servo moved");
        }
    }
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
    // Zero twist at every step: held (the default), then stopped.
    for k in 0..=Watchdog::default().hold_frames {
        let cmd = sv.command(Some(&s_ok), None, &b_m_s.inverse());
        assert_eq!(cmd.twist, Vector6::zeros());
        assert!(
            matches!(
                (k < Watchdog::default().hold_frames, &cmd.stop),
                (true, Some(StopReason::Holding { .. })) | (false, Some(StopReason::Error(_)))
            ),
            "{k}: {:?}",
            cmd.stop
        );
    }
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
        // No acceleration bound here, so that the twist is the law's
        // scaled (the bound's own test is below).
        let opts = ServoOptions {
            gain: Gain::Constant { lambda },
            saturation: limits,
            acceleration: None,
            watchdog: Watchdog {
                max_overshoot: f64::INFINITY,
                ..Watchdog::default()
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
fn a_failed_step_holds_still_then_stops_when_it_persists() {
    let hold = Watchdog::default().hold_frames;
    assert!(hold >= 1);
    let opts = ServoOptions::default();
    let (mut sv, mut b_m_s) = servo(opts);
    let broken = Features::repeat(f64::NAN);
    // Failed steps before any path is planned, up to the hold: zero twist,
    // not stopped; a good image then moves the probe again.
    for n in 1..=hold {
        let cmd = sv.command(Some(&broken), None, &b_m_s.inverse());
        assert_eq!(cmd.twist, Vector6::zeros());
        assert!(
            matches!(cmd.stop, Some(StopReason::Holding { frames, .. }) if frames == n),
            "{:?}",
            cmd.stop
        );
        assert!(!sv.is_stopped());
    }
    let cmd = sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse());
    assert!(cmd.stop.is_none(), "{:?}", cmd.stop);
    b_m_s *= se3_exp(&(cmd.twist * 0.04));
    // On the planned path now: failed steps follow the path's pose without
    // the image, within the limits, toward the goal; the count starts
    // again after a good step, and one failure more than the hold stops
    // the servo until it is reset.
    let goal = sonoservo_tests::o_m_b().inverse() * desired_pose().inverse();
    let far = |b: &Isometry3<f64>| (b.translation.vector - goal.translation.vector).norm();
    let before = far(&b_m_s);
    for n in 1..=hold {
        let cmd = sv.command(Some(&broken), None, &b_m_s.inverse());
        assert!(
            matches!(cmd.stop, Some(StopReason::Coasting { frames, .. }) if frames == n),
            "{:?}",
            cmd.stop
        );
        assert!(opts.saturation.admits(&cmd.twist, 1e-12));
        b_m_s *= se3_exp(&(cmd.twist * 0.04));
    }
    assert!(far(&b_m_s) < before, "{} -> {}", before, far(&b_m_s));
    let cmd = sv.command(Some(&broken), None, &b_m_s.inverse());
    assert_eq!(cmd.twist, Vector6::zeros());
    assert!(
        matches!(cmd.stop, Some(StopReason::Error(_))),
        "{:?}",
        cmd.stop
    );
    assert!(sv.is_stopped());
    let cmd = sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse());
    assert!(matches!(cmd.stop, Some(StopReason::Stopped)));
    // The paper's direct law has no path to follow: it holds still.
    let (mut sv, b_m_s) = servo(ServoOptions {
        strategy: sonoservo_control::Strategy::Direct,
        ..ServoOptions::default()
    });
    assert!(
        sv.command(Some(&seen(&b_m_s)), None, &b_m_s.inverse())
            .stop
            .is_none()
    );
    let cmd = sv.command(Some(&broken), None, &b_m_s.inverse());
    assert_eq!(cmd.twist, Vector6::zeros());
    assert!(matches!(cmd.stop, Some(StopReason::Holding { .. })));
    // With no hold, the first failure stops it.
    let opts = ServoOptions {
        watchdog: Watchdog {
            hold_frames: 0,
            ..Watchdog::default()
        },
        ..ServoOptions::default()
    };
    let (mut sv, b_m_s) = servo(opts);
    let cmd = sv.command(Some(&broken), None, &b_m_s.inverse());
    assert!(matches!(cmd.stop, Some(StopReason::Error(_))));
}

/// A step that fails during the exploration (here no features at all; on
/// images, a view whose `a30 ≈ 0`) follows the exploration without the
/// image: the same twists as from good images, up to the hold; one more
/// failure stops the servo.
#[test]
fn a_failed_step_during_the_exploration_follows_it_without_the_image() {
    let opts = ServoOptions {
        exploration: Some(sonoservo_control::Exploration::IMAGES),
        ..ServoOptions::default()
    };
    let hold = opts.watchdog.hold_frames;
    let (mut good, b_m_s) = servo(opts);
    let (mut failing, _) = servo(opts);
    let broken = Features::repeat(f64::NAN);
    let (mut at_good, mut at_failing) = (b_m_s, b_m_s);
    for k in 0..2 * hold {
        let a = good.command(Some(&seen(&at_good)), None, &at_good.inverse());
        assert!(a.stop.is_none(), "{k}: {:?}", a.stop);
        // Every other frame broken for the first `hold`, then `hold` in a row.
        let bad = if k < hold { k % 2 == 1 } else { true };
        let s = if bad { broken } else { seen(&at_failing) };
        let b = failing.command(Some(&s), None, &at_failing.inverse());
        if bad {
            assert!(
                matches!(b.stop, Some(StopReason::Coasting { .. })),
                "{k}: {:?}",
                b.stop
            );
        } else {
            assert!(b.stop.is_none(), "{k}: {:?}", b.stop);
        }
        assert!(
            (a.twist - b.twist).norm() <= 1e-12 * a.twist.norm().max(1e-9),
            "{k}"
        );
        at_good *= se3_exp(&(a.twist * 0.04));
        at_failing *= se3_exp(&(b.twist * 0.04));
    }
    let cmd = failing.command(Some(&broken), None, &at_failing.inverse());
    assert_eq!(cmd.twist, Vector6::zeros());
    assert!(
        matches!(cmd.stop, Some(StopReason::Error(_))),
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
            ..Watchdog::default()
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

/// A scenario without `limits` gets the safe defaults; `"none"` is the
/// paper's opt-out; anything else is a one-line error naming the line.
#[test]
fn scenario_limits_default_to_safe_and_opt_out_by_name() {
    use sonoservo_sim::Scenario;
    let base = include_str!("../../../scenarios/task2-esm-estimation.toml");
    let paper = Scenario::from_toml("paper", base).unwrap();
    assert!(!paper.saturation().is_limited() && paper.acceleration().is_none());
    assert!(
        paper.safety_text().contains("opt-out"),
        "{}",
        paper.safety_text()
    );
    let safe_text = base
        .replace("limits = \"none\"\n", "")
        .replace("acceleration = \"none\"\n", "");
    let safe = Scenario::from_toml("safe", &safe_text).unwrap();
    assert_eq!(safe.saturation(), Saturation::PROBE_ON_TISSUE);
    let a = safe.acceleration().unwrap();
    assert_eq!(a.period, 0.04);
    assert_eq!(a.max_linear, AccelerationLimit::PROBE_ON_TISSUE.max_linear);
    // A table overrides what it names; the rest keeps the safe values.
    let one = safe_text.replace(
        "convergence = 1e-11",
        "convergence = 1e-11\nlimits = { linear_norm = 1.0 }\nacceleration = { linear = 5.0, angular = 50.0 }",
    );
    let one = Scenario::from_toml("one", &one).unwrap();
    assert!((one.saturation().max_linear_norm - 0.01).abs() < 1e-15);
    assert_eq!(
        one.saturation().max_angular_norm,
        Saturation::PROBE_ON_TISSUE.max_angular_norm
    );
    assert!((one.acceleration().unwrap().max_linear - 0.05).abs() < 1e-15);
    let bad = base.replace("limits = \"none\"", "limits = \"off\"");
    let e = Scenario::from_toml("bad", &bad).unwrap_err().to_string();
    assert!(
        e.contains("line") && e.contains("none") && !e.contains('\n'),
        "{e}"
    );
    // Safe defaults on the paper's task 2: every twist within the limits.
    let r = sonoservo_sim::run(&safe, |_| {}).unwrap();
    assert!(r.outcome.arrived(), "{:?}", r.outcome);
    let lim = safe.saturation();
    assert!(r.tally.admitted_by(&lim, 1e-12));
}

/// The contour estimator's older views as one quadratic, from the file:
/// `linearised = true` takes `Linearised`'s defaults, with contour
/// residuals only; absent, it is on exactly when the servo explores; a
/// value that is not a switch is refused.
#[test]
fn the_linearised_window_is_a_switch_of_the_file() {
    use sonoservo_sim::Scenario;
    let text = include_str!("../../../scenarios/task2-bmode.toml");
    let shipped = Scenario::from_toml("shipped", text).unwrap();
    assert!(shipped.exploration().is_none());
    assert_eq!(shipped.linearised(), None);
    let recommended = shipped.recommended();
    assert!(recommended.exploration().is_some());
    assert_eq!(
        recommended.linearised(),
        Some(sonoservo_estimation::Linearised::default())
    );
    let key = "residuals = \"contour\"";
    assert!(text.contains(key));
    let with = |v: &str| text.replace(key, &format!("{key}\nlinearised = {v}"));
    let on = Scenario::from_toml("on", &with("true")).unwrap();
    assert_eq!(
        on.resolved().linearised,
        Some(sonoservo_estimation::Linearised::default())
    );
    let off = Scenario::from_toml("off", &with("false")).unwrap();
    assert_eq!(off.linearised(), None);
    let features = with("true").replace(key, "residuals = \"features\"");
    let features = Scenario::from_toml("features", &features).unwrap();
    assert_eq!(features.linearised(), None);
    assert!(Scenario::from_toml("bad", &with("3")).is_err());
}

/// The restarts take their second turn (69°) exactly when the servo
/// explores: the recommended method on frames, not the shipped file.
#[test]
fn the_restarts_turn_wider_where_the_servo_explores() {
    use sonoservo_estimation::MultiStart;
    use sonoservo_sim::Scenario;
    let text = include_str!("../../../scenarios/task2-bmode.toml");
    let key = "multi_start = false";
    assert!(text.contains(key));
    let shipped = Scenario::from_toml("on", &text.replace(key, "multi_start = true")).unwrap();
    assert!(shipped.exploration().is_none());
    assert_eq!(shipped.multi_start(), Some(MultiStart::default()));
    let recommended = Scenario::from_toml("shipped", text).unwrap().recommended();
    assert!(recommended.exploration().is_some());
    assert_eq!(recommended.multi_start(), Some(MultiStart::wide()));
    assert_eq!(recommended.resolved().multi_start.map(|m| m.turns), Some(2));
}

/// A scenario that states only the object, the views, the start, the
/// initial estimate and the measurement runs the recommended
/// configuration, safely: the paper's task 2 under ±1 px noise arrives
/// (`scenarios/minimal.toml`), every twist within the default limits.
#[test]
fn a_minimal_scenario_runs_the_recommended_configuration() {
    use sonoservo_control::{Residuals, Strategy, TaskFeatures};
    use sonoservo_sim::Scenario;
    let sc =
        Scenario::from_toml("minimal", include_str!("../../../scenarios/minimal.toml")).unwrap();
    let r = sc.resolved();
    assert!(r.online);
    assert_eq!(r.residuals, Residuals::Contour);
    assert_eq!(r.task_features, TaskFeatures::Predicted);
    assert_eq!(
        (r.window, r.keyframes.map(|k| k.translation)),
        (20, Some(5e-4))
    );
    assert_eq!(
        r.keyframe_average,
        Some(sonoservo_estimation::KeyframeAverage::default())
    );
    assert!(r.section_guard.is_some_and(|g| g.min_depth == 0.05));
    assert_eq!(r.strategy, Strategy::PLANNED_PATH);
    assert_eq!(r.saturation, Saturation::PROBE_ON_TISSUE);
    assert!((r.pixel_size - 1e-4).abs() < 1e-18);
    assert_eq!(
        r.multi_start,
        Some(sonoservo_estimation::MultiStart::default())
    );
    assert_eq!(sc.title, "minimal");
    let run = sonoservo_sim::run(&sc, |_| {}).unwrap();
    let s = run.summary();
    assert!(run.outcome.arrived(), "{:?}", run.outcome);
    assert!(
        s.final_translation_error_cm < 0.05 && s.final_rotation_error_deg < 0.5,
        "{s:?}"
    );
    assert!(run.tally.admitted_by(&r.saturation, 1e-12));
    // Known bMo when no initial estimate is given; no guard then.
    let known = include_str!("../../../scenarios/minimal.toml").replace(
        "[estimation]\ninitial = { translation = [-0.5, -0.5, -0.5], rpy = [5.0, 10.0, 20.0] }\n",
        "",
    );
    let known = Scenario::from_toml("known", &known).unwrap();
    assert!(!known.online() && known.section_guard().is_none());
    assert_eq!(known.residuals(), Residuals::Features);
}
