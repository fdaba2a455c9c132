//! Levenberg–Marquardt with Nielsen's damping update (H. B. Nielsen,
//! *Damping parameter in Marquardt's method*, IMM-REP-1999-05).
//!
//! Each step solves `min ‖J·h + r‖² + μ‖D·h‖²`, by default by QR (Givens
//! rotations of `[R; √μ·D]`, with `J = Q·R`), so that ill-conditioned
//! problems keep their digits; [`LinearSolver::NormalEquations`] trades
//! that for speed on well-conditioned ones. Sizes are nalgebra
//! dimensions: `Const<K>` for fixed sizes (everything on the stack, no heap
//! allocation with a [`Workspace`]), `Dyn` for sizes known at run time.

use nalgebra::allocator::Allocator;
use nalgebra::{DefaultAllocator, Dim, OMatrix, OVector};
use serde::{Deserialize, Serialize};

use crate::EstimationError;

/// The residuals or Jacobian cannot be evaluated at this point (e.g. the
/// model is undefined there). The solver rejects such a trial step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Undefined;

/// The allocations the solver needs for parameters `N` and residuals `M`.
pub trait LmDims<N: Dim, M: Dim>:
    Allocator<N> + Allocator<M> + Allocator<M, N> + Allocator<N, N>
{
}
impl<N: Dim, M: Dim, T> LmDims<N, M> for T where
    T: Allocator<N> + Allocator<M> + Allocator<M, N> + Allocator<N, N>
{
}

/// A nonlinear least-squares problem `min ½‖r(x)‖²`.
///
/// ```
/// use nalgebra::{Const, OMatrix, OVector, Vector2};
/// use sonoservo_estimation::{LeastSquaresProblem, LmOptions, Undefined, minimize};
/// /// Rosenbrock: r = (10(x₂ − x₁²), 1 − x₁).
/// struct Rosenbrock;
/// impl LeastSquaresProblem for Rosenbrock {
///     type N = Const<2>;
///     type M = Const<2>;
///     fn dims(&self) -> (Const<2>, Const<2>) { (Const, Const) }
///     fn residuals(&mut self, x: &Vector2<f64>, r: &mut Vector2<f64>) -> Result<(), Undefined> {
///         *r = Vector2::new(10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]);
///         Ok(())
///     }
///     fn jacobian(&mut self, x: &Vector2<f64>, j: &mut OMatrix<f64, Const<2>, Const<2>>) -> Result<(), Undefined> {
///         *j = nalgebra::Matrix2::new(-20.0 * x[0], 10.0, -1.0, 0.0);
///         Ok(())
///     }
/// }
/// let report = minimize(&mut Rosenbrock, Vector2::new(-1.2, 1.0), &LmOptions::default())?;
/// assert!((report.x - Vector2::new(1.0, 1.0)).norm() < 1e-10);
/// # Ok::<(), sonoservo_estimation::EstimationError>(())
/// ```
pub trait LeastSquaresProblem {
    /// Number of parameters.
    type N: Dim;
    /// Number of residuals.
    type M: Dim;
    /// The dimensions (`Const` sizes ignore the value; `Dyn` carry it).
    fn dims(&self) -> (Self::N, Self::M);
    /// Writes `r(x)`.
    fn residuals(
        &mut self,
        x: &OVector<f64, Self::N>,
        r: &mut OVector<f64, Self::M>,
    ) -> Result<(), Undefined>
    where
        DefaultAllocator: Allocator<Self::N> + Allocator<Self::M>;
    /// Writes the Jacobian `∂r/∂x` (M×N).
    fn jacobian(
        &mut self,
        x: &OVector<f64, Self::N>,
        j: &mut OMatrix<f64, Self::M, Self::N>,
    ) -> Result<(), Undefined>
    where
        DefaultAllocator: Allocator<Self::N> + Allocator<Self::M, Self::N>;
}

/// How the damping term penalises the step.
///
/// Measured on the NIST StRD sets (`docs/estimation.md`): `Marquardt`
/// reaches the certified values from all 38 starts, `Identity` from 37 (it
/// settles in MGH17's local minimum from start 1) and usually needs more
/// iterations; the default is therefore `Marquardt`. The pose estimator
/// uses `Identity`, the paper's choice, which needs fewer iterations there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Damping {
    /// `μ·‖h‖²` with `μ₀ = τ·max diag(JᵀJ)`: Nielsen's and the paper's form.
    Identity,
    /// `μ·‖D·h‖²`, `D = diag` of the running maximum of `J`'s column norms
    /// (Marquardt's scaling as in MINPACK), `μ₀ = τ`: invariant to the
    /// parameters' units, better on badly scaled problems.
    #[default]
    Marquardt,
}

