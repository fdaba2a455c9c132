//! Hostile inputs to the geometry and features layers: every one returns a
//! value or a typed error, never a panic.

use nalgebra::{Isometry3, Point2, Quaternion, Translation3, UnitQuaternion, Vector2};
use proptest::prelude::*;
use sonoservo_features::{
    FeatureOptions, GradientOneOptions, algebraic_fit, estimate_normals, features_from_cubic,
    gradient_one_fit, gradient_one_fit_ordered,
};
use sonoservo_geometry::{Cubic, Egg, PixelMapping, Section, section_coefficients};

/// Any f64, with the special values well represented.
fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(f64::MIN_POSITIVE),
        Just(f64::MAX),
        -1e3f64..1e3,
        -0.1f64..0.1,
        proptest::num::f64::ANY,
    ]
}

proptest! {
    #![proptest_config(sonoservo_tests::config(2000))]

    #[test]
    fn eggs_sections_and_contours(a in any_f64(), b in any_f64(), c in any_f64(), d in any_f64(),
                                   q in proptest::array::uniform4(any_f64()),
                                   t in proptest::array::uniform3(any_f64()),
                                   ox in any_f64(), oy in any_f64(), n in 0usize..40) {
        let egg = Egg::new(a, b, c, d).unwrap_or_else(|_| Egg::paper());
        let rot = UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3]));
        let m = Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), rot);
        let _ = section_coefficients(&egg, &m);
        if let Ok(s) = Section::new(&egg, &m) {
            let _ = s.contour(n, None);
            let _ = s.contour(n, Some(Point2::new(ox, oy)));
        }
        let _ = PixelMapping::new(a, b, c, d).map(|p| p.to_metric(&p.to_pixel(&Point2::new(ox, oy))));
    }

    #[test]
    fn features_and_fits(coeffs in proptest::array::uniform10(any_f64()),
                         pts in proptest::collection::vec((any_f64(), any_f64()), 0..30),
                         mu in any_f64(), ridge in any_f64(), l in any_f64(), r in any_f64()) {
        let _ = features_from_cubic(&Cubic::new(coeffs), &FeatureOptions { min_a30_ratio: r, reference_length: l });
        let pts: Vec<_> = pts.into_iter().map(|(x, y)| Point2::new(x, y)).collect();
        let opts = GradientOneOptions { mu, ridge, ..Default::default() };
        let _ = gradient_one_fit_ordered(&pts, &opts);
        let _ = gradient_one_fit_ordered(&pts, &GradientOneOptions::default());
        let normals = vec![Vector2::new(1.0, 0.0); pts.len()];
        let _ = gradient_one_fit(&pts, &normals, &GradientOneOptions::default());
        let _ = algebraic_fit(&pts);
        let mut out = vec![Vector2::zeros(); pts.len()];
        let _ = estimate_normals(&pts, &mut out);
    }
}

/// A valid scenario, mutated: lines dropped, values replaced by hostile
/// tokens, keys misspelt. Parsing never panics, and every error is one line
/// that names the file.
fn mutated_scenario() -> impl Strategy<Value = String> {
    let base = include_str!("../../../scenarios/task3-noise.toml");
    let lines: Vec<String> = base.lines().map(str::to_string).collect();
    let n = lines.len();
    let token = prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("1e400".to_string()),
        Just("\"text\"".to_string()),
        Just("[1, 2]".to_string()),
        Just("{ a = 1 }".to_string()),
        Just("true".to_string()),
        Just("".to_string()),
        "[a-z0-9_.\\-\"\\[\\]{}=, ]{0,12}",
    ];
    proptest::collection::vec((0..n, 0u8..4, token), 1..4).prop_map(move |edits| {
        let mut l = lines.clone();
        for (i, kind, tok) in edits {
            let i = i % l.len().max(1);
            match kind {
                0 => {
                    l.remove(i);
                }
                1 => {
                    if let Some((k, _)) = l[i].split_once('=') {
                        l[i] = format!("{k}= {tok}");
                    }
                }
                2 => l[i] = l[i].replacen(|c: char| c.is_ascii_lowercase(), "x", 1),
                _ => l.insert(i, tok),
            }
            if l.is_empty() {
                l.push(String::new());
            }
        }
        l.join("\n")
    })
}

