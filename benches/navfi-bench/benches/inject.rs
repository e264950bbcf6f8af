//! Injection and stuck-at re-application on a buffer the size of the paper's drone network
//! (1.28 M words of 8 bits). Run: `cargo bench -p navfi-bench --bench inject`.

use divan::counter::ItemsCount;
use divan::{Bencher, black_box};
use navfi_core::{Buffer, FaultList, FaultSpec, Format, TrialSeed};

/// Words in the C3F2 network's weight buffers, the paper's largest fault site.
const DRONE_WORDS: usize = 1_280_000;

fn main() {
    divan::main();
}

fn drone_buffer() -> Buffer {
    let values: Vec<f32> = (0..DRONE_WORDS)
        .map(|i| ((i * 7919) % 255) as f32 / 128.0 - 1.0)
        .collect();
    Buffer::from_values("c3f2.weights", Format::fixed(1, 0, 7), &values).unwrap()
}

/// BER 1e-3 transient bit flips over all 10.24 M bits: about 10,240 faults an injection,
/// each recorded in the fault list.
#[divan::bench]
fn flips_ber_1e3(bencher: Bencher) {
    let mut buffer = drone_buffer();
    let spec: FaultSpec = "flip:ber=0.001".parse().unwrap();
    let mut rng = TrialSeed::derive(1, "bench", 0).stream("faults");
    let mut list = FaultList::new();
    bencher.bench_local(|| {
        list.clear();
        spec.inject([&mut buffer], &mut rng, &mut list).unwrap();
        black_box(list.len())
    });
}

/// BER 1e-3 flips injected and then undone, as a campaign's pass-by-pass inference faults
/// are: the counter is faults, so the time an item is inject plus undo a fault.
#[divan::bench]
fn flips_ber_1e3_inject_and_undo(bencher: Bencher) {
    let mut buffer = drone_buffer();
    let spec: FaultSpec = "flip:ber=0.001".parse().unwrap();
    let prepared = spec.prepare(&[&buffer]).unwrap();
    let mut rng = TrialSeed::derive(1, "bench", 4).stream("faults");
    let mut list = FaultList::new();
    // About 10,240 faults an injection: the expected count, for the counter.
    bencher
        .counter(ItemsCount::new(DRONE_WORDS * 8 / 1000))
        .bench_local(|| {
            list.clear();
            prepared
                .inject(&mut [&mut buffer], &mut rng, &mut list)
                .unwrap();
            list.undo([&mut buffer]).unwrap();
            black_box(list.len())
        });
}

/// The same amount of stuck-at-1 faults, placed on a fresh buffer each time (the cost of
/// arming a permanent-fault trial).
#[divan::bench]
fn stuck_at_1_ber_1e3(bencher: Bencher) {
    let pristine = drone_buffer();
    let spec: FaultSpec = "stuck1:ber=0.001".parse().unwrap();
    let mut rng = TrialSeed::derive(1, "bench", 1).stream("faults");
    let mut list = FaultList::new();
    bencher
        .with_inputs(|| pristine.clone())
        .bench_local_values(|mut buffer| {
            list.clear();
            spec.inject([&mut buffer], &mut rng, &mut list).unwrap();
            black_box(list.len());
            buffer
        });
}

/// A full write of the buffer (encode, re-apply stuck bits, refresh the f32 view), with no
/// stuck bits and with BER 1e-3 stuck-at faults (about 10,000 stuck words). The difference
/// per word is the cost of the re-application.
#[divan::bench(args = [false, true])]
fn full_write(bencher: Bencher, with_stuck_bits: bool) {
    let mut buffer = drone_buffer();
    if with_stuck_bits {
        let mut rng = TrialSeed::derive(1, "bench", 2).stream("faults");
        "stuck1:ber=0.001"
            .parse::<FaultSpec>()
            .unwrap()
            .inject([&mut buffer], &mut rng, &mut FaultList::new())
            .unwrap();
    }
    let update: Vec<f32> = buffer.values().iter().map(|v| v * 0.5).collect();
    bencher
        .counter(ItemsCount::new(DRONE_WORDS))
        .bench_local(|| buffer.write(0, black_box(&update)));
}

/// Raw word writes with no encoding, to separate re-application from the f32 encode.
#[divan::bench(args = [false, true])]
fn set_every_word(bencher: Bencher, with_stuck_bits: bool) {
    let mut buffer = drone_buffer();
    if with_stuck_bits {
        let mut rng = TrialSeed::derive(1, "bench", 3).stream("faults");
        "stuck0:ber=0.001"
            .parse::<FaultSpec>()
            .unwrap()
            .inject([&mut buffer], &mut rng, &mut FaultList::new())
            .unwrap();
    }
    bencher
        .counter(ItemsCount::new(DRONE_WORDS))
        .bench_local(|| {
            for i in 0..DRONE_WORDS {
                buffer.set_word(i, black_box(i as u32 & 0xFF));
            }
        });
}
