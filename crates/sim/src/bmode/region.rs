//! Objects that are not eggs in the synthesiser: where each row's samples
//! lie inside the object, from the sections of the planes at the
//! elevation samples' offsets (traced by rays for an implicit shape, exact
//! for a mesh), crossed row by row (a scan-line fill). The egg keeps its
//! equation in the lattice's inner loop.

use nalgebra::{Isometry3, Point2, Translation3};
use sonoservo_geometry::GeometryError;
use sonoservo_geometry::shape::section_samples;

use super::lattice::{ELEVATION_SAMPLES, MAX_SPANS, Spans};
use super::pipeline::RowPlan;
use crate::SimError;
use crate::moments::{Body, Contour};

/// Rays that trace an implicit shape's section: the polygon's chords then
/// stray from the contour by `R·π²/(2·180²)`, 1.5 µm for `R` = 1 cm.
const RAYS: usize = 180;

/// The contour of `body`'s section by the plane `e` (m) along the probe's
/// z from that of `sMo`; None where it misses the body.
fn contour(body: &Body, s_m_o: &Isometry3<f64>, e: f64) -> Result<Option<Contour>, SimError> {
    let pose = Translation3::new(0.0, 0.0, -e) * s_m_o;
    let cut = match body {
        Body::Shape(shape) => section_samples(shape, &pose, RAYS)
            .map(|c| Contour::one(c.samples.iter().map(|s| s.point).collect())),
        Body::Mesh(mesh) => mesh.section(&pose).map(|c| Contour {
            points: c.points,
            loop_ends: c.loop_ends,
        }),
    };
    match cut {
        Ok(loops) => Ok(Some(loops)),
        Err(GeometryError::PlaneMissesObject { .. }) => Ok(None),
        Err(e) => Err(SimError::Invalid(format!("B-mode: {e}"))),
    }
}

/// Where the row at image depth `y` is inside `polygon`: the column
/// intervals, column `c` being at `x0 + c·dx`.
fn spans_of(polygon: &Contour, y: f64, x0: f64, dx: f64) -> Result<Spans, SimError> {
    let mut xs = [0.0f64; 2 * MAX_SPANS];
    let mut n = 0;
    for (a, b) in polygon.edges() {
        // Half-open in y, so a vertex on the row counts once.
        if (a.y <= y) != (b.y <= y) {
            if n == xs.len() {
                return Err(SimError::Invalid(format!(
                    "B-mode: a row crosses the section more than {} times",
                    2 * MAX_SPANS
                )));
            }
            xs[n] = a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y);
            n += 1;
        }
    }
    let xs = &mut xs[..n];
    xs.sort_by(f64::total_cmp);
    let mut spans = Spans::default();
    for pair in xs.chunks_exact(2) {
        spans.s[spans.n] = (((pair[0] - x0) / dx) as f32, ((pair[1] - x0) / dx) as f32);
        spans.n += 1;
    }
    Ok(spans)
}

