//! Hostile values for every numeric scenario key, through the real parser
//! and runner: each gives a one-line error naming the key, or a run that
//! ends safely (within its limits, no panic).

use proptest::prelude::*;
use sonoservo_sim::scenario::builtin;
use sonoservo_sim::{Scenario, run_until};

/// 0, −1, NaN, ±∞, 10³⁰⁸, 10⁻³⁰⁸ and 2⁶⁴ − 1, as TOML.
const VALUES: [&str; 8] = [
    "0",
    "-1",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "1e-308",
    "18446744073709551615",
];

/// `(section, key, value template)`: `{}` is the value; "" is the top
/// level.
const KEYS: &[(&str, &str, &str)] = &[
    ("", "egg", "{ a = {}, b = 3.0, c = 2.5, d = 0.7 }"),
    ("", "egg", "{ a = 2.0, b = 3.0, c = 2.5, d = {} }"),
    (
        "",
        "desired",
        "{ translation = [{}, -4.0, 0.3], rpy = [-20.0, 30.0, -40.0] }",
    ),
    (
        "",
        "displacement",
        "{ translation = [1.6, -0.5, -0.4], rpy = [10.0, {}, 15.0] }",
    ),
    (
        "",
        "model",
        "{ egg = { a = {}, b = 3.0, c = 2.5, d = 0.7 } }",
    ),
    (
        "",
        "model",
        "{ object = { translation = [-1.0, {}, -1.0], rpy = [-10.0, -10.0, -10.0] } }",
    ),
    ("control", "gain", "{}"),
    ("control", "dt", "{}"),
    ("control", "max_iterations", "{}"),
    ("control", "convergence", "{}"),
    ("control", "limits", "{ linear_norm = {} }"),
    (
        "control",
        "acceleration",
        "{ linear = {}, angular = 100.0 }",
    ),
    ("control", "section_guard", "{ min_depth = {} }"),
    (
        "control",
        "section_guard",
        "{ min_depth = 0.05, halvings = {} }",
    ),
    ("control", "watchdog", "{ max_overshoot = {} }"),
    ("control", "watchdog", "{ hold_frames = {} }"),
    ("control", "watchdog", "{ growth_steps = {} }"),
    (
        "control",
        "path_speed",
        "{ translation = {}, rotation = 10.0 }",
    ),
    (
        "control",
        "arrival",
        "{ translation = 0.05, rotation = {} }",
    ),
    ("estimation", "window", "{}"),
    ("estimation", "max_iterations", "{}"),
    ("estimation", "huber", "{}"),
    (
        "estimation",
        "keyframes",
        "{ translation = {}, rotation = 1.0 }",
    ),
    ("measurement", "rays", "{}"),
    ("measurement", "noise_px", "{}"),
    ("measurement", "pixel_size", "{}"),
    ("measurement", "seed", "{}"),
];

/// `text` with `key = value` in `section`: the key's line replaced, or
/// the line added after the section's header (at the top for "").
fn set(text: &str, section: &str, key: &str, value: &str) -> String {
    let line = format!("{key} = {value}");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut current = String::new();
    let mut header_at = None;
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim();
        if t.starts_with('[') {
            current = t.trim_matches(|c| c == '[' || c == ']').to_string();
            if current == section {
                header_at = Some(i);
            }
            continue;
        }
        let name = t.split('=').next().unwrap_or("").trim();
        if current == section && name == key {
            lines[i] = line;
            return lines.join("\n") + "\n";
        }
    }
    let at = header_at.map_or(0, |h| h + 1);
    lines.insert(at, line);
    lines.join("\n") + "\n"
}

fn base(file: &str) -> String {
    let (_, text) = builtin().into_iter().find(|(n, _)| *n == file).unwrap();
    // Short runs: the battery checks safety, not arrival.
    set(text, "control", "max_iterations", "300")
}

/// Whether the case was refused (`true`) or ran; panics on a panic, a
/// message of more than one line, a long number or a twist beyond the
/// limits.
fn check(case: &str, text: &str, steps: usize) -> bool {
    let outcome = std::panic::catch_unwind(|| match Scenario::from_toml("case", text) {
        Err(e) => Err(e.to_string()),
        Ok(s) => {
            let mut n = 0;
            let r = run_until(&s, |_| {
                n += 1;
                n < steps
            });
            Ok(r.map(|r| (r.tally, s.saturation()))
                .map_err(|e| e.to_string()))
        }
    });
    match outcome {
        Err(_) => panic!("{case}: panicked"),
        Ok(Err(message)) => {
            assert!(
                !message.contains('\n') && message.len() < 400,
                "{case}: {message}"
            );
            // No number spelled out with dozens of digits.
            assert!(!message.contains("0000000000"), "{case}: {message}");
            true
        }
        Ok(Ok(Err(message))) => {
            assert!(!message.contains('\n'), "{case}: {message}");
            false
        }
        Ok(Ok(Ok((tally, limits)))) => {
            assert!(tally.admitted_by(&limits, 1e-9), "{case}: {tally:?}");
            assert!(
                tally.peak_linear_norm.is_finite() && tally.peak_angular_norm.is_finite(),
                "{case}"
            );
            false
        }
    }
}

fn cases(file: &str) -> impl Iterator<Item = &'static (&'static str, &'static str, &'static str)> {
    KEYS.iter()
        .filter(move |(section, ..)| !(*section == "measurement" && file == "task1-esm.toml"))
}

