//! Contour points from a B-mode image (section V.B of the paper), in two
//! passes per ray.
//!
//! 1. **Coarse** (the paper): rays from the previous contour's centroid,
//!    the image smoothed against speckle around each ray sample, a second
//!    Gaussian along the ray, a one-directional gradient (dark inside to
//!    bright outside), and the strongest edge per ray. Rays without a
//!    clear edge are dropped. When the previous contour is known
//!    ([`track_contour`]), each ray searches only a band around it (the
//!    paper's tracked sub-block).
//! 2. **Refinement** (ours, measured in `docs/bmode.md`): around the coarse
//!    edge, samples averaged across the ray are converted back to linear
//!    intensity (undoing the display's log compression) and a two-level
//!    step is fitted by least squares, then a blurred step by the
//!    quasi-likelihood of speckle. The strongest gradient of a
//!    log-compressed image sits on the dark side of a blurred boundary
//!    (the log steepens the dark half); the step in linear intensity does
//!    not. When tracking, the strip across each ray follows the previous
//!    contour's shape, so an oblique boundary is not smeared across it.
//!
//! A control loop keeps one [`ContourExtractor`], which makes the look-up
//! tables and working arrays once; [`extract_contour`] and
//! [`track_contour`] make them on each call.

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};
use sonoservo_geometry::PixelMapping;

use crate::error::FeatureError;

/// An 8-bit grayscale image, row-major, borrowed.
#[derive(Debug, Clone, Copy)]
pub struct GrayImage<'a> {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width·height` pixels, row by row.
    pub data: &'a [u8],
}

impl<'a> GrayImage<'a> {
    /// Checks the size; an error for an empty or inconsistent image.
    pub fn new(width: usize, height: usize, data: &'a [u8]) -> Result<Self, FeatureError> {
        if width < 3 || height < 3 || width.checked_mul(height) != Some(data.len()) {
            return Err(FeatureError::InvalidImage {
                width,
                height,
                len: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Mean of the `(2r+1)²` pixels around `(x, y)` (pixel units), clipped
    /// to the image; `None` outside it.
    #[inline]
    fn smoothed(&self, x: f64, y: f64, r: usize) -> Option<f64> {
        // Rounding as `(v + 0.5) as usize` once `v ≥ −0.5` is known: `round`
        // is a libm call on baseline x86-64 (2 % of the extraction).
        if !(x >= -0.5 && y >= -0.5) {
            return None;
        }
        let (cx, cy) = ((x + 0.5) as usize, (y + 0.5) as usize);
        if cx >= self.width || cy >= self.height {
            return None;
        }
        let (x0, x1) = (cx.saturating_sub(r), (cx + r).min(self.width - 1));
        let (y0, y1) = (cy.saturating_sub(r), (cy + r).min(self.height - 1));
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let sum = self
            .box_sum_swar(x0, y0, w, h)
            .unwrap_or_else(|| self.box_sum(x0, y0, w, h));
        Some(sum as f64 / (w * h) as f64)
    }

    /// The sum of the `w × h` pixels from `(x0, y0)`, one at a time.
    fn box_sum(&self, x0: usize, y0: usize, w: usize, h: usize) -> u32 {
        (y0..y0 + h)
            .map(|y| {
                let row = y * self.width + x0;
                self.data[row..row + w]
                    .iter()
                    .map(|&v| u32::from(v))
                    .sum::<u32>()
            })
            .sum()
    }

    /// [`Self::box_sum`] eight pixels at a time in a `u64` (SWAR), for boxes
    /// 9–16 pixels wide of at most 256 pixels (the sum then fits the four
    /// 16-bit lanes' total); `None` otherwise, or where the 16 bytes read
    /// per row would pass the image's end. The same integer sum: the
    /// default 11 × 11 box byte by byte was a fifth of the extraction.
    #[inline]
    fn box_sum_swar(&self, x0: usize, y0: usize, w: usize, h: usize) -> Option<u32> {
        const LANES: u64 = 0x00ff_00ff_00ff_00ff;
        if !(9..=16).contains(&w) || w * h > 256 {
            return None;
        }
        // The bytes of the second word past the box's width are masked off.
        let keep = u64::MAX >> (8 * (16 - w));
        let last = (y0 + h - 1) * self.width + x0;
        self.data.get(last..last + 16)?;
        let mut acc = 0u64;
        for y in y0..y0 + h {
            let row = y * self.width + x0;
            let bytes = &self.data[row..row + 16];
            let word = |k: usize| {
                let mut b = [0u8; 8];
                b.copy_from_slice(&bytes[k..k + 8]);
                u64::from_le_bytes(b)
            };
            let (lo, hi) = (word(0), word(8) & keep);
            // Pairs of bytes into 16-bit lanes: at most 4·255 per lane a row.
            acc += (lo & LANES) + ((lo >> 8) & LANES) + (hi & LANES) + ((hi >> 8) & LANES);
        }
        // The four lanes' sum in the top lane.
        Some((acc.wrapping_mul(0x0001_0001_0001_0001) >> 48) as u32)
    }

    /// Adds `lut[pixel]`, bilinearly interpolated at `n` points on the
    /// straight walk `p + i·dp` (pixel units), to `sums[i]`; `false` (and
    /// nothing added) if the walk leaves the image.
    ///
    /// The walk is in fixed point, 2⁻²⁰ px (its truncation drifts by under
    /// 2e-3 px over 2048 steps): each sample costs two integer adds and one
    /// bounds check instead of two checked float-to-index conversions
    /// (the checked version was about 80 instructions a sample).
    #[inline]
    fn add_walk(
        &self,
        p: Point2<f64>,
        dp: Vector2<f64>,
        lut: &[f64; 256],
        sums: &mut [f64],
    ) -> bool {
        const FRAC: f64 = (1u64 << WALK_BITS) as f64;
        const MASK: i64 = (1 << WALK_BITS) - 1;
        let n = sums.len();
        if n == 0 {
            return true;
        }
        let (x, y, dx, dy) = (p.x * FRAC, p.y * FRAC, dp.x * FRAC, dp.y * FRAC);
        let (lx, ly) = (
            (self.width - 1) as f64 * FRAC,
            (self.height - 1) as f64 * FRAC,
        );
        let last = (n - 1) as f64;
        // In f64 first, before any conversion, so that a huge or NaN input
        // cannot wrap: the start inside, the end near the image.
        let near = |v: f64, limit: f64| v >= -FRAC && v <= limit + FRAC;
        if !(x >= 0.0
            && x < lx
            && y >= 0.0
            && y < ly
            && near(x + last * dx, lx)
            && near(y + last * dy, ly))
        {
            return false;
        }
        // Truncated: `round` is a libm call.
        let (mut x, mut y, dx, dy) = (x as i64, y as i64, dx as i64, dy as i64);
        // Both ends inside (the cell's far corner too) means every sample
        // is: the walk is a straight line.
        let (xe, ye) = (x + (n as i64 - 1) * dx, y + (n as i64 - 1) * dy);
        let (wx, wy) = (
            ((self.width - 1) as i64) << WALK_BITS,
            ((self.height - 1) as i64) << WALK_BITS,
        );
        if !(xe >= 0 && xe < wx && ye >= 0 && ye < wy) {
            return false;
        }
        let w = self.width;
        for sum in sums.iter_mut() {
            let i = (y >> WALK_BITS) as usize * w + (x >> WALK_BITS) as usize;
            let (fx, fy) = (
                (x & MASK) as f64 * (1.0 / FRAC),
                (y & MASK) as f64 * (1.0 / FRAC),
            );
            // One bounds check for the 2×2 cell.
            let cell = &self.data[i..i + w + 2];
            let v = |k: usize| lut[cell[k] as usize];
            let top = v(0) * (1.0 - fx) + v(1) * fx;
            let bottom = v(w) * (1.0 - fx) + v(w + 1) * fx;
            *sum += top * (1.0 - fy) + bottom * fy;
            x += dx;
            y += dy;
        }
        true
    }
}

/// Fractional bits of [`GrayImage::add_walk`]'s fixed point.
const WALK_BITS: u32 = 20;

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
        }
    }
}

impl ExtractOptions {
    /// The options of the paper's method alone: strongest gradient, no
    /// refinement.
    pub fn paper() -> Self {
        Self {
            refine_window: 0.0,
            ..Self::default()
        }
    }

