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
