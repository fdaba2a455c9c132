//! The moments' interaction matrix against central finite differences of
//! the exact section, on every kind of shape, the probe moved by the SE(3)
//! exponential.

use nalgebra::{Isometry3, SMatrix, Vector6};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use sonoservo_features::moments::{MOMENT_ORDERS, Moments, N_MOMENTS, moment_features};
use sonoservo_geometry::shape::{
    Mesh, SectionSamples, Shape, section_samples, section_samples_update,
};
use sonoservo_interaction::kinematics::move_probe;
use sonoservo_interaction::moments::{
    MomentInteraction, moment_interaction, moment_interaction_of_polygon,
    moment_interaction_of_polygons,
};
use sonoservo_tests::egg_and_cutting_pose;
use sonoservo_tests::shapes::{harmonic, shape_and_cutting_pose, superellipsoid};

/// Rays for the exact sections. The trapezoid rule converges exponentially
/// on these smooth contours, but a finite difference of traced moments
/// sees its error change with the pose: the rounded edges of
/// superellipsoids and the pointed ends of eggs need many rays before
/// that is below the test's 1e-6
/// (`cargo test -p sonoservo-tests --test it moments::quadrature -- --ignored --nocapture`
/// prints the worst of eight cases at 96·2^k rays).
const RAYS_HARMONIC: usize = 192;
const RAYS_EGG: usize = 768;
const RAYS_SUPERELLIPSOID: usize = 384;
/// The finite-difference step (m, rad): fourth-order differences allow a
/// step large enough that rounding in the central moments (computed from
/// moments about an image origin centimetres away) stays small.
const H: f64 = 1e-5;

fn unit(k: usize) -> Vector6<f64> {
    let mut v = Vector6::zeros();
    v[k] = 1.0;
    v
}

/// The exact moments at `m`, re-traced from the nominal `cut` (its centre
/// fixed, so that the finite differences see only the section's motion).
fn moments_at(shape: &Shape, m: &Isometry3<f64>, cut: &SectionSamples) -> Moments {
    let mut buf = cut.samples.clone();
    section_samples_update(shape, m, &cut.centre, &mut buf).expect("the section near the pose");
    Moments::of_samples(&buf).expect("its moments")
}

/// Rows scaled to be dimensionless (`m_ij / (m00·ℓ^(i+j))`, `ℓ` the
/// section's size and distance from the origin), translation columns per
/// `ℓ` of motion; then the worst column's error relative to its norm, or
/// to a tenth of the largest column's norm for a column smaller than that
/// (whose entries sit at the quadrature's rounding floor, about 1e-7 of
/// the largest, measured on near-round sections whose `α` amplifies it).
fn scaled_error<const R: usize>(
    row_scale: impl Fn(usize) -> f64,
    ell: f64,
    analytic: &SMatrix<f64, R, 6>,
    fd: &SMatrix<f64, R, 6>,
) -> f64 {
    let scale = |a: &SMatrix<f64, R, 6>| {
        SMatrix::<f64, R, 6>::from_fn(|r, c| {
            let v = a[(r, c)] / row_scale(r);
            if c < 3 { v * ell } else { v }
        })
    };
    let (a, f) = (scale(analytic), scale(fd));
    let largest = (0..6).map(|c| a.column(c).norm()).fold(0.0, f64::max);
    (0..6)
        .map(|c| {
            let norm = a
                .column(c)
                .norm()
                .max(f.column(c).norm())
                .max(0.1 * largest);
            if norm == 0.0 {
                0.0
            } else {
                (a.column(c) - f.column(c)).norm() / norm
            }
        })
        .fold(0.0, f64::max)
}

/// `(L_m error, L_s error)` at `m`: the analytic matrices against central
/// differences of the exact moments and features.
fn errors(shape: &Shape, m: &Isometry3<f64>, rays: usize) -> (f64, f64) {
    let cut = section_samples(shape, m, rays).expect("a cutting pose");
    let mo = Moments::of_samples(&cut.samples).expect("its moments");
    let lm = moment_interaction(&mo, &cut.samples).expect("L_m");
    let ls = MomentInteraction::new(&mo, &cut.samples).expect("L_s");
    compare(&mo, &lm, &ls, H, |h, k| {
        moments_at(shape, &move_probe(m, &unit(k), h), &cut)
    })
}