#[test]
fn every_numeric_key_refuses_or_survives_hostile_values() {
    let (mut refused, mut ran) = (0, 0);
    for file in ["task3-robust.toml", "task1-esm.toml"] {
        let text = base(file);
        for (section, key, template) in cases(file) {
            for value in VALUES {
                let t = set(&text, section, key, &template.replace("{}", value));
                if check(&format!("{file}: {section}.{key} = {value}"), &t, 300) {
                    refused += 1;
                } else {
                    ran += 1;
                }
            }
        }
    }
    println!("{refused} refused, {ran} ran");
    assert!(refused > 0 && ran > 0);
}

/// Any f64 as TOML, the special values well represented.
fn any_value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("0".to_string()),
        (0u64..u64::MAX).prop_map(|v| v.to_string()),
        // In range for most keys, so that most cases run.
        (0u64..2000).prop_map(|v| v.to_string()),
        (0.0f64..10.0).prop_map(|v| format!("{v}")),
        (-1e3f64..1e3).prop_map(|v| format!("{v:e}")),
        proptest::num::f64::NORMAL.prop_map(|v| format!("{v:e}")),
    ]
}

proptest! {
    #![proptest_config(sonoservo_tests::config(48))]

    /// Random keys, random values (`cargo xtask fuzz` runs many more).
    #[test]
    fn random_keys_and_values_refuse_or_run_safely(
        k in 0..KEYS.len(), value in any_value(), robust in any::<bool>()
    ) {
        let file = if robust { "task3-robust.toml" } else { "task1-esm.toml" };
        let (section, key, template) = KEYS[k];
        prop_assume!(section != "measurement" || robust);
        let t = set(&base(file), section, key, &template.replace("{}", &value));
        check(&format!("{file}: {section}.{key} = {value}"), &t, 50);
    }
}

#[test]
fn a_mistyped_iteration_count_is_refused_on_its_line() {
    let text = set(
        &base("task1-esm.toml"),
        "control",
        "max_iterations",
        "999999999999",
    );
    let e = Scenario::from_toml("typo.toml", &text)
        .unwrap_err()
        .to_string();
    let line = text
        .lines()
        .position(|l| l.contains("999999999999"))
        .unwrap()
        + 1;
    assert!(
        e.contains(&format!("line {line}"))
            && e.contains("control.max_iterations")
            && e.contains("9.99999999999e11")
            && e.contains("1e7"),
        "{e}"
    );
    // An egg of 1e-300 cm: refused, the number short.
    let tiny = set(
        &base("task1-esm.toml"),
        "",
        "egg",
        "{ a = 1e-300, b = 3.0, c = 2.5, d = 0.0 }",
    );
    let e = Scenario::from_toml("tiny.toml", &tiny)
        .unwrap_err()
        .to_string();
    assert!(e.contains("a=1e-302 m") && !e.contains("00000"), "{e}");
}

/// The B-mode synthesiser's keys, on `task2-bmode.toml` (parsed, not run:
/// a run renders frames): out-of-range values are refused in one line,
/// the range's ends accepted as the table in `docs/reliability.md` says.
#[test]
fn the_bmode_keys_refuse_values_out_of_their_ranges() {
    let text = base("task2-bmode.toml");
    let psf = |a: &str, l: &str| format!("{{ axial = {a}, lateral = {l} }}");
    let refused = [
        ("psf", psf("0", "0.01")),
        ("psf", psf("0.01", "-1")),
        ("psf", psf("nan", "0.01")),
        ("psf", psf("1.5", "0.01")),
        ("psf", psf("0.01", "inf")),
        ("psf", "{ axial = 0.01 }".to_string()),
        (
            "psf",
            "{ axial = 0.01, lateral = 0.01, lateral_growth = -0.001 }".into(),
        ),
        (
            "psf",
            "{ axial = 0.01, lateral = 0.01, lateral_growth = 0.2 }".into(),
        ),
        (
            "psf",
            "{ axial = 0.01, lateral = 0.01, lateral_growth = nan }".into(),
        ),
        ("inside_echogenicity", "0".into()),
        ("inside_echogenicity", "1.5".into()),
        ("inside_echogenicity", "nan".into()),
        ("point_scatterers", "0.001".into()),
        ("point_scatterers", "0.2".into()),
        ("point_scatterers", "nan".into()),
        ("depth_gain_db", "101".into()),
        ("depth_gain_db", "nan".into()),
    ];
    for (key, value) in &refused {
        let t = set(&text, "measurement", key, value);
        let message = Scenario::from_toml("case", &t)
            .err()
            .unwrap_or_else(|| panic!("{key} = {value} was accepted"))
            .to_string();
        assert!(!message.contains('\n'), "{key} = {value}: {message}");
    }
    for (key, value) in [
        ("psf", psf("1.0", "0.0075")),
        (
            "psf",
            "{ axial = 0.01, lateral = 0.001, lateral_growth = 0.003 }".into(),
        ),
        ("inside_echogenicity", "1.0".into()),
        ("inside_echogenicity", "0.01".into()),
        ("depth_gain_db", "-100".into()),
    ] {
        let t = set(&text, "measurement", key, &value);
        assert!(
            Scenario::from_toml("case", &t).is_ok(),
            "{key} = {value} refused"
        );
    }
}
