//! The image plane's section of the egg: eq. 3 (image point → object frame),
//! eq. 6–7 (the section cubic's coefficients in closed form), whether the
//! plane meets the egg, and the exact contour found by rays.

use nalgebra::{Isometry3, Point2, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::cubic::Cubic;
use crate::egg::Egg;
use crate::error::{GeometryError, finite};

/// Smallest normalised depth (see [`Section::depth`]) accepted as a section.
///
/// Below it the plane only grazes the egg: the section is a speck whose cubic
/// is numerically meaningless, so it is reported as a miss.
pub const MIN_SECTION_DEPTH: f64 = 1e-9;

/// Fewest rays accepted for a contour (a cubic has 9 degrees of freedom).
pub const MIN_RAYS: usize = 9;

/// Eq. 3 in affine form: the object-frame point of image point `(x, y)` is
/// `oP = x·u + y·w + q`, with `u`, `w` the image axes in the object frame and
/// `q = −sRoᵀ·sto` the image origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneMap {
    /// Image x axis in the object frame (first column of `sRoᵀ`).
    pub u: Vector3<f64>,
    /// Image y axis in the object frame (second column of `sRoᵀ`).
    pub w: Vector3<f64>,
    /// Image origin in the object frame.
    pub q: Vector3<f64>,
}

impl PlaneMap {
    /// The map of the probe pose `sMo` (object frame in probe frame).
    pub fn new(s_m_o: &Isometry3<f64>) -> Result<Self, GeometryError> {
        check_pose(s_m_o)?;
        let rt = s_m_o.rotation.inverse().to_rotation_matrix();
        let m = rt.matrix();
        let map = Self {
            u: m.column(0).into_owned(),
            w: m.column(1).into_owned(),
            q: -(m * s_m_o.translation.vector),
        };
        // A quaternion that is far from unit (or huge) can overflow here.
        let all = [map.u, map.w, map.q];
        if let Some(v) = all.iter().flatten().find(|v| !v.is_finite()) {
            finite("image plane in the object frame", *v)?;
        }
        Ok(map)
    }

    /// `oP` of image point `(x, y)` (eq. 3).
    #[inline]
    pub fn to_object(&self, p: &Point2<f64>) -> Point3<f64> {
        Point3::from(self.u * p.x + self.w * p.y + self.q)
    }
}

impl PlaneMap {
    /// The image plane's normal (probe z axis) in the object frame, `u × w`.
    #[inline]
    pub fn normal(&self) -> Vector3<f64> {
        self.u.cross(&self.w)
    }

    /// The section cubic of `egg` by this plane (see [`section_coefficients`]).
    pub fn coefficients(&self, egg: &Egg) -> Cubic {
        coefficients_of_map(egg, self)
    }

    /// The egg's gradient `∇f(oP(x, y))` along the plane, as three
    /// polynomials in the image coordinates (each of degree ≤ 2).
    pub fn gradient_polynomials(&self, egg: &Egg) -> [Cubic; 3] {
        gradients_of_terms(egg, &section_terms(egg, self))
    }

    /// [`Self::coefficients`] and [`Self::gradient_polynomials`] together,
    /// sharing the section's factors (the same numbers as the two calls;
    /// an interaction matrix needs both).
    pub fn coefficients_and_gradients(&self, egg: &Egg) -> (Cubic, [Cubic; 3]) {
        let terms = section_terms(egg, self);
        (
            coefficients_of_terms(egg, &terms),
            gradients_of_terms(egg, &terms),
        )
    }

    /// The section's factors, from which [`SectionTerms::coefficients`]
    /// and [`SectionTerms::gradients`] give the same numbers as
    /// [`Self::coefficients`] and [`Self::gradient_polynomials`]: for a
    /// caller that needs the cubic now and the gradients later at the same
    /// pose (an estimator's residuals, then its Jacobian).
    #[inline]
    pub fn terms(&self, egg: &Egg) -> SectionTerms {
        section_terms(egg, self)
    }
}

impl SectionTerms {
    /// The plane map they were made from.
    #[inline]
    pub fn map(&self) -> &PlaneMap {
        &self.map
    }

