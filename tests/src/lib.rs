//! Shared support for sonoservo's end-to-end and property tests: the paper's
//! scenario constants in SI units, proptest strategies for SE(3) poses and
//! for probe poses whose image plane cuts an egg, and a small seeded PRNG.

pub mod ad;
pub mod igtl;
pub mod moments_bmode;
pub mod moments_loop;
pub mod nist;
pub mod problems;
pub mod shapes;
pub mod speckle;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, RngSeed};
use sonoservo_features::{FeatureOptions, features_from_cubic};
use sonoservo_geometry::{Egg, Section, pose::pose_from_rpy};

/// The suite's proptest configuration: `cases` cases drawn from a fixed
/// seed, so that CI is deterministic; set `SONOSERVO_PROPTEST_SEED` to
/// explore other seeds, and `SONOSERVO_FUZZ_CASES` to run more cases (what
/// `cargo xtask fuzz` does). Failures are not written to files: the seed
/// reproduces them.
pub fn config(cases: u32) -> ProptestConfig {
    let cases = std::env::var("SONOSERVO_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(cases);
    let seed = std::env::var("SONOSERVO_PROPTEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_060_515);
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Degrees to radians, component-wise.
pub fn deg(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v).map(f64::to_radians)
}

/// Centimetres to metres, component-wise.
pub fn cm(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v) * 0.01
}

/// SPEC.md's desired probe pose `sMo* = (RPY(−20°, 30°, −40°), [−1, −4, 0.3] cm)`.
pub fn desired_pose() -> Isometry3<f64> {
    pose_from_rpy(&cm([-1.0, -4.0, 0.3]), &deg([-20.0, 30.0, -40.0]))
}

/// SPEC.md's `oMb = (RPY(−10°, −10°, −10°), [−1, −1, −1] cm)` (all tasks).
pub fn o_m_b() -> Isometry3<f64> {
    pose_from_rpy(&cm([-1.0, -1.0, -1.0]), &deg([-10.0, -10.0, -10.0]))
}

/// SPEC.md's task-2 initial estimate `oMb = (RPY(5°, 10°, 20°), [−0.5, −0.5, −0.5] cm)`.
pub fn o_m_b_initial_estimate() -> Isometry3<f64> {
    pose_from_rpy(&cm([-0.5, -0.5, -0.5]), &deg([5.0, 10.0, 20.0]))
}

/// The task-2 displacement `D` (desired probe pose in the initial probe frame).
pub fn task2_displacement() -> Isometry3<f64> {
    pose_from_rpy(&cm([1.6, -0.5, -0.4]), &deg([10.0, 20.0, 15.0]))
}

/// A servo for the paper's task 2 (egg, desired view, the initial estimate
/// of `bMo`) with `opts`, and the initial robot pose `bMs₀`.
pub fn task2_servo(
    opts: sonoservo_control::ServoOptions,
) -> (sonoservo_control::Servo, Isometry3<f64>) {
    let egg = Egg::paper();
    let b_m_o = o_m_b().inverse();
    let b_m_s_star = b_m_o * desired_pose().inverse();
    let s_star = sonoservo_features::features(
        &sonoservo_geometry::section_coefficients(&egg, &desired_pose()).expect("the desired view"),
    )
    .expect("its features");
    let servo = sonoservo_control::Servo::new(
        egg,
        sonoservo_control::Desired {
            features: s_star,
            b_m_s: b_m_s_star,
        },
        &o_m_b_initial_estimate().inverse(),
        opts,
    )
    .expect("a valid servo");
    (servo, b_m_s_star * task2_displacement().inverse())
}

/// SPEC.md's check value of `s` at [`desired_pose`], in centimetre units.
pub const DESIRED_FEATURES_CM: [f64; 9] = [
    -0.818995, 14.331279, 0.175613, 0.124596, -2.997602, 10.817435, 28.161288, -0.729808, 30.293548,
];

/// A uniformly distributed rotation.
pub fn rotation() -> impl Strategy<Value = UnitQuaternion<f64>> {
    proptest::array::uniform4(-1.0f64..1.0)
        .prop_filter("quaternion away from zero", |q| {
            q.iter().map(|v| v * v).sum::<f64>() > 1e-2
        })
        .prop_filter("inside the unit ball (uniform after normalising)", |q| {
            q.iter().map(|v| v * v).sum::<f64>() <= 1.0
        })
        .prop_map(|q| UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])))
}

/// An arbitrary pose with translations up to 10 cm.
pub fn pose() -> impl Strategy<Value = Isometry3<f64>> {
    (rotation(), proptest::array::uniform3(-0.1f64..0.1))
        .prop_map(|(r, t)| Isometry3::from_parts(Translation3::from(Vector3::from(t)), r))
}

/// A valid egg of tumour size: `a` 1–3 cm, `b`, `c` 1–4 cm, `d` 5–90 % of `a`.
/// For the exact geometry, which must hold for any valid egg.
pub fn any_egg() -> impl Strategy<Value = Egg> {
    (0.01f64..0.03, 0.01f64..0.04, 0.01f64..0.04, 0.05f64..0.9)
        .prop_map(|(a, b, c, k)| Egg::new(a, b, c, k * a).expect("valid by construction"))
}

