//! The drone's C3F2 Double DQN agent (../shared/spec/drone.md): experience replay, a target
//! network, the original's rising greedy probability, Huber loss on the TD error (clipped to
//! +-1 by the loss's linear part), trained offline end to end ([`Trainable::All`]) or
//! fine-tuned with conv1-conv3 frozen ([`Trainable::Head`]), where the conv features of
//! every stored state are cached so that a learning step costs two dense layers.
//!
//! A run is resumable exactly: every random draw of iteration `t` comes from the stream
//! `iteration/t` of the run's seed, the replay memory stores poses (frames and features are
//! pure functions of a pose and the frozen layers, rebuilt on restore), and a
//! [`Snapshot`] holds the rest. `train`ing to N iterations, or to K, snapshotting, restoring
//! and going on to N, give the same network bit for bit.
//!
//! Observations: the frame's colour quantised to 8 bits a channel (a camera's image), then
//! standardised per image (mean 0, standard deviation 1), as the original feeds its network.

mod files;
mod flight;
mod settings;
#[cfg(test)]
mod tests;
mod trainer;

pub use files::{
    NETWORK, PolicyConfig, load_policy, load_policy_and_profile, policy_bytes, stored_profile,
};
pub use flight::{fly_under_faults, fly_under_faults_traced, profile, profile_poses};
pub use settings::{DroneSettings, Trainable};
pub use trainer::{
    DroneTrainer, Episode, FaultyTraining, Snapshot, Transition, initial_network,
    learner_site_formats, train_under_faults,
};

use crate::drone::camera::Frame;

/// Errors, saying why, unless `network` takes the drone's observation (1 x 3 x 103 x 103,
/// as [`observe`] makes it) to one value an action: what an imported policy must do to fly.
pub fn check_drone_network(network: &navfi_nn::OnnxNetwork) -> std::result::Result<(), String> {
    if network.inputs() == navfi_nn::c3f2::INPUTS && network.outputs() == crate::drone::ACTIONS {
        return Ok(());
    }
    Err(format!(
        "the ONNX model takes {:?} to {} values; the drone's takes 1 x 3 x 103 x 103 to {}",
        network.input_shape(),
        network.outputs(),
        crate::drone::ACTIONS
    ))
}

/// The network input of `frame`: colour quantised to 8 bits, standardised per image.
pub fn observe(frame: &Frame, out: &mut [f32]) {
    let quantised = frame
        .rgb
        .iter()
        .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round());
    for (o, q) in out.iter_mut().zip(quantised) {
        *o = q / 255.0;
    }
    standardise(out);
}

/// The network input of a camera image given as 8-bit pixels, height x width x channel
/// (what the Gymnasium drone environment returns): channel major in [0, 1], standardised per
/// image; the same values, to the bit, as [`observe`] of the frame the pixels came from.
/// `out` takes `pixels.len()` values; a length that is not 3 x 103 x 103 is
/// [`crate::Error::BadSetting`].
pub fn observe_image(pixels: &[u8], out: &mut [f32]) -> crate::Result<()> {
    let side = crate::drone::camera::SIDE;
    if pixels.len() != 3 * side * side || out.len() != pixels.len() {
        return Err(crate::Error::BadSetting {
            name: "observation",
            value: format!("{} pixels", pixels.len()),
            reason: "the drone's camera gives 103 x 103 x 3 (height x width x channel)",
        });
    }
    for channel in 0..3 {
        for pixel in 0..side * side {
            out[channel * side * side + pixel] = f32::from(pixels[pixel * 3 + channel]) / 255.0;
        }
    }
    standardise(out);
    Ok(())
}

/// Standardises `values` in place: mean 0, standard deviation 1 (over the slice).
fn standardise(values: &mut [f32]) {
    let n = values.len() as f64;
    let mean = values.iter().map(|&v| v as f64).sum::<f64>() / n;
    let variance = values
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    let scale = 1.0 / variance.sqrt().max(1e-6);
    for v in values {
        *v = ((*v as f64 - mean) * scale) as f32;
    }
}
