//! Scenarios of the model-free moments method (`method = "moments"`):
//! objects of any shape, the moments servo on their exact sections, with
//! exact normals or normals estimated on line (`docs/moments.md`).
//!
//! A moments scenario states its units, the object (`shape = { kind =
//! "egg" | "harmonic" | "superellipsoid" | "mesh", ... }`), the desired
//! view `sMo*` and the start (`displacement`, the desired probe pose in the
//! start's frame, as the egg scenarios). The object sits at the base's
//! origin; the truth is only used to score the run.

use nalgebra::{Isometry3, Matrix6, Point2, Vector6};
use serde::Serialize;
use sonoservo_control::moments::{MomentServo, MomentServoOptions};
use sonoservo_estimation::normals::{NormalEstimator, NormalOptions};
use sonoservo_features::moments::Moments;
use sonoservo_geometry::pose::se3_exp;
use sonoservo_geometry::shape::section_samples;
use sonoservo_interaction::moments::{MomentInteraction, moment_interaction_of_polygons};

use crate::SimError;

mod scenario;
pub mod sweep;
pub use scenario::{
    BUILTIN_LESION, Body, Method, MomentsControl, MomentsScenario, NormalsSource, ShapeSpec,
};

use crate::runner::{Outcome, Summary};

/// One step of a moments run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MomentsRecord {
    /// Step index.
    pub iteration: usize,
    /// Time, s.
    pub time: f64,
    /// The measured features (SI), NaN when the frame gave none.
    pub s: [f64; 6],
    /// `‖e‖` of the law's features (NaN on a held frame): the invariants'
    /// with lengths in cm, or the weighted features' (a Mahalanobis
    /// distance, `MomentServoOptions::weighted_below`).
    pub e_norm: f64,
    /// Whether the law ran on the weighted features.
    pub weighted: bool,
    /// The commanded twist (m/s, rad/s).
    pub v: [f64; 6],
    /// Probe pose error to the desired pose: m, rad.
    pub pose_error: [f64; 2],
}

/// A finished moments run.
#[derive(Debug, Clone, Serialize)]
pub struct MomentsRun {
    /// The scenario.
    pub scenario: MomentsScenario,
    /// Every step.
    pub records: Vec<MomentsRecord>,
    /// How it ended.
    pub outcome: Outcome,
    /// The desired features.
    pub s_star: [f64; 6],
}

/// Features and `L̂` of the exact section at `sMo` with the object's
/// normals: `rays` rays for an implicit shape, the exact polygon for a
/// mesh. None if the plane does not cut it.
pub fn measure_exact(
    body: &Body,
    s_m_o: &Isometry3<f64>,
    rays: usize,
) -> Option<(Vector6<f64>, Matrix6<f64>)> {
    section_exact(body, s_m_o, rays).map(|(i, _)| (i.features, i.matrix))
}

/// A section's contour polygon: one loop, or several (a mesh's section of
/// separate parts or holes), one after the other in `points`, each ending
/// (exclusive) at its entry of `loop_ends`.
#[derive(Debug, Clone, PartialEq)]
pub struct Contour {
    /// The loops' vertices, m.
    pub points: Vec<Point2<f64>>,
    /// Where each loop ends in `points`.
    pub loop_ends: Vec<usize>,
}

impl Contour {
    /// A contour of one loop.
    pub fn one(points: Vec<Point2<f64>>) -> Self {
        let loop_ends = vec![points.len()];
        Self { points, loop_ends }
    }

