//! Proptest strategies for objects that are not eggs, and for probe poses
//! whose image plane cuts them well.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use proptest::prelude::*;
use sonoservo_geometry::shape::{HARMONIC_TERMS, Harmonic, Shape, Superellipsoid, section_samples};

use crate::rotation;

/// A lumpy lesion: mean radius 8–15 mm, the 15 harmonic coefficients of
/// degrees 1–3 each within ±0.12 (degree 1) or ±0.08 (degrees 2, 3).
pub fn harmonic() -> impl Strategy<Value = Shape> {
    (
        0.008f64..0.015,
        proptest::array::uniform3(-0.12f64..0.12),
        proptest::array::uniform12(-0.08f64..0.08),
    )
        .prop_filter_map("radius factor stays positive", |(r, c1, c23)| {
            let mut c = [0.0; HARMONIC_TERMS];
            c[..3].copy_from_slice(&c1);
            c[3..].copy_from_slice(&c23);
            Harmonic::new(r, c).ok().map(Shape::Harmonic)
        })
}

/// A superellipsoid: half-axes 8–20 mm, exponents `(e1, e2)` one of
/// `(1, 1)`, `(1/2, 1/2)`, `(1/3, 1/3)`, `(1/2, 1)`, `(1/3, 1)`.
///
/// These are the pairs for which Barr's function is a polynomial (`2/e1`
/// even, `e2/e1` whole), so the surface is smooth. For others it is only
/// finitely differentiable where it crosses an axis plane or at its poles,
/// the sections' trapezoid rule converges algebraically, and a finite
/// difference of the traced moments measures the quadrature's error
/// rather than the interaction matrix (measured: up to 6e-5 of a column
/// at 1536 rays with each exponent drawn from {1/3, 1/2, 1} on its own).
pub fn superellipsoid() -> impl Strategy<Value = Shape> {
    let pairs = [
        (1.0, 1.0),
        (0.5, 0.5),
        (1.0 / 3.0, 1.0 / 3.0),
        (0.5, 1.0),
        (1.0 / 3.0, 1.0),
    ];
    (
        proptest::array::uniform3(0.008f64..0.02),
        proptest::sample::select(pairs.to_vec()),
    )
        .prop_map(|(h, (e1, e2))| {
            Shape::Superellipsoid(
                Superellipsoid::new(h[0], h[1], h[2], e1, e2).expect("valid by construction"),
            )
        })
}

/// A probe pose whose image plane passes through a point of `shape` within
/// half its inner size of its centre, that point around `y ≈ −4 cm` in the
/// image; kept if the section traces (star-shaped) with `rays` rays and its
/// area is at least a tenth of the body's largest.
pub fn cutting_pose_of(shape: Shape, rays: usize) -> impl Strategy<Value = Isometry3<f64>> {
    let inner = inner_radius(&shape);
    (
        rotation(),
        proptest::array::uniform3(-0.5f64..0.5),
        (-0.01f64..0.01, -0.05f64..-0.03),
    )
        .prop_map(move |(r, k, (x0, y0))| {
            let o = Point3::from(Vector3::from(k) * inner);
            let t = Vector3::new(x0, y0, 0.0) - r * o.coords;
            Isometry3::from_parts(Translation3::from(t), r)
        })
        .prop_filter("the plane cuts the body well", move |m| {
            section_samples(&shape, m, rays).is_ok_and(|cut| {
                let area = polygon_area(&cut.samples);
                area >= 0.1 * std::f64::consts::PI * inner * inner
            })
        })
}

/// A shape and a pose that cuts it well.
pub fn shape_and_cutting_pose(
    shape: impl Strategy<Value = Shape>,
    rays: usize,
) -> impl Strategy<Value = (Shape, Isometry3<f64>)> {
    shape.prop_flat_map(move |s| (Just(s.clone()), cutting_pose_of(s, rays)))
}

/// A radius of a ball about the centre inside the body (a lower bound).
fn inner_radius(shape: &Shape) -> f64 {
    match shape {
        Shape::Egg(e) => e.a().min(e.b()).min(e.c()) * 0.5,
        Shape::Harmonic(h) => h.radius() * 0.5,
        Shape::Superellipsoid(s) => s.half_axes().min(),
    }
}