    fn check(&self, buffer: usize) -> Result<(), FeatureError> {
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

/// The most samples along one ray ([`ExtractOptions::max_radius`] / step).
const MAX_SAMPLES: usize = 2048;

/// Finds up to `opts.rays` contour points (image plane, m) into `points`,
/// searching each ray from `centre` (m; e.g. the previous contour's
/// centroid) out to `opts.max_radius`, then refining each point once more
/// with strips bent along the shape of the points found
/// ([`ExtractOptions::follow_contour`]). Returns how many rays found an edge;
/// the points are in ray order. Allocates nothing.
///
/// ```
/// use nalgebra::Point2;
/// use sonoservo_features::image::{ExtractOptions, GrayImage, extract_contour};
/// use sonoservo_geometry::PixelMapping;
/// // A dark disc of radius 1 cm on a bright background, 0.1 mm pixels.
/// let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0)?;
/// let data: Vec<u8> = (0..400 * 400)
///     .map(|i| {
///         let p = map.to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64));
///         if p.coords.norm() < 0.01 { 60 } else { 180 }
///     })
///     .collect();
/// let image = GrayImage::new(400, 400, &data)?;
/// let mut points = [Point2::origin(); 20];
/// let n = extract_contour(&image, &map, &Point2::origin(), &ExtractOptions::default(), &mut points)?;
/// assert_eq!(n, 20);
/// assert!(points.iter().all(|p| (p.coords.norm() - 0.01).abs() < 1e-4));
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub fn extract_contour(
    image: &GrayImage<'_>,
    mapping: &PixelMapping,
    centre: &Point2<f64>,
    opts: &ExtractOptions,
    points: &mut [Point2<f64>],
) -> Result<usize, FeatureError> {
    opts.check(points.len())?;
    let tables = Tables::new(opts);
    let mut scratch = Scratch::new();
    Rays::new(image, mapping, opts, &tables, &mut scratch).extract(centre, points)
}

/// Like [`extract_contour`], but from the previous contour (ordered
/// points, m, at least 3): the rays start at its centroid and each
/// searches only within [`ExtractOptions::track_band`] of where the ray
/// crosses the previous contour (the paper's tracked sub-block), so speckle
/// far from the boundary cannot win. Allocates nothing.
pub fn track_contour(
    image: &GrayImage<'_>,
    mapping: &PixelMapping,
    previous: &[Point2<f64>],
    opts: &ExtractOptions,
    points: &mut [Point2<f64>],
) -> Result<usize, FeatureError> {
    opts.check(points.len())?;
    let tables = Tables::new(opts);
    let mut scratch = Scratch::new();
    Rays::new(image, mapping, opts, &tables, &mut scratch).track(previous, points)
}

/// [`extract_contour`] and [`track_contour`] with their look-up tables and
/// working arrays (about 120 kB) made once, in [`ContourExtractor::new`],
/// and reused frame after frame: a control loop's extractor. The free
/// functions make and zero them on every call, which was 12 % of a
/// tracked frame's instructions. Allocates only in `new`.
///
/// ```
/// use nalgebra::Point2;
/// use sonoservo_features::image::{ContourExtractor, ExtractOptions, GrayImage};
/// use sonoservo_geometry::PixelMapping;
/// // A dark disc of radius 1 cm on a bright background, 0.1 mm pixels.
/// let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0)?;
/// let data: Vec<u8> = (0..400 * 400)
///     .map(|i| {
///         let p = map.to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64));
///         if p.coords.norm() < 0.01 { 60 } else { 180 }
///     })
///     .collect();
/// let image = GrayImage::new(400, 400, &data)?;
/// let mut extractor = ContourExtractor::new(ExtractOptions::default())?;
/// let (mut first, mut next) = ([Point2::origin(); 20], [Point2::origin(); 20]);
/// let n = extractor.extract(&image, &map, &Point2::origin(), &mut first)?;
/// // Frame after frame, from the last contour:
/// let m = extractor.track(&image, &map, &first[..n], &mut next)?;
/// assert_eq!(m, 20);
/// assert!(next.iter().all(|p| (p.coords.norm() - 0.01).abs() < 1e-4));
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub struct ContourExtractor {
    opts: ExtractOptions,
    work: Box<(Tables, Scratch)>,
}

impl std::fmt::Debug for ContourExtractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ContourExtractor")
            .field("opts", &self.opts)
            .finish_non_exhaustive()
    }
}

impl Clone for ContourExtractor {
    fn clone(&self) -> Self {
        Self {
            opts: self.opts,
            work: Box::new((self.work.0.clone(), Scratch::new())),
        }
    }
}

impl ContourExtractor {
    /// Checks the options and makes the tables; an error for options
    /// [`extract_contour`] would refuse.
    pub fn new(opts: ExtractOptions) -> Result<Self, FeatureError> {
        opts.check(opts.rays)?;
        Ok(Self {
            opts,
            work: Box::new((Tables::new(&opts), Scratch::new())),
        })
    }

    /// The options it was made with.
    pub fn options(&self) -> &ExtractOptions {
        &self.opts
    }

    /// [`extract_contour`] with this extractor's options. Allocates nothing.
    pub fn extract(
        &mut self,
        image: &GrayImage<'_>,
        mapping: &PixelMapping,
        centre: &Point2<f64>,
        points: &mut [Point2<f64>],
    ) -> Result<usize, FeatureError> {
        self.opts.check(points.len())?;
        let (tables, scratch) = &mut *self.work;
        Rays::new(image, mapping, &self.opts, tables, scratch).extract(centre, points)
    }

    /// [`track_contour`] with this extractor's options. Allocates nothing.
    pub fn track(
        &mut self,
        image: &GrayImage<'_>,
        mapping: &PixelMapping,
        previous: &[Point2<f64>],
        points: &mut [Point2<f64>],
    ) -> Result<usize, FeatureError> {
        self.opts.check(points.len())?;
        let (tables, scratch) = &mut *self.work;
        Rays::new(image, mapping, &self.opts, tables, scratch).track(previous, points)
    }
}

/// Harmonics of [`Shape`]: 9 coefficients, fitted to 20 points in the loop.
const SHAPE_HARMONICS: usize = 4;

/// A contour's radius about the rays' centre as a short Fourier series,
/// `r(φ) = c₀ + Σₖ cₖ cos kφ + sₖ sin kφ`: smooth where the previous
/// points are noisy, so the strips follow the boundary and not the
/// speckle of the last frame.
#[derive(Debug, Clone, Copy)]
struct Shape {
    cos: [f64; SHAPE_HARMONICS + 1],
    sin: [f64; SHAPE_HARMONICS + 1],
    harmonics: usize,
}

impl Shape {
    /// The circle about the centre: the strips are arcs.
    const CIRCLE: Self = Self {
        cos: [0.0; SHAPE_HARMONICS + 1],
        sin: [0.0; SHAPE_HARMONICS + 1],
        harmonics: 0,
    };

