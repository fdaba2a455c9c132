//! The moments servo: the six moment features (`docs/moments.md`) driven to
//! their desired values by `v = −λ·L⁻¹·(s − s*)`, with the same velocity
//! limits, acceleration bound and watchdog as [`Servo`](crate::Servo).
//!
//! Six features for six degrees of freedom: the task function is
//! `e = s − s*` itself (no combination matrix), and `L` is the current
//! `L̂` (from the current contour and normals), the desired `L*`, or their
//! mean, as [`InteractionChoice`] says. No model of the object is used:
//! the caller supplies `s` and `L̂` each frame (from the contour and the
//! surface normals, exact or estimated) and `s*`, `L*` once.
//!
//! Two feature sets, one after the other when the servo is made with
//! [`MomentServo::with_weights`]: far from the goal the six invariants
//! (`x_g, y_g, α, √a, φ₁, φ₂`), whose basin is wide; once the error of
//! the [`WeightedMoments`] (all ten moments, weighted by how contour noise
//! reaches them) falls below [`MomentServoOptions::weighted_below`], those,
//! whose fixed point under noise is the generalised least-squares pose,
//! four times less spread than the invariants' (`docs/moments.md`).

use nalgebra::{Matrix6, Point2, Vector6};
use serde::{Deserialize, Serialize};
use sonoservo_interaction::moments::{MomentInteraction, WeightedMoments};

use crate::law::{AccelerationLimit, Gain, InteractionChoice, MAX_LAW_CONDITION, Saturation};
use crate::{ControlError, StopReason, Watchdog};

/// The moments servo's options. The default is safe: velocity limits of
/// 2 cm/s and 20°/s, the acceleration bound and the watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MomentServoOptions {
    /// Which interaction matrix the law inverts. Default `Mean`.
    pub interaction: InteractionChoice,
    /// The gain. Default constant 0.64 s⁻¹, as the egg servo.
    pub gain: Gain,
    /// Velocity limits. Default [`Saturation::PROBE_ON_TISSUE`].
    pub saturation: Saturation,
    /// The bound on the twist's change per period. Default
    /// [`AccelerationLimit::PROBE_ON_TISSUE`].
    pub acceleration: Option<AccelerationLimit>,
    /// The divergence watchdog.
    pub watchdog: Watchdog,
    /// The length unit (m) in which `‖e‖` is reported and tested (the
    /// features mix lengths and ratios). Default 0.01 (cm).
    pub feature_unit: f64,
    /// Levenberg–Marquardt damping of the law: the twist is
    /// `−λ·(MᵀM + μ²I)⁻¹·Mᵀ·e` with `μ = damping·min(1, ‖e‖)·‖M‖_F` (`M`
    /// row-scaled, `‖e‖` in the feature unit), so that it fades to the
    /// exact inverse at the goal. Far from it the exact inverse asks for
    /// huge twists along what only `φ₁` and `φ₂` see. 0: the exact
    /// inverse. Default 0.05: measured on 52 random lesions from starts
    /// within 2 cm / 20° (`docs/moments.md`), 50 arrive with 0.02 or 0.05,
    /// 46 with 0.1, 30 with none.
    pub damping: f64,
    /// For a servo made [`MomentServo::with_weights`]: the error of the
    /// weighted features (a Mahalanobis distance, in standard deviations
    /// of a one-frame estimate under a contour noise of one feature unit
    /// per point coordinate) below which the law leaves the invariants for
    /// them, until [`MomentServo::reset`]. 0: never; infinity: from the
    /// start. Default 1: measured on 52 random lesions
    /// (`docs/moments.md`).
    pub weighted_below: f64,
    /// The interaction matrix of the weighted phase (of the moments' `L_m`).
    /// Default `Mean`, as for the invariants (the desired one alone measured
    /// the same on the study's lesions, `docs/moments.md`).
    pub weighted_interaction: InteractionChoice,
    /// Frames in a row after which a weighted residual that the law
    /// cannot move (`‖Qᵀr‖ < 0.1·‖r‖`: the part of `r` in the matrix's
    /// column space) sends the law back to the invariants, until
    /// [`MomentServo::reset`]: a false equilibrium of an interaction
    /// matrix that does not hold (a coarse contour of a sharp section).
    /// At the goal, contour noise leaves `‖Qᵀr‖ ≈ 0.77·‖r‖` (six of ten
    /// directions) and an exact contour `r` in the column space. 0: never.
    /// Default 25 (1 s at 25 Hz; `docs/moments.md`).
    pub stall_frames: usize,
}

