//! `sonoservo render`: the B-mode frame at a probe pose, as PNG or PGM.

use std::path::PathBuf;

use sonoservo_geometry::{Egg, pose::pose_from_rpy};
use sonoservo_sim::bmode::{BMode, BModeOptions, pgm, png_bytes};
use sonoservo_sim::report::write_atomic;

use crate::args::list;
use crate::{cm, deg, desired_pose};

/// `sonoservo render`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct RenderArgs {
    /// The probe pose sMo: translation in cm, roll-pitch-yaw in degrees
    /// (default: the paper's desired view -1,-4,0.3,-20,30,-40).
    #[arg(long, value_parser = list::<6>, value_name = "TX,TY,TZ,R,P,Y", allow_hyphen_values = true)]
    pose: Option<[f64; 6]>,
    /// Seed of the scatterer phantom.
    #[arg(long, default_value = "1")]
    seed: u64,
    /// A curvilinear array (60 mm radius, 60 deg sector) instead of the
    /// linear one.
    #[arg(long)]
    convex: bool,
    /// The output file, .png or .pgm.
    #[arg(long, default_value = "frame.png", value_name = "FILE")]
    out: PathBuf,
}

/// Renders the frame and writes it.
pub(crate) fn run(args: RenderArgs) -> Result<(), String> {
    let RenderArgs {
        pose,
        seed,
        convex,
        out,
    } = args;
    let pose = pose.map(|v| pose_from_rpy(&cm([v[0], v[1], v[2]]), &deg([v[3], v[4], v[5]])));
    let convex = convex.then(sonoservo_sim::bmode::ConvexArray::default);
    let s_m_o = pose.unwrap_or_else(desired_pose);
    let mut b = BMode::new(BModeOptions {
        seed,
        convex,
        ..BModeOptions::default()
    })
    .map_err(|e| e.to_string())?;
    let mut frame = b.frame();
    b.render(&Egg::paper(), &s_m_o, &mut frame)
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
