//! The closed loop: measure, step the servo, move the probe, record.

use nalgebra::{Isometry3, Vector3, Vector6};
use serde::{Deserialize, Serialize};
use sonoservo_control::{Desired, Residuals, Servo, ServoOptions, StopReason};
use sonoservo_estimation::{Damping, EstimatorOptions};
use sonoservo_features::{Features, features};
use sonoservo_geometry::{Egg, pose::se3_exp, section_coefficients};
use sonoservo_interaction::Conditioning;

use crate::SimError;
use crate::bmode::{BMode, BModeOptions, Scatterers};
use crate::measure::Measurement;
use crate::scenario::{MeasurementSpec, Scenario};
use sonoservo_features::image::ExtractOptions;

/// One control period.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Step index, from 0.
    pub iteration: usize,
    /// Time, s.
    pub time: f64,
    /// The features the law used (SI): measured, or predicted from the
    /// estimate when the estimator fits contour points.
    pub s: Features,
    /// Desired features (SI).
    pub s_star: Features,
    /// Task function.
    pub e: Vector6<f64>,
    /// Commanded twist (m/s, rad/s).
    pub v: Vector6<f64>,
    /// Probe pose `bMs` when the image was taken.
    pub b_m_s: Isometry3<f64>,
    /// Estimate of `bMo` used.
    pub b_m_o_estimate: Isometry3<f64>,
    /// Its translation error, m.
    pub estimate_translation_error: f64,
    /// Its rotation error, rad.
    pub estimate_rotation_error: f64,
    /// Probe pose error against the desired pose: translation, m.
    pub pose_translation_error: f64,
    /// Probe pose error: rotation, rad.
    pub pose_rotation_error: f64,
    /// Condition number of `L̂`.
    pub l_condition: f64,
    /// Estimator residual norm (0 when `bMo` is known).
    pub estimate_residual: f64,
}

/// How a run ended. The simulator knows the truth, and uses it to check
/// every claim of arrival.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "outcome", content = "detail", rename_all = "snake_case")]
pub enum Outcome {
    /// `‖e‖` fell below the threshold and the probe is within the arrival
    /// tolerance of the desired pose.
    Converged,
    /// The iteration limit came first, with the probe within the arrival
    /// tolerance (noise keeps `e` from vanishing).
    Settled,
    /// `‖e‖` fell below the threshold but the probe is not at the desired
    /// pose: a local minimum, or the egg's symmetric view.
    FalseConvergence,
    /// The iteration limit came first, away from the desired pose.
    IterationLimit,
    /// The caller stopped the run (e.g. Ctrl-C).
    Interrupted,
    /// A step failed; the reason.
    Failed(String),
}

impl Outcome {
    /// Whether the probe arrived (`Converged` or `Settled`).
    pub fn arrived(&self) -> bool {
        matches!(self, Outcome::Converged | Outcome::Settled)
    }
}

/// Wall time per step (s) over the first and the last tenth of a run's
/// steps (0 for runs under 10 steps): a step's cost must not grow with
/// the run's length. A measurement of the machine, not of the method: it
/// differs between two runs of one scenario.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Timing {
    /// Mean over the first tenth, s.
    pub first_tenth_s: f64,
    /// Mean over the last tenth, s.
    pub last_tenth_s: f64,
}

/// A finished run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// The scenario.
    pub scenario: Scenario,
    /// Per-iteration records: every one for a run of up to
    /// [`crate::trace::TRACE_CAPACITY`] steps, else evenly decimated, the
    /// last always kept (the CSV log streamed by [`run_until`]'s callback
    /// has every one).
    pub records: Vec<Record>,
    /// Totals over every step.
    pub tally: crate::trace::Tally,
    /// Wall time per step early and late in the run.
    pub timing: Timing,
    /// How it ended.
    pub outcome: Outcome,
    /// The desired probe pose `bMs*`.
    pub b_m_s_desired: Isometry3<f64>,
    /// The true `bMo`.
    pub b_m_o_true: Isometry3<f64>,
    /// The initial estimate of `bMo` (the truth when it is known).
    pub b_m_o_initial: Isometry3<f64>,
    /// The first and the last frame, when the features come from B-mode
    /// frames (not serialised: the report draws them).
    #[serde(skip)]
    pub frames: Vec<crate::measure::FrameSnapshot>,
}

