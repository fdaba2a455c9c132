//! The extraction's options and their checks.

use serde::{Deserialize, Serialize};

use super::*;

/// Options of [`extract_contour`] and [`track_contour`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExtractOptions {
    /// Rays at equal angles. Default 20 (the paper).
    pub rays: usize,
    /// Farthest search along a ray, m. Default 3.5 cm.
    pub max_radius: f64,
    /// Step along a ray, m (the coarse search takes four times it when the
    /// refinement follows). Default 0.15 mm (about a pixel; measured on
    /// 32 frames: the same accuracy as 0.1 mm at 0.75 of the cost, and
    /// 0.1 mm as 0.05 mm at 0.36 of it; at 0.2 mm a speckle-free edge is
    /// biased by over 0.05 mm).
    pub step: f64,
    /// Half-size (pixels) of the square averaged around each ray sample,
    /// against speckle. Default 5 (11×11, about 1.1 × 1.5 mm).
    pub smoothing_radius: usize,
    /// σ of the Gaussian along the ray, m. Default 1 mm (measured: at
    /// 0.4 mm speckle gradients beat the boundary on some rays).
    pub ray_sigma: f64,
    /// Smallest accepted edge: grey-level rise per mm. Default 8.
    pub min_gradient: f64,
    /// [`track_contour`] searches each ray within this distance (m) of the
    /// previous contour. Default 3 mm (at 25 fps, 7.5 cm/s of boundary
    /// motion).
    pub track_band: f64,
    /// Half-length (m) of the window around the coarse edge in which the
    /// step is fitted; 0 keeps the coarse edge (the paper's method).
    /// Default 1.5 mm.
    pub refine_window: f64,
    /// Half-width (m) of the strip across the ray averaged into each
    /// refinement sample. Default 4 mm (20 rays on the paper's section,
    /// 19–30 mm from its centroid, are 6–9 mm apart; measured with strips
    /// along the contour, 32 frames: p95 2.57 px, against 3.64 at 2 mm and
    /// 2.54 at 6 mm for 1.2× the cost).
    pub refine_strip: f64,
    /// The display's log compression, dB from white to black over grey
    /// levels 0–255, undone before the step fit; 0 fits the grey levels
    /// as they are. Default 50 dB (the synthesiser's default); a scanner
    /// states its own.
    pub dynamic_range_db: f64,
    /// [`track_contour`] bends each refinement strip along the previous
    /// contour's shape (a short Fourier series of its radius about the
    /// rays' centre) instead of the arc about the centre, so that a
    /// boundary oblique to the ray stays at one offset across the strip.
    /// Default true.
    pub follow_contour: bool,
    /// A ray whose strongest gradient is below [`Self::min_gradient`] is
    /// refined once more where the other rays (or, tracking with
    /// [`Self::track_weak_edges`], the previous contour) put the boundary, and takes the step found there if it is
    /// within [`Self::track_band`] of that and at least this contrast, dB
    /// (outside over inside, strip-averaged linear intensity). 0 (the
    /// default) turns this second pass off; [`Self::weak_edges`] sets the
    /// measured 2 dB. Off by default: on our synthesiser's frames, whose
    /// first pass drops few rays, the loop's studies end as well or worse
    /// with it (`docs/bmode.md`).
    pub weak_edge_db: f64,
    /// The same second pass when tracking, where the previous contour
    /// says where the boundary is. Default false: it keeps a faint arc
    /// tracked (SIMUS frames, `docs/simus.md`), but on our synthesiser's
    /// random eggs the points it adds cost the registered servo study
    /// (`registration_servo`: 6 of 20 runs within 0.1 cm and 1° with it,
    /// 10 without).
    pub track_weak_edges: bool,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        Self {
            rays: 20,
            max_radius: 0.035,
            step: 0.15e-3,
            smoothing_radius: 5,
            ray_sigma: 1.0e-3,
            min_gradient: 8.0,
            track_band: 3.0e-3,
            refine_window: 1.5e-3,
            refine_strip: 4.0e-3,
            dynamic_range_db: 50.0,
            follow_contour: true,
            weak_edge_db: 0.0,
            track_weak_edges: false,
        }
    }
}

impl ExtractOptions {
    /// The default with the weak-edge second pass on, from a seed and
    /// tracking (2 dB): for frames whose boundary's contrast changes along
    /// it, as the faint upper arc of SIMUS's frames beamformed with the
    /// whole aperture (`docs/simus.md`).
    pub fn weak_edges() -> Self {
        Self {
            weak_edge_db: 2.0,
            track_weak_edges: true,
            ..Self::default()
        }
    }

    /// The options of the paper's method alone: strongest gradient, no
    /// refinement.
    pub fn paper() -> Self {
        Self {
            refine_window: 0.0,
            ..Self::default()
        }
    }

    /// Whether the weak-edge pass runs: it refines, so it needs the
    /// refinement on.
    pub(super) fn weak_pass(&self) -> bool {
        self.weak_edge_db > 0.0 && self.refine_window > 0.0
    }

    pub(super) fn check(&self, buffer: usize) -> Result<(), FeatureError> {
        let bad = |name, value, reason| {
            Err(FeatureError::InvalidOption {
                name,
                value,
                reason,
            })
        };
        if self.rays < 3 || buffer < self.rays {
            return bad(
                "rays",
                self.rays as f64,
                "at least 3, and a point buffer at least that long",
            );
        }
        if !(self.step > 0.0 && self.step.is_finite()) {
            return bad("step", self.step, "positive and finite");
        }
        if !(self.max_radius > 0.0 && self.max_radius / self.step <= MAX_SAMPLES as f64) {
            return bad(
                "max_radius",
                self.max_radius,
                "positive, at most 2048 steps",
            );
        }
        if !(self.ray_sigma > 0.0 && 6.0 * self.ray_sigma / self.step < MAX_SAMPLES as f64) {
            return bad(
                "ray_sigma",
                self.ray_sigma,
                "positive, 6σ within 2048 steps",
            );
        }
        if !self.min_gradient.is_finite() {
            return bad("min_gradient", self.min_gradient, "finite");
        }
        if !(self.track_band > 0.0 && self.track_band.is_finite()) {
            return bad("track_band", self.track_band, "positive and finite");
        }
        if !(self.refine_window >= 0.0 && 4.0 * self.refine_window / self.step < MAX_SAMPLES as f64)
        {
            return bad(
                "refine_window",
                self.refine_window,
                "0 (off) or positive, at most 512 steps",
            );
        }
        if !(self.refine_strip >= 0.0 && self.refine_strip / self.step <= 256.0) {
            return bad(
                "refine_strip",
                self.refine_strip,
                "non-negative, at most 256 steps",
            );
        }
        if !(self.weak_edge_db >= 0.0 && self.weak_edge_db.is_finite()) {
            return bad(
                "weak_edge_db",
                self.weak_edge_db,
                "0 (off) or positive, finite",
            );
        }
        if !(self.dynamic_range_db >= 0.0 && self.dynamic_range_db <= 200.0) {
            return bad(
                "dynamic_range_db",
                self.dynamic_range_db,
                "0 (grey levels as they are) to 200 dB",
            );
        }
        Ok(())
    }
}
