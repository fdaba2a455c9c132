//! The convergence basin by Monte Carlo: many random initial displacements,
//! the same servo configurations on each, run in parallel.

use std::fmt::Write as _;

use nalgebra::{Isometry3, Translation3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sonoservo_geometry::{
    Section,
    pose::{rotation_from_theta_u, rpy_from_rotation},
};

use crate::SimError;

pub mod shard;
use crate::rng::Rng;
use crate::runner::{Outcome, Run, run};
use crate::scenario::{PoseSpec, Scenario};

/// The random starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SweepSpec {
    /// Number of starts.
    pub starts: usize,
    /// Largest translation of the displacement, m (magnitude uniform in
    /// `[0, max]`, direction uniform on the sphere).
    pub max_translation: f64,
    /// Largest rotation angle, rad (same sampling).
    pub max_rotation: f64,
    /// Seed of the starts.
    pub seed: u64,
}

/// A random displacement `D` (desired probe pose in the initial probe frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Start {
    /// Index of the start.
    pub index: usize,
    /// `D` as an isometry.
    pub displacement: Isometry3<f64>,
    /// Its translation size, m.
    pub translation: f64,
    /// Its rotation angle, rad.
    pub rotation: f64,
}

/// The class of one run's end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// `e` vanished within the arrival tolerance.
    Converged,
    /// The iteration limit came first, within the arrival tolerance.
    Settled,
    /// The initial image plane does not cut the egg: not a servo failure,
    /// counted apart.
    PlaneMisses,
    /// The section was lost during the run.
    SectionLost,
    /// `e` vanished away from the goal (never counted as a success).
    FalseConvergence,
    /// The iteration limit came first, away from the goal.
    NotArrived,
    /// A commanded twist exceeded the scenario's velocity limits (whatever
    /// the end: such a run is never a success).
    LimitViolation,
    /// The watchdog stopped the servo (zero twist): a law asking far more
    /// than the limits, or `‖e‖` growing.
    SafeStop,
    /// Another step failure.
    Failed,
}

impl Class {
    /// All classes, in report order.
    pub const ALL: [Class; 9] = [
        Class::Converged,
        Class::Settled,
        Class::PlaneMisses,
        Class::SectionLost,
        Class::FalseConvergence,
        Class::NotArrived,
        Class::LimitViolation,
        Class::SafeStop,
        Class::Failed,
    ];

    /// The name used in CSV files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Class::Converged => "converged",
            Class::Settled => "settled",
            Class::PlaneMisses => "plane_misses",
            Class::SectionLost => "section_lost",
            Class::FalseConvergence => "false_convergence",
            Class::NotArrived => "iteration_limit",
            Class::LimitViolation => "limit_violation",
            Class::SafeStop => "safe_stop",
            Class::Failed => "failed",
        }
    }

    /// A success: converged or settled within the tolerance.
    pub fn arrived(self) -> bool {
        matches!(self, Class::Converged | Class::Settled)
    }

    /// The class of a finished run: a twist above the scenario's limits
    /// first, then how it ended.
    pub fn of(run: &Run) -> Class {
        let limits = run.scenario.saturation();
        if !run.tally.admitted_by(&limits, 1e-9) {
            return Class::LimitViolation;
        }
        Class::of_outcome(&run.outcome, "section lost")
    }

    /// The class of a run's end within the limits; `lost` is what its
    /// failure says when the section was lost.
    pub(crate) fn of_outcome(outcome: &Outcome, lost: &str) -> Class {
        match outcome {
            Outcome::Converged => Class::Converged,
            Outcome::Settled => Class::Settled,
            Outcome::FalseConvergence => Class::FalseConvergence,
            Outcome::Failed(why) if why.contains(lost) => Class::SectionLost,
            Outcome::Failed(why) if why.contains("velocity peak") || why.contains("diverging") => {
                Class::SafeStop
            }
            Outcome::Failed(_) => Class::Failed,
            _ => Class::NotArrived,
        }
    }
}

/// One start under one configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartResult {
    /// The start.
    pub start: Start,
    /// How it ended.
    pub class: Class,
    /// Control steps run.
    pub iterations: usize,
    /// Final position error, m (NaN if not run).
    pub final_translation_error: f64,
    /// Final orientation error, rad.
    pub final_rotation_error: f64,
}

/// The starts of a sweep, reproducible from its seed.
pub fn starts(spec: &SweepSpec) -> Vec<Start> {
    let mut rng = Rng::new(spec.seed);
    (0..spec.starts)
        .map(|index| {
            let t = rng.in_ball(spec.max_translation);
            let r = rng.in_ball(spec.max_rotation);
            Start {
                index,
                displacement: Isometry3::from_parts(
                    Translation3::from(t),
                    rotation_from_theta_u(&r),
                ),
                translation: t.norm(),
                rotation: r.norm(),
            }
        })
        .collect()
}

fn with_displacement(base: &Scenario, d: &Isometry3<f64>) -> Scenario {
    let mut s = base.clone();
    s.displacement = PoseSpec::from_isometry(d, &s.units);
    s
}

/// Runs `base` (its displacement replaced) from every start, in parallel.
pub fn sweep(base: &Scenario, starts: &[Start]) -> Result<Vec<StartResult>, SimError> {
    sweep_with_progress(base, starts, &|_| {})
}

