//! The convergence basin beyond the paper's one case: eggs, desired views,
//! object poses, starts and initial estimates of `bMo` all drawn from a
//! seed, each sample run under the same servo configurations.
//!
//! A sample is drawn as a user would bring it: an egg in the stated
//! ranges; a desired view whose plane cuts it at least `min_depth` deep,
//! with `a30` clear of 0 and the whole section inside the image (x within
//! ±4 cm, y in [−8, 0] cm, the paper's frame); an object pose; a start
//! displacement; an initial estimate error. Views that fail the checks are
//! drawn again (bounded, and counted); starts whose initial plane misses
//! the egg are run through [`crate::sweep::Class::PlaneMisses`], never dropped.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sonoservo_features::features;
use sonoservo_geometry::{
    Egg, Section,
    pose::{rotation_from_theta_u, rpy_from_rotation},
};

use crate::SimError;
use crate::rng::Rng;
use crate::runner::run;
use crate::scenario::{EggSpec, MeasurementSpec, PoseSpec, Scenario, Units};
use crate::sweep::Class;
use crate::turn::{TurnedEnd, turned_end};

/// What to draw, in SI units (m, rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomViewSpec {
    /// Samples (each an egg, a view, an object pose, a start, an estimate).
    pub samples: usize,
    /// Seed of everything drawn.
    pub seed: u64,
    /// Range of the egg's a, m.
    pub a: [f64; 2],
    /// Range of b, m.
    pub b: [f64; 2],
    /// Range of c, m.
    pub c: [f64; 2],
    /// Range of d as a fraction of a.
    pub d_over_a: [f64; 2],
    /// The desired view's shallowest section depth (`Section::depth`).
    pub min_depth: f64,
    /// Largest |component| of the object pose `oMb`'s translation, m.
    pub object_translation: f64,
    /// Largest rotation angle of `oMb`, rad.
    pub object_rotation: f64,
    /// Largest translation of the start displacement, m.
    pub max_translation: f64,
    /// Largest rotation of the start displacement, rad.
    pub max_rotation: f64,
    /// Largest translation error of the initial estimate of `oMb`, m.
    pub estimate_translation: f64,
    /// Largest rotation error of the initial estimate, rad.
    pub estimate_rotation: f64,
}

impl Default for RandomViewSpec {
    /// 200 samples, seed 1; eggs a ∈ [1.4, 2.6], b ∈ [2.0, 3.4],
    /// c ∈ [1.6, 2.8] cm, d ∈ [0.15, 0.45]·a; views at least 0.3 deep;
    /// `oMb` within ±2 cm and 30°; starts up to 2 cm and 20°; initial
    /// estimates up to task 2's error, 0.9 cm and 39°.
    fn default() -> Self {
        Self {
            samples: 200,
            seed: 1,
            a: [0.014, 0.026],
            b: [0.020, 0.034],
            c: [0.016, 0.028],
            d_over_a: [0.15, 0.45],
            min_depth: 0.3,
            object_translation: 0.02,
            object_rotation: 30f64.to_radians(),
            max_translation: 0.02,
            max_rotation: 20f64.to_radians(),
            estimate_translation: 0.009,
            estimate_rotation: 39f64.to_radians(),
        }
    }
}

/// One drawn sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RandomView {
    /// Index of the sample.
    pub index: usize,
    /// The egg.
    pub egg: Egg,
    /// `sMo*`, the desired view.
    pub s_m_o_star: Isometry3<f64>,
    /// `oMb`, the truth.
    pub o_m_b: Isometry3<f64>,
    /// `D`, the desired probe pose in the initial probe frame.
    pub displacement: Isometry3<f64>,
    /// The initial estimate of `oMb`.
    pub o_m_b_estimate: Isometry3<f64>,
    /// Views drawn and refused before this one.
    pub redraws: usize,
}

