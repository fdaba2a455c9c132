//! The ray search: look-up tables, working arrays, the coarse edge and its refinement.

use nalgebra::{Point2, Vector2};
use sonoservo_geometry::PixelMapping;

use super::*;

/// What the rays share for one set of options.
#[derive(Clone)]
pub(super) struct Tables {
    /// The Gaussian along the ray, in samples, and its half-length.
    pub(super) kernel: [f64; MAX_SAMPLES],
    pub(super) half: usize,
    /// Grey level → linear intensity (or the grey level itself).
    pub(super) lut: [f64; 256],
    /// The coarse search's step along the ray, m.
    pub(super) coarse_step: f64,
}

impl Tables {
    pub(super) fn new(opts: &ExtractOptions) -> Self {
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
pub(super) struct Scratch {
    pub(super) profile: [f64; MAX_SAMPLES],
    pub(super) smooth: [f64; MAX_SAMPLES],
    pub(super) cum: [f64; MAX_SAMPLES + 1],
    /// Each strip sample's pixel direction and offset along the ray.
    pub(super) strip: [(Vector2<f64>, f64); 2 * 256 + 1],
    /// Φ and φ of the blurred step's last accepted point, per sample.
    pub(super) cdf: [f64; MAX_SAMPLES],
    pub(super) pdf: [f64; MAX_SAMPLES],
}

impl Scratch {
    pub(super) fn new() -> Self {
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
pub(super) struct Rays<'i, 'a> {
    pub(super) image: &'i GrayImage<'a>,
    pub(super) mapping: &'i PixelMapping,
    pub(super) opts: &'i ExtractOptions,
    pub(super) tables: &'i Tables,
    pub(super) scratch: &'i mut Scratch,
}

/// Where tracking's rays start: the mean of the previous contour's points.
pub(super) fn rays_origin(previous: &[Point2<f64>]) -> Point2<f64> {
    Point2::from(
        previous.iter().fold(Vector2::zeros(), |s, p| s + p.coords) / previous.len() as f64,
    )
}

impl<'i, 'a> Rays<'i, 'a> {
    pub(super) fn new(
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
    pub(super) fn extract(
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
        Ok(self.complete_from_shape(centre, points, found))
    }

    /// [`track_contour`] once the options are checked.
    pub(super) fn track(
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
        let centre = rays_origin(previous);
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
        let found = if opts.track_weak_edges {
            self.weak_rays(
                &centre,
                points,
                found,
                &shape,
                opts.track_band,
                Expect::Contour(previous),
            )
        } else {
            found
        };
        Ok(found)
    }

    /// The contour point on the ray `centre + t·dir`, `t ∈ [from, to]`.
    pub(super) fn edge(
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
    pub(super) fn coarse(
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
    pub(super) fn refine(
        &mut self,
        centre: &Point2<f64>,
        dir: &Vector2<f64>,
        t0: f64,
        shape: &Shape,
    ) -> Option<f64> {
        self.refine_with_contrast(centre, dir, t0, shape)
            .map(|(t, _)| t)
    }

    /// [`Self::refine`] and the fitted step's contrast: the outside level
    /// over the inside one (linear intensity, or grey levels when the
    /// display is not undone) on the final window.
    pub(super) fn refine_with_contrast(
        &mut self,
        centre: &Point2<f64>,
        dir: &Vector2<f64>,
        t0: f64,
        shape: &Shape,
    ) -> Option<(f64, f64)> {
        let o = self.opts;
        // Samples every step along the ray (the likelihood fit is
        // continuous) and every 0.4 mm across it: the lateral speckle is
        // correlated over about a millimetre (measured on 32 frames with
        // ±4 mm strips: p95 2.66 px at 0.3 mm, 2.57 at 0.4, 2.92 at 0.5;
        // 0.05 mm along and 0.2 mm across give the same errors at 1.5× the
        // cost).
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
        let inside = (cum[k2] - cum[lo]) / (k2 - lo) as f64;
        let outside = (cum[hi] - cum[k2]) / (hi - k2) as f64;
        let per = (2 * strip + 1) as f64;
        for v in profile.iter_mut().take(hi).skip(lo) {
            *v /= per;
        }
        let at = blurred_step(&profile[..hi], lo, hi, k2, 4.0, &mut cdf[..], &mut pdf[..])
            .unwrap_or(k2 as f64 - 0.5);
        Some((t_first + at * h, outside / inside))
    }
}