/// A clearly egg-shaped egg: as [`any_egg`] but `d` 20–90 % of `a`.
///
/// For fitted features: as `d → 0` the section tends to an ellipse, every
/// cubic `ellipse × line` fits it, and recovering the features from points
/// becomes ill-posed (measured: 20 exact points of an egg with `d = 0.05a`
/// and `c = 3.7a` give 8.6e-6 relative error even by the exact algebraic
/// fit, from rounding alone). See `docs/features.md`.
pub fn egg() -> impl Strategy<Value = Egg> {
    (0.01f64..0.03, 0.01f64..0.04, 0.01f64..0.04, 0.2f64..0.9)
        .prop_map(|(a, b, c, k)| Egg::new(a, b, c, k * a).expect("valid by construction"))
}

/// A probe pose `sMo` whose image plane passes through a point well inside
/// `egg` (depth ≥ 0.05) and whose `a30` is at least `1e-3` of the largest
/// term (so the features are well defined); the object lies around
/// `y ≈ −4 cm` in the image, as with a real probe.
pub fn cutting_pose(egg: Egg) -> impl Strategy<Value = Isometry3<f64>> {
    (
        rotation(),
        proptest::array::uniform3(-0.6f64..0.6),
        (-0.01f64..0.01, -0.05f64..-0.03),
    )
        .prop_map(move |(r, k, (x0, y0))| {
            // A point inside the egg's box, scaled towards the centre.
            let o = Point3::new(k[0] * egg.a(), k[1] * egg.b(), k[2] * egg.c());
            let t = Vector3::new(x0, y0, 0.0) - r * o.coords;
            Isometry3::from_parts(Translation3::from(t), r)
        })
        .prop_filter("plane cuts the egg well and a30 is not tiny", move |m| {
            let Ok(section) = Section::new(&egg, m) else {
                return false;
            };
            let strict = FeatureOptions {
                min_a30_ratio: 1e-3,
                ..FeatureOptions::default()
            };
            section.depth() >= 0.05 && features_from_cubic(section.cubic(), &strict).is_ok()
        })
}

/// An egg and a pose that cuts it well (see [`cutting_pose`]).
pub fn egg_and_cutting_pose() -> impl Strategy<Value = (Egg, Isometry3<f64>)> {
    egg().prop_flat_map(|e| (Just(e), cutting_pose(e)))
}

/// Any valid egg and a pose that cuts it well.
pub fn any_egg_and_cutting_pose() -> impl Strategy<Value = (Egg, Isometry3<f64>)> {
    any_egg().prop_flat_map(|e| (Just(e), cutting_pose(e)))
}

/// The seeded PRNG of the simulator, used by the statistical tests too.
pub use sonoservo_sim::Rng;

/// A counting global allocator for the zero-allocation tests. Each test
/// binary installs it with
/// `#[global_allocator] static GLOBAL: Counting = Counting;`
/// and wraps the code under test in [`count_allocations`]. Only the
/// allocations of the calling thread are counted, so the test harness's own
/// threads do not disturb the count.
pub struct Counting;

thread_local! {
    static COUNTING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    // Per thread, so that two tests counting at once in one binary (the
    // harness runs them on parallel threads) do not see each other's.
    static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    // Bytes live and their high-water mark, inside `peak_heap` only.
    static TRACKING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static LIVE: std::cell::Cell<isize> = const { std::cell::Cell::new(0) };
    static PEAK: std::cell::Cell<isize> = const { std::cell::Cell::new(0) };
}

/// Runs `f` and returns its result with the high-water mark of the heap
/// bytes it held at once on this thread (with [`Counting`] installed):
/// allocations made in `f` minus those it freed.
pub fn peak_heap<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LIVE.with(|l| l.set(0));
    PEAK.with(|p| p.set(0));
    TRACKING.with(|t| t.set(true));
    let out = f();
    TRACKING.with(|t| t.set(false));
    (out, PEAK.with(|p| p.get()).max(0) as usize)
}

fn track(delta: isize) {
    if TRACKING.try_with(|t| t.get()).unwrap_or(false) {
        let live = LIVE.try_with(|l| {
            l.set(l.get() + delta);
            l.get()
        });
        if let Ok(live) = live {
            let _ = PEAK.try_with(|p| p.set(p.get().max(live)));
        }
    }
}

/// Runs `f` and returns its result with the number of heap allocations it
/// made on this thread (with [`Counting`] installed).
pub fn count_allocations<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let before = ALLOCATIONS.with(|a| a.get());
    COUNTING.with(|c| c.set(true));
    let out = f();
    COUNTING.with(|c| c.set(false));
    (out, ALLOCATIONS.with(|a| a.get()) - before)
}

// SAFETY: forwards every call to the system allocator; only counts.
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
            let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
        }
        track(layout.size() as isize);
        // SAFETY: the caller's contract is the system allocator's.
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        track(-(layout.size() as isize));
        // SAFETY: the caller's contract is the system allocator's.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}
