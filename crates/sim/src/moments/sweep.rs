//! The moments servo's basin by Monte Carlo: one moments scenario run from
//! many random starts, with the egg sweep's starts, classes and rows (so
//! its tables, plots, shards and merging serve both).

use rayon::prelude::*;

use super::{Body, MomentsRun, MomentsScenario, run_moments_from, section_exact};
use crate::SimError;
use crate::sweep::{Class, Start, StartResult};

/// The class of a finished moments run: a twist above the servo's limits
/// first, then how it ended.
pub fn class_of(run: &MomentsRun) -> Class {
    let limits = run.scenario.control.servo.saturation;
    let peak = |r: std::ops::Range<usize>| {
        run.records.iter().fold([0.0f64; 2], |[c, n], rec| {
            let v = &rec.v[r.clone()];
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            [
                c.max(v.iter().fold(0.0, |m, x| m.max(x.abs()))),
                n.max(norm),
            ]
        })
    };
    let ([lc, ln], [ac, an]) = (peak(0..3), peak(3..6));
    if !limits.admits_peaks([lc, ac, ln, an], 1e-9) {
        return Class::LimitViolation;
    }
    // The servo's error when a frame gives no section.
    Class::of_outcome(&run.outcome, "no measurement")
}

/// Runs `sc` on `body` (its object) from every start, in parallel, calling
/// `done` (from the worker threads) as each ends. A start whose plane
/// misses the object is not run ([`Class::PlaneMisses`]).
pub fn sweep_moments(
    sc: &MomentsScenario,
    body: &Body,
    starts: &[Start],
    done: &(dyn Fn(&StartResult) + Sync),
) -> Result<Vec<StartResult>, SimError> {
    let s_star_m_o = sc.desired_view();
    starts
        .par_iter()
        .map(|st| {
            let r = if section_exact(body, &(st.displacement * s_star_m_o), sc.control.rays)
                .is_none()
            {
                StartResult {
                    start: *st,
                    class: Class::PlaneMisses,
                    iterations: 0,
                    final_translation_error: f64::NAN,
                    final_rotation_error: f64::NAN,
                }
            } else {
                let run = run_moments_from(sc, body, &st.displacement)?;
                let last = run.records.last();
                StartResult {
                    start: *st,
                    class: class_of(&run),
                    iterations: run.records.len(),
                    final_translation_error: last.map_or(f64::NAN, |x| x.pose_error[0]),
                    final_rotation_error: last.map_or(f64::NAN, |x| x.pose_error[1]),
                }
            };
            done(&r);
            Ok(r)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::{SweepSpec, starts};

    fn scenario(name: &str) -> MomentsScenario {
        let (_, text) = super::super::builtin()
            .into_iter()
            .find(|(n, _)| *n == name)
            .expect("built in");
        MomentsScenario::from_toml(name, text).expect("valid")
    }

    /// A small start about the built-in lesion's view arrives; a start that
    /// puts the plane 10 cm away misses the object and is not run; the
    /// rows are the same on a second run (seeded starts, deterministic
    /// runs).
    #[test]
    fn a_small_start_arrives_and_a_far_one_misses() {
        let mut sc = scenario("moments-harmonic.toml");
        sc.control.iterations = 300;
        let body = sc.object(None).unwrap();
        let spec = SweepSpec {
            starts: 2,
            max_translation: 0.005,
            max_rotation: 5f64.to_radians(),
            seed: 3,
        };
        let mut st = starts(&spec);
        st[1].displacement.translation.vector.z += 0.1;
        let rows = sweep_moments(&sc, &body, &st, &|_| {}).unwrap();
        assert!(rows[0].class.arrived(), "{:?}", rows[0]);
        assert!(rows[0].final_rotation_error < 0.5f64.to_radians());
        assert_eq!(rows[1].class, Class::PlaneMisses);
        let again = sweep_moments(&sc, &body, &st[..1], &|_| {}).unwrap();
        assert_eq!(crate::sweep::csv(&rows[..1]), crate::sweep::csv(&again));
    }
}
