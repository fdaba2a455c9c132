//! `sonoservo register POSES.csv` (or `--igtl RECORDING`): the egg's shape
//! and pose `bMo` from a sweep of B-mode frames at known probe poses.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point2, Vector3};
use sonoservo_estimation::registration::PARAMETER_NAMES;
use sonoservo_estimation::{Registration, RegistrationOptions, RegistrationView, register};
use sonoservo_features::image::{ContourTracker, ExtractOptions, GrayImage};
use sonoservo_geometry::PixelMapping;
use sonoservo_geometry::pose::{pose_from_rpy, rpy_from_rotation};
use sonoservo_node::recording::{RecordingOptions, read_recording};
use sonoservo_sim::image_io::{GrayFrame, read_image};

use crate::args::list;

/// The pose CSV's header: each frame's file (relative to the CSV) and the
/// probe pose `bMs` when it was taken, metres and radians.
pub(crate) const POSES_HEADER: &str = "file,tx_m,ty_m,tz_m,roll_rad,pitch_rad,yaw_rad";

/// `sonoservo register`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct RegisterArgs {
    /// The sweep: a CSV whose header is
    /// `file,tx_m,ty_m,tz_m,roll_rad,pitch_rad,yaw_rad` (each frame, a PNG
    /// or PGM relative to the CSV, and the probe pose bMs, R = Rz·Ry·Rx).
    #[arg(required_unless_present = "igtl", conflicts_with = "igtl")]
    poses: Option<PathBuf>,
    /// The sweep as an OpenIGTLink recording instead: the messages as they
    /// crossed the link, back to back; each IMAGE (its matrix in the probe
    /// frame, mm, sets the mapping) with the TRANSFORM of the probe pose
    /// nearest in time (within 20 ms).
    #[arg(long, value_name = "FILE")]
    igtl: Option<PathBuf>,
    /// The recording's IMAGE device.
    #[arg(long, default_value = "Image", requires = "igtl")]
    image_device: String,
    /// The recording's TRANSFORM device of the probe pose bMs.
    #[arg(long, default_value = "ProbeToBase", requires = "igtl")]
    pose_device: String,
    /// The pixel mapping (eq. 1): mm per pixel along columns and rows, and
    /// the pixel of the probe origin (default: the synthesiser's, for
    /// frames of its size; a recording's images carry theirs).
    #[arg(long, value_parser = list::<4>, value_name = "SX,SY,IXC,IYC", allow_hyphen_values = true, conflicts_with = "igtl")]
    mapping: Option<[f64; 4]>,
    /// The first frame's seed pixel inside the section (default: of the
    /// frame's own seeds, as `extract` tries them, the one whose rays find
    /// the most edges).
    #[arg(long, value_parser = list::<2>, value_name = "COL,ROW")]
    seed: Option<[f64; 2]>,
    /// Rays per frame. Default 40: a registration is offline, and over four
    /// speckle realisations of 40 random sweeps 40 rays met every goal in
    /// 56 of 160 against 36 with 20 (and 53 with 60; docs/registration.md).
    #[arg(long, default_value_t = 40, value_parser = clap::value_parser!(u16).range(10..=360))]
    rays: u16,
    /// JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// One frame of the sweep: its name in the report, pixels, mapping and
/// probe pose.
struct SweepFrame {
    name: String,
    frame: GrayFrame,
    mapping: PixelMapping,
    b_m_s: Isometry3<f64>,
}

/// The frames of a pose CSV and the files it names.
fn frames_of_csv(poses: &Path, mapping: Option<[f64; 4]>) -> Result<Vec<SweepFrame>, String> {
    let text = std::fs::read_to_string(poses).map_err(|e| format!("{}: {e}", poses.display()))?;
    let dir = poses.parent().unwrap_or(Path::new("."));
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(POSES_HEADER) {
        return Err(format!(
            "{}: the header must be {POSES_HEADER}",
            poses.display()
        ));
    }
    let mut frames = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let at = |m: String| format!("{} line {}: {m}", poses.display(), i + 2);
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 7 {
            return Err(at(format!("{} fields, 7 expected", f.len())));
        }
        let v: Vec<f64> = f[1..]
            .iter()
            .map(|x| x.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect::<Option<_>>()
            .ok_or_else(|| at("a pose value is not a finite number".into()))?;
        let b_m_s = pose_from_rpy(
            &Vector3::new(v[0], v[1], v[2]),
            &Vector3::new(v[3], v[4], v[5]),
        );
        let path = dir.join(f[0]);
        let frame = read_image(&path).map_err(|e| at(e.to_string()))?;
        let mapping = crate::extract::frame_mapping(mapping, &frame, &path)?;
        frames.push(SweepFrame {
            name: f[0].to_string(),
            frame,
            mapping,
            b_m_s,
        });
    }
    Ok(frames)
}