    /// Every edge `(from, to)`, loop by loop (each loop closed).
    pub fn edges(&self) -> impl Iterator<Item = (Point2<f64>, Point2<f64>)> + '_ {
        let starts = std::iter::once(0).chain(self.loop_ends.iter().copied());
        starts
            .zip(self.loop_ends.iter().copied())
            .flat_map(move |(a, b)| {
                let ring = &self.points[a..b];
                (0..ring.len()).map(move |k| (ring[k], ring[(k + 1) % ring.len()]))
            })
    }

    /// Whether `p` is inside (crossing parity over every loop's edges, so
    /// a hole's inside is outside).
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        let mut inside = false;
        for (a, b) in self.edges() {
            if (a.y <= p.y) != (b.y <= p.y) && p.x < a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y) {
                inside = !inside;
            }
        }
        inside
    }

    /// The distance from `c` to the nearest edge.
    pub fn edge_distance(&self, c: &Point2<f64>) -> f64 {
        self.edges()
            .map(|(a, b)| {
                let d = b - a;
                let t = ((c - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
                if t.is_finite() {
                    (c - (a + d * t)).norm()
                } else {
                    (c - a).norm()
                }
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// The exact section at `sMo` as the moments servo takes it (moments,
/// features and both interaction matrices), and its contour (the traced
/// points, or the mesh's section, every loop). None if the plane does not
/// cut the object.
pub fn section_exact(
    body: &Body,
    s_m_o: &Isometry3<f64>,
    rays: usize,
) -> Option<(MomentInteraction, Contour)> {
    match body {
        Body::Shape(shape) => {
            let cut = section_samples(shape, s_m_o, rays).ok()?;
            let m = Moments::of_samples(&cut.samples).ok()?;
            let i = MomentInteraction::new(&m, &cut.samples).ok()?;
            Some((
                i,
                Contour::one(cut.samples.iter().map(|s| s.point).collect()),
            ))
        }
        Body::Mesh(mesh) => {
            let cut = mesh.section(s_m_o).ok()?;
            let m = Moments::of_polygons(&cut.points, &cut.loop_ends).ok()?;
            let lm = moment_interaction_of_polygons(&m, &cut.points, &cut.normals, &cut.loop_ends)
                .ok()?;
            let contour = Contour {
                points: cut.points,
                loop_ends: cut.loop_ends,
            };
            Some((
                MomentInteraction::with_moment_matrix(&m, &lm).ok()?,
                contour,
            ))
        }
    }
}

/// The moments servo to `desired` whose contour there is `contour`: on the
/// invariants, then the moments weighted by how noise on the contour's
/// vertices reaches them ([`MomentServo::with_weights_of_loops`]).
pub fn moment_servo(
    desired: &MomentInteraction,
    contour: &Contour,
    opts: MomentServoOptions,
) -> Result<MomentServo, sonoservo_control::ControlError> {
    MomentServo::with_weights_of_loops(desired, &contour.points, &contour.loop_ends, opts)
}

/// The section's contour as a ray-based extraction gives it: `rays` rays
/// at equal angles from its centroid, on an implicit shape or on a mesh's
/// section polygon. None if the plane does not cut the object (or the
/// section is not star-shaped about its centroid).
pub fn ray_contour(body: &Body, s_m_o: &Isometry3<f64>, rays: usize) -> Option<Vec<Point2<f64>>> {
    let cut = match body {
        Body::Shape(shape) => section_samples(shape, s_m_o, rays).ok()?,
        Body::Mesh(mesh) => mesh.section(s_m_o).ok()?.rays(rays).ok()?,
    };
    Some(cut.samples.iter().map(|s| s.point).collect())
}

/// The section as the model-free servo takes it (moments from the
/// contour's polygon, `L̂` from the normals estimated), after the
/// estimator took the frame, and the contour ([`ray_contour`]).
fn measure_estimated(
    body: &Body,
    b_m_s: &Isometry3<f64>,
    est: &mut NormalEstimator,
    rays: usize,
) -> Option<(MomentInteraction, Contour)> {
    let points = ray_contour(body, &b_m_s.inverse(), rays)?;
    let i = est.moment_interaction(b_m_s, &points).ok()??;
    Some((i, Contour::one(points)))
}

/// The out-of-plane sweep of the estimated-normals runs: 1.5 mm along the
/// probe's z and back in 30 frames.
fn sweep_twist(step: usize, period: f64) -> Vector6<f64> {
    let speed = 0.0015 / (15.0 * period);
    let vz = if step < 15 { speed } else { -speed };
    Vector6::new(0.0, 0.0, vz, 0.0, 0.0, 0.0)
}

/// Frames of that sweep.
const SWEEP_FRAMES: usize = 30;

/// `‖e‖` (lengths in cm) below which a run has converged and stops.
const CONVERGED: f64 = 1e-6;

/// Runs a moments scenario; `folder` is where a mesh's OBJ path is
/// relative to.
pub fn run_moments(
    sc: &MomentsScenario,
    folder: Option<&std::path::Path>,
) -> Result<MomentsRun, SimError> {
    let body = sc.object(folder)?;
    run_moments_from(sc, &body, &sc.displacement.to_isometry(&sc.units))
}

/// Runs a moments scenario on `body` (its object, [`MomentsScenario::object`])
/// from the start `d` (the desired probe pose in the start's frame) in
/// place of its own.
pub fn run_moments_from(
    sc: &MomentsScenario,
    body: &Body,
    d: &Isometry3<f64>,
) -> Result<MomentsRun, SimError> {
    let u = sc.units;
    let s_star_m_o = sc.desired.to_isometry(&u);
    let c = sc.control;
    let rays = c.rays;
    let fail = |why: &str| SimError::Invalid(format!("{}: {why}", sc.name));
    let b_m_s_star = s_star_m_o.inverse();
    let mut est =
        NormalEstimator::new(rays, NormalOptions::default()).map_err(|e| fail(&e.to_string()))?;
    let (desired, contour) = match (sc.normals, body) {
        (NormalsSource::Exact, _) => section_exact(body, &s_star_m_o, rays)
            .ok_or_else(|| fail("the desired view does not cut the object"))?,
        (NormalsSource::Estimated, _) => {
            let mut at = b_m_s_star;
            for step in 0..SWEEP_FRAMES {
                measure_estimated(body, &at, &mut est, rays);
                at *= se3_exp(&(sweep_twist(step, c.period) * c.period));
            }
            let desired = measure_estimated(body, &b_m_s_star, &mut est, rays)
                .ok_or_else(|| fail("the sweep at the desired view gave no normals"))?;
            est.reset();
            desired
        }
    };
    let s_star = desired.features;
    let mut servo = moment_servo(&desired, &contour, c.servo).map_err(|e| fail(&e.to_string()))?;
    let mut b_m_s = b_m_s_star * d.inverse();
    let mut records = Vec::with_capacity(c.iterations);
    let sweep = if sc.normals == NormalsSource::Estimated {
        SWEEP_FRAMES
    } else {
        0
    };
    let mut failure = None;
    let mut weighted = false;
    for step in 0..c.iterations + sweep {
        let s_m_o = b_m_s.inverse();
        let measured = match sc.normals {
            NormalsSource::Estimated => measure_estimated(body, &b_m_s, &mut est, rays),
            NormalsSource::Exact => section_exact(body, &s_m_o, rays),
        };
        let (twist, e_norm) = if step < sweep {
            (sweep_twist(step, c.period), f64::NAN)
        } else {
            let cmd = servo.command_moments(measured.as_ref().map(|(i, _)| i));
            if servo.is_stopped() {
                failure = cmd.stop.map(|r| r.to_string());
            }
            weighted = cmd.weighted;
            (cmd.twist, cmd.e_norm.unwrap_or(f64::NAN))
        };
        let err = b_m_s_star.inverse() * b_m_s;
        records.push(MomentsRecord {
            iteration: step,
            time: step as f64 * c.period,
            s: measured.map_or([f64::NAN; 6], |(i, _)| i.features.into()),
            e_norm,
            weighted,
            v: twist.into(),
            pose_error: [err.translation.vector.norm(), err.rotation.angle()],
        });
        if failure.is_some() || e_norm < CONVERGED {
            break;
        }
        b_m_s *= se3_exp(&(twist * c.period));
    }
    let err = b_m_s_star.inverse() * b_m_s;
    let (pt, pr) = (err.translation.vector.norm(), err.rotation.angle());
    let (at, ar) = sc.arrival.map_or((0.0005, 0.5f64.to_radians()), |[t, r]| {
        (t * u.length.metres(), r * u.angle.radians())
    });
    let last_e = records.last().map_or(f64::NAN, |r| r.e_norm);
    let arrived = pt <= at && pr <= ar;
    let outcome = match failure {
        Some(why) => Outcome::Failed(why),
        None if last_e < CONVERGED && arrived => Outcome::Converged,
        None if last_e < CONVERGED => Outcome::FalseConvergence,
        None if arrived => Outcome::Settled,
        None => Outcome::IterationLimit,
    };
    Ok(MomentsRun {
        scenario: sc.clone(),
        records,
        outcome,
        s_star: s_star.into(),
    })
}

impl MomentsRun {
    /// The summary row (the `bMo` estimate's columns are NaN: the method
    /// estimates no pose).
    pub fn summary(&self) -> Summary {
        let last = self.records.last();
        let peak = |range: std::ops::Range<usize>| {
            self.records
                .iter()
                .flat_map(|r| r.v[range.clone()].iter().map(|x| x.abs()))
                .fold(0.0, f64::max)
        };
        Summary {
            name: self.scenario.name.clone(),
            outcome: self.outcome.clone(),
            iterations: self.records.len(),
            final_translation_error_cm: last.map_or(f64::NAN, |r| r.pose_error[0] * 100.0),
            final_rotation_error_deg: last.map_or(f64::NAN, |r| r.pose_error[1].to_degrees()),
            peak_linear_cm_s: peak(0..3) * 100.0,
            peak_angular_rad_s: peak(3..6),
            path_ratio: f64::NAN,
            final_estimate_error_cm: f64::NAN,
            final_estimate_error_rad: f64::NAN,
        }
    }

    /// Writes `DIR/NAME/log.csv` and `DIR/NAME/run.json`; returns the folder.
    pub fn write(&self, dir: &std::path::Path) -> Result<std::path::PathBuf, SimError> {
        let folder = crate::report::run_folder(dir, &self.scenario.name)?;
        let io = |e: std::io::Error| SimError::Invalid(format!("{}: {e}", folder.display()));
        let mut csv = String::from(
            "iteration,time_s,xg_m,yg_m,alpha_rad,sqrt_a_m,phi1,phi2,e_norm,weighted,vx,vy,vz,wx,wy,wz,pose_error_m,pose_error_rad\n",
        );
        for r in &self.records {
            let flag = f64::from(u8::from(r.weighted));
            let cells: Vec<String> = [r.time]
                .iter()
                .chain(&r.s)
                .chain([&r.e_norm, &flag])
                .chain(&r.v)
                .chain(&r.pose_error)
                .map(|x| format!("{x:e}"))
                .collect();
            csv += &format!("{},{}\n", r.iteration, cells.join(","));
        }
        std::fs::write(folder.join("log.csv"), csv).map_err(io)?;
        let json = serde_json::json!({
            "scenario": self.scenario,
            "outcome": self.outcome,
            "s_star": self.s_star,
            "summary": {
                "iterations": self.records.len(),
                "final_translation_error_m": self.records.last().map(|r| r.pose_error[0]),
                "final_rotation_error_rad": self.records.last().map(|r| r.pose_error[1]),
            },
        });
        let text =
            serde_json::to_string_pretty(&json).map_err(|e| SimError::Invalid(e.to_string()))?;
        std::fs::write(folder.join("run.json"), text).map_err(io)?;
        Ok(folder)
    }
}

/// The built-in moments scenarios: one lesion (exact normals), the same
/// lesion model-free, and the mesh.
pub fn builtin() -> Vec<(&'static str, &'static str)> {
    vec![
        (
            "moments-harmonic.toml",
            include_str!("../scenarios/moments-harmonic.toml"),
        ),
        (
            "moments-harmonic-estimated.toml",
            include_str!("../scenarios/moments-harmonic-estimated.toml"),
        ),
        (
            "moments-superellipsoid.toml",
            include_str!("../scenarios/moments-superellipsoid.toml"),
        ),
        (
            "moments-mesh.toml",
            include_str!("../scenarios/moments-mesh.toml"),
        ),
        (
            "moments-mesh-estimated.toml",
            include_str!("../scenarios/moments-mesh-estimated.toml"),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_parses_and_arrives() {
        for (name, text) in builtin() {
            assert!(MomentsScenario::is_moments(text), "{name}");
            let sc = MomentsScenario::from_toml(name, text).unwrap();
            let run = run_moments(&sc, None).unwrap();
            assert!(run.outcome.arrived(), "{name}: {:?}", run.summary());
        }
    }

    #[test]
    fn the_summary_table_fits_long_names_and_cuts_reasons_by_character() {
        let sc = MomentsScenario::from_toml("x", builtin()[1].1).unwrap();
        let mut run = run_moments(&sc, None).unwrap();
        run.outcome = Outcome::Failed("‖e‖ grew for 25 steps at 20°".into());
        let table = crate::report::summary_table(&[run.summary()]);
        let lines: Vec<&str> = table.lines().collect();
        // The header's second column starts where the row's does.
        let col = |l: &str| l.find(' ').map(|i| l[i..].trim_start().len());
        assert_eq!(
            col(lines[0]).map(|n| lines[0].len() - n),
            col(lines[1]).map(|n| lines[1].len() - n)
        );
        assert!(lines[1].contains("failed: ‖e‖ gre…"), "{table}");
    }

    #[test]
    fn bad_scenarios_are_refused() {
        let good = builtin()[0].1;
        assert!(!MomentsScenario::is_moments("name = \"x\""));
        for (from, to) in [
            ("kind = \"harmonic\"", "kind = \"cube\""),
            ("radius = 11.0", "radius = -1.0"),
            ("method = \"moments\"", "method = \"eggs\""),
        ] {
            let text = good.replace(from, to);
            let r = MomentsScenario::from_toml("x", &text)
                .and_then(|s| run_moments(&s, None).map(|_| ()));
            assert!(r.is_err(), "{from} -> {to}");
        }
        // A parse error names its line, as the egg scenarios' do.
        let text = good.replace("kind = \"harmonic\"", "kind = \"cube\"");
        let line = 1 + text[..text.find("\"cube\"").unwrap()].matches('\n').count();
        let e = MomentsScenario::from_toml("x", &text)
            .unwrap_err()
            .to_string();
        assert!(e.contains(&format!("line {line}")), "{e}");
    }
}
