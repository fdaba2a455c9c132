//! The moments servo's basin: rates from starts within 2 cm / 20° on
//! random objects and views (seed 2010), for the interaction-matrix
//! choices, the damping and the model-free runs (lesions), and the default
//! on superellipsoids and the lesion mesh. Prints one line per
//! configuration; `docs/moments.md` holds the tables.
//!
//! `cargo run --release -p sonoservo-tests --example moments_study [FILTER [SEED]]`
//! (FILTER: run only the configurations whose name contains it, or one of
//! its `|`-separated parts; SEED: the draws' seed, default 2010).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use sonoservo_control::InteractionChoice;
use sonoservo_control::moments::MomentServoOptions;
use sonoservo_estimation::normals::NormalOptions;
use sonoservo_sim::bmode::Scatterers;
use sonoservo_tests::moments_loop::{
    Config, DesiredSweep, Kind, ModelFree, Noisy, Tally, basin, basin_of, model_free,
    random_view_cases,
};

fn print(name: &str, t: &Tally) {
    println!(
        "{name}: {}/{} within 0.05 cm and 0.5°, {}/{} within 0.1 cm and 1°; stops: {} section lost, {} velocity peaks, {} other; {} matched the features at another pose; {} misses ended on the invariants; median end {:.3} mm {:.2}° ({} starts whose plane missed the object not run)",
        t.arrived,
        t.runs,
        t.near,
        t.runs,
        t.lost,
        t.peaks,
        t.other,
        t.elsewhere,
        t.missed_on_invariants,
        t.median.0,
        t.median.1,
        t.missed
    );
}