/// Where the arc of radius `rho` about `centre` (a convex array's row:
/// the point at beam angle `θ` is `centre + ρ·(sin θ, −cos θ)`) is inside
/// `polygon`: intervals of the beam index, beam `b` being at angle
/// `θ0 + b·dθ`, over the beams `[0, beams)`.
fn arc_spans_of(
    polygon: &Contour,
    centre: Point2<f64>,
    rho: f64,
    (theta0, d_theta, beams): (f64, f64, usize),
) -> Result<Spans, SimError> {
    let too_many = || {
        SimError::Invalid(format!(
            "B-mode: a depth's arc crosses the section more than {} times",
            2 * MAX_SPANS
        ))
    };
    let mut thetas = [0.0f64; 4 * MAX_SPANS];
    let mut n = 0;
    for (a, b) in polygon.edges() {
        let d = b - a;
        let f = a - centre;
        // |f + s·d| = ρ for s in [0, 1): half-open, so a vertex on the arc
        // counts once.
        let (qa, qb, qc) = (d.norm_squared(), f.dot(&d), f.norm_squared() - rho * rho);
        let disc = qb * qb - qa * qc;
        if !(qa > 0.0 && disc >= 0.0) {
            continue;
        }
        let root = disc.sqrt();
        for s in [(-qb - root) / qa, (-qb + root) / qa] {
            if (0.0..1.0).contains(&s) {
                if n == thetas.len() {
                    return Err(too_many());
                }
                let p = f + d * s;
                thetas[n] = p.x.atan2(-p.y);
                n += 1;
            }
        }
    }
    let thetas = &mut thetas[..n];
    thetas.sort_by(f64::total_cmp);
    // The arc is cut at θ = ±π, behind the array: inside there or not.
    let pi = std::f64::consts::PI;
    let mut inside = polygon.contains(&(centre + nalgebra::Vector2::new(0.0, rho)));
    let mut from = -pi;
    let mut spans = Spans::default();
    let beam = |t: f64| (t - theta0) / d_theta;
    let mut emit = |lo: f64, hi: f64| -> Result<(), SimError> {
        let (lo, hi) = (beam(lo).max(0.0), beam(hi).min(beams as f64));
        if lo < hi {
            if spans.n == MAX_SPANS {
                return Err(too_many());
            }
            spans.s[spans.n] = (lo as f32, hi as f32);
            spans.n += 1;
        }
        Ok(())
    };
    for &t in thetas.iter() {
        if inside {
            emit(from, t)?;
        }
        from = t;
        inside = !inside;
    }
    if inside {
        emit(from, pi)?;
    }
    Ok(spans)
}

/// How a frame's rows sample the image plane.
#[derive(Debug, Clone, Copy)]
pub(super) enum Rows {
    /// A linear array: row `r` at image depth `y0 + r·dy`, column `c` at
    /// `x0 + c·dx`.
    Linear { y: (f64, f64), x: (f64, f64) },
    /// A convex array: row `r` on the arc of radius `ρ0 + r·dρ` about
    /// `centre`, beam `b` at angle `θ0 + b·dθ`, `beams` of them.
    Convex {
        centre: Point2<f64>,
        rho: (f64, f64),
        theta: (f64, f64),
        beams: usize,
    },
}

