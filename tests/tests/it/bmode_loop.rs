//! The closed loop on images: the paper's task 2 with the features measured
//! from synthesised B-mode frames (`scenarios/task2-bmode.toml`).
//!
//! The default run takes the first phantoms of each probe; the whole
//! study (8 linear, 5 convex) is `#[ignore]`d for time, and `.ci/run` runs
//! it (`cargo test -p sonoservo-tests --test it -- --ignored`).

use sonoservo_sim::scenario::MeasurementSpec;
use sonoservo_sim::{Outcome, Scenario, Summary, run};

fn task2_bmode(speckle: bool) -> Scenario {
    let mut s = Scenario::builtin("task2-bmode.toml").expect("built-in scenario");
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
/// right when the probe arrives. Measured: 0.0048 cm, 0.11° after 300
/// steps.
#[test]
fn task2_on_speckle_free_frames_arrives() {
    let r = run(&task2_bmode(false), |_| {}).expect("the run starts");
    let s = r.summary();
    println!("{s:?}");
    assert_eq!(s.outcome, Outcome::Settled, "{:?}", s.outcome);
    assert_ends_within(&s, 0.05, 0.5);
}

/// The built-in scenario `file` with the scatterer phantom `seed`.
pub(crate) fn with_phantom(file: &str, seed: u64) -> Scenario {
    let mut s = Scenario::builtin(file).expect("built-in scenario");
    let MeasurementSpec::Bmode { seed: sd, .. } = &mut s.measurement else {
        panic!("{file} measures from B-mode frames");
    };
    *sd = seed;
    s
}

/// The summaries of `scenario(seed)` run on the phantoms `seed` in
/// `1..=n`, on two threads.
pub(crate) fn on_phantoms(
    n: u64,
    scenario: impl Fn(u64) -> Scenario + Sync,
) -> Vec<(u64, Summary)> {
    on_two_threads(n, |seed| {
        run(&scenario(seed), |_| {})
            .expect("the run starts")
            .summary()
    })
}

/// `study(seed)` for the seeds `1..=n`, two threads taking them
/// alternately (each run is independent, so the results do not depend on
/// the split).
pub(crate) fn on_two_threads<T: Send>(n: u64, study: impl Fn(u64) -> T + Sync) -> Vec<(u64, T)> {
    let study = &study;
    std::thread::scope(|scope| {
        let threads: Vec<_> = [1u64, 2]
            .into_iter()
            .map(|first| {
                scope.spawn(move || {
                    (first..=n)
                        .step_by(2)
                        .map(|seed| (seed, study(seed)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        threads
            .into_iter()
            .flat_map(|t| t.join().expect("no panic"))
            .collect()
    })
}

/// The median run ends within the goal (0.05 cm, 0.5°).
///
/// A median and not one phantom: the final error is the estimate's bias
/// from the keyframes' speckle, and it moves with any rounding-level
/// change upstream (by up to ±0.4° on one phantom: `docs/bmode.md`, which
/// has the numbers per phantom).
pub(crate) fn assert_median_within_goal_of(runs: &[(u64, Summary)]) {
    let median = |f: fn(&Summary) -> f64| {
        let mut v: Vec<f64> = runs.iter().map(|(_, s)| f(s)).collect();
        v.sort_by(f64::total_cmp);
        let k = v.len();
        (v[(k - 1) / 2] + v[k / 2]) / 2.0
    };
    let cm = median(|s| s.final_translation_error_cm);
    let deg = median(|s| s.final_rotation_error_deg);
    assert!(cm <= 0.05 && deg <= 0.5, "median {cm} cm, {deg}°");
}

/// Runs `file` on the phantoms `1..=n` and asserts: every run keeps the
/// section, stays within the speed limit, follows a path under 1.5 times
/// the straight line and ends within twice the goal (0.05 cm, 0.5°); the
/// median run ends within the goal.
fn assert_median_within_goal(file: &str, n: u64) {
    let runs = on_phantoms(n, |seed| with_phantom(file, seed));
    for (seed, s) in &runs {
        println!("{file}, phantom {seed}: {s:?}");
    }
    for (seed, s) in &runs {
        println!("phantom {seed}");
        assert_ends_within(s, 0.1, 1.0);
        assert!(s.path_ratio < 1.5, "path ratio {}", s.path_ratio);
    }
    assert_median_within_goal_of(&runs);
}

/// The linear probe with speckle, phantoms 1–4 (from 1.72 cm and 25.9°
/// away). Measured: 0.017, 0.011, 0.019, 0.034 cm and 0.19, 0.22, 0.32,
/// 0.43° (`docs/bmode.md`).
#[test]
fn task2_on_speckled_frames_reaches_the_goal() {
    assert_median_within_goal("task2-bmode.toml", 4);
}

/// The linear probe, phantoms 1–8: medians 0.016 cm and 0.34°, all eight
/// within the goal.
#[test]
#[ignore = "the whole phantom study (about a minute): .ci/run runs it"]
fn task2_on_speckled_frames_reaches_the_goal_on_eight_phantoms() {
    assert_median_within_goal("task2-bmode.toml", 8);
}

/// The curvilinear probe (`task2-bmode-convex.toml`), phantoms 1–3:
/// 0.014, 0.004, 0.018 cm and 0.27, 0.19, 0.21°.
#[test]
fn task2_on_convex_probe_frames_settles() {
    assert_median_within_goal("task2-bmode-convex.toml", 3);
}

/// The curvilinear probe, phantoms 1–5: medians 0.011 cm and 0.21°, all
/// five within the goal.
#[test]
#[ignore = "the whole phantom study (about a minute): .ci/run runs it"]
fn task2_on_convex_probe_frames_settles_on_five_phantoms() {
    assert_median_within_goal("task2-bmode-convex.toml", 5);
}

/// A frame in which tracking finds too few edges is a dropped frame, not
/// the end of the run: the servo coasts along its exploration (or holds)
/// and tracking starts again from the operator's point. Random-view
/// sample 156 on the linear probe with the recommended method finds 8 of
/// 20 edges at step 90 of its exploration.
#[test]
fn a_frame_with_too_few_edges_is_dropped_and_the_run_goes_on() {
    use sonoservo_sim::random_views::{RandomViewSpec, random_views, scenario_for};
    let views = random_views(&RandomViewSpec::default()).expect("the sweep's samples");
    let base = Scenario::builtin("task2-bmode.toml")
        .expect("built-in scenario")
        .recommended();
    let s = scenario_for(&base, &views[156]);
    let mut steps = Vec::new();
    let run = sonoservo_sim::run_until(&s, |r| {
        steps.push(r.iteration);
        r.iteration < 120
    })
    .expect("the scenario runs");
    assert_eq!(run.outcome, Outcome::Interrupted, "{:?}", run.outcome);
    // Every step has its record, the dropped frame's among them.
    assert_eq!(steps, (0..=120).collect::<Vec<_>>());
}
