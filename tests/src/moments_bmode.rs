//! The moments servo closing the loop on B-mode frames of objects that
//! are not eggs: each period the synthesiser renders the frame at the
//! probe's pose (`BMode::render_body`), the contour is tracked in it (from
//! a seed at the true section's centroid in the first frame, the
//! operator's click), and the polygon of the points found gives the
//! moments. The desired view is recorded the same way, tracked in its own
//! frame until the contour settles. `L_m` comes from the true section's normals (the exact-normal
//! configuration: what the image cannot give is taken from the truth, the
//! rest is the image's). Used by
//! `cargo run --release -p sonoservo-tests --example moments_study "B-mode"`.

use nalgebra::{Isometry3, Point2};
use sonoservo_control::moments::{MomentServo, MomentServoOptions};
use sonoservo_features::image::{ContourTracker, ExtractOptions, GrayImage};
use sonoservo_features::moments::Moments;
use sonoservo_interaction::moments::MomentInteraction;
use sonoservo_sim::bmode::{BMode, Frame};
use sonoservo_sim::moments::{Body, section_exact};

use crate::moments_loop::{End, RAYS, close_loop};

/// The frame at `sMo` rendered and its contour tracked (searched from the
/// true section's vertex mean, the operator's click, when there is no
/// track), left in `tracker`; the true section's moments and `L_m`. None
/// when the plane misses the object or the track is lost.
fn track_frame(
    body: &Body,
    s_m_o: &Isometry3<f64>,
    bm: &mut BMode,
    frame: &mut Frame,
    tracker: &mut ContourTracker,
) -> Option<MomentInteraction> {
    let (truth, contour) = section_exact(body, s_m_o, RAYS)?;
    bm.render_body(body, s_m_o, frame).ok()?;
    let image = GrayImage::new(frame.cols, frame.rows, &frame.data).ok()?;
    let centre = vertex_mean(&contour.points);
    tracker
        .find(&image, &frame.mapping, || {
            Ok::<_, sonoservo_features::FeatureError>(centre)
        })
        .ok()?;
    Some(truth)
}

/// The frame at `sMo`, its contour tracked, and the section's moments
/// with the true section's `L_m`; None when the plane misses the object
/// or the track is lost.
fn measure(
    body: &Body,
    s_m_o: &Isometry3<f64>,
    bm: &mut BMode,
    frame: &mut Frame,
    tracker: &mut ContourTracker,
) -> Option<(MomentInteraction, Vec<Point2<f64>>)> {
    let truth = track_frame(body, s_m_o, bm, frame, tracker)?;
    let points = tracker.points().to_vec();
    let m = Moments::of_polygon(&points).ok()?;
    let i = MomentInteraction::with_moment_matrix(&m, &truth.moment_matrix).ok()?;
    Some((i, points))
}

/// The frame at `sMo` with its contour searched from the seed, then tracked
/// in that same frame until it settles (how the desired view is recorded):
/// the polygon's moments and points, and the true section's moments and
/// `L_m`; None when the plane misses the object or the track is lost.
pub fn settled(
    body: &Body,
    s_m_o: &Isometry3<f64>,
    bm: &mut BMode,
    rays: usize,
) -> Option<(Moments, Vec<Point2<f64>>, MomentInteraction)> {
    let extract = ExtractOptions {
        rays,
        ..ExtractOptions::default()
    };
    let mut frame = bm.frame();
    let mut tracker = ContourTracker::new(extract).ok()?;
    let mut truth = None;
    for _ in 0..11 {
        truth = Some(track_frame(body, s_m_o, bm, &mut frame, &mut tracker)?);
    }
    let points = tracker.points().to_vec();
    Some((Moments::of_polygon(&points).ok()?, points, truth?))
}

/// The mean of a contour's vertices: the operator's click inside it.
pub fn vertex_mean(points: &[Point2<f64>]) -> Point2<f64> {
    let n = points.len() as f64;
    Point2::from(
        points
            .iter()
            .map(|p| p.coords)
            .sum::<nalgebra::Vector2<f64>>()
            / n,
    )
}

