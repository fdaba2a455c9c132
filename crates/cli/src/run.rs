//! `sonoservo run`: scenarios in, logs, plots and a report out.

use std::path::PathBuf;

use sonoservo_sim::moments::MomentsScenario;
use sonoservo_sim::{Run, Scenario, report, scenario::builtin};

use crate::progress::Progress;

/// `sonoservo run`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct RunArgs {
    /// Scenario files (TOML; units stated in each). None: the paper's
    /// built-in scenarios (tasks 1-3, task 3 made robust, task 2 on B-mode
    /// frames of a linear and a convex probe) and the moments method's
    /// (a lesion with exact and estimated normals, a superellipsoid, a
    /// mesh). A file with `method = "moments"` is a moments scenario.
    files: Vec<PathBuf>,
    /// The output directory: a folder per run (log.csv, run.json, SVG
    /// plots) and report.html.
    #[arg(long, default_value = "out")]
    out: PathBuf,
}

impl Default for RunArgs {
    fn default() -> Self {
        Self {
            files: Vec::new(),
            out: PathBuf::from("out"),
        }
    }
}

/// Runs the scenarios and writes their logs and the report.
pub(crate) fn run(args: RunArgs) -> Result<(), String> {
    let RunArgs { files, out } = args;
    // Egg scenarios, and scenarios of the moments method (with the folder
    // a mesh's OBJ path is relative to).
    let mut moment_scenarios: Vec<(MomentsScenario, Option<PathBuf>)> = Vec::new();
    let scenarios: Vec<Scenario> = if files.is_empty() {
        for (name, text) in sonoservo_sim::moments::builtin() {
            let origin = format!("built-in scenarios/{name}");
            let sc = MomentsScenario::from_toml(&origin, text).map_err(|e| e.to_string())?;
            moment_scenarios.push((sc, None));
        }
        builtin()
            .into_iter()
            .map(|(name, text)| Scenario::from_toml(&format!("built-in scenarios/{name}"), text))
            .collect::<Result<_, _>>()
            .map_err(|e| e.to_string())?
    } else {
        let mut eggs = Vec::new();
        for f in &files {
            let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
            if MomentsScenario::is_moments(&text) {
                let sc = MomentsScenario::from_toml(&f.display().to_string(), &text)
                    .map_err(|e| e.to_string())?;
                moment_scenarios.push((sc, f.parent().map(PathBuf::from)));
            } else {
                eggs.push(Scenario::load(f).map_err(|e| e.to_string())?);
            }
        }
        eggs
    };
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    // Ctrl-C ends the current run after its step; its log and report say so.
    let interrupted = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    {
        let flag = interrupted.clone();
        // A second handler cannot be installed; the first one stays in force.
        let _ = ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::SeqCst));
    }
    let mut runs: Vec<Run> = Vec::new();
    for sc in &scenarios {
        if interrupted.load(std::sync::atomic::Ordering::SeqCst) {
            break;
        }
        // A mark every 250 steps, at most 20 marks a run off a terminal.
        let steps = sc.steps() as u64;
        let progress = Progress::new(&sc.name, steps, 250.max(steps.div_ceil(20)));
        let start = std::time::Instant::now();
        let folder = report::run_folder(&out, &sc.name).map_err(|e| e.to_string())?;
        let mut log =
            report::LogWriter::create(&folder.join("log.csv")).map_err(|e| e.to_string())?;
        let mut log_error = None;
        let run = sonoservo_sim::run_until(sc, |r| {
            if let Err(e) = log.push(r) {
                log_error.get_or_insert(e.to_string());
                return false;
            }
            progress.set(r.iteration as u64);
            !interrupted.load(std::sync::atomic::Ordering::SeqCst)
        })
        .map_err(|e| e.to_string())?;
        if let Some(e) = log_error {
            return Err(e);
        }
        report::write_run(&run, &out, true).map_err(|e| e.to_string())?;
        progress.finish(&format!(
            "-> {} iterations in {:.0} ms, {}",
            run.tally.iterations,
            start.elapsed().as_secs_f64() * 1e3,
            folder.display()
        ));
        runs.push(run);
    }
    let mut moment_runs = Vec::new();
    for (sc, folder) in &moment_scenarios {
        if interrupted.load(std::sync::atomic::Ordering::SeqCst) {
            break;
        }
        let start = std::time::Instant::now();
        let run = sonoservo_sim::moments::run_moments(sc, folder.as_deref())
            .map_err(|e| e.to_string())?;
        let dir = run.write(&out).map_err(|e| e.to_string())?;
        eprintln!(
            "{}: -> {} iterations in {:.0} ms, {}",
            sc.name,
            run.records.len(),
            start.elapsed().as_secs_f64() * 1e3,
            dir.display()
        );
        moment_runs.push(run);
    }
    report::write_html_with_moments(&runs, &moment_runs, &out, env!("CARGO_PKG_VERSION"))
        .map_err(|e| e.to_string())?;
    let summaries: Vec<_> = runs
        .iter()
        .map(Run::summary)
        .chain(moment_runs.iter().map(|r| r.summary()))
        .collect();
    println!();
    print!("{}", report::summary_table(&summaries));
    println!();
    println!("report: {}", out.join("report.html").display());
    if interrupted.load(std::sync::atomic::Ordering::SeqCst) {
        return Err(format!(
            "interrupted; the logs and {} are complete up to the last step",
            out.join("report.html").display()
        ));
    }
    Ok(())
}
