use super::*;
use crate::format::Format;
use crate::seed::TrialSeed;
use crate::{BitErrorRate, FaultSpec};

const Q178: Format = Format::fixed(1, 7, 8);

/// Eight Q(1,7,8) words (two SEC-DED groups), all distinct and nonzero.
fn buffer() -> Buffer {
    let values: Vec<f32> = (0..8).map(|i| 1.5 + i as f32 * 0.25).collect();
    Buffer::from_values("w", Q178, &values).unwrap()
}

fn words(buffer: &Buffer) -> Vec<u32> {
    buffer.words().to_vec()
}

/// One strike of `data` (unit-relative data bits) and `extra` (the code's bits) on `unit`.
fn strike(
    memory: &mut ProtectedMemory,
    buffer: &mut Buffer,
    unit: u64,
    data: u64,
    extra: u64,
    persistence: Persistence,
) -> usize {
    let mut out = FaultList::new();
    let site = out.site_id(buffer.name());
    memory
        .strike(
            buffer,
            site,
            &[(unit, Raw { data, extra })],
            persistence,
            &mut out,
        )
        .unwrap()
}

#[test]
fn secded_corrects_a_single_strike_and_detects_a_second_in_the_same_group() {
    let mut memory = ProtectedMemory::new(Protection::Secded);
    let mut buffer = buffer();
    let clean = words(&buffer);
    assert_eq!(
        strike(&mut memory, &mut buffer, 0, 1 << 3, 0, Persistence::Memory),
        0
    );
    assert_eq!(words(&buffer), clean, "one error: corrected on read");
    assert_eq!(memory.detected(), 0);
    // Bit 20 of the group is bit 4 of its second word: a double error, detected, read as
    // stored.
    assert_eq!(
        strike(&mut memory, &mut buffer, 0, 1 << 20, 0, Persistence::Memory),
        2
    );
    let mut expected = clean.clone();
    expected[0] ^= 1 << 3;
    expected[1] ^= 1 << 4;
    assert_eq!(words(&buffer), expected);
    assert_eq!(memory.detected(), 1);
    // The other group is untouched, and a write of the site forgets the raw errors: a new
    // single strike there is corrected again.
    memory.written("w");
    let mut fresh = self::buffer();
    assert_eq!(
        strike(&mut memory, &mut fresh, 0, 1 << 9, 0, Persistence::Memory),
        0
    );
    assert_eq!(words(&fresh), clean);
}

#[test]
fn secded_turns_a_known_triple_into_four_wrong_bits() {
    // Data bits 0, 1 and 4 sit at codeword positions 3, 5 and 9: the syndrome 3 ^ 5 ^ 9 = 15
    // is data bit 10's position, so the decoder "corrects" bit 10 as well.
    let mut memory = ProtectedMemory::new(Protection::Secded);
    let mut buffer = buffer();
    let clean = words(&buffer);
    let triple = 1 | 1 << 1 | 1 << 4;
    assert_eq!(
        strike(&mut memory, &mut buffer, 1, triple, 0, Persistence::Memory),
        4
    );
    let mut expected = clean.clone();
    expected[4] ^= triple as u32 | 1 << 10;
    assert_eq!(words(&buffer), expected);
    assert_eq!(memory.detected(), 0, "a triple passes silently");
    // Data bits 0, 1 and 3 (positions 3, 5, 7): syndrome 1, a check bit: the data is read
    // as stored, three bits wrong, silently.
    let mut memory = ProtectedMemory::new(Protection::Secded);
    let mut buffer = self::buffer();
    let triple = 1 | 1 << 1 | 1 << 3;
    assert_eq!(
        strike(&mut memory, &mut buffer, 0, triple, 0, Persistence::Memory),
        3
    );
    assert_eq!(buffer.word(0), clean[0] ^ triple as u32);
}

#[test]
fn secded_check_bits_take_strikes_too() {
    let mut memory = ProtectedMemory::new(Protection::Secded);
    let mut buffer = buffer();
    let clean = words(&buffer);
    assert_eq!(
        strike(&mut memory, &mut buffer, 0, 0, 1 << 2, Persistence::Memory),
        0
    );
    assert_eq!(words(&buffer), clean, "a check bit alone changes no data");
    // A check bit and a data bit: a double error, detected.
    assert_eq!(
        strike(&mut memory, &mut buffer, 0, 1 << 40, 0, Persistence::Memory),
        1
    );
    assert_eq!(buffer.word(2), clean[2] ^ 1 << 8);
    assert_eq!(memory.detected(), 1);
}

