//! The moments servo on B-mode frames, started at the desired view itself:
//! where it ends after 30 s on the first draws of the moments study's
//! lesions (seed 2010). A servo whose features were consistent would stay;
//! this one drifts, because the contour found in a frame of speckle is
//! not the same function of the pose as the section (`docs/moments.md`).
//!
//! `cargo run --release -p sonoservo-tests --example moments_bmode_at_goal`
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use nalgebra::Isometry3;
use sonoservo_control::moments::MomentServoOptions;
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_tests::Rng;
use sonoservo_tests::moments_bmode::run_bmode;
use sonoservo_tests::moments_loop::{Kind, draw, measure, start};

fn main() {
    let mut rng = Rng::new(2010);
    let mut bm = BMode::new(BModeOptions::default()).unwrap();
    for draw_index in 0..8 {
        let (body, view) = draw(&mut rng, Kind::Harmonic).unwrap();
        // The study's start, drawn to keep the draws in step.
        let d = start(&mut rng, 0.02, 20f64.to_radians());
        if measure(&body, &(d * view)).is_none() {
            continue;
        }
        let at_goal = Isometry3::identity();
        let end = run_bmode(
            &body,
            &view,
            &at_goal,
            MomentServoOptions::default(),
            750,
            &mut bm,
            60,
        )
        .unwrap();
        println!(
            "lesion {draw_index}: started at the desired view, ended {:.2} mm and {:.2}° from it",
            end.translation * 1e3,
            end.rotation.to_degrees()
        );
    }
}
