//! Loop timing statistics in fixed memory: the period's mean, the jitter's median, 99th
//! percentile and maximum from a histogram of 10 µs bins (the last bin collects everything above
//! 100 ms), overruns and the mean busy time.

use super::api::LoopTiming;

/// Width of one jitter bin, µs.
const BIN_US: f64 = 10.0;
/// Number of bins (0–100 ms).
const BINS: usize = 10_000;

/// Accumulated timing of a fixed-rate loop.
#[derive(Debug, Clone)]
pub struct TimingStats {
    rate_hz: f64,
    ticks: u64,
    first_start_s: Option<f64>,
    last_start_s: f64,
    jitter_hist: Vec<u32>,
    jitter_max_us: f64,
    overruns: u64,
    busy_sum_us: f64,
}

impl TimingStats {
    /// Empty statistics of a loop at `rate_hz`.
    pub fn new(rate_hz: f64) -> Self {
        Self {
            rate_hz,
            ticks: 0,
            first_start_s: None,
            last_start_s: 0.0,
            jitter_hist: vec![0; BINS],
            jitter_max_us: 0.0,
            overruns: 0,
            busy_sum_us: 0.0,
        }
    }

    /// One tick that started at `start_s` (any monotonic origin), `late_s` after it was due, and
    /// did `busy_s` of work.
    pub fn record(&mut self, start_s: f64, late_s: f64, busy_s: f64) {
        self.ticks += 1;
        if self.first_start_s.is_none() {
            self.first_start_s = Some(start_s);
        }
        self.last_start_s = start_s;
        let late_us = (late_s * 1e6).max(0.0);
        let bin = ((late_us / BIN_US) as usize).min(BINS - 1);
        self.jitter_hist[bin] = self.jitter_hist[bin].saturating_add(1);
        self.jitter_max_us = self.jitter_max_us.max(late_us);
        if self.rate_hz > 0.0 && late_s > 0.5 / self.rate_hz {
            self.overruns += 1;
        }
        self.busy_sum_us += busy_s * 1e6;
    }

    fn percentile_us(&self, p: f64) -> f64 {
        let total: u64 = self.jitter_hist.iter().map(|&c| u64::from(c)).sum();
        if total == 0 {
            return 0.0;
        }
        let rank = ((p * total as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &c) in self.jitter_hist.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                // The bin's upper edge, capped by the true maximum.
                return ((i as f64 + 1.0) * BIN_US).min(self.jitter_max_us);
            }
        }
        self.jitter_max_us
    }

    /// The statistics as the status report shows them.
    pub fn report(&self) -> LoopTiming {
        let period_mean_ms = match self.first_start_s {
            Some(first) if self.ticks > 1 => {
                (self.last_start_s - first) / (self.ticks - 1) as f64 * 1e3
            }
            _ => 0.0,
        };
        LoopTiming {
            rate_hz: self.rate_hz,
            ticks: self.ticks,
            period_mean_ms,
            jitter_p50_us: self.percentile_us(0.5),
            jitter_p99_us: self.percentile_us(0.99),
            jitter_max_us: self.jitter_max_us,
            overruns: self.overruns,
            busy_mean_us: if self.ticks > 0 {
                self.busy_sum_us / self.ticks as f64
            } else {
                0.0
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_mean_and_overruns() {
        let mut t = TimingStats::new(100.0);
        for i in 0..100 {
            let late = if i == 99 { 0.008 } else { 0.000_05 };
            t.record(i as f64 * 0.01, late, 0.001);
        }
        let r = t.report();
        assert_eq!(r.ticks, 100);
        assert!((r.period_mean_ms - 10.0).abs() < 1e-9);
        assert!(
            (r.jitter_p50_us - 50.0).abs() < 10.0 + 1e-9,
            "{}",
            r.jitter_p50_us
        );
        assert!(r.jitter_p99_us <= 60.0);
        assert!((r.jitter_max_us - 8000.0).abs() < 1e-6);
        assert_eq!(r.overruns, 1);
        assert!((r.busy_mean_us - 1000.0).abs() < 1e-6);
    }
}
