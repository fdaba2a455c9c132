//! What the messages mean here: poses from TRANSFORM, the pixel mapping
//! (eq. 1) from an IMAGE's matrix, and back.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use sonoservo_features::image::GrayImage;
use sonoservo_geometry::PixelMapping;
use sonoservo_igtl::{Image, ScalarType, Transform};

use crate::NodeError;

/// A pose from a TRANSFORM whose translation is in `unit` metres (10⁻³
/// for PLUS and 3D Slicer), its rotation made orthonormal (float32 on the
/// wire); an error for a non-finite matrix or one that is not a rotation
/// to 10⁻³.
pub fn pose_from_transform(t: &Transform, unit: f64) -> Result<Isometry3<f64>, NodeError> {
    let m = t.to_matrix();
    if m.iter().any(|v| !v.is_finite()) {
        return Err(NodeError::BadMessage(
            "TRANSFORM with a non-finite value".into(),
        ));
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    if (r.transpose() * r - Matrix3::identity()).amax() > 1e-3 || r.determinant() <= 0.0 {
        return Err(NodeError::BadMessage(
            "TRANSFORM whose 3 × 3 part is not a rotation".into(),
        ));
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
    let p = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]) * unit;
    Ok(Isometry3::from_parts(Translation3::from(p), q))
}

/// The TRANSFORM of a pose, its translation in `unit` metres.
pub fn transform_from_pose(p: &Isometry3<f64>, unit: f64) -> Transform {
    let mut m = p.to_homogeneous();
    for i in 0..3 {
        m[(i, 3)] /= unit;
    }
    Transform::from_matrix(&m)
}

/// The pixel mapping of a 2-D IMAGE whose matrix maps its pixels into the
/// probe frame in `unit` metres: the i axis along the probe's x, the j
/// axis along its y (either sign), the image in the plane z = 0. Pixel
/// (i, j) is at `p + (i − (nᵢ−1)/2)·t + (j − (nⱼ−1)/2)·s` (the matrix's
/// position is the image's centre, as pyigtl and the reference library
/// write it).
pub fn mapping_from_image(img: &Image<'_>, unit: f64) -> Result<PixelMapping, NodeError> {
    let m = &img.matrix;
    let t = Vector3::new(m[0], m[1], m[2]).cast::<f64>();
    let s = Vector3::new(m[3], m[4], m[5]).cast::<f64>();
    let p = Vector3::new(m[9], m[10], m[11]).cast::<f64>();
    let bad = |why: &str| NodeError::BadMessage(format!("IMAGE: {why}"));
    if t.iter()
        .chain(s.iter())
        .chain(p.iter())
        .any(|v| !v.is_finite())
    {
        return Err(bad("a non-finite matrix"));
    }
    // Off-axis parts of at most 10⁻⁴ of the spacing: float32 rounding of
    // an axis-aligned image, not a rotated one.
    let aligned = t.x.abs() > 0.0
        && s.y.abs() > 0.0
        && t.y.abs().max(t.z.abs()) <= 1e-4 * t.x.abs()
        && s.x.abs().max(s.z.abs()) <= 1e-4 * s.y.abs()
        && p.z.abs() <= 1e-3 * t.x.abs();
    if !aligned {
        return Err(bad(
            "its axes are not the probe frame's x and y in the plane z = 0 \
             (send the image in the probe frame: PLUS's EmbeddedTransformToFrame)",
        ));
    }
    if img.size[2] != 1 {
        return Err(bad("a volume (more than one slice); a 2-D frame is needed"));
    }
    let ci = (f64::from(img.size[0]) - 1.0) / 2.0;
    let cj = (f64::from(img.size[1]) - 1.0) / 2.0;
    PixelMapping::new(t.x * unit, s.y * unit, ci - p.x / t.x, cj - p.y / s.y)
        .map_err(|e| bad(&e.to_string()))
}