/// `(L_m error, L_s error)` of `lm` and `ls` (at the moments `mo`) against
/// fourth-order central differences of `at(h, k)`, the moments after the
/// probe moved by `h` along screw axis `k`. Fourth order: the features'
/// third derivatives are large where the section is nearly round (α), and
/// a second-order difference's truncation would dominate there.
fn compare(
    mo: &Moments,
    lm: &SMatrix<f64, N_MOMENTS, 6>,
    ls: &MomentInteraction,
    h: f64,
    at: impl Fn(f64, usize) -> Moments,
) -> (f64, f64) {
    let mut fd_m = SMatrix::<f64, N_MOMENTS, 6>::zeros();
    let mut fd_s = SMatrix::<f64, 6, 6>::zeros();
    for k in 0..6 {
        let (p2, p1, q1, q2) = (at(2.0 * h, k), at(h, k), at(-h, k), at(-2.0 * h, k));
        for r in 0..N_MOMENTS {
            fd_m[(r, k)] = (8.0 * (p1.0[r] - q1.0[r]) - (p2.0[r] - q2.0[r])) / (12.0 * h);
        }
        let s = |m: &Moments| moment_features(m).expect("s");
        let d = (s(&p1) - s(&q1)) * 8.0 - (s(&p2) - s(&q2));
        fd_s.set_column(k, &(d / (12.0 * h)));
    }
    let ell = mo.area().sqrt().max(mo.centroid().coords.norm());
    let moment_scale = |r: usize| {
        let (i, j) = MOMENT_ORDERS[r];
        mo.area() * ell.powi((i + j) as i32)
    };
    // x_g, y_g and √a are lengths; α, φ₁ and φ₂ have no unit.
    let feature_scale = |r: usize| if matches!(r, 0 | 1 | 3) { ell } else { 1.0 };
    (
        scaled_error(moment_scale, ell, lm, &fd_m),
        scaled_error(feature_scale, ell, &ls.matrix, &fd_s),
    )
}

/// Whether `α` is defined well enough at the features `s` (below).
fn alpha_defined_at(s: &Vector6<f64>) -> bool {
    (s[2].abs() - std::f64::consts::FRAC_PI_2).abs() > 1e-3 && s[4] >= 0.05
}

/// Where `α` is defined well enough for a finite difference: the section
/// elongated (`φ₁ ≥ 0.05`; on a circle `α` has no value, and near one it
/// amplifies the quadrature's rounding, measured up to 1.3e-6 of the
/// column at `φ₁ ≈ 0.01`) and away from `α`'s branch cut at ±π/2, where a
/// finite difference jumps by π. `L_m` is checked on every case.
fn alpha_is_well_defined(shape: &Shape, m: &Isometry3<f64>) -> bool {
    MomentInteraction::exact(shape, m, 96).is_ok_and(|i| alpha_defined_at(&i.features))
}

proptest! {
    #![proptest_config(sonoservo_tests::config(512))]

    /// `L_m` and `L_s` of spherical-harmonic lesions.
    #[test]
    fn harmonic_shapes((s, m) in shape_and_cutting_pose(harmonic(), 96)) {
        let (em, es) = errors(&s, &m, RAYS_HARMONIC);
        prop_assert!(em <= 1e-6, "L_m {em:e}");
        prop_assert!(es <= 1e-6 || !alpha_is_well_defined(&s, &m), "L_s {es:e}");
    }

    /// `L_m` and `L_s` of superellipsoids.
    #[test]
    fn superellipsoids((s, m) in shape_and_cutting_pose(superellipsoid(), 96)) {
        let (em, es) = errors(&s, &m, RAYS_SUPERELLIPSOID);
        prop_assert!(em <= 1e-6, "L_m {em:e}");
        prop_assert!(es <= 1e-6 || !alpha_is_well_defined(&s, &m), "L_s {es:e}");
    }

    /// `L_m` and `L_s` of eggs (the moments method on the paper's object).
    #[test]
    fn eggs((egg, m) in egg_and_cutting_pose()) {
        let s = Shape::Egg(egg);
        let (em, es) = errors(&s, &m, RAYS_EGG);
        prop_assert!(em <= 1e-6, "L_m {em:e}");
        prop_assert!(es <= 1e-6 || !alpha_is_well_defined(&s, &m), "L_s {es:e}");
    }
}

