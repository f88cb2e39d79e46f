//! Control-loop timing measurements: tick period, pose age at use, tick → last byte written.

use serde::Serialize;
use std::collections::VecDeque;

/// A bounded window of samples (the newest `capacity` kept) with percentiles.
#[derive(Debug, Clone)]
pub struct Samples {
    values: VecDeque<f64>,
    capacity: usize,
}

impl Samples {
    /// An empty window keeping at most `capacity` samples (at least 1).
    pub fn new(capacity: usize) -> Self {
        Self {
            values: VecDeque::with_capacity(capacity.clamp(1, 4096)),
            capacity: capacity.max(1),
        }
    }

    /// Adds a sample, dropping the oldest when full; non-finite values are ignored.
    pub fn push(&mut self, value: f64) {
        if !value.is_finite() {
            return;
        }
        if self.values.len() == self.capacity {
            self.values.pop_front();
        }
        self.values.push_back(value);
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether no sample is held.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.values.clear();
    }

    /// The `q` quantile (0..=1, nearest rank), or `None` when empty.
    pub fn quantile(&self, q: f64) -> Option<f64> {
        crate::stats::quantile(self.values.iter().copied(), q)
    }

    /// Summary statistics.
    pub fn summary(&self) -> SampleSummary {
        SampleSummary {
            count: self.values.len(),
            p50: self.quantile(0.5),
            p99: self.quantile(0.99),
            max: self.values.iter().copied().reduce(f64::max),
        }
    }
}

/// Count, median, 99th percentile and maximum of a sample window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SampleSummary {
    /// Number of samples.
    pub count: usize,
    /// Median.
    pub p50: Option<f64>,
    /// 99th percentile.
    pub p99: Option<f64>,
    /// Maximum.
    pub max: Option<f64>,
}

/// The control loop's timing windows, in milliseconds.
#[derive(Debug, Clone)]
pub struct LoopMetrics {
    /// Measured time between consecutive tick starts.
    pub tick_period_ms: Samples,
    /// Age of each pose the controller used (now − frame capture instant).
    pub pose_age_at_use_ms: Samples,
    /// Tick start → last byte of that tick's commands written, per tick (max over robots).
    pub tick_to_write_ms: Samples,
}

impl LoopMetrics {
    /// Empty windows of `capacity` samples each.
    pub fn new(capacity: usize) -> Self {
        Self {
            tick_period_ms: Samples::new(capacity),
            pose_age_at_use_ms: Samples::new(capacity),
            tick_to_write_ms: Samples::new(capacity),
        }
    }

    /// Forgets every sample (e.g. after a warm-up).
    pub fn clear(&mut self) {
        self.tick_period_ms.clear();
        self.pose_age_at_use_ms.clear();
        self.tick_to_write_ms.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_use_nearest_rank() {
        let mut s = Samples::new(1000);
        for v in 1..=100 {
            s.push(v as f64);
        }
        assert_eq!(s.quantile(0.5), Some(50.0));
        assert_eq!(s.quantile(0.99), Some(99.0));
        assert_eq!(s.quantile(1.0), Some(100.0));
        assert_eq!(s.summary().max, Some(100.0));
        s.push(f64::NAN);
        assert_eq!(s.len(), 100);
    }

    #[test]
    fn window_keeps_newest() {
        let mut s = Samples::new(3);
        for v in [1.0, 2.0, 3.0, 4.0] {
            s.push(v);
        }
        assert_eq!(s.quantile(0.0), Some(2.0));
        assert_eq!(Samples::new(3).quantile(0.5), None);
    }
}
