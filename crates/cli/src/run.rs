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
    let mut runs: Vec<Run> = Vec::new();
    for sc in &scenarios {
        eprint!("{:<24}", sc.name);
        let start = std::time::Instant::now();
        let run = sonoservo_sim::run(sc, |r| {
            if r.iteration > 0 && r.iteration % 250 == 0 {
                eprint!(" {}", r.iteration);
            }
        })
        .map_err(|e| e.to_string())?;
        let folder = report::write_run(&run, &out).map_err(|e| e.to_string())?;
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
    Ok(())
}
