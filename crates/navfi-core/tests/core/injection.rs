//! The injector and buffers together: counts, selectors, persistence, replay.

use navfi_core::{
    BitErrorRate, BitSelector, Buffer, FaultAmount, FaultList, FaultModel, FaultSpec, FieldKind,
    Format, Persistence, SitePattern, TrialRng, TrialSeed,
};
use proptest::prelude::*;
use rand::RngExt;

fn rng(seed: u64) -> TrialRng {
    TrialSeed::from_value(seed).stream("test")
}

fn random_buffer(name: &str, format: Format, len: usize, rng: &mut TrialRng) -> Buffer {
    let values: Vec<f32> = (0..len)
        .map(|_| rng.random_range(format.min_value()..format.max_value()) as f32)
        .collect();
    Buffer::from_values(name, format, &values).unwrap()
}

/// Injects the fault `text` (the grammar of `navfi faults`) into `sites`, appending to
/// `list`; the faults applied.
fn inject<'a>(
    text: &str,
    sites: impl IntoIterator<Item = &'a mut Buffer>,
    rng: &mut TrialRng,
    list: &mut FaultList,
) -> usize {
    text.parse::<FaultSpec>()
        .unwrap()
        .inject(sites, rng, list)
        .unwrap()
}

fn formats() -> impl Strategy<Value = Format> {
    prop_oneof![
        Just(Format::fixed(1, 0, 7)),
        Just(Format::fixed(1, 4, 11)),
        Just(Format::fixed(1, 10, 5)),
        Just(Format::fixed(0, 3, 2)),
        Just(Format::sign_magnitude(0, 7)),
        Just(Format::sign_magnitude(4, 11)),
        Just("fp16".parse().unwrap()),
        Just("bf16".parse().unwrap()),
        Just("fp32".parse().unwrap()),
    ]
}

fn selectors(format: Format) -> impl Strategy<Value = BitSelector> {
    let mut options = vec![BitSelector::All];
    options.extend(format.fields().iter().map(|f| BitSelector::Field(f.kind)));
    let kinds: Vec<_> = format.fields().iter().map(|f| f.kind).collect();
    if kinds.len() >= 2 {
        // The two top fields together (sign|integer, sign|exponent).
        options.push(BitSelector::Fields(kinds[..2].to_vec()));
    }
    let bits = format.bits();
    (
        proptest::sample::select(options),
        proptest::collection::vec(0..bits, 1..4),
        any::<bool>(),
    )
        .prop_map(|(named, list, use_list)| {
            if use_list {
                BitSelector::Positions(list)
            } else {
                named
            }
        })
}

