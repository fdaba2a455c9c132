//! `sonoservo sweep --random-views`: the basin over random eggs, desired
//! views, object poses, starts and initial estimates.

use std::fmt::Write as _;
use std::num::NonZeroUsize;
use std::path::PathBuf;

use sonoservo_sim::Scenario;
use sonoservo_sim::random_views::{RandomViewSpec, StudyFile, csv, random_views, sweep_views};
use sonoservo_sim::scenario::MeasurementSpec;
use sonoservo_sim::sweep::Class;
use sonoservo_sim::sweep::shard::{Manifest, Shard, Table};

use crate::progress::Progress;
use crate::sweep::{percent_series, scenario, write_outputs};

/// The study's settings (from the sweep's flags or a study file).
pub(crate) struct ViewArgs {
    pub(crate) samples: usize,
    pub(crate) max_translation: f64,
    pub(crate) max_rotation: f64,
    pub(crate) seed: u64,
    pub(crate) iterations: Option<usize>,
    pub(crate) measurement: crate::sweep::Measurement,
    pub(crate) linearised: Option<crate::sweep::Switch>,
    /// Frames of scatterers at points of this cell edge, mm.
    pub(crate) point_scatterers: Option<f64>,
    pub(crate) out: PathBuf,
    pub(crate) study: Option<PathBuf>,
    pub(crate) shard: Shard,
}

/// The safe defaults in place of a shipped scenario's `"none"`.
fn safe(mut s: Scenario) -> Scenario {
    s.control.limits = None;
    s.control.acceleration = None;
    s
}

/// The safe defaults without the watchdog's velocity test: the limits
/// alone keep the twist bounded, so this shows what that stop costs.
fn limits_only(s: Scenario) -> Scenario {
    let mut s = safe(s);
    s.control.watchdog = Some(sonoservo_control::Watchdog {
        max_overshoot: f64::INFINITY,
        ..sonoservo_control::Watchdog::default()
    });
    s
}

/// The safe defaults and the planned path.
fn path(s: Scenario) -> Scenario {
    let mut s = safe(s);
    s.control.strategy = Some(sonoservo_sim::scenario::StrategyName::PlannedPath);
    s
}

/// The planned path with 10 keyframes 1 mm or 1° apart in the estimator's
/// window (views spread along the path observe `bMo` better than two
/// consecutive frames) and the estimator's restarts, each keyframe its
/// last image.
fn path_keyframes(s: Scenario) -> Scenario {
    let mut s = path(s);
    // The recommended restarts of the contour estimator (the shipped
    // robust scenario opts out of them).
    s.estimation.multi_start = None;
    s.estimation.keyframe_average = Some(false);
    s.estimation.window = Some(NonZeroUsize::new(10).unwrap_or(NonZeroUsize::MIN));
    s.estimation.keyframes = Some(sonoservo_sim::scenario::OrNone::Some(
        sonoservo_sim::scenario::ArrivalSpec {
            translation: sonoservo_sim::scenario::Positive(0.1),
            rotation: sonoservo_sim::scenario::Positive(1.0),
        },
    ));
    s
}

fn without_noise(mut s: Scenario) -> Scenario {
    if let MeasurementSpec::NoisyContour { noise_px, .. } = &mut s.measurement {
        *noise_px = 0.0;
    }
    s
}

/// The configurations: the paper's laws and estimator as shipped
/// (unlimited), and the robust estimator with and without the safe
/// defaults, with exact and with ±1 px contours.
fn configs(iterations: usize) -> Result<Vec<(String, Scenario)>, String> {
    let it = NonZeroUsize::new(iterations).ok_or("--iterations must be at least 1")?;
    let robust = scenario("task3-robust.toml")?;
    let list = vec![
        ("paper-esm-known", scenario("task1-esm.toml")?),
        ("paper-classical-known", scenario("task1-classical.toml")?),
        ("esm-known-safe", safe(scenario("task1-esm.toml")?)),
        (
            "esm-known-limits-only",
            limits_only(scenario("task1-esm.toml")?),
        ),
        ("esm-known-path", path(scenario("task1-esm.toml")?)),
        ("paper-esm-online", scenario("task2-esm-estimation.toml")?),
        ("robust-online", without_noise(robust.clone())),
        ("robust-online-safe", safe(without_noise(robust.clone()))),
        (
            "robust-online-limits",
            limits_only(without_noise(robust.clone())),
        ),
        ("robust-online-path", path(without_noise(robust.clone()))),
        (
            "robust-online-path-kf",
            path_keyframes(without_noise(robust.clone())),
        ),
        (
            "robust-online-recommended",
            without_noise(robust.clone()).recommended(),
        ),
        ("robust-noise", robust.clone()),
        ("robust-noise-safe", safe(robust.clone())),
        ("robust-noise-limits", limits_only(robust.clone())),
        ("robust-noise-path", path(robust.clone())),
        ("robust-noise-path-kf", path_keyframes(robust.clone())),
        ("robust-noise-recommended", robust.recommended()),
    ];
    Ok(list
        .into_iter()
        .map(|(n, mut s)| {
            s.control.max_iterations = it;
            (n.to_string(), s)
        })
        .collect())
}

