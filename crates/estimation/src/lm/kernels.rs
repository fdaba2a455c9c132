//! The dense kernels: Givens rows, the QR of J, the normal equations and
//! their blocked six-column form, Cholesky, and the damped steps.

use nalgebra::allocator::Allocator;
use nalgebra::{DefaultAllocator, Dim, OMatrix, OVector};

use super::*;

/// Rotates the row `(row, rhs)` into the triangular system `(r, z)`.
pub(super) fn givens_push<N: Dim>(
    r: &mut OMatrix<f64, N, N>,
    z: &mut OVector<f64, N>,
    row: &mut OVector<f64, N>,
    mut rhs: f64,
    from: usize,
) where
    DefaultAllocator: Allocator<N> + Allocator<N, N>,
{
    let n = row.len();
    for k in from..n {
        let x = row[k];
        if x == 0.0 {
            continue;
        }
        let rk = r[(k, k)];
        let h = sonoservo_geometry::fast_hypot(rk, x);
        let (c, s) = (rk / h, x / h);
        r[(k, k)] = h;
        row[k] = 0.0;
        for j in k + 1..n {
            let (a, b) = (r[(k, j)], row[j]);
            r[(k, j)] = c * a + s * b;
            row[j] = -s * a + c * b;
        }
        let a = z[k];
        z[k] = c * a + s * rhs;
        rhs = -s * a + c * rhs;
    }
}

/// `Σ aᵢbᵢ` with four partial sums, which the compiler can keep in vector
/// registers (a single running sum must be added in order, one at a time).
#[inline]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// QR of `J` against `r` by Householder reflections, in place in `ws.j`:
/// `‖J·h + r‖² = ‖R·h + z‖² + const`. (Householder needs one square root
/// per column where Givens needs one per entry: 3× faster on the pose
/// problem's 18×6.)
pub(super) fn factor<N: Dim, M: Dim>(ws: &mut Workspace<N, M>)
where
    DefaultAllocator: LmDims<N, M>,
{
    let (m, n) = ws.j.shape();
    ws.qb.copy_from(&ws.r);
    let a = ws.j.as_mut_slice();
    let b = ws.qb.as_mut_slice();
    ws.rf.fill(0.0);
    for k in 0..n.min(m) {
        let (head, tail) = a.split_at_mut((k + 1) * m);
        let col = &mut head[k * m + k..(k + 1) * m];
        // The plain sum of squares, unless it under- or overflows: then
        // the scaled one (one pass and no divisions in the usual case).
        let ss = dot(col, col);
        let norm = if ss.is_finite() && ss > 1e-280 {
            ss.sqrt()
        } else {
            let scale = col.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            if scale == 0.0 {
                continue;
            }
            scale * col.iter().map(|v| (v / scale).powi(2)).sum::<f64>().sqrt()
        };
        let x0 = col[0];
        let alpha = if x0 > 0.0 { -norm } else { norm };
        col[0] -= alpha;
        // ‖v‖² = ‖x‖² − x₀² + (x₀ − α)² = 2·norm·(norm + |x₀|).
        let vnorm2 = 2.0 * norm * (norm + x0.abs());
        if vnorm2 > 0.0 && vnorm2.is_finite() {
            let two_over = 2.0 / vnorm2;
            for j in 0..n - k - 1 {
                let cj = &mut tail[j * m + k..(j + 1) * m];
                let f = two_over * dot(col, cj);
                for (c, v) in cj.iter_mut().zip(col.iter()) {
                    *c -= f * v;
                }
            }
            let bk = &mut b[k..m];
            let f = two_over * dot(col, bk);
            for (c, v) in bk.iter_mut().zip(col.iter()) {
                *c -= f * v;
            }
        }
        ws.rf[(k, k)] = alpha;
        for j in k + 1..n {
            ws.rf[(k, j)] = tail[(j - k - 1) * m + k];
        }
    }
    ws.z.fill(0.0);
    for (z, bk) in ws.z.iter_mut().zip(b.iter()) {
        *z = *bk;
    }
    // g = Jᵀr = Rᵀz, and J's column norms ‖J_c‖ = ‖R_c‖.
    for c in 0..n {
        let (mut g, mut nn) = (0.0, 0.0);
        for k in 0..=c {
            g += ws.rf[(k, c)] * ws.z[k];
            nn += ws.rf[(k, c)] * ws.rf[(k, c)];
        }
        ws.g[c] = g;
        ws.cn[c] = nn.sqrt();
    }
}

