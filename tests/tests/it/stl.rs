//! The STL reader against files numpy-stl 4.1.4 wrote
//! (`tools/mesh/make_stl.py`): the built-in lesion as binary and as ASCII
//! STL reads back as the OBJ it came from, and a moments scenario takes
//! an STL file.

use nalgebra::{Isometry3, Point2, Vector3};
use sonoservo_geometry::pose::pose_from_rpy;
use sonoservo_geometry::shape::Mesh;
use sonoservo_sim::moments::{BUILTIN_LESION, Body, MomentsScenario, builtin};

const BINARY: &[u8] = include_bytes!("../../data/stl/lesion-binary.stl");
const ASCII: &[u8] = include_bytes!("../../data/stl/lesion-ascii.stl");

fn area(points: &[Point2<f64>]) -> f64 {
    let n = points.len();
    (0..n)
        .map(|k| {
            let (a, b) = (points[k], points[(k + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        / 2.0
}

/// Both files weld to the OBJ's 162 vertices and 320 faces, enclose its
/// volume and numpy-stl's (`get_mass_properties`, 5.524123004e-06 m³, to
/// float32's precision), and cut the same sections.
#[test]
fn numpy_stl_files_read_as_the_obj() {
    let obj = Mesh::from_obj(BUILTIN_LESION).expect("the built-in lesion");
    for (name, bytes) in [("binary", BINARY), ("ascii", ASCII)] {
        let stl = Mesh::from_stl(bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(stl.parts().0.len(), obj.parts().0.len(), "{name}");
        assert_eq!(stl.parts().1.len(), obj.parts().1.len(), "{name}");
        let v = stl.volume();
        assert!((v / obj.volume() - 1.0).abs() < 1e-6, "{name}: {v}");
        assert!((v / 5.524123004e-6 - 1.0).abs() < 1e-6, "{name}: {v}");
        for k in 0..8 {
            let a = f64::from(k);
            // Planes within 4 mm of the lesion's centre, turned every way.
            let view: Isometry3<f64> = pose_from_rpy(
                &Vector3::new(0.0, 0.0, 0.001 * (a - 4.0)),
                &Vector3::new(0.3 * a, -0.2 * a, 0.7 * a),
            );
            let (Ok(s), Ok(o)) = (stl.section(&view), obj.section(&view)) else {
                panic!("{name}: view {k} does not cut both");
            };
            let (sa, oa) = (area(&s.points), area(&o.points));
            assert!(
                (sa / oa - 1.0).abs() < 1e-5,
                "{name} view {k}: {sa} against {oa}"
            );
        }
    }
}

/// A moments scenario's `file` may be an STL (binary here, in metres), and
/// a file of another extension is refused by name.
#[test]
fn a_moments_scenario_reads_an_stl_mesh() {
    let dir = std::env::temp_dir().join(format!("sonoservo-stl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("lesion.stl"), BINARY).unwrap();
    let (_, text) = builtin()
        .into_iter()
        .find(|(n, _)| *n == "moments-mesh.toml")
        .unwrap();
    let stl_text = text.replace("\"built-in lesion\"", "\"lesion.stl\"");
    let sc = MomentsScenario::from_toml("stl", &stl_text).unwrap();
    // The scenario's unit is the millimetre: the file's vertices (metres)
    // are read as millimetres, a thousandth of the built-in's size.
    let Body::Mesh(m) = sc.object(Some(&dir)).unwrap() else {
        panic!("a mesh");
    };
    let built_in = Mesh::from_obj(BUILTIN_LESION).unwrap().volume();
    assert!((m.volume() / (built_in * 1e-9) - 1.0).abs() < 1e-6);
    let ply = MomentsScenario::from_toml(
        "ply",
        &text.replace("\"built-in lesion\"", "\"lesion.ply\""),
    )
    .unwrap();
    let e = ply.object(Some(&dir)).unwrap_err().to_string();
    assert!(e.contains(".obj or .stl"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
