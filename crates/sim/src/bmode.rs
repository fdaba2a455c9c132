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
//!
//! The frame is made row by row in the cache (`pipeline`), in `f32` lanes
//! the compiler vectorises (`lattice`), by the widest build of the kernels
//! the CPU runs; every build gives the same bytes. A 576 × 768 frame takes
//! 3.3 ms on one core (`docs/bmode.md`).

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use sonoservo_geometry::shape::Shape;
use sonoservo_geometry::{Egg, PixelMapping, PlaneMap};

use crate::SimError;
use crate::moments::Body;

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
    /// The lateral kernel, or one per depth sample for convex arrays (the
    /// beams spread, so a fixed beam width spans fewer beams with depth).
    lateral: Vec<Vec<f32>>,
    /// Columns (or beams) rendered beyond each side of the frame, the
    /// lateral kernel's half-length: the edge columns' PSF sees tissue on
    /// both sides, so they are not darkened by a truncated convolution.
    margin: usize,
    /// Row stride of the scratch rows (`cols + 2·margin`, and a chunk).
    stride: usize,
    envelope: Vec<f32>,
    /// RMS envelope of a homogeneous background region (for display).
    background_rms: f32,
    /// Spread the bands of rows over the cores (rayon); off by default.
    parallel: bool,
    /// The build of the kernels: the widest the CPU has (the same frame).
    isa: Isa,
    /// Each column's (or beam's) sample direction, lattice units.
    dirs: Dirs,
    /// Each row's elevation paths, for the frame being rendered.
    plan: Vec<RowPlan>,
    /// One per band of rows.
    scratch: Vec<Scratch>,
    /// Convex arrays: the beams and the scan conversion.
    convex: Option<ConvexTables>,
    /// The points model's splatted samples and phase table.
    points: Option<PointBuffers>,
}

#[derive(Debug, Clone)]
struct PointBuffers {
    spacing: f64,
    /// The splat's parts; the first ends with their sum.
    parts: Vec<(Vec<f32>, Vec<f32>)>,
    tables: Box<points::Tables>,
}

