//! The phantom as scatterers at points: one per cell of a cubic grid fixed
//! in the object frame, at a seeded random place in its cell. A frame
//! gathers every scatterer of the slab about the plane, weights it by the
//! elevation profile at its own distance from the plane, turns it by the
//! two-way phase of its own depth and splats it bilinearly onto the
//! image's sample grid (rows × columns, or depth samples × beams), where
//! the point-spread function's passes follow as for the lattice.
//!
//! Why: a scatterer keeps its weight as the plane moves off it, so the
//! speckle stays correlated over the slice's thickness, as a scanner's
//! does (`docs/bmode.md`, "Scatterers at points"); the lattice's
//! nearest-node samples decorrelate within one spacing.

use nalgebra::{Point3, Vector3};
use sonoservo_geometry::PlaneMap;

use super::Region;
use crate::SimError;

/// How far from the plane the slab reaches, in elevation σ: beyond 2.5σ a
/// scatterer's power weight `exp(−z²/σ²)` is below 0.2 %.
pub(super) const REACH_SIGMAS: f64 = 2.5;

/// Entries of the phase table (a turn): the phase is taken down to a
/// step of 0.35°.
const PHASES: usize = 1024;

/// Entries of the elevation weight's table.
const WEIGHTS: usize = 1024;

/// The splat's parts (fixed, so that the sum's order and with it the
/// frame do not depend on the cores).
pub(super) const PARTS: usize = 4;

/// Most cells one frame may visit (a guard against a spacing far too
/// fine for the field of view).
const MAX_CELLS: f64 = 2e8;

/// The sample grid a frame's scatterers are splatted on.
#[derive(Debug, Clone, Copy)]
pub(super) enum Grid {
    /// Rows along image y from `y0` by `dy`, columns along x from `x0`
    /// by `dx` (m).
    Linear { x0: f64, dx: f64, y0: f64, dy: f64 },
    /// A convex array's depth samples and beams.
    Convex(Fan),
}

/// Depth samples from the face (radius `radius` about `(0, radius)`) by
/// `d_rho`, beams from angle `theta0` by `d_theta` (rad).
#[derive(Debug, Clone, Copy)]
pub(super) struct Fan {
    pub radius: f64,
    pub d_rho: f64,
    pub theta0: f64,
    pub d_theta: f64,
}

/// The splat's tables, made once per synthesiser: the two-way phase's
/// `(cos, sin)` over a turn in [`PHASES`] steps, the elevation weight
/// `exp(−z²/2σ²)` by z² in [`WEIGHTS`] steps to the slab's reach (0.3 % at
/// most off), and the convex array's beam angles.
#[derive(Debug, Clone)]
pub(super) struct Tables {
    phases: [(f32, f32); PHASES],
    weights: [f32; WEIGHTS],
    /// Weight entries per m² of z².
    per_z2: f64,
    /// [`profile_power`] of the σ.
    power: f64,
    asin: Asin,
}

impl Tables {
    /// The tables for elevation σ `sigma` (m).
    pub(super) fn new(sigma: f64) -> Self {
        let reach = REACH_SIGMAS * sigma;
        let per_z2 = WEIGHTS as f64 / (reach * reach);
        Self {
            phases: std::array::from_fn(|i| {
                let (s, c) = (std::f64::consts::TAU * i as f64 / PHASES as f64).sin_cos();
                (c as f32, s as f32)
            }),
            weights: std::array::from_fn(|i| {
                let z2 = (i as f64 + 0.5) / per_z2;
                (-0.5 * z2 / (sigma * sigma)).exp() as f32
            }),
            per_z2,
            power: profile_power(sigma),
            asin: Asin::new(),
        }
    }
}

/// What the splat needs besides the plane.
#[derive(Debug, Clone, Copy)]
pub(super) struct Cloud<'a> {
    /// [`Tables::new`] of `sigma`.
    pub tables: &'a Tables,
    /// Cell edge, m.
    pub spacing: f64,
    pub seed: u64,
    /// Elevation σ, m.
    pub sigma: f64,
    /// Two-way wavenumber `4πf/c`, rad/m.
    pub two_k: f64,
    /// Scattering amplitude inside the object relative to outside.
    pub inside: f64,
    pub grid: Grid,
    /// Sample rows and columns of the grid (columns with the margins).
    pub rows: usize,
    pub cols: usize,
}