/// The run on frames from `bm`: `s*` from the frame of the desired view
/// (its speckle is the same whenever the probe is back there), then
/// `steps` periods from the start `bMs* · D⁻¹`; `rays` contour rays.
pub fn run_bmode(
    body: &Body,
    s_star_m_o: &Isometry3<f64>,
    d: &Isometry3<f64>,
    opts: MomentServoOptions,
    steps: usize,
    bm: &mut BMode,
    rays: usize,
) -> Option<End> {
    let extract = ExtractOptions {
        rays,
        ..ExtractOptions::default()
    };
    // What tracking will find at the desired view.
    let (m, contour, truth) = settled(body, s_star_m_o, bm, rays)?;
    let desired = MomentInteraction::with_moment_matrix(&m, &truth.moment_matrix).ok()?;
    let mut servo = MomentServo::with_weights(&desired, &contour, opts).ok()?;
    let mut frame = bm.frame();
    let mut tracker = ContourTracker::new(extract).ok()?;
    let measure = |b_m_s: &Isometry3<f64>| {
        measure(body, &b_m_s.inverse(), bm, &mut frame, &mut tracker).map(|(i, _)| i)
    };
    Some(close_loop(
        &mut servo,
        &s_star_m_o.inverse(),
        d,
        steps,
        0,
        measure,
    ))
}

/// The model-free run on frames from `bm`: the contour tracked by `rays`
/// rays, its points by ray to the normal estimator (a ray without an edge
/// left out), `L̂` from the normals it estimates. The desired view is
/// recorded with the 1.5 mm sweep through it (then tracked there until the
/// contour settles), and the probe makes the same sweep from the start
/// before the servo runs, as on exact sections (`moments_loop`).
pub fn run_bmode_model_free(
    body: &Body,
    s_star_m_o: &Isometry3<f64>,
    d: &Isometry3<f64>,
    opts: MomentServoOptions,
    steps: usize,
    bm: &mut BMode,
    rays: usize,
) -> Option<End> {
    use crate::moments_loop::{PERIOD, sweep_twist};
    use sonoservo_estimation::normals::{NormalEstimator, NormalOptions};
    use sonoservo_geometry::pose::se3_exp;
    let extract = ExtractOptions {
        rays,
        ..ExtractOptions::default()
    };
    let mut frame = bm.frame();
    let mut by_ray = vec![Point2::origin(); rays];
    // The frame at `bMs`, tracked, its points by ray into the estimator.
    let mut measure = |b_m_s: &Isometry3<f64>,
                       tracker: &mut ContourTracker,
                       est: &mut NormalEstimator|
     -> Option<(MomentInteraction, Vec<Point2<f64>>)> {
        track_frame(body, &b_m_s.inverse(), bm, &mut frame, tracker)?;
        tracker.points_by_ray(&mut by_ray).ok()?;
        let i = est.moment_interaction(b_m_s, &by_ray).ok()??;
        Some((
            i,
            by_ray.iter().copied().filter(|p| p.x.is_finite()).collect(),
        ))
    };
    let b_m_s_star = s_star_m_o.inverse();
    let mut tracker = ContourTracker::new(extract).ok()?;
    let mut est = NormalEstimator::new(rays, NormalOptions::default()).ok()?;
    let mut at = b_m_s_star;
    for step in 0..30 {
        measure(&at, &mut tracker, &mut est);
        at *= se3_exp(&(sweep_twist(step) * PERIOD));
    }
    let mut desired = measure(&b_m_s_star, &mut tracker, &mut est)?;
    for _ in 0..10 {
        desired = measure(&b_m_s_star, &mut tracker, &mut est)?;
    }
    let (desired, contour) = desired;
    let mut servo = MomentServo::with_weights(&desired, &contour, opts).ok()?;
    let mut tracker = ContourTracker::new(extract).ok()?;
    let mut est = NormalEstimator::new(rays, NormalOptions::default()).ok()?;
    let step = |b_m_s: &Isometry3<f64>| measure(b_m_s, &mut tracker, &mut est).map(|(i, _)| i);
    Some(close_loop(&mut servo, &b_m_s_star, d, steps, 30, step))
}