    /// The section cubic (as [`PlaneMap::coefficients`]); `egg` must be the
    /// one the terms were made with.
    #[inline]
    pub fn coefficients(&self, egg: &Egg) -> Cubic {
        coefficients_of_terms(egg, self)
    }

    /// The egg's gradient along the plane (as
    /// [`PlaneMap::gradient_polynomials`]); `egg` as for
    /// [`Self::coefficients`].
    #[inline]
    pub fn gradients(&self, egg: &Egg) -> [Cubic; 3] {
        gradients_of_terms(egg, self)
    }
}

#[inline]
fn gradients_of_terms(egg: &Egg, t: &SectionTerms) -> [Cubic; 3] {
    let (a2, b2, c2) = (egg.a() * egg.a(), egg.b() * egg.b(), egg.c() * egg.c());
    let d = egg.d();
    let (kx, ky, k0) = t.k;
    [
        t.lx.scale(2.0 / a2).add(&t.q.scale(2.0 * d / a2)),
        t.ly.mul_affine(kx, ky, k0).scale(2.0 / b2),
        t.lz.mul_affine(kx, ky, k0).scale(2.0 / c2),
    ]
}

/// Rejects poses with non-finite parts.
pub(crate) fn check_pose(m: &Isometry3<f64>) -> Result<(), GeometryError> {
    for v in m.translation.vector.iter() {
        finite("pose translation", *v)?;
    }
    for v in m.rotation.coords.iter() {
        finite("pose rotation", *v)?;
    }
    Ok(())
}

/// Eq. 3: the object-frame coordinates of the image point `(x, y)` (m) for the
/// probe pose `sMo`.
///
/// ```
/// use sonoservo_geometry::{plane_to_object, pose::pose_from_rpy};
/// use nalgebra::{Point2, Vector3};
/// let s_m_o = pose_from_rpy(&Vector3::new(0.0, -0.04, 0.0), &Vector3::zeros());
/// let o = plane_to_object(&s_m_o, &Point2::new(0.0, -0.04))?;
/// assert!(o.coords.norm() < 1e-15);
/// # Ok::<(), sonoservo_geometry::GeometryError>(())
/// ```
pub fn plane_to_object(
    s_m_o: &Isometry3<f64>,
    p: &Point2<f64>,
) -> Result<Point3<f64>, GeometryError> {
    Ok(PlaneMap::new(s_m_o)?.to_object(p))
}

/// The 10 coefficients `a_ij(S, sMo)` of the section cubic (eq. 6–7), in
/// [`crate::cubic::MONOMIALS`] order, such that `F(x, y) = f(oP(x, y))`
/// exactly: the egg's implicit function restricted to the image plane.
///
/// In closed form, with `ox = Lx`, `oy = Ly`, `oz = Lz` the affine maps of
/// eq. 3: `F = Lx²/a² + (Ly²/b² + Lz²/c²)·(1 + (d² + 2d·Lx)/a²) − 1`.
/// In particular `a30 = (2d/a²)·u_x·(u_y²/b² + u_z²/c²)`.
///
/// ```
/// use sonoservo_geometry::{Egg, PlaneMap, section_coefficients, pose::pose_from_rpy};
/// use nalgebra::{Point2, Vector3};
/// let egg = Egg::paper();
/// let s_m_o = pose_from_rpy(&Vector3::new(0.0, -0.04, 0.0), &Vector3::new(0.3, -0.2, 0.5));
/// let f = section_coefficients(&egg, &s_m_o)?;
/// let p = Point2::new(0.01, -0.035);
/// let exact = egg.value(&PlaneMap::new(&s_m_o)?.to_object(&p));
/// assert!((f.eval(p.x, p.y) - exact).abs() < 1e-12);
/// # Ok::<(), sonoservo_geometry::GeometryError>(())
/// ```
pub fn section_coefficients(egg: &Egg, s_m_o: &Isometry3<f64>) -> Result<Cubic, GeometryError> {
    let map = PlaneMap::new(s_m_o)?;
    Ok(coefficients_of_map(egg, &map))
}