#[derive(Debug, Clone)]
struct ConvexTables {
    /// (sin, cos) of each beam's angle.
    beams: Vec<(f64, f64)>,
    /// The scan conversion, per pixel.
    scan: ScanTable,
    /// The display in the polar grid, before scan conversion, and one
    /// black row and two samples more (where the pixels outside the sector
    /// look).
    polar: Vec<f32>,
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
        if !(opts.lateral_sigma_growth.is_finite()
            && (0.0..=1.0).contains(&opts.lateral_sigma_growth))
        {
            return Err(SimError::Invalid(
                "B-mode options: lateral_sigma_growth must be finite, within [0, 1]".into(),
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
        let (axial, lateral, convex, background_rms, margin) = match opts.convex {
            None if opts.lateral_sigma_growth == 0.0 => (
                axial,
                vec![lateral.clone()],
                None,
                background_rms,
                lateral.len() / 2,
            ),
            None => {
                // One kernel per row, at the row's depth below the face.
                let lateral: Vec<Vec<f32>> = (0..opts.rows)
                    .map(|r| {
                        let y = opts.y_range.0 + sy * r as f64;
                        unit_energy(gaussian_kernel(lateral_sigma_at(&opts, -y) / sx.abs()))
                    })
                    .collect();
                let margin = lateral.iter().map(|k| k.len() / 2).max().unwrap_or(0);
                let rms = ((2.0 / 3.0) * ew * ka).sqrt() as f32;
                (axial, lateral, None, rms, margin)
            }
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
                        let depth = d_rho * r as f64;
                        let sigma = lateral_sigma_at(&opts, depth);
                        unit_energy(gaussian_kernel(sigma / ((c.radius + depth) * d_theta)))
                    })
                    .collect();
                let margin = lateral.iter().map(|k| k.len() / 2).max().unwrap_or(0);
                let mut scan = ScanTable::with_capacity(n);
                for i in 0..n {
                    let p = mapping.to_metric(&Point2::new((i % cols) as f64, (i / cols) as f64));
                    // Polar about the centre of curvature at (0, R).
                    let (dx, dy) = (p.x, c.radius - p.y);
                    let (rho, theta) = (dx.hypot(dy), dx.atan2(dy));
                    let fr = (rho - c.radius) / d_rho;
                    let fc = (theta + 0.5 * c.sector) / d_theta;
                    if fr >= 0.0 && fc >= 0.0 && fr < (rows - 1) as f64 && fc < (cols - 1) as f64 {
                        let (r0, c0) = (fr as usize, fc as usize);
                        scan.push(
                            (r0 * cols + c0) as u32,
                            (fr - r0 as f64) as f32,
                            (fc - c0 as f64) as f32,
                        );
                    } else {
                        scan.push(n as u32, 0.0, 0.0);
                    }
                }
                let ka: f64 = axial.iter().map(|v| (*v as f64).powi(2)).sum();
                let rms = ((2.0 / 3.0) * ew * ka).sqrt() as f32;
                let beams = (0..cols + 2 * margin)
                    .map(|b| (-0.5 * c.sector + d_theta * (b as f64 - margin as f64)).sin_cos())
                    .collect();
                let tables = ConvexTables {
                    beams,
                    scan,
                    polar: vec![0.0; n + cols + 2],
                };
                (axial, lateral, Some(tables), rms, margin)
            }
        };
        // The lattice coordinates along a row stay where f32 holds them.
        let reach = opts.x_range.0.abs().max(opts.x_range.1.abs())
            + margin as f64 * sx.abs()
            + opts.y_range.0.abs().max(opts.y_range.1.abs())
            + opts.convex.map_or(0.0, |c| c.radius)
            + 2.0 * opts.elevation_sigma;
        if reach / opts.scatterer_spacing >= MAX_ROW_EXTENT {
            return Err(SimError::Invalid(format!(
                "B-mode options: the field of view spans over {MAX_ROW_EXTENT} scatterer spacings"
            )));
        }
        let stride = pipeline::stride(opts.cols + 2 * margin);
        let (points, background_rms) = match opts.scatterers {
            Scatterers::Lattice => (None, background_rms),
            Scatterers::Points { spacing } => {
                if !(spacing.is_finite() && spacing > 0.0) {
                    return Err(SimError::Invalid(
                        "B-mode options: the points' spacing must be finite and positive".into(),
                    ));
                }
                // The splat blurs each scatterer over a sample; a sample's
                // power is 2/3 before it (`points::splat`).
                let lat = &lateral[lateral.len() / 2];
                let rms = ((2.0 / 3.0) * splat_energy(&axial) * splat_energy(lat)).sqrt();
                let buffers = PointBuffers {
                    spacing,
                    parts: vec![
                        (vec![0.0; opts.rows * stride], vec![0.0; opts.rows * stride]);
                        points::PARTS
                    ],
                    tables: Box::new(points::Tables::new(opts.elevation_sigma)),
                };
                (Some(buffers), rms as f32)
            }
        };
        Ok(Self {
            points,
            scratch: vec![Scratch::new(axial.len(), stride, opts.cols)],
            plan: vec![RowPlan::default(); opts.rows],
            dirs: Dirs::zeros(stride),
            convex,
            opts,
            mapping,
            axial,
            lateral,
            margin,
            stride,
            envelope: vec![0.0; n],
            background_rms,
            parallel: false,
            isa: Isa::detect(),
        })
    }

    /// Renders on all cores (rayon) from now on, in bands of rows. The
    /// frame is identical either way.
    pub fn with_all_cores(mut self) -> Self {
        self.parallel = true;
        let bands = rayon::current_num_threads().clamp(1, self.opts.rows);
        self.scratch = vec![Scratch::new(self.axial.len(), self.stride, self.opts.cols); bands];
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
        self.render_region(Region::Egg(egg), s_m_o, out)
    }

    /// Renders the frame of any object of a moments scenario: an egg as
    /// [`Self::render`] does, and the other shapes and meshes by the
    /// sections of the planes at the elevation samples (the same lattice,
    /// speckle and image formation; it allocates the traced sections).
    /// Either array: a linear array's rows cross the sections along lines,
    /// a convex array's along arcs.
    pub fn render_body(
        &mut self,
        body: &Body,
        s_m_o: &Isometry3<f64>,
        out: &mut Frame,
    ) -> Result<(), SimError> {
        match body {
            Body::Shape(Shape::Egg(egg)) => self.render(egg, s_m_o, out),
            _ => self.render_region(Region::Body(body), s_m_o, out),
        }
    }

    fn render_region(
        &mut self,
        region: Region<'_>,
        s_m_o: &Isometry3<f64>,
        out: &mut Frame,
    ) -> Result<(), SimError> {
        let map = PlaneMap::new(s_m_o).map_err(|e| SimError::Invalid(e.to_string()))?;
        if out.data.len() != self.envelope.len() {
            return Err(SimError::Invalid("frame buffer of the wrong size".into()));
        }
        if !self.opts.speckle {
            let expected = self.expected_intensity_of(&|p| region.contains(p), s_m_o)?;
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
        let o = self.opts;
        let (rows, cols) = (o.rows, o.cols);
        let n = map.normal();
        let (h, inv_h) = (o.scatterer_spacing, 1.0 / o.scatterer_spacing);
        let two_k = 4.0 * std::f64::consts::PI * o.centre_frequency / o.sound_speed;
        let elevation: [f64; ELEVATION_SAMPLES] =
            std::array::from_fn(|k| elevation_offset(k) * o.elevation_sigma);
        let offsets = elevation.map(|e| n * e);
        let weights = std::array::from_fn(elevation_weight);
        let half = region.bounds().1;
        let phantom = match region {
            Region::Egg(egg) => Phantom::new(egg, o.seed, o.inside_echogenicity, h, weights),
            Region::Body(_) => Phantom::with_spans(o.seed, o.inside_echogenicity, h, weights),
        };
        let (margin, wide) = (self.margin, cols + 2 * self.margin);
        let points = self.points.is_some();
        if let (true, Region::Body(Body::Mesh(_))) = (points, region) {
            return Err(SimError::Invalid(
                "B-mode: the points model needs a 3-D inside test per scatterer; \
                 render meshes with the lattice (scatterers = { kind = \"lattice\" })"
                    .into(),
            ));
        }
        // Each row's paths through the lattice: the sample at column (or
        // beam) c is `start + dir[c]·t` (the plane map is affine).
        let lattice = |p: Vector3<f64>| p * inv_h + Vector3::repeat(0.5);
        if let (Some(c), Some(tables)) = (o.convex, &self.convex) {
            // Beam b's sample at radius ρ is `o + ρ·d_b`.
            for (b, &(st, ct)) in tables.beams.iter().enumerate() {
                self.dirs.set(b, (map.u * st - map.w * ct) * inv_h);
            }
            let origin = map.to_object(&Point2::new(0.0, c.radius)).coords;
            let d_rho = (o.y_range.1 - o.y_range.0).abs() / (rows - 1) as f64;
            let d_theta = c.sector / (cols - 1) as f64;
            let axial_half = self.axial.len() / 2;
            for (r, rp) in self.plan.iter_mut().enumerate() {
                let rho = c.radius + d_rho * r as f64;
                if !points {
                    for (p, off) in rp.paths.iter_mut().zip(&offsets) {
                        *p = Path::new(lattice(origin + off), rho, half, h)?;
                    }
                }
                // Only the beams that this depth's lateral kernel, or a
                // neighbour's within the axial kernel, reaches from the
                // sector (the kernels narrow with depth).
                let reach = self.lateral[r.saturating_sub(axial_half)].len() / 2;
                (rp.from, rp.to) = (margin - reach, margin + cols + reach);
                let (s, cs) = (two_k * (rho - c.radius)).sin_cos();
                rp.phase = (cs as f32, s as f32);
            }
            if let (Region::Body(body), false) = (region, points) {
                let layout = region::Rows::Convex {
                    centre: Point2::new(0.0, c.radius),
                    rho: (c.radius, d_rho),
                    theta: (-0.5 * c.sector - margin as f64 * d_theta, d_theta),
                    beams: wide,
                };
                region::fill_spans(body, s_m_o, elevation, &mut self.plan, layout)?;
            }
        } else {
            let dx = (o.x_range.1 - o.x_range.0) / (cols - 1) as f64;
            let x0 = o.x_range.0 - margin as f64 * dx;
            let step = map.u * (dx * inv_h);
            for c in 0..wide {
                self.dirs.set(c, step * c as f64);
            }
            for (r, rp) in self.plan.iter_mut().enumerate() {
                let y = o.y_range.0 + (o.y_range.1 - o.y_range.0) * r as f64 / (rows - 1) as f64;
                let base = map.to_object(&Point2::new(x0, y)).coords;
                if !points {
                    for (p, off) in rp.paths.iter_mut().zip(&offsets) {
                        *p = Path::new(lattice(base + off), 1.0, half, h)?;
                    }
                }
                (rp.from, rp.to) = (0, wide);
                let (s, cs) = (two_k * y).sin_cos();
                rp.phase = (cs as f32, s as f32);
            }
            if let (Region::Body(body), false) = (region, points) {
                let (y0, y1) = o.y_range;
                let layout = region::Rows::Linear {
                    y: (y0, (y1 - y0) / (rows - 1) as f64),
                    x: (x0, dx),
                };
                region::fill_spans(body, s_m_o, elevation, &mut self.plan, layout)?;
            }
        }
        if let Some(pb) = self.points.as_mut() {
            let grid = match o.convex {
                Some(c) => points::Grid::Convex(points::Fan {
                    radius: c.radius,
                    d_rho: (o.y_range.1 - o.y_range.0).abs() / (rows - 1) as f64,
                    theta0: -0.5 * c.sector - margin as f64 * c.sector / (cols - 1) as f64,
                    d_theta: c.sector / (cols - 1) as f64,
                }),
                None => {
                    let dx = (o.x_range.1 - o.x_range.0) / (cols - 1) as f64;
                    points::Grid::Linear {
                        x0: o.x_range.0 - margin as f64 * dx,
                        dx,
                        y0: o.y_range.0,
                        dy: (o.y_range.1 - o.y_range.0) / (rows - 1) as f64,
                    }
                }
            };
            let cloud = points::Cloud {
                tables: &pb.tables,
                spacing: pb.spacing,
                seed: o.seed,
                sigma: o.elevation_sigma,
                two_k,
                inside: o.inside_echogenicity,
                grid,
                rows,
                cols: wide,
            };
            points::splat(
                &cloud,
                &region,
                &map,
                self.stride,
                &mut pb.parts,
                self.parallel,
            )?;
        }
        let gain = o.depth_gain_db as f32;
        let plan = Plan {
            source: self
                .points
                .as_ref()
                .and_then(|p| p.parts.first())
                .map(|(re, im)| (&re[..], &im[..])),
            phantom: &phantom,
            rows: &self.plan,
            dirs: &self.dirs,
            axial: &self.axial,
            lateral: &self.lateral,
            cols,
            margin,
            stride: self.stride,
            // White is 15 dB above the background's RMS envelope (the
            // bright tail of its speckle), black `dynamic_range_db` below
            // white, so the background sits at mid-grey.
            top_db: 20.0 * (self.background_rms * 10f32.powf(15.0 / 20.0)).log10(),
            dr: o.dynamic_range_db as f32,
            gain: (gain / (rows - 1) as f32, 0.5 * gain),
        };
        let (parallel, isa) = (self.parallel, self.isa);
        let env = &mut self.envelope;
        match self.convex.as_mut() {
            None => bands(
                &plan,
                &mut self.scratch,
                env,
                &mut out.data,
                (parallel, isa),
                |o, l| {
                    for (o, l) in o.iter_mut().zip(l) {
                        *o = *l as u8;
                    }
                },
            ),
            Some(t) => {
                let polar = &mut t.polar[..rows * cols];
                bands(
                    &plan,
                    &mut self.scratch,
                    env,
                    polar,
                    (parallel, isa),
                    |o, l| o.copy_from_slice(l),
                );
                // Scan conversion of the displayed (log-compressed) values,
                // as scanners do.
                scan_convert(&t.polar, cols, &t.scan, &mut out.data, isa);
            }
        }
        out.mapping = self.mapping;
        Ok(())
    }

    /// The image-plane point of pixel `(row, col)`, m.
    pub fn pixel_point(&self, row: f64, col: f64) -> Point2<f64> {
        self.mapping.to_metric(&Point2::new(col, row))
    }
}

