//! The moments servo's loop on exact sections of objects that are not
//! eggs, shared by its tests (`tests/it/moments_servo.rs`) and its study
//! (`cargo run --release -p sonoservo-tests --example moments_study`):
//! random objects, views and starts, exact or estimated normals.

use crate::Rng;
use crate::shapes::{random_cutting_pose, random_harmonic, random_superellipsoid};
use nalgebra::{Isometry3, Vector6};
use sonoservo_control::InteractionChoice;
use sonoservo_control::moments::{MomentServo, MomentServoOptions};
use sonoservo_estimation::normals::{NormalEstimator, NormalOptions};
use sonoservo_features::moments::Moments;
use sonoservo_geometry::pose::{rotation_from_theta_u, se3_exp};
use sonoservo_geometry::shape::{Mesh, Shape};
use sonoservo_interaction::moments::MomentInteraction;
use sonoservo_sim::bmode::Scatterers;
use sonoservo_sim::moments::{
    Body, Contour, measure_exact, moment_servo, ray_contour, section_exact,
};

pub const RAYS: usize = 60;
pub const PERIOD: f64 = 0.04;

/// Features and `L_s` of the exact section at `sMo`, if the plane cuts.
pub fn measure(
    body: &Body,
    s_m_o: &Isometry3<f64>,
) -> Option<(Vector6<f64>, nalgebra::Matrix6<f64>)> {
    measure_exact(body, s_m_o, RAYS)
}

/// The kinds of object the study draws.
#[derive(Debug, Clone, Copy)]
pub enum Kind {
    Harmonic,
    Superellipsoid,
    Mesh,
}

/// A random object of `kind` and a view cutting it well (the mesh: the
/// committed lesion, cut through a point within 4 mm of its centre).
pub fn draw(rng: &mut Rng, kind: Kind) -> Option<(Body, Isometry3<f64>)> {
    match kind {
        Kind::Harmonic | Kind::Superellipsoid => {
            let shape = match kind {
                Kind::Harmonic => random_harmonic(rng),
                _ => random_superellipsoid(rng),
            };
            let view = random_cutting_pose(rng, &shape, RAYS)?;
            Some((Body::Shape(shape), view))
        }
        Kind::Mesh => {
            let mesh = Mesh::from_obj(sonoservo_sim::moments::BUILTIN_LESION).ok()?;
            let view = (0..1000).find_map(|_| {
                let axis = rng.unit_vector();
                let r = nalgebra::UnitQuaternion::from_scaled_axis(
                    axis * rng.range(0.0, std::f64::consts::PI),
                );
                let o = rng.in_ball(0.004);
                let t =
                    nalgebra::Vector3::new(rng.range(-0.01, 0.01), rng.range(-0.05, -0.03), 0.0)
                        - r * o;
                let m = Isometry3::from_parts(t.into(), r);
                mesh.section(&m).is_ok().then_some(m)
            })?;
            Some((Body::Mesh(mesh), view))
        }
    }
}

/// How a run ended: the probe's final error to the desired pose (m, rad)
/// and whether the servo stopped.
pub struct End {
    pub translation: f64,
    pub rotation: f64,
    pub stopped: bool,
    /// The last stop's reason, if any.
    pub reason: Option<String>,
    /// The last `‖e‖` (lengths in cm).
    pub e_norm: f64,
    /// Whether the law ended on the weighted moments.
    pub weighted: bool,
}

/// The object at the base's origin (`bMo = I`); the probe starts at
/// `bMs* · D⁻¹` (`D`: the desired pose in the start's frame) and runs
/// `steps` periods with exact normals.
pub fn run(
    shape: &Body,
    s_star_m_o: &Isometry3<f64>,
    d: &Isometry3<f64>,
    opts: MomentServoOptions,
    steps: usize,
) -> Option<End> {
    let exact = Noisy {
        noise: 0.0,
        desired_frames: 1,
    };
    run_noisy(shape, s_star_m_o, d, opts, exact, steps)
}

