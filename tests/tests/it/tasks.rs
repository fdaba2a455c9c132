//! The paper's tasks 1–3 end to end (scenarios in `scenarios/`).

use sonoservo_sim::{Outcome, Run, Scenario, run, scenario::builtin};

fn scenario(file: &str) -> Scenario {
    Scenario::builtin(file).expect("built-in scenario")
}

fn go(file: &str) -> Run {
    run(&scenario(file), |_| {}).expect("the run starts")
}

#[test]
fn task1_both_laws_converge_as_in_the_paper() {
    let esm = go("task1-esm.toml").summary();
    let classical = go("task1-classical.toml").summary();
    for s in [&esm, &classical] {
        assert_eq!(s.outcome, Outcome::Converged, "{}", s.name);
        assert!(
            s.final_translation_error_cm < 1e-6,
            "{}: {} cm",
            s.name,
            s.final_translation_error_cm
        );
        assert!(
            s.final_rotation_error_deg < 1e-5,
            "{}: {}°",
            s.name,
            s.final_rotation_error_deg
        );
    }
    // Fig. 4: ESM peaks at ≈ 1.2 cm/s, the classical law at ≈ 15 cm/s.
    assert!(
        (esm.peak_linear_cm_s - 1.2).abs() <= 0.1,
        "ESM peak {} cm/s",
        esm.peak_linear_cm_s
    );
    assert!(
        classical.peak_linear_cm_s >= 10.0 * esm.peak_linear_cm_s,
        "classical peak {} vs ESM {}",
        classical.peak_linear_cm_s,
        esm.peak_linear_cm_s
    );
    // ESM: nearly a straight line; classical: a poor 3-D path.
    assert!(esm.path_ratio <= 1.05, "ESM path ratio {}", esm.path_ratio);
    assert!(
        classical.path_ratio > 1.5,
        "classical path ratio {}",
        classical.path_ratio
    );
}

/// The scenario key `estimation.damping_update` reaches the estimator:
/// task 2 with Moré's trust region converges as well, on a path of its own.
#[test]
fn task2_converges_with_the_trust_region() {
    let (name, text) = builtin()
        .into_iter()
        .find(|(n, _)| *n == "task2-esm-estimation.toml")
        .expect("built-in scenario");
    assert!(text.contains("\nwindow = 2"));
    let text = text.replacen(
        "\nwindow = 2",
        "\ndamping_update = \"trust_region\"\nwindow = 2",
        1,
    );
    let trust = run(&Scenario::from_toml(name, &text).expect("valid"), |_| {}).expect("runs");
    let s = trust.summary();
    assert_eq!(s.outcome, Outcome::Converged, "{s:?}");
    assert!(
        s.final_translation_error_cm < 1e-6 && s.final_estimate_error_cm < 1e-6,
        "{s:?}"
    );
    assert_ne!(trust.records, go("task2-esm-estimation.toml").records);
}

#[test]
fn task2_converges_with_online_estimation() {
    let r = go("task2-esm-estimation.toml");
    let s = r.summary();
    assert_eq!(s.outcome, Outcome::Converged);
    assert!(
        s.final_translation_error_cm < 1e-6 && s.final_rotation_error_deg < 1e-5,
        "{s:?}"
    );
    assert!(
        s.final_estimate_error_cm < 1e-6,
        "bMo error {} cm",
        s.final_estimate_error_cm
    );
    assert!(
        s.final_estimate_error_rad < 1e-6,
        "bMo error {} rad",
        s.final_estimate_error_rad
    );
    // The estimate did start wrong.
    let d = (r.b_m_o_initial.translation.vector - r.b_m_o_true.translation.vector).norm();
    assert!(d > 1e-3);
}

#[test]
fn task3_runs_and_reports_honestly() {
    let r = go("task3-noise.toml");
    let s = r.summary();
    assert!(!r.records.is_empty());
    println!("task 3: {:?}", s);
    // Whatever the outcome, a convergence claim must mean the probe arrived.
    if s.outcome == Outcome::Converged {
        assert!(
            s.final_translation_error_cm < 0.05 && s.final_rotation_error_deg < 0.5,
            "{s:?}"
        );
    }
    assert!(s.final_translation_error_cm.is_finite());
}

#[test]
fn runs_are_deterministic() {
    for f in ["task3-noise.toml", "task2-esm-estimation.toml"] {
        let (a, b) = (go(f), go(f));
        assert_eq!(a.records, b.records, "{f}");
        assert_eq!(a.outcome, b.outcome);
    }
}

#[test]
fn scenario_errors_name_the_file_line_and_field() {
    let (_, text) = builtin()
        .into_iter()
        .find(|(n, _)| *n == "task2-esm-estimation.toml")
        .unwrap();
    let cases = [
        (
            text.replace("dt = 0.04", "dt = -0.04"),
            "must be a finite number greater than 0",
            "line",
        ),
        (
            text.replace("gain = 0.64", "gain = 0.64\ngian = 1.0"),
            "gian",
            "line",
        ),
        (
            text.replace("max_iterations = 1500", "max_iterations = 0"),
            "max_iterations",
            "line",
        ),
        (
            text.replace("window = 2 ", "window = \"two\" "),
            "window",
            "line",
        ),
        (
            text.replace("units = { length = \"cm\", angle = \"deg\" }\n", ""),
            "units",
            "",
        ),
        (text.replace("d = 0.7", "d = 2.5"), "field egg", ""),
        (
            text.replace("initial = {", "# initial = {"),
            "estimation.initial",
            "",
        ),
    ];
    for (bad, needle, line) in cases {
        let err = Scenario::from_toml("scenarios/bad.toml", &bad)
            .expect_err(needle)
            .to_string();
        assert!(err.starts_with("scenarios/bad.toml"), "{err}");
        assert!(err.contains(needle), "{needle}: {err}");
        assert!(err.contains(line), "{line}: {err}");
    }
}

#[test]
fn task3_made_robust_arrives_over_ten_seeds() {
    // The 100-seed figure (100 of 100) is in docs/robustness.md with its command.
    let base = scenario("task3-robust.toml");
    for seed in 1..=10 {
        let mut sc = base.clone();
        if let sonoservo_sim::scenario::MeasurementSpec::NoisyContour { seed: s, .. } =
            &mut sc.measurement
        {
            *s = seed;
        }
        let r = run(&sc, |_| {}).expect("starts");
        let m = r.summary();
        assert!(m.outcome.arrived(), "seed {seed}: {m:?}");
        assert!(
            m.final_translation_error_cm < 0.05 && m.final_rotation_error_deg < 0.5,
            "seed {seed}: {m:?}"
        );
    }
}

#[test]
fn the_papers_task3_does_not_arrive_and_says_so() {
    let s = go("task3-noise.toml").summary();
    assert!(!s.outcome.arrived(), "{s:?}");
    assert!(
        matches!(s.outcome, Outcome::IterationLimit | Outcome::Failed(_)),
        "{s:?}"
    );
}
