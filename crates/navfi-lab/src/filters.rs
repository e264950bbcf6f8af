//! What offline training did to a C3F2 policy: each parameter buffer's distance from the
//! initialisation its run started from, and conv1's filters as a picture, so a reader can
//! see whether the convolutions learned or are still their random start.

use navfi_nn::c3f2::C3f2;
use serde::Serialize;

/// How far one parameter buffer moved from its initial values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LayerChange {
    /// The site, e.g. `conv1.weights`.
    pub site: String,
    /// Words in the buffer.
    pub words: usize,
    /// Root mean square of the values now.
    pub rms: f64,
    /// Root mean square of the initial values.
    pub initial_rms: f64,
    /// Root mean square of the change, `now - initial`.
    pub rms_change: f64,
    /// `|now - initial| / |initial|` (Euclidean norms; 0: unchanged); `None` where the
    /// initial values are all 0 (biases start at 0).
    pub relative_distance: Option<f64>,
    /// Fraction of the words whose value differs from the initial one.
    pub changed_fraction: f64,
}

/// Each parameter buffer of `policy` against the same buffer of `initial` (the network its
/// training started from), in site order. Panics if the two have different shapes.
pub fn layer_changes(policy: &C3f2, initial: &C3f2) -> Vec<LayerChange> {
    policy
        .parameters()
        .iter()
        .zip(initial.parameters())
        .map(|(now, start)| {
            assert_eq!(now.len(), start.len(), "{}: another shape", now.name());
            let (now_values, start_values) = (now.values(), start.values());
            let squares = |v: &[f32]| v.iter().map(|&x| x as f64 * x as f64).sum::<f64>();
            let distance: f64 = now_values
                .iter()
                .zip(start_values)
                .map(|(&a, &b)| (a as f64 - b as f64).powi(2))
                .sum();
            let changed = now_values
                .iter()
                .zip(start_values)
                .filter(|(a, b)| a != b)
                .count();
            let n = now.len().max(1) as f64;
            LayerChange {
                site: now.name().to_string(),
                words: now.len(),
                rms: (squares(now_values) / n).sqrt(),
                initial_rms: (squares(start_values) / n).sqrt(),
                rms_change: (distance / n).sqrt(),
                relative_distance: (squares(start_values) > 0.0)
                    .then(|| (distance / squares(start_values)).sqrt()),
                changed_fraction: changed as f64 / n,
            }
        })
        .collect()
}

/// Filters a row of the picture.
const FILTERS_A_ROW: usize = 12;
/// Pixels a filter weight.
const SCALE: usize = 6;
/// Pixels between filters.
const GAP: usize = 2;

/// conv1's weights (`conv1.weights` as stored) of `network`.
pub fn conv1_weights(network: &C3f2) -> Vec<f32> {
    network
        .parameters()
        .iter()
        .find(|b| b.name() == "conv1.weights")
        .expect("a C3F2 has conv1.weights")
        .values()
        .to_vec()
}

/// conv1's filters (`weights`, as [`conv1_weights`] gives them, or a difference of two such)
/// as an RGB picture: 7 x 7 over the red, green and blue input planes, 12 a row, each
/// weight 6 x 6 pixels, each filter scaled on its own so that its largest magnitude is full
/// intensity (grey is 0, brighter a positive weight on that colour). Returns (width,
/// height, RGB bytes).
pub fn conv1_filters_picture(weights: &[f32]) -> (u32, u32, Vec<u8>) {
    let (kernel, channels) = (7, 3);
    let patch = kernel * kernel * channels;
    let filters = weights.len() / patch;
    let rows = filters.div_ceil(FILTERS_A_ROW);
    let cell = kernel * SCALE + GAP;
    let (width, height) = (FILTERS_A_ROW * cell + GAP, rows * cell + GAP);
    let mut rgb = vec![255u8; width * height * 3];
    for f in 0..filters {
        let w = &weights[f * patch..(f + 1) * patch];
        let largest = w
            .iter()
            .fold(0f32, |m, &v| m.max(v.abs()))
            .max(f32::MIN_POSITIVE);
        let (left, top) = (
            GAP + (f % FILTERS_A_ROW) * cell,
            GAP + (f / FILTERS_A_ROW) * cell,
        );
        for ky in 0..kernel {
            for kx in 0..kernel {
                // The patch index of (channel, ky, kx) is (c * k + ky) * k + kx (im2col).
                let colour: [u8; 3] = std::array::from_fn(|c| {
                    let v = w[(c * kernel + ky) * kernel + kx] / largest;
                    (127.5 + 127.5 * v).round().clamp(0.0, 255.0) as u8
                });
                for dy in 0..SCALE {
                    for dx in 0..SCALE {
                        let (x, y) = (left + kx * SCALE + dx, top + ky * SCALE + dy);
                        let at = 3 * (y * width + x);
                        rgb[at..at + 3].copy_from_slice(&colour);
                    }
                }
            }
        }
    }
    (width as u32, height as u32, rgb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfi_core::{Format, TrialSeed};
    use navfi_nn::Formats;

    fn network(seed: u64) -> C3f2 {
        let formats = Formats {
            weights: Format::fixed(1, 4, 11),
            activations: Format::fixed(1, 7, 8),
        };
        C3f2::new(formats, &mut TrialSeed::from_value(seed).stream("init")).unwrap()
    }

    #[test]
    fn an_unchanged_network_is_at_distance_zero_and_a_moved_layer_is_measured() {
        let start = network(1);
        let same = layer_changes(&start, &start);
        assert_eq!(same.len(), start.parameters().len());
        assert!(
            same.iter()
                .all(|l| l.rms_change == 0.0 && l.changed_fraction == 0.0)
        );
        assert_eq!(same[0].site, "conv1.weights");
        assert_eq!(same[0].relative_distance, Some(0.0));
        assert_eq!(same[1].site, "conv1.bias");
        assert_eq!(same[1].relative_distance, None, "biases start at 0");
        // Another initialisation is about sqrt(2) away (independent draws, equal spread).
        let other = layer_changes(&network(2), &start);
        let conv1 = &other[0];
        let relative = conv1.relative_distance.unwrap();
        assert!((relative - 2f64.sqrt()).abs() < 0.05, "{conv1:?}");
        assert!(conv1.changed_fraction > 0.9);
        assert!((conv1.rms - conv1.initial_rms).abs() < 0.005, "{conv1:?}");
    }

    #[test]
    fn the_filter_picture_has_a_cell_a_filter() {
        let (width, height, rgb) = conv1_filters_picture(&conv1_weights(&network(3)));
        // 96 filters: 8 rows of 12 cells of 7 x 6 pixels and a 2-pixel gap.
        assert_eq!((width, height), (12 * 44 + 2, 8 * 44 + 2));
        assert_eq!(rgb.len(), (width * height * 3) as usize);
        // The gap is white and a filter's cells are not all grey.
        assert_eq!(rgb[..3], [255, 255, 255]);
        let first = 3 * (2 * width as usize + 2);
        assert_ne!(rgb[first..first + 3], [255, 255, 255]);
    }
}