/// The frames of an OpenIGTLink recording.
fn frames_of_recording(path: &Path, a: &RegisterArgs) -> Result<Vec<SweepFrame>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let opts = RecordingOptions {
        image_device: a.image_device.clone(),
        pose_device: a.pose_device.clone(),
        ..RecordingOptions::default()
    };
    let rec = read_recording(&bytes, &opts).map_err(|e| format!("{}: {e}", path.display()))?;
    if rec.unpaired_images > 0 {
        eprintln!(
            "{}: images without a pose within {} s, left out: {}",
            path.display(),
            opts.max_skew,
            rec.unpaired_images
        );
    }
    Ok(rec
        .frames
        .into_iter()
        .enumerate()
        .map(|(k, f)| SweepFrame {
            name: format!("frame {k} (t = {:.3} s)", f.time),
            frame: GrayFrame {
                width: f.width,
                height: f.height,
                data: f.data,
            },
            mapping: f.mapping,
            b_m_s: f.b_m_s,
        })
        .collect())
}

/// Reads the sweep, tracks the contour along it, registers, reports.
pub(crate) fn run(a: RegisterArgs) -> Result<(), String> {
    let sweep = match (&a.poses, &a.igtl) {
        (_, Some(path)) => frames_of_recording(path, &a)?,
        (Some(poses), None) => frames_of_csv(poses, a.mapping)?,
        (None, None) => return Err("a pose CSV or --igtl FILE is needed".into()),
    };
    let opts = ExtractOptions {
        rays: usize::from(a.rays),
        ..ExtractOptions::default()
    };
    let mut tracker = ContourTracker::new(opts).map_err(|e| e.to_string())?;
    let mut views = Vec::new();
    let mut files = Vec::new();
    let mut last_centre: Option<Point2<f64>> = None;
    for f in sweep {
        let at = |m: String| format!("{}: {m}", f.name);
        let (frame, mapping) = (&f.frame, &f.mapping);
        let image = GrayImage::new(frame.width, frame.height, &frame.data)
            .map_err(|e| at(e.to_string()))?;
        let seed = || -> Result<Point2<f64>, sonoservo_features::FeatureError> {
            Ok(match (last_centre, a.seed) {
                (Some(c), _) => c,
                (None, Some(px)) => mapping.to_metric(&Point2::new(px[0], px[1])),
                (None, None) => sonoservo_features::image::best_seed(&image, mapping, &opts),
            })
        };
        // A sweep's frames are millimetres apart, beyond a tracking band:
        // each is detected afresh, from the last frame's centre, or from
        // the best of the frame's own seeds where that fails.
        tracker.forget();
        let points = match tracker.find(&image, mapping, seed) {
            Ok(p) => p.to_vec(),
            Err(_) if last_centre.is_some() => tracker
                .find(&image, mapping, || {
                    Ok::<_, sonoservo_features::FeatureError>(sonoservo_features::image::best_seed(
                        &image, mapping, &opts,
                    ))
                })
                .map_err(|e| at(e.to_string()))?
                .to_vec(),
            Err(e) => return Err(at(e.to_string())),
        };
        let n = points.len() as f64;
        last_centre = Some(Point2::from(
            points
                .iter()
                .fold(Vector3::zeros().xy(), |s, p| s + p.coords)
                / n,
        ));
        views.push(RegistrationView {
            b_m_s: f.b_m_s,
            points,
        });
        files.push(f.name);
    }
    let r = register(&views, None, &RegistrationOptions::default()).map_err(|e| e.to_string())?;
    if a.json {
        println!("{}", json(&r, &files));
    } else {
        print!("{}", table(&r, &files));
    }
    Ok(())
}