#[test]
fn parity_zeroes_a_word_with_an_odd_error_and_misses_an_even_one() {
    let mut memory = ProtectedMemory::new(Protection::Parity);
    let mut buffer = buffer();
    let clean = words(&buffer);
    let ones = clean[3].count_ones() as usize;
    assert_eq!(
        strike(&mut memory, &mut buffer, 3, 1 << 5, 0, Persistence::Memory),
        ones
    );
    assert_eq!(buffer.word(3), 0, "detected: read as zero");
    assert_eq!(memory.detected(), 1);
    // A second strike in the word: two errors, even, read as stored.
    strike(&mut memory, &mut buffer, 3, 1 << 9, 0, Persistence::Memory);
    assert_eq!(buffer.word(3), clean[3] ^ (1 << 5 | 1 << 9));
    assert_eq!(memory.detected(), 1);
    // A one-read error is seen, and the word read again comes back clean.
    let mut memory = ProtectedMemory::new(Protection::Parity);
    let mut buffer = self::buffer();
    assert_eq!(
        strike(&mut memory, &mut buffer, 2, 1 << 1, 0, Persistence::OneRead),
        0
    );
    assert_eq!(buffer.visible_word(2), clean[2]);
    assert_eq!(memory.detected(), 1);
    // The parity bit alone struck: an error seen in a clean word, which reads as zero.
    strike(&mut memory, &mut buffer, 5, 0, 1, Persistence::Memory);
    assert_eq!(buffer.word(5), 0);
}

#[test]
fn tmr_outvotes_one_wrong_copy_a_bit_and_not_two() {
    let mut memory = ProtectedMemory::new(Protection::Tmr);
    let mut buffer = buffer();
    let clean = words(&buffer);
    assert_eq!(
        strike(&mut memory, &mut buffer, 6, 1 << 2, 0, Persistence::Memory),
        0
    );
    // Copy 2 wrong at another bit: still outvoted.
    assert_eq!(
        strike(
            &mut memory,
            &mut buffer,
            6,
            0,
            1 << (16 + 7),
            Persistence::Memory
        ),
        0
    );
    assert_eq!(words(&buffer), clean);
    // Copy 1 wrong at bit 2 too: two copies agree on the wrong bit.
    assert_eq!(
        strike(&mut memory, &mut buffer, 6, 0, 1 << 2, Persistence::Memory),
        1
    );
    assert_eq!(buffer.word(6), clean[6] ^ 1 << 2);
    assert_eq!(memory.detected(), 0, "a voter raises no alarm");
}

fn flips(ber: f64) -> FaultSpec {
    FaultSpec::new(
        FaultModel::BitFlip,
        FaultAmount::Ber(BitErrorRate::new(ber).unwrap()),
    )
}

#[test]
fn data_bits_take_the_strikes_an_unprotected_memory_takes() {
    let values: Vec<f32> = (0..4096).map(|i| (i % 97) as f32 * 0.125 - 6.0).collect();
    let spec = flips(0.01);
    for code in [Protection::Secded, Protection::Parity, Protection::Tmr] {
        let mut plain = Buffer::from_values("w", Q178, &values).unwrap();
        let mut coded = plain.clone();
        let seed = TrialSeed::from_value(7);
        let mut unprotected = FaultList::new();
        let count = spec
            .inject([&mut plain], &mut seed.stream("faults"), &mut unprotected)
            .unwrap() as u64;
        let prepared = spec.prepare(&[&coded]).unwrap();
        let mut memory = ProtectedMemory::new(code);
        let mut list = FaultList::new();
        let applied = prepared
            .inject_protected(
                &mut [&mut coded],
                &mut memory,
                &mut seed.stream("faults"),
                &mut seed.stream("code"),
                &mut list,
            )
            .unwrap();
        let (data, code_bits) = memory.strikes();
        assert_eq!(data, count, "{code:?}: the same data strikes");
        assert!(code_bits > 0, "{code:?}: the code's bits are struck too");
        assert_eq!(applied, list.len());
        // At 1e-2 a SEC-DED group holds 0.72 errors on average: about half the struck
        // data bits sit in groups of two or more and get through. TMR needs two copies
        // wrong at one bit. Parity zeroes every word with one error: more bits change than
        // struck.
        match code {
            Protection::Secded => assert!((applied as u64) < count * 2 / 3, "{applied} of {count}"),
            Protection::Tmr => assert!((applied as u64) < count / 10, "{applied} of {count}"),
            Protection::Parity => assert!(memory.detected() > 0),
        }
        // Undoing what got through restores every word.
        list.undo([&mut coded]).unwrap();
        assert_eq!(
            coded.words(),
            Buffer::from_values("w", Q178, &values).unwrap().words()
        );
    }
    // A selector of data fields leaves the code's bits alone.
    let mut coded = Buffer::from_values("w", Q178, &values).unwrap();
    let sign = spec
        .clone()
        .with_bits(BitSelector::Field(crate::FieldKind::Sign));
    let prepared = sign.prepare(&[&coded]).unwrap();
    let mut memory = ProtectedMemory::new(Protection::Tmr);
    let seed = TrialSeed::from_value(8);
    prepared
        .inject_protected(
            &mut [&mut coded],
            &mut memory,
            &mut seed.stream("faults"),
            &mut seed.stream("code"),
            &mut FaultList::new(),
        )
        .unwrap();
    assert_eq!(memory.strikes().1, 0);
    assert!(memory.strikes().0 > 0);
}

