//! `sonoservo views`: the paper's desired and initial views.

use nalgebra::Isometry3;
use sonoservo_features::{FEATURE_NAMES, convert_length_unit, features};
use sonoservo_geometry::{
    Egg, Section,
    pose::{pose_from_rpy, rpy_from_rotation},
};

use crate::{cm, deg, desired_pose};

/// A named probe pose `sMo` of the paper's scenarios.
struct View {
    name: &'static str,
    s_m_o: Isometry3<f64>,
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

pub(crate) fn run() -> Result<(), String> {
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