impl Default for MomentServoOptions {
    fn default() -> Self {
        Self {
            interaction: InteractionChoice::Mean,
            gain: Gain::Constant { lambda: 0.64 },
            saturation: Saturation::PROBE_ON_TISSUE,
            acceleration: Some(AccelerationLimit::PROBE_ON_TISSUE),
            watchdog: Watchdog::default(),
            feature_unit: 0.01,
            damping: 0.05,
            weighted_below: 1.0,
            weighted_interaction: InteractionChoice::Mean,
            stall_frames: 25,
        }
    }
}

impl MomentServoOptions {
    /// Rejects out-of-range options.
    pub fn validate(&self) -> Result<(), ControlError> {
        self.gain.validate()?;
        self.saturation.validate()?;
        if let Some(a) = &self.acceleration {
            a.validate()?;
        }
        if !(self.feature_unit > 0.0 && self.feature_unit.is_finite()) {
            return Err(ControlError::InvalidOption {
                name: "feature_unit",
                value: self.feature_unit,
                reason: "must be positive and finite",
            });
        }
        if !(self.damping >= 0.0 && self.damping.is_finite()) {
            return Err(ControlError::InvalidOption {
                name: "damping",
                value: self.damping,
                reason: "must be non-negative and finite",
            });
        }
        if !(self.weighted_below >= 0.0) {
            return Err(ControlError::InvalidOption {
                name: "weighted_below",
                value: self.weighted_below,
                reason: "must be non-negative",
            });
        }
        if !(self.watchdog.max_overshoot > 1.0) {
            return Err(ControlError::InvalidOption {
                name: "watchdog.max_overshoot",
                value: self.watchdog.max_overshoot,
                reason: "must exceed 1",
            });
        }
        Ok(())
    }
}

/// One command of the moments servo.
#[derive(Debug, Clone, PartialEq)]
pub struct MomentCommand {
    /// The twist to send (probe frame, m/s and rad/s); zero on a stop.
    pub twist: Vector6<f64>,
    /// `e = s − s*` of the step, when it ran (lengths in m); on the
    /// weighted moments, `Qᵀr`, the part of the residual the law acts on.
    pub e: Option<Vector6<f64>>,
    /// `‖e‖` with lengths in [`MomentServoOptions::feature_unit`]; on the
    /// weighted moments, `‖r‖`.
    pub e_norm: Option<f64>,
    /// Why the twist is not the law's (as for [`Servo`](crate::Servo)).
    pub stop: Option<StopReason>,
    /// Whether `e` is the weighted features' (else the invariants').
    pub weighted: bool,
}

/// The moments servo's state between steps. Allocates nothing.
#[derive(Debug, Clone)]
pub struct MomentServo {
    s_star: Vector6<f64>,
    l_star: Matrix6<f64>,
    weights: Option<Weighted>,
    phase: WeightedPhase,
    /// The least `‖r‖` since the switch to the weighted moments.
    r_min: f64,
    /// Weighted frames in a row whose residual the law could not move.
    stalled: usize,
    opts: MomentServoOptions,
    last_twist: Vector6<f64>,
    last_e: Option<f64>,
    growth: usize,
    held: usize,
    stopped: bool,
}