    /// Least squares on the points' radii, then three passes reweighted
    /// by Huber's weights at 0.5 mm (a whole-ray search can leave a point
    /// centimetres off, which would bend every strip); as many harmonics
    /// as the points allow (two points per harmonic and one more), the
    /// circle if the fit fails.
    fn fit(points: &[Point2<f64>], centre: &Point2<f64>) -> Self {
        const HUBER: f64 = 0.5e-3;
        let harmonics = ((points.len().saturating_sub(1)) / 2).min(SHAPE_HARMONICS);
        let mut shape = Self::CIRCLE;
        for pass in 0..4 {
            let weight = |u: &Vector2<f64>, r: f64| {
                if pass == 0 {
                    return 1.0;
                }
                let e = (r - shape.cos[0] - shape.relative_radius(u)).abs();
                if e > HUBER { HUBER / e } else { 1.0 }
            };
            match Self::fit_weighted(points, centre, harmonics, weight) {
                Some(s) => shape = s,
                None => return Self::CIRCLE,
            }
        }
        shape
    }

    fn fit_weighted(
        points: &[Point2<f64>],
        centre: &Point2<f64>,
        harmonics: usize,
        weight: impl Fn(&Vector2<f64>, f64) -> f64,
    ) -> Option<Self> {
        use nalgebra::{SMatrix, SVector};
        const N: usize = 2 * SHAPE_HARMONICS + 1;
        let (mut a, mut b) = (SMatrix::<f64, N, N>::zeros(), SVector::<f64, N>::zeros());
        for p in points {
            let d = p - centre;
            let r = d.norm();
            if r == 0.0 {
                continue;
            }
            // The point's direction and radius, shared by its weight and
            // its row.
            let u = d / r;
            let w = weight(&u, r);
            let basis = Self::basis(&u, harmonics);
            // a += (basis·basisᵀ)·w on the used block's upper triangle:
            // each entry's product in that order, as the matrix
            // expression makes it, without its two 9 × 9 temporaries.
            // (The rest of `a` would gain only ±0 and stays +0.)
            let k = 2 * harmonics + 1;
            for col in 0..k {
                for row in 0..=col {
                    a[(row, col)] += (basis[row] * basis[col]) * w;
                }
            }
            b += basis * (w * r);
        }
        for col in 0..N {
            for row in col + 1..N {
                a[(row, col)] = a[(col, row)];
            }
        }
        // Unused harmonics: identity rows, zero coefficients.
        for c in 2 * harmonics + 1..N {
            a[(c, c)] = 1.0;
        }
        let x = a.cholesky()?.solve(&b);
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        let mut shape = Self {
            harmonics,
            ..Self::CIRCLE
        };
        shape.cos[0] = x[0];
        for k in 1..=harmonics {
            shape.cos[k] = x[2 * k - 1];
            shape.sin[k] = x[2 * k];
        }
        Some(shape)
    }

    /// `(1, cos φ, sin φ, …, cos Kφ, sin Kφ)` along the unit direction
    /// `u = (cos φ, sin φ)`, by the angle-addition recurrence.
    fn basis(
        u: &Vector2<f64>,
        harmonics: usize,
    ) -> nalgebra::SVector<f64, { 2 * SHAPE_HARMONICS + 1 }> {
        let mut v = nalgebra::SVector::<f64, { 2 * SHAPE_HARMONICS + 1 }>::zeros();
        v[0] = 1.0;
        let (mut s, mut c) = (u.y, u.x);
        for k in 1..=harmonics {
            v[2 * k - 1] = c;
            v[2 * k] = s;
            (s, c) = (s * u.x + c * u.y, c * u.x - s * u.y);
        }
        v
    }

    /// The radius along the unit direction `u = (cos φ, sin φ)`, less its
    /// constant term (only differences are used).
    fn relative_radius(&self, u: &Vector2<f64>) -> f64 {
        // cos kφ, sin kφ by the angle-addition recurrence from u.
        let (s1, c1) = (u.y, u.x);
        let (mut s, mut c, mut r) = (s1, c1, 0.0);
        for k in 1..=self.harmonics {
            r += self.cos[k] * c + self.sin[k] * s;
            (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        }
        r
    }
}

fn ray_direction(k: usize, rays: usize) -> Vector2<f64> {
    let angle = std::f64::consts::TAU * k as f64 / rays as f64;
    Vector2::new(angle.cos(), angle.sin())
}

/// Distance from `centre` along `dir` to the farthest crossing of the
/// closed polygon `poly`; `None` if the ray misses it.
fn polygon_crossing(poly: &[Point2<f64>], centre: &Point2<f64>, dir: &Vector2<f64>) -> Option<f64> {
    let mut best: Option<f64> = None;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = b - a;
        // centre + t·dir = a + u·e
        let den = dir.x * (-e.y) + dir.y * e.x;
        if den.abs() < 1e-300 {
            continue;
        }
        let w = a - centre;
        let t = (w.x * (-e.y) + w.y * e.x) / den;
        let u = (dir.x * w.y - dir.y * w.x) / den;
        // A little slack: the rays often aim at the previous points
        // themselves, and rounding must not let them pass between edges.
        if t >= 0.0 && (-1e-9..=1.0 + 1e-9).contains(&u) {
            best = Some(best.map_or(t, |b: f64| b.max(t)));
        }
    }
    best
}

/// What the rays share for one set of options.
#[derive(Clone)]
struct Tables {
    /// The Gaussian along the ray, in samples, and its half-length.
    kernel: [f64; MAX_SAMPLES],
    half: usize,
    /// Grey level → linear intensity (or the grey level itself).
    lut: [f64; 256],
    /// The coarse search's step along the ray, m.
    coarse_step: f64,
}

impl Tables {
    fn new(opts: &ExtractOptions) -> Self {
        // With the refinement after it, the coarse search needs only to
        // land within its window (±1.5 mm, re-centred once): four times the
        // step, 0.6 mm, is enough. Measured on 32 frames, tracked, against
        // twice the step: median 0.74 against 0.73 px, p95 2.54 against
        // 2.57, bias 0.07 against 0.06 px, one more ray dropped of 640;
        // 11 % less time per frame. (Twice the step against once: the
        // same errors, 0.13 ms less per frame.)
        let coarse_step = if opts.refine_window > 0.0 {
            4.0 * opts.step
        } else {
            opts.step
        };
        let sig = opts.ray_sigma / coarse_step;
        let half = (3.0 * sig).ceil() as usize;
        let mut kernel = [0.0f64; MAX_SAMPLES];
        for (j, w) in kernel.iter_mut().enumerate().take(2 * half + 1) {
            *w = (-((j as f64 - half as f64).powi(2)) / (2.0 * sig * sig)).exp();
        }
        let mut lut = [0.0f64; 256];
        for (g, v) in lut.iter_mut().enumerate() {
            // Intensity is the squared envelope: 10 dB per decade.
            *v = if opts.dynamic_range_db > 0.0 {
                10f64.powf((g as f64 / 255.0 - 1.0) * opts.dynamic_range_db / 10.0)
            } else {
                g as f64
            };
        }
        Self {
            kernel,
            half,
            lut,
            coarse_step,
        }
    }
}

/// The rays' working arrays, made (and zeroed) once per image rather than
/// per ray (at 16 kB each that was 4 % of a frame's extraction), or once
/// per [`ContourExtractor`].
struct Scratch {
    profile: [f64; MAX_SAMPLES],
    smooth: [f64; MAX_SAMPLES],
    cum: [f64; MAX_SAMPLES + 1],
    /// Each strip sample's pixel direction and offset along the ray.
    strip: [(Vector2<f64>, f64); 2 * 256 + 1],
    /// Φ and φ of the blurred step's last accepted point, per sample.
    cdf: [f64; MAX_SAMPLES],
    pdf: [f64; MAX_SAMPLES],
}

impl Scratch {
    fn new() -> Self {
        Self {
            profile: [0.0; MAX_SAMPLES],
            smooth: [0.0; MAX_SAMPLES],
            cum: [0.0; MAX_SAMPLES + 1],
            strip: [(Vector2::zeros(), 0.0); 2 * 256 + 1],
            cdf: [0.0; MAX_SAMPLES],
            pdf: [0.0; MAX_SAMPLES],
        }
    }
}

/// One image's rays: the image, its mapping, the options, and the tables
/// and working arrays they use.
struct Rays<'i, 'a> {
    image: &'i GrayImage<'a>,
    mapping: &'i PixelMapping,
    opts: &'i ExtractOptions,
    tables: &'i Tables,
    scratch: &'i mut Scratch,
}

impl<'i, 'a> Rays<'i, 'a> {
    fn new(
        image: &'i GrayImage<'a>,
        mapping: &'i PixelMapping,
        opts: &'i ExtractOptions,
        tables: &'i Tables,
        scratch: &'i mut Scratch,
    ) -> Self {
        Self {
            image,
            mapping,
            opts,
            tables,
            scratch,
        }
    }