proptest! {
    #![proptest_config(sonoservo_tests::config(1000))]

    #[test]
    fn scenario_files_never_panic(text in mutated_scenario()) {
        match sonoservo_sim::Scenario::from_toml("fuzz.toml", &text) {
            Ok(s) => {
                // A scenario that parses must also run without panicking
                // (briefly: a few steps).
                let mut s = s;
                s.control.max_iterations = std::num::NonZeroUsize::new(3).unwrap();
                let _ = sonoservo_sim::run(&s, |_| {});
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.starts_with("fuzz.toml"), "{msg}");
                prop_assert_eq!(msg.lines().count(), 1, "{}", msg);
            }
        }
    }
}

/// A valid 8-bit grey PNG or PGM of a small dark disc, then mutated:
/// bytes overwritten, cut short or inserted.
fn mutated_image() -> impl Strategy<Value = Vec<u8>> {
    let (w, h) = (24u32, 18u32);
    let data: Vec<u8> = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64 - 12.0, (i / w) as f64 - 9.0);
            if x * x + y * y < 25.0 { 40 } else { 200 }
        })
        .collect();
    let png_bytes = sonoservo_sim::bmode::png_bytes(&sonoservo_sim::bmode::Frame {
        rows: h as usize,
        cols: w as usize,
        data: data.clone(),
        mapping: PixelMapping::new(1e-3, -1e-3, 12.0, 9.0).unwrap(),
    })
    .unwrap();
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend_from_slice(&data);
    let bases = [png_bytes, pgm];
    (0usize..2).prop_flat_map(move |b| mutated(bases[b].clone()))
}

proptest! {
    #![proptest_config(sonoservo_tests::config(2000))]

    /// Image files: a frame or one line that names the file; and a frame
    /// that decodes goes through the extractor without a panic, from any
    /// ray origin and pixel mapping.
    #[test]
    fn image_files_never_panic(bytes in mutated_image(),
                               cx in any_f64(), cy in any_f64(),
                               sx in any_f64(), sy in any_f64()) {
        use sonoservo_features::image::{ExtractOptions, GrayImage, extract_contour, track_contour};
        match sonoservo_sim::image_io::decode_image(&bytes, "fuzz.img") {
            Ok(f) => {
                prop_assert_eq!(f.data.len(), f.width * f.height);
                let img = GrayImage::new(f.width, f.height, &f.data).unwrap();
                let maps = [PixelMapping::new(1e-3, -1e-3, 12.0, 9.0).ok(), PixelMapping::new(sx, sy, 12.0, 9.0).ok()];
                for map in maps.into_iter().flatten() {
                    let mut pts = [Point2::origin(); 20];
                    let opts = ExtractOptions { max_radius: 0.02, ..ExtractOptions::default() };
                    let _ = extract_contour(&img, &map, &Point2::new(cx, cy), &opts, &mut pts);
                    let prev = [Point2::new(cx, cy), Point2::new(0.004, 0.0), Point2::new(0.0, 0.004)];
                    let _ = track_contour(&img, &map, &prev, &opts, &mut pts);
                }
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.starts_with("fuzz.img: "), "{}", msg);
                prop_assert_eq!(msg.lines().count(), 1, "{}", msg);
            }
        }
    }

    /// Random, blank, saturated and tiny images straight to the extractor.
    #[test]
    fn raw_images_never_panic(w in 0usize..40, h in 0usize..40, fill in prop_oneof![Just(0u8), Just(255u8), any::<u8>()],
                              noise in proptest::collection::vec(any::<u8>(), 0..64),
                              cx in any_f64(), cy in any_f64()) {
        use sonoservo_features::image::{ExtractOptions, GrayImage, extract_contour};
        let mut data = vec![fill; w * h];
        for (i, v) in noise.iter().enumerate() {
            if !data.is_empty() {
                let k = (i * 7919) % data.len();
                data[k] = *v;
            }
        }
        match GrayImage::new(w, h, &data) {
            Ok(img) => {
                let map = PixelMapping::new(1e-3, -1e-3, w as f64 / 2.0, h as f64 / 2.0).unwrap();
                let mut pts = [Point2::origin(); 20];
                let _ = extract_contour(&img, &map, &Point2::new(cx, cy), &ExtractOptions::default(), &mut pts);
            }
            Err(e) => prop_assert!(w < 3 || h < 3, "{}", e),
        }
    }
}

