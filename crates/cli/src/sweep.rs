//! `sonoservo sweep`: the convergence basin by Monte Carlo.

use std::fmt::Write as _;
use std::num::NonZeroUsize;
use std::path::PathBuf;

use sonoservo_sim::Scenario;
use sonoservo_sim::report::{Series, line_plot_svg, write_atomic};
use sonoservo_sim::scenario::{Law, MeasurementSpec, Positive};
use sonoservo_sim::sweep::shard::{Manifest, Shard, Table};
use sonoservo_sim::sweep::{Class, SweepSpec, csv, starts, sweep_with_progress};

use crate::args::{at_least_one, positive};
use crate::progress::Progress;

/// `sonoservo sweep`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct SweepArgs {
    /// Random starts (displacements D, magnitude and direction uniform).
    #[arg(long, default_value = "200", value_parser = at_least_one)]
    starts: usize,
    /// Largest translation of a start, cm.
    #[arg(long, default_value = "2", value_parser = positive, value_name = "CM")]
    max_translation: f64,
    /// Largest rotation of a start, degrees.
    #[arg(long, default_value = "20", value_parser = positive, value_name = "DEG")]
    max_rotation: f64,
    /// Seed of the starts.
    #[arg(long, default_value = "1")]
    seed: u64,
    /// Steps of the law per run, after the exploration's when a
    /// configuration explores (default 1000; with --measurement bmode, the
    /// image scenarios' own 300).
    #[arg(long, value_parser = at_least_one)]
    iterations: Option<usize>,
    /// What the servo sees: contours from the geometry (the default
    /// configurations) or synthesised B-mode frames (task2-bmode.toml and
    /// task2-bmode-convex.toml, each from the same starts).
    #[arg(long, value_enum, default_value_t = Measurement::Contours)]
    measurement: Measurement,
    /// The output directory (results in DIR/sweep, or DIR/sweep-views).
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Random eggs, desired views, object poses and initial estimates too,
    /// not only random starts from the paper's view (--starts samples).
    #[arg(long)]
    random_views: bool,
    /// With --random-views: the study from a TOML file (units stated; see
    /// `sonoservo_sim::random_views::StudyFile`); it replaces --starts,
    /// --seed, --max-translation, --max-rotation and, if it says,
    /// --iterations.
    #[arg(long, value_name = "FILE.toml", requires = "random_views")]
    study: Option<PathBuf>,
    /// A moments scenario (`method = "moments"`, e.g.
    /// scenarios/moments-harmonic.toml) run from every start instead of the
    /// egg configurations; its own steps unless --iterations (results in
    /// DIR/sweep-moments).
    #[arg(long, value_name = "FILE.toml", conflicts_with_all = ["random_views", "measurement"])]
    moments: Option<PathBuf>,
    /// Run only shard K of N (samples K-1, K-1+N, ...): a batch array job's
    /// part; `sonoservo sweep merge` makes the study's outputs from all N.
    #[arg(long, value_name = "K/N")]
    shard: Option<Shard>,
    /// Every configuration whose estimator has contour residuals with the
    /// older views of its window as one quadratic (on) or every view
    /// solved (off), as `estimation.linearised` says in a file; a
    /// configuration this changes gains `-linearised` or `-full-window` in
    /// its name. Absent: each configuration's own (on when it explores).
    #[arg(long, value_enum, conflicts_with = "moments")]
    linearised: Option<Switch>,
    /// With --measurement bmode: frames of scatterers at points, one per
    /// cube of this edge (mm, 0.1 to 1), whose speckle stays correlated
    /// over the slice's thickness and under sub-pixel motion as a
    /// scanner's does (docs/bmode.md, "Scatterers at points"); about 12
    /// times the lattice's (the default) cost. Configurations gain
    /// `-points`.
    #[arg(long, value_name = "MM", value_parser = positive, conflicts_with = "moments")]
    point_scatterers: Option<f64>,
    #[command(subcommand)]
    command: Option<SweepCommand>,
}

/// What the swept servos see.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Measurement {
    /// Contours from the geometry, exact or noisy, as each configuration
    /// says.
    Contours,
    /// Synthesised B-mode frames, linear and convex probes: the contour
    /// tracked in each frame, as in `sonoservo run
    /// scenarios/task2-bmode.toml`.
    Bmode,
}

