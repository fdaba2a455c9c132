//! The egg-shaped object of eq. 5.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{GeometryError, finite};

/// The egg `S = (a, b, c, d)` of eq. 5, in its own frame `Ro`, lengths in metres:
///
/// `f(P) = ox²/a² + (oy²/b² + oz²/c²)·(1 + (d² + 2·d·ox)/a²) − 1`
///
/// `f < 0` inside, `f = 0` on the surface. The egg axis is `ox`; the blunt end
/// is at negative `ox` and the widest cross-section at `ox = −d`. For
/// `0 < d < a` the body is closed and convex and lies in the box
/// `|ox| ≤ a, |oy| ≤ b, |oz| ≤ c`.
///
/// The cubic surface `f = 0` has a second, unbounded sheet at
/// `ox < −(a² + d²)/(2d)` (outside the box), where `f < 0` again: [`Egg::contains`]
/// excludes it.
///
/// ```
/// use sonoservo_geometry::Egg;
/// use nalgebra::Point3;
/// let egg = Egg::new(0.02, 0.03, 0.025, 0.007)?;
/// assert!(egg.contains(&Point3::origin()));
/// assert!(egg.value(&Point3::new(0.02, 0.0, 0.0)).abs() < 1e-12); // the pointed tip
/// # Ok::<(), sonoservo_geometry::GeometryError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Egg {
    a: f64,
    b: f64,
    c: f64,
    d: f64,
    /// `1/a², 1/b², 1/c²`: the implicit function runs per pixel and per
    /// scatterer in the B-mode synthesiser, where divisions cost.
    #[serde(skip)]
    inv2: [f64; 3],
}

/// Unvalidated egg parameters, as read from a file.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EggParams {
    a: f64,
    b: f64,
    c: f64,
    d: f64,
}

impl<'de> Deserialize<'de> for Egg {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let p = EggParams::deserialize(deserializer)?;
        Egg::new(p.a, p.b, p.c, p.d).map_err(serde::de::Error::custom)
    }
}

impl Egg {
    /// A validated egg: all parameters finite, `a, b, c > 0`, `0 < d < a`.
    ///
    /// `d = 0` (an ellipsoid) is rejected: every section then has `a30 = 0`,
    /// so the paper's features do not exist. `d ≥ a` makes the body non-convex
    /// and lets the second sheet touch it.
    pub fn new(a: f64, b: f64, c: f64, d: f64) -> Result<Self, GeometryError> {
        let invalid = |reason| GeometryError::InvalidEgg { reason, a, b, c, d };
        finite("egg parameter a", a)?;
        finite("egg parameter b", b)?;
        finite("egg parameter c", c)?;
        finite("egg parameter d", d)?;
        if a <= 0.0 || b <= 0.0 || c <= 0.0 {
            return Err(invalid("a, b and c must be positive"));
        }
        if d <= 0.0 {
            return Err(invalid(
                "d must be positive (d = 0 is an ellipsoid, whose sections have a30 = 0)",
            ));
        }
        if d >= a {
            return Err(invalid(
                "d must be smaller than a (else the egg is not convex)",
            ));
        }
        // The implicit function divides by the squares.
        let squares_ok = [a, b, c].iter().all(|v| {
            let s = v * v;
            s.is_normal() && (1.0 / s).is_normal()
        });
        if !squares_ok {
            return Err(invalid(
                "a, b and c must lie between about 1e-150 and 1e150 (their squares are used)",
            ));
        }
        Ok(Self::make(a, b, c, d))
    }

    fn make(a: f64, b: f64, c: f64, d: f64) -> Self {
        Self {
            a,
            b,
            c,
            d,
            inv2: [1.0 / (a * a), 1.0 / (b * b), 1.0 / (c * c)],
        }
    }

    /// The paper's object, `a = 2, b = 3, c = 2.5, d = 0.7` cm, in metres.
    pub fn paper() -> Self {
        Self::make(0.02, 0.03, 0.025, 0.007)
    }

    /// Half-length along `ox`, m.
    pub fn a(&self) -> f64 {
        self.a
    }
    /// Half-width along `oy`, m.
    pub fn b(&self) -> f64 {
        self.b
    }
    /// Half-width along `oz`, m.
    pub fn c(&self) -> f64 {
        self.c
    }
    /// Asymmetry, m.
    pub fn d(&self) -> f64 {
        self.d
    }

    /// Half-extents of the axis-aligned box that contains the egg.
    pub fn half_extents(&self) -> Vector3<f64> {
        Vector3::new(self.a, self.b, self.c)
    }

    /// A ball about the origin that holds the egg: its box's half-diagonal, m.
    pub fn bounding_radius(&self) -> f64 {
        self.half_extents().norm()
    }

