//! `sonoservo sweep --shard K/N` and `sonoservo sweep merge`: four shards
//! merged are the unsharded sweep, file for file (CSVs row for row, the
//! table, the plot), for both sweeps; a merge of the wrong shards is one
//! clear error; the same for a moments scenario's sweep.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code

use std::path::{Path, PathBuf};

mod common;

/// `sonoservo ARGS`: whether it succeeded, and its stderr.
fn sonoservo(args: &[&str]) -> (bool, String) {
    let (ok, _, err) = common::run(args);
    (ok, err)
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sonoservo-shards-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `a` and `b` hold the same files, at least `files` of them.
fn same_files(a: &Path, b: &Path, files: usize) {
    let mut names: Vec<_> = std::fs::read_dir(a)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert!(names.len() >= files, "{names:?}");
    for n in names {
        let (x, y) = (
            std::fs::read(a.join(&n)).unwrap(),
            std::fs::read(b.join(&n)),
        );
        assert_eq!(Some(&x), y.as_ref().ok(), "{n:?} differs");
    }
}

/// `files`: the whole study's outputs (a CSV per configuration, the table
/// and the plot).
fn shards_merge_to_the_whole(study: &[&str], folder: &str, files: usize) {
    let whole = temp(&format!("{folder}-whole"));
    let (ok, err) = sonoservo(&[study, &["--out", whole.to_str().unwrap()]].concat());
    assert!(ok, "{err}");
    let mut dirs = Vec::new();
    for k in 1..=4 {
        let d = temp(&format!("{folder}-{k}"));
        let shard = format!("{k}/4");
        let (ok, err) =
            sonoservo(&[study, &["--shard", &shard, "--out", d.to_str().unwrap()]].concat());
        assert!(ok, "{err}");
        dirs.push(d);
    }
    let merged = temp(&format!("{folder}-merged"));
    // Given in any order.
    let order = [&dirs[2], &dirs[0], &dirs[3], &dirs[1]];
    let mut args = vec!["sweep", "merge"];
    args.extend(order.iter().map(|d| d.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    let (ok, err) = sonoservo(&args);
    assert!(ok, "{err}");
    same_files(&whole.join(folder), &merged.join(folder), files);
    // Three of the four, or one twice: refused.
    let mut missing = vec![
        "sweep",
        "merge",
        dirs[0].to_str().unwrap(),
        dirs[1].to_str().unwrap(),
    ];
    missing.push(dirs[1].to_str().unwrap());
    let (ok, err) = sonoservo(&missing);
    assert!(
        !ok && err.contains("twice") && err.lines().count() == 1,
        "{err}"
    );
    let (ok, err) = sonoservo(&[
        "sweep",
        "merge",
        dirs[0].to_str().unwrap(),
        dirs[1].to_str().unwrap(),
        dirs[2].to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("shard 4/4 is missing"), "{err}");
}

#[test]
fn four_shards_of_the_start_sweep_merge_to_the_whole() {
    shards_merge_to_the_whole(
        &["sweep", "--starts", "10", "--iterations", "60"],
        "sweep",
        4,
    );
}

#[test]
fn four_shards_of_the_random_view_sweep_merge_to_the_whole() {
    shards_merge_to_the_whole(
        &[
            "sweep",
            "--random-views",
            "--starts",
            "10",
            "--iterations",
            "60",
        ],
        "sweep-views",
        4,
    );
}

#[test]
fn four_shards_of_a_moments_sweep_merge_to_the_whole() {
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/moments-harmonic.toml"
    );
    shards_merge_to_the_whole(
        &[
            "sweep",
            "--moments",
            scenario,
            "--starts",
            "8",
            "--iterations",
            "40",
        ],
        "sweep-moments",
        3,
    );
}

/// Shards of two different moments scenarios are not one study.
#[test]
fn shards_of_different_moments_scenarios_do_not_merge() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/");
    let mut outs = Vec::new();
    for (k, name) in [(1, "moments-harmonic"), (2, "moments-superellipsoid")] {
        let d = temp(&format!("mixed-{k}"));
        let (ok, err) = sonoservo(&[
            "sweep",
            "--moments",
            &format!("{dir}{name}.toml"),
            "--starts",
            "2",
            "--iterations",
            "5",
            "--shard",
            &format!("{k}/2"),
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        outs.push(d);
    }
    let (ok, err) = sonoservo(&[
        "sweep",
        "merge",
        outs[0].to_str().unwrap(),
        outs[1].to_str().unwrap(),
    ]);
    assert!(!ok && err.lines().count() == 1, "{err}");
}

#[test]
fn a_bad_shard_is_refused() {
    for bad in ["0/4", "5/4", "1-4"] {
        let (ok, err) = sonoservo(&["sweep", "--starts", "2", "--shard", bad]);
        assert!(!ok && err.contains("K/N"), "{bad}: {err}");
    }
}
