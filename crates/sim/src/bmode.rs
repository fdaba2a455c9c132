//! B-mode image synthesis: the frame the probe would
//! see, from a 3-D scatterer phantom fixed in the object frame.
//!
//! The model, in the spirit of convolution simulators (COLE): scatterers on
//! a fine lattice fixed in the object frame carry seeded random complex
//! amplitudes (hashed from their lattice index, so the phantom needs no
//! storage and stays the same as the probe moves). Each pixel gathers the
//! scatterers met by the beam across the slice thickness (Gaussian elevation
//! profile, sampled at a few depths off the plane), with the echogenicity of
//! the region they lie in (inside or outside the egg) and the two-way phase
//! of their depth. The baseband (IQ) image is convolved with the axial and
//! lateral Gaussian envelopes of the point-spread function, its modulus is
//! the envelope, and log compression over a stated dynamic range gives the
//! 8-bit frame. Linear-array geometry: image columns are beams along x, rows
//! are depths along −y, through eq. 1's pixel mapping.

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};
use sonoservo_geometry::{Egg, PixelMapping, PlaneMap};

use crate::SimError;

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
    /// Elevation σ (slice thickness), m. Default 0.8 mm.
    pub elevation_sigma: f64,
    /// Lattice spacing of the scatterers, m. Default 0.05 mm (finer than a
    /// pixel, so that every pixel sees its own scatterers).
    pub scatterer_spacing: f64,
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
    /// `√E|envelope|²` ([`BMode::expected_intensity`]): the same boundary
    /// blur, no speckle noise, to tell what the noise does from what the
    /// geometry does (slower; it allocates).
    pub speckle: bool,
    /// A curvilinear (convex) array instead of the linear one (default):
    /// beams fan out from the centre of curvature, the image is formed
    /// along them and scan-converted to the frame. Not with `speckle = false`.
    pub convex: Option<ConvexArray>,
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
            elevation_sigma: 0.8e-3,
            scatterer_spacing: 0.05e-3,
            inside_echogenicity: 0.3,
            dynamic_range_db: 50.0,
            depth_gain_db: 0.0,
            seed: 1,
            speckle: true,
            convex: None,
        }
    }
}

/// Elevation samples across the slice (±1.5σ): enough to decorrelate the
/// speckle with out-of-plane motion and to blur boundaries crossed
/// obliquely.
const ELEVATION_SAMPLES: usize = 3;

/// An 8-bit grayscale frame and the pixel mapping (eq. 1) it was made with.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Row-major pixels.
    pub data: Vec<u8>,
    /// Pixel ↔ image-plane metres: `ix` is the column, `iy` the row.
    pub mapping: PixelMapping,
}

/// The synthesiser, with its kernels and buffers made once.
#[derive(Debug, Clone)]
pub struct BMode {
    opts: BModeOptions,
    mapping: PixelMapping,
    axial: Vec<f32>,
    lateral: Vec<f32>,
    re: Vec<f32>,
    im: Vec<f32>,
    tmp_re: Vec<f32>,
    tmp_im: Vec<f32>,
    /// Columns (or beams) rendered beyond each side of the frame, the
    /// lateral kernel's half-length: the edge columns' PSF sees tissue on
    /// both sides, so they are not darkened by a truncated convolution.
    /// `re`, `im` and the `tmp_` buffers are `cols + 2·margin` wide.
    margin: usize,
    envelope: Vec<f32>,
    /// RMS envelope of a homogeneous background region (for display).
    background_rms: f32,
    /// Spread the scattering over the cores (rayon); off by default.
    parallel: bool,
    /// Convex arrays: the lateral kernel per depth sample (the beams
    /// spread, so a fixed beam width spans fewer beams with depth), and the
    /// scan conversion per pixel: the polar sample's index and weights
    /// (`u32::MAX` outside the sector).
    convex: Option<ConvexTables>,
}

#[derive(Debug, Clone)]
struct ConvexTables {
    lateral: Vec<Vec<f32>>,
    /// (sin, cos) of each beam's angle.
    beams: Vec<(f64, f64)>,
    /// Each beam's direction in the object frame, in lattice units, for
    /// the frame being rendered.
    beam_dirs: Vec<Vector3<f64>>,
    scan: Vec<(u32, f32, f32)>,
    /// The display in the polar grid, before scan conversion.
    polar: Vec<f32>,
}