/// One sample under one configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ViewResult {
    /// The sample.
    pub view: RandomView,
    /// How it ended.
    pub class: Class,
    /// Control steps run.
    pub iterations: usize,
    /// Final position error, m (NaN if not run).
    pub final_translation_error: f64,
    /// Final orientation error, rad.
    pub final_rotation_error: f64,
    /// Largest commanded ‖v‖, m/s.
    pub peak_linear: f64,
    /// Largest commanded ‖ω‖, rad/s.
    pub peak_angular: f64,
    /// The end against the desired view turned about the egg's axis
    /// ([`crate::turn`]), with whether the image could tell them apart
    /// (`None` if not run).
    pub turned: Option<(TurnedEnd, bool)>,
}

/// A pose `max_t`, `max_r` or less away from the identity (magnitudes
/// uniform, directions uniform on the sphere).
fn small_pose(rng: &mut Rng, max_t: f64, max_r: f64) -> Isometry3<f64> {
    let t = rng.in_ball(max_t);
    let r = rng.in_ball(max_r);
    Isometry3::from_parts(Translation3::from(t), rotation_from_theta_u(&r))
}

/// A rotation uniform on SO(3) (a normalised Gaussian quaternion).
fn any_rotation(rng: &mut Rng) -> UnitQuaternion<f64> {
    loop {
        let q = nalgebra::Quaternion::new(rng.normal(), rng.normal(), rng.normal(), rng.normal());
        if q.norm() > 1e-6 {
            return UnitQuaternion::from_quaternion(q);
        }
    }
}

/// Whether a desired view is one a user could bring: deep enough, `a30`
/// clear of 0 (the features exist), the section inside the image.
fn acceptable(egg: &Egg, s_m_o: &Isometry3<f64>, min_depth: f64) -> bool {
    let Ok(section) = Section::new(egg, s_m_o) else {
        return false;
    };
    if section.depth() < min_depth || features(section.cubic()).is_err() {
        return false;
    }
    section.contour(36, None).is_ok_and(|c| {
        c.positions()
            .iter()
            .all(|p| p.x.abs() <= 0.04 && p.y <= 0.0 && p.y >= -0.08)
    })
}

/// The samples of `spec`, reproducible from its seed.
pub fn random_views(spec: &RandomViewSpec) -> Result<Vec<RandomView>, SimError> {
    let mut rng = Rng::new(spec.seed);
    let mut out = Vec::with_capacity(spec.samples);
    for index in 0..spec.samples {
        let mut redraws = 0;
        let (egg, s_m_o_star) = loop {
            if redraws > 10_000 {
                return Err(SimError::Invalid(format!(
                    "random views: no acceptable view in 10000 draws for sample {index}; \
                     lower min_depth or widen the ranges"
                )));
            }
            let a = rng.range(spec.a[0], spec.a[1]);
            let egg = Egg::new(
                a,
                rng.range(spec.b[0], spec.b[1]),
                rng.range(spec.c[0], spec.c[1]),
                a * rng.range(spec.d_over_a[0], spec.d_over_a[1]),
            )
            .map_err(|e| SimError::Invalid(format!("random views: {e}")))?;
            // The plane through a point inside the egg, the section placed
            // about 3-5 cm deep in the image.
            let p = Point3::new(
                rng.range(-0.6, 0.6) * egg.a() - egg.d(),
                rng.range(-0.5, 0.5) * egg.b(),
                rng.range(-0.5, 0.5) * egg.c(),
            );
            let r = any_rotation(&mut rng);
            let at = Vector3::new(rng.range(-0.01, 0.01), rng.range(-0.05, -0.03), 0.0);
            let t = at - r * p.coords;
            let s_m_o = Isometry3::from_parts(Translation3::from(t), r);
            if acceptable(&egg, &s_m_o, spec.min_depth) {
                break (egg, s_m_o);
            }
            redraws += 1;
        };
        let o_m_b = small_pose(&mut rng, spec.object_translation, spec.object_rotation);
        let o_m_b = Isometry3::from_parts(
            Translation3::from(
                o_m_b
                    .translation
                    .vector
                    .map(|v| v.clamp(-spec.object_translation, spec.object_translation)),
            ),
            o_m_b.rotation,
        );
        let displacement = small_pose(&mut rng, spec.max_translation, spec.max_rotation);
        let error = small_pose(&mut rng, spec.estimate_translation, spec.estimate_rotation);
        out.push(RandomView {
            index,
            egg,
            s_m_o_star,
            o_m_b,
            displacement,
            o_m_b_estimate: error * o_m_b,
            redraws,
        });
    }
    Ok(out)
}

