//! Fitting the image cubic to contour points (section V.B): Gradient-one
//! fitting (Tasdizen, Tarel & Cooper, IEEE TIP 9(3), 2000) and a plain
//! algebraic fit as a baseline.
//!
//! Both fit in centred, unit-RMS coordinates `p' = (p − c)/σ` (the monomials
//! of metre-sized coordinates span 10⁻⁶…1 and would ruin the conditioning)
//! and map the result back exactly: `F(p) = F'((p − c)/σ)`.

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};
use sonoservo_geometry::{Cubic, N_COEFFS};

use crate::error::FeatureError;
use crate::lsq::RowQr;

/// Fewest points a cubic fit accepts: a cubic curve has 9 degrees of freedom.
pub const MIN_FIT_POINTS: usize = 9;

/// Below this reciprocal condition estimate the fit is called rank-deficient.
const MIN_RCOND: f64 = 1e-13;

/// Options of [`gradient_one_fit`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GradientOneOptions {
    /// Weight μ of the per-point gradient rows against the algebraic rows
    /// `F'(p'_k) = 0`, in normalised coordinates; ≥ 0, and > 0 in the
    /// [`GradientForm::Full`] form, where these rows alone fix the scale.
    ///
    /// Default 0 in the default [`GradientForm::Split`] form: the single
    /// scale row `mean ∇F'·n = 1` fixes the curve's scale and sign, and no
    /// per-point row pulls it off the points. Measured (`docs/features.md`):
    /// the Full form is biased in proportion to μ, because the true section
    /// cubic has no unit gradient (relative feature error 11 at Tasdizen's
    /// μ = 1, 7e-2 at μ = 1e-6 at one pose of the paper's egg, up to 1e3 at
    /// symmetric poses); the Split form's tangent rows are exact with exact
    /// normals, but normals estimated from 20 points can be off by 0.8 rad on
    /// an elongated section, and then even μ = 1e-14 leaves 3.5e-6. Under
    /// ±1 px noise every μ ≤ 1e-4 gives the same feature error and larger μ
    /// is worse. Use μ > 0 only with trustworthy normals.
    pub mu: f64,
    /// Ridge weight κ: adds `κ·‖a'‖²` to the cost (normalised coordinates).
    /// Default 0 (off).
    pub ridge: f64,
    /// How the gradient condition `∇F' = n` enters the fit.
    pub form: GradientForm,
}

/// The two forms of the gradient condition of [`gradient_one_fit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GradientForm {
    /// Tasdizen et al.'s rows `√μ·∇F'(p'_k) = √μ·n_k`, as published. Biased on
    /// exact data in proportion to μ, since the true `F` has no unit gradient.
    Full,
    /// The same condition split along and across the curve: per point the
    /// tangential part `√μ·∇F'(p'_k)·t_k = 0` (which the true curve meets
    /// exactly), and one row for the normal part on average,
    /// `mean_k ∇F'(p'_k)·n_k = 1`, which only fixes the scale and sign of `F`.
    /// Unbiased on exact data for every μ.
    #[default]
    Split,
}

impl Default for GradientOneOptions {
    fn default() -> Self {
        Self {
            mu: 0.0,
            ridge: 0.0,
            form: GradientForm::Split,
        }
    }
}

/// The outcome of a fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// The fitted cubic in the points' own (metric) coordinates. Its overall
    /// scale is arbitrary; use [`crate::features`] to normalise it.
    pub cubic: Cubic,
    /// The fit's cubic in normalised coordinates `p' = (p − centre)/scale`.
    pub normalised: Cubic,
    /// Centroid of the points.
    pub centre: Point2<f64>,
    /// RMS distance of the points from their centroid.
    pub scale: f64,
    /// RMS of `F'(p'_k)` over the points: the algebraic residual.
    pub algebraic_rms: f64,
    /// Smallest over largest diagonal of the triangular factor.
    pub rcond: f64,
    /// Number of points used.
    pub points: usize,
}

