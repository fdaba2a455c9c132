use nalgebra::Point2;
use sonoservo_features::image::{CALLS, ExtractOptions, GrayImage, ITERS, TRIALS, track_contour};
use sonoservo_geometry::{Egg, Section};
use sonoservo_sim::bmode::{BMode, BModeOptions};
use sonoservo_tests::desired_pose;
use std::sync::atomic::Ordering::Relaxed;
fn main() {
    let egg = Egg::paper();
    let pose = desired_pose();
    let prev: Vec<Point2<f64>> = Section::new(&egg, &pose)
        .unwrap()
        .contour(20, None)
        .unwrap()
        .points
        .iter()
        .map(|c| c.point)
        .collect();
    for seed in 0..8 {
        let mut b = BMode::new(BModeOptions {
            seed,
            ..Default::default()
        })
        .unwrap();
        let mut f = b.frame();
        b.render(&egg, &pose, &mut f).unwrap();
        let img = GrayImage::new(f.cols, f.rows, &f.data).unwrap();
        let mut pts = [Point2::origin(); 20];
        track_contour(
            &img,
            &f.mapping,
            &prev,
            &ExtractOptions::default(),
            &mut pts,
        )
        .unwrap();
    }
    println!(
        "calls {} iters {} trials {}",
        CALLS.load(Relaxed),
        ITERS.load(Relaxed),
        TRIALS.load(Relaxed)
    );
}