/// A band's number, scratch, envelope rows and output rows.
type Band<'a, T> = (usize, ((&'a mut Scratch, &'a mut [f32]), &'a mut [T]));

/// The frame's rows in bands, one per scratch (on all cores or on one):
/// envelopes into `env`, display levels into `out` through `put(out_row,
/// levels)`.
fn bands<T: Send>(
    plan: &Plan<'_>,
    scratch: &mut [Scratch],
    env: &mut [f32],
    out: &mut [T],
    (parallel, isa): (bool, Isa),
    put: impl Fn(&mut [T], &[f32]) + Sync,
) {
    let (rows, cols) = (plan.rows.len(), plan.cols);
    let per = rows.div_ceil(scratch.len()).max(1);
    let job = |(i, ((s, e), o)): Band<'_, T>| {
        let r0 = i * per;
        run_band(
            plan,
            r0..(r0 + per).min(rows),
            s,
            e,
            isa,
            |local, levels| put(&mut o[local * cols..(local + 1) * cols], levels),
        );
    };
    if parallel {
        use rayon::prelude::*;
        scratch
            .par_iter_mut()
            .zip(env.par_chunks_mut(per * cols))
            .zip(out.par_chunks_mut(per * cols))
            .enumerate()
            .for_each(job);
    } else {
        scratch
            .iter_mut()
            .zip(env.chunks_mut(per * cols))
            .zip(out.chunks_mut(per * cols))
            .enumerate()
            .for_each(job);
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

mod expected;
mod kernels;
mod lattice;
mod options;
mod pipeline;
mod points;
mod region;
#[cfg(test)]
mod tests;

use self::kernels::*;
use self::lattice::{Dirs, ELEVATION_SAMPLES, MAX_ROW_EXTENT, Path, Phantom};
pub use self::options::{BModeOptions, ConvexArray, Scatterers};
use self::pipeline::{Isa, Plan, RowPlan, ScanTable, Scratch, run_band, scan_convert};
use self::points::splat_energy;

/// What a frame shows: an egg (its equation in the lattice's inner loop)
/// or another object (the rows' spans).
#[derive(Clone, Copy)]
enum Region<'a> {
    Egg(&'a Egg),
    Body(&'a Body),
}

impl Region<'_> {
    /// A box about the object frame's origin that holds the object.
    fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        let half = match self {
            Region::Egg(egg) => egg.half_extents(),
            Region::Body(body) => Vector3::repeat(body.bounding_radius()),
        };
        (-half, half)
    }

    fn contains(&self, p: &Point3<f64>) -> bool {
        match self {
            Region::Egg(egg) => egg.contains(p),
            Region::Body(body) => body.contains(p),
        }
    }
}
