//! Project automation: `cargo xtask <command>`.
//!
//! - `tidy`: checks the layering of the workspace (a layer crate depends only
//!   on layers below it) and that every crate inherits the workspace lints.
//! - `fuzz [--cases N] [--seed S]`: the hostile-input properties
//!   (`tests/tests/it/hostile.rs`: geometry, features, fits, scenario files,
//!   image files and raw images)
//!   with N cases each (default 40 000: 200 000 generated inputs over five
//!   properties), from seed
//!   S (default: the clock), in release mode. CI runs them with fewer cases.
//! - `budget`: runs the control-loop benchmarks (criterion, short) and prints
//!   one table: stage, median, share of the 40 ms loop budget (25 fps).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The layers, bottom first. A crate may depend only on crates earlier in
/// this list.
const LAYERS: [&str; 6] = [
    "sonoservo-geometry",
    "sonoservo-features",
    "sonoservo-interaction",
    "sonoservo-estimation",
    "sonoservo-control",
    "sonoservo-sim",
];

/// Crates on top of every layer (they may depend on all of them; no layer may
/// depend on them).
const TOP: [&str; 2] = ["sonoservo", "sonoservo-cli"];

/// Crates above every layer and below the top: the servo node and the
/// simulated scanner over OpenIGTLink (they use the simulator's scenarios
/// and logs; the command line uses them).
const NETWORK: [&str; 1] = ["sonoservo-node"];

/// Crates beside the layers, at the bottom: they depend on no sonoservo
/// crate (the OpenIGTLink codec knows nothing of the servo).
const BESIDE: [&str; 1] = ["sonoservo-igtl"];

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("tidy") => match tidy(&workspace_root()) {
            Ok(n) => {
                println!(
                    "tidy: {n} crates, layering and lints OK; no source file over {MAX_LINES} lines"
                );
                ExitCode::SUCCESS
            }
            Err(problems) => {
                for p in problems {
                    eprintln!("tidy: {p}");
                }
                ExitCode::FAILURE
            }
        },
        Some("fuzz") => fuzz(&args[1..]),
        Some("budget") => budget(),
        _ => {
            eprintln!(
                "usage: cargo xtask tidy | cargo xtask fuzz [--cases N] [--seed S] | cargo xtask budget"
            );
            ExitCode::from(2)
        }
    }
}