/// Contour noise on the exact sections: each point moved within ±`noise`
/// (m) per coordinate, `m*` the mean of `desired_frames` frames of the
/// desired view.
#[derive(Debug, Clone, Copy)]
pub struct Noisy {
    pub noise: f64,
    pub desired_frames: usize,
}

/// The section with exact normals, its moments from the contour's
/// polygon moved by `noise` (or the exact moments, without noise), and
/// the contour.
fn measure_noisy(
    body: &Body,
    s_m_o: &Isometry3<f64>,
    noise: &mut Noise,
) -> Option<(MomentInteraction, Contour)> {
    let (exact, contour) = section_exact(body, s_m_o, RAYS)?;
    if noise.half == 0.0 {
        return Some((exact, contour));
    }
    let points: Vec<_> = contour.points.iter().map(|p| p + noise.draw()).collect();
    let m = Moments::of_polygons(&points, &contour.loop_ends).ok()?;
    let i = MomentInteraction::with_moment_matrix(&m, &exact.moment_matrix).ok()?;
    Some((
        i,
        Contour {
            points,
            loop_ends: contour.loop_ends,
        },
    ))
}

/// As [`run`], with contour noise.
pub fn run_noisy(
    shape: &Body,
    s_star_m_o: &Isometry3<f64>,
    d: &Isometry3<f64>,
    opts: MomentServoOptions,
    how: Noisy,
    steps: usize,
) -> Option<End> {
    let mut noise = Noise {
        half: how.noise,
        rng: Rng::new(99),
    };
    let (at_desired, contour) = measure_noisy(shape, s_star_m_o, &mut noise)?;
    let frames = how.desired_frames.max(1);
    let mut m_star = at_desired.moments.0;
    for _ in 1..frames {
        let (i, _) = measure_noisy(shape, s_star_m_o, &mut noise)?;
        for (a, v) in m_star.iter_mut().zip(i.moments.0) {
            *a += v;
        }
    }
    let m_star = Moments(m_star.map(|v| v / frames as f64));
    let desired = MomentInteraction::with_moment_matrix(&m_star, &at_desired.moment_matrix).ok()?;
    let mut servo = moment_servo(&desired, &contour, opts).ok()?;
    let measure =
        |b_m_s: &Isometry3<f64>| measure_noisy(shape, &b_m_s.inverse(), &mut noise).map(|(i, _)| i);
    Some(close_loop(
        &mut servo,
        &s_star_m_o.inverse(),
        d,
        steps,
        0,
        measure,
    ))
}

/// The servo's loop from the start `bMs* · D⁻¹`: each of `steps` periods
/// measures at the probe's pose `bMs` and moves the probe by the servo's
/// twist, or by [`sweep_twist`] in the first `sweep` periods.
pub fn close_loop(
    servo: &mut MomentServo,
    b_m_s_star: &Isometry3<f64>,
    d: &Isometry3<f64>,
    steps: usize,
    sweep: usize,
    mut measure: impl FnMut(&Isometry3<f64>) -> Option<MomentInteraction>,
) -> End {
    let mut b_m_s = b_m_s_star * d.inverse();
    let (mut reason, mut e_norm) = (None, f64::NAN);
    for step in 0..steps {
        let measured = measure(&b_m_s);
        let twist = if step < sweep {
            sweep_twist(step)
        } else {
            let cmd = servo.command_moments(measured.as_ref());
            if let Some(r) = &cmd.stop {
                reason = Some(r.to_string());
            }
            if let Some(e) = cmd.e_norm {
                e_norm = e;
            }
            if servo.is_stopped() {
                break;
            }
            cmd.twist
        };
        b_m_s *= se3_exp(&(twist * PERIOD));
    }
    let err = b_m_s_star.inverse() * b_m_s;
    End {
        translation: err.translation.vector.norm(),
        rotation: err.rotation.angle(),
        stopped: servo.is_stopped(),
        reason,
        e_norm,
        weighted: servo.phase() == sonoservo_control::moments::WeightedPhase::Weighted,
    }
}