    /// The factor `1 + (d² + 2·d·ox)/a²` of eq. 5.
    #[inline]
    pub(crate) fn factor(&self, ox: f64) -> f64 {
        1.0 + (self.d * self.d + 2.0 * self.d * ox) * self.inv2[0]
    }

    /// The implicit function `f(P)` of eq. 5 at a point of the object frame.
    #[inline]
    pub fn value(&self, p: &Point3<f64>) -> f64 {
        let [ia, ib, ic] = self.inv2;
        let q = p.y * p.y * ib + p.z * p.z * ic;
        p.x * p.x * ia + q * self.factor(p.x) - 1.0
    }

    /// The gradient `∇f(P)` in the object frame, 1/m.
    #[inline]
    pub fn gradient(&self, p: &Point3<f64>) -> Vector3<f64> {
        let (a2, b2, c2) = (self.a * self.a, self.b * self.b, self.c * self.c);
        let q = p.y * p.y / b2 + p.z * p.z / c2;
        let k = self.factor(p.x);
        Vector3::new(
            2.0 * p.x / a2 + q * 2.0 * self.d / a2,
            2.0 * p.y / b2 * k,
            2.0 * p.z / c2 * k,
        )
    }

    /// The four descriptions of this egg placed at `b_m_o` (its frame in a
    /// base frame) that give one surface: the egg is symmetric under a half
    /// turn about its `x` axis, and `(a, c, b, d)` turned a quarter turn
    /// about `x` is the same egg. In order: `(b, c)` at `R` and `R·Rx(π)`,
    /// then `(c, b)` at `R·Rx(π/2)` and `R·Rx(−π/2)`. A fit of shape and
    /// pose may end at any of them; compare fits over the four.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Point3};
    /// use sonoservo_geometry::Egg;
    /// let (egg, pose) = (Egg::paper(), Isometry3::translation(0.01, 0.0, 0.0));
    /// let p = Point3::new(0.0, 0.03, 0.01);
    /// for (e, m) in egg.descriptions(&pose) {
    ///     let (f, g) = (egg.value(&(pose.inverse() * p)), e.value(&(m.inverse() * p)));
    ///     assert!((f - g).abs() < 1e-12);
    /// }
    /// ```
    pub fn descriptions(&self, b_m_o: &Isometry3<f64>) -> [(Egg, Isometry3<f64>); 4] {
        let turn = |angle: f64| b_m_o * UnitQuaternion::from_euler_angles(angle, 0.0, 0.0);
        // A point p' of the quarter-turned frame is Rx(π/2)·p' in this one:
        // y = −z', z = y', so y²/b² + z²/c² = y'²/c² + z'²/b².
        let swapped = Egg {
            b: self.c,
            c: self.b,
            inv2: [self.inv2[0], self.inv2[2], self.inv2[1]],
            ..*self
        };
        let half = std::f64::consts::FRAC_PI_2;
        [
            (*self, *b_m_o),
            (*self, turn(2.0 * half)),
            (swapped, turn(half)),
            (swapped, turn(-half)),
        ]
    }

