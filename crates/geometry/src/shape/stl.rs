//! STL, the format segmentation tools (3D Slicer, ITK-SNAP) export meshes
//! in: binary or ASCII, each triangle with its own three vertices. The
//! vertices that carry the same coordinates are welded into one, so that
//! the faces share edges and [`Mesh::new`] can check the mesh is closed.

use std::collections::HashMap;

use nalgebra::Point3;

use super::Mesh;
use crate::error::GeometryError;

fn invalid(reason: &'static str) -> GeometryError {
    GeometryError::InvalidShape {
        shape: "mesh (STL)",
        reason,
    }
}

/// Bytes of a binary STL's header and triangle count, and of a triangle.
const BINARY_HEADER: usize = 84;
const BINARY_TRIANGLE: usize = 50;

impl Mesh {
    /// Reads an STL file's bytes, binary or ASCII, in the file's length
    /// unit (STL states none). Binary when the size is that of the count
    /// in its header (some binary files begin with `solid` too), else
    /// ASCII (`facet`/`vertex` lines; the facet normals are not used: the
    /// faces are oriented by [`Mesh::new`]). Vertices with the same
    /// coordinates become one; then the mesh is validated as
    /// [`Mesh::new`] does.
    ///
    /// ```
    /// use sonoservo_geometry::shape::Mesh;
    /// let tetra = "solid t
    /// facet normal 0 0 -1 outer loop vertex 0 0 0 vertex 0 1 0 vertex 1 0 0 endloop endfacet
    /// facet normal 0 -1 0 outer loop vertex 0 0 0 vertex 1 0 0 vertex 0 0 1 endloop endfacet
    /// facet normal -1 0 0 outer loop vertex 0 0 0 vertex 0 0 1 vertex 0 1 0 endloop endfacet
    /// facet normal 1 1 1 outer loop vertex 1 0 0 vertex 0 1 0 vertex 0 0 1 endloop endfacet
    /// endsolid t";
    /// let m = Mesh::from_stl(tetra.as_bytes())?;
    /// assert_eq!(m.parts().0.len(), 4);
    /// assert!((m.volume() - 1.0 / 6.0).abs() < 1e-15);
    /// # Ok::<(), sonoservo_geometry::GeometryError>(())
    /// ```
    pub fn from_stl(bytes: &[u8]) -> Result<Self, GeometryError> {
        let corners = if is_binary(bytes) {
            binary_corners(bytes)
        } else {
            ascii_corners(bytes)?
        };
        let mut index: HashMap<[u64; 3], usize> = HashMap::new();
        let mut vertices = Vec::new();
        let mut triangles = Vec::with_capacity(corners.len() / 3);
        for tri in corners.chunks_exact(3) {
            let mut t = [0; 3];
            for (slot, p) in t.iter_mut().zip(tri) {
                if !p.iter().all(|c| c.is_finite()) {
                    return Err(invalid("a vertex is not finite"));
                }
                // +0.0 for −0.0, so that the two weld.
                let key = p.map(|c| (c + 0.0).to_bits());
                *slot = *index.entry(key).or_insert_with(|| {
                    vertices.push(Point3::new(p[0], p[1], p[2]));
                    vertices.len() - 1
                });
            }
            triangles.push(t);
        }
        Self::new(vertices, triangles)
    }
}

/// Whether `bytes` is a binary STL: its size is what its count says.
fn is_binary(bytes: &[u8]) -> bool {
    bytes.len() >= BINARY_HEADER && {
        let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        count
            .checked_mul(BINARY_TRIANGLE)
            .and_then(|n| n.checked_add(BINARY_HEADER))
            == Some(bytes.len())
    }
}

/// A binary STL's triangle corners (little-endian float32; the normal and
/// the attribute word skipped).
fn binary_corners(bytes: &[u8]) -> Vec<[f64; 3]> {
    let f = |at: usize| {
        f64::from(f32::from_le_bytes([
            bytes[at],
            bytes[at + 1],
            bytes[at + 2],
            bytes[at + 3],
        ]))
    };
    let count = (bytes.len() - BINARY_HEADER) / BINARY_TRIANGLE;
    let mut corners = Vec::with_capacity(3 * count);
    for t in 0..count {
        // 12 bytes of normal, then the three corners.
        let base = BINARY_HEADER + t * BINARY_TRIANGLE + 12;
        for k in 0..3 {
            let at = base + 12 * k;
            corners.push([f(at), f(at + 4), f(at + 8)]);
        }
    }
    corners
}