    /// [`extract_contour`] once the options are checked.
    fn extract(
        &mut self,
        centre: &Point2<f64>,
        points: &mut [Point2<f64>],
    ) -> Result<usize, FeatureError> {
        if !(centre.x.is_finite() && centre.y.is_finite()) {
            return Err(FeatureError::NonFinite { what: "ray origin" });
        }
        let opts = self.opts;
        let mut found = 0;
        for k in 0..opts.rays {
            let dir = ray_direction(k, opts.rays);
            if let Some(p) = self.edge(centre, &dir, 0.0, opts.max_radius, &Shape::CIRCLE) {
                points[found] = p;
                found += 1;
            }
        }
        // Without a previous contour the strips were arcs about the centre;
        // the points just found give the shape, and each ray is refined once
        // more with strips bent along it (measured on 32 frames: p95 7.43 →
        // 3.07 px).
        if opts.follow_contour && opts.refine_window > 0.0 && found >= 3 {
            let shape = Shape::fit(&points[..found], centre);
            for p in points.iter_mut().take(found) {
                let d = *p - centre;
                let r = d.norm();
                if r > 0.0 {
                    let dir = d / r;
                    if let Some(t) = self.refine(centre, &dir, r, &shape) {
                        *p = centre + dir * t;
                    }
                }
            }
        }
        Ok(found)
    }

    /// [`track_contour`] once the options are checked.
    fn track(
        &mut self,
        previous: &[Point2<f64>],
        points: &mut [Point2<f64>],
    ) -> Result<usize, FeatureError> {
        if previous.len() < 3 {
            return Err(FeatureError::TooFewPoints {
                got: previous.len(),
                min: 3,
            });
        }
        if previous
            .iter()
            .any(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(FeatureError::NonFinite {
                what: "previous contour point",
            });
        }
        let opts = self.opts;
        let centre = Point2::from(
            previous.iter().fold(Vector2::zeros(), |s, p| s + p.coords) / previous.len() as f64,
        );
        let shape = if opts.follow_contour {
            Shape::fit(previous, &centre)
        } else {
            Shape::CIRCLE
        };
        let mut found = 0;
        for k in 0..opts.rays {
            let dir = ray_direction(k, opts.rays);
            let Some(r) = polygon_crossing(previous, &centre, &dir) else {
                continue;
            };
            let (from, to) = (
                (r - opts.track_band).max(0.0),
                (r + opts.track_band).min(opts.max_radius),
            );
            if to <= from {
                continue;
            }
            if let Some(p) = self.edge(&centre, &dir, from, to, &shape) {
                points[found] = p;
                found += 1;
            }
        }
        Ok(found)
    }

    /// The contour point on the ray `centre + t·dir`, `t ∈ [from, to]`.
    fn edge(
        &mut self,
        centre: &Point2<f64>,
        dir: &Vector2<f64>,
        from: f64,
        to: f64,
        shape: &Shape,
    ) -> Option<Point2<f64>> {
        let t = self.coarse(centre, dir, from, to)?;
        let t = if self.opts.refine_window > 0.0 {
            self.refine(centre, dir, t, shape).unwrap_or(t)
        } else {
            t
        };
        Some(centre + dir * t)
    }

    /// The paper's strongest one-directional gradient on `[from, to]`.
    fn coarse(
        &mut self,
        centre: &Point2<f64>,
        dir: &Vector2<f64>,
        from: f64,
        to: f64,
    ) -> Option<f64> {
        let o = self.opts;
        let (half, step) = (self.tables.half, self.tables.coarse_step);
        let Scratch {
            profile, smooth, ..
        } = &mut *self.scratch;
        let samples = (((to - from) / step).floor() as usize + 1).min(MAX_SAMPLES);
        let mut n = 0;
        while n < samples {
            let p = centre + dir * (from + n as f64 * step);
            let px = self.mapping.to_pixel(&p);
            match self.image.smoothed(px.x, px.y, o.smoothing_radius) {
                Some(v) => profile[n] = v,
                None => break,
            }
            n += 1;
        }
        if n < 5 {
            return None;
        }
        for (i, out) in smooth.iter_mut().enumerate().take(n) {
            // The kernel clipped to the profile, normalised by its own sum.
            let (lo, hi) = (i.saturating_sub(half), (i + half + 1).min(n));
            let k = &self.tables.kernel[lo + half - i..hi + half - i];
            let (s, w) = dot_and_sum(k, &profile[lo..hi]);
            *out = s / w;
        }
        // One-directional gradient: dark inside to bright outside.
        let (mut best, mut at) = (0.0, 0);
        for i in 1..n - 1 {
            let g = (smooth[i + 1] - smooth[i - 1]) / (2.0 * step * 1e3); // per mm
            if g > best {
                best = g;
                at = i;
            }
        }
        (best >= o.min_gradient).then_some(from + at as f64 * step)
    }

