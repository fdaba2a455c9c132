//! Starting models for a registration with no prior, from the points
//! alone.

use nalgebra::{
    Isometry3, Matrix3, Point3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
};
use sonoservo_geometry::Egg;

use super::{RegistrationView, base_points};

/// Starting models from the points alone: from a quadric fitted to them
/// (algebraic least squares, the points centred and scaled), when it is
/// an ellipsoid, its centre, and each of its axes as the egg's `x` (either
/// way) with the other two as `y`, `z` (either order), its radii as `a,
/// b, c` (12 guesses); else from their principal axes, in each of the 24
/// right-handed assignments to the egg's axes, the half ranges along them
/// as `a, b, c`. `d = 0.3·a` in each.
pub fn initial_guesses(views: &[RegistrationView]) -> Vec<(Egg, Isometry3<f64>)> {
    let (pts, _) = base_points(views);
    if pts.len() < 10 {
        return Vec::new();
    }
    let n = pts.len() as f64;
    let centroid = pts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let cov = pts.iter().fold(Matrix3::zeros(), |s, p| {
        let d = p.coords - centroid;
        s + d * d.transpose()
    }) / n;
    let guess = |axes: Matrix3<f64>, radii: [f64; 3], centre: Vector3<f64>| {
        let rot = UnitQuaternion::from_matrix(&axes);
        Egg::new(radii[0], radii[1], radii[2], 0.3 * radii[0])
            .ok()
            .map(|egg| (egg, Isometry3::from_parts(Translation3::from(centre), rot)))
    };
    let mut out = Vec::new();
    if let Some((centre, axes, radii)) = fit_ellipsoid(&pts, &centroid, cov.trace().sqrt()) {
        for (i, j, k) in [
            (0, 1, 2),
            (0, 2, 1),
            (1, 0, 2),
            (1, 2, 0),
            (2, 0, 1),
            (2, 1, 0),
        ] {
            for sign in [1.0, -1.0] {
                let x = axes.column(i) * sign;
                let y = axes.column(j).into_owned();
                let m = Matrix3::from_columns(&[x, y, x.cross(&y)]);
                out.extend(guess(m, [radii[i], radii[j], radii[k]], centre));
            }
        }
    }
    if !out.is_empty() {
        return out;
    }
    let e = cov.symmetric_eigen().eigenvectors;
    let half = |axis: Vector3<f64>| {
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let v = (p.coords - centroid).dot(&axis);
                (lo.min(v), hi.max(v))
            });
        ((hi - lo) / 2.0).max(2e-3)
    };
    for perm in [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ] {
        for signs in [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]] {
            let x = e.column(perm[0]) * signs[0];
            let y = e.column(perm[1]) * signs[1];
            let z = x.cross(&y);
            out.extend(guess(
                Matrix3::from_columns(&[x, y, z]),
                [half(x), half(y), half(z)],
                centroid,
            ));
        }
    }
    out
}

/// The ellipsoid `(p − c)ᵀA(p − c) = 1` of the quadric fitted to `pts`
/// (smallest singular vector of the design matrix, the points centred at
/// `centroid` and scaled by `size`): its centre, axes (columns) and radii;
/// `None` when the quadric is not an ellipsoid.
fn fit_ellipsoid(
    pts: &[Point3<f64>],
    centroid: &Vector3<f64>,
    size: f64,
) -> Option<(Vector3<f64>, Matrix3<f64>, [f64; 3])> {
    if !(size > 0.0) {
        return None;
    }
    let mut m = SMatrix::<f64, 10, 10>::zeros();
    for p in pts {
        let q = (p.coords - centroid) / size;
        let row = SVector::<f64, 10>::from([
            q.x * q.x,
            q.y * q.y,
            q.z * q.z,
            2.0 * q.x * q.y,
            2.0 * q.x * q.z,
            2.0 * q.y * q.z,
            q.x,
            q.y,
            q.z,
            1.0,
        ]);
        m += row * row.transpose();
    }
    let eig = m.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(imin);
    let a = Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]);
    let b = Vector3::new(v[6], v[7], v[8]);
    // (q − c)ᵀA(q − c) = cᵀAc − v₁₀ with c = −A⁻¹b/2.
    let c = -(a.try_inverse()? * b) / 2.0;
    let k = (c.transpose() * a * c)[0] - v[9];
    let (a, k) = if k < 0.0 { (-a, -k) } else { (a, k) };
    let e = (a / k).symmetric_eigen();
    if e.eigenvalues.iter().any(|l| !(*l > 0.0)) {
        return None;
    }
    let radii = [0, 1, 2].map(|i| size / e.eigenvalues[i].sqrt());
    let mut axes = e.eigenvectors;
    if axes.determinant() < 0.0 {
        axes.column_mut(2).neg_mut();
    }
    Some((centroid + c * size, axes, radii))
}