/// How the damping `μ` changes from step to step.
///
/// Measured on the MGH problems against the `levenberg-marquardt` crate (a
/// port of MINPACK; `docs/estimation.md`): on Powell's badly scaled
/// function Nielsen's rule needs 74 evaluations, the trust region 18 and
/// MINPACK 19. Elsewhere the counts are close, and Nielsen's rule, one
/// solve per step, is usually the faster.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DampingUpdate {
    /// Nielsen's rule (the paper's): `μ ← μ·max(1/3, 1 − (2ρ − 1)³)` after
    /// an accepted step, `μ ← μ·ν`, `ν ← 2ν` after a rejected one, from
    /// `μ₀ = τ·max diag(JᵀJ)/D²`.
    #[default]
    Nielsen,
    /// Moré's trust region (MINPACK's `lmder` and `lmpar`, without column
    /// pivoting): each step solves `‖D·h‖ ≈ Δ` for `μ` to 10 % (or takes
    /// the Gauss–Newton step inside the region), and the radius `Δ`, from
    /// `100·‖D·x₀‖`, halves or grows with the ratio of actual to predicted
    /// reduction. A step is accepted at `ρ ≥ 10⁻⁴`. More linear solves per
    /// step, fewer steps on curved valleys.
    TrustRegion,
}

/// How each iteration's damped linear least-squares step is solved.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearSolver {
    /// A Householder QR of `J` after each accepted step, and Givens
    /// rotations of the damping rows into `R` for each trial (MINPACK's
    /// way): accurate to `cond(J)`, for ill-conditioned problems such as
    /// NIST's.
    #[default]
    Qr,
    /// Cholesky of the normal equations `JᵀJ + μD²`: about a third of the
    /// QR's cost for few parameters and many residuals (the pose problems:
    /// 6 parameters, 18–500 residuals), but accurate to `cond(J)²` only,
    /// so for well-conditioned problems (the pose estimators check
    /// `cond(JᵀJ)` against [`crate::EstimatorOptions::max_condition`]). A
    /// damped matrix that is not positive definite in floating point is
    /// treated as a rejected step: more damping.
    NormalEquations,
}

/// Options of the solver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LmOptions {
    /// τ of the initial damping. Default 1e-3.
    pub tau: f64,
    /// Most iterations (accepted or rejected trial steps). Default 200.
    pub max_iterations: usize,
    /// Stop when every column of `J` is nearly orthogonal to `r`:
    /// `max_j |J_jᵀr| / (‖J_j‖·‖r‖) ≤ gradient_tolerance`. Default 1e-12.
    pub gradient_tolerance: f64,
    /// Stop when every `|h_i| ≤ step_tolerance·(|x_i| + step_tolerance)`. Default 1e-12.
    pub step_tolerance: f64,
    /// Stop when an accepted step's actual and predicted relative reductions
    /// of the cost are both ≤ `cost_tolerance`. Default 1e-14.
    pub cost_tolerance: f64,
    /// Stop when the cost `½‖r‖²` is ≤ this. Default 0 (exact zero only).
    pub absolute_cost: f64,
    /// The damping term's form.
    pub damping: Damping,
    /// How the damped steps are solved. Default [`LinearSolver::Qr`].
    pub solver: LinearSolver,
    /// How the damping changes. Default [`DampingUpdate::Nielsen`]; `tau`
    /// is unused by [`DampingUpdate::TrustRegion`].
    pub update: DampingUpdate,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            tau: 1e-3,
            max_iterations: 200,
            gradient_tolerance: 1e-12,
            step_tolerance: 1e-12,
            cost_tolerance: 1e-14,
            absolute_cost: 0.0,
            damping: Damping::Marquardt,
            solver: LinearSolver::Qr,
            update: DampingUpdate::Nielsen,
        }
    }
}

