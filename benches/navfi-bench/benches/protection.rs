//! What the redundancy codes cost a read and a write, over the drone network's weights
//! (1.28 M words of 16 bits: 320,000 SEC-DED groups of 64 bits). The counter is groups (or
//! words), so the time an item is one encode or one decode.
//! Run: `cargo bench -p navfi-bench --bench protection`.

use divan::Bencher;
use divan::counter::ItemsCount;
use navfi_core::protection::{parity, secded, tmr};

/// 64-bit groups of the C3F2 network's 1.28 M 16-bit weights.
const GROUPS: usize = 320_000;

fn main() {
    divan::main();
}

fn groups() -> Vec<u64> {
    (0..GROUPS as u64)
        .map(|i| i.wrapping_mul(0x9e37_79b9_7f4a_7c15))
        .collect()
}

/// SEC-DED check bits of every group: what a write of the weights costs.
#[divan::bench]
fn secded_encode(bencher: Bencher) {
    let data = groups();
    bencher
        .counter(ItemsCount::new(GROUPS))
        .bench_local(|| data.iter().map(|&d| secded::encode(d) as u64).sum::<u64>());
}

/// SEC-DED read of every group, one group in 64 with a single error to correct.
#[divan::bench]
fn secded_decode(bencher: Bencher) {
    let data = groups();
    let stored: Vec<(u64, u8)> = data
        .iter()
        .enumerate()
        .map(|(k, &d)| {
            let check = secded::encode(d);
            if k % 64 == 0 {
                secded::flip(d, check, (k % 72) as u32)
            } else {
                (d, check)
            }
        })
        .collect();
    bencher.counter(ItemsCount::new(GROUPS)).bench_local(|| {
        stored
            .iter()
            .map(|&(d, c)| secded::decode(d, c).data())
            .fold(0u64, |a, d| a ^ d)
    });
}

/// Parity check of every 16-bit word.
#[divan::bench]
fn parity_check(bencher: Bencher) {
    let words: Vec<u32> = groups()
        .iter()
        .flat_map(|&g| (0..4).map(move |k| ((g >> (16 * k)) & 0xffff) as u32))
        .collect();
    let bits: Vec<bool> = words.iter().map(|&w| parity::encode(w)).collect();
    bencher
        .counter(ItemsCount::new(words.len()))
        .bench_local(|| {
            words
                .iter()
                .zip(&bits)
                .filter(|&(&w, &p)| parity::detects(w, p))
                .count()
        });
}

/// TMR vote of every 16-bit word.
#[divan::bench]
fn tmr_vote(bencher: Bencher) {
    let words: Vec<u32> = groups().iter().map(|&g| (g & 0xffff) as u32).collect();
    let n = words.len();
    bencher.counter(ItemsCount::new(n)).bench_local(|| {
        (0..n)
            .map(|k| tmr::vote(words[k], words[(k + 1) % n], words[(k + 2) % n]) as u64)
            .sum::<u64>()
    });
}
