//! The interaction matrix of image moments for a 2-D probe (after Mebarki,
//! Krupa & Chaumette, IEEE T-RO 2010), in closed form from the contour
//! points and the object's surface normals there.
//!
//! A contour point slides on the surface as the probe moves, so only its
//! speed across the contour changes the section. With `n` the outward
//! surface normal at the point (probe frame), `N` the contour's outward
//! normal in the image and `u = −v − ω × p` the velocity of the object
//! point there, the contour's normal speed is
//! `V = u_xy·N + k·u_z` with `k = n_z/√(n_x² + n_y²)`, and
//! `dm_ij/dt = ∮ x^i y^j V ds`. The in-plane part reduces to moments by
//! Green's theorem; the out-of-plane part leaves the contour integrals
//! `J_ab = ∮ x^a y^b k ds`:
//!
//! | column | `dm_ij/dt` per unit |
//! | --- | --- |
//! | `v_x` | `−i·m_(i−1)j` |
//! | `v_y` | `−j·m_i(j−1)` |
//! | `v_z` | `−J_ij` |
//! | `ω_x` | `−J_i(j+1)` |
//! | `ω_y` | `J_(i+1)j` |
//! | `ω_z` | `i·m_(i−1)(j+1) − j·m_(i+1)(j−1)` |
//!
//! The derivation is in `docs/moments.md`.

use nalgebra::{Isometry3, Matrix6, SMatrix, Vector6};
use sonoservo_features::moments::{MOMENT_ORDERS, Moments, N_MOMENTS, moment_features_jacobian};
use sonoservo_geometry::shape::{SectionSample, Surface, section_samples};

use crate::InteractionError;

mod weighted;
pub use weighted::WeightedMoments;

/// `L_m`: the rates of the ten moments (rows, in the order of
/// [`MOMENT_ORDERS`]) per unit of the probe screw `[v; ω]` (columns), in
/// the units of the moments per m/s and per rad/s.
pub type MomentInteractionMatrix = SMatrix<f64, N_MOMENTS, 6>;

/// `L_m` of the section whose moments are `m` and whose contour is
/// `samples` (points, surface normals in the probe frame, and tangents
/// whose norms are the arc-length weights; see
/// [`SectionSample`]). Allocates nothing.
///
/// Errors: a non-finite sample, or a normal across the image plane (the
/// plane tangent to the surface there, where the section is not defined
/// to first order).
///
/// ```
/// use sonoservo_geometry::shape::{Superellipsoid, section_samples};
/// use sonoservo_features::moments::Moments;
/// use sonoservo_interaction::moments::moment_interaction;
/// use nalgebra::Isometry3;
/// // A sphere of radius 1 cm whose centre is 6 mm above the image plane.
/// let sphere = Superellipsoid::new(0.01, 0.01, 0.01, 1.0, 1.0)?;
/// let cut = section_samples(&sphere, &Isometry3::translation(0.0, 0.0, 0.006), 64)?;
/// let m = Moments::of_samples(&cut.samples)?;
/// let l = moment_interaction(&m, &cut.samples)?;
/// // The area π(r² − z²) grows at 2π·z per unit v_z.
/// assert!((l[(0, 2)] - std::f64::consts::TAU * 0.006).abs() < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn moment_interaction(
    m: &Moments,
    samples: &[SectionSample],
) -> Result<MomentInteractionMatrix, InteractionError> {
    // J[a][b] = ∮ x^a y^b k ds for a + b ≤ 4.
    let mut j = [[0.0f64; 5]; 5];
    for (index, s) in samples.iter().enumerate() {
        let finite = s
            .point
            .coords
            .iter()
            .chain(s.normal.iter())
            .chain(s.tangent.iter())
            .all(|v| v.is_finite());
        if !finite {
            return Err(InteractionError::NonFinite {
                what: "a contour sample",
            });
        }
        let across = s.normal.x.hypot(s.normal.y);
        if !(across > 1e-9 * s.normal.norm()) {
            return Err(InteractionError::GrazingSection { index });
        }
        let w = s.normal.z / across * s.tangent.norm();
        let (x, y) = (s.point.x, s.point.y);
        let mut xa = w;
        for row in j.iter_mut() {
            let mut v = xa;
            for cell in row.iter_mut() {
                *cell += v;
                v *= y;
            }
            xa *= x;
        }
    }
    Ok(assemble(m, &j))
}

/// `L_m` from the moments and the contour integrals `J_ab` (module doc).
fn assemble(m: &Moments, j: &[[f64; 5]; 5]) -> MomentInteractionMatrix {
    let mm = |i: isize, jj: isize| {
        if i < 0 || jj < 0 {
            0.0
        } else {
            m.get(i as usize, jj as usize)
        }
    };
    let mut l = MomentInteractionMatrix::zeros();
    for (r, &(i, jj)) in MOMENT_ORDERS.iter().enumerate() {
        let (fi, fj) = (i as f64, jj as f64);
        let (si, sj) = (i as isize, jj as isize);
        l[(r, 0)] = -fi * mm(si - 1, sj);
        l[(r, 1)] = -fj * mm(si, sj - 1);
        l[(r, 2)] = -j[i][jj];
        l[(r, 3)] = -j[i][jj + 1];
        l[(r, 4)] = j[i + 1][jj];
        l[(r, 5)] = fi * mm(si - 1, sj + 1) - fj * mm(si + 1, sj - 1);
    }
    l
}

