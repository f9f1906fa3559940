//! Latency summaries: percentiles of a set of samples, in µs.

use serde::Serialize;

/// p50/p99/p99.9/max (and min, mean, count) of one measurement, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Summary {
    pub n: u64,
    pub min: f64,
    pub mean: f64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

/// The value at quantile `q` of sorted `v` by the nearest-rank rule: the smallest value with at
/// least a fraction `q` of the samples at or below it (so p99.9 of 1000 samples is the 999th).
pub fn nearest_rank(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = (q * sorted.len() as f64).ceil().max(1.0) as usize;
    sorted[rank.min(sorted.len()) - 1]
}

impl Summary {
    /// Summary of samples in ns (reported in µs). Sorts `ns` in place.
    pub fn from_ns(ns: &mut [u64]) -> Summary {
        if ns.is_empty() {
            return Summary::default();
        }
        ns.sort_unstable();
        let us = |v: u64| v as f64 / 1e3;
        let sum: u128 = ns.iter().map(|&v| v as u128).sum();
        Summary {
            n: ns.len() as u64,
            min: us(ns[0]),
            mean: sum as f64 / ns.len() as f64 / 1e3,
            p50: us(nearest_rank(ns, 0.5)),
            p99: us(nearest_rank(ns, 0.99)),
            p999: us(nearest_rank(ns, 0.999)),
            max: us(ns[ns.len() - 1]),
        }
    }

    /// Summary of a histogram with 1 µs buckets: `counts[i]` samples of i µs, plus `overflow`
    /// samples beyond the last bucket (counted at `max_us`). `max_us` is the true maximum.
    pub fn from_us_histogram(counts: &[u64], overflow: u64, min_us: f64, mean_us: f64, max_us: f64) -> Summary {
        let n: u64 = counts.iter().sum::<u64>() + overflow;
        if n == 0 {
            return Summary::default();
        }
        let at = |q: f64| -> f64 {
            let rank = ((q * n as f64).ceil() as u64).max(1);
            let mut seen = 0;
            for (i, c) in counts.iter().enumerate() {
                seen += c;
                if seen >= rank {
                    return i as f64;
                }
            }
            max_us
        };
        Summary { n, min: min_us, mean: mean_us, p50: at(0.5), p99: at(0.99), p999: at(0.999), max: max_us }
    }

    /// This summary with `offset` µs subtracted from every statistic (e.g. a nominal period).
    pub fn minus(&self, offset: f64) -> Summary {
        Summary {
            n: self.n,
            min: self.min - offset,
            mean: self.mean - offset,
            p50: self.p50 - offset,
            p99: self.p99 - offset,
            p999: self.p999 - offset,
            max: self.max - offset,
        }
    }
}

/// a / b, or NaN when b is not positive (serialised as null by serde_json).
pub fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        a / b
    } else {
        f64::NAN
    }
}

/// The median of a few values (the runs of a repeated measurement); NaN for none.
pub fn median(v: &[f64]) -> f64 {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_by_hand() {
        let v: Vec<u64> = (1..=1000).collect();
        assert_eq!(nearest_rank(&v, 0.5), 500);
        assert_eq!(nearest_rank(&v, 0.99), 990);
        assert_eq!(nearest_rank(&v, 0.999), 999);
        assert_eq!(nearest_rank(&v, 1.0), 1000);
        assert_eq!(nearest_rank(&[7], 0.999), 7);
        assert_eq!(nearest_rank(&[], 0.5), 0);
    }

    #[test]
    fn summary_of_ns_in_us() {
        let mut v: Vec<u64> = (1..=1000).rev().map(|i| i * 1000).collect();
        let s = Summary::from_ns(&mut v);
        assert_eq!((s.n, s.min, s.p50, s.p99, s.p999, s.max), (1000, 1.0, 500.0, 990.0, 999.0, 1000.0));
        assert!((s.mean - 500.5).abs() < 1e-9);
        assert_eq!(Summary::from_ns(&mut []), Summary::default());
    }

    #[test]
    fn histogram_percentiles() {
        // 900 samples at 2 µs, 90 at 5 µs, 9 at 10 µs, 1 overflow (max 50 µs)
        let mut h = vec![0u64; 20];
        h[2] = 900;
        h[5] = 90;
        h[10] = 9;
        let s = Summary::from_us_histogram(&h, 1, 2.0, 2.5, 50.0);
        assert_eq!((s.n, s.p50, s.p99, s.p999, s.max), (1000, 2.0, 5.0, 10.0, 50.0));
        // the overflow is the p99.9 sample when the buckets hold fewer
        h[10] = 8;
        let s = Summary::from_us_histogram(&h, 2, 2.0, 2.5, 50.0);
        assert_eq!(s.p999, 50.0);
    }

    #[test]
    fn ratio_median_and_offset() {
        assert_eq!(ratio(3.0, 2.0), 1.5);
        assert!(ratio(1.0, 0.0).is_nan());
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
        let s = Summary { n: 1, min: 999.0, mean: 1000.0, p50: 1000.0, p99: 1010.0, p999: 1020.0, max: 1100.0 };
        assert_eq!(s.minus(1000.0).p999, 20.0);
    }
}