    /// The two-level least-squares step in linear intensity on
    /// `t0 ± refine_window`, samples averaged across the ray; fitted twice,
    /// the second window centred on the first fit, on one profile.
    fn refine(
        &mut self,
        centre: &Point2<f64>,
        dir: &Vector2<f64>,
        t0: f64,
        shape: &Shape,
    ) -> Option<f64> {
        let o = self.opts;
        // Samples every step along the ray (the likelihood fit is
        // continuous) and every 0.4 mm across it: the lateral speckle is
        // correlated over about a millimetre (measured on 32 frames with
        // ±4 mm strips: p95 2.66 px at 0.3 mm, 2.57 at 0.4, 2.92 at 0.5;
        // session 2: 0.05 mm along and 0.2 mm across gave the same errors
        // at 1.5× the cost).
        let h = o.step;
        let m = (o.refine_window / h).round() as usize;
        // The profile covers 1.5 windows each side, for the re-centred fit.
        let reach = m + m / 2;
        let n = 2 * reach + 1;
        let spacing = 4e-4f64.min(o.refine_strip.max(o.step));
        let strip = (o.refine_strip / spacing).round() as usize;
        let t_first = t0 - reach as f64 * h;
        if t_first <= 0.0 {
            return None;
        }
        // The strip bends along the contour's shape `r`: the sample at `t`
        // on the direction `φ + ψ` sits at `t + r(φ + ψ) − r(φ)`, so a
        // boundary like the previous one stays at one offset across it.
        // Without a previous contour the shape is a circle and the strip
        // an arc about the centre, still better than a straight segment
        // (measured: a straight 2 mm strip pulls a 1 cm circle's edge in
        // by 0.07 mm, w²/6R).
        let pc = self.mapping.to_pixel(centre);
        let r0 = shape.relative_radius(dir);
        let Scratch {
            profile,
            cum,
            strip: dirs,
            cdf,
            pdf,
            ..
        } = &mut *self.scratch;
        // The strip's directions, ψ = (j − strip)·Δψ, by rotating the first
        // by Δψ: two sin_cos per ray.
        let dpsi = spacing / t0;
        let (sd, cd) = dpsi.sin_cos();
        let (s0, c0) = (-(strip as f64) * dpsi).sin_cos();
        let mut u = Vector2::new(c0 * dir.x - s0 * dir.y, s0 * dir.x + c0 * dir.y);
        for (d, offset) in dirs.iter_mut().take(2 * strip + 1) {
            // Pixels are affine in the plane: pixel(centre + t·u) = pc + t·d.
            *d = self.mapping.to_pixel(&(centre + u)) - pc;
            *offset = shape.relative_radius(&u) - r0;
            u = Vector2::new(cd * u.x - sd * u.y, sd * u.x + cd * u.y);
        }
        // Strip sample by strip sample, each a straight walk in pixels
        // (the samples of one strip line are close together in the image).
        let sums = &mut profile[..n];
        sums.fill(0.0);
        for (d, offset) in &dirs[..2 * strip + 1] {
            if !self
                .image
                .add_walk(pc + d * (t_first + offset), d * h, &self.tables.lut, sums)
            {
                return None;
            }
        }
        for i in 0..n {
            cum[i + 1] = cum[i] + sums[i];
        }
        // First fit on the central window, then on a window centred on it.
        let k1 = step_split(&cum[..], reach - m, reach + m + 1)?;
        let (lo, hi) = (k1.saturating_sub(m), (k1 + m + 1).min(n));
        let k2 = step_split(&cum[..], lo, hi)?;
        // Then the blurred step by quasi-likelihood on the same window.
        let (lo, hi) = (k2.saturating_sub(m), (k2 + m + 1).min(n));
        let per = (2 * strip + 1) as f64;
        for v in profile.iter_mut().take(hi).skip(lo) {
            *v /= per;
        }
        let at = blurred_step(&profile[..hi], lo, hi, k2, 4.0, &mut cdf[..], &mut pdf[..])
            .unwrap_or(k2 as f64 - 0.5);
        Some(t_first + at * h)
    }
}

/// `(Σ kᵢvᵢ, Σ kᵢ)` in two interleaved partial sums, which vectorise (one
/// running sum must add in order and does not; the iterator chain it
/// replaced was a fifth of the coarse search).
#[inline]
fn dot_and_sum(k: &[f64], v: &[f64]) -> (f64, f64) {
    let (mut s, mut w) = ([0.0f64; 2], [0.0f64; 2]);
    let (kc, vc) = (k.chunks_exact(2), v.chunks_exact(2));
    let (kr, vr) = (kc.remainder(), vc.remainder());
    for (a, b) in kc.zip(vc) {
        s[0] += a[0] * b[0];
        s[1] += a[1] * b[1];
        w[0] += a[0];
        w[1] += a[1];
    }
    for (a, b) in kr.iter().zip(vr) {
        s[0] += a * b;
        w[0] += a;
    }
    (s[0] + s[1], w[0] + w[1])
}

/// The edge of a blurred step, `μ(i) = a + (b − a)·Φ((i − i₀)/σ)`, fitted to
/// the samples `lo..hi` of `x` by the quasi-likelihood of speckle intensity
/// (variance ∝ μ², as for gamma-distributed intensity:
/// maximise `−Σ ln μ + x/μ`), by damped Fisher scoring from the two-level
/// split `k` and the blur `sigma0` (samples). Returns `i₀` in samples;
/// `None` if the fit leaves its bounds or does not settle.
///
/// Why a model of the blur: a sharp step fitted to a blurred edge is biased
/// by any score that does not weigh both sides alike (measured at the
/// paper's desired view: least squares on intensity +0.08 mm outwards,
/// log-domain scores −0.2 mm inwards). With the blur in the model, the
/// likelihood is unbiased and weighs the dark and the bright side by their
/// own noise.
fn blurred_step(
    x: &[f64],
    lo: usize,
    hi: usize,
    k: usize,
    sigma0: f64,
    cdf: &mut [f64],
    pdf: &mut [f64],
) -> Option<f64> {
    use nalgebra::{Matrix4, Vector4};
    let len = hi.checked_sub(lo)?;
    if len < 8 || k <= lo || k >= hi {
        return None;
    }
    let mean = |r: std::ops::Range<usize>| x[r.clone()].iter().sum::<f64>() / r.len() as f64;
    let mut th = Vector4::new(mean(lo..k), mean(k..hi), k as f64 - 0.5, sigma0);
    let sigma_max = len as f64 / 4.0;
    let ok = |t: &Vector4<f64>| {
        t[0] > 0.0
            && t[1] > t[0]
            && t[2] > lo as f64
            && t[2] < (hi - 1) as f64
            && t[3] >= 0.3
            && t[3] <= sigma_max
    };
    if !ok(&th) {
        return None;
    }
    if cdf.len() < hi || pdf.len() < hi {
        return None;
    }
    let mut l = loglik(x, (lo, hi), &th, cdf, pdf);
    let mut lambda = 1e-3;
    for _ in 0..30 {
        // The Fisher information's 10 distinct entries and the score.
        let (mut a, mut g) = (Matrix4::zeros(), Vector4::zeros());
        let (d, inv_sigma) = (th[1] - th[0], 1.0 / th[3]);
        for (i, xi) in x.iter().enumerate().take(hi).skip(lo) {
            let z = (i as f64 - th[2]) * inv_sigma;
            let (c, p) = (cdf[i], pdf[i]);
            let mu = th[0] + d * c;
            let q = -d * p * inv_sigma;
            let j = [1.0 - c, c, q, q * z];
            let w = 1.0 / (mu * mu);
            let r = w * (xi - mu);
            for row in 0..4 {
                let wj = w * j[row];
                for col in row..4 {
                    a[(row, col)] += wj * j[col];
                }
                g[row] += j[row] * r;
            }
        }
        for row in 1..4 {
            for col in 0..row {
                a[(row, col)] = a[(col, row)];
            }
        }
        let mut accepted = false;
        while lambda < 1e8 {
            let mut damped = a;
            for c in 0..4 {
                damped[(c, c)] *= 1.0 + lambda;
            }
            let step = damped.cholesky()?.solve(&g);
            let mut trial = th + step;
            // σ is kept in its box (a sharp edge sits on the lower bound).
            trial[3] = trial[3].clamp(0.3, sigma_max);
            if ok(&trial) {
                let lt = loglik(x, (lo, hi), &trial, cdf, pdf);
                if lt >= l {
                    // Converged when a step that damping did not shrink moves the
                    // edge by under 2 % of a sample.
                    let done = lambda < 1.0 && (step[2].abs() < 0.02 || lt - l <= 1e-12 * l.abs());
                    th = trial;
                    l = lt;
                    lambda = (lambda / 3.0).max(1e-9);
                    accepted = true;
                    if done {
                        return Some(th[2]);
                    }
                    break;
                }
            }
            lambda *= 4.0;
        }
        if !accepted {
            // No better point nearby: a maximum (or a flat ridge).
            return Some(th[2]);
        }
    }
    // Still climbing slowly: the best point so far beats the sharp step.
    Some(th[2])
}

/// The speckle log-likelihood of the blurred step `t` on `x[lo..hi]`,
/// keeping Φ and φ per sample: the next iteration's scoring, if `t` is
/// accepted, reuses them (one exponential per sample and iteration instead
/// of two).
fn loglik(
    x: &[f64],
    (lo, hi): (usize, usize),
    t: &nalgebra::Vector4<f64>,
    cdf: &mut [f64],
    pdf: &mut [f64],
) -> f64 {
    // Σ ln μ as the logarithm of a running product, taken whenever the
    // product leaves [1e-100, 1e100] (so it can neither under- nor
    // overflow): one `ln` per window for display intensities instead
    // of one per sample (it was 10 % of the extraction).
    const RANGE: std::ops::Range<f64> = 1e-100..1e100;
    let (mut l, mut prod) = (0.0, 1.0);
    let inv_sigma = 1.0 / t[3];
    // Φ and φ first, then the sum: with `exp` (a call) out of the
    // summing loop, its running values stay in registers.
    gaussians(&mut pdf[lo..hi], lo as f64 - t[2], inv_sigma);
    for i in lo..hi {
        (cdf[i], pdf[i]) = normal_cdf_pdf_of((i as f64 - t[2]) * inv_sigma, pdf[i]);
    }
    for i in lo..hi {
        let mu = t[0] + (t[1] - t[0]) * cdf[i];
        l -= x[i] / mu;
        if RANGE.contains(&mu) {
            prod *= mu;
            if !RANGE.contains(&prod) {
                l -= prod.ln();
                prod = 1.0;
            }
        } else {
            l -= mu.ln();
        }
    }
    l - prod.ln()
}

/// The standard normal distribution function (Abramowitz & Stegun 7.1.26,
/// |error| < 1.5e-7, ample for an edge fit).
#[cfg(test)]
fn normal_cdf(z: f64) -> f64 {
    normal_cdf_pdf(z).0
}

/// Φ(z) (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7, ample for an edge
/// fit) and φ(z), sharing their one exponential `exp(−z²/2)`.
#[cfg(test)]
fn normal_cdf_pdf(z: f64) -> (f64, f64) {
    normal_cdf_pdf_of(z, (-0.5 * z * z).exp())
}

/// `out[j] = exp(−z_j²/2)` at `z_j = (x0 + j)·s`, by the Gaussian's
/// product recurrence outwards from the `z` nearest 0: three `exp` for
/// the whole window instead of one per sample (relative error about
/// `n·ε`; outwards the values only shrink, so an underflow to 0 is the
/// true value's).
fn gaussians(out: &mut [f64], x0: f64, s: f64) {
    let n = out.len();
    if n == 0 {
        return;
    }
    let z = |j: usize| (x0 + j as f64) * s;
    // The sample nearest the centre, where z ∈ [−s/2, s/2].
    let c = (-x0).round().clamp(0.0, (n - 1) as f64) as usize;
    let (zc, s2) = (z(c), s * s);
    out[c] = (-0.5 * zc * zc).exp();
    // Going up: e_{j+1} = e_j·q_j, q_j = exp(−z_j·s − s²/2), q_{j+1} = q_j·exp(−s²).
    let shrink = (-s2).exp();
    let (mut e, mut q) = (out[c], (-zc * s - 0.5 * s2).exp());
    for v in out.iter_mut().skip(c + 1) {
        e *= q;
        q *= shrink;
        *v = e;
    }
    // Going down: e_{j−1} = e_j·p_j, p_j = exp(z_j·s − s²/2).
    let (mut e, mut p) = (out[c], (zc * s - 0.5 * s2).exp());
    for v in out[..c].iter_mut().rev() {
        e *= p;
        p *= shrink;
        *v = e;
    }
}

/// [`normal_cdf_pdf`] from `e = exp(−z²/2)`.
#[inline]
fn normal_cdf_pdf_of(z: f64, e: f64) -> (f64, f64) {
    let x = z / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * e;
    (
        0.5 * (1.0 + erf.copysign(x)),
        e * (0.5 * std::f64::consts::FRAC_2_SQRT_PI / std::f64::consts::SQRT_2),
    )
}

/// The split `k` of the samples `lo..hi` (prefix sums `cum`) of the
/// least-squares two-level step, outside brighter: `k` maximises
/// `a·b/(a+b)·(outside − inside)²` with `a = k − lo`, `b = hi − k`. Least
/// squares is unbiased on a symmetric blur in linear intensity (measured: a
/// likelihood for gamma speckle, like any log-domain score, pulls the edge
/// to the dark side by ~2 px).
fn step_split(cum: &[f64], lo: usize, hi: usize) -> Option<usize> {
    if hi < lo + 4 {
        return None;
    }
    let total = cum[hi] - cum[lo];
    let (mut best, mut at) = (0.0, None);
    for k in lo + 2..hi - 1 {
        let (a, b) = ((k - lo) as f64, (hi - k) as f64);
        let inside = (cum[k] - cum[lo]) / a;
        let outside = (total - (cum[k] - cum[lo])) / b;
        let d = outside - inside;
        let score = d * d * a * b / (a + b);
        if d > 0.0 && score > best {
            best = score;
            at = Some(k);
        }
    }
    at
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark disc of radius `r` (m) centred at the origin, its linear
    /// intensity (0.09 inside, 1 outside) blurred radially by a Gaussian
    /// of σ = `blur` (m), log-compressed over 50 dB; 0.1 mm pixels.
    fn blurred_disc(r: f64, blur: f64) -> (Vec<u8>, PixelMapping) {
        let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0).unwrap();
        let phi = |x: f64| 0.5 * (1.0 + erf(x / std::f64::consts::SQRT_2));
        let data = (0..400 * 400)
            .map(|i| {
                let p = map.to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64));
                let intensity = 0.09 + 0.91 * phi((p.coords.norm() - r) / blur);
                let db = 10.0 * intensity.log10();
                ((db + 50.0) / 50.0 * 255.0).round() as u8
            })
            .collect();
        (data, map)
    }

    /// Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7): enough for a test image.
    fn erf(x: f64) -> f64 {
        let t = 1.0 / (1.0 + 0.3275911 * x.abs());
        let y = 1.0
            - t * (0.254829592
                + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))))
                * (-x * x).exp();
        y.copysign(x)
    }

    #[test]
    fn the_step_fit_removes_the_log_images_inward_bias() {
        let (data, map) = blurred_disc(0.01, 0.4e-3);
        let image = GrayImage::new(400, 400, &data).unwrap();
        let mut pts = [Point2::origin(); 20];
        let radius = |opts: &ExtractOptions, pts: &mut [Point2<f64>]| {
            let n = extract_contour(&image, &map, &Point2::origin(), opts, pts).unwrap();
            assert_eq!(n, 20);
            pts.iter().map(|p| p.coords.norm()).sum::<f64>() / 20.0
        };
        let paper = radius(&ExtractOptions::paper(), &mut pts);
        let refined = radius(&ExtractOptions::default(), &mut pts);
        // The log steepens the dark half: the strongest gradient is inside.
        assert!(paper < 0.01 - 0.2e-3, "paper's edge at {paper}");
        assert!(
            (refined - 0.01).abs() < 0.05e-3,
            "refined edge at {refined}"
        );
    }

    #[test]
    fn tracking_searches_near_the_previous_contour_only() {
        // Two dark discs' edges, radii 6 mm and 12 mm: tracking from a
        // contour at 11 mm finds the outer one, whatever the inner edge.
        let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0).unwrap();
        let data: Vec<u8> = (0..400 * 400)
            .map(|i| {
                let r = map
                    .to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64))
                    .coords
                    .norm();
                if r < 0.006 {
                    20
                } else if r < 0.012 {
                    120
                } else {
                    180
                }
            })
            .collect();
        let image = GrayImage::new(400, 400, &data).unwrap();
        let previous: Vec<Point2<f64>> = (0..20)
            .map(|k| Point2::from(ray_direction(k, 20) * 0.011))
            .collect();
        let mut pts = [Point2::origin(); 20];
        let n = track_contour(
            &image,
            &map,
            &previous,
            &ExtractOptions::default(),
            &mut pts,
        )
        .unwrap();
        assert_eq!(n, 20);
        for p in &pts {
            assert!(
                (p.coords.norm() - 0.012).abs() < 0.05e-3,
                "{}",
                p.coords.norm()
            );
        }
    }

    #[test]
    fn polygon_crossing_of_a_square() {
        let sq = [
            Point2::new(1.0, 1.0),
            Point2::new(-1.0, 1.0),
            Point2::new(-1.0, -1.0),
            Point2::new(1.0, -1.0),
        ];
        let t = polygon_crossing(&sq, &Point2::origin(), &Vector2::new(1.0, 0.0)).unwrap();
        assert!((t - 1.0).abs() < 1e-15);
        let d = Vector2::new(1.0, 1.0).normalize();
        let t = polygon_crossing(&sq, &Point2::origin(), &d).unwrap();
        assert!((t - 2f64.sqrt()).abs() < 1e-12);
        assert!(polygon_crossing(&sq, &Point2::new(5.0, 0.0), &Vector2::new(1.0, 0.0)).is_none());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let data = [128u8; 100];
        let image = GrayImage::new(10, 10, &data).unwrap();
        let map = PixelMapping::new(1e-4, -1e-4, 5.0, 5.0).unwrap();
        let mut pts = [Point2::origin(); 20];
        let o = Point2::origin();
        for bad in [
            ExtractOptions {
                rays: 2,
                ..Default::default()
            },
            ExtractOptions {
                step: 0.0,
                ..Default::default()
            },
            ExtractOptions {
                step: f64::NAN,
                ..Default::default()
            },
            ExtractOptions {
                max_radius: 1.0,
                ..Default::default()
            },
            ExtractOptions {
                ray_sigma: -1.0,
                ..Default::default()
            },
            ExtractOptions {
                min_gradient: f64::INFINITY,
                ..Default::default()
            },
            ExtractOptions {
                track_band: 0.0,
                ..Default::default()
            },
            ExtractOptions {
                refine_window: f64::NAN,
                ..Default::default()
            },
            ExtractOptions {
                refine_strip: -1e-3,
                ..Default::default()
            },
            ExtractOptions {
                dynamic_range_db: 1e3,
                ..Default::default()
            },
        ] {
            let e = extract_contour(&image, &map, &o, &bad, &mut pts).unwrap_err();
            assert!(matches!(e, FeatureError::InvalidOption { .. }), "{e}");
        }
        let opts = ExtractOptions::default();
        assert!(extract_contour(&image, &map, &o, &opts, &mut pts[..3]).is_err());
        assert!(
            extract_contour(&image, &map, &Point2::new(f64::NAN, 0.0), &opts, &mut pts).is_err()
        );
        assert!(track_contour(&image, &map, &[o, o], &opts, &mut pts).is_err());
        let nan = [o, o, Point2::new(0.0, f64::NAN)];
        assert!(track_contour(&image, &map, &nan, &opts, &mut pts).is_err());
        // A flat image: no edge anywhere, every ray dropped.
        assert_eq!(
            extract_contour(&image, &map, &o, &opts, &mut pts).unwrap(),
            0
        );
        assert!(GrayImage::new(usize::MAX, 2, &data).is_err());
    }

    /// An elongated section makes the rays from its centroid cross the
    /// boundary obliquely: an arc about the centre then cuts across the
    /// edge and smears it, a strip bent along the previous contour does
    /// not. On an ellipse (18 × 9 mm semi-axes) with i.i.d. exponential
    /// speckle, the shaped strips' RMS error must be well below the arcs'.
    #[test]
    fn strips_along_the_previous_contour_beat_arcs_on_oblique_edges() {
        let map = PixelMapping::new(1e-4, -1e-4, 250.0, 150.0).unwrap();
        let (a, b) = (0.018, 0.009);
        let inside = |p: &Point2<f64>| (p.x / a).powi(2) + (p.y / b).powi(2) < 1.0;
        // The ellipse's radius along the angle `phi`.
        let radius = |phi: f64| 1.0 / ((phi.cos() / a).powi(2) + (phi.sin() / b).powi(2)).sqrt();
        let previous: Vec<Point2<f64>> = (0..20)
            .map(|k| {
                let d = ray_direction(k, 20);
                Point2::from(d * radius(d.y.atan2(d.x)))
            })
            .collect();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let mut sq = [0.0f64; 2];
        for _ in 0..4 {
            let data: Vec<u8> = (0..500 * 300)
                .map(|i| {
                    let p = map.to_metric(&Point2::new((i % 500) as f64, (i / 500) as f64));
                    let mean = if inside(&p) { 0.09 } else { 1.0 };
                    let db = 10.0 * (-mean * uniform().ln()).log10();
                    ((db + 40.0) / 50.0 * 255.0).round().clamp(0.0, 255.0) as u8
                })
                .collect();
            let image = GrayImage::new(500, 300, &data).unwrap();
            for (err, follow) in sq.iter_mut().zip([false, true]) {
                let opts = ExtractOptions {
                    follow_contour: follow,
                    ..ExtractOptions::default()
                };
                let mut pts = [Point2::origin(); 20];
                let n = track_contour(&image, &map, &previous, &opts, &mut pts).unwrap();
                assert!(n >= 18, "{n} rays");
                for p in &pts[..n] {
                    *err += (p.coords.norm() - radius(p.y.atan2(p.x))).powi(2) / n as f64;
                }
            }
        }
        let (arc, shaped) = ((sq[0] / 4.0).sqrt(), (sq[1] / 4.0).sqrt());
        assert!(
            shaped < 0.5 * arc && shaped < 0.15e-3,
            "RMS error: arcs {arc}, shaped strips {shaped} (m; measured 5.7e-4, 1.0e-4)"
        );
    }
}

