//! `sonoservo render`: the B-mode frame at a probe pose, as PNG or PGM.

use std::path::PathBuf;

use sonoservo_geometry::{Egg, pose::pose_from_rpy};
use sonoservo_sim::bmode::{BMode, BModeOptions, Scatterers, pgm, png_bytes};
use sonoservo_sim::moments::{Body, MomentsScenario};
use sonoservo_sim::report::write_atomic;

use crate::args::list;
use crate::{cm, deg, desired_pose};

/// `sonoservo render`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct RenderArgs {
    /// The probe pose sMo: translation in cm, roll-pitch-yaw in degrees
    /// (default: the paper's desired view -1,-4,0.3,-20,30,-40, or the
    /// --object scenario's desired view).
    #[arg(long, value_parser = list::<6>, value_name = "TX,TY,TZ,R,P,Y", allow_hyphen_values = true)]
    pose: Option<[f64; 6]>,
    /// Seed of the scatterer phantom.
    #[arg(long, default_value = "1")]
    seed: u64,
    /// A curvilinear array (60 mm radius, 60 deg sector) instead of the
    /// linear one.
    #[arg(long)]
    convex: bool,
    /// Scatterers at points, one per cube of this edge (mm, 0.1 to 1),
    /// whose speckle stays correlated over the slice's thickness as a
    /// scanner's does, instead of the lattice (docs/bmode.md, "Scatterers
    /// at points"). Not with a mesh --object.
    #[arg(long, value_name = "MM", value_parser = crate::args::positive)]
    point_scatterers: Option<f64>,
    /// Render the object of this moments scenario (a harmonic lesion, a
    /// superellipsoid, a mesh or an egg: `scenarios/moments-*.toml`)
    /// instead of the paper's egg.
    #[arg(long, value_name = "SCENARIO.toml", conflicts_with = "sweep")]
    object: Option<PathBuf>,
    /// The output file, .png or .pgm (with --sweep: a directory).
    #[arg(long, default_value = "frame.png", value_name = "FILE")]
    out: PathBuf,
    /// A freehand-like sweep instead of one frame: N frames along the
    /// probe's z, centred on the pose, written with `poses.csv` (bMs per
    /// frame, the object at the paper's bMo) and `truth.json` into --out.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(2..=1000))]
    sweep: Option<u16>,
    /// The sweep's step between frames, mm.
    #[arg(long, default_value_t = 2.0, value_parser = crate::args::positive, value_name = "MM")]
    step: f64,
    /// With --sweep: also write the sweep as an OpenIGTLink recording,
    /// `sweep.igtl` (per frame the TRANSFORM ProbeToBase and the IMAGE
    /// Image, 25 Hz), which `sonoservo register --igtl` reads.
    #[arg(long, requires = "sweep")]
    igtl: bool,
}

/// Renders the frame and writes it.
pub(crate) fn run(args: RenderArgs) -> Result<(), String> {
    let RenderArgs {
        pose,
        seed,
        convex,
        point_scatterers,
        object,
        out,
        sweep,
        step,
        igtl,
    } = args;
    let scatterers = match point_scatterers {
        None => Scatterers::Lattice,
        Some(mm) if (0.1..=1.0).contains(&mm) => Scatterers::Points { spacing: mm * 1e-3 },
        Some(mm) => return Err(format!("--point-scatterers {mm}: from 0.1 to 1 mm")),
    };
    let pose = pose.map(|v| pose_from_rpy(&cm([v[0], v[1], v[2]]), &deg([v[3], v[4], v[5]])));
    let convex = convex.then(sonoservo_sim::bmode::ConvexArray::default);
    let object = object.map(|f| load_object(&f)).transpose()?;
    let s_m_o = match (pose, &object) {
        (Some(p), _) => p,
        (None, Some((_, view))) => *view,
        (None, None) => desired_pose(),
    };
    let mut b = BMode::new(BModeOptions {
        seed,
        convex,
        scatterers,
        ..BModeOptions::default()
    })
    .map_err(|e| e.to_string())?
    .with_all_cores();
    let mut frame = b.frame();
    if let Some(n) = sweep {
        return render_sweep(&mut b, &s_m_o, (usize::from(n), step * 1e-3), &out, igtl);
    }
    match &object {
        Some((body, _)) => b.render_body(body, &s_m_o, &mut frame),
        None => b.render(&Egg::paper(), &s_m_o, &mut frame),
    }
    .map_err(|e| e.to_string())?;
    let bytes = match out.extension().and_then(|e| e.to_str()) {
        Some("pgm") => pgm(&frame),
        Some("png") => png_bytes(&frame).map_err(|e| e.to_string())?,
        _ => {
            return Err(format!(
                "{}: the output must end in .png or .pgm",
                out.display()
            ));
        }
    };
    write_atomic(&out, &bytes).map_err(|e| e.to_string())?;
    println!(
        "{} × {} B-mode frame written to {}",
        frame.cols,
        frame.rows,
        out.display()
    );
    Ok(())
}