fn gaussian_kernel(sigma_px: f64) -> Vec<f32> {
    let half = (3.0 * sigma_px).ceil().max(1.0) as i64;
    (-half..=half)
        .map(|k| (-(k as f64).powi(2) / (2.0 * sigma_px * sigma_px)).exp() as f32)
        .collect()
}

/// The phantom's scatterer at a lattice node: its index mixed into 64
/// random bits (one multiply per coordinate and one avalanche round, enough
/// for speckle and cheaper than a full SplitMix64).
#[inline]
fn hash(ix: i64, iy: i64, iz: i64, seed: u64) -> u64 {
    let mut z = seed
        ^ (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (iz as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    z ^= z >> 32;
    z = z.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    z ^ (z >> 29)
}

impl BMode {
    /// A synthesiser; an error for a non-positive size or parameter.
    pub fn new(opts: BModeOptions) -> Result<Self, SimError> {
        let positive = [
            opts.centre_frequency,
            opts.sound_speed,
            opts.axial_sigma,
            opts.lateral_sigma,
            opts.elevation_sigma,
            opts.scatterer_spacing,
            opts.dynamic_range_db,
        ];
        if opts.rows < 2 || opts.cols < 2 || positive.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(SimError::Invalid(
                "B-mode options: sizes ≥ 2 and every parameter finite and positive".into(),
            ));
        }
        if !(opts.depth_gain_db.is_finite() && opts.depth_gain_db.abs() <= 100.0) {
            return Err(SimError::Invalid(
                "B-mode options: depth_gain_db must be finite, within ±100 dB".into(),
            ));
        }
        if !(opts.inside_echogenicity.is_finite() && opts.inside_echogenicity >= 0.0) {
            return Err(SimError::Invalid(
                "B-mode options: inside_echogenicity must be finite and ≥ 0".into(),
            ));
        }
        let sx = (opts.x_range.1 - opts.x_range.0) / (opts.cols - 1) as f64;
        let sy = (opts.y_range.1 - opts.y_range.0) / (opts.rows - 1) as f64;
        let mapping = PixelMapping::new(sx, sy, -opts.x_range.0 / sx, -opts.y_range.0 / sy)
            .map_err(|e| SimError::Invalid(format!("B-mode field of view: {e}")))?;
        let axial = gaussian_kernel(opts.axial_sigma / sy.abs());
        let lateral = gaussian_kernel(opts.lateral_sigma / sx.abs());
        // E|a|² = 2/3 for a uniform complex amplitude in [−1, 1]²; the
        // elevation weights and kernels add their squares.
        let ew: f64 = (0..ELEVATION_SAMPLES)
            .map(|k| elevation_weight(k).powi(2))
            .sum();
        let ka: f64 = axial.iter().map(|v| (*v as f64).powi(2)).sum();
        let kl: f64 = lateral.iter().map(|v| (*v as f64).powi(2)).sum();
        let background_rms = ((2.0 / 3.0) * ew * ka * kl).sqrt() as f32;
        let n = opts.rows * opts.cols;
        let (axial, convex, background_rms, margin) = match opts.convex {
            None => (axial, None, background_rms, lateral.len() / 2),
            Some(c) => {
                if !(c.radius.is_finite() && c.radius > 0.0 && c.sector > 0.0 && c.sector < 3.0) {
                    return Err(SimError::Invalid(
                        "convex array: radius > 0 and 0 < sector < 3 rad".into(),
                    ));
                }
                if !opts.speckle {
                    return Err(SimError::Invalid(
                        "convex array: speckle-free frames are for the linear array only".into(),
                    ));
                }
                let (rows, cols) = (opts.rows, opts.cols);
                let depth = (opts.y_range.1 - opts.y_range.0).abs();
                let d_rho = depth / (rows - 1) as f64;
                let d_theta = c.sector / (cols - 1) as f64;
                let axial = gaussian_kernel(opts.axial_sigma / d_rho);
                // Each depth's lateral kernel, scaled to unit energy so that
                // the speckle's brightness does not change with depth.
                let lateral: Vec<Vec<f32>> = (0..rows)
                    .map(|r| {
                        let rho = c.radius + d_rho * r as f64;
                        let k = gaussian_kernel(opts.lateral_sigma / (rho * d_theta));
                        let e = k.iter().map(|v| v * v).sum::<f32>().sqrt();
                        k.iter().map(|v| v / e).collect()
                    })
                    .collect();
                let margin = lateral.iter().map(|k| k.len() / 2).max().unwrap_or(0);
                let scan = (0..n)
                    .map(|i| {
                        let p =
                            mapping.to_metric(&Point2::new((i % cols) as f64, (i / cols) as f64));
                        // Polar about the centre of curvature at (0, R).
                        let (dx, dy) = (p.x, c.radius - p.y);
                        let (rho, theta) = (dx.hypot(dy), dx.atan2(dy));
                        let fr = (rho - c.radius) / d_rho;
                        let fc = (theta + 0.5 * c.sector) / d_theta;
                        if !(fr >= 0.0
                            && fc >= 0.0
                            && fr < (rows - 1) as f64
                            && fc < (cols - 1) as f64)
                        {
                            return (u32::MAX, 0.0, 0.0);
                        }
                        let (r0, c0) = (fr as usize, fc as usize);
                        (
                            (r0 * cols + c0) as u32,
                            (fr - r0 as f64) as f32,
                            (fc - c0 as f64) as f32,
                        )
                    })
                    .collect();
                let ka: f64 = axial.iter().map(|v| (*v as f64).powi(2)).sum();
                let rms = ((2.0 / 3.0) * ew * ka).sqrt() as f32;
                (
                    axial,
                    Some(ConvexTables {
                        beams: (0..cols + 2 * margin)
                            .map(|b| {
                                (-0.5 * c.sector + d_theta * (b as f64 - margin as f64)).sin_cos()
                            })
                            .collect(),
                        beam_dirs: vec![Vector3::zeros(); cols + 2 * margin],
                        lateral,
                        scan,
                        polar: vec![0.0; n],
                    }),
                    rms,
                    margin,
                )
            }
        };
        let wide = opts.rows * (opts.cols + 2 * margin);
        Ok(Self {
            convex,
            opts,
            mapping,
            axial,
            lateral,
            re: vec![0.0; wide],
            im: vec![0.0; wide],
            tmp_re: vec![0.0; wide],
            tmp_im: vec![0.0; wide],
            margin,
            envelope: vec![0.0; n],
            background_rms,
            parallel: false,
        })
    }

    /// Renders on all cores (rayon) from now on: the scattering pass, 80 % of
    /// a frame, is split by rows. The frame is identical either way.
    pub fn with_all_cores(mut self) -> Self {
        self.parallel = true;
        self
    }

    /// The pixel mapping of the frames (column = ix, row = iy).
    pub fn mapping(&self) -> PixelMapping {
        self.mapping
    }

    /// The envelope of the last frame (before log compression), row-major.
    pub fn envelope(&self) -> &[f32] {
        &self.envelope
    }

    /// A new frame buffer of the right size.
    pub fn frame(&self) -> Frame {
        Frame {
            rows: self.opts.rows,
            cols: self.opts.cols,
            data: vec![0; self.opts.rows * self.opts.cols],
            mapping: self.mapping,
        }
    }

    /// Renders the frame seen at probe pose `sMo` into `out` (made by
    /// [`BMode::frame`]).
    pub fn render(
        &mut self,
        egg: &Egg,
        s_m_o: &Isometry3<f64>,
        out: &mut Frame,
    ) -> Result<(), SimError> {
        let map = PlaneMap::new(s_m_o).map_err(|e| SimError::Invalid(e.to_string()))?;
        if out.data.len() != self.envelope.len() {
            return Err(SimError::Invalid("frame buffer of the wrong size".into()));
        }
        if !self.opts.speckle {
            let expected = self.expected_intensity(egg, s_m_o)?;
            let dr = self.opts.dynamic_range_db as f32;
            let top = self.background_rms * 10f32.powf(15.0 / 20.0);
            let gain = depth_gain(self.opts.depth_gain_db as f32, self.opts.rows);
            for (i, v) in expected.iter().enumerate() {
                let e = v.max(0.0).sqrt();
                self.envelope[i] = e;
                let db = 20.0 * (e / top).max(1e-12).log10() + gain(i / self.opts.cols);
                out.data[i] = ((db + dr) / dr * 255.0).clamp(0.0, 255.0) as u8;
            }
            out.mapping = self.mapping;
            return Ok(());
        }
        let o = &self.opts;
        let (rows, cols) = (o.rows, o.cols);
        let n = map.normal();
        let inv_h = 1.0 / o.scatterer_spacing;
        let two_k = 4.0 * std::f64::consts::PI * o.centre_frequency / o.sound_speed;
        let offsets: [f64; ELEVATION_SAMPLES] =
            std::array::from_fn(|k| elevation_offset(k) * o.elevation_sigma);
        let weights: [f64; ELEVATION_SAMPLES] = std::array::from_fn(elevation_weight);
        // 1. Scattering: per pixel, the lattice scatterers across the slice.
        let box_ = egg.half_extents();
        // In lattice units (q = p/h + ½, floored to the scatterer's index),
        // stepped along the row: one add per coordinate per sample.
        let scatter = Scatter {
            egg,
            box_q: box_ * inv_h,
            h: o.scatterer_spacing,
            seed: o.seed,
            inside: o.inside_echogenicity,
            weights,
        };
        if let (Some(c), Some(_)) = (o.convex, &self.convex) {
            return self.render_convex(&map, &scatter, c, out);
        }
        let (margin, wide) = (self.margin, cols + 2 * self.margin);
        let scatter_row = |r: usize, re: &mut [f32], im: &mut [f32]| {
            let y = o.y_range.0 + (o.y_range.1 - o.y_range.0) * r as f64 / (rows - 1) as f64;
            let (ph_s, ph_c) = (two_k * y).sin_cos();
            let dx = (o.x_range.1 - o.x_range.0) / (cols - 1) as f64;
            let x0 = o.x_range.0 - margin as f64 * dx;
            let base = map.to_object(&Point2::new(x0, y)).coords;
            let step = (map.to_object(&Point2::new(x0 + dx, y)).coords - base) * inv_h;
            let mut q: [Vector3<f64>; ELEVATION_SAMPLES] =
                std::array::from_fn(|k| (base + n * offsets[k]) * inv_h + Vector3::repeat(0.5));
            for c in 0..wide {
                let (ar, ai) = scatter.at(&q);
                for qk in q.iter_mut() {
                    *qk += step;
                }
                // Two-way phase of the depth.
                re[c] = (ar * ph_c - ai * ph_s) as f32;
                im[c] = (ar * ph_s + ai * ph_c) as f32;
            }
        };
        each_row(&mut self.re, &mut self.im, wide, self.parallel, scatter_row);
        // 2. Axial (along rows) then lateral (along columns) PSF envelopes.
        convolve_columns(&self.re, &mut self.tmp_re, rows, wide, &self.axial);
        convolve_columns(&self.im, &mut self.tmp_im, rows, wide, &self.axial);
        convolve_rows(&self.tmp_re, &mut self.re, rows, wide, &self.lateral);
        convolve_rows(&self.tmp_im, &mut self.im, rows, wide, &self.lateral);
        // 3. Envelope and log compression.
        let data = &mut out.data;
        display_levels(
            (&self.re, &self.im),
            &mut self.envelope,
            (rows, cols, margin),
            (self.background_rms, o.dynamic_range_db as f32),
            depth_gain(o.depth_gain_db as f32, rows),
            |i, level| data[i] = level as u8,
        );
        out.mapping = self.mapping;
        Ok(())
    }

    /// The expected intensity `E|envelope|²` of the frame at `sMo`, without
    /// speckle: the slice's echogenicity², weighted across the elevation
    /// profile, blurred by the squared PSF. Row-major, in the same units as
    /// [`BMode::envelope`]². It shows where the image formation puts the
    /// egg's boundary, free of speckle noise.
    pub fn expected_intensity(
        &mut self,
        egg: &Egg,
        s_m_o: &Isometry3<f64>,
    ) -> Result<Vec<f32>, SimError> {
        let map = PlaneMap::new(s_m_o).map_err(|e| SimError::Invalid(e.to_string()))?;
        let o = self.opts;
        let (rows, cols) = (o.rows, o.cols);
        let n = map.normal();
        let (margin, wide) = (self.margin, cols + 2 * self.margin);
        for r in 0..rows {
            let y = o.y_range.0 + (o.y_range.1 - o.y_range.0) * r as f64 / (rows - 1) as f64;
            for c in 0..wide {
                let x = o.x_range.0
                    + (o.x_range.1 - o.x_range.0) * (c as f64 - margin as f64) / (cols - 1) as f64;
                let base = map.to_object(&Point2::new(x, y));
                let mut acc = 0.0;
                for k in 0..ELEVATION_SAMPLES {
                    let p = base + n * (elevation_offset(k) * o.elevation_sigma);
                    let echo = if egg.contains(&p) {
                        o.inside_echogenicity
                    } else {
                        1.0
                    };
                    acc += elevation_weight(k).powi(2) * echo * echo;
                }
                // E|a|² of the uniform complex amplitude.
                self.re[r * wide + c] = (acc * 2.0 / 3.0) as f32;
            }
        }
        let a2: Vec<f32> = self.axial.iter().map(|v| v * v).collect();
        let l2: Vec<f32> = self.lateral.iter().map(|v| v * v).collect();
        convolve_columns(&self.re, &mut self.tmp_re, rows, wide, &a2);
        convolve_rows(&self.tmp_re, &mut self.re, rows, wide, &l2);
        Ok(self
            .re
            .chunks(wide)
            .flat_map(|row| &row[margin..margin + cols])
            .copied()
            .collect())
    }

    /// The image-plane point of pixel `(row, col)`, m.
    pub fn pixel_point(&self, row: f64, col: f64) -> Point2<f64> {
        self.mapping.to_metric(&Point2::new(col, row))
    }
}

/// What the scattering pass needs per point: the phantom and the egg.
struct Scatter<'a> {
    egg: &'a Egg,
    /// The egg's half extents, in lattice units.
    box_q: Vector3<f64>,
    /// Lattice spacing, m.
    h: f64,
    seed: u64,
    inside: f64,
    weights: [f64; ELEVATION_SAMPLES],
}

