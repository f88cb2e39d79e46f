//! Control-loop timing measurements: tick period, pose age at use, tick → last byte written.

use hdrhistogram::Histogram;
use serde::Serialize;
use std::borrow::Cow;

/// Samples are given in milliseconds and recorded in whole microseconds.
const MICROS_PER_MS: f64 = 1000.0;

/// Largest value a window tracks, microseconds (60 s); longer samples count as 60 s.
const HIGHEST_TRACKED_US: u64 = 60_000_000;

/// Significant decimal digits the histograms keep: a reported value is at most 0.1 % above the
/// recorded one (and exact below 2.048 ms).
const SIGNIFICANT_FIGURES: u8 = 3;

/// A bounded window of the newest samples (milliseconds) with nearest-rank quantiles.
///
/// The window is two HDR histograms of microseconds: `previous` holds the last completed half
/// window, `current` the samples since. When `current` fills up it becomes `previous`, so the
/// window always covers the newest samples: at least half its capacity once that many
/// arrived, never more than the capacity. Pushing is O(1) and never allocates; memory is fixed
/// when the window is made (two histograms of a few tens of KiB) whatever the capacity.
#[derive(Debug, Clone)]
pub struct Samples {
    /// Samples since the last rotation (fewer than `half`).
    current: Histogram<u32>,
    /// The last full half window (`half` samples, or empty before the first rotation).
    previous: Histogram<u32>,
    /// Samples per half window.
    half: u64,
}

/// An empty histogram of the window's range and precision.
fn histogram() -> Histogram<u32> {
    Histogram::new_with_bounds(1, HIGHEST_TRACKED_US, SIGNIFICANT_FIGURES)
        .expect("constant bounds: 1 ≤ 2 · lowest ≤ highest, 3 significant figures")
}

impl Samples {
    /// An empty window keeping at most `capacity` samples (at least 1).
    pub fn new(capacity: usize) -> Self {
        // A u32 counter per bucket cannot overflow within a half window.
        let half = capacity.max(1).div_ceil(2).min(u32::MAX as usize) as u64;
        Self {
            current: histogram(),
            previous: histogram(),
            half,
        }
    }

    /// Adds a sample, dropping the oldest half window when full; non-finite values are
    /// ignored, negative ones count as 0.
    pub fn push(&mut self, value: f64) {
        if !value.is_finite() {
            return;
        }
        // `as` saturates: negative becomes 0, and the histogram clamps above its range.
        let micros = (value * MICROS_PER_MS).round() as u64;
        self.current.saturating_record(micros);
        if self.current.len() >= self.half {
            std::mem::swap(&mut self.current, &mut self.previous);
            self.current.reset();
        }
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        (self.previous.len() + self.current.len()) as usize
    }

    /// Whether no sample is held.
    pub fn is_empty(&self) -> bool {
        self.previous.is_empty() && self.current.is_empty()
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.current.reset();
        self.previous.reset();
    }

    /// Both halves as one histogram.
    fn window(&self) -> Cow<'_, Histogram<u32>> {
        if self.previous.is_empty() {
            return Cow::Borrowed(&self.current);
        }
        let mut all = self.previous.clone();
        all.add(&self.current)
            .expect("both halves have the same range and precision");
        Cow::Owned(all)
    }

    /// The `q` quantile (0..=1, nearest rank), or `None` when empty. The value is the upper
    /// edge of the histogram bucket holding that rank (the lower edge for `q` = 0).
    pub fn quantile(&self, q: f64) -> Option<f64> {
        if self.is_empty() {
            return None;
        }
        Some(quantile_ms(&self.window(), q))
    }

    /// Summary statistics.
    pub fn summary(&self) -> SampleSummary {
        if self.is_empty() {
            return SampleSummary {
                count: 0,
                p50: None,
                p99: None,
                max: None,
            };
        }
        let window = self.window();
        SampleSummary {
            count: self.len(),
            p50: Some(quantile_ms(&window, 0.5)),
            p99: Some(quantile_ms(&window, 0.99)),
            max: Some(window.max() as f64 / MICROS_PER_MS),
        }
    }
}

impl From<SampleSummary> for crate::fleet::model::TimingView {
    fn from(s: SampleSummary) -> Self {
        Self {
            count: s.count,
            p50_ms: s.p50,
            p99_ms: s.p99,
            max_ms: s.max,
        }
    }
}

/// The `q` quantile of a non-empty histogram, milliseconds.
fn quantile_ms(histogram: &Histogram<u32>, q: f64) -> f64 {
    let q = if q.is_nan() { 0.0 } else { q.clamp(0.0, 1.0) };
    histogram.value_at_quantile(q) as f64 / MICROS_PER_MS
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

    /// Within the histogram's precision of `expected`, never below it.
    fn close(got: Option<f64>, expected: f64) -> bool {
        got.is_some_and(|v| v >= expected && v <= expected * 1.001)
    }

    #[test]
    fn quantiles_use_nearest_rank() {
        let mut s = Samples::new(1000);
        for v in 1..=100 {
            s.push(v as f64);
        }
        assert!(close(s.quantile(0.5), 50.0), "{:?}", s.quantile(0.5));
        assert!(close(s.quantile(0.99), 99.0), "{:?}", s.quantile(0.99));
        assert!(close(s.quantile(1.0), 100.0), "{:?}", s.quantile(1.0));
        assert_eq!(s.quantile(0.0), Some(1.0));
        assert!(close(s.summary().max, 100.0));
        s.push(f64::NAN);
        assert_eq!(s.len(), 100);
        assert_eq!(s.summary().count, 100);
    }

    #[test]
    fn sub_two_millisecond_samples_are_exact_to_the_microsecond() {
        let mut s = Samples::new(10);
        for v in [0.0004, 1.234, 2.047] {
            s.push(v);
        }
        assert_eq!(s.quantile(0.0), Some(0.0));
        assert_eq!(s.quantile(0.5), Some(1.234));
        assert_eq!(s.quantile(1.0), Some(2.047));
    }

    #[test]
    fn out_of_range_samples_are_clamped() {
        let mut s = Samples::new(10);
        s.push(-3.0);
        s.push(1e12);
        assert_eq!(s.quantile(0.0), Some(0.0));
        assert!(close(s.quantile(1.0), 60_000.0), "{:?}", s.quantile(1.0));
    }

    #[test]
    fn window_keeps_newest() {
        // Capacity 4: half windows of 2; after 1..=5 the window is {3, 4, 5}.
        let mut s = Samples::new(4);
        for v in [1.0, 2.0, 3.0, 4.0, 5.0] {
            s.push(v);
        }
        assert_eq!(s.len(), 3);
        assert_eq!(s.quantile(0.0), Some(3.0));
        assert_eq!(Samples::new(3).quantile(0.5), None);
        assert_eq!(Samples::new(3).summary().p99, None);
        // Capacity 1 keeps exactly the newest sample.
        let mut one = Samples::new(1);
        for v in [7.0, 8.0, 9.0] {
            one.push(v);
            assert!(one.len() <= 1);
        }
        assert_eq!(one.quantile(0.0), Some(9.0));
    }

    #[test]
    fn window_never_exceeds_capacity_and_keeps_at_least_half() {
        let mut s = Samples::new(1000);
        for k in 0..10_000 {
            s.push(f64::from(k % 97));
            assert!(s.len() <= 1000);
            if k >= 500 {
                assert!(s.len() >= 500);
            }
        }
        s.clear();
        assert!(s.is_empty());
        assert_eq!(s.summary().count, 0);
    }
}