impl MomentServo {
    /// A servo to the desired features `s*` whose interaction matrix there
    /// is `L*` (used by the `Desired` and `Mean` choices).
    pub fn new(
        s_star: Vector6<f64>,
        l_star: Matrix6<f64>,
        opts: MomentServoOptions,
    ) -> Result<Self, ControlError> {
        opts.validate()?;
        if !s_star.iter().chain(l_star.iter()).all(|v| v.is_finite()) {
            return Err(ControlError::NonFinite {
                what: "desired moment features or their interaction matrix",
            });
        }
        Ok(Self {
            s_star,
            l_star,
            weights: None,
            phase: WeightedPhase::Invariants,
            r_min: f64::INFINITY,
            stalled: 0,
            opts,
            last_twist: Vector6::zeros(),
            last_e: None,
            growth: 0,
            held: 0,
            stopped: false,
        })
    }

    /// A servo to the desired view `desired` (its moments, invariants and
    /// both interaction matrices), whose contour there is `contour`: the
    /// invariants' law, then the weighted features' (module doc), driven
    /// by [`Self::command_moments`]. `desired.moments` may be averaged over
    /// frames; `contour` sets the weights only.
    pub fn with_weights(
        desired: &MomentInteraction,
        contour: &[Point2<f64>],
        opts: MomentServoOptions,
    ) -> Result<Self, ControlError> {
        Self::with_weights_of_loops(desired, contour, &[contour.len()], opts)
    }

    /// As [`Self::with_weights`] for a contour of several loops, one after
    /// the other in `contour`, each ending (exclusive) at its entry of
    /// `loop_ends` ([`WeightedMoments::of_loops`]).
    pub fn with_weights_of_loops(
        desired: &MomentInteraction,
        contour: &[Point2<f64>],
        loop_ends: &[usize],
        opts: MomentServoOptions,
    ) -> Result<Self, ControlError> {
        let mut servo = Self::new(desired.features, desired.matrix, opts)?;
        let map = WeightedMoments::of_loops(
            contour,
            loop_ends,
            &desired.moments,
            &desired.moment_matrix,
            opts.feature_unit,
        )?;
        servo.weights = Some(Weighted {
            map,
            lm_star: desired.moment_matrix,
        });
        Ok(servo)
    }

    /// Which features the law runs on.
    pub fn phase(&self) -> WeightedPhase {
        self.phase
    }

    /// The options.
    pub fn options(&self) -> &MomentServoOptions {
        &self.opts
    }

    /// Whether the servo has stopped (until [`Self::reset`]).
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// Re-arms the servo after a stop; the next twist starts from rest.
    pub fn reset(&mut self) {
        self.stopped = false;
        self.phase = WeightedPhase::Invariants;
        self.r_min = f64::INFINITY;
        self.stalled = 0;
        self.held = 0;
        self.last_twist = Vector6::zeros();
        self.last_e = None;
        self.growth = 0;
    }

    /// The twist for the next period from the measured features `s` and
    /// `L̂` (None: the frame gave no section), behind the watchdog: a
    /// failed step holds still for up to `hold_frames` frames, then stops;
    /// a diverging `‖e‖` or a law far outside the limits stops.
    pub fn command(&mut self, measured: Option<(&Vector6<f64>, &Matrix6<f64>)>) -> MomentCommand {
        self.step(measured, None)
    }

