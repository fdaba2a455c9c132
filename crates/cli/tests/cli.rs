//! The `sonoservo` binary end to end: outputs, JSON, and errors as one line.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code

use std::process::Command;

use nalgebra::{Point2, Vector3};
use sonoservo_geometry::pose::pose_from_rpy;
use sonoservo_geometry::{Egg, Section};

mod common;
use common::run;

#[test]
fn run_writes_logs_plots_and_a_report() {
    let dir = std::env::temp_dir().join(format!("sonoservo-cli-test-{}", std::process::id()));
    let (ok, out, err) = run(&["run", "--out", dir.to_str().unwrap()]);
    assert!(ok, "{err}");
    for name in [
        "task1-classical",
        "task1-esm",
        "task2-esm-estimation",
        "task3-noise",
    ] {
        assert!(out.contains(name), "{out}");
        for file in [
            "log.csv",
            "contours.svg",
            "task_function.svg",
            "feature_errors.svg",
            "velocity.svg",
            "trajectory.svg",
        ] {
            assert!(dir.join(name).join(file).is_file(), "{name}/{file}");
        }
    }
    assert!(
        dir.join("task2-esm-estimation/estimate_translation.svg")
            .is_file()
    );
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("task1-esm") && html.contains("<table>"));
    let csv = std::fs::read_to_string(dir.join("task1-esm/log.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("iteration,time_s,s_a03_si"));
    let columns = header.split(',').count();
    assert!(lines.all(|l| l.split(',').count() == columns));
    assert!(out.contains("converged"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sweep_writes_a_csv_per_configuration_and_a_plot() {
    let dir = std::env::temp_dir().join(format!("sonoservo-sweep-test-{}", std::process::id()));
    let (ok, out, err) = run(&[
        "sweep",
        "--starts",
        "3",
        "--iterations",
        "50",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("esm-online") && out.contains("noise-robust"),
        "{out}"
    );
    for f in [
        "esm-online.csv",
        "esm-known-bMo.csv",
        "noise-paper-method.csv",
        "success_rate.svg",
        "summary.txt",
    ] {
        assert!(dir.join("sweep").join(f).is_file(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The sweep on synthesised frames: both probes from the same starts, on
/// the paper's view and on random views, each start's frames made and
/// tracked (a few steps here; `docs/bmode.md` has the 200-start study).
#[test]
fn sweep_on_bmode_frames() {
    let dir = std::env::temp_dir().join(format!("sonoservo-bmode-sweep-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    for extra in [&[][..], &["--random-views"][..]] {
        let mut args = vec![
            "sweep",
            "--measurement",
            "bmode",
            "--starts",
            "2",
            "--iterations",
            "5",
            "--out",
            d,
        ];
        args.extend_from_slice(extra);
        let (ok, out, err) = run(&args);
        assert!(ok, "{err}");
        assert!(
            out.contains("bmode-linear") && out.contains("bmode-convex"),
            "{out}"
        );
        let sub = if extra.is_empty() {
            "sweep"
        } else {
            "sweep-views"
        };
        for f in ["bmode-linear.csv", "bmode-convex.csv", "summary.txt"] {
            let csv = dir.join(sub).join(f);
            assert!(csv.is_file(), "{sub}/{f}");
        }
        let rows = std::fs::read_to_string(dir.join(sub).join("bmode-linear.csv")).unwrap();
        assert_eq!(rows.lines().count(), 3, "{rows}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sweep_over_random_views_from_flags_and_from_a_study_file() {
    let dir = std::env::temp_dir().join(format!("sonoservo-views-test-{}", std::process::id()));
    let (ok, out, err) = run(&[
        "sweep",
        "--random-views",
        "--starts",
        "3",
        "--iterations",
        "40",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("esm-known-path") && out.contains("random eggs"),
        "{out}"
    );
    for f in [
        "paper-esm-known.csv",
        "robust-noise-path-kf.csv",
        "success_rate.svg",
        "summary.txt",
    ] {
        assert!(dir.join("sweep-views").join(f).is_file(), "{f}");
    }
    let rows = std::fs::read_to_string(dir.join("sweep-views/esm-known-path.csv")).unwrap();
    assert_eq!(rows.lines().count(), 4, "{rows}");
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        "units = { length = \"cm\", angle = \"deg\" }\nsamples = 2\nseed = 9\niterations = 30\nmax_translation = 4.0\nmax_rotation = 40.0\n",
    )
    .unwrap();
    let (ok, out, err) = run(&[
        "sweep",
        "--random-views",
        "--study",
        study.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("2 random eggs") && out.contains("up to 4 cm"),
        "{out}"
    );
    std::fs::write(&study, "samples = 2\n").unwrap();
    let (ok, _, err) = run(&[
        "sweep",
        "--random-views",
        "--study",
        study.to_str().unwrap(),
    ]);
    assert!(!ok && err.trim_end().lines().count() == 1, "{err}");
    let (ok, _, err) = run(&["sweep", "--study", study.to_str().unwrap()]);
    assert!(!ok && err.contains("random-views"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn views_shows_the_paper_views() {
    let (ok, out, err) = run(&["views"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("desired") && out.contains("task 1 start") && out.contains("task 2/3 start")
    );
    // The SPEC's check value of a03 at the desired pose.
    assert!(out.contains("-0.8190"), "{out}");
}

#[test]
fn inspect_table_and_json() {
    let (ok, out, err) = run(&["inspect"]);
    assert!(ok, "{err}");
    assert!(out.contains("condition number (cm)"));
    let (ok, out, err) = run(&["inspect", "--json", "--pose", "-1,-4,0.3,-20,30,-40"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("valid JSON");
    let a03 = v["features"]["cm"][0].as_f64().unwrap();
    assert!((a03 - -0.818995).abs() < 1e-6);
    assert_eq!(v["interaction"]["cm"].as_array().unwrap().len(), 9);
    let sv = v["conditioning"]["cm"]["singular_values"]
        .as_array()
        .unwrap();
    assert_eq!(sv.len(), 6);
}

#[test]
fn bad_input_is_one_clear_line_and_a_failure() {
    for args in [
        &["inspect", "--pose", "0,0,0,0,0,0"][..],
        &["inspect", "--pose", "0,0,5,0,0,0"],
        &["inspect", "--egg", "1,2,3"],
        &["inspect", "--egg", "2,3,2.5,3"],
        &["inspect", "--egg", "2,3,nan,0.7"],
        &["inspect", "--pose"],
        &["inspect", "--frobnicate"],
        &["nonsense"],
        &["run", "/nonexistent/scenario.toml"],
        &["run", "--frobnicate"],
        &["sweep", "--starts", "-3"],
        &["sweep", "--bogus"],
        &["sweep", "--moments", "/nonexistent/scenario.toml"],
        &["render", "--out", "frame.jpg"],
        &["render", "--pose", "1,2,3"],
        &["render", "--object", "/nonexistent/scenario.toml"],
        &[
            "render",
            "--object",
            "scenarios/moments-mesh.toml",
            "--sweep",
            "3",
        ],
        &["extract"],
        &["extract", "/nonexistent/frame.png"],
        &["extract", "a.png", "b.png"],
        &["extract", "a.png", "--rays", "3"],
        &["extract", "a.png", "--mapping", "0,1,2,3"],
    ] {
        let (ok, _, err) = run(args);
        assert!(!ok, "{args:?} should fail");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("error: "), "{err}");
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{err}"
        );
    }
}

#[test]
fn an_interrupted_run_leaves_a_complete_log_and_a_report() {
    let dir = std::env::temp_dir().join(format!("sonoservo-int-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A long run: task 3 (noise never lets e vanish) for 10⁶ steps.
    let text = include_str!("../../../scenarios/task3-noise.toml")
        .replace("max_iterations = 600", "max_iterations = 1000000");
    let scenario = dir.join("long.toml");
    std::fs::write(&scenario, text).unwrap();
    let out = dir.join("out");
    let child = Command::new(env!("CARGO_BIN_EXE_sonoservo"))
        .args([
            "run",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the log has some lines, then Ctrl-C.
    let log = out.join("task3-noise/log.csv");
    for _ in 0..200 {
        if std::fs::read_to_string(&log)
            .map(|t| t.lines().count() > 50)
            .unwrap_or(false)
        {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success(),
        "an interrupted run exits non-zero"
    );
    assert!(err.contains("interrupted"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let csv = std::fs::read_to_string(&log).unwrap();
    let mut lines = csv.lines();
    let columns = lines.next().unwrap().split(',').count();
    let rows: Vec<_> = lines.collect();
    assert!(rows.len() > 50 && rows.len() < 1_000_000);
    assert!(
        rows.iter().all(|l| l.split(',').count() == columns),
        "every row complete"
    );
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("interrupted"));
    let meta = std::fs::read_to_string(out.join("task3-noise/run.json")).unwrap();
    assert!(meta.contains("\"seed\": 1") && meta.contains("sonoservo-sim"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `render --sweep` then `register`: the paper's egg and its pose from ten
/// synthesised B-mode frames and their poses, against the truth the sweep
/// wrote. One speckle realisation is one sample of the B-mode study
/// (`docs/registration.md`: over 40 random eggs the translation is within
/// 0.5 mm in 39, the shape within 2 % in 32, the rotation within 0.5° in
/// 14 and within 2.3° in 38), so the bounds are the study's, not the goal.
#[test]
fn a_rendered_sweep_registers_to_its_truth() {
    let dir = std::env::temp_dir().join(format!("sonoservo-register-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let (ok, _, err) = run(&["render", "--sweep", "10", "--igtl", "--out", d]);
    assert!(ok, "{err}");
    let poses = dir.join("poses.csv");
    let (ok, out, err) = run(&["register", poses.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let got: serde_json::Value = serde_json::from_str(&out).unwrap();
    // The same sweep as an OpenIGTLink recording registers alike (float32
    // poses and image matrices on the wire; tools/igtl/recording.sh checks
    // a recording pyigtl wrote).
    let recording = dir.join("sweep.igtl");
    let (ok, out, err) = run(&["register", "--igtl", recording.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let wired: serde_json::Value = serde_json::from_str(&out).unwrap();
    // Registration returns one of the egg's four descriptions of a surface
    // (docs/registration.md): compared over them, as the library's tests do.
    let (g, w) = (described(&got), described(&wired));
    let (we, wp) = closest(&w, &g.1);
    for k in 0..4 {
        assert!(
            (g.0[k] - we[k]).abs() <= 1e-4 * g.0[k],
            "egg {k}: {:?} from the recording, {:?} from the files",
            we,
            g.0
        );
    }
    assert!((wp.inverse() * g.1).translation.vector.norm() < 1e-6);
    assert!((wp.inverse() * g.1).rotation.angle() < 1e-5);
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let t = described(&truth);
    let (ge, gp) = closest(&g, &t.1);
    for k in 0..4 {
        assert!(
            (ge[k] - t.0[k]).abs() / t.0[k] < 0.05,
            "egg {k}: {ge:?} against {:?}",
            t.0
        );
    }
    let (gt, tt) = (gp.translation.vector, t.1.translation.vector);
    let (gr, tr) = (gp.rotation.euler_angles(), t.1.rotation.euler_angles());
    for (i, (g, t)) in [(gr.0, tr.0), (gr.1, tr.1), (gr.2, tr.2)]
        .into_iter()
        .enumerate()
    {
        assert!(
            (gt[i] - tt[i]).abs() < 5e-4,
            "t{i}: {} against {}",
            gt[i],
            tt[i]
        );
        assert!(
            (g - t).abs() < 2.5f64.to_radians(),
            "rpy{i}: {g} against {t}"
        );
    }
    assert_eq!(got["frames"].as_array().unwrap().len(), 10);
    assert!(got["weak"].as_array().unwrap().is_empty());
    // The table says the same, and a broken pose file is one line.
    let (ok, table, _) = run(&["register", poses.to_str().unwrap()]);
    assert!(ok && table.contains("fixes every parameter"), "{table}");
    std::fs::write(&poses, "file,x\nframe_000.png,1\n").unwrap();
    let (ok, _, err) = run(&["register", poses.to_str().unwrap()]);
    assert!(
        !ok && err.trim().lines().count() == 1 && err.contains("header"),
        "{err}"
    );
}

/// `sonoservo extract` as a new user runs it, no click and no options
/// but the mapping, on every SIMUS frame of the dynamic-aperture set
/// (`tests/data/simus-dynamic`, frames no code of ours made): the seed
/// from the frame alone. Asserted at what it measures: an edge on 19 of
/// 20 rays or more on every linear frame (measured: 20 on all 18), and on
/// 16 or more on the convex ones, whose shallow rows the dynamic
/// aperture darkens (measured 16–20; from the largest dark region's seed
/// alone one of them finds 2, docs/simus.md); the points' median
/// distance to the true section under 0.3 mm (measured 0.05–0.2 mm).
#[test]
fn extract_finds_the_lesion_on_simus_frames_unaided() {
    let dir =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/simus-dynamic");
    let out = std::env::temp_dir().join(format!("sonoservo-simus-{}.png", std::process::id()));
    let mut frames: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            (p.extension()? == "png").then_some(p)
        })
        .collect();
    frames.sort();
    assert!(
        frames.len() >= 18,
        "{} frames in {}",
        frames.len(),
        dir.display()
    );
    let mut found = vec![];
    for png in &frames {
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(png.with_extension("json")).unwrap())
                .unwrap();
        let m = &meta["pixel_mapping"];
        let f = |k: &str| m[k].as_f64().unwrap();
        let mapping = format!(
            "{},{},{},{}",
            f("sx") * 1e3,
            f("sy") * 1e3,
            f("ixc"),
            f("iyc")
        );
        let (ok, stdout, err) = run(&[
            "extract",
            png.to_str().unwrap(),
            "--mapping",
            &mapping,
            "--json",
            "--overlay",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "{}: {err}", png.display());
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        let name = png.file_stem().unwrap().to_string_lossy().into_owned();
        // The points' median distance to the true section, mm.
        let (e, t, r) = (
            &meta["egg_m"],
            &meta["s_m_o"]["translation_m"],
            &meta["s_m_o"]["rpy_rad"],
        );
        let g = |v: &serde_json::Value| v.as_f64().unwrap();
        let egg = Egg::new(g(&e["a"]), g(&e["b"]), g(&e["c"]), g(&e["d"])).unwrap();
        let s_m_o = pose_from_rpy(
            &Vector3::new(g(&t[0]), g(&t[1]), g(&t[2])),
            &Vector3::new(g(&r[0]), g(&r[1]), g(&r[2])),
        );
        let truth = Section::new(&egg, &s_m_o)
            .unwrap()
            .contour(720, None)
            .unwrap();
        let mut d: Vec<f64> = v["points_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| {
                let p = Point2::new(g(&p[0]), g(&p[1]));
                truth
                    .points
                    .iter()
                    .map(|c| (c.point - p).norm())
                    .fold(f64::INFINITY, f64::min)
                    * 1e3
            })
            .collect();
        d.sort_by(f64::total_cmp);
        found.push((name, v["found"].as_u64().unwrap(), d[d.len() / 2]));
    }
    eprintln!("{found:?}");
    for (name, n, median) in &found {
        let least = if name.starts_with("convex-") { 16 } else { 19 };
        assert!(
            *n >= least && *median < 0.3,
            "{name}: {n} rays of 20, median {median:.2} mm ({found:?})"
        );
    }
    let _ = std::fs::remove_file(&out);
}

/// A registration's (or truth's) JSON egg `[a, b, c, d]` and `bMo`.
fn described(v: &serde_json::Value) -> ([f64; 4], nalgebra::Isometry3<f64>) {
    let f = |x: &serde_json::Value| x.as_f64().unwrap();
    let (e, t, r) = (&v["egg"], &v["b_m_o"]["translation"], &v["b_m_o"]["rpy"]);
    (
        [f(&e["a"]), f(&e["b"]), f(&e["c"]), f(&e["d"])],
        pose_from_rpy(
            &Vector3::new(f(&t[0]), f(&t[1]), f(&t[2])),
            &Vector3::new(f(&r[0]), f(&r[1]), f(&r[2])),
        ),
    )
}

/// Of the four descriptions of `d`'s surface (`Egg::descriptions`), the
/// one whose `bMo` turns least from `to`.
fn closest(
    d: &([f64; 4], nalgebra::Isometry3<f64>),
    to: &nalgebra::Isometry3<f64>,
) -> ([f64; 4], nalgebra::Isometry3<f64>) {
    let ([a, b, c, e], m) = *d;
    let turn = |p: &nalgebra::Isometry3<f64>| (p.inverse() * to).rotation.angle();
    let (egg, pose) = Egg::new(a, b, c, e)
        .unwrap()
        .descriptions(&m)
        .into_iter()
        .min_by(|x, y| turn(&x.1).total_cmp(&turn(&y.1)))
        .unwrap();
    ([egg.a(), egg.b(), egg.c(), egg.d()], pose)
}