/// The factors of eq. 6 along the plane: `Lx, Ly, Lz` (eq. 3, affine),
/// `Q = Ly²/b² + Lz²/c²` and `K = 1 + (d² + 2d·Lx)/a²` as `(kx, ky, k0)`,
/// with the plane map they come from ([`PlaneMap::terms`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectionTerms {
    map: PlaneMap,
    lx: Cubic,
    ly: Cubic,
    lz: Cubic,
    q: Cubic,
    k: (f64, f64, f64),
}

#[inline]
fn section_terms(egg: &Egg, m: &PlaneMap) -> SectionTerms {
    let (a2, b2, c2) = (egg.a() * egg.a(), egg.b() * egg.b(), egg.c() * egg.c());
    let lx = Cubic::affine(m.u.x, m.w.x, m.q.x);
    let ly = Cubic::affine(m.u.y, m.w.y, m.q.y);
    let lz = Cubic::affine(m.u.z, m.w.z, m.q.z);
    let q = ly
        .mul_affine(m.u.y / b2, m.w.y / b2, m.q.y / b2)
        .add(&lz.mul_affine(m.u.z / c2, m.w.z / c2, m.q.z / c2));
    let d = egg.d();
    let k = (
        2.0 * d / a2 * m.u.x,
        2.0 * d / a2 * m.w.x,
        1.0 + (d * d + 2.0 * d * m.q.x) / a2,
    );
    SectionTerms {
        map: *m,
        lx,
        ly,
        lz,
        q,
        k,
    }
}

pub(crate) fn coefficients_of_map(egg: &Egg, m: &PlaneMap) -> Cubic {
    coefficients_of_terms(egg, &section_terms(egg, m))
}

#[inline]
fn coefficients_of_terms(egg: &Egg, t: &SectionTerms) -> Cubic {
    let m = &t.map;
    let a2 = egg.a() * egg.a();
    let (kx, ky, k0) = t.k;
    let mut f =
        t.lx.mul_affine(m.u.x / a2, m.w.x / a2, m.q.x / a2)
            .add(&t.q.mul_affine(kx, ky, k0));
    f.coeffs[0] -= 1.0;
    f
}

/// One point of the exact contour.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContourPoint {
    /// The point in the image plane, m.
    pub point: Point2<f64>,
    /// The unit outward normal of the section there.
    pub normal: Vector2<f64>,
    /// The angle of the ray that found it, rad.
    pub angle: f64,
}

impl Default for ContourPoint {
    fn default() -> Self {
        Self {
            point: Point2::origin(),
            normal: Vector2::x(),
            angle: 0.0,
        }
    }
}

/// An exact contour: points where `n` rays at equal angles from `origin` leave the oval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Contour {
    /// The rays' common origin, m.
    pub origin: Point2<f64>,
    /// The contour points, by increasing ray angle.
    pub points: Vec<ContourPoint>,
}

impl Contour {
    /// The centre of mass of the contour points: the paper's ray origin for
    /// the next image.
    pub fn centroid(&self) -> Point2<f64> {
        let n = self.points.len().max(1) as f64;
        let s = self
            .points
            .iter()
            .fold(Vector2::zeros(), |s, p| s + p.point.coords);
        Point2::from(s / n)
    }

    /// The points alone.
    pub fn positions(&self) -> Vec<Point2<f64>> {
        self.points.iter().map(|p| p.point).collect()
    }
}

/// The section of the egg by the image plane of a probe pose, known to be non-empty.
///
/// ```
/// use sonoservo_geometry::{Egg, Section, pose::pose_from_rpy};
/// use nalgebra::Vector3;
/// let s_m_o = pose_from_rpy(
///     &Vector3::new(-0.010, -0.040, 0.003),
///     &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
/// );
/// let section = Section::new(&Egg::paper(), &s_m_o)?;
/// let contour = section.contour(20, None)?;
/// for p in &contour.points {
///     assert!(section.cubic().eval(p.point.x, p.point.y).abs() < 1e-12);
/// }
/// # Ok::<(), sonoservo_geometry::GeometryError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Section {
    egg: Egg,
    map: PlaneMap,
    cubic: Cubic,
    interior: Point2<f64>,
    depth: f64,
}