/// `∫ exp(−z²/σ²) dz` over the slab, m: the elevation profile's power.
pub(super) fn profile_power(sigma: f64) -> f64 {
    // Midpoint rule at σ/64: exact to far below f32 for a Gaussian.
    let n = (2.0 * REACH_SIGMAS * 64.0) as usize;
    let dz = 2.0 * REACH_SIGMAS / n as f64;
    (0..n)
        .map(|i| {
            let z = -REACH_SIGMAS + (i as f64 + 0.5) * dz;
            (-z * z).exp()
        })
        .sum::<f64>()
        * dz
        * sigma
}

/// The mean energy of kernel `k` splatted bilinearly from a uniformly
/// random fraction of a sample: `E_f Σ_t ((1 − f)·k_t + f·k_{t−1})²`.
pub(super) fn splat_energy(k: &[f32]) -> f64 {
    let n = 64;
    (0..n)
        .map(|m| {
            let f = (m as f64 + 0.5) / n as f64;
            (0..=k.len())
                .map(|t| {
                    let a = k.get(t).map_or(0.0, |v| *v as f64);
                    let b = t.checked_sub(1).map_or(0.0, |t| k[t] as f64);
                    ((1.0 - f) * a + f * b).powi(2)
                })
                .sum::<f64>()
        })
        .sum::<f64>()
        / n as f64
}

/// SplitMix64's finaliser: every bit of a cell's key moves every bit of
/// its scatterer's place and amplitude.
#[inline(always)]
fn mix64(mut x: u64) -> u64 {
    x ^= x >> 30;
    x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x ^= x >> 27;
    x = x.wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// `asin(s)` for |s| ≤ [`ASIN_REACH`] in [`ASINS`] steps, linearly
/// interpolated (to 1e-7 rad), for a convex array's beam angles: libm's
/// `atan2` took most of a frame's time.
#[derive(Debug, Clone, Copy)]
struct Asin([f32; ASINS + 1]);

/// The table's reach in sin θ: beyond (|θ| > 48.6°) the splat calls
/// `atan2`.
const ASIN_REACH: f64 = 0.75;

/// Steps of the asin table.
const ASINS: usize = 4096;

impl Asin {
    fn new() -> Self {
        Self(std::array::from_fn(|i| {
            (ASIN_REACH * (2.0 * i as f64 / ASINS as f64 - 1.0)).asin() as f32
        }))
    }

    /// The angle of `(x, y)` from the y axis, `r = hypot(x, y)`, `y > 0`.
    #[inline(always)]
    fn angle(&self, x: f64, y: f64, r: f64) -> f64 {
        let s = x / r;
        if s.abs() >= ASIN_REACH {
            return x.atan2(y);
        }
        let f = (s / ASIN_REACH + 1.0) * 0.5 * ASINS as f64;
        let i = (f as usize).min(ASINS - 1);
        let t = f - i as f64;
        f64::from(self.0[i]) * (1.0 - t) + f64::from(self.0[i + 1]) * t
    }
}

/// Splats the slab's scatterers of the plane `map` into the grid's rows
/// (`stride` apart). `parts` holds [`PARTS`] pairs of `(re, im)` buffers:
/// each takes the cells of one range of the first lattice axis, on its
/// own core when `parallel`, and the sum of the parts, always in the same
/// order, ends in the first pair, so a frame is the same on one core or
/// many. Each scatterer's complex amplitude is uniform in [−1, 1]²,
/// scaled so that a sample's expected power is 2/3 before the splat, as
/// one lattice node's: the grid's samples need not be equal in area (a
/// convex array's widen with depth).
pub(super) fn splat(
    cloud: &Cloud<'_>,
    region: &Region<'_>,
    map: &PlaneMap,
    stride: usize,
    parts: &mut [(Vec<f32>, Vec<f32>)],
    parallel: bool,
) -> Result<(), SimError> {
    let slab = Slab::new(cloud, region, map, stride)?;
    let (i0, i1) = slab.i_range;
    let per = ((i1 - i0 + 1) as u64)
        .div_ceil(parts.len().max(1) as u64)
        .max(1) as i64;
    let job = |(p, (re, im)): (usize, &mut (Vec<f32>, Vec<f32>))| {
        re.fill(0.0);
        im.fill(0.0);
        let lo = i0 + p as i64 * per;
        slab.part(lo, (lo + per - 1).min(i1), re, im);
    };
    if parallel {
        use rayon::prelude::*;
        parts.par_iter_mut().enumerate().for_each(job);
    } else {
        parts.iter_mut().enumerate().for_each(job);
    }
    if let Some(((re, im), rest)) = parts.split_first_mut() {
        for (r2, i2) in rest.iter() {
            for (a, b) in re.iter_mut().zip(r2) {
                *a += b;
            }
            for (a, b) in im.iter_mut().zip(i2) {
                *a += b;
            }
        }
    }
    Ok(())
}

/// The splat's set-up for one frame.
struct Slab<'a> {
    cloud: &'a Cloud<'a>,
    region: &'a Region<'a>,
    map: &'a PlaneMap,
    stride: usize,
    n: Vector3<f64>,
    reach: f64,
    /// The grid's bounding box in the plane, m.
    xs: (f64, f64),
    ys: (f64, f64),
    /// The lattice axis nearest the normal, and the other two.
    axes: [usize; 3],
    i_range: (i64, i64),
    j_range: (i64, i64),
    /// How far a column's points lie, in the plane, from where its axis
    /// meets the plane.
    spread: f64,
    turns: f64,
    linear_scale: f64,
    bounds: (Vector3<f64>, Vector3<f64>),
}

