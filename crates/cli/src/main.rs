//! `sonoservo`: the command line of the sonoservo workspace.
//!
//! - `sonoservo` / `sonoservo run [FILE...] [--out DIR]`: runs scenarios
//!   (default: the paper's built-in tasks 1–3) and writes CSV logs, SVG plots
//!   and `report.html` into `DIR` (default `out/`), then prints a summary.
//! - `sonoservo views`: the paper's built-in views (SPEC.md):
//!   for the desired probe pose and each task's initial pose, whether the
//!   image plane cuts the egg, how deeply, and the 9 features.
//! - `sonoservo render`: a synthesised B-mode frame; `sonoservo extract`:
//!   the contour, features and an overlay from a PNG or PGM frame.
//! - `sonoservo inspect`: one egg and probe pose in full: coefficients,
//!   features, `L_s` and its conditioning, as a table or JSON.
//!
//! Lengths on the command line and in the tables are in the paper's
//! centimetres, angles in degrees; the library works in SI.

use std::process::ExitCode;

mod extract;
mod inspect;
mod render;
mod run;
mod sweep;

use nalgebra::{Isometry3, Vector3};
use sonoservo_features::{FEATURE_NAMES, convert_length_unit, features};
use sonoservo_geometry::{
    Egg, Section,
    pose::{pose_from_rpy, rpy_from_rotation},
};

const USAGE: &str = "\
usage: sonoservo [COMMAND] [OPTIONS]

commands:
  run [FILE...] [--out DIR]
            (default) run scenario files (default: the paper's tasks 1-3,
            built in) and write logs, plots and report.html into DIR (out/)
  sweep [--starts N] [--max-translation CM] [--max-rotation DEG] [--seed S]
        [--iterations N] [--out DIR]
            the convergence basin: N random starts (default 200, up to 2 cm
            and 20 deg) for the ESM law with on-line estimation, with bMo
            known, the classical law, and +/-1 px noise (the paper's method
            and the robust one); CSV per configuration, success-rate plot
  render [--pose TX,TY,TZ,R,P,Y] [--seed S] [--convex] [--out FILE.png|.pgm]
            the B-mode frame (576x768) the probe sees at a pose (cm, deg;
            default: the desired view); --convex: a curvilinear array
            (60 mm radius, 60 deg sector) instead of the linear one
  extract IMAGE [--mapping SX,SY,IXC,IYC] [--at COL,ROW] [--rays N]
        [--overlay FILE.png] [--json]
            the contour in an 8-bit grayscale PNG or PGM frame (rays from
            --at, default the darkest 2 mm square), the features of the
            fitted cubic, and an overlay PNG (default IMAGE-overlay.png);
            --mapping in mm per pixel and pixels (default: the synthesiser's
            576x768 frame)
  views     the paper's desired and initial views: section depth and
            features s = a_ij/a30
  inspect   one view in full: coefficients, features, L_s, singular values
            --egg A,B,C,D            egg parameters, cm (default: the paper's 2,3,2.5,0.7)
            --pose TX,TY,TZ,R,P,Y    sMo: translation in cm, roll-pitch-yaw in degrees
                                     (default: the desired pose -1,-4,0.3,-20,30,-40)
            --json                   JSON instead of a table

  -h, --help     this text
  -V, --version  the version

Lengths are in cm and angles in degrees (the paper's units); features and
L_s are shown for cm, cm/s and rad/s.
";

/// A named probe pose `sMo` of the paper's scenarios.
struct View {
    name: &'static str,
    s_m_o: Isometry3<f64>,
}

pub(crate) fn cm(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v) * 0.01
}

pub(crate) fn deg(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v).map(f64::to_radians)
}

/// SPEC.md's desired pose `sMo*`.
pub(crate) fn desired_pose() -> Isometry3<f64> {
    pose_from_rpy(&cm([-1.0, -4.0, 0.3]), &deg([-20.0, 30.0, -40.0]))
}

/// SPEC.md's desired pose and the tasks' initial poses. With the
/// displacement `D` the desired probe pose in the initial probe frame,
/// `bMs* = bMs0·D`, so the initial view is `sMo0 = D·sMo*`.
fn paper_views() -> Vec<View> {
    let desired = desired_pose();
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
    println!();
    println!("(sonoservo inspect --help for one view in full)");
    Ok(())
}

/// No backtrace ever reaches the user: a reader that closes the pipe early
/// (`sonoservo views | head`) ends the program quietly, and any other panic
/// is one line that says it is a bug.
fn quiet_panics() {
    std::panic::set_hook(Box::new(|info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("no message");
        if msg.contains("Broken pipe") {
            std::process::exit(0);
        }
        let at = info
            .location()
            .map_or(String::new(), |l| format!(" at {}:{}", l.file(), l.line()));
        eprintln!("error: internal error{at}: {msg} (a bug: please report it)");
    }));
}

fn main() -> ExitCode {
    quiet_panics();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        None => run::run(&[]),
        Some("run") => run::run(&args[1..]),
        Some("sweep") => sweep::run(&args[1..]),
        Some("render") => render::run(&args[1..]),
        Some("extract") => extract::run(&args[1..]),
        Some("views") if args.len() == 1 => show_views(),
        Some("inspect") => inspect::run(&args[1..]),
        Some("-h" | "--help") => {
            print!("{USAGE}");
            Ok(())
        }
        Some("-V" | "--version") => {
            println!("sonoservo {}", env!("CARGO_PKG_VERSION"));
            Ok(())
        }
        _ => Err(format!(
            "unknown arguments {:?} (sonoservo --help lists the commands)",
            args
        )),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