    /// The twist for the next period from the measured section (its
    /// moments, invariants and both interaction matrices; None: no
    /// section), as [`Self::command`] does, on the invariants or, for a
    /// servo made [`Self::with_weights`] and near enough the goal, on the
    /// weighted features.
    pub fn command_moments(&mut self, measured: Option<&MomentInteraction>) -> MomentCommand {
        let (Some(w), Some(i)) = (self.weights, measured) else {
            return self.command(measured.map(|i| (&i.features, &i.matrix)));
        };
        let r = w.map.residual(&i.moments);
        let norm = r.norm();
        let below = self.opts.weighted_below;
        let next = match self.phase {
            WeightedPhase::Invariants if norm < below => WeightedPhase::Weighted,
            // Climbing back: the weighted law is not converging here (a
            // model error the noise model does not know, such as a coarse
            // quadrature of a sharp contour); the invariants take over.
            WeightedPhase::Weighted if norm > (2.0 * self.r_min).max(below / 2.0) => {
                WeightedPhase::Abandoned
            }
            phase => phase,
        };
        if next != self.phase {
            // A new task function: its norm is not comparable with the
            // last one's.
            self.phase = next;
            self.last_e = None;
            self.growth = 0;
        }
        if self.phase != WeightedPhase::Weighted {
            return self.step(Some((&i.features, &i.matrix)), None);
        }
        self.r_min = self.r_min.min(norm);
        // ‖r − L·x‖² = ‖Qᵀr − U·x‖² + const (L = Q·U, thin QR): the
        // square law on (Qᵀr, U) is the least-squares one on all ten.
        let lm = match self.opts.weighted_interaction {
            InteractionChoice::Current => i.moment_matrix,
            InteractionChoice::Desired => w.lm_star,
            InteractionChoice::Mean => (i.moment_matrix + w.lm_star) * 0.5,
        };
        let qr = w.map.whiten(&lm).qr();
        // Thin QR of a 10 × 6: R is 6 × 6 and Qᵀr has six rows.
        let (u, qt_r): (Matrix6<f64>, Vector6<f64>) = (qr.r(), qr.q().transpose() * r);
        self.stalled = if qt_r.norm() < MIN_EXPLAINED * norm {
            self.stalled + 1
        } else {
            0
        };
        if self.opts.stall_frames > 0 && self.stalled >= self.opts.stall_frames {
            self.phase = WeightedPhase::Abandoned;
            self.last_e = None;
            self.growth = 0;
            return self.step(Some((&i.features, &i.matrix)), None);
        }
        // The whole residual's norm is what the law decreases, and what is
        // zero only at the goal.
        self.step(Some((&qt_r, &u)), Some(norm))
    }

    /// One step of the law on the invariants (`residual` None) or on the
    /// weighted moments' `(Qᵀr, U)` with `‖r‖`, behind the watchdog.
    fn step(
        &mut self,
        measured: Option<(&Vector6<f64>, &Matrix6<f64>)>,
        residual: Option<f64>,
    ) -> MomentCommand {
        let weighted = residual.is_some();
        let stop = |servo: &mut Self, reason| {
            servo.last_twist = Vector6::zeros();
            MomentCommand {
                twist: Vector6::zeros(),
                e: None,
                e_norm: None,
                stop: Some(reason),
                weighted: false,
            }
        };
        if self.stopped {
            return stop(self, StopReason::Stopped);
        }
        let result = match measured {
            Some((s, l)) => self.law(s, l, weighted),
            None => Err(ControlError::NoMeasurement),
        };
        let (e, unlimited) = match result {
            Ok(r) => r,
            Err(error) if self.held < self.opts.watchdog.hold_frames => {
                self.held += 1;
                let frames = self.held;
                self.last_e = None;
                self.growth = 0;
                return stop(self, StopReason::Holding { error, frames });
            }
            Err(error) => {
                self.stopped = true;
                return stop(self, StopReason::Error(error));
            }
        };
        self.held = 0;
        let e_norm = residual.unwrap_or_else(|| self.scaled(&e, false).norm());
        self.growth = match self.last_e {
            Some(prev) if e_norm > prev => self.growth + 1,
            _ => 0,
        };
        self.last_e = Some(e_norm);
        let w = self.opts.watchdog;
        if w.growth_steps > 0 && self.growth >= w.growth_steps {
            self.stopped = true;
            return stop(self, StopReason::Diverging { steps: self.growth });
        }
        let (twist, saturation) = self.opts.saturation.apply(&unlimited);
        if 1.0 / saturation > w.max_overshoot {
            self.stopped = true;
            return stop(
                self,
                StopReason::VelocityPeak {
                    factor: 1.0 / saturation,
                },
            );
        }
        let (twist, _) = match &self.opts.acceleration {
            Some(a) => a.apply(&self.last_twist, &twist),
            None => (twist, 1.0),
        };
        self.last_twist = twist;
        MomentCommand {
            twist,
            e: Some(e),
            e_norm: Some(e_norm),
            stop: None,
            weighted,
        }
    }