/// `base` with the sample's egg, views, object pose and estimate (in the
/// base's units), and its noise seed offset by the sample's index.
pub fn scenario_for(base: &Scenario, v: &RandomView) -> Scenario {
    let mut s = base.clone();
    let u = s.units;
    s.name = format!("{}-view{}", base.name, v.index);
    s.egg = EggSpec::from_egg(&v.egg, &u);
    s.desired = PoseSpec::from_isometry(&v.s_m_o_star, &u);
    s.object = PoseSpec::from_isometry(&v.o_m_b, &u);
    s.displacement = PoseSpec::from_isometry(&v.displacement, &u);
    if s.online() {
        s.estimation.initial = Some(PoseSpec::from_isometry(&v.o_m_b_estimate, &u));
    }
    match &mut s.measurement {
        MeasurementSpec::NoisyContour { seed, .. } | MeasurementSpec::Bmode { seed, .. } => {
            *seed = seed.wrapping_add(v.index as u64);
        }
        MeasurementSpec::Exact => {}
    }
    s
}

/// Runs `base` on every sample, in parallel, calling `done` as each ends.
pub fn sweep_views(
    base: &Scenario,
    views: &[RandomView],
    done: &(dyn Fn(&ViewResult) + Sync),
) -> Result<Vec<ViewResult>, SimError> {
    views
        .par_iter()
        .map(|v| {
            let sc = scenario_for(base, v);
            let d = sc.displacement.to_isometry(&sc.units);
            let start = d * v.s_m_o_star;
            let result = if Section::new(&v.egg, &start).is_err() {
                ViewResult {
                    view: *v,
                    class: Class::PlaneMisses,
                    iterations: 0,
                    final_translation_error: f64::NAN,
                    final_rotation_error: f64::NAN,
                    peak_linear: 0.0,
                    peak_angular: 0.0,
                    turned: None,
                }
            } else {
                let r = run(&sc, |_| {})?;
                let last = r.tally.last;
                let turned = last.map(|x| {
                    let arrival = sc.arrival();
                    let t = turned_end(&v.egg, &r.b_m_o_true, &v.s_m_o_star, &x.b_m_s, arrival);
                    (t, t.unseen_arrival(arrival))
                });
                ViewResult {
                    view: *v,
                    class: Class::of(&r),
                    iterations: r.tally.iterations,
                    final_translation_error: last.map_or(f64::NAN, |x| x.pose_translation_error),
                    final_rotation_error: last.map_or(f64::NAN, |x| x.pose_rotation_error),
                    peak_linear: r.tally.peak_linear_norm,
                    peak_angular: r.tally.peak_angular_norm,
                    turned,
                }
            };
            done(&result);
            Ok(result)
        })
        .collect()
}

/// Successes over the samples whose initial plane meets the egg.
pub fn success_rate(results: &[ViewResult]) -> f64 {
    crate::sweep::rate_of(results.iter().map(|r| r.class))
}

/// Counts per class.
pub fn counts(results: &[ViewResult]) -> Vec<(Class, usize)> {
    crate::sweep::count_classes(results.iter().map(|r| r.class))
}

/// Success rate per bin of the start's relative size `max(|t|/T, θ/R)`
/// (`T`, `R` the spec's largest start): `(bin centre, rate, samples in the
/// bin)`, over the samples whose initial plane meets the egg.
pub fn rate_by_size(
    results: &[ViewResult],
    spec: &RandomViewSpec,
    bins: usize,
) -> Vec<(f64, f64, usize)> {
    let runs: Vec<(Class, f64)> = results
        .iter()
        .map(|r| {
            let d = &r.view.displacement;
            let size = crate::sweep::relative_size(
                d.translation.vector.norm(),
                d.rotation.angle(),
                spec.max_translation,
                spec.max_rotation,
            );
            (r.class, size)
        })
        .collect();
    crate::sweep::binned_rates(&runs, bins)
}