/// Solves `min ‖R·h + z‖² + μ‖D·h‖²` into `ws.h`; false if not finite.
pub(super) fn damped_step<N: Dim, M: Dim>(ws: &mut Workspace<N, M>, mu: f64) -> bool
where
    DefaultAllocator: LmDims<N, M>,
{
    ws.w.copy_from(&ws.rf);
    ws.wz.copy_from(&ws.z);
    let n = ws.h.len();
    let s = mu.sqrt();
    for i in 0..n {
        ws.row.fill(0.0);
        ws.row[i] = s * ws.d[i];
        givens_push(&mut ws.w, &mut ws.wz, &mut ws.row, 0.0, i);
    }
    for k in (0..n).rev() {
        let mut v = -ws.wz[k];
        for j in k + 1..n {
            v -= ws.w[(k, j)] * ws.h[j];
        }
        ws.h[k] = v / ws.w[(k, k)];
    }
    ws.h.iter().all(|v| v.is_finite())
}

/// `JᵀJ`, `g = Jᵀr` and the column norms from `ws.j` and `ws.r`, which
/// stay as they are (for [`LinearSolver::NormalEquations`]).
pub(super) fn normal_equations<N: Dim, M: Dim>(ws: &mut Workspace<N, M>)
where
    DefaultAllocator: LmDims<N, M>,
{
    if ws.j.ncols() == 6 {
        normal_equations_6(ws);
    } else {
        normal_equations_by_columns(ws);
    }
}

/// [`normal_equations_by_columns`] for six parameters (the pose problem),
/// with a column dotted against up to four of the columns after it and
/// `r` in one pass: it is read once for all of them, in vectors of four
/// rows, and the 27 sums need 9 loops, not 27. Every entry is summed
/// exactly as [`dot`] sums it, so the two give the same numbers, bit for
/// bit (`normal_equations_6_is_bit_identical`).
pub(super) fn normal_equations_6<N: Dim, M: Dim>(ws: &mut Workspace<N, M>)
where
    DefaultAllocator: LmDims<N, M>,
{
    let m = ws.j.nrows();
    let a = ws.j.as_slice();
    let r = &ws.r.as_slice()[..m];
    let [j0, j1, j2, j3, j4, j5]: [&[f64]; 6] = std::array::from_fn(|c| &a[c * m..(c + 1) * m]);
    let [v00, v01, v02, v03] = dots(j0, [j0, j1, j2, j3]);
    let [v04, v05, g0] = dots(j0, [j4, j5, r]);
    let [v11, v12, v13, v14] = dots(j1, [j1, j2, j3, j4]);
    let [v15, g1] = dots(j1, [j5, r]);
    let [v22, v23, v24, v25] = dots(j2, [j2, j3, j4, j5]);
    let g2 = dot(j2, r);
    let [v33, v34, v35, g3] = dots(j3, [j3, j4, j5, r]);
    let [v44, v45, g4] = dots(j4, [j4, j5, r]);
    let [v55, g5] = dots(j5, [j5, r]);
    // Symmetric, so the column-major order is the row-major one.
    let ata = [
        v00, v01, v02, v03, v04, v05, //
        v01, v11, v12, v13, v14, v15, //
        v02, v12, v22, v23, v24, v25, //
        v03, v13, v23, v33, v34, v35, //
        v04, v14, v24, v34, v44, v45, //
        v05, v15, v25, v35, v45, v55,
    ];
    ws.ata.as_mut_slice().copy_from_slice(&ata);
    ws.g.as_mut_slice()
        .copy_from_slice(&[g0, g1, g2, g3, g4, g5]);
    let cn = [v00, v11, v22, v33, v44, v55].map(f64::sqrt);
    ws.cn.as_mut_slice().copy_from_slice(&cn);
}