/// A moments scenario's object and desired view.
fn load_object(file: &std::path::Path) -> Result<(Body, nalgebra::Isometry3<f64>), String> {
    let sc = MomentsScenario::load(file).map_err(|e| format!("--object: {e}"))?;
    let body = sc.object(file.parent()).map_err(|e| e.to_string())?;
    Ok((body, sc.desired_view()))
}

/// The paper's object pose `bMo` (SPEC.md: `oMb` translation −1, −1, −1
/// cm, roll-pitch-yaw −10, −10, −10°), inverted.
fn paper_b_m_o() -> nalgebra::Isometry3<f64> {
    pose_from_rpy(&cm([-1.0, -1.0, -1.0]), &deg([-10.0, -10.0, -10.0])).inverse()
}

/// `n` frames `step` (m) apart along the probe's z, centred on `s_m_o`,
/// the object at the paper's `bMo`: the frames, `poses.csv` and
/// `truth.json` in `dir`.
fn render_sweep(
    b: &mut BMode,
    s_m_o: &nalgebra::Isometry3<f64>,
    (n, step): (usize, f64),
    dir: &std::path::Path,
    igtl: bool,
) -> Result<(), String> {
    use sonoservo_node::recording::{RecordingOptions, append_frame};
    use std::fmt::Write as _;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let egg = Egg::paper();
    let b_m_o = paper_b_m_o();
    let centre = b_m_o * s_m_o.inverse();
    let mut csv = format!("{}\n", crate::register::POSES_HEADER);
    let mut frame = b.frame();
    let mut recording = Vec::new();
    for k in 0..n {
        let z = step * (k as f64 - (n as f64 - 1.0) / 2.0);
        let b_m_s = centre * nalgebra::Translation3::new(0.0, 0.0, z);
        b.render(&egg, &(b_m_s.inverse() * b_m_o), &mut frame)
            .map_err(|e| format!("frame {k}: {e}"))?;
        let name = crate::register::frame_name(k);
        write_atomic(
            &dir.join(&name),
            &png_bytes(&frame).map_err(|e| e.to_string())?,
        )
        .map_err(|e| e.to_string())?;
        if igtl {
            let pixels = (frame.cols, frame.rows, &frame.data[..]);
            append_frame(
                &mut recording,
                &RecordingOptions::default(),
                0.04 * k as f64,
                pixels,
                &frame.mapping,
                &b_m_s,
            )
            .map_err(|e| e.to_string())?;
        }
        let t = b_m_s.translation.vector;
        let r = sonoservo_geometry::pose::rpy_from_rotation(&b_m_s.rotation);
        let _ = writeln!(
            csv,
            "{},{:e},{:e},{:e},{:e},{:e},{:e}",
            name.display(),
            t.x,
            t.y,
            t.z,
            r.x,
            r.y,
            r.z
        );
    }
    write_atomic(&dir.join("poses.csv"), csv.as_bytes()).map_err(|e| e.to_string())?;
    if igtl {
        write_atomic(&dir.join("sweep.igtl"), &recording).map_err(|e| e.to_string())?;
    }
    let t = b_m_o.translation.vector;
    let r = sonoservo_geometry::pose::rpy_from_rotation(&b_m_o.rotation);
    let truth = serde_json::json!({
        "units": { "length": "m", "angle": "rad" },
        "egg": { "a": egg.a(), "b": egg.b(), "c": egg.c(), "d": egg.d() },
        "b_m_o": { "translation": [t.x, t.y, t.z], "rpy": [r.x, r.y, r.z] },
        "mapping": {
            "sx": frame.mapping.sx(),
            "sy": frame.mapping.sy(),
            "ixc": frame.mapping.centre().x,
            "iyc": frame.mapping.centre().y,
        },
    })
    .to_string();
    write_atomic(&dir.join("truth.json"), truth.as_bytes()).map_err(|e| e.to_string())?;
    println!(
        "{n} frames {:.1} mm apart, poses.csv{} and truth.json written to {}",
        step * 1e3,
        if igtl { ", sweep.igtl" } else { "" },
        dir.display()
    );
    Ok(())
}
