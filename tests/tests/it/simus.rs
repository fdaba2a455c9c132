//! The contour extraction on frames no code of ours made: SIMUS (pymust)
//! B-mode frames of egg sections (`tests/data/simus`, made by
//! `tools/simus/make_frames.py`), against the true sections in their JSON
//! sidecars: rays that found an edge, the largest gap between found rays,
//! the points' distances to the true section (pixels of the frame), and
//! the fitted cubic's largest distance from it.
//!
//! The goals, per frame: an edge on 19 of 20 rays, no gap over 2 ray
//! spacings, median ≤ 1 px, p95 ≤ 3 px, and the section fitted to the
//! points within 0.5 mm of the true one (along its normals) everywhere.

use std::path::Path;

use nalgebra::{Isometry3, Point2, Vector2, Vector3};
use sonoservo_features::image::{ContourTracker, ExtractOptions, GrayImage, flatten_depth_gain};
use sonoservo_features::{GradientOneOptions, gradient_one_fit_ordered};
use sonoservo_geometry::pose::pose_from_rpy;
use sonoservo_geometry::{Egg, PixelMapping, Section};
use sonoservo_sim::bmode::{BModeOptions, ConvexArray};
use sonoservo_sim::image_io::read_image;

use crate::simus_speckle::{matched_to, rendered};

struct FrameResult {
    name: String,
    found: usize,
    max_gap_rays: usize,
    median_px: f64,
    p95_px: f64,
    fit_max_mm: f64,
}

/// A committed SIMUS frame and its truth.
pub(crate) struct SimusFrame {
    pub(crate) name: String,
    pub(crate) width: usize,
    pub(crate) height: usize,
    pub(crate) data: Vec<u8>,
    pub(crate) mapping: PixelMapping,
    pub(crate) egg: Egg,
    pub(crate) s_m_o: Isometry3<f64>,
    /// A convex array's face, from the sidecar: the apex at the image's
    /// origin (sonoservo's convention), the centre of curvature above.
    pub(crate) convex: Option<ConvexArray>,
}

/// A set of SIMUS frames: one RF simulation per frame, beamformed two
/// ways.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum SimusSet {
    /// `tests/data/simus`: DAS with the whole aperture at every depth
    /// (pymust's default, f-number 0). Its clutter fills the lesions'
    /// upper parts in.
    WholeAperture,
    /// `tests/data/simus-dynamic`: DAS with the receive f-number pymust
    /// derives from the element directivity (2.14 for the L11-5v), as a
    /// scanner's dynamic aperture.
    Dynamic,
}

impl SimusFrame {
    /// The frame's name without its set's prefix (`sweep-0`, …).
    pub(crate) fn base(&self) -> &str {
        self.name.rsplit('/').next().unwrap_or(&self.name)
    }
}

impl SimusSet {
    fn dir(self) -> &'static str {
        match self {
            Self::WholeAperture => "data/simus",
            Self::Dynamic => "data/simus-dynamic",
        }
    }

    /// What the frames' names start with in the tests' output.
    fn prefix(self) -> &'static str {
        match self {
            Self::WholeAperture => "",
            Self::Dynamic => "dynamic/",
        }
    }
}

/// The frames of one set, by name (prefixed by the set's
/// [`SimusSet::prefix`]).
pub(crate) fn simus_set(set: SimusSet) -> Vec<SimusFrame> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(set.dir());
    let mut out: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            (p.extension()? == "json").then_some(p)
        })
        .map(|p| {
            let meta: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            let f = |v: &serde_json::Value| v.as_f64().unwrap();
            let m = &meta["pixel_mapping"];
            let e = &meta["egg_m"];
            let t = &meta["s_m_o"]["translation_m"];
            let r = &meta["s_m_o"]["rpy_rad"];
            let frame = read_image(&p.with_extension("png")).unwrap();
            let convex = meta
                .get("convex")
                .filter(|c| !c.is_null())
                .map(|c| ConvexArray {
                    radius: f(&c["radius_m"]),
                    sector: f(&c["sector_rad"]),
                });
            SimusFrame {
                name: format!(
                    "{}{}",
                    set.prefix(),
                    p.file_stem().unwrap().to_string_lossy()
                ),
                width: frame.width,
                height: frame.height,
                data: frame.data,
                mapping: PixelMapping::new(f(&m["sx"]), f(&m["sy"]), f(&m["ixc"]), f(&m["iyc"]))
                    .unwrap(),
                egg: Egg::new(f(&e["a"]), f(&e["b"]), f(&e["c"]), f(&e["d"])).unwrap(),
                s_m_o: pose_from_rpy(
                    &Vector3::new(f(&t[0]), f(&t[1]), f(&t[2])),
                    &Vector3::new(f(&r[0]), f(&r[1]), f(&r[2])),
                ),
                convex,
            }
        })
        .collect();
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

