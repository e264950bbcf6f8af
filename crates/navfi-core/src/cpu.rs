//! Whether this CPU has the instructions the build assumed: the workspace compiles for
//! x86-64-v3 (AVX2, FMA, BMI2; .cargo/config.toml), which a CPU from before about 2013-2015
//! lacks, and such a CPU would stop on an illegal instruction somewhere in a run. The
//! binaries and the Python module ask first and say what to do instead.

/// The target features this build was compiled to use that this CPU does not have (empty
/// where the build runs as compiled, and on other architectures).
pub fn missing_features() -> Vec<&'static str> {
    #[cfg(target_arch = "x86_64")]
    {
        let mut missing = Vec::new();
        macro_rules! check {
            ($($feature:tt),*) => {
                $(
                    if cfg!(target_feature = $feature)
                        && !std::arch::is_x86_feature_detected!($feature)
                    {
                        missing.push($feature);
                    }
                )*
            };
        }
        check!(
            "sse4.2", "popcnt", "avx", "avx2", "fma", "bmi1", "bmi2", "lzcnt", "movbe", "f16c"
        );
        missing
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        Vec::new()
    }
}

/// A sentence for a CPU that lacks `missing`: what it lacks and how to build for it.
pub fn missing_features_message(missing: &[&str]) -> String {
    format!(
        "this CPU lacks {} that navfi was compiled to use (x86-64-v3); rebuild for it with \
         RUSTFLAGS=\"-C target-cpu=native\" (or x86-64-v2) in the environment",
        missing.join(", ")
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_machine_that_runs_the_tests_runs_the_build() {
        // The tests themselves run on the build's instructions: had the CPU lacked one,
        // they would not have got here, so the check must agree.
        assert_eq!(super::missing_features(), Vec::<&str>::new());
        assert!(super::missing_features_message(&["avx2", "fma"]).contains("avx2, fma"));
    }
}
