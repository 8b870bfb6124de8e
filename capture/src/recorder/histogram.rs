//! A log-linear latency histogram (the HDR idea): 32 linear sub-buckets per power of two, so
//! every recorded value is known to within 1/32 (about 3 %) of itself, in a fixed 15 KiB.

use serde::Serialize;

/// Sub-buckets per power of two (2^SUB_BITS).
const SUB_BITS: u32 = 5;
const SUB: u64 = 1 << SUB_BITS;
/// Buckets needed to cover every `u64`.
const BUCKETS: usize = ((64 - SUB_BITS + 1) as usize) * SUB as usize;

/// Counts of nanosecond latencies in log-linear buckets.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    counts: Vec<u64>,
    total: u64,
    max: u64,
}

/// Quantiles of a histogram, in milliseconds (each at most 1/32 above the true value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatencySummary {
    /// Values recorded.
    pub count: u64,
    /// Median, ms.
    pub p50_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// 99.9th percentile, ms.
    pub p999_ms: f64,
    /// Largest value, ms (exact).
    pub max_ms: f64,
}

fn bucket_of(v: u64) -> usize {
    if v < 2 * SUB {
        return v as usize;
    }
    let exp = 63 - v.leading_zeros(); // >= SUB_BITS + 1
    let shift = exp - SUB_BITS;
    ((u64::from(shift) + 1) * SUB + ((v >> shift) - SUB)) as usize
}

/// The largest value that falls in bucket `b`.
fn bucket_upper(b: usize) -> u64 {
    let b = b as u64;
    if b < 2 * SUB {
        return b;
    }
    let shift = b / SUB - 1;
    let mantissa = b % SUB + SUB;
    ((mantissa + 1) << shift).wrapping_sub(1)
}

impl LatencyHistogram {
    /// An empty histogram.
    pub fn new() -> LatencyHistogram {
        LatencyHistogram { counts: vec![0; BUCKETS], total: 0, max: 0 }
    }

    /// Records one value, ns.
    pub fn record(&mut self, ns: u64) {
        let b = bucket_of(ns).min(BUCKETS - 1);
        self.counts[b] += 1;
        self.total += 1;
        self.max = self.max.max(ns);
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// The `q`-quantile (0..=1), ns: the upper bound of the bucket holding the value of rank
    /// `ceil(q * count)`, never above the maximum; 0 when empty.
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return bucket_upper(b).min(self.max);
            }
        }
        self.max
    }

    /// p50, p99, p99.9 and max in ms.
    pub fn summary(&self) -> LatencySummary {
        let ms = |ns: u64| ns as f64 / 1e6;
        LatencySummary {
            count: self.total,
            p50_ms: ms(self.quantile_ns(0.50)),
            p99_ms: ms(self.quantile_ns(0.99)),
            p999_ms: ms(self.quantile_ns(0.999)),
            max_ms: ms(self.max),
        }
    }
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_contiguous_and_cover_their_values() {
        let mut prev_upper: Option<u64> = None;
        for b in 0..BUCKETS {
            let upper = bucket_upper(b);
            if let Some(p) = prev_upper {
                assert!(upper > p, "bucket {b}");
            }
            assert_eq!(bucket_of(upper), b, "upper bound of bucket {b}");
            prev_upper = Some(upper);
            if upper == u64::MAX {
                break;
            }
        }
        assert_eq!(bucket_of(u64::MAX), BUCKETS - 1);
    }

    #[test]
    fn quantiles_within_one_thirty_second_of_exact() {
        // A skewed sample: exact quantiles from sorting, compared with the histogram's.
        let mut values: Vec<u64> =
            (1..=20_000u64).map(|i| (i * i * 37) % 9_000_001 + 1000).collect();
        let mut h = LatencyHistogram::new();
        for &v in &values {
            h.record(v);
        }
        values.sort_unstable();
        for q in [0.5, 0.9, 0.99, 0.999] {
            let rank = (q * values.len() as f64).ceil() as usize;
            let exact = values[rank - 1] as f64;
            let got = h.quantile_ns(q) as f64;
            assert!(got >= exact && got <= exact * (1.0 + 1.0 / 32.0), "q={q}: {got} vs {exact}");
        }
        assert_eq!(h.quantile_ns(1.0), *values.last().unwrap());
        assert_eq!(LatencyHistogram::new().quantile_ns(0.5), 0);
    }
}
