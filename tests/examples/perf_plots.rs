//! The scaling plots of `docs/performance.md`, from the medians criterion
//! left in `target/criterion` (run the benches first):
//!
//! ```sh
//! cargo bench -p sonoservo-sim --bench step -- --warm-up-time 1 --measurement-time 2
//! cargo bench -p sonoservo-sim --bench bmode -- --warm-up-time 1 --measurement-time 4 frame
//! cargo run --release -p sonoservo-tests --example perf_plots
//! ```
//!
//! Writes `docs/performance-rays.svg`, `docs/performance-window.svg` and
//! `docs/performance-frame-size.svg`, and prints the numbers plotted.

use std::path::{Path, PathBuf};

use sonoservo_sim::report::{line_plot_svg, write_atomic};

/// The median (ns) criterion recorded for the benchmark `id`.
fn median(root: &Path, id: &str) -> Option<f64> {
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).ok()?.filter_map(Result::ok) {
            let p = e.path();
            if !p.is_dir() {
                continue;
            }
            if p.file_name().is_some_and(|n| n == "new") {
                let meta: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(p.join("benchmark.json")).ok()?)
                        .ok()?;
                if meta["full_id"] == id {
                    let est: serde_json::Value = serde_json::from_str(
                        &std::fs::read_to_string(p.join("estimates.json")).ok()?,
                    )
                    .ok()?;
                    return est["median"]["point_estimate"].as_f64();
                }
            } else {
                stack.push(p);
            }
        }
    }
    None
}

fn series(root: &Path, group: &str, xs: &[usize], scale: f64) -> Vec<(f64, f64)> {
    xs.iter()
        .filter_map(|x| {
            let m = median(root, &format!("{group}/{x}"))?;
            println!("{group}/{x}: {:.1}", m / scale);
            Some((*x as f64, m / scale))
        })
        .collect()
}

fn main() {
    let ws = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let root = ws.join("target/criterion");
    let docs = ws.join("docs");
    let rays = series(
        &root,
        "whole step, contour estimation: rays",
        &[20, 45, 90, 180, 360],
        1e3,
    );
    let contour_window = series(
        &root,
        "whole step, contour estimation, 20 rays: window",
        &[2, 5, 10, 25, 50],
        1e3,
    );
    let feature_window = series(
        &root,
        "whole step, features estimation: window",
        &[2, 5, 10, 25, 50],
        1e3,
    );
    let mut sizes = vec![];
    for (rows, cols) in [(288usize, 384usize), (576, 768), (1152, 1536)] {
        if let Some(m) = median(&root, &format!("B-mode frame {rows}x{cols}")) {
            println!("B-mode frame {rows}x{cols}: {:.2} ms", m / 1e6);
            sizes.push(((rows * cols) as f64 / 1e6, m / 1e6));
        }
    }
    let plots = [
        (
            "performance-rays.svg",
            line_plot_svg(
                "Whole step (contour estimation, window 2) against rays",
                "rays per image",
                "median, µs",
                vec![("whole step".into(), rays, false)],
            ),
        ),
        (
            "performance-window.svg",
            line_plot_svg(
                "Whole step against the estimation window (20 rays)",
                "images in the window",
                "median, µs",
                vec![
                    ("contour residuals".into(), contour_window, false),
                    (
                        "feature residuals (the paper's)".into(),
                        feature_window,
                        true,
                    ),
                ],
            ),
        ),
        (
            "performance-frame-size.svg",
            line_plot_svg(
                "B-mode synthesis, one core, against the frame size",
                "megapixels",
                "median, ms",
                vec![("one frame".into(), sizes, false)],
            ),
        ),
    ];
    for (name, svg) in plots {
        let path = docs.join(name);
        write_atomic(&path, svg.as_bytes()).expect("the plot is written");
        println!("wrote {}", path.display());
    }
}