/// The extraction on `frame` by `tracker`: from the section's interior
/// point if it holds no contour, tracked from its contour if it does.
fn measure(frame: &SimusFrame, tracker: &mut ContourTracker) -> FrameResult {
    let (name, mapping) = (&frame.name, frame.mapping);
    let section = Section::new(&frame.egg, &frame.s_m_o).unwrap();
    let image = GrayImage::new(frame.width, frame.height, &frame.data).unwrap();
    let rays = tracker.options().rays;
    // The rays' centre: the previous contour's centroid when tracking.
    let previous = tracker.points();
    let centre = if previous.is_empty() {
        section.interior_point()
    } else {
        Point2::from(
            previous.iter().map(|p| p.coords).sum::<Vector2<f64>>() / previous.len() as f64,
        )
    };
    let seed = section.interior_point();
    let points: Vec<Point2<f64>> = tracker
        .find(&image, &mapping, || {
            Ok::<_, sonoservo_features::FeatureError>(seed)
        })
        .map(|p| p.to_vec())
        .unwrap_or_default();
    // Angles of the found points about the seed, in ray spacings.
    let step = std::f64::consts::TAU / rays as f64;
    let mut angles: Vec<f64> = points
        .iter()
        .map(|p| {
            (p.y - centre.y)
                .atan2(p.x - centre.x)
                .rem_euclid(std::f64::consts::TAU)
        })
        .collect();
    angles.sort_by(f64::total_cmp);
    let max_gap = angles
        .windows(2)
        .map(|w| w[1] - w[0])
        .chain(
            angles
                .first()
                .zip(angles.last())
                .map(|(a, b)| a + std::f64::consts::TAU - b),
        )
        .fold(0.0, f64::max);
    let truth = section.contour(720, None).unwrap();
    let px = mapping.sx().abs().max(mapping.sy().abs());
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| {
            truth
                .points
                .iter()
                .map(|c| (c.point - p).norm())
                .fold(f64::INFINITY, f64::min)
                / px
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let q = |x: f64| {
        d.get(((d.len() as f64 - 1.0) * x).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let fit_max_mm = gradient_one_fit_ordered(&points, &GradientOneOptions::default())
        .map(|fit| {
            truth
                .points
                .iter()
                .map(|c| along_normal_to_zero(&fit.cubic, c.point, c.normal))
                .fold(0.0, f64::max)
                * 1e3
        })
        .unwrap_or(f64::INFINITY);
    FrameResult {
        name: name.to_string(),
        found: points.len(),
        max_gap_rays: (max_gap / step).round() as usize,
        median_px: q(0.5),
        p95_px: q(0.95),
        fit_max_mm,
    }
}

/// The distance (m) from `p` along the normal `n` to the nearest zero of
/// `cubic` within 5 mm; 5 mm if there is none (the fitted curve missed
/// the true one there).
fn along_normal_to_zero(cubic: &sonoservo_geometry::Cubic, p: Point2<f64>, n: Vector2<f64>) -> f64 {
    let (reach, h) = (5e-3, 1e-5);
    let at = |s: f64| cubic.eval(p.x + s * n.x, p.y + s * n.y);
    let f0 = at(0.0);
    if f0 == 0.0 {
        return 0.0;
    }
    let mut s = h;
    while s <= reach {
        for signed in [s, -s] {
            if at(signed).signum() != f0.signum() {
                return s - h / 2.0;
            }
        }
        s += h;
    }
    reach
}

/// A tracker with the second pass at `weak_edge_db`, tracking too
/// (`track_weak_edges`: the faint arc is kept along the sweep).
pub(crate) fn tracker(weak_edge_db: f64) -> ContourTracker {
    ContourTracker::new(ExtractOptions {
        rays: 20,
        weak_edge_db,
        track_weak_edges: weak_edge_db > 0.0,
        ..ExtractOptions::default()
    })
    .unwrap()
}

fn report(how: &str, r: &FrameResult) {
    eprintln!(
        "{} ({how}): {} of 20 rays, widest gap {} rays, median {:.2} px, p95 {:.2} px, fitted section within {:.2} mm",
        r.name, r.found, r.max_gap_rays, r.median_px, r.p95_px, r.fit_max_mm
    );
}

/// `frame` with its display level changed linearly in dB, from −g/2 at
/// the top row to +g/2 at the bottom (grey levels clipped to 0–255).
fn with_gain(frame: &SimusFrame, g: f64) -> SimusFrame {
    let rows = frame.height as f64 - 1.0;
    let data = frame
        .data
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let db = g * ((i / frame.width) as f64 / rows - 0.5);
            (*v as f64 + db * 255.0 / 50.0).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    SimusFrame {
        name: frame.name.clone(),
        data,
        ..*frame
    }
}

/// `frame` with its gain's change with depth taken out
/// (`flatten_depth_gain`).
fn flattened(frame: &SimusFrame) -> SimusFrame {
    let image = GrayImage::new(frame.width, frame.height, &frame.data).unwrap();
    let mut data = vec![0; frame.data.len()];
    flatten_depth_gain(&image, &mut data).unwrap();
    SimusFrame {
        name: frame.name.clone(),
        data,
        ..*frame
    }
}

/// The goals of coverage: an edge on 19 of 20 rays, no gap over
/// two ray spacings.
fn covers(r: &FrameResult) -> bool {
    r.found >= 19 && r.max_gap_rays <= 2
}

/// And of accuracy: median ≤ 1 px, p95 ≤ 3 px, the fitted section within
/// 0.5 mm.
fn accurate(r: &FrameResult) -> bool {
    r.median_px <= 1.0 && r.p95_px <= 3.0 && r.fit_max_mm <= 0.5
}

/// What [`extraction_on`] measured on one set.
struct Summary {
    /// The extractions that miss the coverage goals (name, how, rays, gap).
    missed: Vec<String>,
    /// The ramp cases (raw) that miss them (name, how).
    ramp_missed: Vec<String>,
    /// The extractions from a seed (the others are tracked), and those
    /// of them on convex frames.
    seeded: usize,
    seeded_convex: usize,
    /// Under the ramps: cases meeting the coverage goals, raw and
    /// flattened, and the accuracy goals, raw and flattened.
    ramps: [usize; 4],
    /// The extractions meeting the accuracy goals, of `extractions`.
    good: usize,
    extractions: usize,
}

/// Every frame from a seed (the section's interior point), with the
/// default extraction and with its first pass alone (`weak_edge_db = 0`),
/// and our synthesiser's frame of the same view (printed for
/// `docs/simus.md`), and the SIMUS frame under a display gain changing
/// with depth; the sweep's frames also tracked, each from the last one's
/// contour. Asserted for the default on the frames as made: the coverage
/// goals on every frame tracked and on 80 % from a seed; the
/// accuracy goals as often as they are met now (`docs/simus.md` says
/// where they are not, and why).
#[test]
fn extraction_on_simus_frames() {
    let s = extraction_on(SimusSet::WholeAperture);
    // Coverage: every frame tracked along the sweep; from a seed, at
    // least 80 % of the linear array's extractions (measured: 16 of 18;
    // sweep-3, whose first pass finds 9 rays, and tilt-4 miss). The
    // convex array's frames, streaked by the whole aperture's clutter,
    // miss (0–13 rays; printed, docs/simus.md).
    let linear: Vec<_> = s
        .missed
        .iter()
        .filter(|m| !m.starts_with("convex-"))
        .collect();
    assert!(
        5 * linear.len() <= s.seeded - s.seeded_convex
            && s.missed.iter().all(|m| !m.contains("tracked")),
        "coverage goals missed: {:?}",
        s.missed
    );
    // Under the ramps, flattening the frame first covers more cases; its
    // accuracy count is printed, not asserted (measured lower: it can
    // also bend a frame the ramp did not hurt; docs/simus.md).
    assert!(s.ramps[1] > s.ramps[0], "{:?}", s.ramps);
    // Measured: 8 of 28 (lesion-1, lesion-4, lesion-5, sweep-0 and
    // tilt-6 from a seed; sweep-0, sweep-2 and sweep-3 along the sweep).
    assert!(
        s.good >= 8,
        "accuracy goals met on {} of {}",
        s.good,
        s.extractions
    );
}

/// The extraction on one set's frames, printed; what it measured.
fn extraction_on(set: SimusSet) -> Summary {
    let all = simus_set(set);
    assert!(!all.is_empty(), "no SIMUS frames in tests/{}", set.dir());
    let default = ExtractOptions::weak_edges().weak_edge_db;
    let (mut results, mut ramps, mut ramp_missed) = (vec![], vec![], vec![]);
    for frame in &all {
        report("first pass alone", &measure(frame, &mut tracker(0.0)));
        let r = measure(frame, &mut tracker(default));
        report("from a seed", &r);
        results.push(("from a seed", r));
        report(
            "flattened",
            &measure(&flattened(frame), &mut tracker(default)),
        );
        // A display gain from −10 dB at the top to +10 dB at the bottom,
        // and the reverse, on the grey levels (50 dB over 255).
        for (how, gain) in [
            ("gain −10 → +10 dB", 20.0),
            ("gain +10 → −10 dB", -20.0),
            ("gain −5 → +5 dB", 10.0),
            ("gain +5 → −5 dB", -10.0),
        ] {
            let ramped = with_gain(frame, gain);
            let r = measure(&ramped, &mut tracker(default));
            report(how, &r);
            let f = measure(&flattened(&ramped), &mut tracker(default));
            report(&format!("{how}, flattened"), &f);
            if !covers(&r) {
                ramp_missed.push(format!("{} ({how})", r.name));
            }
            ramps.push((r, f));
        }
        // The matched scenarios are the linear L11-5v's.
        let (file, like) = matched_to(set);
        let ours = [
            (
                "ours, default, from a seed".to_string(),
                BModeOptions::default(),
            ),
            (format!("ours, {file}, from a seed"), like),
        ];
        for (how, opts) in &ours[..if frame.convex.is_some() { 1 } else { 2 }] {
            let ours = rendered(frame, *opts);
            report(how, &measure(&ours, &mut tracker(default)));
        }
    }
    let mut along = tracker(default);
    for (k, frame) in all
        .iter()
        .filter(|f| f.base().starts_with("sweep-"))
        .enumerate()
    {
        let r = measure(frame, &mut along);
        let how = if k == 0 {
            "sweep, from a seed"
        } else {
            "sweep, tracked"
        };
        report(how, &r);
        results.push((how, r));
    }
    let missed: Vec<String> = results
        .iter()
        .filter(|(_, r)| !covers(r))
        .map(|(how, r)| {
            format!(
                "{} ({how}): {} rays, a gap of {}",
                r.name, r.found, r.max_gap_rays
            )
        })
        .collect();
    println!("{}coverage goals missed: {missed:?}", set.prefix());
    let seeded = results
        .iter()
        .filter(|(how, _)| !how.contains("tracked"))
        .count();
    let count = |flat: bool, goal: fn(&FrameResult) -> bool| {
        ramps
            .iter()
            .filter(|(r, f)| goal(if flat { f } else { r }))
            .count()
    };
    let (covered, covered_flat) = (count(false, covers), count(true, covers));
    let (good, good_flat) = (count(false, accurate), count(true, accurate));
    println!(
        "{}under the ramps ({} cases): coverage {covered}, flattened {covered_flat}; accuracy {good}, flattened {good_flat}",
        set.prefix(),
        ramps.len()
    );
    let good = results.iter().filter(|(_, r)| accurate(r)).count();
    println!(
        "{}accuracy goals met on {good} of {} extractions",
        set.prefix(),
        results.len()
    );
    Summary {
        missed,
        ramp_missed,
        seeded,
        seeded_convex: all.iter().filter(|f| f.convex.is_some()).count(),
        ramps: [covered, covered_flat, good, good_flat],
        good,
        extractions: results.len(),
    }
}

/// The same views beamformed as a scanner does, with a dynamic receive
/// aperture (`tests/data/simus-dynamic`): no clutter fills the lesions
/// in. Asserted: the coverage goals on every linear extraction, from a
/// seed and tracked, and under every ramp; on 5 of the 6 convex frames
/// from a seed (measured: `convex-random-2` finds 16 rays); the accuracy
/// goals as often as they are met now. The convex frames' ramp cases are
/// printed (19 of 24 meet the coverage goals).
#[test]
fn extraction_on_simus_frames_with_a_dynamic_aperture() {
    let s = extraction_on(SimusSet::Dynamic);
    let convex = |m: &&String| m.starts_with("dynamic/convex-");
    assert!(
        s.missed.iter().all(|m| convex(&m)) && 6 * s.missed.len() <= s.seeded_convex,
        "coverage goals missed: {:?}",
        s.missed
    );
    assert!(
        s.ramp_missed.iter().all(|m| convex(&m)),
        "coverage under the ramps missed: {:?}",
        s.ramp_missed
    );
    assert!(
        s.good >= GOOD_DYNAMIC,
        "accuracy goals met on {} of {}",
        s.good,
        s.extractions
    );
}

/// The extractions of the dynamic-aperture set meeting the accuracy
/// goals, as measured: 16 of 28 (`docs/simus.md` lists the misses).
const GOOD_DYNAMIC: usize = 16;