/// The measurement behind the ray counts: the worst `L_m` column error of
/// eight cases per shape at 96·2^k rays.
#[test]
#[ignore = "a measurement; prints"]
fn quadrature_converges() {
    let mut runner = proptest::test_runner::TestRunner::new(sonoservo_tests::config(8));
    for (name, strat) in [
        ("harmonic", harmonic().boxed()),
        ("superellipsoid", superellipsoid().boxed()),
    ] {
        let rays = [96, 192, 384, 768, 1536];
        let mut worst = [0.0f64; 5];
        for _ in 0..8 {
            let (s, m) = shape_and_cutting_pose(strat.clone(), 96)
                .new_tree(&mut runner)
                .expect("a case")
                .current();
            for (w, n) in worst.iter_mut().zip(rays) {
                *w = w.max(errors(&s, &m, n).0);
            }
        }
        println!("{name}: worst L_m column error at {rays:?} rays: {worst:?}");
    }
}

/// The lesion mesh of `tools/mesh/make_lesion.py` (320 triangles).
fn lesion_mesh() -> Mesh {
    Mesh::from_obj(sonoservo_sim::moments::BUILTIN_LESION).expect("the committed mesh")
}

/// A pose cutting the mesh through a point within 4 mm of its centre, the
/// point around `y ≈ −4 cm` in the image.
fn mesh_cutting_pose() -> impl Strategy<Value = Isometry3<f64>> {
    (
        sonoservo_tests::rotation(),
        proptest::array::uniform3(-0.004f64..0.004),
        (-0.01f64..0.01, -0.05f64..-0.03),
    )
        .prop_map(|(r, o, (x0, y0))| {
            let t = nalgebra::Vector3::new(x0, y0, 0.0) - r * nalgebra::Vector3::from(o);
            Isometry3::from_parts(t.into(), r)
        })
}

proptest! {
    #![proptest_config(sonoservo_tests::config(512))]

    /// `L_m` and `L_s` of the mesh's exact polygonal sections: each edge on
    /// one face, its normal that face's. Exact, so central differences
    /// agree to their own truncation; cases whose plane passes within
    /// 10 µm of a vertex (where the section's moments have a kink the
    /// difference would straddle) are skipped.
    #[test]
    fn a_mesh(m in mesh_cutting_pose()) {
        let mesh = lesion_mesh();
        let near_vertex = mesh.parts().0.iter().any(|v| (m * v).z.abs() < 1e-5);
        prop_assume!(!near_vertex);
        let Ok(cut) = mesh.section(&m) else {
            return Err(TestCaseError::reject("not one loop"));
        };
        let mo = Moments::of_polygon(&cut.points).expect("moments");
        let lm = moment_interaction_of_polygon(&mo, &cut.points, &cut.normals).expect("L_m");
        let ls = MomentInteraction::with_moment_matrix(&mo, &lm).expect("L_s");
        let moments_at = |h: f64, k: usize| {
            let c = mesh.section(&move_probe(&m, &unit(k), h)).expect("near the pose");
            Moments::of_polygon(&c.points).expect("moments")
        };
        let (em, es) = compare(&mo, &lm, &ls, 1e-6, moments_at);
        let well_defined = alpha_defined_at(&ls.features);
        prop_assert!(em <= 1e-6, "L_m {em:e}");
        prop_assert!(es <= 1e-6 || !well_defined, "L_s {es:e}");
    }
}