pub(crate) fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (
        (a.translation.vector - b.translation.vector).norm(),
        d.rotation.angle(),
    )
}

/// What a run starts from, made from a scenario: the servo as the
/// scenario configures it, the desired view and the truth.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The egg (the truth: what the images show).
    pub egg: Egg,
    /// The egg the servo knows (`Scenario::model`, else the truth).
    pub model: Egg,
    /// The servo, configured as the scenario says.
    pub servo: Servo,
    /// The desired features.
    pub s_star: Features,
    /// The desired probe pose `bMs*`.
    pub b_m_s_desired: Isometry3<f64>,
    /// The object pose `bMo` the scenario states (the truth in the
    /// simulator).
    pub b_m_o: Isometry3<f64>,
    /// The servo's initial estimate of `bMo`.
    pub estimate0: Isometry3<f64>,
    /// The probe's initial pose `bMs`.
    pub b_m_s_start: Isometry3<f64>,
}

/// The servo, desired view and truth of `scenario`.
pub fn setup(scenario: &Scenario) -> Result<Setup, SimError> {
    let u = scenario.units;
    let egg: Egg = scenario
        .egg()
        .map_err(|e| SimError::Invalid(e.to_string()))?;
    let s_m_o_star = scenario.desired.to_isometry(&u);
    let o_m_b = scenario.object.to_isometry(&u);
    let b_m_o = o_m_b.inverse();
    let d = scenario.displacement.to_isometry(&u);
    let b_m_s_desired = b_m_o * s_m_o_star.inverse();
    let b_m_s_start = b_m_s_desired * d.inverse();
    // What the servo knows: the model's egg and object pose, and the
    // desired features the model gives at the desired probe pose.
    let model = scenario
        .model_egg()
        .map_err(|e| SimError::Invalid(format!("model: {e}")))?;
    let model_object = scenario.model.and_then(|m| m.object);
    let b_m_o_model = model_object.map_or(b_m_o, |p| p.to_isometry(&u).inverse());
    // The model's view at the desired probe pose (the file's sMo* itself
    // when the model's object is the truth: not a round trip through bMs*).
    let s_m_o_star = match model_object {
        Some(_) => b_m_s_desired.inverse() * b_m_o_model,
        None => s_m_o_star,
    };
    let s_star = features(
        &section_coefficients(&model, &s_m_o_star).map_err(|e| SimError::Invalid(e.to_string()))?,
    )
    .map_err(|e| SimError::Invalid(format!("desired view: {e}")))?;
    let estimate0 = match (scenario.online(), scenario.estimation.initial) {
        (true, Some(p)) => p.to_isometry(&u).inverse(),
        _ => b_m_o_model,
    };
    let mut opts = ServoOptions {
        interaction: scenario.control.law.choice(),
        gain: scenario.gain(),
        saturation: scenario.saturation(),
        acceleration: scenario.acceleration(),
        strategy: scenario.strategy(),
        estimate_online: scenario.online(),
        convergence_threshold: scenario.control.convergence.0,
        task_features: scenario.task_features(),
        residuals: scenario.residuals(),
        watchdog: scenario.control.watchdog.unwrap_or_default(),
        section_guard: scenario.section_guard(),
        exploration: scenario.exploration(),
        contour_points: match scenario.measurement {
            MeasurementSpec::NoisyContour { rays, .. } | MeasurementSpec::Bmode { rays, .. } => {
                rays.get()
            }
            MeasurementSpec::Exact => 20,
        },
        ..ServoOptions::default()
    };
    opts.estimator = EstimatorOptions {
        window: scenario.window(),
        keyframes: scenario.keyframes(),
        multi_start: scenario.multi_start(),
        keyframe_average: scenario.keyframe_average(),
        linearised: scenario.linearised(),
        huber: scenario.estimation.huber.map(|h| h.0 * u.length.metres()),
        ..opts.estimator
    };
    opts.estimator.lm.max_iterations = scenario.estimation.max_iterations.get();
    opts.estimator.lm.damping = scenario
        .estimation
        .damping
        .unwrap_or(match scenario.residuals() {
            Residuals::Features => Damping::Identity,
            Residuals::Contour => Damping::Marquardt,
        });
    opts.estimator.lm.update = scenario.estimation.damping_update;
    let servo = Servo::new(
        model,
        Desired {
            features: s_star,
            b_m_s: b_m_s_desired,
        },
        &estimate0,
        opts,
    )
    .map_err(|e| SimError::Invalid(e.to_string()))?;
    Ok(Setup {
        egg,
        model,
        servo,
        s_star,
        b_m_s_desired,
        b_m_o,
        estimate0,
        b_m_s_start,
    })
}

