//! The contour estimator's solver buffers, by problem size.

use nalgebra::{Dyn, U6};

use super::ContourProblem;
use crate::lm::{LeastSquaresProblem, Workspace};

/// Solver buffers by a problem's size, each made at its first use: a
/// window's sizes settle once it is full, so its updates allocate nothing
/// from then on.
#[derive(Debug, Clone, Default)]
pub(super) struct Buffers(Vec<Option<Workspace<U6, Dyn>>>);

impl Buffers {
    pub(super) fn get(&mut self, problem: &ContourProblem<'_>) -> &mut Workspace<U6, Dyn> {
        self.of(problem.dims().1.0)
    }

    /// The buffers for these row counts, made now where missing.
    pub(super) fn make(&mut self, rows: impl Iterator<Item = usize>) {
        for m in rows {
            self.of(m);
        }
    }

    fn of(&mut self, rows: usize) -> &mut Workspace<U6, Dyn> {
        if self.0.len() <= rows {
            self.0.resize(rows + 1, None);
        }
        self.0[rows].get_or_insert_with(|| Workspace::new(U6, Dyn(rows)))
    }
}
