//! Reports of runs: a CSV log per run, SVG plots in the paper's layout, one
//! HTML page for all runs. Plots are plain SVG written here (text is left to
//! the viewer), so nothing depends on system fonts or libraries. Every file
//! is written to a temporary name and renamed, never left half-written.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point2};
use sonoservo_features::{FEATURE_NAMES, convert_length_unit};
use sonoservo_geometry::{Section, pose::theta_u};

use crate::SimError;
use crate::runner::{Outcome, Run, Summary};

/// Writes `contents` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), SimError> {
    let io = |e: std::io::Error| SimError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_default()
    ));
    std::fs::write(&tmp, contents).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

fn pose_columns(prefix: &str) -> String {
    format!(
        "{p}_tx_m,{p}_ty_m,{p}_tz_m,{p}_tux_rad,{p}_tuy_rad,{p}_tuz_rad",
        p = prefix
    )
}

fn pose_values(m: &Isometry3<f64>) -> String {
    let t = m.translation.vector;
    let r = theta_u(&m.rotation);
    format!(
        "{:e},{:e},{:e},{:e},{:e},{:e}",
        t.x, t.y, t.z, r.x, r.y, r.z
    )
}

/// The CSV header of [`csv_row`].
pub fn csv_header() -> String {
    let mut h = String::from("iteration,time_s");
    for n in FEATURE_NAMES {
        let _ = write!(h, ",s_{n}_si");
    }
    for n in FEATURE_NAMES {
        let _ = write!(h, ",s_star_{n}_si");
    }
    h += ",e1,e2,e3,e4,e5,e6,vx_m_s,vy_m_s,vz_m_s,wx_rad_s,wy_rad_s,wz_rad_s,";
    h += &pose_columns("bMs");
    h += ",";
    h += &pose_columns("bMo_est");
    h += ",estimate_error_m,estimate_error_rad,pose_error_m,pose_error_rad,L_condition,estimate_residual";
    h
}

/// One record as a CSV row.
pub fn csv_row(r: &crate::Record) -> String {
    let mut row = format!("{},{:e}", r.iteration, r.time);
    for v in
        r.s.iter()
            .chain(r.s_star.iter())
            .chain(r.e.iter())
            .chain(r.v.iter())
    {
        let _ = write!(row, ",{v:e}");
    }
    let _ = write!(
        row,
        ",{},{},{:e},{:e},{:e},{:e},{:e},{:e}",
        pose_values(&r.b_m_s),
        pose_values(&r.b_m_o_estimate),
        r.estimate_translation_error,
        r.estimate_rotation_error,
        r.pose_translation_error,
        r.pose_rotation_error,
        r.l_condition,
        r.estimate_residual
    );
    row
}

/// One line of a plot: legend, points, dashed.
pub type Series = (String, Vec<(f64, f64)>, bool);

/// A line plot.
struct Plot<'a> {
    title: &'a str,
    xlabel: &'a str,
    ylabel: &'a str,
    series: Vec<Series>,
    equal_axes: bool,
}

const COLORS: [&str; 9] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#17becf",
];