/// The measurement model of `scenario`.
pub fn measurement(scenario: &Scenario) -> Result<Measurement, SimError> {
    Ok(match scenario.measurement {
        MeasurementSpec::Exact => Measurement::Exact,
        MeasurementSpec::NoisyContour {
            rays,
            noise_px,
            distribution,
            seed,
            ..
        } => Measurement::noisy_contour(
            rays.get(),
            noise_px * scenario.pixel_size(),
            distribution,
            seed,
        ),
        MeasurementSpec::Bmode {
            rays,
            seed,
            speckle,
            convex,
            depth_gain_db,
            psf,
            inside_echogenicity,
            point_scatterers,
        } => {
            let k = scenario.units.length.metres();
            let default = BModeOptions::default();
            // Frames are identical on one core or all; all is faster.
            let synth = BMode::new(BModeOptions {
                seed,
                speckle,
                depth_gain_db,
                convex: convex.then(crate::bmode::ConvexArray::default),
                axial_sigma: psf.map_or(default.axial_sigma, |p| p.axial.0 * k),
                lateral_sigma: psf.map_or(default.lateral_sigma, |p| p.lateral.0 * k),
                lateral_sigma_growth: psf.map_or(0.0, |p| p.lateral_growth),
                inside_echogenicity: inside_echogenicity
                    .map_or(default.inside_echogenicity, |e| e.0),
                scatterers: point_scatterers.map_or(Scatterers::Lattice, |s| Scatterers::Points {
                    spacing: s.0 * k,
                }),
                ..default
            })?
            .with_all_cores();
            Measurement::image(
                synth,
                ExtractOptions {
                    rays: rays.get(),
                    ..ExtractOptions::default()
                },
            )?
        }
    })
}

impl Record {
    /// The record of a step without the law (a held frame, a fault): this
    /// one's image values at `time`, with the probe pose `b_m_s`, its error
    /// against `b_m_s_desired`, and the twist sent.
    pub fn held(
        &self,
        iteration: usize,
        time: f64,
        v: Vector6<f64>,
        b_m_s: Isometry3<f64>,
        b_m_s_desired: &Isometry3<f64>,
    ) -> Self {
        let (pt, pr) = pose_error(&b_m_s, b_m_s_desired);
        Record {
            iteration,
            time,
            v,
            b_m_s,
            pose_translation_error: pt,
            pose_rotation_error: pr,
            ..*self
        }
    }

    /// The record of a step that ran: its output `out`, the features the
    /// law used and the desired ones, the probe pose when the image was
    /// taken, and the errors against the desired pose and `bMo` (`truth`).
    pub fn of_step(
        iteration: usize,
        time: f64,
        out: &sonoservo_control::StepOutput,
        (s, s_star): (Features, Features),
        b_m_s: Isometry3<f64>,
        (b_m_s_desired, b_m_o): (&Isometry3<f64>, &Isometry3<f64>),
    ) -> Self {
        let (et, er) = pose_error(&out.b_m_o, b_m_o);
        let (pt, pr) = pose_error(&b_m_s, b_m_s_desired);
        Record {
            iteration,
            time,
            s,
            s_star,
            e: out.e,
            v: out.twist,
            b_m_s,
            b_m_o_estimate: out.b_m_o,
            estimate_translation_error: et,
            estimate_rotation_error: er,
            pose_translation_error: pt,
            pose_rotation_error: pr,
            l_condition: Conditioning::of(&out.l_current).condition_number,
            estimate_residual: out.estimate.map_or(0.0, |e| e.residual_norm),
        }
    }
}

/// Runs a scenario to its end, calling `on_record` after every step.
pub fn run(scenario: &Scenario, mut on_record: impl FnMut(&Record)) -> Result<Run, SimError> {
    run_until(scenario, |r| {
        on_record(r);
        true
    })
}