/// Centroid and RMS radius of the points; errors on non-finite input.
fn normalisation(points: &[Point2<f64>]) -> Result<(Point2<f64>, f64), FeatureError> {
    if points.len() < MIN_FIT_POINTS {
        return Err(FeatureError::TooFewPoints {
            got: points.len(),
            min: MIN_FIT_POINTS,
        });
    }
    if points.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(FeatureError::NonFinite {
            what: "contour point",
        });
    }
    let n = points.len() as f64;
    let c = points.iter().fold(Vector2::zeros(), |s, p| s + p.coords) / n;
    let var = points
        .iter()
        .map(|p| (p.coords - c).norm_squared())
        .sum::<f64>()
        / n;
    let scale = var.sqrt();
    if !(scale > 0.0 && scale.is_finite()) {
        return Err(FeatureError::RankDeficient { rcond: 0.0 });
    }
    Ok((Point2::from(c), scale))
}

fn report(
    normalised: Cubic,
    centre: Point2<f64>,
    scale: f64,
    points: &[Point2<f64>],
    rcond: f64,
) -> FitReport {
    let inv = 1.0 / scale;
    let cubic = normalised.substitute_affine(inv, -centre.x * inv, -centre.y * inv);
    let ss: f64 = points
        .iter()
        .map(|p| {
            let q = (p - centre) * inv;
            normalised.eval(q.x, q.y).powi(2)
        })
        .sum();
    FitReport {
        cubic,
        normalised,
        centre,
        scale,
        algebraic_rms: (ss / points.len() as f64).sqrt(),
        rcond,
        points: points.len(),
    }
}

fn check_options(opts: &GradientOneOptions) -> Result<(), FeatureError> {
    let mu_ok = match opts.form {
        GradientForm::Full => opts.mu > 0.0,
        GradientForm::Split => opts.mu >= 0.0,
    };
    if !(opts.mu.is_finite() && mu_ok) {
        return Err(FeatureError::InvalidOption {
            name: "mu",
            value: opts.mu,
            reason: "must be finite, and positive in the full form (non-negative in the split form)",
        });
    }
    if !(opts.ridge.is_finite() && opts.ridge >= 0.0) {
        return Err(FeatureError::InvalidOption {
            name: "ridge",
            value: opts.ridge,
            reason: "must be finite and non-negative",
        });
    }
    Ok(())
}

/// Gradient-one fit of a cubic to points with unit outward normals:
/// `min Σ F'(p'_k)² + μ Σ ‖∇F'(p'_k) − n_k‖² + κ‖a'‖²` (normalised coordinates).
///
/// ```
/// use sonoservo_features::{GradientOneOptions, features, gradient_one_fit};
/// use sonoservo_geometry::{Egg, Section, pose::pose_from_rpy};
/// use nalgebra::Vector3;
/// let s_m_o = pose_from_rpy(
///     &Vector3::new(-0.010, -0.040, 0.003),
///     &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
/// );
/// let section = Section::new(&Egg::paper(), &s_m_o)?;
/// let contour = section.contour(20, None)?;
/// let pts: Vec<_> = contour.points.iter().map(|c| c.point).collect();
/// let nrm: Vec<_> = contour.points.iter().map(|c| c.normal).collect();
/// let fit = gradient_one_fit(&pts, &nrm, &GradientOneOptions::default())?;
/// let (s, s_true) = (features(&fit.cubic)?, features(section.cubic())?);
/// assert!((s - s_true).norm() < 1e-6 * s_true.norm());
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub fn gradient_one_fit(
    points: &[Point2<f64>],
    normals: &[Vector2<f64>],
    opts: &GradientOneOptions,
) -> Result<FitReport, FeatureError> {
    if points.len() != normals.len() {
        return Err(FeatureError::LengthMismatch {
            points: points.len(),
            normals: normals.len(),
        });
    }
    if normals
        .iter()
        .any(|n| !(n.x.is_finite() && n.y.is_finite()))
    {
        return Err(FeatureError::NonFinite { what: "normal" });
    }
    gradient_one_with(points, opts, |k| Ok(normals[k]))
}

