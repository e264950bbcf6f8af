//! C3F2's tests: the spec's shapes and names, passes, and training against finite
//! differences.

use super::*;
use navfi_core::{FaultModel, FloatFormat, Format, TrialSeed};

fn network() -> C3f2 {
    let formats = Formats {
        weights: Format::fixed(1, 4, 11),
        activations: Format::fixed(1, 7, 8),
    };
    C3f2::new(formats, &mut TrialSeed::from_value(1).stream("init")).unwrap()
}

#[test]
fn the_layers_come_out_as_the_spec_says() {
    let sides: Vec<usize> = CONVS.iter().map(|c| c.out_height()).collect();
    assert_eq!(sides, [25, 8, 4]);
    assert!(CONVS.iter().all(|c| c.out_height() == c.out_width()));
    let pools: Vec<usize> = POOLS.iter().map(|p| p.out_height()).collect();
    assert_eq!(pools, [12, 4]);
    // Each layer's input is the previous layer's output.
    assert_eq!(
        (CONVS[1].height, CONVS[1].channels),
        (POOLS[0].out_height(), POOLS[0].channels)
    );
    assert_eq!(
        (CONVS[2].height, CONVS[2].channels),
        (POOLS[1].out_height(), POOLS[1].channels)
    );
    assert_eq!(
        (POOLS[0].height, POOLS[1].height),
        (CONVS[0].out_height(), CONVS[1].out_height())
    );
    assert_eq!(
        CONVS[2].filters * CONVS[2].positions(),
        FCS[0].0,
        "flatten 1024"
    );
}

#[test]
fn it_has_the_specs_size_and_names() {
    let net = network();
    // conv1 14,208 + conv2 153,664 + conv3 36,928 + fc1 1,049,600 + fc2 25,625
    assert_eq!(net.parameter_count(), 1_280_025);
    let names: Vec<&str> = net.sites().iter().map(|b| b.name()).collect();
    assert_eq!(
        &names[..4],
        ["conv1.weights", "conv1.bias", "conv2.weights", "conv2.bias"]
    );
    assert!(names.contains(&"pool2.output") && names.contains(&"fc1.activation"));
}

#[test]
fn every_site_has_a_shape_that_holds_its_words() {
    let net = network();
    let shapes = net.site_shapes();
    assert_eq!(shapes.len(), net.sites().len());
    for (buffer, shape) in &shapes {
        assert_eq!(
            shape.iter().product::<usize>(),
            buffer.len(),
            "{}",
            buffer.name()
        );
    }
    let of = |name: &str| {
        shapes
            .iter()
            .find(|(b, _)| b.name() == name)
            .unwrap()
            .1
            .clone()
    };
    assert_eq!(of("conv1.weights"), [96, 3, 7, 7]);
    assert_eq!(of("fc1.weights"), [1024, 1024]);
    assert_eq!(of("input"), [3, 103, 103]);
    assert_eq!(of("pool1.output"), [96, 12, 12]);
    assert_eq!(of("conv3.activation"), [64, 4, 4]);
    assert_eq!(of("output"), [25]);
}

#[test]
fn a_pass_gives_25_finite_values_and_is_deterministic() {
    let mut net = network();
    let image: Vec<f32> = (0..INPUTS)
        .map(|i| ((i * 31) % 255) as f32 / 255.0)
        .collect();
    let a = net.forward(&image, &mut |_| {}).to_vec();
    assert_eq!(a.len(), OUTPUTS);
    assert!(a.iter().all(|v| v.is_finite()));
    assert_eq!(net.forward(&image, &mut |_| {}), &a[..]);
}

#[test]
fn a_conv1_weight_changes_only_its_filters_receptive_outputs() {
    // Filter 5's weight at channel 0, (0, 0): only conv1 outputs of filter 5 change, and
    // only at positions whose patch's corner pixel is not zero.
    let mut net = network();
    let mut image = vec![0.0f32; INPUTS];
    image[8 * 103 + 12] = 1.0; // one lit pixel of channel 0, row 8, column 12
    let mut seen = Vec::new();
    let mut grab = |b: &mut Buffer| {
        if b.name() == "conv1.activation" {
            seen = b.values().to_vec();
        }
    };
    net.forward(&image, &mut grab);
    let clean = seen.clone();
    let filter = 5;
    let index = filter * CONVS[0].patch(); // channel 0, ky 0, kx 0
    // Make the weight large and positive, so the (ReLU) output must grow: a small positive
    // weight gains 8 from bit 14, a small negative one becomes about +16 from the sign bit.
    let bit = if net.sites()[0].get(index) < 0.0 {
        15
    } else {
        14
    };
    net.sites_mut()[0].fault_memory(index, bit, FaultModel::BitFlip);
    let mut seen2 = Vec::new();
    net.forward(&image, &mut |b: &mut Buffer| {
        if b.name() == "conv1.activation" {
            seen2 = b.values().to_vec();
        }
    });
    let positions = CONVS[0].positions();
    for (i, (a, b)) in seen2.iter().zip(&clean).enumerate() {
        let (f, p) = (i / positions, i % positions);
        let (y, x) = (p / 25, p % 25);
        // The corner weight sees pixel (4y, 4x): only (8, 12) is lit, so y = 2, x = 3.
        if f != filter || (y, x) != (2, 3) {
            assert_eq!(a, b, "output {f}/{y},{x} changed");
        }
    }
    assert_ne!(
        seen2[filter * positions + 2 * 25 + 3],
        clean[filter * positions + 2 * 25 + 3]
    );
}

