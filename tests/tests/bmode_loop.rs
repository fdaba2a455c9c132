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

/// With speckle, over phantoms 1–8 (the scatterers' seeds): the median
/// run ends within the goal (≤ 0.05 cm, ≤ 0.5°), every run keeps the
/// section, stays within the speed limit and ends within twice the goal.
///
/// A median and not one phantom: the final error is the estimate's bias
/// from the keyframes' speckle, and it moves with any rounding-level
/// change upstream. Phantom 1 alone was at 0.49° (session 3), then 0.58°
/// after the extraction's fixed-point walk, which changes the points by
/// about 1e-6 px and none of `extract_study`'s statistics; phantom 4 moved
/// from 0.37° to 0.81° and back with such changes. Measured per phantom:
/// `docs/bmode.md`.
#[test]
fn task2_on_speckled_frames_reaches_the_goal() {
    let runs: Vec<(u64, Summary)> = std::thread::scope(|scope| {
        let halves: Vec<_> = [[1u64, 3, 5, 7], [2, 4, 6, 8]]
            .into_iter()
            .map(|seeds| {
                scope.spawn(move || {
                    seeds
                        .into_iter()
                        .map(|seed| {
                            let mut sc = task2_bmode(true);
                            if let MeasurementSpec::Bmode { seed: s, .. } = &mut sc.measurement {
                                *s = seed;
                            }
                            (seed, run(&sc, |_| {}).expect("the run starts").summary())
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        halves
            .into_iter()
            .flat_map(|h| h.join().expect("no panic"))
            .collect()
    });
    for (seed, s) in &runs {
        println!("phantom {seed}: {s:?}");
    }
    for (seed, s) in &runs {
        // From 1.72 cm and 25.9° away (peak measured 0.70 cm/s).
        println!("phantom {seed}");
        assert_ends_within(s, 0.1, 1.0);
        assert!(s.path_ratio < 1.5, "path ratio {}", s.path_ratio);
    }
    let median = |f: fn(&Summary) -> f64| {
        let mut v: Vec<f64> = runs.iter().map(|(_, s)| f(s)).collect();
        v.sort_by(f64::total_cmp);
        (v[3] + v[4]) / 2.0
    };
    let cm = median(|s| s.final_translation_error_cm);
    let deg = median(|s| s.final_rotation_error_deg);
    assert!(cm <= 0.05 && deg <= 0.5, "median {cm} cm, {deg}°");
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
