//! The edge model: the two-level and the blurred step, and the speckle likelihood.

/// `(Σ kᵢvᵢ, Σ kᵢ)` in two interleaved partial sums, which vectorise (one
/// running sum must add in order and does not; the iterator chain it
/// replaced was a fifth of the coarse search).
#[inline]
pub(super) fn dot_and_sum(k: &[f64], v: &[f64]) -> (f64, f64) {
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
pub(super) fn blurred_step(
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
pub(super) fn loglik(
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
pub(super) fn normal_cdf(z: f64) -> f64 {
    normal_cdf_pdf(z).0
}

/// Φ(z) (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7, ample for an edge
/// fit) and φ(z), sharing their one exponential `exp(−z²/2)`.
#[cfg(test)]
pub(super) fn normal_cdf_pdf(z: f64) -> (f64, f64) {
    normal_cdf_pdf_of(z, (-0.5 * z * z).exp())
}

/// `out[j] = exp(−z_j²/2)` at `z_j = (x0 + j)·s`, by the Gaussian's
/// product recurrence outwards from the `z` nearest 0: three `exp` for
/// the whole window instead of one per sample (relative error about
/// `n·ε`; outwards the values only shrink, so an underflow to 0 is the
/// true value's).
pub(super) fn gaussians(out: &mut [f64], x0: f64, s: f64) {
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
pub(super) fn normal_cdf_pdf_of(z: f64, e: f64) -> (f64, f64) {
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
pub(super) fn step_split(cum: &[f64], lo: usize, hi: usize) -> Option<usize> {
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
mod blurred_step_tests {
    use super::super::GrayImage;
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