#[cfg(test)]
mod blurred_step_tests {
    use super::*;

    /// A small xorshift generator: these tests need no more.
    struct XorShift(u64);
    impl XorShift {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        /// Gamma(shape `looks`, mean 1): the mean of `looks` exponentials.
        fn speckle(&mut self, looks: usize) -> f64 {
            (0..looks).map(|_| -self.uniform().ln()).sum::<f64>() / looks as f64
        }
    }

    /// The speckle log-likelihood's running product of μ neither
    /// underflows nor overflows: scaling the data and the levels by `s`
    /// only subtracts `n·ln s`. At 1e-20 (the darkest level of a 200 dB
    /// display) 61 samples multiply to 1e-1200.
    #[test]
    fn the_speckle_likelihood_survives_extreme_intensities() {
        let mut rng = XorShift(0x0bad_5eed_1234_5678);
        let n = 61;
        let x: Vec<f64> = (0..n)
            .map(|i| (0.09 + 0.91 * normal_cdf((i as f64 - 30.3) / 5.0)) * rng.speckle(4))
            .collect();
        let (mut c, mut p) = (vec![0.0; n], vec![0.0; n]);
        let t = nalgebra::Vector4::new(0.09, 1.0, 30.0, 5.0);
        let reference = loglik(&x, (0, n), &t, &mut c, &mut p);
        for scale in [1e-250, 1e-20, 1e20, 1e250] {
            let xs: Vec<f64> = x.iter().map(|v| v * scale).collect();
            let ts = nalgebra::Vector4::new(t[0] * scale, t[1] * scale, t[2], t[3]);
            let l = loglik(&xs, (0, n), &ts, &mut c, &mut p);
            let expected = reference - n as f64 * scale.ln();
            assert!(
                (l - expected).abs() < 1e-9 * expected.abs(),
                "scale {scale}: {l} against {expected}"
            );
        }
    }