/// One CSV row per sample: the egg (m), the desired view, `oMb`, the start
/// and the estimate error (m, rad: translation then roll-pitch-yaw), and
/// the result.
pub fn csv(results: &[ViewResult]) -> String {
    use std::fmt::Write as _;
    let mut s = String::from(
        "sample,a_m,b_m,c_m,d_m,view_tx,view_ty,view_tz,view_roll,view_pitch,view_yaw,\
         start_translation_m,start_rotation_rad,estimate_translation_error_m,estimate_rotation_error_rad,\
         class,iterations,final_translation_error_m,final_rotation_error_rad,peak_linear_m_s,peak_angular_rad_s,\
         turn_rad,turned_translation_error_m,turned_rotation_error_rad,turn_section_change_m,unseen_turn_arrival\n",
    );
    for r in results {
        let v = &r.view;
        let t = v.s_m_o_star.translation.vector;
        let rpy = rpy_from_rotation(&v.s_m_o_star.rotation);
        let err = v.o_m_b_estimate * v.o_m_b.inverse();
        let nan = f64::NAN;
        let (turned, unseen) = r.turned.unwrap_or((
            TurnedEnd {
                turn: nan,
                translation_error: nan,
                rotation_error: nan,
                section_change: nan,
            },
            false,
        ));
        let _ = writeln!(
            s,
            "{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{}",
            v.index,
            v.egg.a(),
            v.egg.b(),
            v.egg.c(),
            v.egg.d(),
            t.x,
            t.y,
            t.z,
            rpy.x,
            rpy.y,
            rpy.z,
            v.displacement.translation.vector.norm(),
            v.displacement.rotation.angle(),
            err.translation.vector.norm(),
            err.rotation.angle(),
            r.class.name(),
            r.iterations,
            r.final_translation_error,
            r.final_rotation_error,
            r.peak_linear,
            r.peak_angular,
            turned.turn,
            turned.translation_error,
            turned.rotation_error,
            turned.section_change,
            unseen,
        );
    }
    s
}

/// A random-view study as a TOML file, so that it is reproducible from one
/// file: the units, then any of [`RandomViewSpec`]'s fields in them
/// (ranges as `[low, high]`; absent fields keep the defaults), and the
/// steps per run.
///
/// ```toml
/// units = { length = "cm", angle = "deg" }
/// samples = 200
/// seed = 1
/// iterations = 1000
/// a = [1.4, 2.6]
/// min_depth = 0.3
/// max_translation = 4.0
/// max_rotation = 40.0
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    units: Units,
    samples: Option<usize>,
    seed: Option<u64>,
    iterations: Option<std::num::NonZeroUsize>,
    a: Option<[f64; 2]>,
    b: Option<[f64; 2]>,
    c: Option<[f64; 2]>,
    d_over_a: Option<[f64; 2]>,
    min_depth: Option<f64>,
    object_translation: Option<f64>,
    object_rotation: Option<f64>,
    max_translation: Option<f64>,
    max_rotation: Option<f64>,
    estimate_translation: Option<f64>,
    estimate_rotation: Option<f64>,
}