impl<'a> Slab<'a> {
    fn new(
        cloud: &'a Cloud<'a>,
        region: &'a Region<'a>,
        map: &'a PlaneMap,
        stride: usize,
    ) -> Result<Self, SimError> {
        let n = map.normal();
        let g = cloud.spacing;
        let reach = REACH_SIGMAS * cloud.sigma;
        let (rows, cols) = (cloud.rows as f64, cloud.cols as f64);
        let (xs, ys) = match cloud.grid {
            Grid::Linear { x0, dx, y0, dy } => {
                let (x1, y1) = (x0 + dx * (cols - 1.0), y0 + dy * (rows - 1.0));
                ((x0.min(x1), x0.max(x1)), (y0.min(y1), y0.max(y1)))
            }
            Grid::Convex(Fan {
                radius,
                d_rho,
                theta0,
                d_theta,
            }) => {
                let outer = radius + d_rho * (rows - 1.0);
                let t1 = theta0 + d_theta * (cols - 1.0);
                let mut x = (0f64, 0f64);
                let mut y = (f64::INFINITY, f64::NEG_INFINITY);
                for (rho, t) in [(radius, theta0), (radius, t1), (outer, theta0), (outer, t1)] {
                    let (px, py) = (rho * t.sin(), radius - rho * t.cos());
                    x = (x.0.min(px), x.1.max(px));
                    y = (y.0.min(py), y.1.max(py));
                }
                if theta0 < 0.0 && t1 > 0.0 {
                    y.0 = y.0.min(radius - outer);
                }
                (x, y)
            }
        };
        // Cells along the axis nearest the normal are counted per column
        // of the other two: the slab crosses each such column in a short
        // run.
        let k = (0..3)
            .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
            .unwrap_or(2);
        let axes = [(k + 1) % 3, (k + 2) % 3, k];
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for x in [xs.0, xs.1] {
            for y in [ys.0, ys.1] {
                for z in [-reach, reach] {
                    let p = map.q + map.u * x + map.w * y + n * z;
                    lo = lo.inf(&p);
                    hi = hi.sup(&p);
                }
            }
        }
        let cell = |v: f64| (v / g).floor();
        let [ia, ja, _] = axes;
        let (i0, i1) = (cell(lo[ia]), cell(hi[ia]));
        let (j0, j1) = (cell(lo[ja]), cell(hi[ja]));
        let per_column = 2.0 * reach / (g * n[k].abs()) + 3.0;
        let visits = (i1 - i0 + 1.0) * (j1 - j0 + 1.0) * per_column;
        let bound = [i0, i1, j0, j1, cell(lo[k]), cell(hi[k])];
        if !(visits < MAX_CELLS && bound.iter().all(|v| v.abs() < 1e15)) {
            return Err(SimError::Invalid(format!(
                "B-mode: the scatterer spacing {g} m is too fine for the field of view \
                 (over {MAX_CELLS:e} cells a frame) or the plane is too far from the object"
            )));
        }
        let linear_scale = match cloud.grid {
            Grid::Linear { dx, dy, .. } => Self::scale_of(cloud, (dx * dy).abs()),
            Grid::Convex(_) => 0.0,
        };
        Ok(Self {
            cloud,
            region,
            map,
            stride,
            n,
            reach,
            xs,
            ys,
            axes,
            i_range: (i0 as i64, i1 as i64),
            j_range: (j0 as i64, j1 as i64),
            spread: reach * (1.0 - n[k] * n[k]).sqrt() / n[k].abs() + 2.0 * g,
            turns: cloud.two_k / std::f64::consts::TAU * PHASES as f64,
            linear_scale,
            bounds: region.bounds(),
        })
    }