impl Scatter<'_> {
    /// The complex amplitude (re, im) of the scatterers at the elevation
    /// samples `q` (lattice units, `p/h + ½`), weighted by the slice
    /// profile and the echogenicity.
    #[inline]
    fn at(&self, q: &[Vector3<f64>; ELEVATION_SAMPLES]) -> (f64, f64) {
        let (mut ar, mut ai) = (0.0f64, 0.0f64);
        for (qk, w) in q.iter().zip(&self.weights) {
            let hsh = hash(floor_i64(qk.x), floor_i64(qk.y), floor_i64(qk.z), self.seed);
            // Through i64 (exact: both are below 2⁵³): one signed
            // conversion instead of the unsigned one's sequence.
            let u = ((hsh >> 11) as i64) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
            let v = (((hsh << 21) >> 11) as i64) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
            // The egg's box first: most of the field is far outside.
            let inside = (qk.x - 0.5).abs() < self.box_q.x
                && (qk.y - 0.5).abs() < self.box_q.y
                && (qk.z - 0.5).abs() < self.box_q.z
                && self
                    .egg
                    .contains(&Point3::from((qk - Vector3::repeat(0.5)) * self.h));
            let echo = if inside { self.inside } else { 1.0 };
            ar += w * echo * u;
            ai += w * echo * v;
        }
        (ar, ai)
    }
}