impl StudyFile {
    /// Parses a study file; `origin` names it in errors. Returns the spec
    /// in SI units and the steps per run (if stated).
    pub fn parse(origin: &str, text: &str) -> Result<(RandomViewSpec, Option<usize>), SimError> {
        let f: StudyFile = toml::from_str(text).map_err(|e| SimError::Scenario {
            file: origin.to_string(),
            message: e.message().replace('\n', " "),
        })?;
        let (k, r) = (f.units.length.metres(), f.units.angle.radians());
        let d = RandomViewSpec::default();
        let range = |v: Option<[f64; 2]>, dflt: [f64; 2]| v.map_or(dflt, |v| [v[0] * k, v[1] * k]);
        let spec = RandomViewSpec {
            samples: f.samples.unwrap_or(d.samples),
            seed: f.seed.unwrap_or(d.seed),
            a: range(f.a, d.a),
            b: range(f.b, d.b),
            c: range(f.c, d.c),
            d_over_a: f.d_over_a.unwrap_or(d.d_over_a),
            min_depth: f.min_depth.unwrap_or(d.min_depth),
            object_translation: f.object_translation.map_or(d.object_translation, |v| v * k),
            object_rotation: f.object_rotation.map_or(d.object_rotation, |v| v * r),
            max_translation: f.max_translation.map_or(d.max_translation, |v| v * k),
            max_rotation: f.max_rotation.map_or(d.max_rotation, |v| v * r),
            estimate_translation: f
                .estimate_translation
                .map_or(d.estimate_translation, |v| v * k),
            estimate_rotation: f.estimate_rotation.map_or(d.estimate_rotation, |v| v * r),
        };
        spec.validate().map_err(|m| SimError::Scenario {
            file: origin.to_string(),
            message: m,
        })?;
        Ok((spec, f.iterations.map(|n| n.get())))
    }
}

impl RandomViewSpec {
    /// Checks the ranges: finite, ordered, positive where lengths are.
    pub fn validate(&self) -> Result<(), String> {
        for (name, [lo, hi]) in [
            ("a", self.a),
            ("b", self.b),
            ("c", self.c),
            ("d_over_a", self.d_over_a),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(format!("{name} = [{lo}, {hi}] must be 0 < low <= high"));
            }
        }
        if !(self.d_over_a[1] < 1.0) {
            return Err("d_over_a must stay below 1 (d < a)".into());
        }
        if !(self.min_depth.is_finite() && (0.0..1.0).contains(&self.min_depth)) {
            return Err(format!("min_depth = {} must be in [0, 1)", self.min_depth));
        }
        for (name, v) in [
            ("object_translation", self.object_translation),
            ("object_rotation", self.object_rotation),
            ("max_translation", self.max_translation),
            ("max_rotation", self.max_rotation),
            ("estimate_translation", self.estimate_translation),
            ("estimate_rotation", self.estimate_rotation),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v} must be finite and >= 0"));
            }
        }
        if self.samples == 0 {
            return Err("samples must be at least 1".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_seeded_and_within_their_ranges() {
        let spec = RandomViewSpec {
            samples: 20,
            ..RandomViewSpec::default()
        };
        let v = random_views(&spec).unwrap_or_default();
        assert_eq!(v.len(), 20);
        assert_eq!(random_views(&spec).unwrap_or_default(), v);
        for s in &v {
            let e = &s.egg;
            assert!((0.014..=0.026).contains(&e.a()) && (0.02..=0.034).contains(&e.b()));
            assert!((0.15..=0.45).contains(&(e.d() / e.a())));
            assert!(acceptable(e, &s.s_m_o_star, 0.3));
            assert!(s.displacement.translation.vector.norm() <= 0.02 + 1e-15);
            assert!(s.displacement.rotation.angle() <= 20f64.to_radians() + 1e-12);
            let err = s.o_m_b_estimate * s.o_m_b.inverse();
            assert!(err.rotation.angle() <= 39f64.to_radians() + 1e-12);
        }
        // Different eggs and views, not the paper's one.
        assert!(v.windows(2).all(|w| w[0].egg != w[1].egg));
    }

    #[test]
    fn a_study_file_states_its_units() {
        let text = "units = { length = \"cm\", angle = \"deg\" }\nsamples = 5\nmax_translation = 4.0\nmax_rotation = 40.0\niterations = 300\n";
        let (spec, it) = StudyFile::parse("f", text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(spec.samples, 5);
        assert!((spec.max_translation - 0.04).abs() < 1e-15);
        assert!((spec.max_rotation - 40f64.to_radians()).abs() < 1e-15);
        assert_eq!(it, Some(300));
        assert!(StudyFile::parse("f", "samples = 5").is_err());
        let bad = text.replace("samples = 5", "a = [3.0, 1.0]");
        assert!(StudyFile::parse("f", &bad).is_err());
    }
}
