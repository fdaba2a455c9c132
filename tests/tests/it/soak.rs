//! Runs of any length in bounded memory: the runner keeps a decimated
//! series and running totals (`sonoservo_sim::trace`), never a record per
//! step.

use std::num::NonZeroUsize;

use sonoservo_sim::scenario::{MeasurementSpec, Positive};
use sonoservo_sim::trace::TRACE_CAPACITY;
use sonoservo_sim::{Record, Scenario, run};
use sonoservo_tests::peak_heap;

/// The heap a run may hold at once, whatever its length: the kept records
/// (at most `TRACE_CAPACITY + 1` of about 430 bytes) and the servo's and
/// measurement's buffers. Measured: 1.70 MB for `bMo` known, 2.06 MB on
/// line with the recommended estimator (`cargo test -p sonoservo-tests
/// --test it soak -- --ignored --nocapture`).
const HEAP_BOUND: usize = 4 << 20;

fn scenario(file: &str, steps: usize) -> Scenario {
    let mut s = Scenario::builtin(file).unwrap();
    s.control.max_iterations = NonZeroUsize::new(steps).unwrap();
    // Never converged: the run lasts every step.
    s.control.convergence = Positive(1e-300);
    s
}

/// A run's heap high-water mark.
fn heap_of(s: &Scenario) -> (sonoservo_sim::Run, usize) {
    let (r, peak) = peak_heap(|| run(s, |_| {}).unwrap());
    println!(
        "{}: {} steps, peak heap {peak} bytes, {:.2} µs a step over the first tenth, {:.2} over the last",
        s.name,
        r.tally.iterations,
        r.timing.first_tenth_s * 1e6,
        r.timing.last_tenth_s * 1e6
    );
    (r, peak)
}

#[test]
fn a_long_run_holds_bounded_memory_and_the_summary_of_every_step() {
    let steps = 100_000;
    let s = scenario("task1-esm.toml", steps);
    let (bounded, peak) = heap_of(&s);
    assert_eq!(bounded.tally.iterations, steps);
    assert!(bounded.records.len() <= TRACE_CAPACITY + 1);
    assert!(peak < HEAP_BOUND, "peak heap {peak} bytes");
    // The same run with every record kept by the caller: the summary from
    // the totals is the one from the full series, and the kept records are
    // records of it.
    let mut all: Vec<Record> = Vec::with_capacity(steps);
    let full = run(&s, |r| all.push(*r)).unwrap();
    assert_eq!(full.summary(), bounded.summary());
    let sum = bounded.summary();
    let peak_lin = all
        .iter()
        .map(|r| r.v.fixed_rows::<3>(0).amax())
        .fold(0.0, f64::max);
    let path: f64 = all
        .windows(2)
        .map(|w| (w[1].b_m_s.translation.vector - w[0].b_m_s.translation.vector).norm())
        .sum();
    assert_eq!(sum.iterations, all.len());
    assert_eq!(sum.peak_linear_cm_s, peak_lin * 100.0);
    assert!((bounded.tally.path_length - path).abs() <= 1e-12 * path);
    let last = all.last().unwrap();
    assert_eq!(
        sum.final_translation_error_cm,
        last.pose_translation_error * 100.0
    );
    assert!(bounded.records.iter().all(|r| all[r.iteration] == *r));
    assert_eq!(bounded.records.last(), all.last());
}

/// The soak of CI's long studies: a million steps with exact features
/// (`bMo` known) and an hour of 25 frames a second (90 000 steps) of the
/// recommended on-line estimator under ±1 px noise, each in the same
/// bounded heap.
#[test]
#[ignore = "a long study: about 30 s in release"]
fn a_million_steps_and_an_hour_on_line_in_bounded_memory() {
    let (exact, peak) = heap_of(&scenario("task1-esm.toml", 1_000_000));
    assert_eq!(exact.tally.iterations, 1_000_000);
    assert!(peak < HEAP_BOUND, "peak heap {peak} bytes");
    let mut online = scenario("task3-robust.toml", 90_000);
    // The recommended estimator (keyframes that average their images).
    online.estimation.window = None;
    online.estimation.keyframes = None;
    online.estimation.multi_start = None;
    online.estimation.keyframe_average = None;
    assert!(matches!(
        online.measurement,
        MeasurementSpec::NoisyContour { noise_px, .. } if noise_px == 1.0
    ));
    let (r, peak) = heap_of(&online);
    assert_eq!(r.tally.iterations, 90_000, "{:?}", r.outcome);
    assert!(peak < HEAP_BOUND, "peak heap {peak} bytes");
    assert!(r.outcome.arrived(), "{:?}", r.outcome);
}
