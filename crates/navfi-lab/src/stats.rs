//! Statistics of campaigns: intervals for proportions and means, paired tests, sample sizes.
//! See ../shared/spec/statistics.md for why these.

use serde::Serialize;

/// An estimate with a confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    /// The point estimate.
    pub estimate: f64,
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
    /// Observations behind it.
    pub n: u64,
}

/// A p-value as a reader expects it: two decimals from 0.1 (`1.0`, `0.35`), one
/// significant digit down to 0.001 (`0.003`), then scientific with two (`2.7e-146`).
pub fn p_value_text(p: f64) -> String {
    if !p.is_finite() {
        return format!("{p}");
    }
    if p >= 0.1 {
        let text = format!("{p:.2}");
        let text = text.trim_end_matches('0');
        if text.ends_with('.') {
            format!("{text}0")
        } else {
            text.to_string()
        }
    } else if p >= 0.001 {
        let decimals = (-p.log10().floor()) as usize;
        format!("{p:.decimals$}")
    } else {
        format!("{p:.1e}")
    }
}

impl Interval {
    /// Half the width.
    pub fn half_width(&self) -> f64 {
        (self.high - self.low) / 2.0
    }
}

/// The two-sided standard normal quantile for `confidence` (e.g. 1.96 for 0.95).
pub fn z_for(confidence: f64) -> f64 {
    normal_quantile(0.5 + confidence / 2.0)
}

/// The standard normal quantile function (Acklam's rational approximation: relative error
/// below 1.2e-9 over (0, 1)).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let low = 0.02425;
    if p < low {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - low {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

/// The Wilson score interval of `successes` out of `n` at `confidence`. With n = 0 the
/// interval is [0, 1] around 0.
pub fn wilson(successes: u64, n: u64, confidence: f64) -> Interval {
    if n == 0 {
        return Interval {
            estimate: 0.0,
            low: 0.0,
            high: 1.0,
            n,
        };
    }
    let z = z_for(confidence);
    let (k, n_f) = (successes as f64, n as f64);
    let p = k / n_f;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n_f)) / (1.0 + z2 / n_f);
    let half = z / (1.0 + z2 / n_f) * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt();
    // At k = 0 and k = n the bounds are exactly 0 and 1; say so rather than round near them.
    let low = if successes == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let high = if successes == n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    Interval {
        estimate: p,
        low,
        high,
        n,
    }
}

/// Resamples of [`bootstrap_mean_interval`]: enough that the interval's ends move by well
/// under a hundredth of their width from one seed to another.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// The mean of `values` (non-negative and skewed, as Mean Safe Flight is: most flights
/// short, a few to the cap) with a BCa bootstrap interval at `confidence` (Efron 1987:
/// percentiles of the resampled means, corrected for their bias and for the skew by the
/// jackknife's acceleration), from [`BOOTSTRAP_RESAMPLES`] resamples drawn from a stream
/// seeded by the values themselves, so a report is reproducible. Its ends are resampled
/// means, so never below the smallest value: a distance's interval never goes below 0.
/// NaN values are left out; with fewer than 2 values, or all equal, the interval is the
/// estimate itself.
pub fn bootstrap_mean_interval(values: &[f64], confidence: f64) -> Interval {
    let seed = values.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, v| {
        (h ^ v.to_bits()).wrapping_mul(0x100_0000_01b3)
    });
    bootstrap_mean_interval_with(values, confidence, BOOTSTRAP_RESAMPLES, seed)
}