#[test]
fn faults_outside_the_model_are_refused_and_change_nothing() {
    let mut buffer = buffer();
    let clean = words(&buffer);
    let seed = TrialSeed::from_value(1);
    let refused = |spec: FaultSpec, code, buffer: &mut Buffer| {
        let prepared = spec.prepare(&[&*buffer]).unwrap();
        prepared
            .inject_protected(
                &mut [buffer],
                &mut ProtectedMemory::new(code),
                &mut seed.stream("faults"),
                &mut seed.stream("code"),
                &mut FaultList::new(),
            )
            .unwrap_err()
    };
    let stuck = FaultSpec::new(
        FaultModel::StuckAt1,
        FaultAmount::Ber(BitErrorRate::new(0.5).unwrap()),
    );
    assert!(matches!(
        refused(stuck, Protection::Tmr, &mut buffer),
        Error::Unprotectable { code: "tmr", .. }
    ));
    let count = FaultSpec::new(FaultModel::BitFlip, FaultAmount::Count(3));
    assert!(matches!(
        refused(count, Protection::Secded, &mut buffer),
        Error::Unprotectable { .. }
    ));
    let mut twelve = Buffer::from_values("w", Format::fixed(1, 3, 8), &[0.5; 16]).unwrap();
    let message = refused(flips(0.5), Protection::Secded, &mut twelve).to_string();
    assert!(message.contains("8, 16 or 32 bits"), "{message}");
    assert_eq!(words(&buffer), clean);
}

#[test]
fn a_memory_covering_some_sites_strikes_the_others_as_plain_memory() {
    let values: Vec<f32> = (0..4096).map(|i| (i % 97) as f32 * 0.125 - 6.0).collect();
    // Site `a` is plain memory in 12-bit words (which SEC-DED could not group), `b` coded.
    let plain_format = Format::fixed(1, 3, 8);
    let a = Buffer::from_values("fc1.weights", plain_format, &values).unwrap();
    let b = Buffer::from_values("fc2.weights", Q178, &values).unwrap();
    let spec = flips(0.01);
    let seed = TrialSeed::from_value(9);

    let (mut plain_a, mut plain_b) = (a.clone(), b.clone());
    let mut unprotected = FaultList::new();
    let count = spec
        .inject(
            [&mut plain_a, &mut plain_b],
            &mut seed.stream("faults"),
            &mut unprotected,
        )
        .unwrap() as u64;

    let (mut coded_a, mut coded_b) = (a.clone(), b.clone());
    let prepared = spec.prepare(&[&coded_a, &coded_b]).unwrap();
    let mut memory = ProtectedMemory::covering(Protection::Secded, SitePattern::new("fc2.*"));
    assert!(memory.covers("fc2.weights") && !memory.covers("fc1.weights"));
    let mut list = FaultList::new();
    let applied = prepared
        .inject_protected(
            &mut [&mut coded_a, &mut coded_b],
            &mut memory,
            &mut seed.stream("faults"),
            &mut seed.stream("code"),
            &mut list,
        )
        .unwrap();
    assert_eq!(list.len(), applied);
    // The plain site takes exactly the unprotected strikes; the data strikes over both
    // sites are the unprotected ones.
    assert_eq!(coded_a.words(), plain_a.words());
    assert_eq!(memory.strikes().0, count);
    assert!(
        memory.strikes().1 > 0,
        "the coded site's check bits are struck"
    );
    // The coded site reads fewer wrong bits than it took.
    let wrong = |x: &Buffer| -> u32 {
        x.words()
            .iter()
            .zip(b.words())
            .map(|(s, t)| (s ^ t).count_ones())
            .sum()
    };
    assert!(
        wrong(&coded_b) < wrong(&plain_b) * 2 / 3,
        "{} of {}",
        wrong(&coded_b),
        wrong(&plain_b)
    );
    // Undoing what got through restores both sites.
    list.undo([&mut coded_a, &mut coded_b]).unwrap();
    assert_eq!(coded_a.words(), a.words());
    assert_eq!(coded_b.words(), b.words());
}
