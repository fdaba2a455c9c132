//! A closed triangle mesh: read from OBJ, validated, its inside test and
//! its exact section by the image plane (a polygon whose every edge lies
//! on one face, with that face's normal).

use std::collections::HashMap;

use nalgebra::{Isometry3, Point2, Point3, Vector3};

use super::{SectionSample, SectionSamples};
use crate::error::GeometryError;
use crate::section::{MIN_RAYS, check_pose};

/// A closed, consistently oriented triangle mesh (object frame, m), its
/// faces turned outward.
///
/// ```
/// use sonoservo_geometry::shape::Mesh;
/// use nalgebra::{Isometry3, Point3};
/// // A tetrahedron.
/// let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
/// let m = Mesh::from_obj(obj)?;
/// assert!(m.contains(&Point3::new(0.1, 0.1, 0.1)));
/// assert!(!m.contains(&Point3::new(1.0, 1.0, 1.0)));
/// assert!((m.volume() - 1.0 / 6.0).abs() < 1e-15);
/// // Cut by the plane z = 0.25 (the probe's origin there, axes aligned).
/// let cut = m.section(&Isometry3::translation(0.0, 0.0, -0.25))?;
/// assert_eq!(cut.points.len(), 3);
/// # Ok::<(), sonoservo_geometry::GeometryError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[usize; 3]>,
    radius: f64,
}

/// A mesh's section: one or more closed polygons (loops), one after the
/// other in `points`, the body on each edge's left (an outer loop runs
/// counter-clockwise in the image, a hole's clockwise), and for each edge
/// `points[k] → points[k + 1]` (within its loop, the last vertex back to
/// the loop's first) the outward unit normal of the face it lies on
/// (probe frame).
#[derive(Debug, Clone, PartialEq)]
pub struct MeshSection {
    /// The loops' vertices, m.
    pub points: Vec<Point2<f64>>,
    /// The face normal along each edge.
    pub normals: Vec<Vector3<f64>>,
    /// Where each loop ends in `points` (exclusive): `[points.len()]` for
    /// one loop.
    pub loop_ends: Vec<usize>,
}

fn invalid(reason: &'static str) -> GeometryError {
    GeometryError::InvalidShape {
        shape: "mesh",
        reason,
    }
}

impl Mesh {
    /// Reads the `v` and `f` lines of a Wavefront OBJ text (faces of more
    /// than three vertices as fans; `v/t/n` indices and negative indices
    /// accepted; other lines ignored), then validates it as [`Mesh::new`].
    pub fn from_obj(text: &str) -> Result<Self, GeometryError> {
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        for line in text.lines() {
            let mut words = line.split_whitespace();
            match words.next() {
                Some("v") => {
                    let c: Vec<f64> = words
                        .take(3)
                        .map(|w| {
                            w.parse::<f64>()
                                .map_err(|_| invalid("a vertex coordinate is not a number"))
                        })
                        .collect::<Result<_, _>>()?;
                    if c.len() != 3 {
                        return Err(invalid("a vertex needs three coordinates"));
                    }
                    vertices.push(Point3::new(c[0], c[1], c[2]));
                }
                Some("f") => {
                    let idx: Vec<usize> = words
                        .map(|w| {
                            let first = w.split('/').next().unwrap_or("");
                            let i: i64 = first
                                .parse()
                                .map_err(|_| invalid("a face index is not an integer"))?;
                            let n = vertices.len() as i64;
                            let k = if i < 0 { n + i } else { i - 1 };
                            usize::try_from(k)
                                .ok()
                                .filter(|&k| k < vertices.len())
                                .ok_or(invalid("a face index is out of range"))
                        })
                        .collect::<Result<_, _>>()?;
                    if idx.len() < 3 {
                        return Err(invalid("a face needs at least three vertices"));
                    }
                    for k in 1..idx.len() - 1 {
                        triangles.push([idx[0], idx[k], idx[k + 1]]);
                    }
                }
                _ => {}
            }
        }
        Self::new(vertices, triangles)
    }