/// [`bootstrap_mean_interval`] with `resamples` resamples from the stream of `seed`.
pub fn bootstrap_mean_interval_with(
    values: &[f64],
    confidence: f64,
    resamples: usize,
    seed: u64,
) -> Interval {
    use rand::RngExt;
    let finite: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    let n = finite.len();
    let sum: f64 = finite.iter().sum();
    let mean = sum / n as f64;
    let point = |v| Interval {
        estimate: v,
        low: v,
        high: v,
        n: n as u64,
    };
    if n < 2 || finite.iter().all(|&v| v == finite[0]) || resamples == 0 {
        return point(if n == 0 { f64::NAN } else { mean });
    }
    let mut rng = navfi_core::TrialSeed::from_value(seed).stream("bootstrap");
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| (0..n).map(|_| finite[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    // Bias correction: where the estimate falls among the resampled means.
    let below = means.iter().filter(|&&m| m < mean).count() as f64;
    let equal = means.iter().filter(|&&m| m == mean).count() as f64;
    let b = resamples as f64;
    let share = ((below + equal / 2.0) / b).clamp(0.5 / b, 1.0 - 0.5 / b);
    let z0 = normal_quantile(share);
    // Acceleration: the skew of the jackknife means.
    let (mut squares, mut cubes) = (0.0, 0.0);
    for &v in &finite {
        let jackknife = (sum - v) / (n - 1) as f64;
        let d = mean - jackknife;
        squares += d * d;
        cubes += d * d * d;
    }
    let a = if squares > 0.0 {
        cubes / (6.0 * squares.powf(1.5))
    } else {
        0.0
    };
    let end = |z: f64| {
        let adjusted = normal_cdf(z0 + (z0 + z) / (1.0 - a * (z0 + z)));
        let rank = (adjusted * (b - 1.0)).round().clamp(0.0, b - 1.0) as usize;
        means[rank]
    };
    let z = normal_quantile(0.5 + confidence / 2.0);
    Interval {
        estimate: mean,
        low: end(-z),
        high: end(z),
        n: n as u64,
    }
}

/// The standard normal distribution function, to about 1e-7 (Abramowitz and Stegun 7.1.26
/// for erf, on the absolute value, with its symmetry).
pub fn normal_cdf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs() / std::f64::consts::SQRT_2);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * (-(x * x) / 2.0).exp();
    if x >= 0.0 {
        0.5 * (1.0 + erf)
    } else {
        0.5 * (1.0 - erf)
    }
}

impl Interval {
    /// The interval with its ends inside the metric's domain `[low, high]` (a t interval of
    /// a non-negative count can reach below 0, one of a fraction above 1; the estimate, a
    /// mean of values in the domain, is already inside).
    pub fn within(self, low: f64, high: f64) -> Self {
        Self {
            low: self.low.clamp(low, high),
            high: self.high.clamp(low, high),
            ..self
        }
    }
}

/// The mean of `values` with a Student-t interval at `confidence` (the t quantile by the
/// Cornish-Fisher expansion in 1/df, good to about 1e-3 from df = 3). NaN values are left
/// out; with fewer than 2 values the interval is the estimate itself.
pub fn mean_interval(values: &[f64], confidence: f64) -> Interval {
    let finite: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    let n = finite.len() as u64;
    if n == 0 {
        return Interval {
            estimate: f64::NAN,
            low: f64::NAN,
            high: f64::NAN,
            n,
        };
    }
    let mean = finite.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return Interval {
            estimate: mean,
            low: mean,
            high: mean,
            n,
        };
    }
    let variance = finite.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let half = t_quantile(0.5 + confidence / 2.0, (n - 1) as f64) * (variance / n as f64).sqrt();
    Interval {
        estimate: mean,
        low: mean - half,
        high: mean + half,
        n,
    }
}

/// Student-t quantile, Cornish-Fisher expansion around the normal one.
pub fn t_quantile(p: f64, df: f64) -> f64 {
    let z = normal_quantile(p);
    let (z3, z5, z7) = (z.powi(3), z.powi(5), z.powi(7));
    z + (z3 + z) / (4.0 * df)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * df * df)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * df.powi(3))
}

