//! A run's records in memory bounded whatever its length: a decimated
//! series for the plots, and running totals for the summary.

use serde::{Deserialize, Serialize};
use sonoservo_control::Saturation;

use crate::runner::Record;

/// The most records a run keeps for its plots. A run of 1000 steps keeps
/// them all; a longer one keeps every 2nd, 4th, … (the stride doubles each
/// time the buffer fills) and its last: at most `TRACE_CAPACITY + 1`
/// records, about 1.6 MB.
pub const TRACE_CAPACITY: usize = 4096;

/// Running totals over every record of a run (kept or not).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Tally {
    /// Control steps.
    pub iterations: usize,
    /// Largest translational twist component, m/s.
    pub peak_linear_component: f64,
    /// Largest rotational twist component, rad/s.
    pub peak_angular_component: f64,
    /// Largest translational twist norm, m/s.
    pub peak_linear_norm: f64,
    /// Largest rotational twist norm, rad/s.
    pub peak_angular_norm: f64,
    /// Path length of the probe origin, m.
    pub path_length: f64,
    /// The first record.
    pub first: Option<Record>,
    /// The last record.
    pub last: Option<Record>,
}

impl Tally {
    /// Adds the next record.
    pub fn add(&mut self, r: &Record) {
        let (lin, ang) = (r.v.fixed_rows::<3>(0), r.v.fixed_rows::<3>(3));
        self.iterations += 1;
        self.peak_linear_component = self.peak_linear_component.max(lin.amax());
        self.peak_angular_component = self.peak_angular_component.max(ang.amax());
        self.peak_linear_norm = self.peak_linear_norm.max(lin.norm());
        self.peak_angular_norm = self.peak_angular_norm.max(ang.norm());
        if let Some(prev) = &self.last {
            self.path_length += (r.b_m_s.translation.vector - prev.b_m_s.translation.vector).norm();
        }
        self.first.get_or_insert(*r);
        self.last = Some(*r);
    }

    /// Whether every twist of the run was within `limits` (relative
    /// tolerance `rel`): each limit bounds one quantity, so the peaks
    /// decide.
    pub fn admitted_by(&self, limits: &Saturation, rel: f64) -> bool {
        limits.admits_peaks(
            [
                self.peak_linear_component,
                self.peak_angular_component,
                self.peak_linear_norm,
                self.peak_angular_norm,
            ],
            rel,
        )
    }
}

/// The kept records and the totals, filled one record at a time: a run's
/// memory stays bounded however long it is.
#[derive(Debug, Clone)]
pub struct Trace {
    kept: Vec<Record>,
    stride: usize,
    /// The totals so far.
    pub tally: Tally,
}

impl Trace {
    /// A trace for a run of at most `steps` steps (reserves no more than
    /// the capacity).
    pub fn new(steps: usize) -> Self {
        Self {
            kept: Vec::with_capacity(steps.min(TRACE_CAPACITY)),
            stride: 1,
            tally: Tally::default(),
        }
    }

    /// Adds a record (no allocation once the capacity is reached).
    pub fn push(&mut self, r: Record) {
        self.tally.add(&r);
        if !(self.tally.iterations - 1).is_multiple_of(self.stride) {
            return;
        }
        if self.kept.len() == TRACE_CAPACITY {
            // Every other record, the first kept: the stride doubles.
            let mut i = 0;
            self.kept.retain(|_| {
                i += 1;
                (i - 1) % 2 == 0
            });
            self.stride *= 2;
            if !(self.tally.iterations - 1).is_multiple_of(self.stride) {
                return;
            }
        }
        self.kept.push(r);
    }

    /// The kept records, the last one included.
    pub fn finish(mut self) -> (Vec<Record>, Tally) {
        if let Some(last) = self.tally.last
            && self.kept.last().map(|r| r.iteration) != Some(last.iteration)
        {
            self.kept.push(last);
        }
        (self.kept, self.tally)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Vector6};
    use sonoservo_features::Features;

    fn record(k: usize) -> Record {
        Record {
            iteration: k,
            time: k as f64 * 0.04,
            s: Features::zeros(),
            s_star: Features::zeros(),
            e: Vector6::zeros(),
            v: Vector6::new(0.0, 0.0, (k % 7) as f64 * 1e-3, 0.0, 0.0, 0.0),
            b_m_s: Isometry3::translation(k as f64 * 1e-3, 0.0, 0.0),
            b_m_o_estimate: Isometry3::identity(),
            estimate_translation_error: 0.0,
            estimate_rotation_error: 0.0,
            pose_translation_error: 0.0,
            pose_rotation_error: 0.0,
            l_condition: 1.0,
            estimate_residual: 0.0,
        }
    }

    #[test]
    fn a_long_run_keeps_a_bounded_evenly_spaced_series_and_exact_totals() {
        let n = 100_003;
        let mut t = Trace::new(usize::MAX);
        for k in 0..n {
            t.push(record(k));
        }
        let (kept, tally) = t.finish();
        assert!(kept.len() <= TRACE_CAPACITY + 1, "{}", kept.len());
        assert!(kept.len() > TRACE_CAPACITY / 2);
        assert_eq!(kept[0].iteration, 0);
        assert_eq!(kept.last().unwrap().iteration, n - 1);
        let stride = kept[1].iteration - kept[0].iteration;
        assert!(stride.is_power_of_two());
        assert!(
            kept[..kept.len() - 1]
                .windows(2)
                .all(|w| w[1].iteration - w[0].iteration == stride)
        );
        assert_eq!(tally.iterations, n);
        assert!((tally.path_length - (n - 1) as f64 * 1e-3).abs() < 1e-6);
        assert_eq!(tally.peak_linear_component, 6e-3);
        assert_eq!(tally.first.unwrap().iteration, 0);
        let tight = Saturation {
            max_linear_component: 5e-3,
            ..Saturation::UNLIMITED
        };
        assert!(!tally.admitted_by(&tight, 1e-9));
        assert!(tally.admitted_by(&Saturation::UNLIMITED, 0.0));
    }

    #[test]
    fn a_short_run_keeps_every_record() {
        let mut t = Trace::new(1000);
        for k in 0..1000 {
            t.push(record(k));
        }
        let (kept, tally) = t.finish();
        assert_eq!(kept.len(), 1000);
        assert!(kept.iter().enumerate().all(|(i, r)| r.iteration == i));
        assert_eq!(tally.iterations, 1000);
    }
}
