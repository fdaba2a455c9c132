//! Task 3 studied: the paper's method as specified (20 rays, ±1 px uniform,
//! Gradient-one, 2-image window, ESM), over 100 seeds of task 3, with the
//! failure causes.
//!
//! `cargo run --release -p sonoservo-tests --example task3_baseline [-- SEEDS ITERATIONS WINDOW measured|predicted|contour [RAYS]]`

use sonoservo_sim::scenario::MeasurementSpec;
use sonoservo_sim::{Outcome, Scenario, run};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds: u64 = args.first().and_then(|s| s.parse().ok()).unwrap_or(100);
    let iterations: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(600);
    let window: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
    let predicted = args
        .get(3)
        .is_some_and(|s| s == "predicted" || s == "contour");
    let contour = args.get(3).is_some_and(|s| s == "contour");
    let rays: Option<usize> = args.get(4).and_then(|s| s.parse().ok());
    let base = Scenario::builtin("task3-noise.toml").expect("built in");
    let (mut ok, mut lost, mut diverged, mut stalled, mut other) = (0, 0, 0, 0, 0);
    let mut finals = Vec::new();
    for seed in 1..=seeds {
        let mut sc = base.clone();
        if let MeasurementSpec::NoisyContour {
            seed: s, rays: r, ..
        } = &mut sc.measurement
        {
            *s = seed;
            if let Some(n) = rays.and_then(std::num::NonZeroUsize::new) {
                *r = n;
            }
        }
        sc.control.max_iterations = std::num::NonZeroUsize::new(iterations).expect("non-zero");
        sc.estimation.window = std::num::NonZeroUsize::new(window);
        if predicted {
            sc.control.task_features = Some(sonoservo_control::TaskFeatures::Predicted);
        }
        if contour {
            sc.estimation.residuals = Some(sonoservo_control::Residuals::Contour);
        }
        let r = run(&sc, |_| {}).expect("starts");
        let m = r.summary();
        let initial = r
            .records
            .first()
            .map_or(f64::NAN, |x| x.pose_translation_error * 100.0);
        let class = match &m.outcome {
            Outcome::Failed(why) if why.contains("section lost") => {
                lost += 1;
                "section lost"
            }
            Outcome::Failed(_) => {
                other += 1;
                "step failed"
            }
            o if o.arrived() => {
                ok += 1;
                "arrived"
            }
            Outcome::FalseConvergence => {
                other += 1;
                "false convergence"
            }
            _ if m.final_translation_error_cm > initial => {
                diverged += 1;
                "diverged"
            }
            _ => {
                stalled += 1;
                "not arrived"
            }
        };
        finals.push(m.final_translation_error_cm);
        println!(
            "seed {seed:>3}: {class:<14} after {:>4} steps: {:.3} cm, {:.2} deg, peak {:.1} cm/s{}",
            m.iterations,
            m.final_translation_error_cm,
            m.final_rotation_error_deg,
            m.peak_linear_cm_s,
            match &m.outcome {
                Outcome::Failed(w) => format!(" ({w})"),
                _ => String::new(),
            }
        );
    }
    println!(
        "\n{seeds} seeds, {iterations} steps: arrived {ok} (within 0.05 cm and 0.5 deg), section lost {lost}, diverged {diverged}, not arrived {stalled}, other (false convergence, step failures) {other}"
    );
}