/// Gradient-one fit of an ordered closed contour (points by increasing angle
/// around the object, either direction), with the normals estimated from
/// neighbouring points by [`contour_normal`]. Allocates nothing.
///
/// ```
/// use sonoservo_features::{GradientOneOptions, features, gradient_one_fit_ordered};
/// use sonoservo_geometry::{Egg, Section, pose::pose_from_rpy};
/// use nalgebra::Vector3;
/// let s_m_o = pose_from_rpy(&Vector3::new(-0.01, -0.04, 0.003), &Vector3::new(-0.35, 0.52, -0.7));
/// let section = Section::new(&Egg::paper(), &s_m_o)?;
/// let pts: Vec<_> = section.contour(20, None)?.points.iter().map(|c| c.point).collect();
/// let fit = gradient_one_fit_ordered(&pts, &GradientOneOptions::default())?;
/// let (s, truth) = (features(&fit.cubic)?, features(section.cubic())?);
/// assert!((s - truth).norm() < 1e-6 * truth.norm());
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub fn gradient_one_fit_ordered(
    points: &[Point2<f64>],
    opts: &GradientOneOptions,
) -> Result<FitReport, FeatureError> {
    let orientation = orientation(points);
    gradient_one_with(points, opts, |k| contour_normal(points, k, orientation))
}

fn gradient_one_with(
    points: &[Point2<f64>],
    opts: &GradientOneOptions,
    normal: impl Fn(usize) -> Result<Vector2<f64>, FeatureError>,
) -> Result<FitReport, FeatureError> {
    check_options(opts)?;
    let (centre, scale) = normalisation(points)?;
    let inv = 1.0 / scale;
    let w = opts.mu.sqrt();
    let mut qr = RowQr::new();
    // Split form: the mean of ∇F'·n over the points, one scale row.
    let mut scale_row = [0.0; N_COEFFS];
    for (k, p) in points.iter().enumerate() {
        let q = (p - centre) * inv;
        let n = normal(k)?;
        qr.push(Cubic::monomials(q.x, q.y), 0.0);
        let (gx, gy) = Cubic::monomial_gradients(q.x, q.y);
        match opts.form {
            GradientForm::Full => {
                qr.push(gx.map(|v| v * w), w * n.x);
                qr.push(gy.map(|v| v * w), w * n.y);
            }
            GradientForm::Split => {
                // t = n rotated by +90°.
                qr.push(
                    std::array::from_fn(|i| w * (-n.y * gx[i] + n.x * gy[i])),
                    0.0,
                );
                for (s, (x, y)) in scale_row.iter_mut().zip(gx.iter().zip(gy.iter())) {
                    *s += (n.x * x + n.y * y) / points.len() as f64;
                }
            }
        }
    }
    if opts.form == GradientForm::Split {
        qr.push(scale_row, 1.0);
    }
    // With μ = 0 the tangent rows above are zero rows, which RowQr skips.
    if opts.ridge > 0.0 {
        let r = opts.ridge.sqrt();
        for k in 0..N_COEFFS {
            let mut row = [0.0; N_COEFFS];
            row[k] = r;
            qr.push(row, 0.0);
        }
    }
    let rcond = qr.rcond();
    if !(rcond > MIN_RCOND) {
        return Err(FeatureError::RankDeficient { rcond });
    }
    let a = Cubic::new(qr.solve());
    if !a.is_finite() {
        return Err(FeatureError::RankDeficient { rcond });
    }
    debug_assert!(qr.rss().is_finite());
    Ok(report(a, centre, scale, points, rcond))
}

