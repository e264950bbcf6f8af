//! The engine across its parts: gradients against finite differences, fault locality,
//! dynamic faults, learning with 8-bit weights.

use navfi_core::{FaultModel, Format, TrialSeed};
use navfi_nn::{Cache, Formats, Gradients, Mlp, Optimizer, Shape, loss};

const FP32: Formats = Formats {
    weights: Format::Float(navfi_core::FloatFormat::Fp32),
    activations: Format::Float(navfi_core::FloatFormat::Fp32),
};

fn network(shape: &Shape, formats: Formats, seed: u64) -> Mlp {
    Mlp::new(
        shape,
        formats,
        &mut TrialSeed::from_value(seed).stream("init"),
    )
    .unwrap()
}

/// The loss of a batch, for finite differences.
fn loss_of(net: &Mlp, input: &[f32], target: &[f32], batch: usize, huber: bool) -> f32 {
    let mut cache = Cache::default();
    net.forward_batch(input, batch, &mut cache);
    let mut grad = vec![0.0; target.len()];
    if huber {
        loss::huber(cache.output(), target, 1.0, &mut grad)
    } else {
        loss::mse(cache.output(), target, &mut grad)
    }
}

#[test]
fn gradients_match_finite_differences() {
    for (seed, huber) in [(1, false), (2, true), (3, false)] {
        let shape = Shape {
            inputs: 5,
            hidden: vec![7, 6],
            outputs: 3,
        };
        let mut net = network(&shape, FP32, seed);
        let mut rng = TrialSeed::from_value(seed + 10).stream("data");
        use rand::RngExt;
        let batch = 4;
        let input: Vec<f32> = (0..batch * 5)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let target: Vec<f32> = (0..batch * 3)
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        let mut cache = Cache::default();
        net.forward_batch(&input, batch, &mut cache);
        let mut grad_out = vec![0.0; target.len()];
        if huber {
            loss::huber(cache.output(), &target, 1.0, &mut grad_out)
        } else {
            loss::mse(cache.output(), &target, &mut grad_out)
        };
        let mut gradients = Gradients::default();
        net.backward(&cache, &grad_out, &mut gradients);
        let h = 1e-3f32;
        for k in 0..3 {
            let (gw, gb) = {
                let (w, b) = Mlp::gradient(&gradients, k);
                (w.to_vec(), b.to_vec())
            };
            for (is_bias, analytic) in [(false, gw), (true, gb)] {
                for (i, &a) in analytic.iter().enumerate() {
                    let buffer = |net: &mut Mlp| {
                        let layer = &mut net.parameters_mut()[2 * k + is_bias as usize];
                        let v = layer.get(i);
                        (v, layer.name().to_string())
                    };
                    let (v, name) = buffer(&mut net);
                    net.parameters_mut()[2 * k + is_bias as usize].set(i, v + h);
                    let up = loss_of(&net, &input, &target, batch, huber);
                    net.parameters_mut()[2 * k + is_bias as usize].set(i, v - h);
                    let down = loss_of(&net, &input, &target, batch, huber);
                    net.parameters_mut()[2 * k + is_bias as usize].set(i, v);
                    let numeric = (up - down) / (2.0 * h);
                    assert!(
                        (numeric - a).abs() <= 2e-3 + 2e-2 * a.abs(),
                        "{name}[{i}]: analytic {a}, numeric {numeric}"
                    );
                }
            }
        }
    }
}

#[test]
fn a_flipped_weight_changes_only_the_unit_it_feeds() {
    // One-hot input j: weight (i, j) of fc1 reaches hidden unit i only; weight (i, k != j)
    // multiplies a zero and changes nothing.
    let shape = Shape {
        inputs: 6,
        hidden: vec![4],
        outputs: 2,
    };
    let formats = Formats {
        weights: Format::fixed(1, 4, 11),
        activations: Format::fixed(1, 7, 8),
    };
    let mut net = network(&shape, formats, 4);
    let mut input = vec![0.0; 6];
    input[2] = 1.0;
    let activations = |net: &mut Mlp| {
        let mut seen = Vec::new();
        net.forward(&input, &mut |b| {
            if b.name() == "fc1.activation" {
                seen = b.values().to_vec()
            }
        });
        seen
    };
    let clean = activations(&mut net);
    // A unit that is on, so that any change of its pre-activation shows.
    let unit = clean
        .iter()
        .position(|&a| a > 0.0)
        .expect("some unit is active");
    let other_input = 4;
    net.parameters_mut()[0].fault_memory(unit * 6 + other_input, 15, FaultModel::BitFlip);
    assert_eq!(
        activations(&mut net),
        clean,
        "a weight on a zero input changes nothing"
    );
    net.parameters_mut()[0].fault_memory(unit * 6 + 2, 15, FaultModel::BitFlip);
    let faulty = activations(&mut net);
    for (i, (a, b)) in faulty.iter().zip(&clean).enumerate() {
        if i != unit {
            assert_eq!(a, b, "unit {i} changed");
        }
    }
    // The sign bit is worth 16 in Q(1,4,11): the unit goes dark or grows by 16.
    assert!(
        faulty[unit] == 0.0 || faulty[unit] > clean[unit] + 15.0,
        "{} -> {}",
        clean[unit],
        faulty[unit]
    );
}

