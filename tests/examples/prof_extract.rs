//! Profiling aid: tracked contour extraction on one synthesised frame, in
//! a loop (`perf record` it).
//!
//! `cargo run --release -p sonoservo-tests --example prof_extract [N]`

use nalgebra::Point2;
use sonoservo_features::image::{ContourExtractor, ExtractOptions, GrayImage};
use sonoservo_geometry::{Egg, Section};
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_tests::desired_pose;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(2000);
    let egg = Egg::paper();
    let pose = desired_pose();
    let previous: Vec<Point2<f64>> = Section::new(&egg, &pose)
        .unwrap()
        .contour(20, None)
        .unwrap()
        .positions();
    let mut b = BMode::new(BModeOptions::default()).unwrap();
    let mut f = b.frame();
    b.render(&egg, &pose, &mut f).unwrap();
    let img = GrayImage::new(f.cols, f.rows, &f.data).unwrap();
    let mut pts = [Point2::origin(); 20];
    let mut found = 0;
    let mut extractor = ContourExtractor::new(ExtractOptions::default()).unwrap();
    for _ in 0..n {
        found += extractor
            .track(&img, &f.mapping, &previous, &mut pts)
            .unwrap();
    }
    println!("{found} points in {n} frames");
}