/// The plain algebraic fit: `min Σ F'(p'_k)²` subject to `‖a'‖ = 1` in
/// normalised coordinates (the smallest right singular vector): the
/// classical baseline.
///
/// ```
/// use sonoservo_features::algebraic_fit;
/// use nalgebra::Point2;
/// // Points of the cubic y = x³ − x (a line through none of them would not do).
/// let pts: Vec<_> = (0..12).map(|k| { let x = -1.2 + 0.2 * k as f64; Point2::new(x, x * x * x - x) }).collect();
/// let fit = algebraic_fit(&pts)?;
/// assert!(fit.algebraic_rms < 1e-12);
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub fn algebraic_fit(points: &[Point2<f64>]) -> Result<FitReport, FeatureError> {
    let (centre, scale) = normalisation(points)?;
    let inv = 1.0 / scale;
    let mut qr = RowQr::new();
    for p in points {
        let q = (p - centre) * inv;
        qr.push(Cubic::monomials(q.x, q.y), 0.0);
    }
    let (v, _) = qr.null_vector();
    let a = Cubic::new(v);
    if !a.is_finite() || a.coeffs.iter().all(|c| *c == 0.0) {
        return Err(FeatureError::RankDeficient { rcond: qr.rcond() });
    }
    Ok(report(a, centre, scale, points, qr.rcond()))
}