/// Fills every row's spans for `body` seen from `sMo`: the elevation
/// samples at `offsets` (m along the probe's z), the rows as `layout` says.
pub(super) fn fill_spans(
    body: &Body,
    s_m_o: &Isometry3<f64>,
    offsets: [f64; ELEVATION_SAMPLES],
    rows: &mut [RowPlan],
    layout: Rows,
) -> Result<(), SimError> {
    for (k, &e) in offsets.iter().enumerate() {
        let polygon = contour(body, s_m_o, e)?;
        let Some(p) = polygon.filter(|p| p.points.len() >= 3) else {
            for rp in rows.iter_mut() {
                rp.paths[k].spans = Spans::default();
            }
            continue;
        };
        // The rows that can meet the section, found once per plane: most
        // rows miss it, and their crossing tests were most of the cost.
        let reach = match layout {
            Rows::Linear { .. } => p
                .points
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| {
                    (lo.min(q.y), hi.max(q.y))
                }),
            Rows::Convex { centre, .. } => {
                let far = p
                    .points
                    .iter()
                    .map(|q| (q - centre).norm())
                    .fold(0.0, f64::max);
                // Inside the nearest edge's distance an arc has no
                // crossing: wholly inside (the section holds the centre
                // of curvature) or wholly outside.
                let near = if p.contains(&centre) {
                    0.0
                } else {
                    p.edge_distance(&centre)
                };
                (near, far)
            }
        };
        for (r, rp) in rows.iter_mut().enumerate() {
            let r = r as f64;
            rp.paths[k].spans = match layout {
                Rows::Linear { y, x } => {
                    let y = y.0 + r * y.1;
                    if y < reach.0 || y > reach.1 {
                        Spans::default()
                    } else {
                        spans_of(&p, y, x.0, x.1)?
                    }
                }
                Rows::Convex {
                    centre,
                    rho,
                    theta,
                    beams,
                } => {
                    let rho = rho.0 + r * rho.1;
                    if rho < reach.0 || rho > reach.1 {
                        Spans::default()
                    } else {
                        arc_spans_of(&p, centre, rho, (theta.0, theta.1, beams))?
                    }
                }
            };
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(points: &[Point2<f64>]) -> Contour {
        Contour::one(points.to_vec())
    }

    #[test]
    fn a_square_gives_one_span_per_row_it_crosses() {
        let sq = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)].map(|(x, y)| Point2::new(x, y));
        let s = spans_of(&one(&sq), 0.5, -1.0, 0.5).unwrap();
        assert_eq!(s.n, 1);
        assert_eq!(s.s[0], (2.0, 6.0));
        assert_eq!(spans_of(&one(&sq), 1.5, -1.0, 0.5).unwrap().n, 0);
        // A U shape: two spans across its arms.
        let u = [
            (0.0, 0.0),
            (3.0, 0.0),
            (3.0, 2.0),
            (2.0, 2.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (0.0, 2.0),
        ]
        .map(|(x, y)| Point2::new(x, y));
        let s = spans_of(&one(&u), 1.5, 0.0, 1.0).unwrap();
        assert_eq!(s.n, 2);
        assert_eq!(&s.s[..2], &[(0.0, 1.0), (2.0, 3.0)]);
        // A square with a square hole (run clockwise, as a mesh's section
        // gives it): two spans across the hole, one below it.
        let ring = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]
            .into_iter()
            .chain([(1.0, 1.0), (1.0, 3.0), (3.0, 3.0), (3.0, 1.0)])
            .map(|(x, y)| Point2::new(x, y))
            .collect();
        let holed = Contour {
            points: ring,
            loop_ends: vec![4, 8],
        };
        let s = spans_of(&holed, 2.0, 0.0, 1.0).unwrap();
        assert_eq!(&s.s[..s.n], &[(0.0, 1.0), (3.0, 4.0)]);
        assert_eq!(spans_of(&holed, 0.5, 0.0, 1.0).unwrap().n, 1);
        assert!(!holed.contains(&Point2::new(2.0, 2.0)));
        assert!(holed.contains(&Point2::new(0.5, 2.0)));
        assert!((holed.edge_distance(&Point2::new(2.0, 2.0)) - 1.0).abs() < 1e-12);
    }

    /// A convex row's arc through a square: the span between the angles
    /// where the arc meets the square's sides, in beams; none where the
    /// arc passes by; and the arc's cut behind the array inside a polygon
    /// that surrounds the whole circle.
    #[test]
    fn an_arc_gives_the_beams_inside_a_polygon() {
        let centre = Point2::new(0.0, 1.0);
        // The arc of radius 2 passes y = −1 at θ = 0; the square spans
        // x in [−0.5, 0.5] there.
        let sq =
            [(-0.5, -1.5), (0.5, -1.5), (0.5, -0.5), (-0.5, -0.5)].map(|(x, y)| Point2::new(x, y));
        let (theta0, d_theta) = (-0.5, 0.01);
        let s = arc_spans_of(&one(&sq), centre, 2.0, (theta0, d_theta, 100)).unwrap();
        assert_eq!(s.n, 1);
        let edge = (0.5f64 / 2.0).asin();
        let want = ((-edge - theta0) / d_theta, (edge - theta0) / d_theta);
        assert!((s.s[0].0 as f64 - want.0).abs() < 1e-4, "{:?}", s.s[0]);
        assert!((s.s[0].1 as f64 - want.1).abs() < 1e-4, "{:?}", s.s[0]);
        // Radius 4 misses the square; a square about the whole circle
        // holds every beam.
        assert_eq!(
            arc_spans_of(&one(&sq), centre, 4.0, (theta0, d_theta, 100))
                .unwrap()
                .n,
            0
        );
        let big =
            [(-9.0, -9.0), (9.0, -9.0), (9.0, 9.0), (-9.0, 9.0)].map(|(x, y)| Point2::new(x, y));
        let s = arc_spans_of(&one(&big), centre, 2.0, (theta0, d_theta, 100)).unwrap();
        assert_eq!((s.n, s.s[0]), (1, (0.0, 100.0)));
    }
}