/// As [`run`], but `on_record` returns whether to go on: `false` ends the
/// run as [`Outcome::Interrupted`] after that record.
pub fn run_until(
    scenario: &Scenario,
    mut on_record: impl FnMut(&Record) -> bool,
) -> Result<Run, SimError> {
    let Setup {
        egg,
        model,
        mut servo,
        s_star,
        b_m_s_desired,
        b_m_o,
        estimate0,
        b_m_s_start,
    } = setup(scenario)?;
    let mut b_m_s = b_m_s_start;
    let mut meas = measurement(scenario)?;
    let dt = scenario.control.dt.0;
    let arrival = scenario.arrival();
    // Resolved once: the loop asks every step.
    let steps = scenario.steps();
    let contour = scenario.online() && scenario.residuals() == Residuals::Contour;
    let mut records = crate::trace::Trace::new(steps);
    let mut outcome = Outcome::IterationLimit;
    let mut frames = Vec::new();
    let clock = std::time::Instant::now();
    // Steps done and the clock when the first tenth ended and the last
    // began (known once the run ends; marks every tenth of the steps
    // until then).
    let tenth = steps / 10;
    let mut marks: Vec<(usize, std::time::Duration)> = Vec::with_capacity(12);
    for k in 0..steps {
        if tenth > 0 && k % tenth == 0 {
            marks.push((k, clock.elapsed()));
        }
        let s_m_b = b_m_s.inverse();
        let s_m_o = s_m_b * b_m_o;
        // The safe step: zero twist and a reason whenever the servo stops.
        let mut unmeasured = None;
        let measured = if contour {
            meas.contour_points(&egg, &s_m_o)
                .map(|p| (servo.command(None, Some(p), &s_m_b), None))
        } else {
            meas.measure(&egg, &s_m_o)
                .map(|s| (servo.command(Some(&s), None, &s_m_b), Some(s)))
        };
        let measured = match measured {
            // A frame without features (a30 ≈ 0 in it, or too few edges
            // found along the rays): the servo is told there is no
            // measurement, and holds or follows its path, as it would with
            // a real scanner's dropped frame.
            Err(SimError::Measurement(why)) => {
                unmeasured = Some(why);
                Ok((servo.command(None, None, &s_m_b), None))
            }
            other => other,
        };
        let (out, s) = match measured {
            Ok((cmd, _))
                if matches!(
                    cmd.stop,
                    Some(StopReason::Holding { .. } | StopReason::Coasting { .. })
                ) =>
            {
                // A failed step, not a stop: the probe holds (zero twist)
                // or follows the planned path; the log repeats the last
                // record's image values at this time.
                if let Some(prev) = records.tally.last {
                    let rec = prev.held(k, k as f64 * dt, cmd.twist, b_m_s, &b_m_s_desired);
                    if !on_record(&rec) {
                        records.push(rec);
                        outcome = Outcome::Interrupted;
                        break;
                    }
                    records.push(rec);
                }
                b_m_s *= se3_exp(&(cmd.twist * dt));
                continue;
            }
            Ok((cmd, s)) => match (cmd.output, cmd.stop) {
                (Some(o), None) => {
                    let s = match s {
                        Some(s) => s,
                        // The features the law used: the model's prediction.
                        None => section_coefficients(&model, &(s_m_b * o.b_m_o))
                            .ok()
                            .and_then(|c| features(&c).ok())
                            .unwrap_or(Features::repeat(f64::NAN)),
                    };
                    (o, s)
                }
                (_, stop) => {
                    let why = match (stop, unmeasured) {
                        (_, Some(m)) => format!("measurement failed: {m}"),
                        (stop, None) => stop.map_or("no output".to_string(), |r| r.to_string()),
                    };
                    outcome =
                        Outcome::Failed(format!("iteration {k}: servo stopped, zero twist: {why}"));
                    break;
                }
            },
            Err(e) => {
                outcome = Outcome::Failed(format!("iteration {k}: {e}"));
                break;
            }
        };
        let rec = Record::of_step(
            k,
            k as f64 * dt,
            &out,
            (s, s_star),
            b_m_s,
            (&b_m_s_desired, &b_m_o),
        );
        let (pt, pr) = (rec.pose_translation_error, rec.pose_rotation_error);
        if let (0, Measurement::Image(t)) = (k, &meas) {
            frames.push(t.snapshot(k));
        }
        let go_on = on_record(&rec);
        records.push(rec);
        if !go_on {
            outcome = Outcome::Interrupted;
            break;
        }
        let arrived = pt <= arrival.0 && pr <= arrival.1;
        if out.converged {
            outcome = if arrived {
                Outcome::Converged
            } else {
                Outcome::FalseConvergence
            };
            break;
        }
        if k + 1 == steps && arrived {
            outcome = Outcome::Settled;
        }
        b_m_s *= se3_exp(&(out.twist * dt));
    }
    if let (Measurement::Image(t), Some(last)) = (&meas, records.tally.last)
        && last.iteration > 0
    {
        frames.push(t.snapshot(last.iteration));
    }
    let (records, tally) = records.finish();
    let timing = timing_of(&marks, tally.iterations, clock.elapsed());
    Ok(Run {
        frames,
        scenario: scenario.clone(),
        records,
        tally,
        timing,
        outcome,
        b_m_s_desired,
        b_m_o_true: b_m_o,
        b_m_o_initial: estimate0,
    })
}