/// +1 if the closed polygon runs counter-clockwise, −1 if clockwise, 0 if flat.
fn orientation(points: &[Point2<f64>]) -> f64 {
    let n = points.len();
    let mut area2 = 0.0;
    for k in 0..n {
        let (p, q) = (points[k], points[(k + 1) % n]);
        area2 += p.x * q.y - q.x * p.y;
    }
    if area2 > 0.0 {
        1.0
    } else if area2 < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The unit outward normal at point `k` of an ordered closed contour, from
/// the circle through it and its two neighbours: the tangent there is
/// `(C−B)/|C−B|² − (A−B)/|A−B|²` (B inverted to infinity maps the circle to
/// a line parallel to its tangent at B). Exact on circles, second-order on
/// smooth curves, where the plain chord `C − A` is only first-order on
/// unevenly spaced points.
pub fn contour_normal(
    points: &[Point2<f64>],
    k: usize,
    orientation: f64,
) -> Result<Vector2<f64>, FeatureError> {
    let n = points.len();
    if n < 3 || k >= n || orientation == 0.0 {
        return Err(FeatureError::TooFewPoints { got: n, min: 3 });
    }
    let (a, b, c) = (points[(k + n - 1) % n], points[k], points[(k + 1) % n]);
    let (ba, bc) = (a - b, c - b);
    let (la, lc) = (ba.norm_squared(), bc.norm_squared());
    if !(la > 0.0 && lc > 0.0) {
        return Err(FeatureError::RankDeficient { rcond: 0.0 });
    }
    let mut t = bc / lc - ba / la;
    if !(t.norm() > 0.0 && t.norm().is_finite()) {
        t = c - a;
    }
    let t = t.normalize();
    // Counter-clockwise travel: the outside is on the right.
    let nrm = Vector2::new(t.y, -t.x) * orientation;
    if nrm.x.is_finite() && nrm.y.is_finite() {
        Ok(nrm)
    } else {
        Err(FeatureError::NonFinite { what: "normal" })
    }
}

/// Unit outward normals of an ordered closed contour, into `out`.
///
/// ```
/// use sonoservo_features::estimate_normals;
/// use nalgebra::{Point2, Vector2};
/// let square_ish: Vec<_> = (0..8).map(|k| {
///     let t = std::f64::consts::TAU * k as f64 / 8.0;
///     Point2::new(t.cos(), t.sin())
/// }).collect();
/// let mut n = vec![Vector2::zeros(); 8];
/// estimate_normals(&square_ish, &mut n)?;
/// assert!((n[0] - Vector2::x()).norm() < 1e-12);
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub fn estimate_normals(
    points: &[Point2<f64>],
    out: &mut [Vector2<f64>],
) -> Result<(), FeatureError> {
    if points.len() != out.len() {
        return Err(FeatureError::LengthMismatch {
            points: points.len(),
            normals: out.len(),
        });
    }
    if points.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(FeatureError::NonFinite {
            what: "contour point",
        });
    }
    let o = orientation(points);
    for (k, slot) in out.iter_mut().enumerate() {
        *slot = contour_normal(points, k, o)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle(n: usize, r: f64, cx: f64, cy: f64) -> Vec<Point2<f64>> {
        (0..n)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / n as f64;
                Point2::new(cx + r * t.cos(), cy + r * t.sin())
            })
            .collect()
    }

    #[test]
    fn normals_of_a_circle_are_radial_in_both_orientations() {
        let mut pts = circle(12, 0.02, 0.01, -0.04);
        let mut n = vec![Vector2::zeros(); 12];
        estimate_normals(&pts, &mut n).unwrap();
        for (p, v) in pts.iter().zip(&n) {
            let radial = (p - Point2::new(0.01, -0.04)).normalize();
            assert!((v - radial).norm() < 1e-12);
        }
        pts.reverse();
        estimate_normals(&pts, &mut n).unwrap();
        for (p, v) in pts.iter().zip(&n) {
            let radial = (p - Point2::new(0.01, -0.04)).normalize();
            assert!((v - radial).norm() < 1e-12);
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let pts = circle(20, 0.02, 0.0, 0.0);
        let nrm = vec![Vector2::x(); 19];
        let o = GradientOneOptions::default();
        assert!(matches!(
            gradient_one_fit(&pts, &nrm, &o),
            Err(FeatureError::LengthMismatch { .. })
        ));
        assert!(matches!(
            gradient_one_fit_ordered(&pts[..5], &o),
            Err(FeatureError::TooFewPoints { .. })
        ));
        let mut nan = pts.clone();
        nan[3].x = f64::NAN;
        assert!(matches!(
            gradient_one_fit_ordered(&nan, &o),
            Err(FeatureError::NonFinite { .. })
        ));
        assert!(matches!(
            algebraic_fit(&nan),
            Err(FeatureError::NonFinite { .. })
        ));
        let same = vec![Point2::new(1.0, 2.0); 20];
        assert!(gradient_one_fit_ordered(&same, &o).is_err());
        assert!(algebraic_fit(&same).is_err());
        let line: Vec<_> = (0..20)
            .map(|k| Point2::new(k as f64, 2.0 * k as f64))
            .collect();
        assert!(gradient_one_fit_ordered(&line, &o).is_err());
        let full = GradientOneOptions {
            mu: 0.0,
            form: GradientForm::Full,
            ..o
        };
        assert!(matches!(
            gradient_one_fit_ordered(&pts, &full),
            Err(FeatureError::InvalidOption { .. })
        ));
        for bad in [-1.0, f64::NAN] {
            let opts = GradientOneOptions { mu: bad, ..o };
            assert!(matches!(
                gradient_one_fit_ordered(&pts, &opts),
                Err(FeatureError::InvalidOption { .. })
            ));
        }
        let opts = GradientOneOptions { ridge: -1.0, ..o };
        assert!(matches!(
            gradient_one_fit_ordered(&pts, &opts),
            Err(FeatureError::InvalidOption { .. })
        ));
    }

    #[test]
    fn a_circle_does_not_determine_a_cubic() {
        // Every `circle × line` is a cubic through the points: the fit must
        // say so rather than return one of them as if it were the answer.
        let pts = circle(20, 0.02, 0.01, -0.04);
        assert!(matches!(
            gradient_one_fit_ordered(&pts, &GradientOneOptions::default()),
            Err(FeatureError::RankDeficient { .. })
        ));
        // Tasdizen's full form with a real weight regularises the choice.
        let full = GradientOneOptions {
            mu: 1.0,
            form: GradientForm::Full,
            ..Default::default()
        };
        let fit = gradient_one_fit_ordered(&pts, &full).unwrap();
        assert!(fit.algebraic_rms < 1e-9, "{}", fit.algebraic_rms);
        // The algebraic fit returns one null vector; it passes through the points.
        let alg = algebraic_fit(&pts).unwrap();
        assert!(alg.algebraic_rms < 1e-9);
    }
}
