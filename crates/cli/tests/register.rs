//! `sonoservo render --sweep` then `sonoservo register`: the paper's egg
//! and its pose from ten synthesised B-mode frames and their poses, end to
//! end, against the truth the sweep wrote.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code

use std::process::Command;

fn sonoservo(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sonoservo"))
        .args(args)
        .output()
        .expect("the binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_rendered_sweep_registers_to_its_truth() {
    let dir = std::env::temp_dir().join(format!("sonoservo-register-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let (ok, _, err) = sonoservo(&["render", "--sweep", "10", "--out", d]);
    assert!(ok, "{err}");
    let poses = dir.join("poses.csv");
    let (ok, out, err) = sonoservo(&["register", poses.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let got: serde_json::Value = serde_json::from_str(&out).unwrap();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    for k in ["a", "b", "c", "d"] {
        let (g, t) = (
            got["egg"][k].as_f64().unwrap(),
            truth["egg"][k].as_f64().unwrap(),
        );
        assert!((g - t).abs() / t < 0.02, "{k}: {g} against {t}");
    }
    for i in 0..3 {
        let g = got["b_m_o"]["translation"][i].as_f64().unwrap();
        let t = truth["b_m_o"]["translation"][i].as_f64().unwrap();
        assert!((g - t).abs() < 5e-4, "t{i}: {g} against {t}");
        let g = got["b_m_o"]["rpy"][i].as_f64().unwrap();
        let t = truth["b_m_o"]["rpy"][i].as_f64().unwrap();
        assert!(
            (g - t).abs() < 0.5f64.to_radians(),
            "rpy{i}: {g} against {t}"
        );
    }
    assert_eq!(got["frames"].as_array().unwrap().len(), 10);
    assert!(got["weak"].as_array().unwrap().is_empty());
    // The table says the same, and a broken pose file is one line.
    let (ok, table, _) = sonoservo(&["register", poses.to_str().unwrap()]);
    assert!(ok && table.contains("fixes every parameter"), "{table}");
    std::fs::write(&poses, "file,x\nframe_000.png,1\n").unwrap();
    let (ok, _, err) = sonoservo(&["register", poses.to_str().unwrap()]);
    assert!(
        !ok && err.trim().lines().count() == 1 && err.contains("header"),
        "{err}"
    );
}