fn fuzz(args: &[String]) -> ExitCode {
    let mut cases: u64 = 40_000;
    let mut seed: u64 = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| d.as_secs());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let value = it.next().and_then(|v| v.parse::<u64>().ok());
        match (a.as_str(), value) {
            ("--cases", Some(v)) if v > 0 => cases = v,
            ("--seed", Some(v)) => seed = v,
            _ => {
                eprintln!("usage: cargo xtask fuzz [--cases N] [--seed S]");
                return ExitCode::from(2);
            }
        }
    }
    println!(
        "fuzz: {cases} cases per property, seed {seed} (SONOSERVO_PROPTEST_SEED={seed} reproduces)"
    );
    let status = std::process::Command::new(env!("CARGO"))
        .current_dir(workspace_root())
        .args([
            "test",
            "--release",
            "-p",
            "sonoservo-tests",
            "--test",
            "it",
            "--",
            "hostile::",
            "scenario_values::",
            "--nocapture",
        ])
        .env("SONOSERVO_FUZZ_CASES", cases.to_string())
        .env("SONOSERVO_PROPTEST_SEED", seed.to_string())
        .status();
    match status {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(_) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("fuzz: cannot run cargo: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The loop's stages: (crate, bench, criterion full id, label).
const STAGES: [(&str, &str, &str, &str); 15] = [
    (
        "sonoservo-features",
        "fit",
        "section (depth, interior point)",
        "section: depth and interior point",
    ),
    (
        "sonoservo-features",
        "fit",
        "contour and fit/exact contour/20",
        "contour, 20 rays (geometry)",
    ),
    (
        "sonoservo-features",
        "fit",
        "contour and fit/gradient-one fit/20",
        "Gradient-one fit, 20 points",
    ),
    (
        "sonoservo-interaction",
        "interaction",
        "L_s from sMo (plane map + a30 check)",
        "L_s at one pose",
    ),
    (
        "sonoservo-interaction",
        "interaction",
        "parameter Jacobian ds/dx",
        "parameter Jacobian ds/dx",
    ),
    (
        "sonoservo-estimation",
        "estimation",
        "pose estimation, 2 images, from the task-2 initial error (10 iterations)",
        "estimation, 2 images, 10 LM iterations",
    ),
    (
        "sonoservo-control",
        "control",
        "law: C = L*+ (QR), e, ESM twist",
        "control law (C by QR, e, ESM twist)",
    ),
    (
        "sonoservo-control",
        "control",
        "servo step, on-line estimation (warm)",
        "estimation + law (warm servo step)",
    ),
    (
        "sonoservo-control",
        "control",
        "servo step, on-line estimation, 2 views, 10 LM iterations (cold)",
        "estimation + law (servo step, 10 LM iterations)",
    ),
    (
        "sonoservo-sim",
        "step",
        "whole step: contour, fit, features estimation, ESM (paper's chain)",
        "whole step, paper's chain (contour to twist)",
    ),
    (
        "sonoservo-sim",
        "step",
        "whole step, contour estimation: rays/20",
        "whole step, robust chain, 20 rays",
    ),
    (
        "sonoservo-sim",
        "step",
        "whole step from a 576x768 frame: track, contour estimation (window 2), ESM",
        "whole step from a frame, window 2",
    ),
    (
        "sonoservo-sim",
        "step",
        "whole step from a 576x768 frame: track, contour estimation (25 keyframes), ESM",
        "whole step from a frame, 25 keyframes",
    ),
    (
        "sonoservo-sim",
        "step",
        "whole step from a 576x768 frame: track, recommended contour estimation (311 views, linearised), ESM",
        "whole step from a frame, recommended estimator",
    ),
    (
        "sonoservo-sim",
        "bmode",
        "contour extraction, refined, tracked (20)",
        "contour extraction from a frame (tracked, 20 rays)",
    ),
];

fn budget() -> ExitCode {
    let root = workspace_root();
    let mut benches: Vec<(&str, &str)> = STAGES.iter().map(|s| (s.0, s.1)).collect();
    benches.dedup();
    for (krate, bench) in benches {
        println!("budget: cargo bench -p {krate} --bench {bench}");
        let status = std::process::Command::new(env!("CARGO"))
            .current_dir(&root)
            .args([
                "bench",
                "-p",
                krate,
                "--bench",
                bench,
                "--",
                "--warm-up-time",
                "1",
                "--measurement-time",
                "2",
            ])
            .stdout(std::process::Stdio::null())
            .status();
        if !matches!(status, Ok(s) if s.success()) {
            eprintln!("budget: the benchmark {krate}/{bench} failed");
            return ExitCode::FAILURE;
        }
    }
    let medians = read_medians(&root.join("target/criterion"));
    println!();
    println!("{:<48} {:>12} {:>16}", "stage", "median", "share of 40 ms");
    for (_, _, id, label) in STAGES {
        match medians.iter().find(|(full, _)| full == id) {
            Some((_, ns)) => println!(
                "{label:<48} {:>9.2} µs {:>15.4} %",
                ns / 1e3,
                ns / 40e6 * 100.0
            ),
            None => println!("{label:<48} {:>12}", "(no result)"),
        }
    }
    println!("\nmedians from criterion on this machine; the 40 ms budget is one image at 25 fps");
    ExitCode::SUCCESS
}

/// `(full_id, median ns)` of every benchmark under `dir`.
fn read_medians(dir: &Path) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.filter_map(Result::ok) {
            let p = e.path();
            if p.is_dir() {
                if p.file_name().is_some_and(|n| n == "new") {
                    let meta = std::fs::read_to_string(p.join("benchmark.json")).ok();
                    let est = std::fs::read_to_string(p.join("estimates.json")).ok();
                    if let (Some(meta), Some(est)) = (meta, est)
                        && let (Some(id), Some(ns)) = (json_str(&meta, "full_id"), median_ns(&est))
                    {
                        out.push((id, ns));
                    }
                } else {
                    stack.push(p);
                }
            }
        }
    }
    out
}