/// Runs every configuration on the same samples; writes a CSV per
/// configuration and the table.
pub(crate) fn run(args: ViewArgs) -> Result<(), String> {
    let (spec, iterations) = match &args.study {
        Some(f) => {
            let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
            let (spec, it) =
                StudyFile::parse(&f.display().to_string(), &text).map_err(|e| e.to_string())?;
            (spec, it.or(args.iterations))
        }
        None => (
            RandomViewSpec {
                samples: args.samples,
                seed: args.seed,
                max_translation: args.max_translation * 0.01,
                max_rotation: args.max_rotation.to_radians(),
                ..RandomViewSpec::default()
            },
            args.iterations,
        ),
    };
    spec.validate()?;
    let views = random_views(&spec).map_err(|e| e.to_string())?;
    let redraws: usize = views.iter().map(|v| v.redraws).sum();
    let views: Vec<_> = views
        .into_iter()
        .filter(|v| args.shard.contains(v.index))
        .collect();
    let dir = args.out.join("sweep-views");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut tables = Vec::new();
    let (configs, iterations) = crate::sweep::chosen(
        args.measurement,
        iterations,
        (args.linearised, args.point_scatterers),
        configs,
    )?;
    for (name, sc) in configs {
        let t = std::time::Instant::now();
        let progress = Progress::new(&name, views.len() as u64, u64::MAX);
        let results = sweep_views(&sc, &views, &|_| progress.inc()).map_err(|e| e.to_string())?;
        progress.finish(&format!("{:.1} s", t.elapsed().as_secs_f64()));
        tables.push(crate::sweep::written(&dir, name, &csv(&results))?);
    }
    let manifest = Manifest {
        kind: "random-views".into(),
        study: serde_json::json!({ "spec": spec, "iterations": iterations, "redraws": redraws }),
        samples: spec.samples,
        shard: args.shard,
        configs: tables.iter().map(|(n, _)| n.clone()).collect(),
    };
    crate::sweep::finish(&dir, &manifest, &tables)
}

/// The whole study's table and plot from its configurations' rows.
pub(crate) fn report(
    dir: &std::path::Path,
    spec: &RandomViewSpec,
    iterations: usize,
    redraws: usize,
    tables: &[(String, Table)],
) -> Result<(), String> {
    let mut table = format!(
        "{} random eggs and views (seed {}, {} views refused and drawn again), starts up to {} cm and {:.1} deg, initial estimates up to {:.2} cm and {:.1} deg off, {} steps\n\n{:<26} {:>8} {:>8}",
        spec.samples,
        spec.seed,
        redraws,
        spec.max_translation * 100.0,
        spec.max_rotation.to_degrees(),
        spec.estimate_translation * 100.0,
        spec.estimate_rotation.to_degrees(),
        iterations,
        "configuration",
        "success",
        "w/ turn"
    );
    for c in Class::ALL {
        let _ = write!(table, " {:>9}", short(c));
    }
    let _ = writeln!(table, " {:>9} {:>9}", "peak cm/s", "peak °/s");
    let mut series = Vec::new();
    for (name, t) in tables {
        let _ = write!(table, "{name:<26} {:>7.1}%", t.success_rate() * 100.0);
        match t.success_up_to_unseen_turn() {
            Some(r) => write!(table, " {:>7.1}%", r * 100.0),
            None => write!(table, " {:>8}", "-"),
        }
        .map_err(|e| e.to_string())?;
        for (_, n) in t.counts() {
            let _ = write!(table, " {n:>9}");
        }
        let bins = t.rate_by_size(spec.max_translation, spec.max_rotation, 5);
        series.push(percent_series(name.clone(), &bins));
        let (lin, ang) = t.peaks();
        let _ = writeln!(table, " {:>9.2} {:>9.1}", lin * 100.0, ang.to_degrees());
    }
    let _ = write!(
        table,
        "\nsuccess = converged or settled within 0.05 cm and 0.5 deg, over the samples whose initial plane meets the egg\n\
         w/ turn = the same, or within them of the desired view turned about the egg's axis by a turn that moves \
         the section in the image by at most {:.2} mm: an end the image cannot tell from the desired view\n",
        sonoservo_sim::turn::UNSEEN_SECTION_CHANGE * 1e3
    );
    table.push_str(
        "conv/settl/miss/lost/false/iter/limit/safe/fail: converged, settled, initial plane misses, section lost, \
         false convergence, iteration limit, limit violation, safe stop (watchdog), other failure\n",
    );
    write_outputs(
        dir,
        [
            "Success rate on random views against the start's size",
            "relative start size max(|t|/T, angle/R)",
            "samples that arrive (%)",
        ],
        series,
        &table,
    )
}

fn short(c: Class) -> &'static str {
    match c {
        Class::Converged => "conv",
        Class::Settled => "settl",
        Class::PlaneMisses => "miss",
        Class::SectionLost => "lost",
        Class::FalseConvergence => "false",
        Class::NotArrived => "iter",
        Class::LimitViolation => "limit",
        Class::SafeStop => "safe",
        Class::Failed => "fail",
    }
}