    /// A validated mesh: finite vertices, at least four triangles, none
    /// degenerate, every edge shared by exactly two triangles that run it
    /// in opposite directions (closed and consistently oriented), and a
    /// non-zero volume. Faces are turned outward if they were inward.
    pub fn new(
        vertices: Vec<Point3<f64>>,
        mut triangles: Vec<[usize; 3]>,
    ) -> Result<Self, GeometryError> {
        if !vertices
            .iter()
            .all(|v| v.coords.iter().all(|c| c.is_finite()))
        {
            return Err(invalid("a vertex is not finite"));
        }
        if triangles.len() < 4 {
            return Err(invalid("a closed mesh needs at least four triangles"));
        }
        if triangles.iter().flatten().any(|&i| i >= vertices.len()) {
            return Err(invalid("a face index is out of range"));
        }
        let mut edges: HashMap<(usize, usize), usize> = HashMap::new();
        for t in &triangles {
            let [a, b, c] = t.map(|i| vertices[i]);
            if (b - a).cross(&(c - a)).norm() == 0.0 {
                return Err(invalid("a triangle has no area"));
            }
            for (i, j) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                *edges.entry((i, j)).or_insert(0) += 1;
            }
        }
        let closed = edges
            .iter()
            .all(|(&(i, j), &n)| n == 1 && edges.get(&(j, i)) == Some(&1));
        if !closed {
            return Err(invalid(
                "every edge must be shared by exactly two faces that run it in opposite directions",
            ));
        }
        let volume = signed_volume(&vertices, &triangles);
        if !(volume.abs() > 0.0) {
            return Err(invalid("the mesh encloses no volume"));
        }
        if volume < 0.0 {
            for t in &mut triangles {
                t.swap(1, 2);
            }
        }
        let radius = vertices.iter().map(|v| v.coords.norm()).fold(0.0, f64::max);
        Ok(Self {
            vertices,
            triangles,
            radius,
        })
    }

    /// The enclosed volume, m³.
    pub fn volume(&self) -> f64 {
        signed_volume(&self.vertices, &self.triangles)
    }

    /// A ball about the origin that holds the mesh, m.
    pub fn bounding_radius(&self) -> f64 {
        self.radius
    }

    /// The vertices and triangles.
    pub fn parts(&self) -> (&[Point3<f64>], &[[usize; 3]]) {
        (&self.vertices, &self.triangles)
    }

    /// Whether `p` is inside: the winding number (the faces' signed solid
    /// angles seen from `p`, over 4π) is one.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let mut omega = 0.0;
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.vertices[i] - p);
            let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
            let num = a.dot(&b.cross(&c));
            let den = la * lb * lc + a.dot(&b) * lc + b.dot(&c) * la + c.dot(&a) * lb;
            omega += 2.0 * num.atan2(den);
        }
        omega > 2.0 * std::f64::consts::PI
    }

    /// The section by the image plane of `sMo`: the faces crossing the
    /// plane give segments, chained through their shared edges into closed
    /// loops (as many as the plane cuts: separate parts, holes). Errors: a
    /// non-finite pose or a plane that misses the mesh; a plane through a
    /// vertex is moved off it by a relative 1e-12 of the mesh's size.
    pub fn section(&self, s_m_o: &Isometry3<f64>) -> Result<MeshSection, GeometryError> {
        check_pose(s_m_o)?;
        let eps = 1e-12 * self.radius;
        let z: Vec<f64> = self
            .vertices
            .iter()
            .map(|v| {
                let h = (s_m_o * v).z;
                if h.abs() < eps { eps } else { h }
            })
            .collect();
        // For each face crossing the plane, its segment between the two
        // crossing edges, run along z × n (counter-clockwise seen from +z,
        // the outward normal on its right), keyed by the edge it starts on.
        type Step = ((usize, usize), Point2<f64>, Vector3<f64>);
        let mut next: HashMap<(usize, usize), Step> = HashMap::new();
        let at = |(i, j): (usize, usize)| {
            let (a, b) = (s_m_o * self.vertices[i], s_m_o * self.vertices[j]);
            let t = z[i] / (z[i] - z[j]);
            Point2::new(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t)
        };
        for tri in &self.triangles {
            let crossing: Vec<(usize, usize)> = (0..3)
                .map(|k| (tri[k], tri[(k + 1) % 3]))
                .filter(|&(i, j)| (z[i] > 0.0) != (z[j] > 0.0))
                .map(|(i, j)| (i.min(j), i.max(j)))
                .collect();
            let [e0, e1] = crossing[..] else {
                continue;
            };
            let [a, b, c] = tri.map(|i| self.vertices[i]);
            let normal = (s_m_o.rotation * (b - a).cross(&(c - a))).normalize();
            let (q0, q1) = (at(e0), at(e1));
            let along = Vector3::z().cross(&normal);
            let forward = (q1.x - q0.x) * along.x + (q1.y - q0.y) * along.y >= 0.0;
            let (from, to, q) = if forward { (e0, e1, q0) } else { (e1, e0, q1) };
            next.insert(from, (to, q, normal));
        }
        // Each loop from its least edge not yet used, not from the map's
        // first: a hash map's order changes from one map to the next, and
        // the polygons must not.
        let mut starts: Vec<(usize, usize)> = next.keys().copied().collect();
        if starts.is_empty() {
            return Err(GeometryError::PlaneMissesObject {
                depth: 0.0,
                min: 0.0,
            });
        }
        starts.sort_unstable();
        let (mut points, mut normals, mut loop_ends) = (Vec::new(), Vec::new(), Vec::new());
        let mut used = std::collections::HashSet::new();
        for start in starts {
            if used.contains(&start) {
                continue;
            }
            let mut edge = start;
            loop {
                let Some(&(to, p, n)) = next.get(&edge) else {
                    return Err(invalid(
                        "the section does not close (the mesh is not closed)",
                    ));
                };
                if !used.insert(edge) {
                    return Err(invalid(
                        "the section does not close (the mesh is not closed)",
                    ));
                }
                points.push(p);
                normals.push(n);
                edge = to;
                if edge == start {
                    break;
                }
            }
            loop_ends.push(points.len());
        }
        let cut = MeshSection {
            points,
            normals,
            loop_ends,
        };
        let area: f64 = cut.edges().map(|(a, b, _)| a.x * b.y - b.x * a.y).sum();
        if !(area > 0.0) {
            return Err(invalid(
                "the section runs clockwise: the faces are not outward",
            ));
        }
        Ok(cut)
    }
}

