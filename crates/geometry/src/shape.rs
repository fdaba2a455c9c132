//! Objects of any shape: implicit surfaces in the object frame, and their
//! exact section by the image plane (contour points with the surface
//! normal there), for methods that need no egg (image moments).
//!
//! A [`Surface`] is a closed body `{P : value(P) < 0}` with an outward
//! gradient on its boundary. [`Shape`] is the closed set of kinds a
//! scenario can name: the paper's [`Egg`], a [`Harmonic`] (a sphere whose
//! radius varies by spherical harmonics of degree 1–3) and a
//! [`Superellipsoid`]. [`section_samples`] cuts one by the probe's image
//! plane.

mod cut;
mod harmonic;
mod mesh;
mod stl;
mod superellipsoid;

pub use cut::{
    SectionSample, SectionSamples, section_samples, section_samples_from, section_samples_update,
};
pub use harmonic::{HARMONIC_TERMS, Harmonic};
pub use mesh::{Mesh, MeshSection};
pub use superellipsoid::Superellipsoid;

use nalgebra::{Point3, Vector3};

use crate::egg::Egg;

/// A closed body given by an implicit function in its own frame (SI units).
pub trait Surface {
    /// The implicit function: negative inside, zero on the surface,
    /// positive outside (near the body; it need not be a distance).
    fn value(&self, p: &Point3<f64>) -> f64;
    /// Its gradient, pointing outward on the surface.
    fn gradient(&self, p: &Point3<f64>) -> Vector3<f64>;
    /// Whether `p` is inside the body.
    fn contains(&self, p: &Point3<f64>) -> bool {
        self.value(p) < 0.0
    }
    /// The radius of a ball about the frame's origin that holds the body, m.
    fn bounding_radius(&self) -> f64;
}

/// The trait by the shape's own methods of the same names.
macro_rules! surface_by_methods {
    ($t:ty) => {
        impl Surface for $t {
            fn value(&self, p: &Point3<f64>) -> f64 {
                <$t>::value(self, p)
            }
            fn gradient(&self, p: &Point3<f64>) -> Vector3<f64> {
                <$t>::gradient(self, p)
            }
            fn contains(&self, p: &Point3<f64>) -> bool {
                <$t>::contains(self, p)
            }
            fn bounding_radius(&self) -> f64 {
                <$t>::bounding_radius(self)
            }
        }
    };
}

surface_by_methods!(Egg);
surface_by_methods!(Harmonic);
surface_by_methods!(Superellipsoid);

/// One object of any kind a scenario can name.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// The paper's egg (eq. 5).
    Egg(Egg),
    /// A sphere deformed by low-order spherical harmonics.
    Harmonic(Harmonic),
    /// A superellipsoid.
    Superellipsoid(Superellipsoid),
}

impl Shape {
    /// The kind's name, as scenarios spell it.
    pub fn kind(&self) -> &'static str {
        match self {
            Shape::Egg(_) => "egg",
            Shape::Harmonic(_) => "harmonic",
            Shape::Superellipsoid(_) => "superellipsoid",
        }
    }
}

impl Surface for Shape {
    fn value(&self, p: &Point3<f64>) -> f64 {
        match self {
            Shape::Egg(s) => Surface::value(s, p),
            Shape::Harmonic(s) => s.value(p),
            Shape::Superellipsoid(s) => s.value(p),
        }
    }
    fn gradient(&self, p: &Point3<f64>) -> Vector3<f64> {
        match self {
            Shape::Egg(s) => Surface::gradient(s, p),
            Shape::Harmonic(s) => s.gradient(p),
            Shape::Superellipsoid(s) => s.gradient(p),
        }
    }
    fn contains(&self, p: &Point3<f64>) -> bool {
        match self {
            Shape::Egg(s) => Surface::contains(s, p),
            Shape::Harmonic(s) => s.contains(p),
            Shape::Superellipsoid(s) => s.contains(p),
        }
    }
    fn bounding_radius(&self) -> f64 {
        match self {
            Shape::Egg(s) => Surface::bounding_radius(s),
            Shape::Harmonic(s) => s.bounding_radius(),
            Shape::Superellipsoid(s) => s.bounding_radius(),
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The gradient against central differences of the value, relative.
    pub(crate) fn gradient_error(s: &impl Surface, p: &Point3<f64>) -> f64 {
        let h = 1e-7 * s.bounding_radius();
        let g = s.gradient(p);
        let fd = Vector3::from_fn(|k, _| {
            let mut a = *p;
            let mut b = *p;
            a[k] += h;
            b[k] -= h;
            (s.value(&a) - s.value(&b)) / (2.0 * h)
        });
        (g - fd).norm() / g.norm().max(1e-300)
    }

    #[test]
    fn the_egg_is_a_surface() {
        let egg = Egg::paper();
        let s = Shape::Egg(egg);
        assert_eq!(s.kind(), "egg");
        assert!(s.contains(&Point3::origin()));
        assert!(!s.contains(&Point3::new(0.0, 0.0, 0.026)));
        assert!(gradient_error(&s, &Point3::new(0.01, 0.005, -0.01)) < 1e-6);
        assert!((s.bounding_radius() - egg.half_extents().norm()).abs() < 1e-15);
    }
}