/// Total of differing bits between two word slices.
fn differing_bits(a: &[u32], b: &[u32]) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// An exact count of memory flips flips exactly that many distinct bits, all inside the
    /// selector, and records each with its before and after words.
    #[test]
    fn exact_count_flips_exactly_that_many_selected_bits(
        (format, selector) in formats().prop_flat_map(|f| (Just(f), selectors(f))),
        len in 1usize..300,
        count_fraction in 0.0f64..=1.0,
        seed in any::<u64>(),
    ) {
        let mut rng = rng(seed);
        let mut buffer = random_buffer("site", format, len, &mut rng);
        let original = buffer.words().to_vec();
        let mask = selector.mask(format).unwrap();
        let available = len as u64 * mask.count_ones() as u64;
        let count = (available as f64 * count_fraction) as u64;
        let spec = FaultSpec::new(FaultModel::BitFlip, FaultAmount::Count(count)).with_bits(selector);
        let mut list = FaultList::new();
        let applied = spec.inject([&mut buffer], &mut rng, &mut list).unwrap();
        prop_assert_eq!(applied as u64, count);
        prop_assert_eq!(differing_bits(&original, buffer.words()) as u64, count);
        for (now, before) in buffer.words().iter().zip(&original) {
            prop_assert_eq!((now ^ before) & !mask, 0);
        }
        let mut seen = std::collections::HashSet::new();
        for fault in &list.faults {
            prop_assert!(seen.insert((fault.index, fault.bit)));
            prop_assert_eq!(fault.before ^ fault.after, 1 << fault.bit);
        }
        // The view follows the words.
        for (i, &value) in buffer.values().iter().enumerate() {
            let decoded = format.decode(buffer.word(i));
            prop_assert!(value == decoded || (value.is_nan() && decoded.is_nan()));
        }
    }

    /// Stuck bits placed by the injector survive random writes, single and bulk.
    #[test]
    fn stuck_bits_survive_random_writes(
        format in formats(),
        stuck_one in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let mut rng = rng(seed);
        let mut buffer = random_buffer("w", format, 64, &mut rng);
        let model = if stuck_one { FaultModel::StuckAt1 } else { FaultModel::StuckAt0 };
        let spec = FaultSpec::new(model, FaultAmount::Count(40));
        let mut list = FaultList::new();
        spec.inject([&mut buffer], &mut rng, &mut list).unwrap();
        prop_assert_eq!(buffer.stuck_bit_count(), 40);
        let check = |buffer: &Buffer| {
            list.faults.iter().all(|f| {
                let bit = buffer.word(f.index as usize) >> f.bit & 1;
                bit == stuck_one as u32
            })
        };
        prop_assert!(check(&buffer));
        let mut batch = vec![0.0f32; 16];
        for round in 0..10_000 {
            if round % 100 == 0 {
                batch.iter_mut().for_each(|x| *x = rng.random_range(-4.0..4.0));
                let start = rng.random_range(0..48);
                buffer.write(start, &batch);
            } else {
                let i = rng.random_range(0..64);
                buffer.set_word(i, rng.random::<u32>());
            }
        }
        prop_assert!(check(&buffer));
    }

    /// A list replayed on a copy of the buffers as they were reproduces them bit for bit,
    /// whatever mix of models, persistences and sites it holds.
    #[test]
    fn replay_reproduces_the_buffers(seed in any::<u64>(), specs in proptest::collection::vec(
        (0usize..3, 0usize..3, 1u64..30, any::<bool>()), 1..5)
    ) {
        let mut rng = rng(seed);
        let mut a = random_buffer("layer1.weights", Format::fixed(1, 4, 11), 100, &mut rng);
        let mut b = random_buffer("layer2.weights", Format::fixed(1, 0, 7), 50, &mut rng);
        let (pristine_a, pristine_b) = (a.clone(), b.clone());
        let mut list = FaultList::new();
        for (model, persistence, count, only_layer2) in specs {
            let model = [FaultModel::BitFlip, FaultModel::StuckAt0, FaultModel::StuckAt1][model];
            let persistence = [Persistence::OneRead, Persistence::Memory, Persistence::Permanent][persistence];
            let Ok(spec) = FaultSpec::new(model, FaultAmount::Count(count)).with_persistence(persistence) else {
                continue;
            };
            let spec = spec.with_sites(SitePattern::new(if only_layer2 { "layer2.*" } else { "*" }));
            let mut one = FaultList::new();
            spec.inject([&mut a, &mut b], &mut rng, &mut one).unwrap();
            list.append(&one);
        }
        let (mut copy_a, mut copy_b) = (pristine_a, pristine_b);
        // Order of the buffers given does not matter: replay finds them by name.
        list.replay([&mut copy_b, &mut copy_a]).unwrap();
        prop_assert_eq!(&copy_a, &a);
        prop_assert_eq!(&copy_b, &b);
    }
}

