//! Where to start the rays when no one clicked: points deep inside the
//! frame's dark targets (`sonoservo extract` and `sonoservo register` use
//! them). They allocate; a loop seeds once, then tracks.

use nalgebra::Point2;
use sonoservo_geometry::PixelMapping;

use super::{ExtractOptions, GrayImage, extract_contour};

/// Seeds (image plane, m) to try, in order: the deepest points of the
/// four largest dark regions (2 × 2 mm squares below Otsu's threshold of
/// their histogram, 4-connected, each one's cell farthest from its
/// border), then the centres of the darkest blobs against their surround
/// (boxes of half-size 10, 5 and 2.5 mm against the ring out to twice
/// their size, which a gain changing with depth shifts alike). Squares
/// and boxes holding black (0) pixels, outside a convex probe's sector,
/// are left out. At least one point.
pub fn seed_candidates(frame: &GrayImage<'_>, map: &PixelMapping) -> Vec<Point2<f64>> {
    let mut seeds = dark_seeds(frame, map, DARK_REGIONS);
    seeds.extend(blob_seeds(frame, map));
    seeds
}

/// The dark regions [`seed_candidates`] takes a seed in.
const DARK_REGIONS: usize = 4;

/// Of [`seed_candidates`], the one whose search along whole rays
/// ([`extract_contour`] with `opts`) finds the most edges, the first of
/// equals.
///
/// ```
/// use nalgebra::Point2;
/// use sonoservo_features::image::{ExtractOptions, GrayImage, best_seed};
/// use sonoservo_geometry::PixelMapping;
/// // A dark disc of radius 1 cm off the centre of a bright frame, 0.1 mm
/// // pixels.
/// let map = PixelMapping::new(1e-4, -1e-4, 200.0, 200.0)?;
/// let data: Vec<u8> = (0..400 * 400)
///     .map(|i| {
///         let p = map.to_metric(&Point2::new((i % 400) as f64, (i / 400) as f64));
///         let inside = (p - Point2::new(0.005, -0.004)).norm() < 0.01;
///         if inside { 60 } else { 180 }
///     })
///     .collect();
/// let image = GrayImage::new(400, 400, &data)?;
/// let seed = best_seed(&image, &map, &ExtractOptions::default());
/// assert!((seed - Point2::new(0.005, -0.004)).norm() < 0.005);
/// # Ok::<(), sonoservo_features::FeatureError>(())
/// ```
pub fn best_seed(image: &GrayImage<'_>, map: &PixelMapping, opts: &ExtractOptions) -> Point2<f64> {
    let mut points = vec![Point2::origin(); opts.rays];
    // The candidates are never empty: the first is the seed of equals.
    let (mut best, mut found) = (Point2::origin(), None);
    for seed in seed_candidates(image, map) {
        let n = extract_contour(image, map, &seed, opts, &mut points).unwrap_or(0);
        if found.is_none_or(|f| n > f) {
            (best, found) = (seed, Some(n));
        }
        if n == opts.rays {
            break;
        }
    }
    best
}