fn main() {
    let only: Option<String> = std::env::args().nth(1);
    // The draws' seed: 2010 unless a second argument gives another.
    let seed: u64 = std::env::args()
        .nth(2)
        .map_or(Ok(2010), |s| s.parse())
        .expect("SEED: an integer");
    let with = |interaction| MomentServoOptions {
        interaction,
        ..MomentServoOptions::default()
    };
    // The six invariants throughout (never the weighted moments).
    let invariants = MomentServoOptions {
        weighted_below: 0.0,
        ..MomentServoOptions::default()
    };
    let undamped = MomentServoOptions {
        damping: 0.0,
        ..invariants
    };
    // Undamped with the watchdog's velocity test opened, to see where the
    // runs it stops would go (a diagnostic, not a setting).
    let mut open = undamped;
    open.watchdog.max_overshoot = f64::MAX;
    let damped = |damping| MomentServoOptions {
        damping,
        ..invariants
    };
    // The most accurate normals on exact contours (the default is the
    // most robust on noisy ones).
    let precise = NormalOptions {
        smoothing: 0,
        quadratic: true,
        ..NormalOptions::default()
    };
    let noisy = |servo, desired_frames| {
        Config::Noisy(
            servo,
            Noisy {
                noise: 1e-4,
                desired_frames,
            },
        )
    };
    let free = |servo, noise, desired_frames, normals| {
        Config::ModelFree(ModelFree {
            desired_frames,
            servo,
            ..model_free(InteractionChoice::Mean, noise, normals)
        })
    };
    // Model-free on contours with `noise` (s* of 25 frames if any), the
    // desired view recorded with its sweep `slowdown` times slower and the
    // estimator keeping `keyframes` points `min_step` apart for the
    // recording.
    let slow_recording_of = |servo, noise: f64, slowdown, keyframes, min_step| {
        Config::ModelFree(ModelFree {
            desired_frames: if noise > 0.0 { 25 } else { 1 },
            servo,
            desired_sweep: DesiredSweep {
                slowdown,
                normals: NormalOptions {
                    keyframes,
                    min_step,
                    ..NormalOptions::default()
                },
            },
            ..model_free(InteractionChoice::Mean, noise, NormalOptions::default())
        })
    };
    let slow_recording = |servo, slowdown, keyframes, min_step| {
        slow_recording_of(servo, 1e-4, slowdown, keyframes, min_step)
    };
    // The same with `s*` the mean of 400 frames (16 s of the desired view
    // at 25 Hz).
    let slow_recording_400 = |servo| match slow_recording(servo, 4, 24, 5e-5) {
        Config::ModelFree(how) => Config::ModelFree(ModelFree {
            desired_frames: 400,
            ..how
        }),
        other => other,
    };
    let d = MomentServoOptions::default();
    // The best measured on noisy contours: s* of 100 frames, the switch
    // to the weighted moments at 0.3.
    let best_noisy = noisy(
        MomentServoOptions {
            weighted_below: 0.3,
            ..d
        },
        100,
    );
    // A lower constant gain: the servo's fixed point averages more frames.
    let gain = |lambda| MomentServoOptions {
        gain: sonoservo_control::Gain::Constant { lambda },
        ..d
    };
    let configs = [
        (
            "default (invariants, then weighted moments)",
            Config::Exact(d),
        ),
        (
            "weighted moments throughout (weighted_below infinite)",
            Config::Exact(MomentServoOptions {
                weighted_below: f64::INFINITY,
                ..d
            }),
        ),
        (
            "weighted_below 0.3",
            Config::Exact(MomentServoOptions {
                weighted_below: 0.3,
                ..d
            }),
        ),
        (
            "weighted_below 3",
            Config::Exact(MomentServoOptions {
                weighted_below: 3.0,
                ..d
            }),
        ),
        (
            "weighted phase on the desired L*",
            Config::Exact(MomentServoOptions {
                weighted_interaction: InteractionChoice::Desired,
                ..d
            }),
        ),
        ("invariants only, damping 0.05", Config::Exact(invariants)),
        ("invariants only, damping 0.02", Config::Exact(damped(0.02))),
        ("invariants only, damping 0.1", Config::Exact(damped(0.1))),
        ("invariants only, undamped", Config::Exact(undamped)),
        (
            "invariants only, undamped, no velocity-peak stop",
            Config::Exact(open),
        ),
        (
            "desired L*, invariants only",
            Config::Exact(MomentServoOptions {
                weighted_below: 0.0,
                ..with(InteractionChoice::Desired)
            }),
        ),
        (
            "current L^, invariants only",
            Config::Exact(MomentServoOptions {
                weighted_below: 0.0,
                ..with(InteractionChoice::Current)
            }),
        ),
        ("contours ±0.1 mm, s* of 1 frame", noisy(d, 1)),
        ("contours ±0.1 mm, s* of 25 frames", noisy(d, 25)),
        ("contours ±0.1 mm, s* of 100 frames", noisy(d, 100)),
        (
            "contours ±0.1 mm, s* of 100 frames, weighted_below 0.3",
            best_noisy,
        ),
        (
            "contours ±0.1 mm, s* of 25 frames, gain 0.32",
            noisy(gain(0.32), 25),
        ),
        (
            "contours ±0.1 mm, s* of 25 frames, gain 0.16",
            noisy(gain(0.16), 25),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, gain 0.32",
            free(gain(0.32), 1e-4, 25, NormalOptions::default()),
        ),
        (
            "contours ±0.1 mm, s* of 25 frames, weighted_below 0.3",
            noisy(
                MomentServoOptions {
                    weighted_below: 0.3,
                    ..d
                },
                25,
            ),
        ),
        (
            "contours ±0.1 mm, s* of 25 frames, weighted_below 0.3, weighted phase on L^",
            noisy(
                MomentServoOptions {
                    weighted_below: 0.3,
                    weighted_interaction: InteractionChoice::Current,
                    ..d
                },
                25,
            ),
        ),
        (
            "contours ±0.1 mm, s* of 25 frames, weighted_below 0.1",
            noisy(
                MomentServoOptions {
                    weighted_below: 0.1,
                    ..d
                },
                25,
            ),
        ),
        (
            "contours ±0.1 mm, s* of 25 frames, invariants only",
            noisy(invariants, 25),
        ),
        (
            "contours ±0.1 mm, s* of 100 frames, invariants only",
            noisy(invariants, 100),
        ),
        (
            "model-free (estimated normals)",
            free(d, 0.0, 1, NormalOptions::default()),
        ),
        (
            "model-free, invariants only",
            free(invariants, 0.0, 1, NormalOptions::default()),
        ),
        (
            "model-free, current L^, invariants only",
            Config::ModelFree(ModelFree {
                servo: invariants,
                ..model_free(InteractionChoice::Current, 0.0, NormalOptions::default())
            }),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 1 frame",
            free(d, 1e-4, 1, NormalOptions::default()),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames",
            free(d, 1e-4, 25, NormalOptions::default()),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 100 frames",
            free(d, 1e-4, 100, NormalOptions::default()),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, L* the mean of 8 sweeps",
            Config::ModelFree(ModelFree {
                desired_sweeps: 8,
                desired_frames: 25,
                servo: d,
                ..model_free(InteractionChoice::Mean, 1e-4, NormalOptions::default())
            }),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 100 frames, L* the mean of 8 sweeps",
            Config::ModelFree(ModelFree {
                desired_sweeps: 8,
                desired_frames: 100,
                servo: d,
                ..model_free(InteractionChoice::Mean, 1e-4, NormalOptions::default())
            }),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, weighted phase on L*",
            free(
                MomentServoOptions {
                    weighted_interaction: InteractionChoice::Desired,
                    ..d
                },
                1e-4,
                25,
                NormalOptions::default(),
            ),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, desired sweep 4x slower, 24 keyframes",
            slow_recording(d, 4, 24, 5e-5),
        ),
        (
            "model-free, desired sweep 4x slower, 24 keyframes",
            slow_recording_of(d, 0.0, 4, 24, 5e-5),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, weighted_below 0.3",
            free(
                MomentServoOptions {
                    weighted_below: 0.3,
                    ..d
                },
                1e-4,
                25,
                NormalOptions::default(),
            ),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, desired sweep 4x slower, 24 keyframes, weighted_below 0.3",
            slow_recording(
                MomentServoOptions {
                    weighted_below: 0.3,
                    ..d
                },
                4,
                24,
                5e-5,
            ),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, desired sweep 16x slower, 96 keyframes",
            slow_recording(d, 16, 96, 1.25e-5),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, normals unsmoothed, quadratic",
            free(d, 1e-4, 25, precise),
        ),
        (
            "model-free, normals unsmoothed, quadratic",
            free(d, 0.0, 1, precise),
        ),
        (
            "model-free, normals smoothed 2 rays, quadratic",
            free(
                d,
                0.0,
                1,
                NormalOptions {
                    quadratic: true,
                    ..NormalOptions::default()
                },
            ),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, normals smoothed 2 rays, quadratic",
            free(
                d,
                1e-4,
                25,
                NormalOptions {
                    quadratic: true,
                    ..NormalOptions::default()
                },
            ),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 100 frames, normals unsmoothed, quadratic",
            free(d, 1e-4, 100, precise),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames, invariants only",
            free(invariants, 1e-4, 25, NormalOptions::default()),
        ),
        ("contours ±0.1 mm, s* of 400 frames", noisy(d, 400)),
        (
            "model-free, contours ±0.1 mm, s* of 400 frames",
            free(d, 1e-4, 400, NormalOptions::default()),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 400 frames, desired sweep 4x slower, 24 keyframes",
            slow_recording_400(d),
        ),
    ];
    let wanted = |name: &str| {
        only.as_deref()
            .is_none_or(|o| o.split('|').any(|o| name.contains(o)))
    };
    for (name, config) in configs {
        let name = format!("lesions, {name}");
        if wanted(&name) {
            print(&name, &basin(60, seed, Kind::Harmonic, config));
        }
    }
    // The random-view sweep's eggs, views and starts (200, seed 1), on
    // which docs/robustness.md measures the egg-model method.
    let eggs = [
        ("default", Config::Exact(d)),
        ("invariants only", Config::Exact(invariants)),
        ("contours ±0.1 mm, s* of 25 frames", noisy(d, 25)),
        (
            "model-free (estimated normals)",
            free(d, 0.0, 1, NormalOptions::default()),
        ),
        (
            "model-free, contours ±0.1 mm, s* of 25 frames",
            free(d, 1e-4, 25, NormalOptions::default()),
        ),
        ("contours ±0.1 mm, s* of 400 frames", noisy(d, 400)),
        (
            "model-free, contours ±0.1 mm, s* of 400 frames, desired sweep 4x slower, 24 keyframes",
            slow_recording_400(d),
        ),
    ];
    let mut cases = None;
    for (name, config) in eggs {
        let name = format!("random-view eggs, {name}");
        if wanted(&name) {
            let cases = cases.get_or_insert_with(|| random_view_cases(200, 1));
            print(&name, &basin_of(cases, config));
        }
    }
    // B-mode frames: 24 draws of each kind (about 20 whose start plane
    // cuts), the contour tracked by 60 rays, exact normals.
    for kind in [Kind::Harmonic, Kind::Superellipsoid, Kind::Mesh] {
        let points = Scatterers::Points { spacing: 0.3e-3 };
        for (name, config) in [
            ("B-mode, default", Config::Bmode(d, 60, Scatterers::Lattice)),
            (
                "B-mode, invariants only",
                Config::Bmode(invariants, 60, Scatterers::Lattice),
            ),
            (
                "B-mode, model-free",
                Config::BmodeModelFree(d, 60, Scatterers::Lattice),
            ),
            // Scatterers at points: speckle correlated over the slice's
            // thickness, as a scanner's (`docs/bmode.md`).
            (
                "B-mode on point scatterers, default",
                Config::Bmode(d, 60, points),
            ),
            (
                "B-mode on point scatterers, model-free",
                Config::BmodeModelFree(d, 60, points),
            ),
        ] {
            let name = format!("{kind:?}, {name}");
            if wanted(&name) {
                print(&name, &basin(24, seed, kind, config));
            }
        }
    }
    let name = "random-view eggs, B-mode (the first 24 samples)";
    if wanted(name) {
        let cases = cases.get_or_insert_with(|| random_view_cases(200, 1));
        print(
            name,
            &basin_of(&cases[..24], Config::Bmode(d, 60, Scatterers::Lattice)),
        );
    }
    for kind in [Kind::Superellipsoid, Kind::Mesh] {
        let runs = [
            ("default", Config::Exact(d)),
            ("invariants only", Config::Exact(invariants)),
            ("contours ±0.1 mm, s* of 25 frames", noisy(d, 25)),
            (
                "contours ±0.1 mm, s* of 25 frames, invariants only",
                noisy(invariants, 25),
            ),
            (
                "contours ±0.1 mm, s* of 100 frames, weighted_below 0.3",
                best_noisy,
            ),
            ("contours ±0.1 mm, s* of 400 frames", noisy(d, 400)),
            (
                "model-free, contours ±0.1 mm, s* of 400 frames",
                free(d, 1e-4, 400, NormalOptions::default()),
            ),
            (
                "model-free, contours ±0.1 mm, s* of 400 frames, desired sweep 4x slower, 24 keyframes",
                slow_recording_400(d),
            ),
            (
                "model-free (estimated normals)",
                free(d, 0.0, 1, NormalOptions::default()),
            ),
            (
                "model-free, contours ±0.1 mm, s* of 25 frames",
                free(d, 1e-4, 25, NormalOptions::default()),
            ),
            (
                "model-free, ±0.1 mm, 25 frames, the desired view's sweep 4x slower, 24 keyframes",
                slow_recording(d, 4, 24, 5e-5),
            ),
        ];
        for (name, config) in runs {
            let name = format!("{kind:?}, {name}");
            if wanted(&name) {
                print(&name, &basin(60, seed, kind, config));
            }
        }
    }
}
