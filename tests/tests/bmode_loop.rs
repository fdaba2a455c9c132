//! Issue 7's closed loop: the paper's task 2 with the features measured
//! from synthesised B-mode frames (`scenarios/task2-bmode.toml`).

use sonoservo_sim::scenario::{MeasurementSpec, builtin};
use sonoservo_sim::{Outcome, Scenario, Summary, run};

fn task2_bmode(speckle: bool) -> Scenario {
    let (name, text) = builtin()
        .into_iter()
        .find(|(n, _)| *n == "task2-bmode.toml")
        .expect("built-in scenario");
    let mut s = Scenario::from_toml(name, text).expect("valid scenario");
    let MeasurementSpec::Bmode { speckle: sp, .. } = &mut s.measurement else {
        panic!("task2-bmode measures from B-mode frames");
    };
    *sp = speckle;
    s
}

/// 300 steps on B-mode frames: the run keeps the section to the end,
/// ends within `cm` and `deg` of the desired view, and stays within the
/// scenario's 2 cm/s limit.
fn assert_ends_within(s: &Summary, cm: f64, deg: f64) {
    assert!(!matches!(s.outcome, Outcome::Failed(_)), "{:?}", s.outcome);
    assert_eq!(s.iterations, 300);
    assert!(
        s.final_translation_error_cm < cm,
        "{} cm",
        s.final_translation_error_cm
    );
    assert!(
        s.final_rotation_error_deg < deg,
        "{}°",
        s.final_rotation_error_deg
    );
    assert!(
        s.peak_linear_cm_s <= 2.0 + 1e-9,
        "{} cm/s",
        s.peak_linear_cm_s
    );
}

/// Without speckle the frames keep all the image formation's blur (PSF,
/// slice thickness, log compression): the chain from frame to twist is
/// right when the probe arrives. Measured: 0.0039 cm, 0.095° after 300
/// steps.
#[test]
fn task2_on_speckle_free_frames_arrives() {
    let r = run(&task2_bmode(false), |_| {}).expect("the run starts");
    let s = r.summary();
    println!("{s:?}");
    assert_eq!(s.outcome, Outcome::Settled, "{:?}", s.outcome);
    assert_ends_within(&s, 0.05, 0.5);
}

/// With speckle the loop converges to the goal (≤ 0.05 cm, ≤ 0.5°) and
/// never loses the section. Measured: 0.033 cm and 0.49° (phantom 1;
/// phantoms 2–8: 0.003–0.021 cm and 0.07–0.27°, except phantom 4 at
/// 0.045 cm and 0.64°; `docs/bmode.md`). The final error is the
/// estimate's bias from the keyframes' speckle and moves with any
/// rounding-level change upstream (by up to 0.45° on one phantom when the
/// shape fit's basis changed from `sin_cos` to a recurrence), so a
/// failure here after an unrelated change may be that spread.
#[test]
fn task2_on_speckled_frames_reaches_the_goal() {
    let r = run(&task2_bmode(true), |_| {}).expect("the run starts");
    let s = r.summary();
    println!("{s:?}");
    // From 1.72 cm and 25.9° away (peak measured 0.70 cm/s).
    assert_ends_within(&s, 0.05, 0.5);
    assert!(s.path_ratio < 1.5, "path ratio {}", s.path_ratio);
}

/// The curvilinear probe (`task2-bmode-convex.toml`, phantom 1) settles
/// within the goal: measured 0.009 cm and 0.30° (phantoms 2 and 3: 0.013,
/// 0.015 cm and 0.24°, 0.30°; the same spread as above: one version of
/// this session's code gave 0.52° on phantom 1).
#[test]
fn task2_on_convex_probe_frames_settles() {
    let (name, text) = builtin()
        .into_iter()
        .find(|(n, _)| *n == "task2-bmode-convex.toml")
        .expect("built-in scenario");
    let sc = Scenario::from_toml(name, text).expect("valid scenario");
    let s = run(&sc, |_| {}).expect("the run starts").summary();
    println!("{s:?}");
    assert_eq!(s.outcome, Outcome::Settled, "{:?}", s.outcome);
    assert_ends_within(&s, 0.05, 0.5);
}