/// Features and `L̂` as the model-free servo sees them (the estimator's
/// `moment_interaction` on the traced contour plus `noise`); None while
/// some ray has no normal.
pub fn measure_model_free(
    body: &Body,
    b_m_s: &Isometry3<f64>,
    est: &mut NormalEstimator,
    noise: &mut Noise,
) -> Option<(MomentInteraction, Vec<nalgebra::Point2<f64>>)> {
    let contour = ray_contour(body, &b_m_s.inverse(), RAYS)?;
    let points: Vec<_> = contour.iter().map(|p| p + noise.draw()).collect();
    let i = est.moment_interaction(b_m_s, &points).ok()??;
    Some((i, points))
}

/// Uniform noise on each contour point, each coordinate within ±`half`
/// (m), from a seeded generator.
pub struct Noise {
    pub half: f64,
    pub rng: Rng,
}

impl Noise {
    pub fn draw(&mut self) -> nalgebra::Vector2<f64> {
        if self.half == 0.0 {
            return nalgebra::Vector2::zeros();
        }
        nalgebra::Vector2::new(
            self.rng.range(-self.half, self.half),
            self.rng.range(-self.half, self.half),
        )
    }
}

/// How a model-free run measures: the law's choice, the contour noise
/// (m, each coordinate within ±), and the normal estimator's options.
#[derive(Debug, Clone, Copy)]
pub struct ModelFree {
    /// Frames of the desired view averaged into `s*` (1: one frame).
    pub desired_frames: usize,
    /// Sweeps through the desired view whose estimates of `L*` are
    /// averaged (1: one).
    pub desired_sweeps: usize,
    pub choice: InteractionChoice,
    pub noise: f64,
    pub normals: NormalOptions,
    /// The servo's other options.
    pub servo: MomentServoOptions,
    /// The recording of the desired view: its sweep `slowdown` times
    /// slower (as long, `slowdown` times the frames), its normals
    /// estimated with `normals` (a recording need not run in real time).
    pub desired_sweep: DesiredSweep,
}

/// How the desired view's sweep is recorded.
#[derive(Debug, Clone, Copy)]
pub struct DesiredSweep {
    pub slowdown: usize,
    pub normals: NormalOptions,
}

pub fn model_free(choice: InteractionChoice, noise: f64, normals: NormalOptions) -> ModelFree {
    ModelFree {
        desired_frames: 1,
        desired_sweeps: 1,
        choice,
        noise,
        normals,
        servo: MomentServoOptions::default(),
        desired_sweep: DesiredSweep {
            slowdown: 1,
            normals,
        },
    }
}

/// The out-of-plane sweep the model-free runs make: 1.5 mm along the
/// probe's z and back, 30 frames at 2.5 mm/s.
pub fn sweep_twist(step: usize) -> Vector6<f64> {
    let vz = if step < 15 { 0.0025 } else { -0.0025 };
    Vector6::new(0.0, 0.0, vz, 0.0, 0.0, 0.0)
}

