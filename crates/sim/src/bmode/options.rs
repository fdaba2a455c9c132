//! The synthesiser's options: the frame, the probe, the PSF and the
//! phantom.

use serde::{Deserialize, Serialize};

/// Options of the synthesiser (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BModeOptions {
    /// Frame rows (depth). Default 576, the paper's capture.
    pub rows: usize,
    /// Frame columns (lateral). Default 768.
    pub cols: usize,
    /// Image x of the first and last column, m. Default −4 … 4 cm (Fig. 3).
    pub x_range: (f64, f64),
    /// Image y of the first and last row, m. Default 0 … −8 cm (Fig. 3).
    pub y_range: (f64, f64),
    /// Centre frequency, Hz. Default 7.5 MHz (the paper's 5–10 MHz probe).
    pub centre_frequency: f64,
    /// Speed of sound, m/s. Default 1540.
    pub sound_speed: f64,
    /// Axial σ of the pulse envelope, m. Default 0.15 mm (about 1.5
    /// wavelengths of pulse at 7.5 MHz).
    pub axial_sigma: f64,
    /// Lateral σ of the beam, m. Default 0.4 mm.
    pub lateral_sigma: f64,
    /// The lateral σ's growth with depth (σ per metre of depth): at depth
    /// `z` the beam's σ is `hypot(lateral_sigma, lateral_sigma_growth·z)`.
    /// A receive aperture `D` focused at every depth (a plane-wave DAS
    /// with the full aperture) has a beam width proportional to `λz/D`;
    /// `docs/simus.md` fits it to SIMUS's frames. Default 0 (one width).
    pub lateral_sigma_growth: f64,
    /// Elevation σ (slice thickness), m. Default 0.8 mm.
    pub elevation_sigma: f64,
    /// Lattice spacing of the scatterers, m. Default 0.05 mm (finer than a
    /// pixel, so that every pixel sees its own scatterers).
    pub scatterer_spacing: f64,
    /// Where the scatterers are and how a pixel gathers them: the lattice
    /// (default) or points ([`Scatterers`]).
    pub scatterers: Scatterers,
    /// Scattering amplitude inside the egg relative to outside. Default 0.3
    /// (a hypoechoic tumour, −10.5 dB).
    pub inside_echogenicity: f64,
    /// Displayed dynamic range, dB. Default 50.
    pub dynamic_range_db: f64,
    /// The display gain's change from the top row to the bottom row, dB
    /// (−g/2 at the top, +g/2 at the bottom, linear in depth): the
    /// attenuation a time-gain compensation leaves, as in real images.
    /// Default 0; `docs/bmode.md` measures the extraction at ±20.
    pub depth_gain_db: f64,
    /// Seed of the phantom.
    pub seed: u64,
    /// Speckle (default). Without it a frame shows the expected envelope
    /// `√E|envelope|²` ([`BMode::expected_intensity`](super::BMode::expected_intensity)): the same boundary
    /// blur, no speckle noise, to tell what the noise does from what the
    /// geometry does (slower; it allocates).
    pub speckle: bool,
    /// A curvilinear (convex) array instead of the linear one (default):
    /// beams fan out from the centre of curvature, the image is formed
    /// along them and scan-converted to the frame. Not with `speckle = false`.
    pub convex: Option<ConvexArray>,
}

/// The phantom's scatterers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Scatterers {
    /// One per node of the `scatterer_spacing` lattice; each pixel takes
    /// the node nearest to it at three elevations (−1.5σe, 0, 1.5σe). Fast,
    /// and the speckle moves with the tissue in the plane, but it
    /// decorrelates within one spacing out of the plane (50 µm), where a
    /// scanner's stays correlated over the slice's thickness.
    #[default]
    Lattice,
    /// One per cube of edge `spacing` (m), at a seeded random point in it.
    /// Every scatterer within 2.5σe of the plane counts, weighted by the
    /// elevation profile at its own distance and turned by the phase of
    /// its own depth, so the speckle decorrelates out of the plane as the
    /// profile's overlap does (`exp(−δ²/4σe²)` for the amplitude), as a
    /// scanner's. Slower: the cost grows as `spacing⁻³`. Objects with a
    /// cheap inside test only (eggs and implicit shapes, not meshes).
    Points {
        /// Cell edge, m (0.3 mm gives about 37 scatterers per mm³, some
        /// 30 in a resolution cell of the default PSF).
        spacing: f64,
    },
}

/// A curvilinear array, like the paper's 5–10 MHz probe: its face is an arc
/// of `radius` about a centre above the image origin, and its beams fan out
/// over `sector` (full angle, rad), each covering the frame's depth range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvexArray {
    /// Radius of curvature of the face, m (the SonoSite C60's 60 mm).
    pub radius: f64,
    /// Angle between the outermost beams, rad.
    pub sector: f64,
}

impl Default for ConvexArray {
    fn default() -> Self {
        Self {
            radius: 0.06,
            sector: 60f64.to_radians(),
        }
    }
}

impl Default for BModeOptions {
    fn default() -> Self {
        Self {
            rows: 576,
            cols: 768,
            x_range: (-0.04, 0.04),
            y_range: (0.0, -0.08),
            centre_frequency: 7.5e6,
            sound_speed: 1540.0,
            axial_sigma: 0.15e-3,
            lateral_sigma: 0.4e-3,
            lateral_sigma_growth: 0.0,
            elevation_sigma: 0.8e-3,
            scatterer_spacing: 0.05e-3,
            scatterers: Scatterers::Lattice,
            inside_echogenicity: 0.3,
            dynamic_range_db: 50.0,
            depth_gain_db: 0.0,
            seed: 1,
            speckle: true,
            convex: None,
        }
    }
}