    /// `e` with the length features (x_g, y_g, √a) in the feature unit
    /// (the weighted features are in it already).
    fn scaled(&self, e: &Vector6<f64>, weighted: bool) -> Vector6<f64> {
        let mut e = *e;
        if weighted {
            return e;
        }
        for k in [0, 1, 3] {
            e[k] /= self.opts.feature_unit;
        }
        e
    }

    /// `e = s − s*` and the unlimited twist `−λ·L⁻¹·e`, on the invariants
    /// or the weighted features.
    fn law(
        &self,
        s: &Vector6<f64>,
        l_current: &Matrix6<f64>,
        weighted: bool,
    ) -> Result<(Vector6<f64>, Vector6<f64>), ControlError> {
        if !s.iter().chain(l_current.iter()).all(|v| v.is_finite()) {
            return Err(ControlError::NonFinite {
                what: "measured moment features or their interaction matrix",
            });
        }
        // The weighted step comes as (Qᵀr, U), already the law's pair.
        let (e, m) = if weighted {
            (*s, *l_current)
        } else {
            let mut e = s - self.s_star;
            // α is an orientation modulo π: take the nearer turn.
            let pi = std::f64::consts::PI;
            e[2] -= pi * (e[2] / pi).round();
            let m = match self.opts.interaction {
                InteractionChoice::Current => *l_current,
                InteractionChoice::Desired => self.l_star,
                InteractionChoice::Mean => (l_current + self.l_star) * 0.5,
            };
            (e, m)
        };
        // Columns per feature unit of motion, and each row scaled to unit
        // norm: the solution is the same (v = −λ·M⁻¹·e for any row
        // scaling of M and e alike), but the condition number then
        // measures how near M is to singular, not how small a feature's
        // values happen to be (φ₂ is often 1e-6).
        let u = self.opts.feature_unit;
        let scale_col = |c: usize| if c < 3 { u } else { 1.0 };
        let mut ms = Matrix6::from_fn(|r, c| m[(r, c)] * scale_col(c));
        let mut er = e;
        for r in 0..6 {
            let n = ms.row(r).norm();
            if !(n > 0.0) {
                return Err(ControlError::SingularLaw {
                    condition: f64::INFINITY,
                });
            }
            ms.row_mut(r).unscale_mut(n);
            er[r] /= n;
        }
        let lu = ms.lu();
        let es = self.scaled(&e, weighted);
        let (Some(x), Some(inv)) = (lu.solve(&er), lu.try_inverse()) else {
            return Err(ControlError::SingularLaw {
                condition: f64::INFINITY,
            });
        };
        let condition = ms.norm() * inv.norm();
        if !(condition <= MAX_LAW_CONDITION) || x.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::SingularLaw { condition });
        }
        let x = if self.opts.damping > 0.0 {
            // Damped least squares: (MᵀM + μ²·σ²I)⁻¹·Mᵀ·e, σ the largest
            // singular value bound ‖M‖_F.
            let mu2 = (self.opts.damping * es.norm().min(1.0) * ms.norm()).powi(2);
            let a = ms.transpose() * ms + Matrix6::identity() * mu2;
            a.cholesky().map_or(x, |c| c.solve(&(ms.transpose() * er)))
        } else {
            x
        };
        let lambda = self.opts.gain.value(es.norm());
        let v = Vector6::from_fn(|c, _| -lambda * x[c] * scale_col(c));
        Ok((e, v))
    }
}

/// The least part of the weighted residual, `‖Qᵀr‖/‖r‖`, that the law
/// must be able to move for [`MomentServoOptions::stall_frames`].
const MIN_EXPLAINED: f64 = 0.1;

/// Which features a [`MomentServo`] runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WeightedPhase {
    /// The six invariants (always, for a servo made with [`MomentServo::new`]).
    Invariants,
    /// The weighted moments.
    Weighted,
    /// The invariants again, the weighted residual having grown back
    /// (to twice its least value and above half the switch threshold) or
    /// stalled ([`MomentServoOptions::stall_frames`]); until
    /// [`MomentServo::reset`].
    Abandoned,
}

/// The weighted residual and the desired `L_m*`.
#[derive(Debug, Clone, Copy)]
struct Weighted {
    map: WeightedMoments,
    lm_star: sonoservo_interaction::moments::MomentInteractionMatrix,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo(choice: InteractionChoice) -> MomentServo {
        servo_damped(choice, 0.0)
    }