#[test]
fn dynamic_one_read_faults_in_activations_change_the_output_not_the_weights() {
    let shape = Shape {
        inputs: 3,
        hidden: vec![8],
        outputs: 2,
    };
    let mut net = network(&shape, FP32, 5);
    let weights: Vec<u32> = net.layers()[0].weights.words().to_vec();
    let input = [0.5, -0.25, 1.0];
    let clean = net.forward(&input, &mut |_| {}).to_vec();
    let faulty = net
        .forward(&input, &mut |b| {
            if b.name() == "fc1.activation" {
                for i in 0..b.len() {
                    b.fault_read(i, 30, FaultModel::StuckAt1); // exponent MSB: huge values
                }
            }
        })
        .to_vec();
    assert_ne!(clean, faulty);
    assert_eq!(net.layers()[0].weights.words(), &weights[..]);
    // The next clean pass rewrites the activations: the read faults are gone.
    assert_eq!(net.forward(&input, &mut |_| {}), &clean[..]);
}

#[test]
fn eight_bit_weights_learn_with_stochastic_rounding() {
    // Regress y = (x0 - x1) / 2 and y = x2 / 2 from 3 inputs with 8-bit Q(1,0,7) weights.
    let shape = Shape {
        inputs: 3,
        hidden: vec![16],
        outputs: 2,
    };
    let formats = Formats {
        weights: Format::fixed(1, 0, 7),
        activations: Format::fixed(1, 3, 12),
    };
    let mut net = network(&shape, formats, 6);
    let mut rng = TrialSeed::from_value(7).stream("train");
    let mut state = net.optimizer(Optimizer::adam(0.01));
    use rand::RngExt;
    let batch = 16;
    let sample = |rng: &mut navfi_core::TrialRng| {
        let x: Vec<f32> = (0..batch * 3)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let y: Vec<f32> = x
            .chunks(3)
            .flat_map(|c| [(c[0] - c[1]) / 2.0, c[2] / 2.0])
            .collect();
        (x, y)
    };
    let (test_x, test_y) = sample(&mut TrialSeed::from_value(99).stream("test"));
    let before = loss_of(&net, &test_x, &test_y, batch, false);
    let (mut cache, mut gradients) = (Cache::default(), Gradients::default());
    let mut grad = vec![0.0; batch * 2];
    for _ in 0..1500 {
        let (x, y) = sample(&mut rng);
        net.forward_batch(&x, batch, &mut cache);
        loss::mse(cache.output(), &y, &mut grad);
        net.backward(&cache, &grad, &mut gradients);
        net.apply(&mut state, &gradients, &mut rng);
    }
    let after = loss_of(&net, &test_x, &test_y, batch, false);
    assert!(
        after < before / 10.0 && after < 0.01,
        "loss {before} -> {after}"
    );
    // Every weight is on the 8-bit grid.
    for layer in net.layers() {
        for (&w, &v) in layer.weights.words().iter().zip(layer.weights.values()) {
            assert_eq!(formats.weights.decode(w), v);
        }
    }
}

#[test]
fn stuck_weights_stay_stuck_through_training() {
    let shape = Shape {
        inputs: 3,
        hidden: vec![8],
        outputs: 1,
    };
    let formats = Formats {
        weights: Format::fixed(1, 0, 7),
        activations: Format::fixed(1, 3, 12),
    };
    let mut net = network(&shape, formats, 8);
    let mut rng = TrialSeed::from_value(9).stream("faults");
    let mut list = navfi_core::FaultList::new();
    "stuck1:count=6:site=fc1.weights"
        .parse::<navfi_core::FaultSpec>()
        .unwrap()
        .inject(net.sites_mut(), &mut rng, &mut list)
        .unwrap();
    let mut state = net.optimizer(Optimizer::Sgd { learning_rate: 0.1 });
    let (mut cache, mut gradients) = (Cache::default(), Gradients::default());
    let mut grad = vec![0.0; 4];
    for step in 0..200 {
        let x: Vec<f32> = (0..12).map(|i| ((i * 7 + step) % 5) as f32 / 5.0).collect();
        net.forward_batch(&x, 4, &mut cache);
        loss::mse(cache.output(), &[0.0; 4], &mut grad);
        net.backward(&cache, &grad, &mut gradients);
        net.apply(&mut state, &gradients, &mut rng);
    }
    let words = net.layers()[0].weights.words();
    for fault in &list.faults {
        assert_eq!(words[fault.index as usize] >> fault.bit & 1, 1);
    }
}