impl Section {
    /// The section of `egg` by the image plane of `sMo`; an error if the plane
    /// misses the egg or only grazes it (depth below [`MIN_SECTION_DEPTH`]).
    pub fn new(egg: &Egg, s_m_o: &Isometry3<f64>) -> Result<Self, GeometryError> {
        let map = PlaneMap::new(s_m_o)?;
        let (interior, depth) = deepest_point(egg, &map);
        if !(depth >= MIN_SECTION_DEPTH) {
            return Err(GeometryError::PlaneMissesObject {
                depth,
                min: MIN_SECTION_DEPTH,
            });
        }
        Ok(Self {
            egg: *egg,
            map,
            cubic: coefficients_of_map(egg, &map),
            interior,
            depth,
        })
    }

    /// The section cubic `F` (eq. 6).
    pub fn cubic(&self) -> &Cubic {
        &self.cubic
    }

    /// The egg.
    pub fn egg(&self) -> &Egg {
        &self.egg
    }

    /// The plane's map to the object frame (eq. 3).
    pub fn plane_map(&self) -> &PlaneMap {
        &self.map
    }

    /// A point inside the section found from the geometry alone (no previous
    /// contour): the in-plane point deepest inside the egg in the normalised
    /// sense of [`Section::depth`].
    pub fn interior_point(&self) -> Point2<f64> {
        self.interior
    }

    /// How deep the plane cuts: `max over the plane of √ρ(ox) − ‖(oy/b, oz/c)‖`,
    /// where `√ρ(ox)` is the normalised radius of the egg's cross-section at
    /// `ox`. 1 for a plane through the widest section's centre, → 0 for a
    /// tangent plane.
    pub fn depth(&self) -> f64 {
        self.depth
    }