/// `L_m` of a polygonal section whose every edge lies on one plane face of
/// the object: `points` counter-clockwise, and `normals[k]` the face's
/// outward normal (probe frame) along the edge `points[k] → points[k+1]`.
/// Exact for a polyhedron such as a [`Mesh`](sonoservo_geometry::shape::Mesh)'s
/// section: each edge's `J_ab` by three-point Gauss–Legendre, exact for
/// the degree-4 integrands. Errors as for [`moment_interaction`], and a
/// length mismatch.
pub fn moment_interaction_of_polygon(
    m: &Moments,
    points: &[nalgebra::Point2<f64>],
    normals: &[nalgebra::Vector3<f64>],
) -> Result<MomentInteractionMatrix, InteractionError> {
    moment_interaction_of_polygons(m, points, normals, &[points.len()])
}

/// As [`moment_interaction_of_polygon`] for a section of several loops,
/// one after the other in `points` and `normals`, each ending (exclusive)
/// at its entry of `loop_ends` (a [`MeshSection`](sonoservo_geometry::shape::MeshSection)'s):
/// the contour integrals run over every loop, a hole's the other way
/// round, as its points do.
pub fn moment_interaction_of_polygons(
    m: &Moments,
    points: &[nalgebra::Point2<f64>],
    normals: &[nalgebra::Vector3<f64>],
    loop_ends: &[usize],
) -> Result<MomentInteractionMatrix, InteractionError> {
    let rings_ok = loop_ends.last() == Some(&points.len())
        && loop_ends
            .iter()
            .scan(0, |start, &end| {
                let ok = end >= *start + 3;
                *start = end;
                Some(ok)
            })
            .all(|ok| ok);
    if points.len() != normals.len() || !rings_ok {
        return Err(InteractionError::NonFinite {
            what: "a polygon with one normal per edge (lengths differ, or a loop under 3)",
        });
    }
    // Three-point Gauss–Legendre on [0, 1].
    let r = (0.6f64).sqrt() / 2.0;
    let nodes = [0.5 - r, 0.5, 0.5 + r];
    let weights = [5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0];
    let mut j = [[0.0f64; 5]; 5];
    let mut start = 0;
    let mut index = 0;
    for &end in loop_ends {
        let (ring, ring_normals) = (&points[start..end], &normals[start..end]);
        let n = ring.len();
        for (k, (a, nn)) in ring.iter().zip(ring_normals).enumerate() {
            let b = ring[(k + 1) % n];
            let finite = a
                .coords
                .iter()
                .chain(b.coords.iter())
                .chain(nn.iter())
                .all(|v| v.is_finite());
            if !finite {
                return Err(InteractionError::NonFinite {
                    what: "a polygon point or normal",
                });
            }
            let across = nn.x.hypot(nn.y);
            if !(across > 1e-9 * nn.norm()) {
                return Err(InteractionError::GrazingSection { index });
            }
            let length = (b - a).norm();
            let kk = nn.z / across;
            for (t, w) in nodes.iter().zip(weights) {
                let p = a + (b - a) * *t;
                let mut xa = kk * w * length;
                for row in j.iter_mut() {
                    let mut v = xa;
                    for cell in row.iter_mut() {
                        *cell += v;
                        v *= p.y;
                    }
                    xa *= p.x;
                }
            }
            index += 1;
        }
        start = end;
    }
    Ok(assemble(m, &j))
}

/// The six moment features and their interaction matrix
/// `L_s = ∂s/∂m · L_m` (rows `x_g, y_g, α, √a, φ₁, φ₂`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MomentInteraction {
    /// The moments.
    pub moments: Moments,
    /// The features (m, rad, m, dimensionless).
    pub features: Vector6<f64>,
    /// `L_s`.
    pub matrix: Matrix6<f64>,
    /// `L_m`, the moments' (for [`WeightedMoments`]).
    pub moment_matrix: MomentInteractionMatrix,
}

impl MomentInteraction {
    /// From a contour's moments and samples (see [`moment_interaction`]).
    pub fn new(m: &Moments, samples: &[SectionSample]) -> Result<Self, InteractionError> {
        Self::with_moment_matrix(m, &moment_interaction(m, samples)?)
    }

    /// From a contour's moments and their `L_m` (from
    /// [`moment_interaction`] or [`moment_interaction_of_polygon`]).
    pub fn with_moment_matrix(
        m: &Moments,
        lm: &MomentInteractionMatrix,
    ) -> Result<Self, InteractionError> {
        let (features, ds_dm) = moment_features_jacobian(m)?;
        Ok(Self {
            moments: *m,
            features,
            matrix: ds_dm * lm,
            moment_matrix: *lm,
        })
    }

    /// Of the exact section of `surface` at `sMo`, traced by `rays` rays
    /// from its centroid (moments by [`Moments::of_samples`]).
    pub fn exact<S: Surface + ?Sized>(
        surface: &S,
        s_m_o: &Isometry3<f64>,
        rays: usize,
    ) -> Result<Self, InteractionError> {
        let cut = section_samples(surface, s_m_o, rays)?;
        let m = Moments::of_samples(&cut.samples)?;
        Self::new(&m, &cut.samples)
    }
}
