//! The Monte-Carlo sweep of the convergence basin, small.

use sonoservo_sim::Scenario;

use sonoservo_sim::sweep::{
    Class, SweepSpec, counts, csv, rate_by_size, starts, success_rate, sweep,
};

#[test]
fn sweep_is_reproducible_and_classifies_every_start() {
    let spec = SweepSpec {
        starts: 12,
        max_translation: 0.02,
        max_rotation: 20f64.to_radians(),
        seed: 3,
    };
    let a = starts(&spec);
    assert_eq!(a, starts(&spec), "starts are seeded");
    assert!(
        a.iter()
            .all(|s| s.translation <= 0.02 && s.rotation <= 20f64.to_radians() + 1e-12)
    );
    let base = Scenario::builtin("task1-esm.toml").unwrap();
    let results = sweep(&base, &a).unwrap();
    assert_eq!(results.len(), 12);
    assert_eq!(counts(&results).iter().map(|c| c.1).sum::<usize>(), 12);
    // bMo known, exact features, small displacements: the ESM law arrives
    // from every start whose plane meets the egg.
    let rate = success_rate(&results);
    assert!(rate >= 0.9, "success {rate}");
    assert!(results.iter().all(|r| r.class != Class::FalseConvergence));
    let table = csv(&results);
    assert_eq!(table.lines().count(), 13);
    let bins = rate_by_size(&results, &spec, 4);
    assert_eq!(
        bins.iter().map(|b| b.2).sum::<usize>(),
        results
            .iter()
            .filter(|r| r.class != Class::PlaneMisses)
            .count()
    );
    assert_eq!(sweep(&base, &a).unwrap(), results, "runs are deterministic");
}

/// The basin target on the paper's view: ESM with the task-2 estimate error and on-line
/// estimation (contour residuals, predicted features, the section guard
/// of task3-robust.toml, no noise) arrives from ≥ 99 % of the starts (up
/// to 2 cm and 20°) whose plane meets the egg. Four seeds of 200 starts:
/// one seed's rate moves by a start or two with any rounding change (the
/// runs are chaotic), so the target is checked on 793 valid starts, not
/// 198. Measured: seeds 1–4 give 98.99, 100, 98.99 and 98.48 %, 99.12 % in
/// all.
#[test]
fn the_robust_method_arrives_from_99_percent_of_the_basin() {
    let mut sc = Scenario::builtin("task3-robust.toml").unwrap();
    sc.control.max_iterations = std::num::NonZeroUsize::new(1000).unwrap();
    if let sonoservo_sim::scenario::MeasurementSpec::NoisyContour { noise_px, .. } =
        &mut sc.measurement
    {
        *noise_px = 0.0;
    }
    assert!(sc.section_guard().is_some());
    let mut all = Vec::new();
    for seed in 1..=4 {
        let spec = SweepSpec {
            starts: 200,
            max_translation: 0.02,
            max_rotation: 20f64.to_radians(),
            seed,
        };
        let results = sweep(&sc, &starts(&spec)).unwrap();
        println!("seed {seed}: {:?}", counts(&results));
        all.extend(results);
    }
    let rate = success_rate(&all);
    println!("all: {:?}, success {rate}", counts(&all));
    assert!(rate >= 0.99, "success {rate}");
    assert!(all.iter().all(|r| r.class != Class::FalseConvergence));
}