    /// Profiles across a blurred edge with gamma speckle (0.09 → 1, as
    /// the synthesised egg): the sharp two-level split is biased towards
    /// the bright side, the blurred-step likelihood is not.
    #[test]
    fn the_blurred_step_likelihood_is_unbiased_where_the_split_is_not() {
        let mut rng = XorShift(0x1234_5678_9abc_def1);
        for &(sigma, looks) in &[(6.0, 4usize), (3.0, 4), (10.0, 4), (6.0, 2), (6.0, 16)] {
            let (truth, n, trials) = (30.3, 61, 1000);
            let (mut split_bias, mut ml_bias) = (0.0, 0.0);
            for _ in 0..trials {
                let x: Vec<f64> = (0..n)
                    .map(|i| {
                        let mu = 0.09 + 0.91 * normal_cdf((i as f64 - truth) / sigma);
                        mu * rng.speckle(looks)
                    })
                    .collect();
                let mut cum = vec![0.0; n + 1];
                for i in 0..n {
                    cum[i + 1] = cum[i] + x[i];
                }
                let k = step_split(&cum, 0, n).unwrap();
                split_bias += (k as f64 - 0.5 - truth) / trials as f64;
                ml_bias += (blurred_step(&x, 0, n, k, 4.0, &mut vec![0.0; n], &mut vec![0.0; n])
                    .unwrap()
                    - truth)
                    / trials as f64;
            }
            // Measured (samples): split 0.47–2.5, likelihood 0.05–0.31 (a
            // log-domain least squares with the same model: −0.03–0.29,
            // noisier; not kept).
            assert!(
                split_bias > 0.4,
                "σ {sigma}, {looks} looks: split bias {split_bias}"
            );
            assert!(
                ml_bias.abs() < 0.35,
                "σ {sigma}, {looks} looks: bias {ml_bias}"
            );
            assert!(ml_bias.abs() < split_bias / 2.0);
        }
    }