/// [`sweep`], calling `done` (from the worker threads) as each start ends.
pub fn sweep_with_progress(
    base: &Scenario,
    starts: &[Start],
    done: &(dyn Fn(&StartResult) + Sync),
) -> Result<Vec<StartResult>, SimError> {
    let egg = base.egg().map_err(|e| SimError::Invalid(e.to_string()))?;
    let s_m_o_star = base.desired.to_isometry(&base.units);
    starts
        .par_iter()
        .map(|st| {
            if Section::new(&egg, &(st.displacement * s_m_o_star)).is_err() {
                let r = StartResult {
                    start: *st,
                    class: Class::PlaneMisses,
                    iterations: 0,
                    final_translation_error: f64::NAN,
                    final_rotation_error: f64::NAN,
                };
                done(&r);
                return Ok(r);
            }
            let r = run(&with_displacement(base, &st.displacement), |_| {})?;
            let last = r.tally.last;
            let class = Class::of(&r);
            let r = StartResult {
                start: *st,
                class,
                iterations: r.tally.iterations,
                final_translation_error: last.map_or(f64::NAN, |x| x.pose_translation_error),
                final_rotation_error: last.map_or(f64::NAN, |x| x.pose_rotation_error),
            };
            done(&r);
            Ok(r)
        })
        .collect()
}

/// Counts per class.
pub fn counts(results: &[StartResult]) -> Vec<(Class, usize)> {
    count_classes(results.iter().map(|r| r.class))
}

/// Arrivals over the starts whose plane meets the egg.
pub fn success_rate(results: &[StartResult]) -> f64 {
    rate_of(results.iter().map(|r| r.class))
}

/// Counts per class of any runs' classes, in [`Class::ALL`]'s order.
pub fn count_classes(classes: impl IntoIterator<Item = Class>) -> Vec<(Class, usize)> {
    let mut n = [0usize; Class::ALL.len()];
    for c in classes {
        if let Some(i) = Class::ALL.iter().position(|a| *a == c) {
            n[i] += 1;
        }
    }
    Class::ALL.iter().copied().zip(n).collect()
}

/// Successes over the runs whose initial plane meets the egg (NaN if none
/// does).
pub fn rate_of(classes: impl IntoIterator<Item = Class>) -> f64 {
    let (mut valid, mut ok) = (0usize, 0usize);
    for c in classes {
        valid += usize::from(c != Class::PlaneMisses);
        ok += usize::from(c.arrived());
    }
    if valid == 0 {
        f64::NAN
    } else {
        ok as f64 / valid as f64
    }
}

/// Success rate per bin of a relative start size in `[0, 1]`, from
/// `(class, size)` pairs: `(bin centre, rate, runs in the bin)`, over the
/// runs whose initial plane meets the egg.
pub fn binned_rates(runs: &[(Class, f64)], bins: usize) -> Vec<(f64, f64, usize)> {
    (0..bins)
        .map(|b| {
            let (lo, hi) = (b as f64 / bins as f64, (b + 1) as f64 / bins as f64);
            let inbin: Vec<Class> = runs
                .iter()
                .filter(|(c, s)| {
                    *c != Class::PlaneMisses && *s >= lo && (*s < hi || (b + 1 == bins && *s <= hi))
                })
                .map(|(c, _)| *c)
                .collect();
            (0.5 * (lo + hi), rate_of(inbin.iter().copied()), inbin.len())
        })
        .collect()
}

/// One CSV row per start.
pub fn csv(results: &[StartResult]) -> String {
    let mut s = String::from(
        "start,translation_m,rotation_rad,dx_m,dy_m,dz_m,roll_rad,pitch_rad,yaw_rad,class,iterations,final_translation_error_m,final_rotation_error_rad\n",
    );
    for r in results {
        let t = r.start.displacement.translation.vector;
        let rpy = rpy_from_rotation(&r.start.displacement.rotation);
        let _ = writeln!(
            s,
            "{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{:e},{:e}",
            r.start.index,
            r.start.translation,
            r.start.rotation,
            t.x,
            t.y,
            t.z,
            rpy.x,
            rpy.y,
            rpy.z,
            r.class.name(),
            r.iterations,
            r.final_translation_error,
            r.final_rotation_error
        );
    }
    s
}

/// A start's relative size `max(|t|/T, θ/R)`, `T` and `R` the sweep's
/// largest translation and rotation: what the success-rate plots bin.
pub fn relative_size(
    translation: f64,
    rotation: f64,
    max_translation: f64,
    max_rotation: f64,
) -> f64 {
    (translation / max_translation).max(rotation / max_rotation)
}

/// Success rate per bin of the relative displacement size
/// `max(|t|/T, θ/R)`: `(bin centre, rate, starts in the bin)`.
pub fn rate_by_size(
    results: &[StartResult],
    spec: &SweepSpec,
    bins: usize,
) -> Vec<(f64, f64, usize)> {
    let runs: Vec<(Class, f64)> = results
        .iter()
        .map(|r| {
            let size = relative_size(
                r.start.translation,
                r.start.rotation,
                spec.max_translation,
                spec.max_rotation,
            );
            (r.class, size)
        })
        .collect();
    binned_rates(&runs, bins)
}