/// An ASCII STL's triangle corners: the three numbers after each
/// `vertex`, three vertices per facet.
fn ascii_corners(bytes: &[u8]) -> Result<Vec<[f64; 3]>, GeometryError> {
    let text = std::str::from_utf8(bytes).map_err(|_| {
        invalid("neither a binary STL (its size does not match its count) nor text")
    })?;
    let mut words = text.split_whitespace();
    if words.next().map(str::to_ascii_lowercase).as_deref() != Some("solid") {
        return Err(invalid(
            "neither a binary STL (its size does not match its count) nor an ASCII one (no \"solid\")",
        ));
    }
    let mut corners = Vec::new();
    let (mut in_facet, mut in_this) = (false, 0);
    while let Some(w) = words.next() {
        match w.to_ascii_lowercase().as_str() {
            "facet" => {
                if in_facet {
                    return Err(invalid("a facet begins inside another"));
                }
                (in_facet, in_this) = (true, 0);
            }
            "vertex" => {
                if !in_facet {
                    return Err(invalid("a vertex outside a facet"));
                }
                let mut p = [0.0; 3];
                for c in &mut p {
                    *c = words
                        .next()
                        .and_then(|v| v.parse::<f64>().ok())
                        .ok_or(invalid("a vertex needs three numbers"))?;
                }
                corners.push(p);
                in_this += 1;
            }
            "endfacet" => {
                if in_this != 3 {
                    return Err(invalid("a facet needs exactly three vertices"));
                }
                in_facet = false;
            }
            _ => {}
        }
    }
    if in_facet {
        return Err(invalid("the file ends inside a facet"));
    }
    Ok(corners)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TETRA: [[[f32; 3]; 3]; 4] = [
        [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]],
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    ];

    fn binary(header: &[u8], tris: &[[[f32; 3]; 3]]) -> Vec<u8> {
        let mut b = vec![0u8; 80];
        b[..header.len()].copy_from_slice(header);
        b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
        for t in tris {
            b.extend_from_slice(&[0u8; 12]);
            for p in t {
                for c in p {
                    b.extend_from_slice(&c.to_le_bytes());
                }
            }
            b.extend_from_slice(&[0u8; 2]);
        }
        b
    }

    /// A binary tetrahedron, also one whose header begins with "solid";
    /// inward faces turned outward; truncated, open or non-finite files and
    /// broken ASCII refused.
    #[test]
    fn binary_and_ascii_stl_and_bad_files() {
        for header in [&b"binary"[..], &b"solid but binary"[..]] {
            let m = Mesh::from_stl(&binary(header, &TETRA)).unwrap();
            assert_eq!(m.parts().0.len(), 4);
            assert!((m.volume() - 1.0 / 6.0).abs() < 1e-15);
        }
        let inward: Vec<_> = TETRA.iter().map(|t| [t[0], t[2], t[1]]).collect();
        assert!(
            (Mesh::from_stl(&binary(b"", &inward)).unwrap().volume() - 1.0 / 6.0).abs() < 1e-15
        );
        let whole = binary(b"", &TETRA);
        let bad_value = {
            let mut b = whole.clone();
            b[BINARY_HEADER + 12..BINARY_HEADER + 16].copy_from_slice(&f32::NAN.to_le_bytes());
            b
        };
        for bad in [
            &whole[..whole.len() - 1],
            &binary(b"", &TETRA[..3])[..],
            &bad_value[..],
            b"solid x facet outer loop vertex 0 0 0 vertex 1 0 endloop endfacet endsolid",
            b"solid x facet outer loop vertex 0 0 0 vertex 1 0 0 endloop endfacet endsolid",
            b"solid x facet outer loop vertex 0 0 0",
            b"",
        ] {
            assert!(
                matches!(Mesh::from_stl(bad), Err(GeometryError::InvalidShape { .. })),
                "{bad:?}"
            );
        }
    }
}