    /// A sample's expected power is 2/3 when a scatterer's amplitude is
    /// scaled by `√(g³ / (area · ∫w²))`, `area` the sample's in the plane.
    fn scale_of(cloud: &Cloud<'_>, area: f64) -> f64 {
        let g = cloud.spacing;
        (g * g * g / (area * cloud.tables.power)).sqrt()
    }

    /// How far the plane's point `(x, y)` lies outside a convex array's
    /// sector, m (a lower bound: 0 inside it, and for the linear array).
    fn off_sector(&self, x: f64, y: f64) -> f64 {
        let Grid::Convex(f) = self.cloud.grid else {
            return 0.0;
        };
        let (radius, theta0, d_rho, d_theta) = (f.radius, f.theta0, f.d_rho, f.d_theta);
        let (ox, oy) = (x, radius - y);
        let rho = ox.hypot(oy);
        let outer = radius + d_rho * (self.cloud.rows as f64 - 1.0);
        let t = ox.atan2(oy);
        let t1 = theta0 + d_theta * (self.cloud.cols as f64 - 1.0);
        // Beyond an edge beam by less than a right angle, the distance to
        // its line; the annulus's radial distance.
        let beyond = (theta0 - t).max(t - t1);
        let lateral = if beyond <= 0.0 {
            0.0
        } else if beyond < std::f64::consts::FRAC_PI_2 {
            rho * beyond.sin()
        } else {
            rho
        };
        lateral.max(radius - rho).max(rho - outer)
    }