/// The string value of `"key":"…"` in a small JSON text.
fn json_str(text: &str, key: &str) -> Option<String> {
    let v: serde_json::Value = serde_json::from_str(text).ok()?;
    v.get(key)?.as_str().map(str::to_string)
}

/// `median.point_estimate` of criterion's estimates.json.
fn median_ns(text: &str) -> Option<f64> {
    let v: serde_json::Value = serde_json::from_str(text).ok()?;
    v.get("median")?.get("point_estimate")?.as_f64()
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Rank of a crate: its layer index, `LAYERS.len()` for the network
/// crates, one more for the top crates,
/// `None` for crates outside the map.
fn rank(name: &str) -> Option<usize> {
    LAYERS
        .iter()
        .position(|l| *l == name)
        .or_else(|| NETWORK.contains(&name).then_some(LAYERS.len()))
        .or_else(|| TOP.contains(&name).then_some(LAYERS.len() + 1))
        .or_else(|| BESIDE.contains(&name).then_some(0))
}

/// The most lines of a Rust source file (tests included): a file a reader
/// can hold.
const MAX_LINES: usize = 700;

/// The `.rs` files under `dir`, recursively (no `target`).
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.filter_map(Result::ok) {
        let p = e.path();
        if p.is_dir() && p.file_name().is_some_and(|n| n != "target") {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The Rust sources under `root`'s crates, tests and xtask, sorted.
fn sources(root: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for d in ["crates", "tests", "xtask"] {
        rust_files(&root.join(d), &mut files);
    }
    files.sort();
    files
}

/// Source files longer than [`MAX_LINES`] under `root`'s crates, tests and
/// xtask.
fn long_files(root: &Path) -> Vec<String> {
    sources(root)
        .iter()
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).ok()?.lines().count();
            (n > MAX_LINES).then(|| {
                format!(
                    "{}: {n} lines, over {MAX_LINES}: split it by concern",
                    f.display()
                )
            })
        })
        .collect()
}

/// The one file allowed to hold `unsafe` (the workspace denies it): the
/// synthesiser's run-time dispatch to its AVX2 and AVX-512 builds.
const UNSAFE_ALLOWED: &str = "crates/sim/src/bmode/pipeline.rs";

/// Every source file that lifts the workspace's `deny(unsafe_code)`, other
/// than [`UNSAFE_ALLOWED`].
fn unsafe_outside_allowed(root: &Path) -> Vec<String> {
    sources(root)
        .iter()
        .filter(|f| !f.ends_with(UNSAFE_ALLOWED))
        .filter_map(|f| {
            let text = std::fs::read_to_string(f).ok()?;
            // Spelt apart, so that this file does not match itself.
            let lifted = ["allow", "expect", "warn"]
                .iter()
                .any(|l| text.contains(&format!("{l}(unsafe_code)")));
            lifted.then(|| {
                format!(
                    "{}: lifts deny(unsafe_code); only {UNSAFE_ALLOWED} may",
                    f.display()
                )
            })
        })
        .collect()
}

/// Checks every manifest under `root/crates`, the length of every source
/// file and where `unsafe` is allowed; returns the number of crates checked
/// or the list of problems.
fn tidy(root: &Path) -> Result<usize, Vec<String>> {
    let mut problems = long_files(root);
    problems.append(&mut unsafe_outside_allowed(root));
    let mut count = 0;
    let dir = root.join("crates");
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) => return Err(vec![format!("cannot read {}: {e}", dir.display())]),
    };
    let mut manifests: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path().join("Cargo.toml"))
        .filter(|p| p.is_file())
        .collect();
    manifests.sort();
    for manifest in manifests {
        count += 1;
        if let Err(mut p) = check_manifest(&manifest) {
            problems.append(&mut p);
        }
    }
    if problems.is_empty() {
        Ok(count)
    } else {
        Err(problems)
    }
}