#[test]
fn the_range_guard_cuts_the_damage_of_weight_faults() {
    use navfi_nn::guard::{GuardMode, RangeGuard, RangeProfile};
    use rand::RngExt;
    let shape = Shape {
        inputs: 16,
        hidden: vec![32],
        outputs: 4,
    };
    let formats = Formats {
        weights: Format::fixed(1, 4, 11),
        activations: Format::fixed(1, 7, 8),
    };
    let mut net = network(&shape, formats, 21);
    let mut rng = TrialSeed::from_value(22).stream("inputs");
    let inputs: Vec<Vec<f32>> = (0..50)
        .map(|_| (0..16).map(|_| rng.random_range(0.0..1.0)).collect())
        .collect();
    let mut profile = RangeProfile::default();
    let clean: Vec<Vec<f32>> = inputs
        .iter()
        .map(|x| net.forward(x, &mut |b| profile.observe(b)).to_vec())
        .collect();
    // Sign-bit flips in fc1's weights: each faulty weight moves by 16.
    let mut list = navfi_core::FaultList::new();
    "flip:count=6:bits=sign:site=fc1.weights"
        .parse::<navfi_core::FaultSpec>()
        .unwrap()
        .inject(
            net.sites_mut(),
            &mut TrialSeed::from_value(23).stream("faults"),
            &mut list,
        )
        .unwrap();
    let error = |net: &mut Mlp, guard: Option<&mut RangeGuard>| -> f32 {
        let mut guard = guard;
        inputs
            .iter()
            .zip(&clean)
            .map(|(x, c)| {
                let out = net.forward(x, &mut |b| {
                    if let Some(g) = guard.as_deref_mut() {
                        g.check(b);
                    }
                });
                out.iter().zip(c).map(|(a, b)| (a - b).abs()).sum::<f32>()
            })
            .sum()
    };
    let unguarded = error(&mut net, None);
    let mut zero = RangeGuard::new(profile.clone(), GuardMode::Zero);
    let guarded = error(&mut net, Some(&mut zero));
    let mut clip = RangeGuard::new(profile.clone(), GuardMode::Clip);
    let clipped = error(&mut net, Some(&mut clip));
    assert!(zero.alarms > 0 && clip.alarms > 0);
    assert!(
        guarded < unguarded / 2.0,
        "guard {guarded} vs none {unguarded}"
    );
    assert!(
        clipped < unguarded / 2.0,
        "clip {clipped} vs none {unguarded}"
    );
    // Fault-free, on the profiled inputs the guard raises no alarm and changes nothing.
    list.undo(net.sites_mut()).unwrap();
    let mut quiet = RangeGuard::new(profile, GuardMode::Zero);
    assert_eq!(error(&mut net, Some(&mut quiet)), 0.0);
    assert_eq!(quiet.alarms, 0);
}