impl MeshSection {
    /// The loops, each its vertices and its edges' normals.
    pub fn loops(&self) -> impl Iterator<Item = (&[Point2<f64>], &[Vector3<f64>])> + '_ {
        let starts = std::iter::once(0).chain(self.loop_ends.iter().copied());
        starts
            .zip(self.loop_ends.iter().copied())
            .map(|(a, b)| (&self.points[a..b], &self.normals[a..b]))
    }

    /// Every edge `(from, to, face normal)`, loop by loop.
    pub fn edges(&self) -> impl Iterator<Item = (Point2<f64>, Point2<f64>, Vector3<f64>)> + '_ {
        self.loops()
            .flat_map(|(p, n)| (0..p.len()).map(move |k| (p[k], p[(k + 1) % p.len()], n[k])))
    }

    /// The polygon traced by `n` rays at equal angles from its centroid, as
    /// [`section_samples`](super::section_samples) traces an implicit
    /// shape: each sample the ray's crossing, the normal of the face that
    /// edge lies on, and `dp/dθ·2π/n` along the edge. What a ray-based
    /// contour (the extraction's, the normal estimator's) sees of a mesh.
    ///
    /// Errors: fewer than [`MIN_RAYS`] rays, a section of several loops, a
    /// centroid outside the polygon, or a ray that crosses it more than
    /// once (not star-shaped about its centroid).
    pub fn rays(&self, n: usize) -> Result<SectionSamples, GeometryError> {
        if n < MIN_RAYS {
            return Err(GeometryError::TooFewRays {
                got: n,
                min: MIN_RAYS,
            });
        }
        if self.loop_ends.len() != 1 {
            return Err(GeometryError::InvalidShape {
                shape: "mesh section",
                reason: "several loops: rays from one centre trace one",
            });
        }
        let centre = self.centroid();
        let dtheta = std::f64::consts::TAU / n as f64;
        let m = self.points.len();
        let mut samples = Vec::with_capacity(n);
        for k in 0..n {
            let theta = dtheta * k as f64;
            let e = nalgebra::Vector2::new(theta.cos(), theta.sin());
            // Crossings c + r·e = a + s·(b − a), r > 0, s in [0, 1).
            let mut hit = None;
            let mut crossings = 0;
            for i in 0..m {
                let (a, b) = (self.points[i], self.points[(i + 1) % m]);
                let t = b - a;
                let det = e.x * (-t.y) + t.x * e.y;
                if det == 0.0 {
                    continue;
                }
                let w = a - centre;
                let r = (w.x * (-t.y) + t.x * w.y) / det;
                let s = (e.x * w.y - e.y * w.x) / det;
                if r > 0.0 && (0.0..1.0).contains(&s) {
                    crossings += 1;
                    hit = Some((i, r, t));
                }
            }
            let not_star = GeometryError::SectionNotStarShaped {
                index: k,
                angle: theta,
            };
            let (Some((i, r, t)), 1) = (hit, crossings) else {
                return Err(if crossings == 0 {
                    GeometryError::OriginOutsideSection {
                        x: centre.x,
                        y: centre.y,
                    }
                } else {
                    not_star
                });
            };
            // dθ = (p − c) × dp / r², and dp runs along the edge.
            let across = e.x * t.y - e.y * t.x;
            if !(across > 0.0) {
                return Err(not_star);
            }
            samples.push(SectionSample {
                point: centre + e * r,
                normal: self.normals[i],
                tangent: t * (r / across * dtheta),
            });
        }
        Ok(SectionSamples { centre, samples })
    }

    /// The polygon's area centroid.
    fn centroid(&self) -> Point2<f64> {
        let m = self.points.len();
        let (mut a2, mut c) = (0.0, nalgebra::Vector2::zeros());
        for i in 0..m {
            let (p, q) = (self.points[i].coords, self.points[(i + 1) % m].coords);
            let cross = p.x * q.y - q.x * p.y;
            a2 += cross;
            c += (p + q) * cross;
        }
        Point2::from(c / (3.0 * a2))
    }
}

