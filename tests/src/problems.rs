//! Least-squares test problems with exact (AD) Jacobians: the
//! Moré–Garbow–Hillstrom set (ACM TOMS 7(1), 1981) and a generic
//! problem type for models parsed from the NIST StRD files.

use nalgebra::{DMatrix, DVector, Dyn};
use sonoservo_estimation::{LeastSquaresProblem, Undefined};

use crate::ad::{Dual, MAX_PARAMS};

/// Residuals as a function of the parameters.
pub type ResidualFn = Box<dyn Fn(&[Dual]) -> Vec<Dual> + Send + Sync>;

/// A problem whose Jacobian comes from automatic differentiation.
pub struct AdProblem {
    /// Parameters.
    pub n: usize,
    /// Residuals.
    pub m: usize,
    /// The residual function.
    pub f: ResidualFn,
}

impl AdProblem {
    fn eval(&self, x: &DVector<f64>) -> Vec<Dual> {
        self.eval_slice(x.as_slice())
    }

    /// Residuals and their derivatives at `x`.
    pub fn eval_slice(&self, x: &[f64]) -> Vec<Dual> {
        let p: Vec<Dual> = (0..self.n).map(|i| Dual::var(x[i], i)).collect();
        (self.f)(&p)
    }
}

impl LeastSquaresProblem for AdProblem {
    type N = Dyn;
    type M = Dyn;
    fn dims(&self) -> (Dyn, Dyn) {
        (Dyn(self.n), Dyn(self.m))
    }
    fn residuals(&mut self, x: &DVector<f64>, r: &mut DVector<f64>) -> Result<(), Undefined> {
        for (i, v) in self.eval(x).iter().enumerate() {
            r[i] = v.v;
        }
        Ok(())
    }
    fn jacobian(&mut self, x: &DVector<f64>, j: &mut DMatrix<f64>) -> Result<(), Undefined> {
        for (i, v) in self.eval(x).iter().enumerate() {
            for c in 0..self.n {
                j[(i, c)] = v.d[c];
            }
        }
        Ok(())
    }
}

/// What the published minimum is.
#[derive(Debug, Clone)]
pub enum Minimum {
    /// `Σ f_i² = value` (MGH report `f = Σ f_i²`), and optionally the point.
    SumOfSquares(f64, Option<Vec<f64>>),
    /// One of several documented minima (value of `Σ f_i²`, optional point).
    AnyOf(Vec<(f64, Option<Vec<f64>>)>),
}

/// One MGH problem.
pub struct Mgh {
    /// Its name and MGH number.
    pub name: &'static str,
    /// The standard starting point.
    pub x0: Vec<f64>,
    /// The problem.
    pub problem: AdProblem,
    /// The published minimum.
    pub minimum: Minimum,
}

fn mgh(
    name: &'static str,
    x0: Vec<f64>,
    m: usize,
    minimum: Minimum,
    f: impl Fn(&[Dual]) -> Vec<Dual> + Send + Sync + 'static,
) -> Mgh {
    assert!(x0.len() <= MAX_PARAMS);
    Mgh {
        name,
        problem: AdProblem {
            n: x0.len(),
            m,
            f: Box::new(f),
        },
        x0,
        minimum,
    }
}