    /// Whether `P` lies strictly inside the egg (not in the region beyond the
    /// surface's second sheet, where `f < 0` too).
    #[inline]
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        p.x > -self.a && self.value(p) < 0.0
    }

    /// `ρ(ox)`: the squared normalised radius `oy²/b² + oz²/c²` of the
    /// cross-section at `ox`, for `|ox| ≤ a` (0 outside).
    #[inline]
    pub(crate) fn section_radius2(&self, ox: f64) -> f64 {
        let a2 = self.a * self.a;
        if ox.abs() >= self.a {
            return 0.0;
        }
        (a2 - ox * ox) / (a2 + self.d * self.d + 2.0 * self.d * ox)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four descriptions give one implicit function at every point,
    /// the last two with `b` and `c` swapped.
    #[test]
    fn the_four_descriptions_are_one_surface() {
        let egg = Egg::new(0.02, 0.025, 0.03, 0.007).unwrap();
        let pose = Isometry3::from_parts(
            nalgebra::Translation3::new(0.01, -0.02, 0.03),
            UnitQuaternion::from_euler_angles(2.9, -0.4, 0.7),
        );
        let all = egg.descriptions(&pose);
        assert_eq!((all[2].0.b(), all[2].0.c()), (egg.c(), egg.b()));
        assert_eq!(all[2].0, Egg::new(0.02, 0.03, 0.025, 0.007).unwrap());
        for k in 0..40 {
            let t = k as f64;
            let p = Point3::new(
                0.01 + 0.03 * (0.7 * t).sin(),
                -0.02 + 0.04 * (1.3 * t).cos(),
                0.03 + 0.035 * (0.4 * t).sin(),
            );
            let f = egg.value(&(pose.inverse() * p));
            for (e, m) in &all {
                let g = e.value(&(m.inverse() * p));
                assert!((f - g).abs() < 1e-12 * (1.0 + f.abs()), "{f} against {g}");
            }
        }
    }
    use approx::assert_relative_eq;

    #[test]
    fn rejects_bad_parameters() {
        assert!(matches!(
            Egg::new(f64::NAN, 1.0, 1.0, 0.1),
            Err(GeometryError::NonFinite { .. })
        ));
        assert!(matches!(
            Egg::new(1.0, f64::INFINITY, 1.0, 0.1),
            Err(GeometryError::NonFinite { .. })
        ));
        for (a, b, c, d) in [
            (0.0, 1.0, 1.0, 0.1),
            (1.0, -1.0, 1.0, 0.1),
            (1.0, 1.0, 0.0, 0.1),
            (1.0, 1.0, 1.0, 0.0),
            (1.0, 1.0, 1.0, -0.1),
            (1.0, 1.0, 1.0, 1.0),
            (1.0, 1.0, 1.0, 2.0),
            (f64::MAX, 1e-300, 1e-300, 1.0),
            (1e200, 1.0, 1.0, 1.0),
        ] {
            assert!(
                matches!(Egg::new(a, b, c, d), Err(GeometryError::InvalidEgg { .. })),
                "{a} {b} {c} {d}"
            );
        }
    }

    #[test]
    fn extremes_lie_on_the_surface() {
        let e = Egg::paper();
        // Tips on the axis.
        assert_relative_eq!(e.value(&Point3::new(e.a(), 0.0, 0.0)), 0.0, epsilon = 1e-14);
        assert_relative_eq!(
            e.value(&Point3::new(-e.a(), 0.0, 0.0)),
            0.0,
            epsilon = 1e-14
        );
        // Widest section at ox = -d reaches b and c.
        assert_relative_eq!(
            e.value(&Point3::new(-e.d(), e.b(), 0.0)),
            0.0,
            epsilon = 1e-14
        );
        assert_relative_eq!(
            e.value(&Point3::new(-e.d(), 0.0, e.c())),
            0.0,
            epsilon = 1e-14
        );
        assert_relative_eq!(e.section_radius2(-e.d()), 1.0, epsilon = 1e-14);
    }

    #[test]
    fn second_sheet_is_not_inside() {
        let e = Egg::paper();
        let beyond = -(e.a() * e.a() + e.d() * e.d()) / (2.0 * e.d());
        let p = Point3::new(beyond - 0.01, 0.5, 0.0);
        assert!(e.value(&p) < 0.0, "f < 0 beyond the second sheet");
        assert!(!e.contains(&p));
    }

    #[test]
    fn gradient_matches_central_differences() {
        let e = Egg::paper();
        let p = Point3::new(0.005, -0.01, 0.007);
        let g = e.gradient(&p);
        let h = 1e-7;
        for i in 0..3 {
            let mut pp = p;
            let mut pm = p;
            pp[i] += h;
            pm[i] -= h;
            let fd = (e.value(&pp) - e.value(&pm)) / (2.0 * h);
            assert_relative_eq!(g[i], fd, max_relative = 1e-7);
        }
    }

    #[test]
    fn section_radius_is_concave_so_the_egg_is_convex() {
        // The interior-point search relies on sqrt(rho) being concave on [-a, a].
        for (a, d) in [(1.0, 0.01), (1.0, 0.35), (1.0, 0.7), (1.0, 0.95)] {
            let e = Egg::new(a, 1.0, 1.0, d).unwrap();
            let n = 2000;
            let h = 2.0 * a / n as f64;
            for k in 1..n {
                let x = -a + k as f64 * h;
                let r = |x: f64| e.section_radius2(x).sqrt();
                let second = r(x + h) - 2.0 * r(x) + r(x - h);
                assert!(second <= 1e-12, "a={a} d={d} x={x} second={second}");
            }
        }
    }

    #[test]
    fn serde_validates() {
        let e: Result<Egg, _> = toml::from_str("a = 1.0\nb = 1.0\nc = 1.0\nd = 0.5\n");
        assert!(e.is_ok());
        let bad: Result<Egg, _> = toml::from_str("a = 1.0\nb = 1.0\nc = 1.0\nd = 1.5\n");
        assert!(
            bad.unwrap_err()
                .to_string()
                .contains("d must be smaller than a")
        );
        let unknown: Result<Egg, _> = toml::from_str("a = 1.0\nb = 1.0\nc = 1.0\nd = 0.5\ne = 1\n");
        assert!(unknown.is_err());
    }
}
