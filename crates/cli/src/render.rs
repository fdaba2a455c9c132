//! `sonoservo render`: the B-mode frame at a probe pose, as PNG or PGM.

use std::path::PathBuf;

use sonoservo_geometry::{Egg, pose::pose_from_rpy};
use sonoservo_sim::bmode::{BMode, BModeOptions, pgm, png_bytes};
use sonoservo_sim::report::write_atomic;

use crate::{cm, deg, desired_pose};

/// Runs `render` with the arguments after the command name.
pub(crate) fn run(args: &[String]) -> Result<(), String> {
    let mut out = PathBuf::from("frame.png");
    let mut pose = None;
    let mut seed = 1;
    let mut convex = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(it.next().ok_or("--out needs a file (.png or .pgm)")?),
            "--seed" => {
                seed = it
                    .next()
                    .and_then(|s| s.parse().ok())
                    .ok_or("--seed needs a non-negative integer")?
            }
            "--pose" => {
                let text = it
                    .next()
                    .ok_or("--pose needs TX,TY,TZ,ROLL,PITCH,YAW (cm, deg)")?;
                let v: Vec<f64> = text
                    .split(',')
                    .map(|s| s.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| format!("--pose: {text:?} is not 6 numbers"))?;
                if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
                    return Err(format!("--pose takes 6 finite numbers, got {text:?}"));
                }
                pose = Some(pose_from_rpy(
                    &cm([v[0], v[1], v[2]]),
                    &deg([v[3], v[4], v[5]]),
                ));
            }
            "--convex" => convex = Some(sonoservo_sim::bmode::ConvexArray::default()),
            other => {
                return Err(format!(
                    "render: unknown option {other:?} (see sonoservo --help)"
                ));
            }
        }
    }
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
