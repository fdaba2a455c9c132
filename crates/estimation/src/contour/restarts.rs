//! The contour estimator's rounds of restarts ([`crate::MultiStart`]):
//! the window solved again from the estimate turned about each of the
//! object's axes, a start that halves the cost taken.

use nalgebra::{Dyn, U6, Vector3, Vector6};
use sonoservo_geometry::pose::{rotation_from_theta_u, theta_u};

use super::{ContourProblem, OnlineContourEstimator};
use crate::lm::{LmOptions, LmReport, Workspace, minimize_in};
use crate::{EstimationError, Linearised, MultiStart};

/// `report` or the best of the starts from it, six per turn of
/// `m.angle`, `turns` of them, that costs under half its cost on
/// `problem`.
pub(super) fn best_of(
    problem: &mut ContourProblem<'_>,
    mut report: LmReport<U6>,
    m: &MultiStart,
    turns: usize,
    lm: &LmOptions,
    ws: &mut Workspace<U6, Dyn>,
) -> LmReport<U6> {
    // x = [t; θu(bRo)]: the start keeps t and turns bRo about one of the
    // object's axes, bRo·R(±j·angle·e_k), the smaller turns first.
    let x0 = report.x;
    let r0 = rotation_from_theta_u(&Vector3::new(x0[3], x0[4], x0[5]));
    for k in 0..6 * turns {
        let mut w = Vector3::zeros();
        let turn = (k / 6 + 1) as f64 * m.angle;
        w[k % 3] = if k % 6 < 3 { turn } else { -turn };
        let tu = theta_u(&(r0 * rotation_from_theta_u(&w)));
        let start = Vector6::new(x0[0], x0[1], x0[2], tu.x, tu.y, tu.z);
        // A start where the model is undefined is skipped.
        if let Ok(alt) = minimize_in(problem, start, lm, ws)
            && alt.cost < 0.5 * report.cost
        {
            report = alt;
        }
    }
    report
}

/// The stride that takes at most `most` of `len` views, spread over them.
fn spread(len: usize, most: usize) -> usize {
    len.div_ceil(most.max(1)).max(1)
}

impl OnlineContourEstimator {
    /// A round of restarts on views spread over the window (their
    /// normalisers as the update left them), its winner, if one, solved
    /// on every view and taken if that halves `report`'s cost: a round on
    /// the whole window solves it seven times.
    pub(super) fn round_on_spread(
        &mut self,
        report: LmReport<U6>,
        m: &MultiStart,
        l: &Linearised,
    ) -> Result<LmReport<U6>, EstimationError> {
        // The whole window's buffers made at the first round, not at the
        // first (rare) winner's solve.
        let _ = self.window.parts(self.points_per_view);
        let views = self.window.views();
        let mut few = ContourProblem {
            stride: spread(views.len(), l.restart_views),
            ..ContourProblem::every_view(&self.egg, views, self.points_per_view)
        };
        let ws = self.buffers.get(&few);
        let here = minimize_in(&mut few, report.x, &self.opts.lm, ws)?;
        let x_here = here.x;
        let turns = m.turns_at(views.len());
        let best = best_of(&mut few, here, m, turns, &self.opts.lm, ws);
        if best.x == x_here {
            return Ok(report);
        }
        let (views, ws) = self.window.parts(self.points_per_view);
        let mut all = ContourProblem::every_view(&self.egg, views, self.points_per_view);
        match minimize_in(&mut all, best.x, &self.opts.lm, ws) {
            Ok(alt) if alt.cost < 0.5 * report.cost => Ok(alt),
            _ => Ok(report),
        }
    }
}