fn nice_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-300);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 6.0)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * step && out.len() < 20 {
        out.push(if t.abs() < 1e-12 * step { 0.0 } else { t });
        t += step;
    }
    out
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Plot<'_> {
    fn svg(&self) -> String {
        // The legend's width follows its longest entry (≈ 7 px a character).
        let longest = self
            .series
            .iter()
            .map(|s| s.0.chars().count())
            .max()
            .unwrap_or(0) as f64;
        let mr = 50.0 + 7.0 * longest;
        let (w, h) = (490.0 + mr, 400.0);
        let (ml, mt, mb) = (70.0, 36.0, 50.0);
        let pts = self
            .series
            .iter()
            .flat_map(|s| s.1.iter())
            .filter(|p| p.0.is_finite() && p.1.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in pts {
            x0 = x0.min(p.0);
            x1 = x1.max(p.0);
            y0 = y0.min(p.1);
            y1 = y1.max(p.1);
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 - x0 <= 0.0 {
            x1 = x0 + 1.0;
        }
        if y1 - y0 <= 0.0 {
            y0 -= 0.5;
            y1 += 0.5;
        }
        let pad = 0.05 * (y1 - y0);
        y0 -= pad;
        y1 += pad;
        let (pw, ph) = (w - ml - mr, h - mt - mb);
        if self.equal_axes {
            let (sx, sy) = ((x1 - x0) / pw, (y1 - y0) / ph);
            if sx > sy {
                let c = 0.5 * (y0 + y1);
                y0 = c - 0.5 * sx * ph;
                y1 = c + 0.5 * sx * ph;
            } else {
                let c = 0.5 * (x0 + x1);
                x0 = c - 0.5 * sy * pw;
                x1 = c + 0.5 * sy * pw;
            }
        }
        let px = |x: f64| ml + (x - x0) / (x1 - x0) * pw;
        let py = |y: f64| mt + ph - (y - y0) / (y1 - y0) * ph;
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
        );
        let _ = write!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        let _ = write!(
            s,
            r#"<text x="{}" y="22" text-anchor="middle" font-size="14">{}</text>"#,
            ml + pw / 2.0,
            esc(self.title)
        );
        let _ = write!(
            s,
            r##"<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="#333"/>"##
        );
        for t in nice_ticks(x0, x1) {
            let x = px(t);
            let _ = write!(
                s,
                r##"<line x1="{x}" y1="{mt}" x2="{x}" y2="{}" stroke="#ddd"/>"##,
                mt + ph
            );
            let _ = write!(
                s,
                r#"<text x="{x}" y="{}" text-anchor="middle">{}</text>"#,
                mt + ph + 16.0,
                fmt_tick(t)
            );
        }
        for t in nice_ticks(y0, y1) {
            let y = py(t);
            let _ = write!(
                s,
                r##"<line x1="{ml}" y1="{y}" x2="{}" y2="{y}" stroke="#ddd"/>"##,
                ml + pw
            );
            let _ = write!(
                s,
                r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
                ml - 6.0,
                y + 4.0,
                fmt_tick(t)
            );
        }
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            ml + pw / 2.0,
            h - 12.0,
            esc(self.xlabel)
        );
        let _ = write!(
            s,
            r#"<text x="16" y="{}" text-anchor="middle" transform="rotate(-90 16 {})">{}</text>"#,
            mt + ph / 2.0,
            mt + ph / 2.0,
            esc(self.ylabel)
        );
        for (k, (name, points, dashed)) in self.series.iter().enumerate() {
            let color = COLORS[k % COLORS.len()];
            let mut d = String::new();
            let mut pen = false;
            for p in points {
                if p.0.is_finite() && p.1.is_finite() {
                    let _ = write!(
                        d,
                        "{}{:.2},{:.2} ",
                        if pen { "L" } else { "M" },
                        px(p.0),
                        py(p.1)
                    );
                    pen = true;
                } else {
                    pen = false;
                }
            }
            let dash = if *dashed {
                r#" stroke-dasharray="6 4""#
            } else {
                ""
            };
            let _ = write!(
                s,
                r#"<path d="{d}" fill="none" stroke="{color}" stroke-width="1.5"{dash}/>"#
            );
            let ly = mt + 14.0 + 16.0 * k as f64;
            let lx = ml + pw + 12.0;
            let _ = write!(
                s,
                r#"<line x1="{lx}" y1="{ly}" x2="{}" y2="{ly}" stroke="{color}" stroke-width="2"{dash}/>"#,
                lx + 22.0
            );
            let _ = write!(
                s,
                r#"<text x="{}" y="{}">{}</text>"#,
                lx + 28.0,
                ly + 4.0,
                esc(name)
            );
        }
        s += "</svg>\n";
        s
    }
}

/// A line plot as SVG: `series` are `(legend, points, dashed)`.
pub fn line_plot_svg(title: &str, xlabel: &str, ylabel: &str, series: Vec<Series>) -> String {
    Plot {
        title,
        xlabel,
        ylabel,
        series,
        equal_axes: false,
    }
    .svg()
}