fn check_manifest(path: &Path) -> Result<(), Vec<String>> {
    let text =
        std::fs::read_to_string(path).map_err(|e| vec![format!("{}: {e}", path.display())])?;
    check_manifest_text(&path.display().to_string(), &text)
}

/// The checks on one manifest's text.
fn check_manifest_text(origin: &str, text: &str) -> Result<(), Vec<String>> {
    let doc: toml::Table = text
        .parse()
        .map_err(|e| vec![format!("{origin}: invalid TOML: {e}")])?;
    let name = doc
        .get("package")
        .and_then(|p| p.get("name"))
        .and_then(|n| n.as_str())
        .ok_or_else(|| vec![format!("{origin}: no package.name")])?
        .to_string();
    let mut problems = Vec::new();
    let Some(own) = rank(&name) else {
        return Err(vec![format!(
            "{origin}: crate {name} is not in the layer map of xtask/src/main.rs; place it there"
        )]);
    };
    for table in ["dependencies", "dev-dependencies", "build-dependencies"] {
        let Some(deps) = doc.get(table).and_then(|d| d.as_table()) else {
            continue;
        };
        for dep in deps.keys() {
            if dep == "sonoservo-tests" {
                problems.push(format!(
                    "{origin}: {name} must not depend on the test support crate"
                ));
                continue;
            }
            let Some(theirs) = rank(dep) else { continue };
            if theirs >= own {
                let kind = if theirs == own { "sideways" } else { "upward" };
                problems.push(format!(
                    "{origin}: {kind} edge {name} -> {dep} in [{table}]"
                ));
            }
        }
    }
    let inherits_lints = doc
        .get("lints")
        .and_then(|l| l.get("workspace"))
        .and_then(|w| w.as_bool())
        == Some(true);
    if !inherits_lints {
        problems.push(format!(
            "{origin}: {name} must set `[lints] workspace = true`"
        ));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_workspace_is_layered() {
        let n = tidy(&workspace_root()).unwrap_or_else(|p| panic!("{}", p.join("\n")));
        assert!(n >= 3);
    }

    #[test]
    fn upward_and_sideways_edges_are_caught() {
        let up = "[package]\nname = \"sonoservo-geometry\"\n[dependencies]\nsonoservo-features = \"0.1\"\n[lints]\nworkspace = true\n";
        let err = check_manifest_text("x", up).unwrap_err();
        assert!(err[0].contains("upward edge"), "{err:?}");
        let side = "[package]\nname = \"sonoservo-features\"\n[dev-dependencies]\nsonoservo-features = \"0.1\"\n[lints]\nworkspace = true\n";
        assert!(check_manifest_text("x", side).unwrap_err()[0].contains("sideways"));
        let top = "[package]\nname = \"sonoservo-sim\"\n[dependencies]\nsonoservo-cli = \"0.1\"\n[lints]\nworkspace = true\n";
        assert!(check_manifest_text("x", top).is_err());
        let ok = "[package]\nname = \"sonoservo-sim\"\n[dependencies]\nsonoservo-geometry = \"0.1\"\nnalgebra = \"0.35\"\n[lints]\nworkspace = true\n";
        assert!(check_manifest_text("x", ok).is_ok());
        let unknown = "[package]\nname = \"sonoservo-mystery\"\n[lints]\nworkspace = true\n";
        assert!(check_manifest_text("x", unknown).is_err());
        let nolints = "[package]\nname = \"sonoservo-sim\"\n";
        assert!(check_manifest_text("x", nolints).is_err());
    }
}