#[test]
fn batch_outputs_match_inference_and_gradients_match_finite_differences() {
    let fp32 = Format::Float(FloatFormat::Fp32);
    let mut net = C3f2::new(
        Formats {
            weights: fp32,
            activations: fp32,
        },
        &mut TrialSeed::from_value(3).stream("init"),
    )
    .unwrap();
    let mut rng = TrialSeed::from_value(4).stream("data");
    let batch = 2;
    let inputs: Vec<f32> = (0..batch * INPUTS)
        .map(|_| rng.random_range(0.0..1.0))
        .collect();
    let mut cache = C3f2Cache::default();
    net.forward_batch(&inputs, batch, &mut cache);
    let batch_out = cache.output().to_vec();
    let single = net.forward(&inputs[INPUTS..], &mut |_| {}).to_vec();
    for (a, b) in batch_out[OUTPUTS..].iter().zip(&single) {
        assert!((a - b).abs() < 1e-4, "{a} vs {b}");
    }
    // Loss = sum(probe * output).
    let probe: Vec<f32> = (0..batch * OUTPUTS)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let mut grads = C3f2Gradients::default();
    net.backward(&cache, &probe, &mut grads);
    let loss = |net: &C3f2| {
        let mut c = C3f2Cache::default();
        net.forward_batch(&inputs, batch, &mut c);
        c.output()
            .iter()
            .zip(&probe)
            .map(|(o, p)| (*o as f64) * (*p as f64))
            .sum::<f64>()
    };
    let h = 2e-3f32;
    for (k, index) in [
        (0, 5),
        (1, 3),
        (2, 1000),
        (4, 77),
        (6, 123_456),
        (7, 9),
        (8, 500),
        (9, 24),
    ] {
        let analytic = grads.parameter(k)[index] as f64;
        let v = net.parameters_mut()[k].get(index);
        net.parameters_mut()[k].set(index, v + h);
        let up = loss(&net);
        net.parameters_mut()[k].set(index, v - h);
        let down = loss(&net);
        net.parameters_mut()[k].set(index, v);
        let numeric = (up - down) / (2.0 * h as f64);
        // ReLU and max-pool kinks make finite differences inexact near them: 5% slack.
        assert!(
            (numeric - analytic).abs() <= 2e-3 + 5e-2 * analytic.abs(),
            "parameter {k}[{index}]: analytic {analytic}, numeric {numeric}"
        );
    }
}

#[test]
fn a_pass_on_several_threads_gives_the_numbers_of_one() {
    use rand::RngExt;
    let net = network();
    let mut rng = TrialSeed::from_value(5).stream("data");
    for batch in [1, 3, 5] {
        let inputs: Vec<f32> = (0..batch * INPUTS)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let probe: Vec<f32> = (0..batch * OUTPUTS)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let pass = |threads: usize| {
            let mut cache = C3f2Cache::with_threads(threads);
            assert_eq!(cache.threads(), threads.max(1));
            net.forward_batch(&inputs, batch, &mut cache);
            let mut grads = C3f2Gradients::default();
            net.backward(&cache, &probe, &mut grads);
            let bits = |values: &[f32]| values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            let gradients: Vec<Vec<u32>> = (0..10).map(|k| bits(grads.parameter(k))).collect();
            (bits(cache.output()), gradients)
        };
        let one = pass(1);
        // Gradients that are all zero would make the comparison say little.
        assert!(one.1.iter().all(|g| g.iter().any(|&b| b != 0)));
        for threads in [0, 2, 3, 4, 8] {
            assert!(pass(threads) == one, "batch {batch}, {threads} threads");
        }
    }
}