/// The mean step time of the first and the last tenth of `steps`, from
/// the clock read every tenth of the planned steps (`marks`) and at the
/// end.
fn timing_of(
    marks: &[(usize, std::time::Duration)],
    steps: usize,
    end: std::time::Duration,
) -> Timing {
    let (Some(&(_, t0)), Some(&(k1, t1))) = (marks.first(), marks.get(1)) else {
        return Timing::default();
    };
    // The last mark at least a tenth before the end.
    let Some(&(kl, tl)) = marks.iter().rev().find(|(k, _)| *k + k1 <= steps && *k > 0) else {
        return Timing::default();
    };
    let per = |d: std::time::Duration, n: usize| d.as_secs_f64() / n.max(1) as f64;
    Timing {
        first_tenth_s: per(t1 - t0, k1),
        last_tenth_s: per(end.saturating_sub(tl), steps - kl),
    }
}

/// Summary numbers of a run, in the paper's units where it has them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Scenario name.
    pub name: String,
    /// How it ended.
    pub outcome: Outcome,
    /// Control steps.
    pub iterations: usize,
    /// Final probe position error, cm.
    pub final_translation_error_cm: f64,
    /// Final probe orientation error, degrees.
    pub final_rotation_error_deg: f64,
    /// Largest translational velocity component over the run, cm/s.
    pub peak_linear_cm_s: f64,
    /// Largest rotational velocity component, rad/s.
    pub peak_angular_rad_s: f64,
    /// Path length of the probe origin over the straight distance to the goal.
    pub path_ratio: f64,
    /// Final estimate error of `bMo`: translation, cm.
    pub final_estimate_error_cm: f64,
    /// Final estimate error of `bMo`: rotation, rad.
    pub final_estimate_error_rad: f64,
}

impl Run {
    /// The summary of the run.
    pub fn summary(&self) -> Summary {
        let t = &self.tally;
        let last = t.last.as_ref();
        let (peak_lin, peak_ang, path) = (
            t.peak_linear_component,
            t.peak_angular_component,
            t.path_length,
        );
        let straight = t.first.as_ref().map_or(0.0, |r| {
            (r.b_m_s.translation.vector - self.b_m_s_desired.translation.vector).norm()
        });
        Summary {
            name: self.scenario.name.clone(),
            outcome: self.outcome.clone(),
            iterations: t.iterations,
            final_translation_error_cm: last.map_or(f64::NAN, |r| r.pose_translation_error * 100.0),
            final_rotation_error_deg: last.map_or(f64::NAN, |r| r.pose_rotation_error.to_degrees()),
            peak_linear_cm_s: peak_lin * 100.0,
            peak_angular_rad_s: peak_ang,
            path_ratio: if straight > 0.0 {
                path / straight
            } else {
                f64::NAN
            },
            final_estimate_error_cm: last
                .map_or(f64::NAN, |r| r.estimate_translation_error * 100.0),
            final_estimate_error_rad: last.map_or(f64::NAN, |r| r.estimate_rotation_error),
        }
    }

    /// The probe origin positions over the run (m, base frame).
    pub fn trajectory(&self) -> Vec<Vector3<f64>> {
        self.records
            .iter()
            .map(|r| r.b_m_s.translation.vector)
            .collect()
    }
}