/// McNemar's exact test of paired successes: `only_first` pairs where only the first
/// succeeded, `only_second` where only the second did. The two-sided p-value of the
/// binomial test of the discordant pairs against 1/2.
pub fn mcnemar(only_first: u64, only_second: u64) -> f64 {
    let n = only_first + only_second;
    if n == 0 {
        return 1.0;
    }
    let k = only_first.min(only_second);
    // log C(n, i) - n ln 2, summed for i in 0..=k, in log space.
    let ln_half_n = -(n as f64) * std::f64::consts::LN_2;
    let mut ln_choose = 0.0f64;
    let mut total = 0.0f64;
    for i in 0..=k {
        if i > 0 {
            ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        total += (ln_choose + ln_half_n).exp();
    }
    (2.0 * total).min(1.0)
}

/// Leveugle et al.'s statistical fault injection sample size for margin `margin` at
/// `confidence` over a fault population of `population` (None: infinite), worst case
/// p = 0.5, rounded up.
pub fn leveugle_sample_size(margin: f64, confidence: f64, population: Option<u64>) -> u64 {
    let t = z_for(confidence);
    let spread = t * t * 0.25;
    let n = match population {
        Some(big_n) => {
            let big_n = big_n as f64;
            big_n * spread / (margin * margin * (big_n - 1.0) + spread)
        }
        None => spread / (margin * margin),
    };
    // Round up, but not over float noise just above an integer.
    (n - 1e-9).ceil() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p_values_read_as_written_in_papers() {
        assert_eq!(p_value_text(1.0), "1.0");
        assert_eq!(p_value_text(0.35), "0.35");
        assert_eq!(p_value_text(0.5), "0.5");
        assert_eq!(p_value_text(0.003), "0.003");
        assert_eq!(p_value_text(0.0123), "0.01");
        assert_eq!(p_value_text(2.7e-146), "2.7e-146");
    }

    #[test]
    fn normal_quantiles_are_right() {
        assert!((z_for(0.95) - 1.959963984540054).abs() < 1e-8);
        assert!((z_for(0.99) - 2.5758293035489).abs() < 1e-8);
        assert!((normal_quantile(0.5)).abs() < 1e-12);
        assert!((normal_quantile(0.001) + 3.090232306167814).abs() < 1e-8);
    }

    #[test]
    fn wilson_matches_worked_values() {
        let i = wilson(50, 100, 0.95);
        assert!(
            (i.low - 0.4038).abs() < 1e-4 && (i.high - 0.5962).abs() < 1e-4,
            "{i:?}"
        );
        let all = wilson(1000, 1000, 0.95);
        assert_eq!(all.high, 1.0);
        assert!((all.low - 0.99617).abs() < 1e-4, "{all:?}");
        assert_eq!(wilson(0, 0, 0.95).high, 1.0);
        // The paper's claim checked: 1,000 trials at p = 0.5 give about +-3.1%.
        assert!((wilson(500, 1000, 0.95).half_width() - 0.031).abs() < 0.001);
    }

    #[test]
    fn t_intervals_match_tables() {
        assert!((t_quantile(0.975, 10.0) - 2.228).abs() < 2e-3);
        assert!((t_quantile(0.975, 30.0) - 2.042).abs() < 1e-3);
        let i = mean_interval(
            &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0],
            0.95,
        );
        assert_eq!(i.estimate, 6.0);
        // sd = 3.3166, se = 1, t(0.975, 10) = 2.228
        assert!((i.half_width() - 2.228).abs() < 5e-3, "{i:?}");
    }

    #[test]
    fn the_normal_cdf_inverts_the_quantile() {
        for p in [0.001, 0.025, 0.2, 0.5, 0.8, 0.975, 0.999] {
            assert!((normal_cdf(normal_quantile(p)) - p).abs() < 1e-6, "{p}");
        }
    }

    #[test]
    fn the_bootstrap_interval_covers_a_skewed_mean_and_stays_non_negative() {
        use rand::RngExt;
        // Exponential flights (skewness 2, mean 1, the shape of Mean Safe Flight): 2,000
        // simulated campaigns of 100 trials each, each interval from its own resamples.
        let (campaigns, trials, mean) = (2000, 100, 1.0);
        let mut rng = navfi_core::TrialSeed::from_value(7).stream("coverage");
        let mut covered = 0;
        for c in 0..campaigns {
            let sample: Vec<f64> = (0..trials)
                .map(|_| -mean * (1.0 - rng.random::<f64>()).ln())
                .collect();
            let i = bootstrap_mean_interval_with(&sample, 0.95, 600, c);
            assert!(i.low >= 0.0 && i.low <= i.estimate && i.estimate <= i.high);
            covered += (i.low <= mean && mean <= i.high) as u32;
        }
        let coverage = covered as f64 / campaigns as f64;
        // Measured 0.9305 (BCa under-covers a little at this n on so skewed a sample; a
        // Student t interval does about the same, with ends below 0 at small n).
        assert!((0.92..=0.97).contains(&coverage), "coverage {coverage}");
        // Reproducible from the values alone; degenerate samples give the estimate.
        let sample = [0.5, 3.0, 0.2, 12.0];
        assert_eq!(
            bootstrap_mean_interval(&sample, 0.95),
            bootstrap_mean_interval(&sample, 0.95)
        );
        let flat = bootstrap_mean_interval(&[2.0, 2.0, 2.0], 0.95);
        assert_eq!((flat.low, flat.estimate, flat.high), (2.0, 2.0, 2.0));
    }

    #[test]
    fn mcnemar_exact_values() {
        assert_eq!(mcnemar(0, 0), 1.0);
        // 10 vs 0 discordant: 2 * 0.5^10
        assert!((mcnemar(10, 0) - 2.0 / 1024.0).abs() < 1e-12);
        // 5 vs 5: p = 1
        assert_eq!(mcnemar(5, 5), 1.0);
        // 3 vs 12: 2 * P(X <= 3 | n = 15) = 2 * 576 / 32768
        assert!((mcnemar(3, 12) - 2.0 * 576.0 / 32768.0).abs() < 1e-12);
    }

    #[test]
    fn leveugle_sizes_from_the_spec() {
        assert_eq!(leveugle_sample_size(0.01, 0.95, None), 9604);
        assert_eq!(leveugle_sample_size(0.01, 0.95, Some(1600)), 1372);
        assert_eq!(leveugle_sample_size(0.05, 0.95, None), 385);
    }
}
