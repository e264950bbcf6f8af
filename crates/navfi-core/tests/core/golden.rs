//! Golden values: a change here changes every stored result, so it must be deliberate (and
//! announced), never a side effect of a dependency upgrade.

use navfi_core::{Buffer, FaultList, FaultSpec, Format, TrialSeed};
use rand::Rng;

#[test]
fn trial_seed_derivation_is_pinned() {
    let seed = TrialSeed::derive(2026, "gridworld/middle/flip:ber=0.01:episode=900", 17);
    assert_eq!(seed.value(), GOLDEN_SEED);
    let mut stream = seed.stream("faults");
    let first: Vec<u64> = (0..3).map(|_| stream.next_u64()).collect();
    assert_eq!(first, GOLDEN_STREAM);
}

#[test]
fn an_injection_is_pinned() {
    let seed = TrialSeed::derive(2026, "golden", 0);
    let mut buffer = Buffer::new("qtable", Format::fixed(1, 0, 7), 400).unwrap();
    let mut list = FaultList::new();
    let mut rng = seed.stream("faults");
    "flip:ber=0.005"
        .parse::<FaultSpec>()
        .unwrap()
        .inject([&mut buffer], &mut rng, &mut list)
        .unwrap();
    let got: Vec<(u32, u8)> = list.faults.iter().map(|f| (f.index, f.bit)).collect();
    assert_eq!(got, GOLDEN_BER_FAULTS);
    list.clear();
    "stuck1:count=4"
        .parse::<FaultSpec>()
        .unwrap()
        .inject([&mut buffer], &mut rng, &mut list)
        .unwrap();
    let got: Vec<(u32, u8)> = list.faults.iter().map(|f| (f.index, f.bit)).collect();
    assert_eq!(got, GOLDEN_COUNT_FAULTS);
}

const GOLDEN_SEED: u64 = 1624316110331578344;
const GOLDEN_STREAM: [u64; 3] = [
    12394852734001303226,
    5398447332352619443,
    11284043711430506695,
];
const GOLDEN_BER_FAULTS: &[(u32, u8)] = &[
    (8, 0),
    (50, 0),
    (53, 5),
    (72, 1),
    (109, 2),
    (149, 1),
    (166, 5),
    (192, 3),
    (231, 2),
    (266, 6),
    (298, 3),
    (315, 6),
    (345, 1),
    (380, 2),
    (398, 2),
];
const GOLDEN_COUNT_FAULTS: &[(u32, u8)] = &[(30, 5), (174, 6), (228, 3), (338, 7)];
