//! Properties of the redundancy codes over random words and fault positions.

use navfi_core::protection::secded::{Decoded, decode, encode, flip};
use navfi_core::protection::tmr::vote;
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// SEC-DED returns every word through one error exactly, and sees every two.
    #[test]
    fn secded_corrects_one_error_and_detects_two(
        data in any::<u64>(),
        a in 0u32..72,
        b in 0u32..72,
    ) {
        let check = encode(data);
        prop_assert_eq!(decode(data, check), Decoded::Clean(data));
        let (d, c) = flip(data, check, a);
        prop_assert_eq!(decode(d, c).data(), data);
        if a != b {
            let (d, c) = flip(d, c, b);
            prop_assert!(matches!(decode(d, c), Decoded::Detected(_)));
        }
    }

    /// TMR reads the word whenever no bit is wrong in two copies.
    #[test]
    fn tmr_outvotes_faults_that_do_not_meet(word in any::<u32>(), x in any::<u32>(), y in any::<u32>()) {
        // Copies b and c wrong only where a is right: no bit wrong twice.
        let (fault_b, fault_c) = (x, y & !x);
        prop_assert_eq!(vote(word, word ^ fault_b, word ^ fault_c), word);
        // A bit wrong in two copies is read wrong.
        prop_assert_eq!(vote(word ^ x, word ^ x, word), word ^ x);
    }
}
