//! The speckle-free frame: the expected intensity the image formation
//! gives, without the noise.

use nalgebra::{Isometry3, Point2, Point3};
use sonoservo_geometry::{Egg, PlaneMap};

use super::BMode;
use super::kernels::{convolve_columns, convolve_rows, elevation_offset, elevation_weight};
use super::lattice::ELEVATION_SAMPLES;
use crate::SimError;

impl BMode {
    /// The expected intensity `E|envelope|²` of the frame at `sMo`, without
    /// speckle: the slice's echogenicity², weighted across the elevation
    /// profile, blurred by the squared PSF. Row-major, in the same units as
    /// [`BMode::envelope`]². It shows where the image formation puts the
    /// egg's boundary, free of speckle noise. Linear arrays; it allocates.
    pub fn expected_intensity(
        &mut self,
        egg: &Egg,
        s_m_o: &Isometry3<f64>,
    ) -> Result<Vec<f32>, SimError> {
        self.expected_intensity_of(&|p| egg.contains(p), s_m_o)
    }

    pub(super) fn expected_intensity_of(
        &mut self,
        inside: &dyn Fn(&Point3<f64>) -> bool,
        s_m_o: &Isometry3<f64>,
    ) -> Result<Vec<f32>, SimError> {
        let map = PlaneMap::new(s_m_o).map_err(|e| SimError::Invalid(e.to_string()))?;
        let o = self.opts;
        let (rows, cols) = (o.rows, o.cols);
        let n = map.normal();
        let (margin, wide) = (self.margin, cols + 2 * self.margin);
        let mut e2 = vec![0.0f32; rows * wide];
        for r in 0..rows {
            let y = o.y_range.0 + (o.y_range.1 - o.y_range.0) * r as f64 / (rows - 1) as f64;
            for c in 0..wide {
                let x = o.x_range.0
                    + (o.x_range.1 - o.x_range.0) * (c as f64 - margin as f64) / (cols - 1) as f64;
                let base = map.to_object(&Point2::new(x, y));
                let mut acc = 0.0;
                for k in 0..ELEVATION_SAMPLES {
                    let p = base + n * (elevation_offset(k) * o.elevation_sigma);
                    let echo = if inside(&p) {
                        o.inside_echogenicity
                    } else {
                        1.0
                    };
                    acc += elevation_weight(k).powi(2) * echo * echo;
                }
                // E|a|² of the uniform complex amplitude.
                e2[r * wide + c] = (acc * 2.0 / 3.0) as f32;
            }
        }
        let a2: Vec<f32> = self.axial.iter().map(|v| v * v).collect();
        let mut tmp = vec![0.0f32; rows * wide];
        convolve_columns(&e2, &mut tmp, rows, wide, &a2);
        // Row by row with that row's lateral kernel (one for all, or one
        // per depth).
        let l2: Vec<Vec<f32>> = self
            .lateral
            .iter()
            .map(|k| k.iter().map(|v| v * v).collect())
            .collect();
        for (r, (src, dst)) in tmp.chunks(wide).zip(e2.chunks_mut(wide)).enumerate() {
            convolve_rows(src, dst, 1, wide, &l2[r.min(l2.len() - 1)]);
        }
        Ok(e2
            .chunks(wide)
            .flat_map(|row| &row[margin..margin + cols])
            .copied()
            .collect())
    }
}