fn fmt_tick(t: f64) -> String {
    if t == 0.0 {
        "0".into()
    } else if t.abs() >= 1e4 || t.abs() < 1e-3 {
        format!("{t:.1e}")
    } else {
        let s = format!("{t:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

fn contour_cm(run: &Run, b_m_s: &Isometry3<f64>) -> Vec<(f64, f64)> {
    let Ok(egg) = run.scenario.egg() else {
        return Vec::new();
    };
    let s_m_o = b_m_s.inverse() * run.b_m_o_true;
    match Section::new(&egg, &s_m_o).and_then(|s| s.contour(240, None)) {
        Ok(c) => {
            let mut v: Vec<(f64, f64)> = c
                .points
                .iter()
                .map(|p| (p.point.x * 100.0, p.point.y * 100.0))
                .collect();
            if let Some(f) = v.first().copied() {
                v.push(f);
            }
            v
        }
        Err(_) => Vec::new(),
    }
}

/// The SVG plots of a run: `(file name, svg)`.
pub fn plots(run: &Run) -> Vec<(String, String)> {
    let it = |f: &dyn Fn(&crate::Record) -> f64| -> Vec<(f64, f64)> {
        run.records
            .iter()
            .map(|r| (r.iteration as f64, f(r)))
            .collect()
    };
    let mut out = Vec::new();
    let first = run
        .records
        .first()
        .map(|r| r.b_m_s)
        .unwrap_or(run.b_m_s_desired);
    let contours = Plot {
        title: "The visual servoing task (image plane)",
        xlabel: "x (cm)",
        ylabel: "y (cm)",
        series: vec![
            ("initial image".into(), contour_cm(run, &first), false),
            (
                "target image".into(),
                contour_cm(run, &run.b_m_s_desired),
                false,
            ),
        ],
        equal_axes: true,
    };
    out.push(("contours.svg".to_string(), contours.svg()));
    let task = Plot {
        title: "Task function response",
        xlabel: "iterations",
        ylabel: "task function components (cm feature units)",
        series: (0..6)
            .map(|k| (format!("e{}", k + 1), it(&|r| r.e[k]), false))
            .collect(),
        equal_axes: false,
    };
    out.push(("task_function.svg".into(), task.svg()));
    let feat = Plot {
        title: "Visual feature errors",
        xlabel: "iterations",
        ylabel: "s - s* (cm units)",
        series: (0..9)
            .map(|k| {
                (
                    FEATURE_NAMES[k].to_string(),
                    it(&|r| {
                        convert_length_unit(&r.s, 0.01)[k] - convert_length_unit(&r.s_star, 0.01)[k]
                    }),
                    false,
                )
            })
            .collect(),
        equal_axes: false,
    };
    out.push(("feature_errors.svg".into(), feat.svg()));
    let names = [
        "vx (cm/s)",
        "vy (cm/s)",
        "vz (cm/s)",
        "wx (rad/s)",
        "wy (rad/s)",
        "wz (rad/s)",
    ];
    let vel = Plot {
        title: "Velocity screw response",
        xlabel: "iterations",
        ylabel: "cm/s, rad/s",
        series: (0..6)
            .map(|k| {
                (
                    names[k].to_string(),
                    it(&|r| if k < 3 { r.v[k] * 100.0 } else { r.v[k] }),
                    false,
                )
            })
            .collect(),
        equal_axes: false,
    };
    out.push(("velocity.svg".into(), vel.svg()));
    // The probe trajectory in an isometric view of the base frame (cm):
    // u = (x − y)·cos 30°, w = z − (x + y)·sin 30°.
    let proj = |p: &nalgebra::Vector3<f64>| {
        let (x, y, z) = (p.x * 100.0, p.y * 100.0, p.z * 100.0);
        let (c, s) = (30f64.to_radians().cos(), 0.5);
        Point2::new((x - y) * c, z - (x + y) * s)
    };
    let traj: Vec<(f64, f64)> = run
        .trajectory()
        .iter()
        .map(|p| {
            let q = proj(p);
            (q.x, q.y)
        })
        .collect();
    let goal = proj(&run.b_m_s_desired.translation.vector);
    let start = traj.first().copied().unwrap_or((goal.x, goal.y));
    let tr = Plot {
        title: "The probe trajectory (isometric view of the base frame)",
        xlabel: "(x - y) cos 30° (cm)",
        ylabel: "z - (x + y)/2 (cm)",
        series: vec![
            ("probe origin".into(), traj, false),
            ("straight line".into(), vec![start, (goal.x, goal.y)], true),
        ],
        equal_axes: true,
    };
    out.push(("trajectory.svg".into(), tr.svg()));
    if run.scenario.online() {
        // The estimate of bMo against the truth, one plot per part; the
        // initial estimate at iteration −1.
        let n = run.records.len().max(1) as f64;
        let part = |file: &str,
                    title: &str,
                    unit: &str,
                    label: &str,
                    of: &dyn Fn(&Isometry3<f64>) -> nalgebra::Vector3<f64>| {
            let truth = of(&run.b_m_o_true);
            let mut series = Vec::new();
            for k in 0..3 {
                let mut est = vec![(-1.0, of(&run.b_m_o_initial)[k])];
                est.extend(it(&|r| of(&r.b_m_o_estimate)[k]));
                series.push((format!("{label}[{k}]{unit}"), est, false));
                series.push((
                    format!("{label}*[{k}]"),
                    vec![(0.0, truth[k]), (n, truth[k])],
                    true,
                ));
            }
            let plot = Plot {
                title,
                xlabel: "iterations (-1: initial estimate)",
                ylabel: if unit.is_empty() { "rad" } else { "cm" },
                series,
                equal_axes: false,
            };
            (file.to_string(), plot.svg())
        };
        out.push(part(
            "estimate_translation.svg",
            "Pose estimation: translation",
            " (cm)",
            "bto",
            &|m| m.translation.vector * 100.0,
        ));
        out.push(part(
            "estimate_rotation.svg",
            "Pose estimation: rotation (θu)",
            "",
            "θu",
            &|m| theta_u(&m.rotation),
        ));
    }
    out
}

/// A CSV log written as the run goes: every record is flushed, so a run
/// that fails or is interrupted leaves a complete log up to its last step.
pub struct LogWriter {
    file: std::io::BufWriter<std::fs::File>,
    path: PathBuf,
}

impl LogWriter {
    /// Creates `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self, SimError> {
        let io = |e: std::io::Error| SimError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        let f = std::fs::File::create(path).map_err(io)?;
        let mut w = Self {
            file: std::io::BufWriter::new(f),
            path: path.to_path_buf(),
        };
        w.line(&csv_header())?;
        Ok(w)
    }

    fn line(&mut self, text: &str) -> Result<(), SimError> {
        use std::io::Write;
        let io = |e: std::io::Error| SimError::Io {
            path: self.path.display().to_string(),
            message: e.to_string(),
        };
        writeln!(self.file, "{text}").map_err(io)?;
        self.file.flush().map_err(io)
    }

    /// Appends and flushes one record.
    pub fn push(&mut self, r: &crate::Record) -> Result<(), SimError> {
        self.line(&csv_row(r))
    }
}

/// The folder of a run's outputs, `dir/<name>/`, created.
pub fn run_folder(dir: &Path, name: &str) -> Result<PathBuf, SimError> {
    let folder = dir.join(name);
    std::fs::create_dir_all(&folder).map_err(|e| SimError::Io {
        path: folder.display().to_string(),
        message: e.to_string(),
    })?;
    Ok(folder)
}

/// Writes a run's plots and `run.json` (software version, scenario with its
/// seed, the configuration it resolved to, outcome and summary) into `dir/<name>/`, and its CSV log unless
/// `log_written` (a [`LogWriter`] streamed it already); returns the folder.
pub fn write_run(run: &Run, dir: &Path, log_written: bool) -> Result<PathBuf, SimError> {
    let folder = run_folder(dir, &run.scenario.name)?;
    if !log_written {
        let mut csv = csv_header();
        csv.push('\n');
        for r in &run.records {
            csv += &csv_row(r);
            csv.push('\n');
        }
        write_atomic(&folder.join("log.csv"), csv.as_bytes())?;
    }
    for (name, svg) in plots(run) {
        write_atomic(&folder.join(name), svg.as_bytes())?;
    }
    for (name, f) in frame_files(run) {
        let png = crate::image_io::overlay_png(&f.frame, &f.mapping, &f.points, f.cubic.as_ref())?;
        write_atomic(&folder.join(name), &png)?;
    }
    let meta = RunMeta {
        software: concat!("sonoservo-sim ", env!("CARGO_PKG_VERSION")),
        scenario: &run.scenario,
        resolved: run.scenario.resolved(),
        outcome: &run.outcome,
        summary: run.summary(),
    };
    let json = serde_json::to_string_pretty(&meta).map_err(|e| SimError::Io {
        path: folder.join("run.json").display().to_string(),
        message: e.to_string(),
    })?;
    write_atomic(&folder.join("run.json"), json.as_bytes())?;
    Ok(folder)
}

/// The overlay files of a run's frames: the first and the last.
fn frame_files(run: &Run) -> Vec<(String, &crate::measure::FrameSnapshot)> {
    run.frames
        .iter()
        .map(|f| (format!("frame_{:04}.png", f.iteration), f))
        .collect()
}

/// What `run.json` records, so that every output can be reproduced.
#[derive(serde::Serialize)]
struct RunMeta<'a> {
    software: &'static str,
    scenario: &'a crate::Scenario,
    /// The configuration run, every key the file left out filled in.
    resolved: crate::scenario::Resolved,
    outcome: &'a Outcome,
    summary: Summary,
}

fn outcome_text(o: &Outcome) -> String {
    match o {
        Outcome::Converged => "converged".into(),
        Outcome::Settled => "settled (noise)".into(),
        Outcome::FalseConvergence => "FALSE convergence".into(),
        Outcome::IterationLimit => "iteration limit".into(),
        Outcome::Interrupted => "interrupted".into(),
        Outcome::Failed(why) => format!("failed: {why}"),
    }
}

/// The summary table as plain text.
pub fn summary_table(summaries: &[Summary]) -> String {
    let mut s = format!(
        "{:<22} {:<16} {:>6} {:>12} {:>12} {:>10} {:>10} {:>7} {:>12}\n",
        "scenario",
        "outcome",
        "iters",
        "pos err cm",
        "rot err deg",
        "peak cm/s",
        "peak rad/s",
        "path",
        "bMo err cm"
    );
    for m in summaries {
        let o = outcome_text(&m.outcome);
        let o = if o.len() > 16 {
            format!("{}…", &o[..15])
        } else {
            o
        };
        let _ = writeln!(
            s,
            "{:<22} {:<16} {:>6} {:>12.3e} {:>12.3e} {:>10.3} {:>10.3} {:>7.3} {:>12.3e}",
            m.name,
            o,
            m.iterations,
            m.final_translation_error_cm,
            m.final_rotation_error_deg,
            m.peak_linear_cm_s,
            m.peak_angular_rad_s,
            m.path_ratio,
            m.final_estimate_error_cm
        );
    }
    s
}

/// Writes `dir/report.html` for the runs (their folders written already).
pub fn write_html(runs: &[Run], dir: &Path, version: &str) -> Result<(), SimError> {
    let mut h = String::from(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>sonoservo report</title>",
    );
    h += "<style>body{font-family:sans-serif;max-width:1400px;margin:auto}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}td:first-child,td:nth-child(2){text-align:left}img{width:640px}</style></head><body>";
    let _ = write!(h, "<h1>sonoservo {version}: simulation report</h1>");
    h += "<p>Bachta &amp; Krupa, <i>Towards ultrasound image-based visual servoing</i> (ICRA 2006), reproduced. Lengths in cm, angles in degrees unless stated.</p>";
    h += "<table><tr><th>scenario</th><th>outcome</th><th>iterations</th><th>final position error (cm)</th><th>final rotation error (°)</th><th>peak |v| component (cm/s)</th><th>peak |ω| component (rad/s)</th><th>path / straight</th><th>final bMo error (cm)</th><th>final bMo error (rad)</th></tr>";
    for r in runs {
        let m = r.summary();
        let _ = write!(
            h,
            "<tr><td><a href=\"#{n}\">{n}</a></td><td>{}</td><td>{}</td><td>{:.3e}</td><td>{:.3e}</td><td>{:.3}</td><td>{:.3}</td><td>{:.3}</td><td>{:.3e}</td><td>{:.3e}</td></tr>",
            esc(&outcome_text(&m.outcome)),
            m.iterations,
            m.final_translation_error_cm,
            m.final_rotation_error_deg,
            m.peak_linear_cm_s,
            m.peak_angular_rad_s,
            m.path_ratio,
            m.final_estimate_error_cm,
            m.final_estimate_error_rad,
            n = esc(&m.name)
        );
    }
    h += "</table>";
    for r in runs {
        let n = esc(&r.scenario.name);
        let _ = write!(
            h,
            "<h2 id=\"{n}\">{}</h2><p>Log: <a href=\"{n}/log.csv\">{n}/log.csv</a>. Safety: {}.</p><div>",
            esc(&r.scenario.title),
            esc(&r.scenario.safety_text())
        );
        for (file, _) in plots(r) {
            let _ = write!(h, "<img src=\"{n}/{file}\" alt=\"{file}\">");
        }
        h += "</div>";
        let frames = frame_files(r);
        if !frames.is_empty() {
            h += "<p>The B-mode frames at the first and the last step: contour points found (red) and the cubic fitted to them (green), as in the paper's Fig. 8.</p><div>";
            for (file, f) in frames {
                let _ = write!(
                    h,
                    "<figure style=\"display:inline-block\"><img src=\"{n}/{file}\" alt=\"{file}\"><figcaption>step {}: {} points</figcaption></figure>",
                    f.iteration,
                    f.points.len()
                );
            }
            h += "</div>";
        }
    }
    h += "</body></html>\n";
    write_atomic(&dir.join("report.html"), h.as_bytes())
}