#[test]
fn ber_count_has_the_binomial_mean_and_variance() {
    // 2,000 injections into 1,250 words x 8 bits = 10,000 bits at p = 0.01:
    // count ~ Binomial(10000, 0.01): mean 100, variance 99.
    let mut rng = rng(11);
    let mut buffer = Buffer::new("t", Format::fixed(1, 0, 7), 1250).unwrap();
    let spec = FaultSpec::new(
        FaultModel::BitFlip,
        FaultAmount::Ber(BitErrorRate::new(0.01).unwrap()),
    );
    let mut list = FaultList::new();
    let runs = 2000;
    let counts: Vec<f64> = (0..runs)
        .map(|_| {
            list.clear();
            spec.inject([&mut buffer], &mut rng, &mut list).unwrap() as f64
        })
        .collect();
    let mean = counts.iter().sum::<f64>() / runs as f64;
    let variance = counts.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (runs - 1) as f64;
    // Standard error of the mean: sqrt(99 / 2000) = 0.22; of the variance about
    // 99 * sqrt(2 / 2000) = 3.1. Allow 5 of each.
    assert!((mean - 100.0).abs() < 5.0 * 0.22, "mean {mean}");
    assert!((variance - 99.0).abs() < 5.0 * 3.1, "variance {variance}");
}

#[test]
fn ber_spreads_over_sites_in_proportion_to_their_selected_bits() {
    let mut rng = rng(12);
    let mut small = Buffer::new("small", Format::fixed(1, 0, 7), 1000).unwrap(); // 1,000 sign bits
    let mut large = Buffer::new("large", Format::fixed(1, 4, 11), 3000).unwrap(); // 3,000
    let mut other = Buffer::new("skip", Format::fixed(1, 0, 7), 1000).unwrap();
    let spec = FaultSpec::new(
        FaultModel::BitFlip,
        FaultAmount::Ber(BitErrorRate::new(0.05).unwrap()),
    )
    .with_bits(BitSelector::Field(FieldKind::Sign))
    .with_sites(SitePattern::new("small|large"));
    let mut list = FaultList::new();
    for _ in 0..200 {
        spec.inject([&mut small, &mut other, &mut large], &mut rng, &mut list)
            .unwrap();
    }
    assert_eq!(list.sites, ["small", "large"]);
    let in_small = list
        .faults
        .iter()
        .filter(|f| list.site_name(f) == "small")
        .count() as f64;
    let share = in_small / list.len() as f64;
    // Expected share 0.25 of about 40,000 faults: sd 0.002.
    assert!((share - 0.25).abs() < 0.01, "share {share}");
    assert!(
        list.faults
            .iter()
            .all(|f| f.bit == 7 || list.site_name(f) == "large")
    );
    assert!(
        list.faults
            .iter()
            .all(|f| f.bit == 15 || list.site_name(f) == "small")
    );
    assert!(other.words().iter().all(|&w| w == 0));
}

#[test]
fn a_transient_flip_lasts_until_its_word_is_rewritten() {
    let mut rng = rng(13);
    let mut buffer = random_buffer("q", Format::fixed(1, 0, 7), 200, &mut rng);
    let spec: FaultSpec = "flip:count=20".parse().unwrap();
    let mut list = FaultList::new();
    spec.inject([&mut buffer], &mut rng, &mut list).unwrap();
    let hit: std::collections::BTreeSet<usize> =
        list.faults.iter().map(|f| f.index as usize).collect();
    // Rewrite every word that was not hit: the faults are still there.
    for i in (0..200).filter(|i| !hit.contains(i)) {
        buffer.set(i, buffer.get(i));
    }
    for fault in &list.faults {
        assert_ne!(
            buffer.word(fault.index as usize) >> fault.bit & 1,
            fault.before >> fault.bit & 1
        );
    }
    // Rewrite the hit words with their old values: the faults are gone.
    let mut originals = std::collections::BTreeMap::new();
    for fault in &list.faults {
        originals
            .entry(fault.index as usize)
            .or_insert(fault.before);
    }
    for (&i, &word) in &originals {
        buffer.set_word(i, word);
        assert_eq!(buffer.word(i), word);
    }
}

#[test]
fn one_read_faults_change_reads_only() {
    let mut rng = rng(14);
    let mut buffer = random_buffer("act", Format::fixed(1, 7, 8), 500, &mut rng);
    let stored = buffer.words().to_vec();
    let values = buffer.values().to_vec();
    let spec: FaultSpec = "flip:count=50:mode=transient-1".parse().unwrap();
    let mut list = FaultList::new();
    spec.inject([&mut buffer], &mut rng, &mut list).unwrap();
    assert_eq!(buffer.words(), &stored[..]);
    let changed = buffer
        .values()
        .iter()
        .zip(&values)
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(changed, buffer.read_fault_count());
    assert!(changed > 40); // 50 flips over 500 words: only repeats share a word
    buffer.clear_read_faults();
    assert_eq!(buffer.values(), &values[..]);
}

