//! `sonoservo render` and `sonoservo extract` end to end: frames written,
//! the contour found in them, and bad input refused in one line.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code

mod common;
use common::run;

#[test]
fn render_writes_a_png_frame() {
    let file = std::env::temp_dir().join(format!("sonoservo-frame-{}.png", std::process::id()));
    let (ok, out, err) = run(&["render", "--out", file.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("768"));
    let bytes = std::fs::read(&file).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let _ = std::fs::remove_file(&file);
}

/// `--point-scatterers`: a frame on point scatterers in which the
/// extraction finds the egg; a size out of range, a mesh object and a
/// contour sweep are refused in one line.
#[test]
fn point_scatterers_render_and_are_refused_where_they_cannot_serve() {
    let dir = std::env::temp_dir().join(format!("sonoservo-points-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let frame = dir.join("points.png");
    let (ok, _, err) = run(&[
        "render",
        "--point-scatterers",
        "0.3",
        "--out",
        frame.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let v = extract_json(&frame, &dir.join("overlay.png"));
    let found = v["found"].as_u64().unwrap();
    assert!(found >= 18, "{found} of 20 rays");
    let mesh = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/moments-mesh.toml"
    );
    for args in [
        vec!["render", "--point-scatterers", "3"],
        vec!["render", "--point-scatterers", "0.3", "--object", mesh],
        vec!["sweep", "--point-scatterers", "0.3", "--starts", "1"],
        vec![
            "sweep",
            "--measurement",
            "bmode",
            "--point-scatterers",
            "0.01",
        ],
    ] {
        let (ok, _, err) = run(&args);
        assert!(
            !ok && err.trim_end().lines().count() == 1,
            "{args:?}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `extract FRAME --json --overlay OVERLAY`, which must succeed: its JSON.
fn extract_json(frame: &std::path::Path, overlay: &std::path::Path) -> serde_json::Value {
    let (ok, out, err) = run(&[
        "extract",
        frame.to_str().unwrap(),
        "--json",
        "--overlay",
        overlay.to_str().unwrap(),
    ]);
    assert!(ok, "{}: {err}", frame.display());
    serde_json::from_str(&out).expect("valid JSON")
}

/// `render --object`: a moments scenario's object at its desired view,
/// on either array, and the extraction finds its section; an egg
/// scenario is refused in one line.
#[test]
fn render_draws_a_moments_scenarios_object() {
    let dir = std::env::temp_dir().join(format!("sonoservo-object-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenarios = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/");
    for name in ["moments-superellipsoid", "moments-mesh"] {
        for convex in [false, true] {
            let frame = dir.join(format!("{name}-{convex}.png"));
            let scenario = format!("{scenarios}{name}.toml");
            let mut args = vec!["render", "--object", &scenario, "--out"];
            args.push(frame.to_str().unwrap());
            if convex {
                args.push("--convex");
            }
            let (ok, _, err) = run(&args);
            assert!(ok, "{name}: {err}");
            let v = extract_json(&frame, &dir.join("overlay.png"));
            let found = v["found"].as_u64().unwrap();
            assert!(found >= 18, "{name}, convex {convex}: {found} of 20 rays");
        }
    }
    let egg = format!("{scenarios}task1-esm.toml");
    let (ok, _, err) = run(&["render", "--object", &egg]);
    assert!(!ok && err.trim_end().lines().count() == 1, "{err}");
    assert!(err.contains("moments scenario"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn extract_finds_the_contour_in_a_rendered_frame() {
    let dir = std::env::temp_dir().join(format!("sonoservo-extract-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for ext in ["png", "pgm"] {
        let frame = dir.join(format!("frame.{ext}"));
        let overlay = dir.join(format!("overlay-{ext}.png"));
        let (ok, _, err) = run(&["render", "--out", frame.to_str().unwrap()]);
        assert!(ok, "{err}");
        let v = extract_json(&frame, &overlay);
        // The desired view: the section's points are 1.5-3 cm from the seed.
        let found = v["found"].as_u64().unwrap();
        assert!(found >= 16, "{found} of 20 rays");
        assert_eq!(v["points_px"].as_array().unwrap().len() as u64, found);
        assert_eq!(v["features_cm"].as_array().unwrap().len(), 9);
        let bytes = std::fs::read(&overlay).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    }
    // Hostile files: one clear line each, a failure, no backtrace.
    let cases: [(&str, &[u8]); 5] = [
        ("empty.png", b""),
        ("text.png", b"hello"),
        ("cut.png", b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIHDR\x00"),
        ("cut.pgm", b"P5 768 576 255 \x01\x02"),
        ("tiny.pgm", b"P2 1 1 255 7"),
    ];
    for (name, bytes) in cases {
        let f = dir.join(name);
        std::fs::write(&f, bytes).unwrap();
        let (ok, _, err) = run(&["extract", f.to_str().unwrap()]);
        assert!(!ok, "{name} should fail");
        assert_eq!(err.trim_end().lines().count(), 1, "{name}: {err}");
        assert!(err.starts_with("error: ") && err.contains(name), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `extract --flatten` on a rendered frame whose display level is ramped
/// by 20 dB from top to bottom (2.5 dB/cm over its 8 cm): it reports the
/// ramp it took out (measured 2.56 dB/cm; 0.06 on the frame as rendered).
#[test]
fn extract_flattens_a_depth_gain() {
    let dir = std::env::temp_dir().join(format!("sonoservo-flatten-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let frame = dir.join("frame.pgm");
    let (ok, _, err) = run(&["render", "--out", frame.to_str().unwrap()]);
    assert!(ok, "{err}");
    let bytes = std::fs::read(&frame).unwrap();
    let header = b"P5\n768 576\n255\n";
    assert!(bytes.starts_with(header));
    let (rows, cols) = (576usize, 768usize);
    let mut ramped = bytes.clone();
    for (i, v) in ramped[header.len()..].iter_mut().enumerate() {
        let db = 20.0 * ((i / cols) as f64 / (rows - 1) as f64 - 0.5);
        *v = (*v as f64 + db * 255.0 / 50.0).round().clamp(0.0, 255.0) as u8;
    }
    let ramp = dir.join("ramped.pgm");
    std::fs::write(&ramp, &ramped).unwrap();
    let extract = |file: &std::path::Path, flatten: bool| {
        let overlay = dir.join("overlay.png");
        let mut args = vec![
            "extract",
            file.to_str().unwrap(),
            "--json",
            "--overlay",
            overlay.to_str().unwrap(),
        ];
        if flatten {
            args.push("--flatten");
        }
        let (ok, out, err) = run(&args);
        assert!(ok, "{err}");
        serde_json::from_str::<serde_json::Value>(&out).expect("valid JSON")
    };
    for (file, expected) in [(&frame, 0.0), (&ramp, 2.5)] {
        let v = extract(file, true);
        let removed = v["depth_gain_removed_db_per_cm"].as_f64().unwrap();
        assert!(
            (removed - expected).abs() < 0.25,
            "{removed} dB/cm removed, {expected} put in"
        );
    }
    // The ramped frame as it is meets the extraction's goal of 19 rays of
    // 20 (measured 19); flattened first it loses a few (measured 17; on
    // the frame as rendered 19 against 20): a tool for frames whose ramp
    // defeats the extraction, not a default (docs/simus.md).
    let found = |v: serde_json::Value| v["found"].as_u64().unwrap();
    let (flat, raw) = (found(extract(&ramp, true)), found(extract(&ramp, false)));
    assert!(raw >= 19, "{raw} rays as ramped");
    assert!(flat >= 17, "{flat} rays flattened");
    let _ = std::fs::remove_dir_all(&dir);
}