/// A switch given on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Switch {
    /// On, whatever the configuration says.
    On,
    /// Off, whatever the configuration says.
    Off,
}

/// A sweep's configurations: (name, scenario).
pub(crate) type Configs = Vec<(String, Scenario)>;

/// The configurations for what the servos see: the contour ones
/// (`contours(steps)`, 1000 steps unless given) or the image ones; and the
/// most steps any of them runs (the study's record).
pub(crate) fn chosen(
    measurement: Measurement,
    iterations: Option<usize>,
    (linearised, point_scatterers): (Option<Switch>, Option<f64>),
    contours: impl FnOnce(usize) -> Result<Configs, String>,
) -> Result<(Configs, usize), String> {
    let mut configs = match measurement {
        Measurement::Contours => contours(iterations.unwrap_or(DEFAULT_ITERATIONS))?,
        Measurement::Bmode => bmode_configs(iterations)?,
    };
    if let Some(mm) = point_scatterers {
        if measurement != Measurement::Bmode {
            return Err("--point-scatterers needs --measurement bmode".into());
        }
        if !(0.1..=1.0).contains(&mm) {
            return Err(format!(
                "--point-scatterers {mm}: from 0.1 mm (a frame's cells grow as the \
                 spacing's -3rd power) to 1 mm (no longer fully developed speckle)"
            ));
        }
        for (name, s) in &mut configs {
            if let MeasurementSpec::Bmode {
                point_scatterers, ..
            } = &mut s.measurement
            {
                let unit = s.units.length.metres();
                *point_scatterers = Some(Positive(mm * 1e-3 / unit));
                name.push_str("-points");
            }
        }
    }
    if let Some(switch) = linearised {
        for (name, s) in &mut configs {
            let before = s.linearised().is_some();
            s.estimation.linearised = Some(switch == Switch::On);
            match (before, s.linearised().is_some()) {
                (false, true) => name.push_str("-linearised"),
                (true, false) => name.push_str("-full-window"),
                _ => {}
            }
        }
    }
    let most = configs.iter().map(|(_, s)| s.steps()).max().unwrap_or(0);
    Ok((configs, most))
}

/// The image scenarios, each run on every sample: as shipped and with the
/// recommended method, the steps given or their own.
fn bmode_configs(iterations: Option<usize>) -> Result<Configs, String> {
    let mut list = Vec::new();
    for (name, file) in [
        ("bmode-linear", "task2-bmode.toml"),
        ("bmode-convex", "task2-bmode-convex.toml"),
    ] {
        let mut s = scenario(file)?;
        if let Some(n) = iterations {
            s.control.max_iterations =
                NonZeroUsize::new(n).ok_or("--iterations must be at least 1")?;
        }
        list.push((name.to_string(), s));
    }
    // The same with the recommended method (`Scenario::recommended`: the
    // planned path, the default limits and the estimator's averaged
    // keyframes and restarts).
    let recommended: Vec<_> = list
        .iter()
        .map(|(n, s)| (format!("{n}-recommended"), s.clone().recommended()))
        .collect();
    list.extend(recommended);
    Ok(list)
}