fn signed_volume(v: &[Point3<f64>], t: &[[usize; 3]]) -> f64 {
    t.iter()
        .map(|f| v[f[0]].coords.dot(&v[f[1]].coords.cross(&v[f[2]].coords)))
        .sum::<f64>()
        / 6.0
}

#[cfg(test)]
mod tests {
    use super::*;

    const TETRA: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";

    #[test]
    fn obj_parsing_and_validation() {
        let m = Mesh::from_obj(TETRA).unwrap();
        assert_eq!(m.parts().1.len(), 4);
        // Inward faces are turned outward.
        let inward = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n";
        assert!((Mesh::from_obj(inward).unwrap().volume() - 1.0 / 6.0).abs() < 1e-15);
        // Slashes and negative indices; a quad as a fan.
        let quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                    f 1/1 4/2 3/3 2/4\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf -5 -8 -4 -1\n";
        let cube = Mesh::from_obj(quad).unwrap();
        assert!((cube.volume() - 1.0).abs() < 1e-15);
        assert!(cube.contains(&Point3::new(0.5, 0.5, 0.5)));
        assert!(!cube.contains(&Point3::new(1.5, 0.5, 0.5)));
        for bad in [
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            "v 0 0 x\n",
            "v 0 0 0\nf 1 2 9\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 4 3\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 nan\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
        ] {
            assert!(
                matches!(Mesh::from_obj(bad), Err(GeometryError::InvalidShape { .. })),
                "{bad}"
            );
        }
    }

    #[test]
    fn a_cube_section_is_its_square_with_the_side_normals() {
        let quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                    f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";
        let cube = Mesh::from_obj(quad).unwrap();
        let cut = cube
            .section(&Isometry3::translation(0.0, 0.0, -0.5))
            .unwrap();
        // Each side face is two triangles: up to 8 points, on the square.
        let mut area = 0.0;
        let n = cut.points.len();
        for k in 0..n {
            let (a, b) = (cut.points[k], cut.points[(k + 1) % n]);
            area += a.x * b.y - b.x * a.y;
            // The edge's normal is the outward side normal, across the edge.
            let e = b - a;
            let nn = cut.normals[k];
            assert!(nn.z.abs() < 1e-12);
            assert!((nn.x * e.x + nn.y * e.y).abs() < 1e-12);
            assert!(nn.x * e.y - nn.y * e.x > 0.0, "edge {k} normal not outward");
        }
        assert!((area / 2.0 - 1.0).abs() < 1e-12);
        assert!(matches!(
            cube.section(&Isometry3::translation(0.0, 0.0, 3.0)),
            Err(GeometryError::PlaneMissesObject { .. })
        ));
    }

    /// The same plane gives the same polygon, vertex for vertex from the
    /// same first one, however many times it is cut (each cut's map of
    /// edges has its own order): noise drawn per vertex, and every result
    /// built on it, must repeat.
    #[test]
    fn a_section_is_the_same_polygon_every_time() {
        let quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                    f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";
        let cube = Mesh::from_obj(quad).unwrap();
        let pose = Isometry3::translation(0.0, 0.0, -0.5);
        let first = cube.section(&pose).unwrap().points;
        for _ in 0..20 {
            assert_eq!(cube.section(&pose).unwrap().points, first);
        }
    }

    /// Rays on the cube's unit-square section: every point on the square,
    /// with its side's normal, and the tangents' trapezoid rule giving the
    /// area (its corners cost it second-order accuracy only).
    #[test]
    fn rays_trace_a_section_polygon() {
        let quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                    f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";
        let cube = Mesh::from_obj(quad).unwrap();
        let pose = Isometry3::translation(-0.25, 0.0, -0.5);
        let cut = cube.section(&pose).unwrap();
        let traced = cut.rays(720).unwrap();
        assert!((traced.centre - Point2::new(0.25, 0.5)).norm() < 1e-12);
        let mut area = 0.0;
        for s in &traced.samples {
            let (x, y) = (s.point.x, s.point.y);
            let to_side = [x + 0.25, 0.75 - x, y, 1.0 - y];
            let side = (0..4)
                .min_by(|&a, &b| to_side[a].total_cmp(&to_side[b]))
                .unwrap();
            assert!(to_side[side].abs() < 1e-12, "{:?}", s.point);
            let outward = [-Vector3::x(), Vector3::x(), -Vector3::y(), Vector3::y()][side];
            assert!((s.normal - outward).norm() < 1e-12);
            area += (x * s.tangent.y - y * s.tangent.x) / 2.0;
        }
        assert!((area - 1.0).abs() < 1e-4, "{area}");
        assert!(matches!(cut.rays(3), Err(GeometryError::TooFewRays { .. })));
    }
}