/// An IMAGE matrix for a frame of `cols` × `rows` pixels with this
/// mapping, in `unit` metres (the inverse of [`mapping_from_image`]).
pub fn image_matrix(mapping: &PixelMapping, cols: usize, rows: usize, unit: f64) -> [f32; 12] {
    let ci = (cols as f64 - 1.0) / 2.0;
    let cj = (rows as f64 - 1.0) / 2.0;
    let c = mapping.centre();
    let (tx, sy) = (mapping.sx() / unit, mapping.sy() / unit);
    // Centre pixel (ci, cj) in the plane: x = (ci − ixc)·sx.
    let px = (ci - c.x) * tx;
    let py = (cj - c.y) * sy;
    [
        tx as f32, 0.0, 0.0, 0.0, sy as f32, 0.0, 0.0, 0.0, 1.0, px as f32, py as f32, 0.0,
    ]
}

/// The 8-bit image and its pixel mapping, for a whole 2-D uint8 frame.
pub(crate) fn frame_of<'a>(
    img: &Image<'a>,
    unit: f64,
) -> Result<(GrayImage<'a>, PixelMapping), NodeError> {
    let bad = |why: &str| NodeError::BadMessage(format!("IMAGE: {why}"));
    if img.components != 1 || img.scalar != ScalarType::Uint8 {
        return Err(bad("one uint8 component per pixel is needed (B-mode)"));
    }
    if img.offset != [0; 3] || img.subvolume != img.size {
        return Err(bad("a sub-volume; whole frames are needed"));
    }
    let mapping = mapping_from_image(img, unit)?;
    let image = GrayImage::new(img.size[0] as usize, img.size[1] as usize, img.data)
        .map_err(|e| bad(&e.to_string()))?;
    Ok((image, mapping))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sonoservo_igtl::ScalarType;

    #[test]
    fn an_image_matrix_maps_back_to_its_pixel_mapping() {
        let mapping = PixelMapping::new(1e-4, -1.2e-4, 383.5, -20.0).unwrap();
        let data = vec![0u8; 768 * 576];
        let img = Image {
            components: 1,
            scalar: ScalarType::Uint8,
            big_endian: true,
            ras: true,
            size: [768, 576, 1],
            matrix: image_matrix(&mapping, 768, 576, 1e-3),
            offset: [0; 3],
            subvolume: [768, 576, 1],
            data: &data,
        };
        let back = mapping_from_image(&img, 1e-3).unwrap();
        for px in [
            nalgebra::Point2::new(0.0, 0.0),
            nalgebra::Point2::new(700.0, 500.0),
        ] {
            // float32 on the wire: about 10⁻⁷ relative.
            let d = mapping.to_metric(&px) - back.to_metric(&px);
            assert!(d.norm() < 1e-8, "{px}: {d}");
        }
    }

    #[test]
    fn a_rotated_image_is_refused() {
        let data = [0u8; 4];
        let c = 0.5f32.sqrt();
        let img = Image {
            components: 1,
            scalar: ScalarType::Uint8,
            big_endian: true,
            ras: true,
            size: [2, 2, 1],
            matrix: [c, c, 0.0, -c, c, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            offset: [0; 3],
            subvolume: [2, 2, 1],
            data: &data,
        };
        assert!(mapping_from_image(&img, 1e-3).is_err());
    }

    #[test]
    fn poses_cross_the_wire_in_millimetres() {
        let p = sonoservo_geometry::pose::pose_from_rpy(
            &Vector3::new(0.01, -0.04, 0.003),
            &Vector3::new(-0.3, 0.5, -0.7),
        );
        let back = pose_from_transform(&transform_from_pose(&p, 1e-3), 1e-3).unwrap();
        assert!((back.translation.vector - p.translation.vector).norm() < 1e-8);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-6);
        let mut t = transform_from_pose(&p, 1e-3);
        t.matrix[0] = 2.0;
        assert!(pose_from_transform(&t, 1e-3).is_err());
    }
}
