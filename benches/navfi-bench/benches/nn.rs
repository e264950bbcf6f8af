//! The NN engine's kernels: the GEMM peak this machine reaches (to judge the C3F2 pass by)
//! and the C3F2 pass itself. Run: `cargo bench -p navfi-bench --bench nn`.

use divan::counter::ItemsCount;
use divan::{Bencher, black_box};
use navfi_core::{Format, TrialSeed};
use navfi_nn::gemm::{View, gemm};

fn main() {
    divan::main();
}

/// Square single-precision products: 2 n^3 flops each (items = flops / 1000).
#[divan::bench(args = [128, 512])]
fn sgemm(bencher: Bencher, n: usize) {
    let a: Vec<f32> = (0..n * n).map(|i| (i % 7) as f32 * 0.1).collect();
    let b: Vec<f32> = (0..n * n).map(|i| (i % 5) as f32 * 0.1).collect();
    let mut c = vec![0.0f32; n * n];
    bencher
        .counter(ItemsCount::new(2 * n * n * n / 1000))
        .bench_local(|| {
            gemm(
                View::new(&a, n, n),
                View::new(&b, n, n),
                black_box(&mut c),
                0.0,
            )
        });
}

/// One batch-1 C3F2 pass (40.6 MFLOP; items = flops / 1000).
#[divan::bench]
fn c3f2_forward(bencher: Bencher) {
    let formats = navfi_nn::Formats {
        weights: Format::fixed(1, 4, 11),
        activations: Format::fixed(1, 7, 8),
    };
    let mut net =
        navfi_nn::c3f2::C3f2::new(formats, &mut TrialSeed::from_value(1).stream("init")).unwrap();
    let image: Vec<f32> = (0..navfi_nn::c3f2::INPUTS)
        .map(|i| ((i * 31) % 255) as f32 / 255.0)
        .collect();
    bencher
        .counter(ItemsCount::new(40_600usize))
        .bench_local(|| black_box(net.forward(&image, &mut |_| {})[0]));
}