    fn servo_damped(choice: InteractionChoice, damping: f64) -> MomentServo {
        let l = Matrix6::from_fn(|r, c| if r == c { 1.0 + r as f64 } else { 0.1 });
        let opts = MomentServoOptions {
            interaction: choice,
            acceleration: None,
            saturation: Saturation::UNLIMITED,
            damping,
            ..MomentServoOptions::default()
        };
        MomentServo::new(Vector6::zeros(), l, opts).unwrap()
    }

    #[test]
    fn damping_shortens_far_twists_and_fades_at_the_goal() {
        let l = Matrix6::from_fn(|r, c| if r == c { 1.0 + r as f64 } else { 0.1 });
        let twist = |damping, x: Vector6<f64>| {
            let mut s = servo_damped(InteractionChoice::Desired, damping);
            s.command(Some((&(l * x), &l))).twist
        };
        let far = Vector6::new(0.01, -0.01, 0.01, 0.1, 0.0, 0.0);
        // The translations are what this plant sees weakly (its first
        // three columns are per centimetre, a hundredth of the others).
        let (a, b) = (twist(0.05, far), twist(0.0, far));
        let lin = |v: Vector6<f64>| v.fixed_rows::<3>(0).norm();
        assert!(lin(a) < 0.9 * lin(b), "{a} vs {b}");
        let near = far * 1e-6;
        let (d, u) = (twist(0.05, near), twist(0.0, near));
        assert!((d - u).norm() < 1e-6 * u.norm(), "{d} vs {u}");
    }

    #[test]
    fn a_linear_plant_converges_within_the_limits() {
        // s = L·x for a fixed L: the law drives x (the pose) to 0.
        let l = Matrix6::from_fn(|r, c| if r == c { 1.0 + r as f64 } else { 0.1 });
        let mut s = servo(InteractionChoice::Mean);
        s.opts.saturation = Saturation::PROBE_ON_TISSUE;
        let mut x = Vector6::new(0.01, -0.005, 0.004, 0.1, -0.2, 0.05);
        for _ in 0..600 {
            let cmd = s.command(Some((&(l * x), &l)));
            assert!(cmd.stop.is_none());
            let lim = Saturation::PROBE_ON_TISSUE;
            assert!(lim.admits(&cmd.twist, 1e-12));
            // ds/dt = L·v, so x moves by v·dt.
            x += cmd.twist * 0.04;
        }
        assert!(x.norm() < 1e-6, "{x}");
    }

    #[test]
    fn failures_hold_then_stop_and_bad_inputs_are_refused() {
        let mut s = servo(InteractionChoice::Current);
        let singular = Matrix6::zeros();
        let hold = Watchdog::default().hold_frames;
        for k in 1..=hold {
            let cmd = s.command(Some((&Vector6::repeat(0.1), &singular)));
            assert_eq!(cmd.twist, Vector6::zeros());
            assert!(matches!(cmd.stop, Some(StopReason::Holding { frames, .. }) if frames == k));
        }
        let cmd = s.command(None);
        assert!(matches!(
            cmd.stop,
            Some(StopReason::Error(ControlError::NoMeasurement))
        ));
        assert!(s.is_stopped());
        s.reset();
        let nan = Vector6::repeat(f64::NAN);
        assert!(matches!(
            s.command(Some((&nan, &Matrix6::identity()))).stop,
            Some(StopReason::Holding { .. })
        ));
        assert!(MomentServo::new(nan, Matrix6::identity(), MomentServoOptions::default()).is_err());
        let bad = MomentServoOptions {
            feature_unit: 0.0,
            ..MomentServoOptions::default()
        };
        assert!(MomentServo::new(Vector6::zeros(), Matrix6::identity(), bad).is_err());
    }