/// Points deep inside the frame's dark targets: the frame's 2 mm
/// squares' means on a grid of 4-pixel steps (integral images), the dark
/// ones (below Otsu's threshold of their histogram: a target of any size;
/// half-way between the 10th and 90th percentiles put the threshold in the
/// background's own spread when the target covered less than a tenth of
/// the frame), their
/// `k` largest 4-connected regions (largest first), and each one's cell
/// farthest from its border; at least one point, the frame's centre
/// when no square is dark. The darkest square alone is a random point of a uniformly dark
/// target, often next to its edge, where the rays miss the far side.
/// Squares holding black (0) pixels are skipped: outside a convex probe's
/// sector, not tissue.
pub(crate) fn dark_seeds(frame: &GrayImage<'_>, map: &PixelMapping, k: usize) -> Vec<Point2<f64>> {
    let (w, h) = (frame.width, frame.height);
    let sums = Sums::of(frame);
    let one_mm = pixels_per_mm(map);
    let (hx, hy) = (
        (one_mm.x.abs().round() as usize).clamp(1, w / 2),
        (one_mm.y.abs().round() as usize).clamp(1, h / 2),
    );
    // The grid of squares: their means (NaN where a square holds black).
    let (rows, cols): (Vec<usize>, Vec<usize>) = (
        (hy..h - hy).step_by(4).collect(),
        (hx..w - hx).step_by(4).collect(),
    );
    let (gh, gw) = (rows.len(), cols.len());
    let centre = map.to_metric(&Point2::new((w / 2) as f64, (h / 2) as f64));
    if gh == 0 || gw == 0 {
        return vec![centre];
    }
    let mut mean = vec![f64::NAN; gh * gw];
    for (i, &r) in rows.iter().enumerate() {
        for (j, &c) in cols.iter().enumerate() {
            let (r0, r1, c0, c1) = (r - hy, r + hy, c - hx, c + hx);
            if sums.zeros(r0, r1, c0, c1) == 0 {
                let s = sums.grey(r0, r1, c0, c1);
                mean[i * gw + j] = s as f64 / ((r1 - r0) * (c1 - c0)) as f64;
            }
        }
    }
    let mut sorted: Vec<f64> = mean.iter().copied().filter(|v| !v.is_nan()).collect();
    if sorted.is_empty() {
        return vec![centre];
    }
    sorted.sort_by(f64::total_cmp);
    let threshold = otsu(&sorted);
    let dark: Vec<bool> = mean.iter().map(|v| *v < threshold).collect();
    // The 4-connected dark regions and their sizes.
    let mut label = vec![0u32; gh * gw];
    let mut sizes = vec![0usize];
    let mut stack = Vec::new();
    for start in 0..gh * gw {
        if !dark[start] || label[start] != 0 {
            continue;
        }
        let next = sizes.len() as u32;
        label[start] = next;
        stack.push(start);
        let mut size = 0;
        while let Some(k) = stack.pop() {
            size += 1;
            let (i, j) = (k / gw, k % gw);
            let neighbours = [
                (i > 0).then(|| k - gw),
                (i + 1 < gh).then(|| k + gw),
                (j > 0).then(|| k - 1),
                (j + 1 < gw).then(|| k + 1),
            ];
            for n in neighbours.into_iter().flatten() {
                if dark[n] && label[n] == 0 {
                    label[n] = next;
                    stack.push(n);
                }
            }
        }
        sizes.push(size);
    }
    // The largest first (ties: the first found).
    let mut order: Vec<u32> = (1..sizes.len() as u32).collect();
    order.sort_by_key(|l| std::cmp::Reverse(sizes[*l as usize]));
    if order.is_empty() {
        return vec![centre];
    }
    let mut dist = vec![0u32; gh * gw];
    order
        .iter()
        .take(k.max(1))
        .map(|&best| {
            let k = deepest_cell(&label, best, gh, gw, &mut dist);
            map.to_metric(&Point2::new(cols[k % gw] as f64, rows[k / gw] as f64))
        })
        .collect()
}

/// The cell of region `best` farthest from its border: city-block
/// distance by two chamfer passes (the grid's edge counts as border).
fn deepest_cell(label: &[u32], best: u32, gh: usize, gw: usize, dist: &mut [u32]) -> usize {
    for (d, l) in dist.iter_mut().zip(label) {
        *d = if *l == best { u32::MAX / 2 } else { 0 };
    }
    for i in 0..gh {
        for j in 0..gw {
            let k = i * gw + j;
            if dist[k] == 0 {
                continue;
            }
            let up = if i > 0 { dist[k - gw] } else { 0 };
            let left = if j > 0 { dist[k - 1] } else { 0 };
            dist[k] = dist[k].min(up.min(left) + 1);
        }
    }
    for i in (0..gh).rev() {
        for j in (0..gw).rev() {
            let k = i * gw + j;
            let down = if i + 1 < gh { dist[k + gw] } else { 0 };
            let right = if j + 1 < gw { dist[k + 1] } else { 0 };
            dist[k] = dist[k].min(down.min(right) + 1);
        }
    }
    (0..gh * gw).max_by_key(|k| dist[*k]).unwrap_or(0)
}

/// Otsu's threshold of sorted values: the split that maximises the
/// between-class variance, `n₀·n₁·(μ₀ − μ₁)²`, over every split point.
fn otsu(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    let total: f64 = sorted.iter().sum();
    let (mut best, mut at, mut below) = (f64::NEG_INFINITY, sorted[0], 0.0);
    for k in 1..n {
        below += sorted[k - 1];
        // Equal values stay on one side.
        if sorted[k] == sorted[k - 1] {
            continue;
        }
        let (n0, n1) = (k as f64, (n - k) as f64);
        let d = below / n0 - (total - below) / n1;
        let v = n0 * n1 * d * d;
        if v > best {
            (best, at) = (v, 0.5 * (sorted[k - 1] + sorted[k]));
        }
    }
    at
}