/// `steps` Huber learning steps on batches of one-hot states, through the one-hot path or the
/// dense one; states 0 to 9 for the first `every_state` steps, then only the even ones.
/// Returns the network.
fn learn_one_hot(one_hot: bool, optimizer: Optimizer, steps: usize, every_state: usize) -> Mlp {
    use rand::RngExt;
    let (inputs, batch) = (12, 6);
    let shape = Shape {
        inputs,
        hidden: vec![9],
        outputs: 3,
    };
    let formats = Formats {
        weights: Format::fixed(1, 0, 7),
        activations: Format::fixed(1, 3, 12),
    };
    let mut net = network(&shape, formats, 21);
    let mut list = navfi_core::FaultList::new();
    "stuck1:count=4:site=fc1.weights"
        .parse::<navfi_core::FaultSpec>()
        .unwrap()
        .inject(
            net.sites_mut(),
            &mut TrialSeed::from_value(5).stream("faults"),
            &mut list,
        )
        .unwrap();
    let mut rng = TrialSeed::from_value(22).stream("train");
    let mut state = net.optimizer(optimizer);
    let (mut cache, mut gradients) = (Cache::default(), Gradients::default());
    let mut grad = vec![0.0; batch * 3];
    for step in 0..steps {
        // Few distinct states, so rows repeat and many columns go untouched.
        let hot: Vec<u32> = (0..batch)
            .map(|_| match step < every_state {
                true => rng.random_range(0..10u32),
                false => rng.random_range(0..5u32) * 2,
            })
            .collect();
        let target: Vec<f32> = hot
            .iter()
            .flat_map(|&h| [h as f32 / 10.0, -0.3, 0.2])
            .collect();
        if one_hot {
            net.forward_batch_one_hot(&hot, &mut cache);
        } else {
            let mut dense = vec![0.0; batch * inputs];
            hot.iter()
                .enumerate()
                .for_each(|(b, &h)| dense[b * inputs + h as usize] = 1.0);
            net.forward_batch(&dense, batch, &mut cache);
        }
        loss::huber(cache.output(), &target, 1.0, &mut grad);
        net.backward(&cache, &grad, &mut gradients);
        net.apply(&mut state, &gradients, &mut rng);
    }
    for fault in &list.faults {
        let word = net.layers()[0].weights.word(fault.index as usize);
        assert_eq!(word >> fault.bit & 1, 1, "a stuck bit survives the updates");
    }
    net
}

#[test]
fn one_hot_passes_learn_exactly_as_dense_ones() {
    for optimizer in [Optimizer::adam(0.01), Optimizer::Sgd { learning_rate: 0.1 }] {
        assert_eq!(
            learn_one_hot(true, optimizer, 300, 100),
            learn_one_hot(false, optimizer, 300, 100),
            "{optimizer:?}"
        );
    }
}

#[test]
fn lazy_adam_moves_only_the_columns_of_states_in_the_batch() {
    // Odd states leave the batches after step 100.
    let lazy_at = |steps| learn_one_hot(true, Optimizer::lazy_adam(0.01), steps, 100);
    let (start, last_odd, lazy) = (lazy_at(0), lazy_at(100), lazy_at(300));
    let eager = learn_one_hot(true, Optimizer::adam(0.01), 300, 100);
    let eager_at_100 = learn_one_hot(true, Optimizer::adam(0.01), 100, 100);
    let inputs = start.inputs();
    let weights = |net: &Mlp| net.layers()[0].weights.words().to_vec();
    let (start, last_odd, lazy) = (weights(&start), weights(&last_odd), weights(&lazy));
    let (eager, eager_at_100) = (weights(&eager), weights(&eager_at_100));
    let odd = |i: &usize| i % inputs % 2 == 1 && i % inputs < 10;
    let even = |i: &usize| (i % inputs).is_multiple_of(2) && i % inputs < 10;
    let changed = |a: &[u32], b: &[u32], which: &dyn Fn(&usize) -> bool| {
        (0..a.len()).filter(|i| which(i) && a[*i] != b[*i]).count()
    };
    // Under LazyAdam the odd columns stop with their last batch; Adam's momentum moves them on.
    assert_eq!(changed(&last_odd, &lazy, &odd), 0);
    assert!(changed(&eager_at_100, &eager, &odd) > 0);
    // Both learned in the columns they saw.
    assert!(changed(&start, &last_odd, &odd) > 0 && changed(&last_odd, &lazy, &even) > 0);
    let lazy = lazy_at(300);
    // LazyAdam learns the targets: the Q-value of each visited state is near its target.
    let mut net = lazy.clone();
    for state in (0..10).step_by(2) {
        let mut input = vec![0.0; inputs];
        input[state] = 1.0;
        let q = net.forward(&input, &mut |_| {}).to_vec();
        assert!(
            (q[0] - state as f32 / 10.0).abs() < 0.1,
            "state {state}: {q:?}"
        );
    }
}

#[test]
fn a_shapes_site_words_are_the_sites_of_its_network() {
    let formats = Formats {
        weights: Format::fixed(1, 4, 11),
        activations: Format::fixed(1, 7, 8),
    };
    for shape in [
        Shape {
            inputs: 25,
            hidden: vec![64],
            outputs: 4,
        },
        Shape {
            inputs: 3,
            hidden: vec![5, 7],
            outputs: 2,
        },
    ] {
        let net = network(&shape, formats, 1);
        let mut built: Vec<(String, usize)> = net
            .sites()
            .iter()
            .map(|b| (b.name().to_string(), b.len()))
            .collect();
        let mut named = shape.site_words();
        built.sort();
        named.sort();
        assert_eq!(named, built);
    }
}