    /// Whether an image point lies strictly inside the section.
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        self.egg.contains(&self.map.to_object(p))
    }

    /// The unit outward normal of the section at a point of its boundary
    /// (the image-plane part of the egg's gradient, normalised).
    pub fn normal_at(&self, p: &Point2<f64>) -> Vector2<f64> {
        let g = self.egg.gradient(&self.map.to_object(p));
        Vector2::new(g.dot(&self.map.u), g.dot(&self.map.w)).normalize()
    }

    /// Where the ray from `origin` (inside the section) at `angle` leaves the
    /// oval: the smallest positive root of the cubic along the ray, so the
    /// curve's other, unbounded branch is never returned.
    pub fn ray(
        &self,
        origin: &Point2<f64>,
        angle: f64,
        index: usize,
    ) -> Result<ContourPoint, GeometryError> {
        finite("ray angle", angle)?;
        let dir = Vector2::new(angle.cos(), angle.sin());
        let t = self
            .exit_distance(origin, &dir)
            .ok_or(GeometryError::NoBoundaryCrossing { index, angle })?;
        let point = origin + dir * t;
        Ok(ContourPoint {
            point,
            normal: self.normal_at(&point),
            angle,
        })
    }

    /// Fills `out` with the contour found by `out.len()` rays at angles
    /// `2πk/n` from `origin` (default: [`Section::interior_point`]).
    /// Allocates nothing.
    pub fn contour_into(
        &self,
        origin: Option<Point2<f64>>,
        out: &mut [ContourPoint],
    ) -> Result<Point2<f64>, GeometryError> {
        let origin = self.check_origin(origin)?;
        let n = out.len();
        if n < MIN_RAYS {
            return Err(GeometryError::TooFewRays {
                got: n,
                min: MIN_RAYS,
            });
        }
        for (k, slot) in out.iter_mut().enumerate() {
            let angle = std::f64::consts::TAU * k as f64 / n as f64;
            *slot = self.ray(&origin, angle, k)?;
        }
        Ok(origin)
    }

    /// The contour found by `n` rays at equal angles from `origin` (default:
    /// [`Section::interior_point`]).
    pub fn contour(&self, n: usize, origin: Option<Point2<f64>>) -> Result<Contour, GeometryError> {
        let mut points = vec![ContourPoint::default(); n];
        let origin = self.contour_into(origin, &mut points)?;
        Ok(Contour { origin, points })
    }

    fn check_origin(&self, origin: Option<Point2<f64>>) -> Result<Point2<f64>, GeometryError> {
        let o = origin.unwrap_or(self.interior);
        finite("ray origin x", o.x)?;
        finite("ray origin y", o.y)?;
        if !self.contains(&o) {
            return Err(GeometryError::OriginOutsideSection { x: o.x, y: o.y });
        }
        Ok(o)
    }

    /// Distance along `dir` (unit) from an interior `origin` to the first
    /// crossing of the egg's surface.
    fn exit_distance(&self, origin: &Point2<f64>, dir: &Vector2<f64>) -> Option<f64> {
        let egg = &self.egg;
        let p = self.map.to_object(origin);
        let d3 = self.map.u * dir.x + self.map.w * dir.y;
        let (a2, b2, c2) = (egg.a() * egg.a(), egg.b() * egg.b(), egg.c() * egg.c());
        // g(t) = f(p + t·d3) = c0 + c1 t + c2 t² + c3 t³, expanded exactly.
        let q0 = p.y * p.y / b2 + p.z * p.z / c2;
        let q1 = 2.0 * (p.y * d3.y / b2 + p.z * d3.z / c2);
        let q2 = d3.y * d3.y / b2 + d3.z * d3.z / c2;
        let k0 = egg.factor(p.x);
        let k1 = 2.0 * egg.d() * d3.x / a2;
        let c = [
            p.x * p.x / a2 + q0 * k0 - 1.0,
            2.0 * p.x * d3.x / a2 + q1 * k0 + q0 * k1,
            d3.x * d3.x / a2 + q2 * k0 + q1 * k1,
            q2 * k1,
        ];
        let g = |t: f64| ((c[3] * t + c[2]) * t + c[1]) * t + c[0];
        let dg = |t: f64| (3.0 * c[3] * t + 2.0 * c[2]) * t + c[1];
        if !(c[0] < 0.0) {
            return None;
        }
        // The egg fits in its box, so the exit lies within the box's diagonal.
        let t_max = 2.0 * egg.half_extents().norm();
        // Split [0, t_max] at the critical points of g; g is monotone between
        // them, so the first interval with a sign change holds the exit.
        let mut breaks = [0.0, t_max, t_max, t_max];
        let mut nb = 1;
        for r in quadratic_roots(3.0 * c[3], 2.0 * c[2], c[1])
            .into_iter()
            .flatten()
        {
            if r > 0.0 && r < t_max {
                breaks[nb] = r;
                nb += 1;
            }
        }
        breaks[1..nb].sort_by(f64::total_cmp);
        breaks[nb] = t_max;
        for win in breaks[..=nb].windows(2) {
            let (lo, hi) = (win[0], win[1]);
            if g(lo) < 0.0 && g(hi) >= 0.0 {
                return Some(bracketed_root(&g, &dg, lo, hi));
            }
        }
        None
    }
}

/// Real roots of `a t² + b t + c` (stable form; handles a = 0).
fn quadratic_roots(a: f64, b: f64, c: f64) -> [Option<f64>; 2] {
    let scale = a.abs().max(b.abs()).max(c.abs());
    if scale == 0.0 {
        return [None, None];
    }
    if a.abs() <= 1e-14 * scale {
        return if b != 0.0 {
            [Some(-c / b), None]
        } else {
            [None, None]
        };
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return [None, None];
    }
    let q = -0.5 * (b + b.signum() * disc.sqrt());
    if q == 0.0 {
        return [Some(0.0), None];
    }
    [Some(q / a), Some(c / q)]
}

