//! Sampling fault positions among `total` selected bits in O(faults), in increasing order.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, Exp1};

/// Calls `hit` with each of `total` positions independently with probability `p` (in
/// [0, 1]), in increasing order.
///
/// The gaps between hits are geometric, drawn as `floor(E / lambda)` with `E ~ Exp(1)` and
/// `lambda = -ln(1 - p)`, which is exactly Geometric(p): one exponential draw per fault,
/// nothing per bit, and the count is Binomial(total, p) by construction.
#[inline]
pub(crate) fn bernoulli<R: Rng + ?Sized>(
    total: u64,
    p: f64,
    rng: &mut R,
    mut hit: impl FnMut(u64),
) {
    if p >= 1.0 {
        (0..total).for_each(hit);
        return;
    }
    if p <= 0.0 {
        return;
    }
    let inverse_lambda = 1.0 / -(-p).ln_1p();
    let mut next = 0u64;
    loop {
        let exponential: f64 = Exp1.sample(rng);
        let gap = exponential * inverse_lambda;
        // Compared as f64 first, so that the cast (truncation: floor, as the gap is
        // non-negative) is always in range. Through i64, which x86-64 converts in one
        // instruction (u64 takes several); totals are far below 2^53.
        if gap >= (total - next) as i64 as f64 {
            return;
        }
        next += gap as i64 as u64;
        hit(next);
        next += 1;
    }
}

/// The number of hits [`bernoulli`] is unlikely to exceed (mean + 6 sd + 1), to size a
/// fault list once.
pub(crate) fn bernoulli_capacity(total: u64, p: f64) -> usize {
    let mean = total as f64 * p.clamp(0.0, 1.0);
    (mean + 6.0 * mean.sqrt() + 1.0).min(total as f64) as usize
}

/// Exactly `count` distinct positions out of `total` (`count <= total` is the caller's to
/// check), in increasing order, every such set equally likely.
pub(crate) fn exact<R: Rng + ?Sized>(total: u64, count: u64, rng: &mut R) -> Vec<u64> {
    debug_assert!(count <= total);
    // Past half, draw the positions left out: O(total) either way, but never a long
    // coupon-collector tail of rejections.
    if count > total / 2 {
        let left_out = distinct_sorted(total, total - count, rng);
        let mut skip = left_out.iter().peekable();
        return (0..total)
            .filter(|position| {
                let drop = skip.peek() == Some(&position);
                if drop {
                    skip.next();
                }
                !drop
            })
            .collect();
    }
    distinct_sorted(total, count, rng)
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

    fn exact_list(total: u64, count: u64, rng: &mut Xoshiro256PlusPlus) -> Vec<u64> {
        exact(total, count, rng)
    }

    fn bernoulli_list(total: u64, p: f64, rng: &mut Xoshiro256PlusPlus) -> Vec<u64> {
        let mut out = Vec::new();
        bernoulli(total, p, rng, |position| out.push(position));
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
            let got = exact_list(total, count, &mut rng);
            assert_eq!(got.len() as u64, count, "{total} {count}");
            assert!(got.windows(2).all(|w| w[0] < w[1]));
            assert!(got.iter().all(|&p| p < total));
        }
    }

    #[test]
    fn rates_zero_and_one_are_none_and_all() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
        assert!(bernoulli_list(100, 0.0, &mut rng).is_empty());
        assert_eq!(
            bernoulli_list(100, 1.0, &mut rng),
            (0..100).collect::<Vec<_>>()
        );
        assert!(bernoulli_list(0, 0.5, &mut rng).is_empty());
    }

    #[test]
    fn every_position_is_hit_about_equally_often() {
        // 20 positions at p = 0.3, 20,000 runs: each count ~ Binomial(20000, 0.3),
        // sd ~ 65, so 6 sd = 390.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let mut hits = [0u32; 20];
        for _ in 0..20_000 {
            for p in bernoulli_list(20, 0.3, &mut rng) {
                hits[p as usize] += 1;
            }
        }
        for (position, &h) in hits.iter().enumerate() {
            assert!((h as i64 - 6000).abs() < 390, "position {position}: {h}");
        }
    }

    #[test]
    fn every_set_of_an_exact_count_is_about_equally_likely() {
        // 2 of 5 positions: 10 sets, 20,000 draws, each ~ Binomial(20000, 0.1), sd ~ 42.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
        let mut sets = std::collections::HashMap::new();
        for _ in 0..20_000 {
            *sets.entry(exact_list(5, 2, &mut rng)).or_insert(0i64) += 1;
        }
        assert_eq!(sets.len(), 10);
        assert!(sets.values().all(|&n| (n - 2000).abs() < 260), "{sets:?}");
    }
}