/// The centres of the frame's darkest blobs against their surround, one
/// per scale: boxes of half-size 2.5, 5 and 10 mm, each scored by the
/// mean of the ring out to twice its size minus its own mean (grey
/// levels), on a grid of 4-pixel steps, boxes holding black (0) pixels
/// left out. A gain that changes with depth shifts a box and its ring
/// alike, so a lesion stands out where a global threshold merges it with
/// a band of dark rows (the shallow rows of a dynamic aperture's convex
/// frames, `docs/simus.md`). Largest scale first.
pub(crate) fn blob_seeds(frame: &GrayImage<'_>, map: &PixelMapping) -> Vec<Point2<f64>> {
    let (w, h) = (frame.width, frame.height);
    let sums = Sums::of(frame);
    let one_mm = pixels_per_mm(map);
    let mut out = Vec::new();
    for mm in [10.0, 5.0, 2.5] {
        let (fx, fy) = (
            (one_mm.x.abs() * mm).round().max(1.0),
            (one_mm.y.abs() * mm).round().max(1.0),
        );
        // The ring's outer box must fit in the frame (in f64 first: a
        // mapping of tiny pixels must not overflow the sizes).
        if !(4.0 * fx < w as f64 && 4.0 * fy < h as f64) {
            continue;
        }
        let (hx, hy) = (fx as usize, fy as usize);
        let mut best: Option<(f64, usize, usize)> = None;
        for r in (2 * hy..h - 2 * hy).step_by(4) {
            for c in (2 * hx..w - 2 * hx).step_by(4) {
                let (i0, i1, j0, j1) = (r - hy, r + hy, c - hx, c + hx);
                let (o0, o1, p0, p1) = (r - 2 * hy, r + 2 * hy, c - 2 * hx, c + 2 * hx);
                if sums.zeros(o0, o1, p0, p1) > 0 {
                    continue;
                }
                let (inner, outer) = (
                    sums.grey(i0, i1, j0, j1) as f64,
                    sums.grey(o0, o1, p0, p1) as f64,
                );
                let (n_in, n_out) = (
                    ((i1 - i0) * (j1 - j0)) as f64,
                    ((o1 - o0) * (p1 - p0)) as f64,
                );
                let score = (outer - inner) / (n_out - n_in) - inner / n_in;
                if best.is_none_or(|(b, _, _)| score > b) {
                    best = Some((score, r, c));
                }
            }
        }
        if let Some((_, r, c)) = best {
            out.push(map.to_metric(&Point2::new(c as f64, r as f64)));
        }
    }
    out
}

/// Summed-area tables of a frame's grey levels and of its black (0)
/// pixels, `(w + 1) × (h + 1)`: any box's sum in four look-ups.
struct Sums {
    w: usize,
    grey: Vec<u64>,
    zeros: Vec<u64>,
}

impl Sums {
    fn of(frame: &GrayImage<'_>) -> Self {
        let (w, h) = (frame.width, frame.height);
        let mut grey = vec![0u64; (w + 1) * (h + 1)];
        let mut zeros = vec![0u64; (w + 1) * (h + 1)];
        for r in 0..h {
            let (mut row, mut zrow) = (0u64, 0u64);
            for c in 0..w {
                row += frame.data[r * w + c] as u64;
                zrow += u64::from(frame.data[r * w + c] == 0);
                grey[(r + 1) * (w + 1) + c + 1] = grey[r * (w + 1) + c + 1] + row;
                zeros[(r + 1) * (w + 1) + c + 1] = zeros[r * (w + 1) + c + 1] + zrow;
            }
        }
        Self { w, grey, zeros }
    }

    fn boxed(&self, t: &[u64], r0: usize, r1: usize, c0: usize, c1: usize) -> u64 {
        let w = self.w + 1;
        t[r1 * w + c1] + t[r0 * w + c0] - t[r0 * w + c1] - t[r1 * w + c0]
    }

    /// The grey levels' sum over rows `r0..r1`, columns `c0..c1`.
    fn grey(&self, r0: usize, r1: usize, c0: usize, c1: usize) -> u64 {
        self.boxed(&self.grey, r0, r1, c0, c1)
    }

    /// The black pixels in rows `r0..r1`, columns `c0..c1`.
    fn zeros(&self, r0: usize, r1: usize, c0: usize, c1: usize) -> u64 {
        self.boxed(&self.zeros, r0, r1, c0, c1)
    }
}