    /// Splats the cells whose first index is in `i_lo..=i_hi`.
    fn part(&self, i_lo: i64, i_hi: i64, re: &mut [f32], im: &mut [f32]) {
        let (c, map, n, g) = (self.cloud, self.map, self.n, self.cloud.spacing);
        let [ia, ja, ka] = self.axes;
        let (rows, cols) = (c.rows as f64, c.cols as f64);
        let q = map.q;
        let nq = n.dot(&q);
        let (xs, ys, spread) = (self.xs, self.ys, self.spread);
        let mut axis = Vector3::zeros();
        axis[ka] = 1.0;
        // The convex array's per-scatterer scale is this over √ρ.
        let convex_scale = match c.grid {
            Grid::Convex(f) => Self::scale_of(c, f.d_theta * f.d_rho),
            Grid::Linear { .. } => 0.0,
        };
        const UNIT: f64 = 1.0 / (1u64 << 21) as f64;
        for i in i_lo..=i_hi {
            for j in self.j_range.0..=self.j_range.1 {
                // Where the column's axis (through its cells' centres)
                // meets the plane: a column whose points all miss the
                // grid's box is skipped.
                let mut centre = Vector3::zeros();
                centre[ia] = (i as f64 + 0.5) * g;
                centre[ja] = (j as f64 + 0.5) * g;
                let d = centre + axis * ((nq - n.dot(&centre)) / n[ka]) - q;
                let (cx, cy) = (map.u.dot(&d), map.w.dot(&d));
                if cx < xs.0 - spread
                    || cx > xs.1 + spread
                    || cy < ys.0 - spread
                    || cy > ys.1 + spread
                    || self.off_sector(cx, cy) > spread
                {
                    continue;
                }
                // n·p = z + n·q over the slab: the column's run from the
                // other two coordinates' ranges in their cells.
                let (ci, cj) = (i as f64 * g, j as f64 * g);
                let (ri, rj) = (
                    (n[ia] * ci, n[ia] * (ci + g)),
                    (n[ja] * cj, n[ja] * (cj + g)),
                );
                let rmin = ri.0.min(ri.1) + rj.0.min(rj.1);
                let rmax = ri.0.max(ri.1) + rj.0.max(rj.1);
                let a = (nq - self.reach - rmax) / n[ka];
                let b = (nq + self.reach - rmin) / n[ka];
                let (k0, k1) = ((a.min(b) / g).floor() as i64, (a.max(b) / g).floor() as i64);
                for k in k0..=k1 {
                    let mut idx = [0i64; 3];
                    (idx[ia], idx[ja], idx[ka]) = (i, j, k);
                    let key = (idx[0] as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                        ^ (idx[1] as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
                        ^ (idx[2] as u64).wrapping_mul(0x1656_67B1_9E37_79F9)
                        ^ c.seed;
                    let h = mix64(key);
                    let frac = |s: u32| ((h >> s) & 0x1f_ffff) as f64 * UNIT;
                    let p = Vector3::new(
                        (idx[0] as f64 + frac(0)) * g,
                        (idx[1] as f64 + frac(21)) * g,
                        (idx[2] as f64 + frac(42)) * g,
                    );
                    let d = p - q;
                    let z = n.dot(&d);
                    if z.abs() > self.reach {
                        continue;
                    }
                    let (x, y) = (map.u.dot(&d), map.w.dot(&d));
                    let (fr, fc, depth, scale) = match c.grid {
                        Grid::Linear { x0, dx, y0, dy } => (
                            (y - y0) * (1.0 / dy),
                            (x - x0) * (1.0 / dx),
                            y,
                            self.linear_scale,
                        ),
                        Grid::Convex(f) => {
                            let (ox, oy) = (x, f.radius - y);
                            if oy <= 0.0 {
                                continue;
                            }
                            let rho = (ox * ox + oy * oy).sqrt();
                            let t = c.tables.asin.angle(ox, oy, rho);
                            (
                                (rho - f.radius) * (1.0 / f.d_rho),
                                (t - f.theta0) * (1.0 / f.d_theta),
                                rho - f.radius,
                                convex_scale / rho.sqrt(),
                            )
                        }
                    };
                    if !(fr >= 0.0 && fc >= 0.0 && fr < rows - 1.0 && fc < cols - 1.0) {
                        continue;
                    }
                    let amp = mix64(h ^ 0xD6E8_FEB8_6659_FD93);
                    let u = (amp & 0xffff_ffff) as f64 * (2.0 / u32::MAX as f64) - 1.0;
                    let v = (amp >> 32) as f64 * (2.0 / u32::MAX as f64) - 1.0;
                    let (lo, hi) = &self.bounds;
                    let in_box = (0..3).all(|a| p[a] > lo[a] && p[a] < hi[a]);
                    let inside = in_box && self.region.contains(&Point3::from(p));
                    let at = ((z * z * c.tables.per_z2) as usize).min(WEIGHTS - 1);
                    let w = f64::from(c.tables.weights[at])
                        * scale
                        * if inside { c.inside } else { 1.0 };
                    // Two's complement: the mask is the remainder mod
                    // PHASES for negative depths too.
                    let t = depth * self.turns;
                    let ph = ((t as i64 - i64::from(t < 0.0)) & (PHASES as i64 - 1)) as usize;
                    let (pc, ps) = c.tables.phases[ph];
                    let (ar, ai) = ((u * w) as f32, (v * w) as f32);
                    let (sr, si) = (ar * pc - ai * ps, ar * ps + ai * pc);
                    let (r0, c0) = (fr as usize, fc as usize);
                    let (wr, wc) = ((fr - r0 as f64) as f32, (fc - c0 as f64) as f32);
                    for (dr, kr) in [(0, 1.0 - wr), (1, wr)] {
                        let row = (r0 + dr) * self.stride + c0;
                        for (dc, kc) in [(0, 1.0 - wc), (1, wc)] {
                            re[row + dc] += kr * kc * sr;
                            im[row + dc] += kr * kc * si;
                        }
                    }
                }
            }
        }
    }
}