fn table(r: &Registration, files: &[String]) -> String {
    let sd = r.std_dev();
    let mut s = String::new();
    let points: usize = r.views.iter().map(|v| v.points).sum();
    let _ = writeln!(
        s,
        "registered from {} frames, {points} contour points",
        r.views.len()
    );
    let e = &r.egg;
    let _ = writeln!(
        s,
        "egg   a = {:.4} ± {:.4} cm, b = {:.4} ± {:.4} cm, c = {:.4} ± {:.4} cm, d = {:.4} ± {:.4} cm",
        e.a() * 100.0,
        sd[0] * 100.0,
        e.b() * 100.0,
        sd[1] * 100.0,
        e.c() * 100.0,
        sd[2] * 100.0,
        e.d() * 100.0,
        sd[3] * 100.0
    );
    let t = r.b_m_o.translation.vector * 100.0;
    let rpy = rpy_from_rotation(&r.b_m_o.rotation).map(f64::to_degrees);
    let _ = writeln!(
        s,
        "bMo   t = ({:.4}, {:.4}, {:.4}) ± ({:.4}, {:.4}, {:.4}) cm, rpy = ({:.3}, {:.3}, {:.3}) deg, rotation ± ({:.3}, {:.3}, {:.3}) deg",
        t.x,
        t.y,
        t.z,
        sd[4] * 100.0,
        sd[5] * 100.0,
        sd[6] * 100.0,
        rpy.x,
        rpy.y,
        rpy.z,
        sd[7].to_degrees(),
        sd[8].to_degrees(),
        sd[9].to_degrees()
    );
    let _ = writeln!(s, "residual σ = {:.4} mm", r.sigma * 1e3);
    let _ = writeln!(
        s,
        "\n{:<28} {:>6} {:>9} {:>9} outlier",
        "frame", "points", "rms mm", "max mm"
    );
    for (f, v) in files.iter().zip(&r.views) {
        let _ = writeln!(
            s,
            "{f:<28} {:>6} {:>9.4} {:>9.4} {}",
            v.points,
            v.rms * 1e3,
            v.max * 1e3,
            if v.outlier { "yes" } else { "" }
        );
    }
    if r.weak.is_empty() {
        let _ = writeln!(s, "\nobservability: the sweep fixes every parameter");
    } else {
        let _ = writeln!(s, "\nobservability: the sweep does not fix");
        for w in &r.weak {
            let names: Vec<&str> = w.parameters.iter().map(|(n, _)| *n).collect();
            let _ = writeln!(
                s,
                "  {} (singular value {:.1e} of the largest)",
                names.join(" + "),
                w.relative
            );
        }
    }
    s
}

fn json(r: &Registration, files: &[String]) -> String {
    let sd = r.std_dev();
    let rpy = rpy_from_rotation(&r.b_m_o.rotation);
    let t = r.b_m_o.translation.vector;
    serde_json::json!({
        "units": { "length": "m", "angle": "rad" },
        "egg": { "a": r.egg.a(), "b": r.egg.b(), "c": r.egg.c(), "d": r.egg.d() },
        "b_m_o": { "translation": [t.x, t.y, t.z], "rpy": [rpy.x, rpy.y, rpy.z] },
        "std_dev": PARAMETER_NAMES.iter().zip(sd).map(|(n, v)| (n.to_string(), serde_json::json!(v))).collect::<serde_json::Map<String, serde_json::Value>>(),
        "covariance": (0..10).map(|i| (0..10).map(|j| r.covariance[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "residual_sigma": r.sigma,
        "frames": files.iter().zip(&r.views).map(|(f, v)| serde_json::json!({
            "file": f, "points": v.points, "rms": v.rms, "max": v.max, "outlier": v.outlier
        })).collect::<Vec<_>>(),
        "weak": r.weak.iter().map(|w| serde_json::json!({
            "relative_singular_value": w.relative,
            "parameters": w.parameters.iter().map(|(n, _)| *n).collect::<Vec<_>>()
        })).collect::<Vec<_>>(),
        "singular_values": r.singular_values.iter().collect::<Vec<_>>(),
    })
    .to_string()
}

/// The frames' names in a sweep written by `sonoservo render --sweep`.
pub(crate) fn frame_name(k: usize) -> PathBuf {
    PathBuf::from(format!("frame_{k:03}.png"))
}
