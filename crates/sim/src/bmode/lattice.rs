//! The phantom's scatterers sampled along a row: most of a frame's
//! arithmetic. Written over fixed-width lanes of `f32`/`u32` that the
//! compiler vectorises, and compiled for the baseline CPU, AVX2 and
//! AVX-512F (`pipeline`'s dispatch); no operation is fused or reordered
//! between the builds, so a frame is the same bytes on every CPU.

use nalgebra::Vector3;
use sonoservo_geometry::Egg;

use crate::SimError;

/// Columns per chunk: a multiple of every vector width in use.
pub(super) const LANES: usize = 16;

/// Elevation samples across the slice (±1.5σ): enough to blur boundaries
/// crossed obliquely.
pub(super) const ELEVATION_SAMPLES: usize = 3;

/// Lattice coordinates stay below this (in lattice units) along a row, so
/// that `f32` places a sample to 1e-3 of a spacing and [`floor_i32`]'s
/// trick holds (it needs < 2²²).
pub(super) const MAX_ROW_EXTENT: f64 = 2_097_152.0;

/// Most inside intervals per row and elevation sample of an object that is
/// not an egg (a section crossed by a row more often is refused).
pub(super) const MAX_SPANS: usize = 4;

/// Where one row's samples of one elevation offset lie inside an object
/// that is not an egg: intervals `[lo, hi)` of the row's column index
/// (fractional), from the traced section of the offset plane.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Spans {
    pub n: usize,
    pub s: [(f32, f32); MAX_SPANS],
}

/// The phantom: seeded amplitudes on the lattice and the egg's
/// echogenicity, in `f32`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Phantom {
    seed: u32,
    /// The region is the rows' [`Spans`], not the egg's equation.
    spans: bool,
    /// Scattering amplitude inside the egg, relative to outside.
    inside: f32,
    /// Lattice spacing, m.
    h: f32,
    weights: [f32; ELEVATION_SAMPLES],
    /// The egg: `1/a²`, `1/b²`, `1/c²`, and the factor `f0 + f1·x` of eq. 5.
    inv2: [f32; 3],
    f0: f32,
    f1: f32,
}

impl Phantom {
    pub(super) fn new(egg: &Egg, seed: u64, inside: f64, h: f64, weights: [f64; 3]) -> Self {
        let e = egg.half_extents();
        let (ia, ib, ic) = (1.0 / (e.x * e.x), 1.0 / (e.y * e.y), 1.0 / (e.z * e.z));
        let d = egg.d();
        Self {
            spans: false,
            inv2: [ia as f32, ib as f32, ic as f32],
            f0: (1.0 + d * d * ia) as f32,
            f1: (2.0 * d * ia) as f32,
            ..Self::with_spans(seed, inside, h, weights)
        }
    }

    /// The phantom of an object given by the rows' [`Spans`] (the same
    /// lattice and amplitudes as for an egg).
    pub(super) fn with_spans(seed: u64, inside: f64, h: f64, weights: [f64; 3]) -> Self {
        Self {
            // Both halves of the seed count.
            seed: mix((seed ^ (seed >> 32)) as u32),
            spans: true,
            inside: inside as f32,
            h: h as f32,
            weights: weights.map(|w| w as f32),
            // Unused: the spans say what is inside.
            inv2: [0.0; 3],
            f0: 0.0,
            f1: 0.0,
        }
    }
}

/// One elevation sample's path through the lattice along a row: column
/// `c` is at lattice coordinates `origin + start + dir[c]·t`, where the
/// lattice coordinate of an object point `p` is `p/h + ½` (the node is
/// its floor, so a sample takes the nearest scatterer).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Path {
    origin: [i32; 3],
    start: [f32; 3],
    t: f32,
    /// The egg's bounding box, in the path's coordinates.
    lo: [f32; 3],
    hi: [f32; 3],
    /// The object point of the path's coordinates 0, m.
    p0: [f32; 3],
    /// Where the path is inside an object that is not an egg.
    pub spans: Spans,
}

impl Path {
    /// The path from the lattice coordinates `s` (of column 0 when `t`
    /// multiplies the directions), for the egg whose half extents are
    /// `half` (m); an error when `s` is beyond the lattice's `i32` range.
    pub(super) fn new(
        s: Vector3<f64>,
        t: f64,
        half: Vector3<f64>,
        h: f64,
    ) -> Result<Self, SimError> {
        if !(s.iter().all(|v| v.abs() < 1e9)) {
            return Err(SimError::Invalid(
                "B-mode: the plane is too far from the object for the scatterer lattice".into(),
            ));
        }
        let origin = s.map(f64::floor);
        let mut p = Self {
            t: t as f32,
            ..Self::default()
        };
        for k in 0..3 {
            p.origin[k] = origin[k] as i32;
            p.start[k] = (s[k] - origin[k]) as f32;
            // |p| < half ⇔ q ∈ (−half/h + ½ − origin, half/h + ½ − origin).
            p.lo[k] = (-half[k] / h + 0.5 - origin[k]) as f32;
            p.hi[k] = (half[k] / h + 0.5 - origin[k]) as f32;
            p.p0[k] = ((origin[k] - 0.5) * h) as f32;
        }
        Ok(p)
    }
}