/// The model-free run. The desired view is recorded with the sweep through
/// it, `desired_sweeps` times (`s*` from its contour, `L*` the mean of the
/// estimates the sweeps give);
/// from the start the probe first makes the same sweep so that the
/// estimator sees the surface, then the servo runs with `L̂` from the
/// estimated normals.
pub fn run_model_free(
    body: &Body,
    s_star_m_o: &Isometry3<f64>,
    d: &Isometry3<f64>,
    how: ModelFree,
    steps: usize,
) -> Option<End> {
    let mut noise = Noise {
        half: how.noise,
        rng: Rng::new(99),
    };
    let b_m_s_star = s_star_m_o.inverse();
    let mut est = NormalEstimator::new(RAYS, how.desired_sweep.normals).ok()?;
    let slow = how.desired_sweep.slowdown.max(1);
    let mut at = b_m_s_star;
    // L*: the mean of the estimates at the desired view after each sweep.
    let mut lm_acc = sonoservo_interaction::moments::MomentInteractionMatrix::zeros();
    let mut got = 0;
    let mut last = None;
    for _ in 0..how.desired_sweeps.max(1) {
        for step in 0..30 * slow {
            measure_model_free(body, &at, &mut est, &mut noise);
            at *= se3_exp(&(sweep_twist(step / slow) * (PERIOD / slow as f64)));
        }
        if let Some((i, c)) = measure_model_free(body, &b_m_s_star, &mut est, &mut noise) {
            lm_acc += i.moment_matrix;
            got += 1;
            last = Some((i, c));
        }
    }
    let (mut at_desired, contour) = last?;
    at_desired.moment_matrix = lm_acc / got as f64;
    // m*: the mean over `desired_frames` frames of the desired view.
    let traced = ray_contour(body, s_star_m_o, RAYS)?;
    let mut m_star = [0.0; sonoservo_features::moments::N_MOMENTS];
    let frames = how.desired_frames.max(1);
    for _ in 0..frames {
        let points: Vec<_> = traced.iter().map(|p| p + noise.draw()).collect();
        let m = Moments::of_polygon(&points).ok()?;
        for (a, v) in m_star.iter_mut().zip(m.0) {
            *a += v / frames as f64;
        }
    }
    let desired =
        MomentInteraction::with_moment_matrix(&Moments(m_star), &at_desired.moment_matrix).ok()?;
    let opts = MomentServoOptions {
        interaction: how.choice,
        ..how.servo
    };
    let contour = Contour::one(contour);
    let mut servo = moment_servo(&desired, &contour, opts).ok()?;
    let mut est = NormalEstimator::new(RAYS, how.normals).ok()?;
    let measure = |b_m_s: &Isometry3<f64>| {
        measure_model_free(body, b_m_s, &mut est, &mut noise).map(|(i, _)| i)
    };
    Some(close_loop(&mut servo, &b_m_s_star, d, steps, 30, measure))
}

/// A start within `t` m and `r` rad of the desired pose.
pub fn start(rng: &mut Rng, t: f64, r: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        rng.in_ball(t).into(),
        rotation_from_theta_u(&rng.in_ball(r)),
    )
}

/// How runs of one configuration ended.
#[derive(Debug, Default)]
pub struct Tally {
    /// Runs (starts whose plane showed the lesion).
    pub runs: usize,
    /// Within 0.05 cm and 0.5° of the desired pose.
    pub arrived: usize,
    /// Within 0.1 cm and 1°.
    pub near: usize,
    /// Starts whose plane missed the lesion, not run.
    pub missed: usize,
    /// Stops with the section lost, velocity peaks, and others.
    pub lost: usize,
    pub peaks: usize,
    pub other: usize,
    /// Features matched (`‖e‖ < 1e-6`) at another pose.
    pub elsewhere: usize,
    /// Median end (mm, degrees).
    pub median: (f64, f64),
    /// Runs that did not arrive and ended on the invariants (never
    /// switched to the weighted moments, or left them).
    pub missed_on_invariants: usize,
}

/// How the runs of a basin measure.
#[derive(Debug, Clone, Copy)]
pub enum Config {
    /// Exact sections and normals.
    Exact(MomentServoOptions),
    /// Exact normals, noisy contours.
    Noisy(MomentServoOptions, Noisy),
    /// The model-free run.
    ModelFree(ModelFree),
    /// B-mode frames of the object (linear probe, the synthesiser's
    /// defaults but these scatterers), the contour tracked with this many
    /// rays, `L_m` from the true section's normals (`crate::moments_bmode`).
    Bmode(MomentServoOptions, usize, Scatterers),
    /// The same frames, model-free (`crate::moments_bmode::run_bmode_model_free`).
    BmodeModelFree(MomentServoOptions, usize, Scatterers),
}