impl LmOptions {
    /// Checks that every option is in range.
    pub fn validate(&self) -> Result<(), EstimationError> {
        let check = |name: &'static str, v: f64, ok: bool| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err(EstimationError::InvalidOption {
                    name,
                    value: v,
                    reason: "must be finite and in range",
                })
            }
        };
        check("tau", self.tau, self.tau > 0.0)?;
        check(
            "gradient_tolerance",
            self.gradient_tolerance,
            self.gradient_tolerance >= 0.0,
        )?;
        check(
            "step_tolerance",
            self.step_tolerance,
            self.step_tolerance >= 0.0,
        )?;
        check(
            "cost_tolerance",
            self.cost_tolerance,
            self.cost_tolerance >= 0.0,
        )?;
        check(
            "absolute_cost",
            self.absolute_cost,
            self.absolute_cost >= 0.0,
        )?;
        if self.max_iterations == 0 {
            return Err(EstimationError::InvalidOption {
                name: "max_iterations",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The residual is orthogonal to the Jacobian's columns (gradient test).
    Gradient,
    /// The step became negligible against the parameters (step test).
    Step,
    /// The cost stopped decreasing in relative terms (cost test).
    Cost,
    /// The cost reached [`LmOptions::absolute_cost`].
    SmallCost,
    /// The iteration limit was reached before any test passed.
    IterationLimit,
    /// The damping grew without bound (with the trust region: the radius
    /// vanished, or no damped system could be solved): no step reduces the
    /// cost.
    Stalled,
}

impl Termination {
    /// Whether a convergence test was met.
    pub fn converged(&self) -> bool {
        !matches!(self, Self::IterationLimit | Self::Stalled)
    }
}

/// The outcome of [`minimize`].
#[derive(Debug, Clone, PartialEq)]
pub struct LmReport<N: Dim>
where
    DefaultAllocator: Allocator<N> + Allocator<N, N>,
{
    /// The final parameters.
    pub x: OVector<f64, N>,
    /// The final cost `½‖r(x)‖²`.
    pub cost: f64,
    /// The starting cost.
    pub initial_cost: f64,
    /// Iterations (trial steps, accepted or rejected).
    pub iterations: usize,
    /// Residual evaluations.
    pub residual_evaluations: usize,
    /// Jacobian evaluations.
    pub jacobian_evaluations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// The final damping μ.
    pub damping: f64,
    /// An upper-triangular `R` with `JᵀJ = RᵀR` at `x`, for covariances
    /// and conditioning: from the QR `J = Q·R`, or with
    /// [`LinearSolver::NormalEquations`] the Cholesky factor of `JᵀJ` (the
    /// QR's if that is not positive definite).
    pub r_factor: OMatrix<f64, N, N>,
}

/// Buffers for one problem size, so that repeated solves allocate nothing.
#[derive(Debug, Clone)]
pub struct Workspace<N: Dim, M: Dim>
where
    DefaultAllocator: LmDims<N, M>,
{
    r: OVector<f64, M>,
    r_trial: OVector<f64, M>,
    j: OMatrix<f64, M, N>,
    rf: OMatrix<f64, N, N>,
    z: OVector<f64, N>,
    w: OMatrix<f64, N, N>,
    wz: OVector<f64, N>,
    row: OVector<f64, N>,
    d: OVector<f64, N>,
    h: OVector<f64, N>,
    x_trial: OVector<f64, N>,
    g: OVector<f64, N>,
    qb: OVector<f64, M>,
    cn: OVector<f64, N>,
    /// `JᵀJ` for [`LinearSolver::NormalEquations`].
    ata: OMatrix<f64, N, N>,
}

impl<N: Dim, M: Dim> Workspace<N, M>
where
    DefaultAllocator: LmDims<N, M>,
{
    /// Buffers for `n` parameters and `m` residuals.
    pub fn new(n: N, m: M) -> Self {
        let v = || OVector::<f64, N>::zeros_generic(n, nalgebra::U1);
        let nn = || OMatrix::<f64, N, N>::zeros_generic(n, n);
        Self {
            r: OVector::zeros_generic(m, nalgebra::U1),
            r_trial: OVector::zeros_generic(m, nalgebra::U1),
            j: OMatrix::zeros_generic(m, n),
            rf: nn(),
            z: v(),
            w: nn(),
            wz: v(),
            row: v(),
            d: v(),
            h: v(),
            x_trial: v(),
            g: v(),
            qb: OVector::zeros_generic(m, nalgebra::U1),
            cn: v(),
            ata: nn(),
        }
    }

    fn fits(&self, n: N, m: M) -> bool {
        self.j.nrows() == m.value() && self.j.ncols() == n.value()
    }
}

/// Rotates the row `(row, rhs)` into the triangular system `(r, z)`.
fn givens_push<N: Dim>(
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
fn dot(a: &[f64], b: &[f64]) -> f64 {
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
fn factor<N: Dim, M: Dim>(ws: &mut Workspace<N, M>)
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
fn damped_step<N: Dim, M: Dim>(ws: &mut Workspace<N, M>, mu: f64) -> bool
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
fn normal_equations<N: Dim, M: Dim>(ws: &mut Workspace<N, M>)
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
fn normal_equations_6<N: Dim, M: Dim>(ws: &mut Workspace<N, M>)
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
fn dots<const K: usize>(a: &[f64], bs: [&[f64]; K]) -> [f64; K] {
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
fn normal_equations_by_columns<N: Dim, M: Dim>(ws: &mut Workspace<N, M>)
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
fn gram_factor<N: Dim, M: Dim>(ws: &mut Workspace<N, M>) -> bool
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
fn cholesky_lower<N: Dim>(w: &mut OMatrix<f64, N, N>) -> bool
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
fn damped_step_normal<N: Dim, M: Dim>(ws: &mut Workspace<N, M>, mu: f64) -> bool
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

/// The step `h` of Moré's trust region into `ws.h`: `μ = 0` (Gauss–Newton)
/// if `‖D·h‖ ≤ 1.1·Δ`, else the `μ` with `|‖D·h(μ)‖ − Δ| ≤ 0.1·Δ` by
/// safeguarded Newton steps on `φ(μ) = ‖D·h(μ)‖ − Δ` from `mu` (at most 10
/// solves; MINPACK's `lmpar`). `φ′(μ) = −‖S⁻ᵀ·D²h‖²/‖D·h‖` with `SᵀS =
/// JᵀJ + μD²`, the factor each solve leaves in `ws.w`. Returns the `μ`
/// of `ws.h` and `‖D·h‖`; `None` if no damped system could be solved.
fn trust_region_step<N: Dim, M: Dim>(
    ws: &mut Workspace<N, M>,
    delta: f64,
    mu: f64,
    normal: bool,
) -> Option<(f64, f64)>
where
    DefaultAllocator: LmDims<N, M>,
{
    let n = ws.h.len();
    let solve = |ws: &mut Workspace<N, M>, mu: f64| {
        if normal {
            damped_step_normal(ws, mu)
        } else {
            damped_step(ws, mu)
        }
    };
    let scaled_norm = |ws: &Workspace<N, M>| {
        (0..n)
            .map(|i| (ws.d[i] * ws.h[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    // ‖S⁻ᵀ·D²h/‖D·h‖‖²: Sᵀ is lower triangular, stored as Rᵀ (QR, upper
    // triangle of ws.w) or L (normal equations, lower triangle).
    let slope = |ws: &mut Workspace<N, M>, dx: f64| {
        for k in 0..n {
            let mut v = ws.d[k] * ws.d[k] * ws.h[k] / dx;
            for j in 0..k {
                let s = if normal { ws.w[(k, j)] } else { ws.w[(j, k)] };
                v -= s * ws.row[j];
            }
            ws.row[k] = v / ws.w[(k, k)];
        }
        ws.row.norm_squared()
    };
    // The Gauss–Newton step first: inside the region, it is the step; if
    // J has full rank, it gives φ's lower bound for μ.
    let (mut lower, mut fp, mut gauss_newton) = (0.0, f64::INFINITY, None);
    if solve(ws, 0.0) {
        let dx = scaled_norm(ws);
        fp = dx - delta;
        if fp <= 0.1 * delta {
            return Some((0.0, dx));
        }
        let y2 = slope(ws, dx);
        let l = fp / delta / y2;
        if l.is_finite() && l > 0.0 {
            lower = l;
        }
        gauss_newton = Some(dx);
    }
    let gnorm = (0..n)
        .map(|i| (ws.g[i] / ws.d[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let mut upper = gnorm / delta;
    if !(upper > 0.0 && upper.is_finite()) {
        upper = f64::MIN_POSITIVE / delta.min(0.1);
    }
    let mut par = mu.max(lower).min(upper);
    if par == 0.0 {
        par = gauss_newton.map_or(0.0, |dx| gnorm / dx);
    }
    let mut solved = None;
    for iteration in 1..=10 {
        if !(par > 0.0) {
            par = f64::MIN_POSITIVE.max(1e-3 * upper);
        }
        if !solve(ws, par) {
            // Rounding made the normal equations indefinite: more damping.
            lower = lower.max(par);
            par *= 10.0;
            solved = None;
            continue;
        }
        let dx = scaled_norm(ws);
        solved = Some((par, dx));
        let previous = fp;
        fp = dx - delta;
        if fp.abs() <= 0.1 * delta
            || (lower == 0.0 && fp <= previous && previous < 0.0)
            || iteration == 10
        {
            break;
        }
        let correction = fp / delta / slope(ws, dx);
        if fp > 0.0 {
            lower = lower.max(par);
        } else if fp < 0.0 {
            upper = upper.min(par);
        }
        if !correction.is_finite() {
            break;
        }
        par = lower.max(par + correction);
    }
    solved
}

/// MINPACK's update of the trust radius `Δ` and of `μ` after a trial step
/// of scaled length `step_norm`, from the cost before it, the trial's cost
/// (`None` if undefined), the predicted reduction and `gᵀh`. The
/// reductions are taken relative to `‖r‖² = 2·cost`: the actual one is −1
/// for a trial 10× the residual, and `gᵀh` gives the directional
/// derivative for the shrink factor.
fn radius_update(
    delta: f64,
    mu: f64,
    step_norm: f64,
    cost: f64,
    trial_cost: Option<f64>,
    predicted: f64,
    gh: f64,
) -> (f64, f64) {
    let far = trial_cost.is_none_or(|t| t >= 100.0 * cost);
    let relative = match trial_cost {
        Some(t) if !far => (cost - t) / cost,
        _ => -1.0,
    };
    let ratio = if predicted > 0.0 {
        relative / (predicted / cost)
    } else {
        0.0
    };
    if ratio <= 0.25 {
        let dirder = gh / (2.0 * cost);
        let mut shrink = if relative >= 0.0 {
            0.5
        } else {
            0.5 * dirder / (dirder + 0.5 * relative)
        };
        if far || !(shrink >= 0.1) {
            shrink = 0.1;
        }
        (shrink * delta.min(step_norm / 0.1), mu / shrink)
    } else if mu == 0.0 || ratio >= 0.75 {
        (step_norm / 0.5, mu * 0.5)
    } else {
        (delta, mu)
    }
}

fn check_residuals<M: Dim>(r: &OVector<f64, M>) -> Result<(), EstimationError>
where
    DefaultAllocator: Allocator<M>,
{
    if sonoservo_geometry::all_finite(r.as_slice()) {
        return Ok(());
    }
    match r.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(EstimationError::NonFiniteResidual { index }),
        None => Ok(()),
    }
}

fn check_jacobian<N: Dim, M: Dim>(j: &OMatrix<f64, M, N>) -> Result<(), EstimationError>
where
    DefaultAllocator: Allocator<M, N>,
{
    // Column-major storage: the first bad entry in column order, searched
    // for only when the branch-free check finds one (indexing each entry
    // was 4 % of an estimation, the search 4 % again).
    if sonoservo_geometry::all_finite(j.as_slice()) {
        return Ok(());
    }
    match j.as_slice().iter().position(|v| !v.is_finite()) {
        Some(k) => Err(EstimationError::NonFiniteJacobian {
            row: k % j.nrows(),
            column: k / j.nrows(),
        }),
        None => Ok(()),
    }
}

/// The linear least-squares solution `x = argmin ‖A·x − b‖` by the
/// solver's own QR (Householder, in place in `ws`, no allocation), e.g.
/// for a Gauss–Newton step outside the LM loop. `A` is `m × n` with
/// `m ≥ n`; an error for mismatched sizes, non-finite entries or a
/// rank-deficient `A`.
///
/// ```
/// use nalgebra::{Dyn, OMatrix, OVector, U2};
/// use sonoservo_estimation::{Workspace, solve_linear_in};
/// // Fit y = a + b·t to three points.
/// let a = OMatrix::<f64, Dyn, U2>::from_row_slice(&[1.0, 0.0, 1.0, 1.0, 1.0, 2.0]);
/// let b = OVector::<f64, Dyn>::from_column_slice(&[1.0, 3.0, 5.0]);
/// let mut ws = Workspace::new(U2, Dyn(3));
/// let x = solve_linear_in(&a, &b, &mut ws)?;
/// assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12);
/// # Ok::<(), sonoservo_estimation::EstimationError>(())
/// ```
pub fn solve_linear_in<'w, N: Dim, M: Dim>(
    a: &OMatrix<f64, M, N>,
    b: &OVector<f64, M>,
    ws: &'w mut Workspace<N, M>,
) -> Result<&'w OVector<f64, N>, EstimationError>
where
    DefaultAllocator: LmDims<N, M>,
{
    let (m, n) = a.shape_generic();
    if !ws.fits(n, m) || b.len() != a.nrows() || a.nrows() < a.ncols() {
        return Err(EstimationError::DimensionMismatch {
            parameters: a.ncols(),
            residuals: b.len(),
        });
    }
    check_jacobian(a)?;
    check_residuals(b)?;
    ws.j.copy_from(a);
    // The LM's step h minimises ‖J·h + r‖: with r = −b, h = x.
    ws.r.copy_from(b);
    ws.r.neg_mut();
    factor(ws);
    let scale = ws.rf.diagonal().amax();
    if !(scale > 0.0) || ws.rf.diagonal().iter().any(|d| d.abs() <= 1e-14 * scale) {
        return Err(EstimationError::SingularSystem);
    }
    ws.d.fill(0.0);
    if !damped_step(ws, 0.0) {
        return Err(EstimationError::SingularSystem);
    }
    Ok(&ws.h)
}

/// Minimises `½‖r(x)‖²` from `x0`, allocating its own buffers.
pub fn minimize<P: LeastSquaresProblem>(
    problem: &mut P,
    x0: OVector<f64, P::N>,
    opts: &LmOptions,
) -> Result<LmReport<P::N>, EstimationError>
where
    DefaultAllocator: LmDims<P::N, P::M>,
{
    let (n, m) = problem.dims();
    let mut ws = Workspace::new(n, m);
    minimize_in(problem, x0, opts, &mut ws)
}

/// Minimises `½‖r(x)‖²` from `x0` in the caller's buffers: no heap
/// allocation for fixed sizes, none after the workspace's for dynamic ones.
pub fn minimize_in<P: LeastSquaresProblem>(
    problem: &mut P,
    x0: OVector<f64, P::N>,
    opts: &LmOptions,
    ws: &mut Workspace<P::N, P::M>,
) -> Result<LmReport<P::N>, EstimationError>
where
    DefaultAllocator: LmDims<P::N, P::M>,
{
    opts.validate()?;
    let (n, m) = problem.dims();
    if !ws.fits(n, m) || x0.len() != n.value() {
        return Err(EstimationError::DimensionMismatch {
            parameters: x0.len(),
            residuals: m.value(),
        });
    }
    if m.value() == 0 || n.value() == 0 {
        return Err(EstimationError::EmptyProblem);
    }
    if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
        return Err(EstimationError::NonFiniteParameter { index: i });
    }
    let mut x = x0;
    problem
        .residuals(&x, &mut ws.r)
        .map_err(|_| EstimationError::UndefinedAtStart)?;
    check_residuals(&ws.r)?;
    problem
        .jacobian(&x, &mut ws.j)
        .map_err(|_| EstimationError::UndefinedAtStart)?;
    check_jacobian(&ws.j)?;
    let (mut nres, mut njac) = (1, 1);
    let mut cost = 0.5 * ws.r.norm_squared();
    let initial_cost = cost;
    let normal = opts.solver == LinearSolver::NormalEquations;
    let prepare = |ws: &mut Workspace<P::N, P::M>| {
        if normal {
            normal_equations(ws)
        } else {
            factor(ws)
        }
    };
    prepare(ws);
    let nn = n.value();
    let col_norm = |ws: &Workspace<P::N, P::M>, c: usize| ws.cn[c];
    for c in 0..nn {
        ws.d[c] = match opts.damping {
            Damping::Identity => 1.0,
            Damping::Marquardt => {
                let v = col_norm(ws, c);
                if v > 0.0 { v } else { 1.0 }
            }
        };
    }
    let mut mu = opts.tau
        * (0..nn)
            .map(|c| (col_norm(ws, c) / ws.d[c]).powi(2))
            .fold(0.0, f64::max);
    if !(mu > 0.0) {
        mu = opts.tau;
    }
    let mut nu: f64 = 2.0;
    let trust_region = opts.update == DampingUpdate::TrustRegion;
    // MINPACK's first radius, 100·‖D·x₀‖ (100 if x₀ = 0), cut to the
    // first step's length; μ starts at 0 (Gauss–Newton if it fits).
    let mut delta = 0.0;
    if trust_region {
        let dx = (0..nn)
            .map(|c| (ws.d[c] * x[c]).powi(2))
            .sum::<f64>()
            .sqrt();
        delta = if dx > 0.0 { 100.0 * dx } else { 100.0 };
        mu = 0.0;
    }
    // ‖D·h‖ of the trust region's step.
    let mut step_norm = 0.0;
    let mut iterations = 0;
    let termination = loop {
        if cost <= opts.absolute_cost {
            break Termination::SmallCost;
        }
        // Gradient test, scale-free: the cosine between r and each column.
        let rnorm = (2.0 * cost).sqrt();
        let cosine = (0..nn)
            .map(|c| {
                let cn = col_norm(ws, c);
                if cn > 0.0 {
                    ws.g[c].abs() / (cn * rnorm)
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max);
        if cosine <= opts.gradient_tolerance {
            break Termination::Gradient;
        }
        if iterations >= opts.max_iterations {
            break Termination::IterationLimit;
        }
        iterations += 1;
        let solved = if trust_region {
            match trust_region_step(ws, delta, mu, normal) {
                Some((m, norm)) => {
                    mu = m;
                    step_norm = norm;
                    true
                }
                None => false,
            }
        } else if normal {
            damped_step_normal(ws, mu)
        } else {
            damped_step(ws, mu)
        };
        if trust_region && !solved {
            break Termination::Stalled;
        }
        if !solved {
            // Normal equations that rounding made indefinite: more damping.
            if normal && mu.is_finite() && nu.is_finite() {
                mu *= nu;
                nu *= 2.0;
                continue;
            }
            break Termination::Stalled;
        }
        // Component by component, so that a large parameter does not hide a
        // small one that is still moving (Nielsen's ‖h‖ ≤ ε(‖x‖ + ε) stops
        // Misra1c from NIST's start 2 after two steps).
        let negligible = (0..nn)
            .all(|c| ws.h[c].abs() <= opts.step_tolerance * (x[c].abs() + opts.step_tolerance));
        if negligible {
            break Termination::Step;
        }
        ws.x_trial.copy_from(&x);
        ws.x_trial += &ws.h;
        nres += 1;
        let trial_ok = problem.residuals(&ws.x_trial, &mut ws.r_trial).is_ok()
            && sonoservo_geometry::all_finite(ws.r_trial.as_slice());
        // Predicted reduction L(0) − L(h) = ½·hᵀ(μD²h − g).
        let predicted = 0.5
            * (0..nn)
                .map(|c| ws.h[c] * (mu * ws.d[c] * ws.d[c] * ws.h[c] - ws.g[c]))
                .sum::<f64>();
        let trial_cost = if trial_ok {
            0.5 * ws.r_trial.norm_squared()
        } else {
            f64::INFINITY
        };
        let actual = cost - trial_cost;
        let rho = if predicted > 0.0 {
            actual / predicted
        } else {
            -1.0
        };
        if trust_region {
            if iterations == 1 {
                delta = delta.min(step_norm);
            }
            let gh = (0..nn).map(|c| ws.g[c] * ws.h[c]).sum::<f64>();
            let trial = trial_ok.then_some(trial_cost);
            (delta, mu) = radius_update(delta, mu, step_norm, cost, trial, predicted, gh);
            if !(delta > 0.0 && delta.is_finite()) {
                break Termination::Stalled;
            }
        }
        let accept = if trust_region { rho >= 1e-4 } else { rho > 0.0 };
        if trial_ok && accept {
            let old = cost;
            std::mem::swap(&mut x, &mut ws.x_trial);
            std::mem::swap(&mut ws.r, &mut ws.r_trial);
            cost = trial_cost;
            njac += 1;
            problem
                .jacobian(&x, &mut ws.j)
                .map_err(|_| EstimationError::UndefinedJacobian)?;
            check_jacobian(&ws.j)?;
            prepare(ws);
            if opts.damping == Damping::Marquardt {
                for c in 0..nn {
                    ws.d[c] = ws.d[c].max(col_norm(ws, c));
                }
            }
            if !trust_region {
                mu *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
            }
            if actual <= opts.cost_tolerance * old && predicted <= opts.cost_tolerance * old {
                break Termination::Cost;
            }
        } else if !trust_region {
            mu *= nu;
            nu *= 2.0;
            if !(mu.is_finite() && nu.is_finite()) {
                break Termination::Stalled;
            }
        }
    };
    // The report's R at x: with the normal equations the Cholesky factor of
    // the JᵀJ they hold (a QR of J cost more than the last two LM
    // iterations' solves), the QR of J when that fails.
    if normal && !gram_factor(ws) {
        factor(ws);
    }
    Ok(LmReport {
        x,
        cost,
        initial_cost,
        iterations,
        residual_evaluations: nres,
        jacobian_evaluations: njac,
        termination,
        damping: mu,
        r_factor: ws.rf.clone(),
    })
}

/// The worst disagreement between a problem's Jacobian and central
/// differences of its residuals.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JacobianCheck {
    /// Largest `|J − J_fd|` over the entries.
    pub max_abs_error: f64,
    /// Largest column error relative to the column's norm.
    pub max_column_error: f64,
    /// The row and column of the largest absolute error.
    pub worst: (usize, usize),
}

/// Compares `problem`'s Jacobian at `x` with central differences of step
/// `h·max(1, |x_j|)` per parameter: a check for users' hand-written Jacobians.
pub fn check_jacobian_fd<P: LeastSquaresProblem>(
    problem: &mut P,
    x: &OVector<f64, P::N>,
    h: f64,
) -> Result<JacobianCheck, EstimationError>
where
    DefaultAllocator: LmDims<P::N, P::M>,
{
    if !(h.is_finite() && h > 0.0) {
        return Err(EstimationError::InvalidOption {
            name: "h",
            value: h,
            reason: "must be finite and positive",
        });
    }
    let (n, m) = problem.dims();
    let mut ws = Workspace::new(n, m);
    problem
        .jacobian(x, &mut ws.j)
        .map_err(|_| EstimationError::UndefinedAtStart)?;
    check_jacobian(&ws.j)?;
    let mut out = JacobianCheck {
        max_abs_error: 0.0,
        max_column_error: 0.0,
        worst: (0, 0),
    };
    for c in 0..n.value() {
        let step = h * x[c].abs().max(1.0);
        ws.x_trial.copy_from(x);
        ws.x_trial[c] += step;
        problem
            .residuals(&ws.x_trial, &mut ws.r)
            .map_err(|_| EstimationError::UndefinedAtStart)?;
        ws.x_trial[c] = x[c] - step;
        problem
            .residuals(&ws.x_trial, &mut ws.r_trial)
            .map_err(|_| EstimationError::UndefinedAtStart)?;
        let (mut err2, mut norm2) = (0.0, 0.0);
        for r in 0..m.value() {
            let fd = (ws.r[r] - ws.r_trial[r]) / (2.0 * step);
            let e = (ws.j[(r, c)] - fd).abs();
            err2 += e * e;
            norm2 += ws.j[(r, c)].powi(2).max(fd * fd);
            if e > out.max_abs_error {
                out.max_abs_error = e;
                out.worst = (r, c);
            }
        }
        if norm2 > 0.0 {
            out.max_column_error = out.max_column_error.max((err2 / norm2).sqrt());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector, Dyn};

    #[test]
    fn normal_equations_6_is_bit_identical() {
        let mut seed = 11u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            // Signed zeros and a wide range of magnitudes, as well as
            // plain values, so that any change of order shows.
            match seed >> 60 {
                0 => 0.0,
                1 => -0.0,
                2 => u * 1e-9,
                3 => u * 1e9,
                _ => u,
            }
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for m in [1, 2, 3, 4, 5, 6, 7, 8, 9, 17, 18, 19, 20, 36, 54, 101] {
            for _ in 0..20 {
                let j = DMatrix::from_fn(m, 6, |_, _| next());
                let r = DVector::from_fn(m, |_, _| next());
                let mut a = Workspace::new(nalgebra::U6, Dyn(m));
                a.j.copy_from(&j);
                a.r.copy_from(&r);
                normal_equations(&mut a);
                let mut b = Workspace::new(Dyn(6), Dyn(m));
                b.j.copy_from(&j);
                b.r.copy_from(&r);
                normal_equations_by_columns(&mut b);
                assert_eq!(
                    bits(a.ata.as_slice()),
                    bits(b.ata.as_slice()),
                    "JᵀJ, m = {m}"
                );
                assert_eq!(bits(a.g.as_slice()), bits(b.g.as_slice()), "Jᵀr, m = {m}");
                assert_eq!(
                    bits(a.cn.as_slice()),
                    bits(b.cn.as_slice()),
                    "norms, m = {m}"
                );
                // And the same as the textbook sums, to rounding.
                let jtj = j.transpose() * &j;
                let scale = jtj.amax().max(f64::MIN_POSITIVE);
                assert!(
                    (jtj - DMatrix::from_column_slice(6, 6, a.ata.as_slice())).amax()
                        <= 1e-12 * scale
                );
            }
        }
    }

    #[test]
    fn householder_factor_reproduces_the_normal_equations() {
        let (m, n) = (11, 4);
        let mut seed = 3u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let j = DMatrix::from_fn(m, n, |_, _| next());
        let r = DVector::from_fn(m, |_, _| next());
        let mut ws = Workspace::new(Dyn(n), Dyn(m));
        ws.j.copy_from(&j);
        ws.r.copy_from(&r);
        factor(&mut ws);
        let jtj = j.transpose() * &j;
        let rtr = ws.rf.transpose() * &ws.rf;
        assert!((&jtj - rtr).norm() < 1e-12, "RᵀR ≠ JᵀJ");
        let jtr = j.transpose() * &r;
        assert!((jtr - &ws.g).norm() < 1e-12, "g ≠ Jᵀr");
        // Upper triangular.
        for a in 0..n {
            for b in 0..a {
                assert_eq!(ws.rf[(a, b)], 0.0);
            }
        }
        // The normal equations' report factor: Cholesky of the same JᵀJ.
        ws.j.copy_from(&j);
        normal_equations(&mut ws);
        assert!(gram_factor(&mut ws));
        let chol = ws.rf.transpose() * &ws.rf;
        assert!((&jtj - chol).norm() < 1e-12, "RᵀR ≠ JᵀJ (Cholesky)");
        for a in 0..n {
            assert!(ws.rf[(a, a)] > 0.0);
            for b in 0..a {
                assert_eq!(ws.rf[(a, b)], 0.0);
            }
        }
        // A rank-deficient JᵀJ is refused (the QR is used instead).
        ws.ata.fill(1.0);
        assert!(!gram_factor(&mut ws));
    }

    #[test]
    fn linear_least_squares_matches_the_svd() {
        use nalgebra::{Dyn, U6};
        // A tall, well-conditioned system with a non-zero residual.
        let m = 40;
        let a = OMatrix::<f64, Dyn, U6>::from_fn(m, |r, c| {
            ((r * 7 + c * 13) % 11) as f64 - 5.0 + 0.1 * (r as f64).sin()
        });
        let b = OVector::<f64, Dyn>::from_fn(m, |r, _| (r as f64 * 0.37).cos());
        let mut ws = Workspace::new(U6, Dyn(m));
        let x = *solve_linear_in(&a, &b, &mut ws).unwrap();
        let svd = a.clone().svd(true, true);
        let reference = svd.solve(&b, 1e-12).unwrap();
        assert!(
            (x - reference).norm() < 1e-12 * reference.norm(),
            "{x} vs {reference}"
        );
        // Rank-deficient: two equal columns.
        let mut bad = a.clone();
        let c0 = bad.column(0).into_owned();
        bad.set_column(1, &c0);
        assert!(matches!(
            solve_linear_in(&bad, &b, &mut ws),
            Err(EstimationError::SingularSystem)
        ));
        let short = OVector::<f64, Dyn>::zeros(m - 1);
        assert!(solve_linear_in(&a, &short, &mut ws).is_err());
        let mut nan = a.clone();
        nan[(3, 2)] = f64::NAN;
        assert!(solve_linear_in(&nan, &b, &mut ws).is_err());
    }
}