#[test]
fn bad_injections_are_refused_and_change_nothing() {
    let mut rng = rng(15);
    let mut buffer = random_buffer("q", Format::fixed(1, 0, 7), 10, &mut rng);
    let before = buffer.clone();
    let mut list = FaultList::new();
    let too_many: FaultSpec = "flip:count=81".parse().unwrap();
    assert!(matches!(
        too_many.inject([&mut buffer], &mut rng, &mut list),
        Err(navfi_core::Error::CountExceedsBits {
            count: 81,
            available: 80
        })
    ));
    let exponent: FaultSpec = "flip:count=1:bits=exponent".parse().unwrap();
    assert!(exponent.inject([&mut buffer], &mut rng, &mut list).is_err());
    assert_eq!(buffer, before);
    assert!(list.is_empty());
}

#[test]
fn replay_refuses_a_buffer_in_another_state() {
    let mut rng = rng(16);
    let mut buffer = random_buffer("q", Format::fixed(1, 0, 7), 10, &mut rng);
    let pristine = buffer.clone();
    let mut list = FaultList::new();
    inject("flip:count=5", [&mut buffer], &mut rng, &mut list);
    let mut changed = pristine.clone();
    let first = list.faults[0].index as usize;
    changed.set_word(first, !changed.word(first));
    assert!(matches!(
        list.replay([&mut changed]),
        Err(navfi_core::Error::ReplayMismatch { .. })
    ));
    let mut renamed = Buffer::new("other", Format::fixed(1, 0, 7), 10).unwrap();
    assert!(matches!(
        list.replay([&mut renamed]),
        Err(navfi_core::Error::UnknownSite { .. })
    ));
}

#[test]
fn undo_restores_the_buffer_bit_for_bit() {
    let mut rng = rng(17);
    let mut a = random_buffer("a", Format::fixed(1, 4, 11), 300, &mut rng);
    let mut b = random_buffer("b", Format::fixed(1, 0, 7), 100, &mut rng);
    let (pristine_a, pristine_b) = (a.clone(), b.clone());
    let mut list = FaultList::new();
    for text in [
        "flip:ber=0.02",
        "flip:count=40",
        "stuck0:count=3:mode=transient-m",
    ] {
        inject(text, [&mut a, &mut b], &mut rng, &mut list);
    }
    assert_ne!(a, pristine_a);
    list.undo([&mut a, &mut b]).unwrap();
    assert_eq!(a, pristine_a);
    assert_eq!(b, pristine_b);
    // A word written since is not the fault's to undo.
    let mut again = FaultList::new();
    inject("flip:count=1", [&mut a], &mut rng, &mut again);
    let index = again.faults[0].index as usize;
    a.set_word(index, !again.faults[0].after);
    assert!(again.undo([&mut a]).is_err());
}