/// `runs` random objects of `kind`, views and starts within 2 cm / 20°
/// from `seed`, under `config`.
pub fn basin(runs: usize, seed: u64, kind: Kind, config: Config) -> Tally {
    let mut rng = Rng::new(seed);
    let mut cases = Vec::new();
    for _ in 0..runs {
        let Some((body, view)) = draw(&mut rng, kind) else {
            continue;
        };
        let d = start(&mut rng, 0.02, 20f64.to_radians());
        cases.push((body, view, d));
    }
    basin_of(&cases, config)
}

/// The eggs, desired views and starts of the random-view sweep
/// (`sonoservo sweep --random-views`, `sonoservo_sim::random_views`) for
/// `samples` and `seed`, each egg at the base's origin: the draws on which
/// the egg-model method's rates are measured.
pub fn random_view_cases(samples: usize, seed: u64) -> Vec<(Body, Isometry3<f64>, Isometry3<f64>)> {
    use sonoservo_sim::random_views::{RandomViewSpec, random_views};
    let spec = RandomViewSpec {
        samples,
        seed,
        ..RandomViewSpec::default()
    };
    random_views(&spec)
        .map(|views| {
            views
                .iter()
                .map(|v| (Body::Shape(Shape::Egg(v.egg)), v.s_m_o_star, v.displacement))
                .collect()
        })
        .unwrap_or_default()
}

/// The runs of `cases` (object, desired view `sMo*`, start displacement
/// `D`) under `config`.
pub fn basin_of(cases: &[(Body, Isometry3<f64>, Isometry3<f64>)], config: Config) -> Tally {
    let mut t = Tally::default();
    let mut ends = Vec::new();
    let mut bm = None;
    for (body, view, d) in cases {
        // Only starts whose image shows the object (as the egg sweeps).
        if measure(body, &(d * view)).is_none() {
            t.missed += 1;
            continue;
        }
        let end = match (config, body) {
            (Config::Exact(opts), _) => run(body, view, d, opts, 750),
            (Config::Noisy(opts, how), _) => run_noisy(body, view, d, opts, how, 750),
            (Config::ModelFree(how), _) => run_model_free(body, view, d, how, 780),
            (
                Config::Bmode(opts, rays, scatterers)
                | Config::BmodeModelFree(opts, rays, scatterers),
                _,
            ) => {
                if bm.is_none() {
                    let options = sonoservo_sim::bmode::BModeOptions {
                        scatterers,
                        ..Default::default()
                    };
                    bm = sonoservo_sim::bmode::BMode::new(options)
                        .ok()
                        .map(|b| b.with_all_cores());
                }
                let model_free = matches!(config, Config::BmodeModelFree(..));
                bm.as_mut().and_then(|bm| {
                    if model_free {
                        crate::moments_bmode::run_bmode_model_free(
                            body, view, d, opts, 750, bm, rays,
                        )
                    } else {
                        crate::moments_bmode::run_bmode(body, view, d, opts, 750, bm, rays)
                    }
                })
            }
        };
        let Some(end) = end else { continue };
        t.runs += 1;
        let arrived = end.translation < 0.0005 && end.rotation < 0.5f64.to_radians();
        t.arrived += usize::from(arrived);
        t.near += usize::from(end.translation < 0.001 && end.rotation < 1f64.to_radians());
        t.elsewhere += usize::from(!arrived && !end.stopped && end.e_norm < 1e-6);
        t.missed_on_invariants += usize::from(!arrived && !end.weighted);
        if end.stopped {
            match end.reason.as_deref() {
                Some(r) if r.starts_with("no measurement") => t.lost += 1,
                Some(r) if r.starts_with("velocity peak") => t.peaks += 1,
                _ => t.other += 1,
            }
        }
        ends.push((end.translation * 1000.0, end.rotation.to_degrees()));
    }
    ends.sort_by(|a, b| a.0.total_cmp(&b.0));
    t.median = ends
        .get(ends.len() / 2)
        .copied()
        .unwrap_or((f64::NAN, f64::NAN));
    t
}
