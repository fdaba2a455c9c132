//! `sonoservo`: the command line of the sonoservo workspace.
//!
//! With no arguments it shows the paper's built-in views (SPEC.md): for the
//! desired probe pose and each task's initial pose, whether the image plane
//! cuts the egg, how deeply, and the 9 features of the section, in the
//! paper's centimetre units. The closed-loop runs grow here issue by issue.

use std::process::ExitCode;

use nalgebra::{Isometry3, Vector3};
use sonoservo_features::{FEATURE_NAMES, convert_length_unit, features};
use sonoservo_geometry::{
    Egg, Section,
    pose::{pose_from_rpy, rpy_from_rotation},
};

const USAGE: &str = "\
usage: sonoservo [views]

  views   (default) the paper's desired and initial views: section depth and
          features s = a_ij/a30 (cm units)
  -h, --help     this text
  -V, --version  the version
";

/// A named probe pose `sMo` of the paper's scenarios.
struct View {
    name: &'static str,
    s_m_o: Isometry3<f64>,
}

fn cm(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v) * 0.01
}

fn deg(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v).map(f64::to_radians)
}

/// SPEC.md's desired pose and the tasks' initial poses. With the
/// displacement `D` the desired probe pose in the initial probe frame,
/// `bMs* = bMs0·D`, so the initial view is `sMo0 = D·sMo*`.
fn paper_views() -> Vec<View> {
    let desired = pose_from_rpy(&cm([-1.0, -4.0, 0.3]), &deg([-20.0, 30.0, -40.0]));
    let d1 = pose_from_rpy(&cm([2.0, 0.3, 0.2]), &deg([10.0, 20.0, -5.0]));
    let d2 = pose_from_rpy(&cm([1.6, -0.5, -0.4]), &deg([10.0, 20.0, 15.0]));
    vec![
        View {
            name: "desired",
            s_m_o: desired,
        },
        View {
            name: "task 1 start",
            s_m_o: d1 * desired,
        },
        View {
            name: "task 2/3 start",
            s_m_o: d2 * desired,
        },
    ]
}

fn show_views() -> Result<(), String> {
    let egg = Egg::paper();
    println!(
        "sonoservo {} - the paper's views (Bachta & Krupa 2006), egg a={:.2} b={:.2} c={:.2} d={:.2} cm",
        env!("CARGO_PKG_VERSION"),
        egg.a() * 100.0,
        egg.b() * 100.0,
        egg.c() * 100.0,
        egg.d() * 100.0
    );
    println!();
    print!(
        "{:<15} {:>22} {:>22} {:>6}",
        "view", "sto (cm)", "sRo rpy (deg)", "depth"
    );
    for n in FEATURE_NAMES {
        print!(" {n:>9}");
    }
    println!();
    for v in paper_views() {
        let t = v.s_m_o.translation.vector * 100.0;
        let r = rpy_from_rotation(&v.s_m_o.rotation).map(f64::to_degrees);
        let section = Section::new(&egg, &v.s_m_o).map_err(|e| format!("{}: {e}", v.name))?;
        let s = features(section.cubic()).map_err(|e| format!("{}: {e}", v.name))?;
        let s = convert_length_unit(&s, 0.01);
        print!(
            "{:<15} {:>6.2} {:>6.2} {:>6.2}   {:>6.1} {:>6.1} {:>6.1}   {:>5.3}",
            v.name,
            t.x,
            t.y,
            t.z,
            r.x,
            r.y,
            r.z,
            section.depth()
        );
        for x in s.iter() {
            print!(" {x:>9.4}");
        }
        println!();
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>()
        .as_slice()
    {
        [] | ["views"] => show_views(),
        ["-h" | "--help"] => {
            print!("{USAGE}");
            Ok(())
        }
        ["-V" | "--version"] => {
            println!("sonoservo {}", env!("CARGO_PKG_VERSION"));
            Ok(())
        }
        other => Err(format!("unknown arguments {other:?}\n{USAGE}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
