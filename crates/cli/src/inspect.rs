//! `sonoservo inspect`: one egg and probe pose in full.

use nalgebra::Isometry3;
use serde_json::json;
use sonoservo_features::{FEATURE_NAMES, convert_length_unit};
use sonoservo_geometry::{Egg, MONOMIALS, Section, pose::pose_from_rpy};
use sonoservo_interaction::{Conditioning, Interaction, convert_length_unit as convert_l};

use crate::args::list;
use crate::{cm, deg, desired_pose};

const SCREW: [&str; 6] = ["vx", "vy", "vz", "wx", "wy", "wz"];

struct Options {
    egg: Egg,
    egg_cm: [f64; 4],
    pose_cm_deg: [f64; 6],
    s_m_o: Isometry3<f64>,
    json: bool,
}

/// `sonoservo inspect`'s arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct InspectArgs {
    /// The egg's parameters, cm.
    #[arg(long, value_parser = list::<4>, value_name = "A,B,C,D", default_value = "2,3,2.5,0.7")]
    egg: [f64; 4],
    /// sMo: translation in cm, roll-pitch-yaw in degrees (default: the
    /// paper's desired view -1,-4,0.3,-20,30,-40).
    #[arg(long, value_parser = list::<6>, value_name = "TX,TY,TZ,R,P,Y", allow_hyphen_values = true)]
    pose: Option<[f64; 6]>,
    /// JSON instead of a table.
    #[arg(long)]
    json: bool,
}

fn parse(args: InspectArgs) -> Result<Options, String> {
    let egg_cm = args.egg;
    let json = args.json;
    let pose = args.pose.unwrap_or([-1.0, -4.0, 0.3, -20.0, 30.0, -40.0]);
    let egg = Egg::new(
        egg_cm[0] * 0.01,
        egg_cm[1] * 0.01,
        egg_cm[2] * 0.01,
        egg_cm[3] * 0.01,
    )
    .map_err(|e| format!("--egg: {e}"))?;
    let s_m_o = if args.pose.is_some() {
        pose_from_rpy(
            &cm([pose[0], pose[1], pose[2]]),
            &deg([pose[3], pose[4], pose[5]]),
        )
    } else {
        desired_pose()
    };
    Ok(Options {
        egg,
        egg_cm,
        pose_cm_deg: pose,
        s_m_o,
        json,
    })
}

/// Prints the view in full.
pub(crate) fn run(args: InspectArgs) -> Result<(), String> {
    let o = parse(args)?;
    let section = Section::new(&o.egg, &o.s_m_o).map_err(|e| e.to_string())?;
    let i = Interaction::of_section(&section, &Default::default()).map_err(|e| e.to_string())?;
    let s_cm = convert_length_unit(&i.features, 0.01);
    let l_cm = convert_l(&i.matrix, 0.01);
    let cond_cm = Conditioning::of(&l_cm);
    let cond_si = i.conditioning();
    if o.json {
        let coeff_names: Vec<String> = MONOMIALS.iter().map(|(a, b)| format!("a{a}{b}")).collect();
        let rows = |m: &nalgebra::SMatrix<f64, 9, 6>| -> Vec<Vec<f64>> {
            (0..9)
                .map(|r| (0..6).map(|c| m[(r, c)]).collect())
                .collect()
        };
        let doc = json!({
            "egg_cm": { "a": o.egg_cm[0], "b": o.egg_cm[1], "c": o.egg_cm[2], "d": o.egg_cm[3] },
            "pose": { "translation_cm": &o.pose_cm_deg[..3], "rpy_deg": &o.pose_cm_deg[3..] },
            "section_depth": section.depth(),
            "coefficients_si": { "names": coeff_names, "values": i.coefficients.coeffs },
            "features": { "names": FEATURE_NAMES, "cm": s_cm.as_slice(), "si": i.features.as_slice() },
            "interaction": {
                "columns": SCREW,
                "cm": rows(&l_cm),
                "si": rows(&i.matrix),
            },
            "conditioning": {
                "cm": { "singular_values": cond_cm.singular_values.as_slice(), "condition_number": cond_cm.condition_number },
                "si": { "singular_values": cond_si.singular_values.as_slice(), "condition_number": cond_si.condition_number },
            },
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    let p = o.pose_cm_deg;
    println!(
        "egg (cm): a={} b={} c={} d={}",
        o.egg_cm[0], o.egg_cm[1], o.egg_cm[2], o.egg_cm[3]
    );
    println!(
        "sMo: translation ({}, {}, {}) cm, roll-pitch-yaw ({}, {}, {}) deg",
        p[0], p[1], p[2], p[3], p[4], p[5]
    );
    println!(
        "section depth: {:.4} (1 = through the widest section's centre)",
        section.depth()
    );
    println!();
    println!("coefficients a_ij (SI: F dimensionless, x and y in m):");
    for ((a, b), v) in MONOMIALS.iter().zip(i.coefficients.coeffs.iter()) {
        println!("  a{a}{b} = {v:>14.6e}");
    }
    println!();
    println!("features and L_s (cm, cm/s, rad/s):");
    print!("  {:<5} {:>12} |", "", "s");
    for c in SCREW {
        print!(" {c:>11}");
    }
    println!();
    for r in 0..9 {
        print!("  {:<5} {:>12.6} |", FEATURE_NAMES[r], s_cm[r]);
        for c in 0..6 {
            print!(" {:>11.4}", l_cm[(r, c)]);
        }
        println!();
    }
    println!();
    print!("singular values of L_s (cm):");
    for v in cond_cm.singular_values.iter() {
        print!(" {v:.4e}");
    }
    println!();
    println!("condition number (cm): {:.4e}", cond_cm.condition_number);
    println!(
        "condition number (SI): {:.4e}  (depends on the units: the features' scales differ)",
        cond_si.condition_number
    );
    Ok(())
}