/// The per-column directions of a row's samples, lattice units, padded to
/// whole chunks.
#[derive(Debug, Clone, Default)]
pub(super) struct Dirs {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
}

impl Dirs {
    pub(super) fn zeros(n: usize) -> Self {
        Self {
            x: vec![0.0; n],
            y: vec![0.0; n],
            z: vec![0.0; n],
        }
    }

    pub(super) fn set(&mut self, c: usize, d: Vector3<f64>) {
        self.x[c] = d.x as f32;
        self.y[c] = d.y as f32;
        self.z[c] = d.z as f32;
    }
}

/// `floor(v)` for `|v| < 2²²`, in operations that vectorise without
/// SSE4.1: adding 1.5·2²³ leaves `round(v)` in the sum's low bits, then
/// one correction.
#[inline(always)]
pub(super) fn floor_i32(v: f32) -> i32 {
    const MAGIC: f32 = 12_582_912.0;
    let t = v + MAGIC;
    let r = (t.to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
    r - i32::from(t - MAGIC > v)
}

/// A 32-bit avalanche (Wellons' `lowbias32`): every input bit moves every
/// output bit, so neighbouring nodes get independent amplitudes.
#[inline(always)]
pub(super) fn mix(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// Scatters the columns `from..to` of one row (rounded out to whole
/// chunks; the caller's buffers have the room) into `re`, `im`: the
/// weighted sum of each sample's node amplitude (uniform in [−1, 1]² from
/// the node's hash) times the region's echogenicity, turned by the
/// two-way phase `(cos, sin)` of the depth.
#[inline(always)]
pub(super) fn scatter_row(
    ph: &Phantom,
    paths: &[Path; ELEVATION_SAMPLES],
    dirs: &Dirs,
    (from, to): (usize, usize),
    (pc, ps): (f32, f32),
    re: &mut [f32],
    im: &mut [f32],
) {
    const SCALE: f32 = 2.0 / 65535.0;
    let mut c = from;
    while c < to {
        let (dx, dy, dz) = (
            &dirs.x[c..c + LANES],
            &dirs.y[c..c + LANES],
            &dirs.z[c..c + LANES],
        );
        let (mut ar, mut ai) = ([0f32; LANES], [0f32; LANES]);
        for (p, &w) in paths.iter().zip(&ph.weights) {
            let (mut qx, mut qy, mut qz) = ([0f32; LANES], [0f32; LANES], [0f32; LANES]);
            for i in 0..LANES {
                qx[i] = p.start[0] + dx[i] * p.t;
                qy[i] = p.start[1] + dy[i] * p.t;
                qz[i] = p.start[2] + dz[i] * p.t;
            }
            let mut hsh = [0u32; LANES];
            let mut in_box = [0u32; LANES];
            for i in 0..LANES {
                let ix = floor_i32(qx[i]).wrapping_add(p.origin[0]) as u32;
                let iy = floor_i32(qy[i]).wrapping_add(p.origin[1]) as u32;
                let iz = floor_i32(qz[i]).wrapping_add(p.origin[2]) as u32;
                hsh[i] = mix(ix.wrapping_mul(0x9E37_79B1)
                    ^ iy.wrapping_mul(0x85EB_CA77)
                    ^ iz.wrapping_mul(0xC2B2_AE3D)
                    ^ ph.seed);
                in_box[i] = u32::from(
                    (qx[i] > p.lo[0])
                        & (qx[i] < p.hi[0])
                        & (qy[i] > p.lo[1])
                        & (qy[i] < p.hi[1])
                        & (qz[i] > p.lo[2])
                        & (qz[i] < p.hi[2]),
                );
            }
            let mut echo = [w; LANES];
            if ph.spans {
                let wi = w * ph.inside;
                for (i, e) in echo.iter_mut().enumerate() {
                    let col = (c + i) as f32;
                    let inside = p.spans.s[..p.spans.n]
                        .iter()
                        .fold(false, |a, &(lo, hi)| a | ((col >= lo) & (col < hi)));
                    if inside {
                        *e = wi;
                    }
                }
            } else if in_box.iter().fold(0, |a, b| a | b) != 0 {
                // The egg's test only where a sample is in its box: most
                // chunks are far outside.
                let wi = w * ph.inside;
                for i in 0..LANES {
                    let x = p.p0[0] + qx[i] * ph.h;
                    let y = p.p0[1] + qy[i] * ph.h;
                    let z = p.p0[2] + qz[i] * ph.h;
                    let q = y * y * ph.inv2[1] + z * z * ph.inv2[2];
                    let f = x * x * ph.inv2[0] + q * (ph.f0 + ph.f1 * x);
                    if (in_box[i] != 0) & (f < 1.0) {
                        echo[i] = wi;
                    }
                }
            }
            for i in 0..LANES {
                let u = (hsh[i] & 0xffff) as f32 * SCALE - 1.0;
                let v = (hsh[i] >> 16) as f32 * SCALE - 1.0;
                ar[i] += echo[i] * u;
                ai[i] += echo[i] * v;
            }
        }
        let (re, im) = (&mut re[c..c + LANES], &mut im[c..c + LANES]);
        for i in 0..LANES {
            re[i] = ar[i] * pc - ai[i] * ps;
            im[i] = ar[i] * ps + ai[i] * pc;
        }
        c += LANES;
    }
}