fn polygon_area(samples: &[sonoservo_geometry::shape::SectionSample]) -> f64 {
    let n = samples.len();
    0.5 * (0..n)
        .map(|k| {
            let (a, b) = (samples[k].point, samples[(k + 1) % n].point);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        .abs()
}

/// A random lesion as [`harmonic`] draws them, from a seeded generator
/// (for loop studies, which draw many runs without proptest).
pub fn random_harmonic(rng: &mut crate::Rng) -> Shape {
    loop {
        let mut c = [0.0; HARMONIC_TERMS];
        for (k, v) in c.iter_mut().enumerate() {
            let max = if k < 3 { 0.12 } else { 0.08 };
            *v = rng.range(-max, max);
        }
        if let Ok(h) = Harmonic::new(rng.range(0.008, 0.015), c) {
            return Shape::Harmonic(h);
        }
    }
}

/// A random pose cutting `shape` as [`cutting_pose_of`] draws them, from a
/// seeded generator (None after 1000 tries).
pub fn random_cutting_pose(
    rng: &mut crate::Rng,
    shape: &Shape,
    rays: usize,
) -> Option<Isometry3<f64>> {
    let inner = inner_radius(shape);
    (0..1000).find_map(|_| {
        let axis = rng.unit_vector();
        let r =
            nalgebra::UnitQuaternion::from_scaled_axis(axis * rng.range(0.0, std::f64::consts::PI));
        let o = Point3::from(rng.in_ball(0.5 * inner));
        let t = Vector3::new(rng.range(-0.01, 0.01), rng.range(-0.05, -0.03), 0.0) - r * o.coords;
        let m = Isometry3::from_parts(Translation3::from(t), r);
        section_samples(shape, &m, rays)
            .is_ok_and(|cut| {
                polygon_area(&cut.samples) >= 0.1 * std::f64::consts::PI * inner * inner
            })
            .then_some(m)
    })
}

/// A random superellipsoid from a seeded generator: half-axes 8–20 mm,
/// exponents 0.3–1 (any, not only the smooth ones: a loop does not need
/// the property test's quadrature accuracy).
pub fn random_superellipsoid(rng: &mut crate::Rng) -> Shape {
    let h = [
        rng.range(0.008, 0.02),
        rng.range(0.008, 0.02),
        rng.range(0.008, 0.02),
    ];
    let (e1, e2) = (rng.range(0.3, 1.0), rng.range(0.3, 1.0));
    Shape::Superellipsoid(
        Superellipsoid::new(h[0], h[1], h[2], e1, e2).expect("valid by construction"),
    )
}

/// A closed torus mesh: tube radius `r` about a circle of radius `big_r`
/// in the xy plane, `nu` × `nv` quads as two triangles each, the tube's
/// vertex rings half a step off the plane z = 0.
pub fn torus(big_r: f64, r: f64, nu: usize, nv: usize) -> sonoservo_geometry::shape::Mesh {
    lumpy_torus(big_r, r, (nu, nv), 0.0)
}

/// [`torus`] with its centre circle's radius varied by `lumps` (relative)
/// as `cos u + ½ sin 2u` around the axis: no turn about the axis maps it
/// to itself, so the views of its hole are told apart.
pub fn lumpy_torus(
    big_r: f64,
    r: f64,
    (nu, nv): (usize, usize),
    lumps: f64,
) -> sonoservo_geometry::shape::Mesh {
    let mut v = Vec::new();
    for i in 0..nu {
        let u = std::f64::consts::TAU * i as f64 / nu as f64;
        for j in 0..nv {
            let w = std::f64::consts::TAU * (j as f64 + 0.5) / nv as f64;
            let rho = big_r * (1.0 + lumps * (u.cos() + 0.5 * (2.0 * u).sin())) + r * w.cos();
            v.push(nalgebra::Point3::new(
                rho * u.cos(),
                rho * u.sin(),
                r * w.sin(),
            ));
        }
    }
    let at = |i: usize, j: usize| (i % nu) * nv + j % nv;
    let mut t = Vec::new();
    for i in 0..nu {
        for j in 0..nv {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            t.extend([[a, b, c], [a, c, d]]);
        }
    }
    sonoservo_geometry::shape::Mesh::new(v, t).expect("a closed torus")
}