/// `base` with up to five bytes overwritten, cut short or inserted.
fn mutated(base: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..3), 0..6).prop_map(move |edits| {
        let mut v = base.clone();
        for (at, byte, kind) in edits {
            if v.is_empty() {
                break;
            }
            let i = at % v.len();
            match kind {
                0 => v[i] = byte,
                1 => v.truncate(i),
                _ => v.insert(i, byte),
            }
        }
        v
    })
}

/// A binary and an ASCII STL tetrahedron.
fn stl_files() -> [Vec<u8>; 2] {
    let tris: [[[f32; 3]; 3]; 4] = [
        [[0.0, 0.0, 0.0], [0.0, 0.01, 0.0], [0.01, 0.0, 0.0]],
        [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.0, 0.01]],
        [[0.0, 0.0, 0.0], [0.0, 0.0, 0.01], [0.0, 0.01, 0.0]],
        [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]],
    ];
    let mut binary = vec![0u8; 80];
    binary.extend_from_slice(&4u32.to_le_bytes());
    let mut ascii = String::from("solid t\n");
    for t in &tris {
        binary.extend_from_slice(&[0u8; 12]);
        ascii.push_str("facet normal 0 0 0\nouter loop\n");
        for p in t {
            for c in p {
                binary.extend_from_slice(&c.to_le_bytes());
            }
            ascii.push_str(&format!("vertex {} {} {}\n", p[0], p[1], p[2]));
        }
        binary.extend_from_slice(&[0u8; 2]);
        ascii.push_str("endloop\nendfacet\n");
    }
    ascii.push_str("endsolid t\n");
    [binary, ascii.into_bytes()]
}

/// An OpenIGTLink recording of two frames: TRANSFORM and IMAGE each.
fn recording_file() -> Vec<u8> {
    use sonoservo_node::recording::{RecordingOptions, append_frame};
    let mapping = PixelMapping::new(1e-4, 1e-4, 7.5, -2.0).unwrap();
    let data: Vec<u8> = (0..16 * 12).map(|i| (i * 7 % 256) as u8).collect();
    let mut file = Vec::new();
    for k in 0..2 {
        let pose = Isometry3::translation(0.0, -0.04, 0.001 * f64::from(k));
        let opts = RecordingOptions::default();
        let pixels = (16, 12, &data[..]);
        append_frame(
            &mut file,
            &opts,
            0.04 * f64::from(k),
            pixels,
            &mapping,
            &pose,
        )
        .unwrap();
    }
    file
}

proptest! {
    #![proptest_config(sonoservo_tests::config(1000))]

    /// Mesh files: a mesh or an `InvalidShape` error; a mesh read cuts and
    /// traces without a panic.
    #[test]
    fn stl_files_never_panic(bytes in (0usize..2).prop_flat_map(|k| mutated(stl_files()[k].clone())),
                             z in any_f64()) {
        use sonoservo_geometry::GeometryError;
        use sonoservo_geometry::shape::Mesh;
        match Mesh::from_stl(&bytes) {
            Ok(m) => {
                if let Ok(cut) = m.section(&Isometry3::translation(0.0, 0.0, z)) {
                    let _ = cut.rays(60);
                }
            }
            Err(e) => prop_assert!(matches!(e, GeometryError::InvalidShape { .. }), "{}", e),
        }
    }

    /// OpenIGTLink recordings: frames or an error, never a panic.
    #[test]
    fn recordings_never_panic(bytes in mutated(recording_file())) {
        use sonoservo_node::recording::{RecordingOptions, read_recording};
        if let Ok(r) = read_recording(&bytes, &RecordingOptions::default()) {
            prop_assert!(!r.frames.is_empty());
            for f in &r.frames {
                prop_assert_eq!(f.data.len(), f.width * f.height);
            }
        }
    }
}