/// The sweep over random eggs and views: reproducible, every sample
/// classified, and with the safe defaults no commanded twist above the
/// limits in any run (the limit-violation class stays empty), while the
/// paper's unlimited servo does exceed them on some samples.
#[test]
fn random_views_are_reproducible_and_the_safe_defaults_hold_every_twist() {
    use sonoservo_sim::random_views::{RandomViewSpec, counts, random_views, sweep_views};
    let spec = RandomViewSpec {
        samples: 24,
        seed: 5,
        ..RandomViewSpec::default()
    };
    let views = random_views(&spec).unwrap();
    let paper = Scenario::builtin("task1-esm.toml").unwrap();
    let mut safe = paper.clone();
    safe.control.limits = None;
    safe.control.acceleration = None;
    let limits = safe.saturation();
    assert!(limits.is_limited());
    let a = sweep_views(&safe, &views, &|_| {}).unwrap();
    // Bit for bit (NaN final errors of plane misses compared as bits).
    let key = |r: &sonoservo_sim::random_views::ViewResult| {
        (
            r.class,
            r.iterations,
            r.final_translation_error.to_bits(),
            r.peak_angular.to_bits(),
        )
    };
    let again = sweep_views(&safe, &views, &|_| {}).unwrap();
    assert!(a.iter().map(key).eq(again.iter().map(key)), "deterministic");
    assert_eq!(counts(&a).iter().map(|c| c.1).sum::<usize>(), 24);
    assert!(a.iter().all(|r| r.class != Class::LimitViolation));
    assert!(
        a.iter()
            .all(|r| r.peak_linear <= limits.max_linear_norm * (1.0 + 1e-12))
    );
    assert!(
        a.iter()
            .all(|r| r.peak_angular <= limits.max_angular_norm * (1.0 + 1e-12))
    );
    assert!(
        a.iter().filter(|r| r.class.arrived()).count() >= 12,
        "{:?}",
        counts(&a)
    );
    let p = sweep_views(&paper, &views, &|_| {}).unwrap();
    assert!(p.iter().any(|r| r.peak_linear > limits.max_linear_norm));
    // The end against the desired view turned about the egg's axis: the
    // search includes no turn, so it is never farther than the plain end
    // (errors weighed by the tolerance); it is there for every run.
    let arrival = safe.arrival();
    for r in &a {
        let Some((t, _)) = r.turned else {
            assert_eq!(r.class, Class::PlaneMisses);
            continue;
        };
        let weigh = |dt: f64, dr: f64| f64::max(dt / arrival.0, dr / arrival.1);
        assert!(
            weigh(t.translation_error, t.rotation_error)
                <= weigh(r.final_translation_error, r.final_rotation_error) + 1e-9,
            "{r:?}"
        );
    }
}

/// The planned path (the default strategy) against the paper's direct law
/// on the same 50 random views (seed 1, starts up to 2 cm and 20°, the
/// safe limits on both), and the recommended on-line configuration with
/// and without ±1 px noise. Measured on these 50: `bMo` known, the path
/// arrives from every valid sample (sample 12's path crosses `a30 ≈ 0`)
/// and the direct law from 81 %. The full 200-sample table:
/// `docs/robustness.md` §6.
#[test]
fn the_planned_path_arrives_where_the_direct_law_does_not() {
    use sonoservo_sim::random_views::{RandomViewSpec, random_views, success_rate, sweep_views};
    use sonoservo_sim::scenario::StrategyName;
    let views = random_views(&RandomViewSpec {
        samples: 50,
        ..RandomViewSpec::default()
    })
    .unwrap();
    let load = |file: &str| {
        let mut s = Scenario::builtin(file).unwrap();
        s.control.limits = None;
        s.control.acceleration = None;
        s.control.max_iterations = std::num::NonZeroUsize::new(1000).unwrap();
        s
    };
    let direct = load("task1-esm.toml");
    let mut path = direct.clone();
    path.control.strategy = Some(StrategyName::PlannedPath);
    let rate = |s: &Scenario| success_rate(&sweep_views(s, &views, &|_| {}).unwrap());
    let (d, p) = (rate(&direct), rate(&path));
    println!("bMo known: direct {d}, planned path {p}");
    assert!(p >= 0.97 && p > d, "planned path {p}, direct {d}");

    // The recommended configuration: task3-robust.toml with every key that
    // chooses the method left out (`Scenario::recommended`).
    let noisy = load("task3-robust.toml").recommended();
    let mut exact = noisy.clone();
    if let sonoservo_sim::scenario::MeasurementSpec::NoisyContour { noise_px, .. } =
        &mut exact.measurement
    {
        *noise_px = 0.0;
    }
    let (o, n) = (rate(&exact), rate(&noisy));
    println!("recommended, on line: exact {o}, ±1 px {n}");
    // Measured on these 50: every valid sample arrives without noise, all
    // but one with ±1 px (sample 16, 0.84° off at the iteration limit);
    // the goals are 99 % and 98 % on 200 (docs/robustness.md §6), here
    // with a margin of one failure more.
    assert!(o >= 0.97, "on line, exact: {o}");
    assert!(n >= 0.95, "on line, ±1 px: {n}");
}