/// Root of `g` in `[lo, hi]` with `g(lo) < 0 ≤ g(hi)`: Newton steps kept
/// inside a shrinking bracket, bisection when Newton leaves it.
fn bracketed_root(
    g: &impl Fn(f64) -> f64,
    dg: &impl Fn(f64) -> f64,
    mut lo: f64,
    mut hi: f64,
) -> f64 {
    let mut t = 0.5 * (lo + hi);
    for _ in 0..200 {
        let v = g(t);
        if v < 0.0 {
            lo = t;
        } else {
            hi = t;
        }
        if v == 0.0 || hi - lo <= 4.0 * f64::EPSILON * hi.abs().max(f64::MIN_POSITIVE) {
            break;
        }
        let d = dg(t);
        let newton = t - v / d;
        t = if d != 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (t - lo).min(hi - t) <= 0.0 {
            t = 0.5 * (lo + hi);
        }
    }
    // The bracket end where g ≥ 0 is the boundary point from the inside side.
    if g(t).abs() <= g(hi).abs() { t } else { hi }
}

/// The in-plane point maximising `√ρ(ox) − ‖(oy/b, oz/c)‖` and that maximum.
///
/// The egg is `{‖(oy/b, oz/c)‖ ≤ √ρ(ox), |ox| ≤ a}` with `√ρ` concave, so the
/// negated objective is convex on the plane. Parametrise the plane by `σ`
/// along the in-plane gradient of `ox` and `τ` across it: for fixed `σ` the
/// best `τ` is a closed-form projection, and the remaining 1-D convex problem
/// in `σ` is solved by golden-section search.
fn deepest_point(egg: &Egg, m: &PlaneMap) -> (Point2<f64>, f64) {
    let yz = |v: &Vector3<f64>| Vector2::new(v.y / egg.b(), v.z / egg.c());
    let gx = Vector2::new(m.u.x, m.w.x);
    let gn = gx.norm();
    let lift = |p: &Vector2<f64>| m.u * p.x + m.w * p.y;
    if gn < 1e-12 {
        // ox is constant on the plane: the plane is a cross-section.
        let ox = m.q.x;
        // Minimise ‖Y(q) + A p‖ with A = [Y(u) Y(w)] (invertible here).
        let (yu, yw, yq) = (yz(&m.u), yz(&m.w), yz(&m.q));
        let det = yu.x * yw.y - yw.x * yu.y;
        let p = if det.abs() > 0.0 {
            Vector2::new(
                -(yw.y * yq.x - yw.x * yq.y) / det,
                -(-yu.y * yq.x + yu.x * yq.y) / det,
            )
        } else {
            Vector2::zeros()
        };
        let depth = egg.section_radius2(ox).sqrt() - (yq + yu * p.x + yw * p.y).norm();
        let depth = if ox.abs() < egg.a() { depth } else { -1.0 };
        return (Point2::from(p), depth);
    }
    let g_hat = gx / gn;
    let n_hat = Vector2::new(-g_hat.y, g_hat.x);
    // Base point where ox = 0; ox = σ·gn along g_hat from there.
    let base = -gx * (m.q.x / (gn * gn));
    let y0 = yz(&(m.q + lift(&base)));
    let yg = yz(&lift(&g_hat));
    let yn = yz(&lift(&n_hat));
    let yn2 = yn.norm_squared();
    let best_tau = |sigma: f64| -(y0 + yg * sigma).dot(&yn) / yn2;
    let phi = |sigma: f64| {
        let tau = best_tau(sigma);
        (y0 + yg * sigma + yn * tau).norm() - egg.section_radius2(sigma * gn).sqrt()
    };
    let (mut lo, mut hi) = (-egg.a() / gn, egg.a() / gn);
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = hi - r * (hi - lo);
    let mut x2 = lo + r * (hi - lo);
    let (mut f1, mut f2) = (phi(x1), phi(x2));
    // σ is a length in the plane. The depth is a maximum, so its error is
    // quadratic in the argmax's: a bracket of 1e-9·a gives it to ~1e-18.
    // (About 45 steps for a plane at an angle; more when the plane is nearly
    // perpendicular to the egg axis and the σ range is huge.)
    let tol = 1e-9 * egg.a();
    for _ in 0..200 {
        if hi - lo <= tol {
            break;
        }
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - r * (hi - lo);
            f1 = phi(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + r * (hi - lo);
            f2 = phi(x2);
        }
    }
    let sigma = 0.5 * (lo + hi);
    let p = base + g_hat * sigma + n_hat * best_tau(sigma);
    (Point2::from(p), -phi(sigma))
}

#[cfg(test)]
mod tests;
