//! `sonoservo run`: scenarios in, logs, plots and a report out.

use std::path::PathBuf;

use sonoservo_sim::{Run, Scenario, report, scenario::builtin};

/// Runs `run` with the arguments after the command name.
pub(crate) fn run(args: &[String]) -> Result<(), String> {
    let mut files = Vec::new();
    let mut out = PathBuf::from("out");
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(it.next().ok_or("--out needs a directory")?),
            s if s.starts_with('-') => {
                return Err(format!("run: unknown option {s:?} (see sonoservo --help)"));
            }
            f => files.push(PathBuf::from(f)),
        }
    }
    let scenarios: Vec<Scenario> = if files.is_empty() {
        builtin()
            .into_iter()
            .map(|(name, text)| Scenario::from_toml(&format!("built-in scenarios/{name}"), text))
            .collect::<Result<_, _>>()
            .map_err(|e| e.to_string())?
    } else {
        files
            .iter()
            .map(|f| Scenario::load(f))
            .collect::<Result<_, _>>()
            .map_err(|e| e.to_string())?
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
        eprint!("{:<24}", sc.name);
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
            if r.iteration > 0 && r.iteration % 250 == 0 {
                eprint!(" {}", r.iteration);
            }
            !interrupted.load(std::sync::atomic::Ordering::SeqCst)
        })
        .map_err(|e| e.to_string())?;
        if let Some(e) = log_error {
            return Err(e);
        }
        report::write_run(&run, &out, true).map_err(|e| e.to_string())?;
        eprintln!(
            " -> {} iterations in {:.0} ms, {}",
            run.records.len(),
            start.elapsed().as_secs_f64() * 1e3,
            folder.display()
        );
        runs.push(run);
    }
    report::write_html(&runs, &out, env!("CARGO_PKG_VERSION")).map_err(|e| e.to_string())?;
    let summaries: Vec<_> = runs.iter().map(Run::summary).collect();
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