impl BMode {
    /// The convex array: scatterers along each beam (sample `r` at radius
    /// `R + r·Δρ`, beam `b` at angle `−sector/2 + b·Δθ`), the axial PSF
    /// along the beams, the lateral PSF across them (its width in beams
    /// shrinking with depth), envelope and log compression in the polar
    /// grid, then bilinear scan conversion to the frame; outside the
    /// sector is black.
    fn render_convex(
        &mut self,
        map: &PlaneMap,
        scatter: &Scatter<'_>,
        c: ConvexArray,
        out: &mut Frame,
    ) -> Result<(), SimError> {
        let o = self.opts;
        let (rows, cols) = (o.rows, o.cols);
        let Some(tables) = self.convex.as_mut() else {
            return Err(SimError::Invalid("no convex tables".into()));
        };
        let d_rho = (o.y_range.1 - o.y_range.0).abs() / (rows - 1) as f64;
        let inv_h = 1.0 / o.scatterer_spacing;
        let two_k = 4.0 * std::f64::consts::PI * o.centre_frequency / o.sound_speed;
        let n = map.normal();
        let offsets: [f64; ELEVATION_SAMPLES] =
            std::array::from_fn(|k| elevation_offset(k) * o.elevation_sigma);
        let (margin, wide) = (self.margin, cols + 2 * self.margin);
        // The sample at radius ρ on beam b is `oP = o + ρ·d_b` (the plane
        // map is affine): in lattice units, one multiply-add per
        // coordinate and elevation sample.
        for (d, &(st, ct)) in tables.beam_dirs.iter_mut().zip(&tables.beams) {
            *d = (map.u * st - map.w * ct) * inv_h;
        }
        let origin = map.to_object(&Point2::new(0.0, c.radius)).coords;
        let (beam_dirs, lateral) = (&tables.beam_dirs, &tables.lateral);
        let axial_half = self.axial.len() / 2;
        let scatter_row = |r: usize, re: &mut [f32], im: &mut [f32]| {
            let rho = c.radius + d_rho * r as f64;
            let (ph_s, ph_c) = (two_k * (rho - c.radius)).sin_cos();
            let start: [Vector3<f64>; ELEVATION_SAMPLES] =
                std::array::from_fn(|k| (origin + n * offsets[k]) * inv_h + Vector3::repeat(0.5));
            // Only the beams that this depth's lateral kernel, or a
            // neighbour's within the axial kernel, reaches from the sector
            // (the kernels narrow with depth); the margin is as wide as the
            // shallowest.
            let reach = lateral[r.saturating_sub(axial_half)].len() / 2;
            let (from, to) = (margin - reach, margin + cols + reach);
            for (b, d) in beam_dirs.iter().enumerate().take(to).skip(from) {
                let q: [Vector3<f64>; ELEVATION_SAMPLES] =
                    std::array::from_fn(|k| start[k] + d * rho);
                let (ar, ai) = scatter.at(&q);
                re[b] = (ar * ph_c - ai * ph_s) as f32;
                im[b] = (ar * ph_s + ai * ph_c) as f32;
            }
        };
        each_row(&mut self.re, &mut self.im, wide, self.parallel, scatter_row);
        convolve_columns(&self.re, &mut self.tmp_re, rows, wide, &self.axial);
        convolve_columns(&self.im, &mut self.tmp_im, rows, wide, &self.axial);
        convolve_rows_with(&self.tmp_re, &mut self.re, rows, wide, |r| {
            &tables.lateral[r]
        });
        convolve_rows_with(&self.tmp_im, &mut self.im, rows, wide, |r| {
            &tables.lateral[r]
        });
        let polar = &mut tables.polar;
        display_levels(
            (&self.re, &self.im),
            &mut self.envelope,
            (rows, cols, margin),
            (self.background_rms, o.dynamic_range_db as f32),
            depth_gain(o.depth_gain_db as f32, rows),
            |i, level| polar[i] = level,
        );
        // Scan conversion of the displayed (log-compressed) values, as
        // scanners do.
        let p = &tables.polar;
        for (px, &(i, fr, fc)) in out.data.iter_mut().zip(&tables.scan) {
            *px = if i == u32::MAX {
                0
            } else {
                let i = i as usize;
                let top = p[i] * (1.0 - fc) + p[i + 1] * fc;
                let bottom = p[i + cols] * (1.0 - fc) + p[i + cols + 1] * fc;
                // Non-negative: adding ½ and truncating rounds.
                (top * (1.0 - fr) + bottom * fr + 0.5) as u8
            };
        }
        out.mapping = self.mapping;
        Ok(())
    }
}

/// Writes a frame as binary PGM (P5).
pub fn pgm(frame: &Frame) -> Vec<u8> {
    let mut out = format!("P5\n{} {}\n255\n", frame.cols, frame.rows).into_bytes();
    out.extend_from_slice(&frame.data);
    out
}

/// Encodes a frame as an 8-bit grayscale PNG.
pub fn png_bytes(frame: &Frame) -> Result<Vec<u8>, SimError> {
    let mut out = Vec::new();
    let err = |e: png::EncodingError| SimError::Io {
        path: "<png>".into(),
        message: e.to_string(),
    };
    {
        let mut enc = png::Encoder::new(&mut out, frame.cols as u32, frame.rows as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(err)?;
        w.write_image_data(&frame.data).map_err(err)?;
    }
    Ok(out)
}

mod kernels;
#[cfg(test)]
mod tests;

use self::kernels::*;