/// Undo on a buffer with stuck bits or an armed read (not the plain path): the flips go, the
/// stuck bits stay, the read ends.
#[test]
fn undo_beside_stuck_bits_and_reads_keeps_stuck_bits_and_ends_reads() {
    let mut rng = rng(29);
    let mut buffer = random_buffer("w", Format::fixed(1, 4, 11), 400, &mut rng);
    let mut stuck = FaultList::new();
    inject("stuck1:count=300", [&mut buffer], &mut rng, &mut stuck);
    let with_stuck = buffer.clone();
    let mut flips = FaultList::new();
    let applied = inject("flip:ber=0.05", [&mut buffer], &mut rng, &mut flips);
    assert!(applied > 100, "{applied}");
    // Some flips met a stuck bit and were masked; the rest changed the buffer.
    assert!(flips.faults.iter().any(|f| f.before == f.after));
    assert_ne!(buffer, with_stuck);
    flips.undo([&mut buffer]).unwrap();
    assert_eq!(buffer, with_stuck);
    for fault in &stuck.faults {
        assert_eq!(buffer.word(fault.index as usize) >> fault.bit & 1, 1);
    }
    // Undo is a write: a one-read fault armed on the word since ends with it.
    let mut one = random_buffer("one", Format::fixed(1, 0, 7), 1, &mut rng);
    let pristine = one.clone();
    let mut flip = FaultList::new();
    inject("flip:count=1", [&mut one], &mut rng, &mut flip);
    one.fault_read(0, 3, FaultModel::BitFlip);
    assert_eq!(one.read_fault_count(), 1);
    flip.undo([&mut one]).unwrap();
    assert_eq!(one.read_fault_count(), 0);
    assert_eq!(one, pristine);
}

#[test]
fn faults_on_bits_of_one_word_chain_their_words_and_undo_in_order() {
    // Every bit of a 2-word buffer flipped: each word is hit 8 times in a row, and each
    // fault's `before` is the word the previous fault left.
    for (spec, words) in [
        ("flip:count=16", 2),
        ("flip:ber=1", 2),
        ("flip:count=12", 3),
    ] {
        let values = [0.5, -0.25, 0.75];
        let mut buffer =
            Buffer::from_values("w", Format::fixed(1, 0, 7), &values[..words]).unwrap();
        let original = buffer.words().to_vec();
        let mut list = FaultList::new();
        inject(
            spec,
            [&mut buffer],
            &mut TrialSeed::from_value(1).stream("faults"),
            &mut list,
        );
        for pair in list.faults.windows(2) {
            if pair[0].index == pair[1].index {
                assert_eq!(pair[1].before, pair[0].after, "{spec}");
            }
        }
        for fault in &list.faults {
            assert_eq!(fault.after, fault.before ^ 1 << fault.bit, "{spec}");
        }
        if spec != "flip:count=12" {
            let flipped: Vec<u32> = original.iter().map(|w| !w & 0xFF).collect();
            assert_eq!(buffer.words(), &flipped[..], "{spec}");
        }
        list.undo([&mut buffer]).unwrap();
        assert_eq!(buffer.words(), &original[..], "{spec}");
    }
}

/// A stuck-at-0 sign bit on a small negative weight: sign-magnitude keeps its size (it reads
/// as its mirror, +0.25), two's complement makes it large (-0.25 is 0xE0; without the sign
/// 0x60, +0.75); a stuck-at-1 sign bit on zero is harmless in sign-magnitude (-0 reads 0) and
/// the most negative value in two's complement. The asymmetry the paper's Fig. 4 reads.
#[test]
fn a_stuck_sign_bit_is_milder_in_sign_magnitude() {
    let mut rng = rng(7);
    let spec = |model| {
        FaultSpec::new(model, FaultAmount::Count(1))
            .with_bits(BitSelector::Field(navfi_core::FieldKind::Sign))
    };
    let cases = [
        (
            Format::sign_magnitude(0, 7),
            -0.25,
            FaultModel::StuckAt0,
            0.25,
        ),
        (Format::fixed(1, 0, 7), -0.25, FaultModel::StuckAt0, 0.75),
        (Format::sign_magnitude(0, 7), 0.0, FaultModel::StuckAt1, 0.0),
        (Format::fixed(1, 0, 7), 0.0, FaultModel::StuckAt1, -1.0),
    ];
    for (format, value, model, read) in cases {
        let mut buffer = Buffer::from_values("w", format, &[value]).unwrap();
        let mut list = FaultList::new();
        spec(model)
            .inject([&mut buffer], &mut rng, &mut list)
            .unwrap();
        assert_eq!(buffer.get(0), read, "{format} {value} {model:?}");
        // Stuck: a later write of the value reads the same.
        buffer.write(0, &[value]);
        assert_eq!(buffer.get(0), read, "{format} {value} {model:?} rewritten");
    }
}