#[derive(Debug, clap::Subcommand)]
pub(crate) enum SweepCommand {
    /// The outputs of one sweep from its shards' output directories (each
    /// the --out of a `sweep --shard K/N`), checked to be the whole study.
    Merge {
        /// The shards' output directories.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where the merged outputs go (DIR/sweep, DIR/sweep-views or
        /// DIR/sweep-moments).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
}

/// Control steps per run unless said otherwise.
const DEFAULT_ITERATIONS: usize = 1000;

pub(crate) fn scenario(file: &str) -> Result<Scenario, String> {
    Scenario::builtin(file).map_err(|e| e.to_string())
}

/// The configurations compared: (name, scenario). The first is the
/// paper's estimator with the task-2 estimate error; the others change one
/// thing each.
fn configs(iterations: usize) -> Result<Vec<(String, Scenario)>, String> {
    let it = NonZeroUsize::new(iterations).ok_or("--iterations must be at least 1")?;
    let task2 = scenario("task2-esm-estimation.toml")?;
    let mut esm = task2.clone();
    esm.control.max_iterations = it;
    let mut known = esm.clone();
    known.estimation.online = Some(false);
    let mut classical = esm.clone();
    classical.control.law = Law::Classical;
    let mut paper_noise = scenario("task3-noise.toml")?;
    paper_noise.control.max_iterations = it;
    let mut robust = scenario("task3-robust.toml")?;
    robust.control.max_iterations = it;
    let mut esm_marquardt = esm.clone();
    esm_marquardt.estimation.damping = Some(sonoservo_estimation::Damping::Marquardt);
    let mut contour_exact = robust.clone();
    if let sonoservo_sim::scenario::MeasurementSpec::NoisyContour { noise_px, .. } =
        &mut contour_exact.measurement
    {
        *noise_px = 0.0;
    }
    let mut esm_w10 = esm.clone();
    esm_w10.estimation.window = Some(NonZeroUsize::new(10).ok_or("10")?);
    // Keyframes 1 mm or 1 degree apart (task2-bmode.toml's choice).
    let keyframes = |mut s: Scenario, window: usize| -> Result<Scenario, String> {
        s.estimation.window = Some(NonZeroUsize::new(window).ok_or("window")?);
        s.estimation.keyframes = Some(sonoservo_sim::scenario::OrNone::Some(
            sonoservo_sim::scenario::ArrivalSpec {
                translation: sonoservo_sim::scenario::Positive(0.1),
                rotation: sonoservo_sim::scenario::Positive(1.0),
            },
        ));
        Ok(s)
    };
    let contour_keyframes = keyframes(contour_exact.clone(), 10)?;
    let mut contour_no_guard = contour_exact.clone();
    contour_no_guard.control.section_guard = Some(sonoservo_sim::scenario::OrNone::None);
    let robust_keyframes = keyframes(robust.clone(), 10)?;
    Ok(vec![
        ("esm-online".into(), esm),
        ("esm-known-bMo".into(), known),
        ("classical-online".into(), classical),
        ("noise-paper-method".into(), paper_noise),
        ("noise-robust".into(), robust),
        ("esm-online-marquardt".into(), esm_marquardt),
        ("esm-online-window10".into(), esm_w10),
        ("esm-online-contour".into(), contour_exact),
        ("contour-keyframes".into(), contour_keyframes),
        ("contour-no-guard".into(), contour_no_guard),
        ("noise-robust-keyframes".into(), robust_keyframes),
    ])
}

/// Runs every configuration from the same starts (this shard's); writes
/// the CSVs, and for the whole study the plot and the table.
pub(crate) fn run(args: SweepArgs) -> Result<(), String> {
    if let Some(SweepCommand::Merge { dirs, out }) = args.command {
        return merge(&dirs, &out);
    }
    if args.random_views {
        return crate::sweep_views::run(args.into());
    }
    let spec = SweepSpec {
        starts: args.starts,
        max_translation: args.max_translation * 0.01,
        max_rotation: args.max_rotation.to_radians(),
        seed: args.seed,
    };
    let out = args.out;
    let shard = args.shard.unwrap_or(Shard::ALL);
    if let Some(file) = &args.moments {
        return moments(file, &spec, args.iterations, shard, &out);
    }
    let (configs, iterations) = chosen(
        args.measurement,
        args.iterations,
        (args.linearised, args.point_scatterers),
        configs,
    )?;
    let dir = out.join("sweep");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let starts: Vec<_> = starts(&spec)
        .into_iter()
        .filter(|s| shard.contains(s.index))
        .collect();
    let mut tables = Vec::new();
    for (name, sc) in configs {
        let t = std::time::Instant::now();
        let progress = Progress::new(&name, starts.len() as u64, u64::MAX);
        let results =
            sweep_with_progress(&sc, &starts, &|_| progress.inc()).map_err(|e| e.to_string())?;
        progress.finish(&format!("{:.1} s", t.elapsed().as_secs_f64()));
        tables.push(written(&dir, name, &csv(&results))?);
    }
    let manifest = Manifest {
        kind: "starts".into(),
        study: serde_json::json!({ "spec": spec, "iterations": iterations }),
        samples: spec.starts,
        shard,
        configs: tables.iter().map(|(n, _)| n.clone()).collect(),
    };
    finish(&dir, &manifest, &tables)
}

/// `sweep --moments FILE`: the scenario from this shard's starts.
fn moments(
    file: &std::path::Path,
    spec: &SweepSpec,
    iterations: Option<usize>,
    shard: Shard,
    out: &std::path::Path,
) -> Result<(), String> {
    use sonoservo_sim::moments::{MomentsScenario, sweep::sweep_moments};
    let mut sc = MomentsScenario::load(file).map_err(|e| format!("--moments: {e}"))?;
    if let Some(n) = iterations {
        sc.control.iterations = n;
    }
    let body = sc.object(file.parent()).map_err(|e| e.to_string())?;
    let dir = out.join("sweep-moments");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let starts: Vec<_> = starts(spec)
        .into_iter()
        .filter(|s| shard.contains(s.index))
        .collect();
    let t = std::time::Instant::now();
    let progress = Progress::new(&sc.name, starts.len() as u64, u64::MAX);
    let results =
        sweep_moments(&sc, &body, &starts, &|_| progress.inc()).map_err(|e| e.to_string())?;
    progress.finish(&format!("{:.1} s", t.elapsed().as_secs_f64()));
    let tables = vec![written(&dir, sc.name.clone(), &csv(&results))?];
    let manifest = Manifest {
        kind: "moments".into(),
        // The whole scenario: shards of different scenarios do not merge.
        study: serde_json::json!({ "spec": spec, "iterations": sc.control.iterations, "scenario": sc }),
        samples: spec.starts,
        shard,
        configs: tables.iter().map(|(n, _)| n.clone()).collect(),
    };
    finish(&dir, &manifest, &tables)
}

/// A configuration's CSV written into `dir`, and its rows read back (the
/// tables and plots are made from the rows, merged or not).
pub(crate) fn written(
    dir: &std::path::Path,
    name: String,
    text: &str,
) -> Result<(String, Table), String> {
    write_atomic(&dir.join(format!("{name}.csv")), text.as_bytes()).map_err(|e| e.to_string())?;
    Ok((
        name,
        Table::parse("sweep", text).map_err(|e| e.to_string())?,
    ))
}

/// A shard's manifest, or the whole study's table and plot.
pub(crate) fn finish(
    dir: &std::path::Path,
    manifest: &Manifest,
    tables: &[(String, Table)],
) -> Result<(), String> {
    if manifest.shard != Shard::ALL {
        let json = serde_json::to_string_pretty(manifest).map_err(|e| e.to_string())?;
        write_atomic(&dir.join("shard.json"), json.as_bytes()).map_err(|e| e.to_string())?;
        println!(
            "shard {}: {} of {} samples in {}; `sonoservo sweep merge` makes the study's outputs from all {} shards",
            manifest.shard,
            tables.first().map_or(0, |(_, t)| t.rows.len()),
            manifest.samples,
            dir.display(),
            manifest.shard.count
        );
        return Ok(());
    }
    let field = |k: &str| manifest.study.get(k).cloned().unwrap_or_default();
    let iterations = field("iterations").as_u64().unwrap_or(0);
    if manifest.kind == "random-views" {
        let spec = serde_json::from_value(field("spec")).map_err(|e| e.to_string())?;
        let redraws = field("redraws").as_u64().unwrap_or(0) as usize;
        return crate::sweep_views::report(dir, &spec, iterations as usize, redraws, tables);
    }
    let spec: SweepSpec = serde_json::from_value(field("spec")).map_err(|e| e.to_string())?;
    let mut table = format!(
        "{} starts, translation up to {} cm, rotation up to {:.1} deg, seed {}, {} steps\n\n{:<20} {:>9}",
        spec.starts,
        spec.max_translation * 100.0,
        spec.max_rotation.to_degrees(),
        spec.seed,
        iterations,
        "configuration",
        "success"
    );
    for c in Class::ALL {
        let _ = write!(table, " {:>17}", c.name());
    }
    table.push('\n');
    let mut series = Vec::new();
    for (name, t) in tables {
        let _ = write!(table, "{name:<20} {:>8.1}%", t.success_rate() * 100.0);
        for (_, n) in t.counts() {
            let _ = write!(table, " {n:>17}");
        }
        table.push('\n');
        let bins = t.rate_by_size(spec.max_translation, spec.max_rotation, 5);
        series.push(percent_series(name.clone(), &bins));
    }
    let (object, tolerance) = match manifest.kind.as_str() {
        "moments" => ("object", "the scenario's arrival tolerance"),
        _ => ("egg", "0.05 cm and 0.5 deg"),
    };
    let _ = writeln!(
        table,
        "\nsuccess = arrived / starts whose initial plane meets the {object} (within {tolerance})"
    );
    write_outputs(
        dir,
        [
            "Success rate against the displacement size",
            "relative displacement size max(|t|/T, angle/R)",
            "starts that arrive (%)",
        ],
        series,
        &table,
    )
}

/// `sonoservo sweep merge`: the shards' rows as one study's outputs.
fn merge(dirs: &[PathBuf], out: &std::path::Path) -> Result<(), String> {
    // A shard's --out, or the sweep folder inside it.
    let inner: Vec<PathBuf> = dirs
        .iter()
        .map(|d| {
            ["", "sweep-views", "sweep-moments", "sweep"]
                .iter()
                .map(|s| d.join(s))
                .find(|p| p.join("shard.json").is_file())
                .unwrap_or_else(|| d.clone())
        })
        .collect();
    let refs: Vec<&std::path::Path> = inner.iter().map(PathBuf::as_path).collect();
    let (manifest, tables) =
        sonoservo_sim::sweep::shard::merge(&refs).map_err(|e| e.to_string())?;
    let dir = out.join(match manifest.kind.as_str() {
        "random-views" => "sweep-views",
        "moments" => "sweep-moments",
        _ => "sweep",
    });
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for (name, t) in &tables {
        write_atomic(&dir.join(format!("{name}.csv")), t.text().as_bytes())
            .map_err(|e| e.to_string())?;
    }
    finish(&dir, &manifest, &tables)
}

/// A success-rate series for the plot: `(bin centre, rate)` in percent.
pub(crate) fn percent_series(name: String, bins: &[(f64, f64, usize)]) -> Series {
    (
        name,
        bins.iter().map(|(x, r, _)| (*x, r * 100.0)).collect(),
        false,
    )
}

/// Writes a sweep's `success_rate.svg` (title, x and y labels) and
/// `summary.txt` into `dir`, and prints the table.
pub(crate) fn write_outputs(
    dir: &std::path::Path,
    labels: [&str; 3],
    series: Vec<Series>,
    table: &str,
) -> Result<(), String> {
    let svg = line_plot_svg(labels[0], labels[1], labels[2], series);
    write_atomic(&dir.join("success_rate.svg"), svg.as_bytes()).map_err(|e| e.to_string())?;
    write_atomic(&dir.join("summary.txt"), table.as_bytes()).map_err(|e| e.to_string())?;
    println!("\n{table}");
    println!("outputs: {}", dir.display());
    Ok(())
}

impl From<SweepArgs> for crate::sweep_views::ViewArgs {
    fn from(a: SweepArgs) -> Self {
        Self {
            samples: a.starts,
            max_translation: a.max_translation,
            max_rotation: a.max_rotation,
            seed: a.seed,
            iterations: a.iterations,
            measurement: a.measurement,
            linearised: a.linearised,
            point_scatterers: a.point_scatterers,
            out: a.out,
            study: a.study,
            shard: a.shard.unwrap_or(Shard::ALL),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `--linearised` sets every image configuration's switch and names the
    /// ones it changes: the recommended ones linearise by default (they
    /// explore), the shipped ones do not.
    #[test]
    fn the_linearised_switch_names_what_it_changes() {
        let names = |switch| {
            let (configs, _) =
                chosen(Measurement::Bmode, Some(1), (switch, None), configs).unwrap();
            let on: Vec<_> = configs
                .iter()
                .map(|(_, s)| s.linearised().is_some())
                .collect();
            let names: Vec<_> = configs.into_iter().map(|(n, _)| n).collect();
            (names, on)
        };
        let shipped = ["bmode-linear", "bmode-convex"];
        let (n, on) = names(None);
        assert_eq!(n[..2], shipped);
        assert_eq!(
            n[2..],
            ["bmode-linear-recommended", "bmode-convex-recommended"]
        );
        assert_eq!(on, [false, false, true, true]);
        let (n, on) = names(Some(Switch::Off));
        assert_eq!(n[..2], shipped);
        assert_eq!(
            n[2..],
            [
                "bmode-linear-recommended-full-window",
                "bmode-convex-recommended-full-window"
            ]
        );
        assert_eq!(on, [false; 4]);
        let (n, on) = names(Some(Switch::On));
        assert_eq!(
            n[..2],
            ["bmode-linear-linearised", "bmode-convex-linearised"]
        );
        assert_eq!(
            n[2..],
            ["bmode-linear-recommended", "bmode-convex-recommended"]
        );
        assert_eq!(on, [true; 4]);
    }
}