/// Pixels per millimetre along columns and rows (signed as the mapping).
fn pixels_per_mm(map: &PixelMapping) -> nalgebra::Vector2<f64> {
    map.to_pixel(&Point2::new(1e-3, 1e-3)) - map.to_pixel(&Point2::origin())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Grey-level noise in −32..32 from a xorshift of `state`.
    fn speckle_like(mut state: u64) -> impl FnMut() -> i32 {
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 58) as i32 - 32
        }
    }

    /// On speckle-like noise, a large dark ellipse and a small darker
    /// blob: the seed is deep inside the ellipse, not in the blob and not
    /// at the ellipse's edge.
    #[test]
    fn the_seed_is_deep_in_the_largest_dark_region() {
        let (w, h) = (400, 300);
        let mut noise = speckle_like(0x9E37_79B9_7F4A_7C15u64);
        let mut data = vec![0u8; w * h];
        for r in 0..h {
            for c in 0..w {
                let (x, y) = (c as f64 - 150.0, r as f64 - 160.0);
                let ellipse = (x / 90.0).powi(2) + (y / 60.0).powi(2) < 1.0;
                let blob = (c as f64 - 330.0).hypot(r as f64 - 60.0) < 12.0;
                let level = if blob {
                    30
                } else if ellipse {
                    90
                } else {
                    170
                };
                data[r * w + c] = (level + noise()).clamp(1, 255) as u8;
            }
        }
        let frame = GrayImage::new(w, h, &data).unwrap();
        let map = PixelMapping::new(1e-4, -1e-4, 0.0, 0.0).unwrap();
        let p = map.to_pixel(&dark_seeds(&frame, &map, 1)[0]);
        let (x, y) = (p.x - 150.0, p.y - 160.0);
        let depth = 1.0 - ((x / 90.0).powi(2) + (y / 60.0).powi(2)).sqrt();
        assert!(
            depth > 0.6,
            "seed at ({:.0}, {:.0}), depth {depth:.2}",
            p.x,
            p.y
        );
    }

    /// Under a gain rising with depth by 60 grey levels over the frame
    /// (most of the lesion's contrast of 70), every blob seed lies inside
    /// a dark ellipse that reaches up into the dark shallow rows: a box
    /// and its ring see the gain alike.
    #[test]
    fn blob_seeds_lie_in_a_lesion_under_a_depth_gain() {
        let (w, h) = (400, 400);
        let mut noise = speckle_like(0x2545_F491_4F6C_DD1Du64);
        let inside =
            |c: f64, r: f64| ((c - 200.0) / 110.0).powi(2) + ((r - 140.0) / 100.0).powi(2) < 1.0;
        let mut data = vec![0u8; w * h];
        for r in 0..h {
            for c in 0..w {
                // 60 grey levels darker at the top than at the bottom.
                let gain = -60.0 * (1.0 - r as f64 / h as f64);
                let tissue = if inside(c as f64, r as f64) {
                    100.0
                } else {
                    170.0
                };
                data[r * w + c] = ((tissue + gain) as i32 + noise()).clamp(1, 255) as u8;
            }
        }
        let frame = GrayImage::new(w, h, &data).unwrap();
        let map = PixelMapping::new(2e-4, -2e-4, 0.0, 0.0).unwrap();
        let deep = |p: &Point2<f64>| {
            let q = map.to_pixel(p);
            1.0 - (((q.x - 200.0) / 110.0).powi(2) + ((q.y - 140.0) / 100.0).powi(2)).sqrt()
        };
        let depths: Vec<f64> = blob_seeds(&frame, &map).iter().map(deep).collect();
        assert!(
            depths.len() == 3 && depths.iter().all(|d| *d > 0.0),
            "blob seeds' depths in the ellipse (1 its centre, 0 its edge): {depths:?}"
        );
    }

    /// Frames with nothing to find, the smallest frame and mappings of
    /// absurd scale give finite seeds, not a panic.
    #[test]
    fn degenerate_frames_give_finite_seeds() {
        let flat = vec![128u8; 50 * 40];
        let tiny = [0u8, 10, 20, 30, 40, 50, 60, 70, 80];
        let black = vec![0u8; 30 * 30];
        let frames = [
            GrayImage::new(50, 40, &flat).unwrap(),
            GrayImage::new(3, 3, &tiny).unwrap(),
            GrayImage::new(30, 30, &black).unwrap(),
        ];
        for scale in [1e-12, 1e-4, 10.0] {
            let map = PixelMapping::new(scale, -scale, 1.0, 1.0).unwrap();
            for f in &frames {
                let opts = ExtractOptions::default();
                let all = seed_candidates(f, &map);
                assert!(!all.is_empty());
                for p in all.iter().chain([best_seed(f, &map, &opts)].iter()) {
                    assert!(p.x.is_finite() && p.y.is_finite(), "{p:?} at scale {scale}");
                }
            }
        }
    }

    /// Otsu's threshold splits two clusters whatever their sizes: a
    /// minority of 5 % (a small target) as well as an even split.
    #[test]
    fn otsu_splits_a_small_cluster_from_a_large_one() {
        for dark in [5usize, 50] {
            let mut v: Vec<f64> = (0..100)
                .map(|k| {
                    let wobble = (k as f64 * 0.7).sin();
                    if k < dark {
                        60.0 + wobble
                    } else {
                        120.0 + 3.0 * wobble
                    }
                })
                .collect();
            v.sort_by(f64::total_cmp);
            let t = otsu(&v);
            assert!(t > 62.0 && t < 116.0, "{dark} %: threshold {t}");
            assert_eq!(v.iter().filter(|x| **x < t).count(), dark);
        }
    }
}