    #[test]
    fn the_gaussian_recurrence_matches_exp() {
        // Windows of 21 samples, σ from the fit's bounds (0.3 to 5
        // samples), centres inside and outside the window.
        let mut out = [0.0; 21];
        for s in [1.0 / 0.3, 1.0, 0.25, 0.2] {
            for x0 in [-10.3, -10.0, -0.5, 0.0, 3.7, -25.0, 5.0] {
                gaussians(&mut out, x0, s);
                for (j, v) in out.iter().enumerate() {
                    let z = (x0 + j as f64) * s;
                    let exact = (-0.5 * z * z).exp();
                    // Relative to the value, or to 1e-12 of the peak for
                    // values the fit cannot see.
                    let err = (v - exact).abs() / exact.max(1e-12);
                    assert!(err <= 1e-13, "s {s} x0 {x0} j {j}: {v:e} against {exact:e}");
                }
            }
        }
    }

    #[test]
    fn the_swar_box_sum_is_the_byte_sum() {
        // Pseudo-random bytes, extremes included.
        let (width, height) = (40, 30);
        let mut state = 12345u64;
        let data: Vec<u8> = (0..width * height)
            .map(|i| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                match i % 7 {
                    0 => 255,
                    1 => 0,
                    _ => (state >> 56) as u8,
                }
            })
            .collect();
        let image = GrayImage::new(width, height, &data).unwrap();
        let mut checked = 0;
        for w in 1..=17 {
            for h in 1..=30 {
                for (x0, y0) in [(0, 0), (3, 5), (width - w, height - h), (24 - w.min(24), 0)] {
                    if x0 + w > width || y0 + h > height {
                        continue;
                    }
                    let want = image.box_sum(x0, y0, w, h);
                    if let Some(got) = image.box_sum_swar(x0, y0, w, h) {
                        assert_eq!(got, want, "{w}x{h} at ({x0}, {y0})");
                        checked += 1;
                    }
                }
            }
        }
        // All-white boxes of 256 pixels, the lanes' largest total.
        let white = vec![255u8; 64 * 64];
        let image = GrayImage::new(64, 64, &white).unwrap();
        assert_eq!(image.box_sum_swar(0, 0, 16, 16), Some(255 * 256));
        assert_eq!(image.box_sum_swar(0, 0, 11, 11), Some(255 * 121));
        assert_eq!(image.box_sum_swar(0, 0, 16, 17), None);
        assert!(checked > 100, "{checked}");
    }

    #[test]
    fn normal_cdf_is_accurate() {
        for (z, p) in [
            (0.0, 0.5),
            (1.0, 0.841_344_746),
            (-1.96, 0.024_997_895),
            (3.0, 0.998_650_102),
        ] {
            assert!((normal_cdf(z) - p).abs() < 2e-7, "Φ({z})");
        }
    }
}
