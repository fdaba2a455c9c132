//! Renders B-mode frames in a loop, for a profiler:
//! `perf record cargo run --release -p sonoservo-tests --example prof_bmode -- [convex]`.
#![allow(clippy::unwrap_used, missing_docs)]

use nalgebra::Vector3;
use sonoservo_geometry::{Egg, pose::pose_from_rpy};
use sonoservo_sim::bmode::{BMode, BModeOptions, ConvexArray};

fn main() {
    let convex = std::env::args().any(|a| a == "convex");
    let egg = Egg::paper();
    let s_m_o = pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
    );
    let mut b = BMode::new(BModeOptions {
        convex: convex.then(ConvexArray::default),
        ..BModeOptions::default()
    })
    .unwrap();
    let mut f = b.frame();
    // The fastest of 10 batches of 40: the machine's noise only adds.
    let mut best = f64::INFINITY;
    for _ in 0..10 {
        let t = std::time::Instant::now();
        for _ in 0..40 {
            b.render(&egg, &s_m_o, &mut f).unwrap();
        }
        best = best.min(t.elapsed().as_secs_f64() * 1e3 / 40.0);
    }
    println!("{best:.3} ms a frame (fastest batch)");
}