    #[test]
    fn the_orientation_error_takes_the_nearer_turn() {
        let mut s = servo(InteractionChoice::Desired);
        let mut sm = Vector6::zeros();
        sm[2] = std::f64::consts::PI - 0.01;
        let cmd = s.command(Some((&sm, &Matrix6::identity())));
        assert!((cmd.e.unwrap()[2] + 0.01).abs() < 1e-12);
    }

    /// The exact section of a lumpy lesion at `sMo`: what the servo
    /// measures, and its contour.
    fn section(s_m_o: &nalgebra::Isometry3<f64>) -> Option<(MomentInteraction, Vec<Point2<f64>>)> {
        use sonoservo_features::moments::Moments;
        use sonoservo_geometry::shape::{HARMONIC_TERMS, Harmonic, section_samples};
        let k: [f64; HARMONIC_TERMS] = std::array::from_fn(|i| 0.06 * (1.3 * i as f64).sin());
        let lesion = Harmonic::new(0.011, k).ok()?;
        let cut = section_samples(&lesion, s_m_o, 60).ok()?;
        let m = Moments::of_samples(&cut.samples).ok()?;
        let i = MomentInteraction::new(&m, &cut.samples).ok()?;
        Some((i, cut.samples.iter().map(|s| s.point).collect()))
    }

    #[test]
    fn the_weighted_law_takes_over_near_the_goal_and_gives_way_if_it_climbs() {
        use nalgebra::{Isometry3, Vector3};
        use sonoservo_geometry::pose::se3_exp;
        let view = Isometry3::new(
            Vector3::new(0.001, -0.002, 0.003),
            Vector3::new(0.4, -0.3, 0.6),
        );
        let (desired, contour) = section(&view).unwrap();
        let opts = MomentServoOptions::default();
        let mut servo = MomentServo::with_weights(&desired, &contour, opts).unwrap();
        // From 3 mm and 3° away: the invariants first, then the weighted
        // moments, to the goal (bMo = I, so sMo = bMs⁻¹).
        let start = Vector6::new(0.002, -0.001, 0.002, 0.03, -0.03, 0.02);
        let mut b_m_s = view.inverse() * se3_exp(&start);
        let mut phases = Vec::new();
        for _ in 0..500 {
            let i = section(&b_m_s.inverse()).map(|(i, _)| i);
            let cmd = servo.command_moments(i.as_ref());
            assert!(cmd.stop.is_none(), "{:?}", cmd.stop);
            assert!(Saturation::PROBE_ON_TISSUE.admits(&cmd.twist, 1e-12));
            phases.push(servo.phase());
            b_m_s *= se3_exp(&(cmd.twist * 0.04));
        }
        assert_eq!(phases[0], WeightedPhase::Invariants);
        assert_eq!(servo.phase(), WeightedPhase::Weighted);
        let err = view * b_m_s;
        assert!(err.translation.vector.norm() < 1e-6, "{err}");
        assert!(err.rotation.angle() < 1e-5, "{err}");
        // A residual that climbs back hands the law to the invariants,
        // until a reset.
        let far = section(&(view * se3_exp(&Vector6::new(0.004, 0.0, 0.0, 0.0, 0.0, 0.1))))
            .unwrap()
            .0;
        let cmd = servo.command_moments(Some(&far));
        assert!(!cmd.weighted);
        assert_eq!(servo.phase(), WeightedPhase::Abandoned);
        servo.command_moments(Some(&desired));
        assert_eq!(servo.phase(), WeightedPhase::Abandoned);
        servo.reset();
        servo.command_moments(Some(&desired));
        assert_eq!(servo.phase(), WeightedPhase::Weighted);
        // Never, or from the start.
        for (below, phase) in [
            (0.0, WeightedPhase::Invariants),
            (f64::INFINITY, WeightedPhase::Weighted),
        ] {
            let o = MomentServoOptions {
                weighted_below: below,
                ..opts
            };
            let mut s = MomentServo::with_weights(&desired, &contour, o).unwrap();
            s.command_moments(Some(&far));
            assert_eq!(s.phase(), phase);
        }
        let bad = MomentServoOptions {
            weighted_below: f64::NAN,
            ..opts
        };
        assert!(MomentServo::with_weights(&desired, &contour, bad).is_err());
    }
}