/// [`dot`]`(a, bs[k])` for each `k`, in one pass over `a`: the same sums
/// in the same order (the four partial sums of an entry are one vector).
#[inline(always)]
pub(super) fn dots<const K: usize>(a: &[f64], bs: [&[f64]; K]) -> [f64; K] {
    use wide::f64x4;
    let n = bs.iter().fold(a.len(), |n, b| n.min(b.len()));
    let (xs, xt) = a[..n].as_chunks::<4>();
    let nq = xs.len();
    let split = bs.map(|b| b[..n].as_chunks::<4>());
    let ys: [&[[f64; 4]]; K] = std::array::from_fn(|k| &split[k].0[..nq]);
    let mut acc = [f64x4::ZERO; K];
    for q in 0..nq {
        let x = f64x4::new(xs[q]);
        for k in 0..K {
            acc[k] += x * f64x4::new(ys[k][q]);
        }
    }
    std::array::from_fn(|k| {
        let tail: f64 = xt.iter().zip(split[k].1).map(|(x, y)| x * y).sum();
        let s = acc[k].to_array();
        (s[0] + s[1]) + (s[2] + s[3]) + tail
    })
}

/// `JᵀJ`, `g = Jᵀr` and the column norms by one [`dot`] per entry.
pub(super) fn normal_equations_by_columns<N: Dim, M: Dim>(ws: &mut Workspace<N, M>)
where
    DefaultAllocator: LmDims<N, M>,
{
    let (m, n) = ws.j.shape();
    let a = ws.j.as_slice();
    let r = ws.r.as_slice();
    for c in 0..n {
        let col = &a[c * m..(c + 1) * m];
        for c2 in c..n {
            let v = dot(col, &a[c2 * m..(c2 + 1) * m]);
            ws.ata[(c, c2)] = v;
            ws.ata[(c2, c)] = v;
        }
        ws.g[c] = dot(col, r);
        ws.cn[c] = ws.ata[(c, c)].sqrt();
    }
}

/// `R = Lᵀ` from the Cholesky factorisation `JᵀJ = L·Lᵀ` of `ws.ata` into
/// `ws.rf` (through `ws.w`); false if `JᵀJ` is not (numerically) positive
/// definite.
pub(super) fn gram_factor<N: Dim, M: Dim>(ws: &mut Workspace<N, M>) -> bool
where
    DefaultAllocator: LmDims<N, M>,
{
    ws.w.copy_from(&ws.ata);
    if !cholesky_lower(&mut ws.w) {
        return false;
    }
    let n = ws.rf.nrows();
    ws.rf.fill(0.0);
    for j in 0..n {
        for i in j..n {
            ws.rf[(j, i)] = ws.w[(i, j)];
        }
    }
    true
}

/// Cholesky in place: the lower triangle of the symmetric `w` becomes `L`,
/// `L·Lᵀ = w` (the upper triangle is left as it was); false if `w` is not
/// (numerically) positive definite.
pub(super) fn cholesky_lower<N: Dim>(w: &mut OMatrix<f64, N, N>) -> bool
where
    DefaultAllocator: Allocator<N, N>,
{
    let n = w.nrows();
    for j in 0..n {
        let mut djj = w[(j, j)];
        for k in 0..j {
            djj -= w[(j, k)] * w[(j, k)];
        }
        if !(djj > 0.0 && djj.is_finite()) {
            return false;
        }
        let ljj = djj.sqrt();
        w[(j, j)] = ljj;
        for i in j + 1..n {
            let mut v = w[(i, j)];
            for k in 0..j {
                v -= w[(i, k)] * w[(j, k)];
            }
            w[(i, j)] = v / ljj;
        }
    }
    true
}

/// Solves `(JᵀJ + μD²)·h = −g` into `ws.h` by Cholesky (in `ws.w`); false
/// if the damped matrix is not positive definite or `h` not finite.
pub(super) fn damped_step_normal<N: Dim, M: Dim>(ws: &mut Workspace<N, M>, mu: f64) -> bool
where
    DefaultAllocator: LmDims<N, M>,
{
    let n = ws.h.len();
    let w = &mut ws.w;
    w.copy_from(&ws.ata);
    for i in 0..n {
        w[(i, i)] += mu * ws.d[i] * ws.d[i];
    }
    // The lower triangle becomes L, with L·Lᵀ = JᵀJ + μD².
    if !cholesky_lower(w) {
        return false;
    }
    // L·y = −g, then Lᵀ·h = y.
    for i in 0..n {
        let mut v = -ws.g[i];
        for k in 0..i {
            v -= w[(i, k)] * ws.h[k];
        }
        ws.h[i] = v / w[(i, i)];
    }
    for i in (0..n).rev() {
        let mut v = ws.h[i];
        for k in i + 1..n {
            v -= w[(k, i)] * ws.h[k];
        }
        ws.h[i] = v / w[(i, i)];
    }
    ws.h.iter().all(|v| v.is_finite())
}
