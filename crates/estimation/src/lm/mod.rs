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

mod check;
mod damping;
mod kernels;
mod solver;
#[cfg(test)]
mod tests;

pub use self::check::{JacobianCheck, check_jacobian_fd};
pub use self::solver::{minimize, minimize_in, solve_linear_in};
use self::{damping::*, kernels::*, solver::*};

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