/// The 13 MGH problems of the validation (docs/estimation.md), from their standard starting points.
pub fn mgh_problems() -> Vec<Mgh> {
    use Minimum::*;
    let c = Dual::c;
    vec![
        mgh(
            "Rosenbrock (1)",
            vec![-1.2, 1.0],
            2,
            SumOfSquares(0.0, Some(vec![1.0, 1.0])),
            move |x| vec![10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]],
        ),
        mgh(
            "Freudenstein-Roth (2)",
            vec![0.5, -2.0],
            2,
            AnyOf(vec![
                (0.0, Some(vec![5.0, 4.0])),
                (48.9842, Some(vec![11.4128, -0.896805])),
            ]),
            move |x| {
                vec![
                    -13.0 + x[0] + ((5.0 - x[1]) * x[1] - 2.0) * x[1],
                    -29.0 + x[0] + ((x[1] + 1.0) * x[1] - 14.0) * x[1],
                ]
            },
        ),
        mgh(
            "Powell badly scaled (3)",
            vec![0.0, 1.0],
            2,
            SumOfSquares(0.0, Some(vec![1.098e-5, 9.106])),
            move |x| {
                vec![
                    1e4 * x[0] * x[1] - 1.0,
                    (-x[0]).exp() + (-x[1]).exp() - 1.0001,
                ]
            },
        ),
        mgh(
            "Brown badly scaled (4)",
            vec![1.0, 1.0],
            3,
            SumOfSquares(0.0, Some(vec![1e6, 2e-6])),
            move |x| vec![x[0] - 1e6, x[1] - 2e-6, x[0] * x[1] - 2.0],
        ),
        mgh(
            "Beale (5)",
            vec![1.0, 1.0],
            3,
            SumOfSquares(0.0, Some(vec![3.0, 0.5])),
            move |x| {
                [1.5, 2.25, 2.625]
                    .iter()
                    .enumerate()
                    .map(|(i, y)| *y - x[0] * (1.0 - x[1].powi(i as i32 + 1)))
                    .collect()
            },
        ),
        mgh(
            "Jennrich-Sampson (6), m = 10",
            vec![0.3, 0.4],
            10,
            SumOfSquares(124.362, Some(vec![0.2578, 0.2578])),
            move |x| {
                (1..=10)
                    .map(|i| {
                        let i = i as f64;
                        2.0 + 2.0 * i - ((x[0] * i).exp() + (x[1] * i).exp())
                    })
                    .collect()
            },
        ),
        mgh(
            "Helical valley (7)",
            vec![-1.0, 0.0, 0.0],
            3,
            SumOfSquares(0.0, Some(vec![1.0, 0.0, 0.0])),
            move |x| {
                let tpi = 2.0 * std::f64::consts::PI;
                let theta = if x[0].v > 0.0 {
                    (x[1] / x[0]).atan() * (1.0 / tpi)
                } else {
                    (x[1] / x[0]).atan() * (1.0 / tpi) + 0.5
                };
                vec![
                    10.0 * (x[2] - 10.0 * theta),
                    10.0 * ((x[0] * x[0] + x[1] * x[1]).sqrt() - 1.0),
                    x[2],
                ]
            },
        ),
        mgh(
            "Bard (8)",
            vec![1.0, 1.0, 1.0],
            15,
            SumOfSquares(8.21487e-3, None),
            move |x| {
                let y = [
                    0.14, 0.18, 0.22, 0.25, 0.29, 0.32, 0.35, 0.39, 0.37, 0.58, 0.73, 0.96, 1.34,
                    2.10, 4.39,
                ];
                (1..=15)
                    .map(|i| {
                        let (u, v) = (i as f64, 16.0 - i as f64);
                        let w = u.min(v);
                        y[i - 1] - (x[0] + c(u) / (v * x[1] + w * x[2]))
                    })
                    .collect()
            },
        ),
        mgh(
            "Box 3-D (12), m = 10",
            vec![0.0, 10.0, 20.0],
            10,
            AnyOf(vec![
                (0.0, Some(vec![1.0, 10.0, 1.0])),
                (0.0, Some(vec![10.0, 1.0, -1.0])),
                (0.0, None),
            ]),
            move |x| {
                (1..=10)
                    .map(|i| {
                        let t = 0.1 * i as f64;
                        (x[0] * -t).exp()
                            - (x[1] * -t).exp()
                            - x[2] * ((-t).exp() - (-10.0 * t).exp())
                    })
                    .collect()
            },
        ),
        mgh(
            "Powell singular (13)",
            vec![3.0, -1.0, 0.0, 1.0],
            4,
            SumOfSquares(0.0, Some(vec![0.0; 4])),
            move |x| {
                vec![
                    x[0] + 10.0 * x[1],
                    5f64.sqrt() * (x[2] - x[3]),
                    (x[1] - 2.0 * x[2]).powi(2),
                    10f64.sqrt() * (x[0] - x[3]).powi(2),
                ]
            },
        ),
        mgh(
            "Wood (14)",
            vec![-3.0, -1.0, -3.0, -1.0],
            6,
            SumOfSquares(0.0, Some(vec![1.0; 4])),
            move |x| {
                vec![
                    10.0 * (x[1] - x[0] * x[0]),
                    1.0 - x[0],
                    90f64.sqrt() * (x[3] - x[2] * x[2]),
                    1.0 - x[2],
                    10f64.sqrt() * (x[1] + x[3] - 2.0),
                    (x[1] - x[3]) * (1.0 / 10f64.sqrt()),
                ]
            },
        ),
        mgh(
            "Kowalik-Osborne (15)",
            vec![0.25, 0.39, 0.415, 0.39],
            11,
            SumOfSquares(3.07505e-4, None),
            move |x| {
                let y = [
                    0.1957, 0.1947, 0.1735, 0.1600, 0.0844, 0.0627, 0.0456, 0.0342, 0.0323, 0.0235,
                    0.0246,
                ];
                let u = [
                    4.0, 2.0, 1.0, 0.5, 0.25, 0.167, 0.125, 0.1, 0.0833, 0.0714, 0.0625,
                ];
                (0..11)
                    .map(|i| {
                        y[i] - x[0] * (u[i] * u[i] + u[i] * x[1])
                            / (u[i] * u[i] + u[i] * x[2] + x[3])
                    })
                    .collect()
            },
        ),
        mgh(
            "Osborne 1 (17)",
            vec![0.5, 1.5, -1.0, 0.01, 0.02],
            33,
            SumOfSquares(5.46489e-5, None),
            move |x| {
                let y = [
                    0.844, 0.908, 0.932, 0.936, 0.925, 0.908, 0.881, 0.850, 0.818, 0.784, 0.751,
                    0.718, 0.685, 0.658, 0.628, 0.603, 0.580, 0.558, 0.538, 0.522, 0.506, 0.490,
                    0.478, 0.467, 0.457, 0.448, 0.438, 0.431, 0.424, 0.420, 0.414, 0.411, 0.406,
                ];
                (0..33)
                    .map(|i| {
                        let t = 10.0 * i as f64;
                        y[i] - (x[0] + x[1] * (x[3] * -t).exp() + x[2] * (x[4] * -t).exp())
                    })
                    .collect()
            },
        ),
    ]
}
