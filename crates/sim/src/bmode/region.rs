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
use crate::moments::Body;

/// Rays that trace an implicit shape's section: the polygon's chords then
/// stray from the contour by `R·π²/(2·180²)`, 1.5 µm for `R` = 1 cm.
const RAYS: usize = 180;

/// The contour of `body`'s section by the plane `e` (m) along the probe's
/// z from that of `sMo`; None where it misses the body.
fn contour(
    body: &Body,
    s_m_o: &Isometry3<f64>,
    e: f64,
) -> Result<Option<Vec<Point2<f64>>>, SimError> {
    let pose = Translation3::new(0.0, 0.0, -e) * s_m_o;
    let cut = match body {
        Body::Shape(shape) => {
            section_samples(shape, &pose, RAYS).map(|c| c.samples.iter().map(|s| s.point).collect())
        }
        Body::Mesh(mesh) => mesh.section(&pose).map(|c| c.points),
    };
    match cut {
        Ok(points) => Ok(Some(points)),
        Err(GeometryError::PlaneMissesObject { .. }) => Ok(None),
        Err(e) => Err(SimError::Invalid(format!("B-mode: {e}"))),
    }
}

/// Where the row at image depth `y` is inside `polygon`: the column
/// intervals, column `c` being at `x0 + c·dx`.
fn spans_of(polygon: &[Point2<f64>], y: f64, x0: f64, dx: f64) -> Result<Spans, SimError> {
    let mut xs = [0.0f64; 2 * MAX_SPANS];
    let mut n = 0;
    let count = polygon.len();
    for (k, a) in polygon.iter().enumerate() {
        let b = polygon[(k + 1) % count];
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

/// Fills every row's spans for `body` seen from `sMo`: the elevation
/// samples at `offsets` (m along the probe's z), row `r` at image depth
/// `y(r)`, column `c` at `x0 + c·dx`.
pub(super) fn fill_spans(
    body: &Body,
    s_m_o: &Isometry3<f64>,
    offsets: [f64; ELEVATION_SAMPLES],
    rows: &mut [RowPlan],
    y: impl Fn(usize) -> f64,
    (x0, dx): (f64, f64),
) -> Result<(), SimError> {
    for (k, &e) in offsets.iter().enumerate() {
        let polygon = contour(body, s_m_o, e)?;
        for (r, rp) in rows.iter_mut().enumerate() {
            rp.paths[k].spans = match &polygon {
                Some(p) => spans_of(p, y(r), x0, dx)?,
                None => Spans::default(),
            };
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_gives_one_span_per_row_it_crosses() {
        let sq = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)].map(|(x, y)| Point2::new(x, y));
        let s = spans_of(&sq, 0.5, -1.0, 0.5).unwrap();
        assert_eq!(s.n, 1);
        assert_eq!(s.s[0], (2.0, 6.0));
        assert_eq!(spans_of(&sq, 1.5, -1.0, 0.5).unwrap().n, 0);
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
        let s = spans_of(&u, 1.5, 0.0, 1.0).unwrap();
        assert_eq!(s.n, 2);
        assert_eq!(&s.s[..2], &[(0.0, 1.0), (2.0, 3.0)]);
    }
}