/// The torus of the two-loop checks: tube radius 5 mm about a circle of
/// 12 mm, 24 × 12 quads (few vertices, so that few planes pass near one).
fn torus() -> Mesh {
    sonoservo_tests::shapes::torus(0.012, 0.005, 24, 12)
}

/// Cut through its middle, the torus gives two loops: the outer one
/// counter-clockwise and the hole clockwise, each the regular 24-gon
/// where the plane crosses the tube's edges (radii 12 ± 5·cos 15° mm);
/// rays refuse it, and a plane through the tube alone cuts one loop.
#[test]
fn a_torus_section_is_an_outer_loop_and_a_hole() {
    let cut = torus()
        .section(&Isometry3::identity())
        .expect("the plane cuts");
    assert_eq!(cut.loop_ends.len(), 2);
    let signed: Vec<f64> = cut
        .loops()
        .map(|(p, _)| {
            (0..p.len())
                .map(|k| {
                    let (a, b) = (p[k], p[(k + 1) % p.len()]);
                    a.x * b.y - b.x * a.y
                })
                .sum::<f64>()
                / 2.0
        })
        .collect();
    let gon = |r: f64| 12.0 * r * r * (std::f64::consts::TAU / 24.0).sin();
    let across = 0.005 * (std::f64::consts::PI / 12.0).cos();
    let (outer, hole) = (gon(0.012 + across), gon(0.012 - across));
    let mut want = [outer, -hole];
    if signed[0] < 0.0 {
        want.swap(0, 1);
    }
    for (s, w) in signed.iter().zip(want) {
        assert!((s / w - 1.0).abs() < 1e-9, "{signed:?} against {want:?}");
    }
    assert_eq!(cut.edges().count(), cut.points.len());
    assert!(cut.rays(60).is_err());
    let side = Isometry3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, -0.012),
        nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::x_axis(),
            std::f64::consts::FRAC_PI_2,
        ),
    );
    let one = torus().section(&side).expect("the plane cuts the tube");
    assert_eq!(one.loop_ends, vec![one.points.len()]);
}

proptest! {
    #![proptest_config(sonoservo_tests::config(512))]

    /// `L_m` and `L_s` of sections of two loops, a torus cut across its
    /// hole (the outer loop and the hole's, run the other way; planes
    /// tilted under 0.15 rad and within 1.5 mm of its middle stay inside
    /// the tube all round), against central differences as for the lesion
    /// mesh.
    #[test]
    fn a_torus_cut_across_its_hole(
        axis in 0.0f64..std::f64::consts::TAU,
        tilt in 0.0f64..0.15,
        z in -0.0015f64..0.0015,
    ) {
        let mesh = torus();
        let r = nalgebra::UnitQuaternion::from_scaled_axis(
            nalgebra::Vector3::new(axis.cos(), axis.sin(), 0.0) * tilt,
        );
        let m = Isometry3::from_parts(nalgebra::Translation3::new(0.0, 0.0, z), r);
        let near_vertex = mesh.parts().0.iter().any(|v| (m * v).z.abs() < 1e-5);
        prop_assume!(!near_vertex);
        let cut = mesh.section(&m).expect("the plane cuts the tube");
        prop_assert_eq!(cut.loop_ends.len(), 2);
        let mo = Moments::of_polygons(&cut.points, &cut.loop_ends).expect("moments");
        let lm = moment_interaction_of_polygons(&mo, &cut.points, &cut.normals, &cut.loop_ends)
            .expect("L_m");
        let ls = MomentInteraction::with_moment_matrix(&mo, &lm).expect("L_s");
        let moments_at = |h: f64, k: usize| {
            let c = mesh.section(&move_probe(&m, &unit(k), h)).expect("near the pose");
            Moments::of_polygons(&c.points, &c.loop_ends).expect("moments")
        };
        let (em, es) = compare(&mo, &lm, &ls, 1e-6, moments_at);
        let well_defined = alpha_defined_at(&ls.features);
        prop_assert!(em <= 1e-6, "L_m {em:e}");
        prop_assert!(es <= 1e-6 || !well_defined, "L_s {es:e}");
    }
}
