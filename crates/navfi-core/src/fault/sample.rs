//! Sampling fault positions among `total` selected bits in O(faults), in increasing order.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, Exp1};

/// Increasing, distinct positions in `0..total`.
pub(crate) enum Positions {
    /// Each position independently with probability `p`: the gaps between hits are
    /// geometric, drawn as `floor(E / lambda)` with `E ~ Exp(1)` and `lambda = -ln(1 - p)`,
    /// which is exactly Geometric(p). One exponential draw per fault, nothing per bit, and
    /// the count is Binomial(total, p) by construction.
    Bernoulli {
        next: u64,
        total: u64,
        inverse_lambda: f64,
    },
    /// Every position in `next..total`.
    Every { next: u64, total: u64 },
    /// A sorted list (exact counts).
    Listed(std::vec::IntoIter<u64>),
}

impl Positions {
    /// Each of `total` positions with probability `p` (in [0, 1]).
    pub(crate) fn bernoulli<R: Rng + ?Sized>(total: u64, p: f64, rng: &mut R) -> Self {
        if p >= 1.0 {
            return Self::Every { next: 0, total };
        }
        if p <= 0.0 || total == 0 {
            return Self::Listed(Vec::new().into_iter());
        }
        let inverse_lambda = 1.0 / -(-p).ln_1p();
        let mut positions = Self::Bernoulli {
            next: 0,
            total,
            inverse_lambda,
        };
        positions.skip_gap(rng);
        positions
    }

    /// Exactly `count` distinct positions out of `total`, every such set equally likely.
    /// `count <= total` is the caller's to check.
    pub(crate) fn exact<R: Rng + ?Sized>(total: u64, count: u64, rng: &mut R) -> Self {
        debug_assert!(count <= total);
        if count == total {
            return Self::Every { next: 0, total };
        }
        // Past half, draw the positions left out: O(total) either way, but never a long
        // coupon-collector tail of rejections.
        if count > total / 2 {
            let left_out = distinct_sorted(total, total - count, rng);
            let mut kept = Vec::with_capacity(count as usize);
            let mut skip = left_out.iter().peekable();
            for position in 0..total {
                if skip.peek() == Some(&&position) {
                    skip.next();
                } else {
                    kept.push(position);
                }
            }
            return Self::Listed(kept.into_iter());
        }
        Self::Listed(distinct_sorted(total, count, rng).into_iter())
    }

    /// Expected number of positions, to size the fault list once.
    pub(crate) fn expected(&self) -> usize {
        match self {
            Self::Bernoulli {
                next,
                total,
                inverse_lambda,
            } => {
                let p = -(-1.0 / inverse_lambda).exp_m1();
                let mean = (total - next) as f64 * p;
                (mean + 6.0 * mean.sqrt() + 1.0) as usize
            }
            Self::Every { next, total } => (total - next) as usize,
            Self::Listed(list) => list.len(),
        }
    }

    /// The next position, drawing from `rng` only for Bernoulli gaps.
    #[inline]
    pub(crate) fn next<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Option<u64> {
        match self {
            Self::Bernoulli { next, total, .. } => {
                if *next >= *total {
                    return None;
                }
                let hit = *next;
                *next += 1;
                self.skip_gap(rng);
                Some(hit)
            }
            Self::Every { next, total } => {
                if *next >= *total {
                    return None;
                }
                *next += 1;
                Some(*next - 1)
            }
            Self::Listed(list) => list.next(),
        }
    }

    /// Advances `next` past a geometric run of misses (or to `total` when it runs off).
    #[inline]
    fn skip_gap<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        if let Self::Bernoulli {
            next,
            total,
            inverse_lambda,
        } = self
        {
            let exponential: f64 = Exp1.sample(rng);
            let gap = (exponential * *inverse_lambda).floor();
            let remaining = (*total - *next) as f64;
            *next = if gap >= remaining {
                *total
            } else {
                *next + gap as u64
            };
        }
    }
}

/// `count` distinct uniform positions in `0..total`, sorted: draw, sort, drop repeats, and
/// draw again for the ones dropped. The result is uniform over sets, by symmetry.
fn distinct_sorted<R: Rng + ?Sized>(total: u64, count: u64, rng: &mut R) -> Vec<u64> {
    let mut positions: Vec<u64> = Vec::with_capacity(count as usize);
    while (positions.len() as u64) < count {
        let missing = count - positions.len() as u64;
        positions.extend((0..missing).map(|_| rng.random_range(0..total)));
        positions.sort_unstable();
        positions.dedup();
    }
    positions
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn collect(mut positions: Positions, rng: &mut Xoshiro256PlusPlus) -> Vec<u64> {
        let mut out = Vec::new();
        while let Some(p) = positions.next(rng) {
            out.push(p);
        }
        out
    }

    #[test]
    fn exact_counts_are_distinct_sorted_and_in_range() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        for (total, count) in [
            (10, 0),
            (10, 3),
            (10, 6),
            (10, 10),
            (1000, 999),
            (1 << 40, 50),
        ] {
            let got = collect(Positions::exact(total, count, &mut rng), &mut rng);
            assert_eq!(got.len() as u64, count, "{total} {count}");
            assert!(got.windows(2).all(|w| w[0] < w[1]));
            assert!(got.iter().all(|&p| p < total));
        }
    }

    #[test]
    fn rates_zero_and_one_are_none_and_all() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
        assert!(collect(Positions::bernoulli(100, 0.0, &mut rng), &mut rng).is_empty());
        let all = collect(Positions::bernoulli(100, 1.0, &mut rng), &mut rng);
        assert_eq!(all, (0..100).collect::<Vec<_>>());
    }

    #[test]
    fn every_position_is_hit_about_equally_often() {
        // 20 positions at p = 0.3, 20,000 runs: each count ~ Binomial(20000, 0.3),
        // sd ~ 65, so 6 sd = 390.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let mut hits = [0u32; 20];
        for _ in 0..20_000 {
            for p in collect(Positions::bernoulli(20, 0.3, &mut rng), &mut rng) {
                hits[p as usize] += 1;
            }
        }
        for (position, &h) in hits.iter().enumerate() {
            assert!((h as i64 - 6000).abs() < 390, "position {position}: {h}");
        }
    }
}
