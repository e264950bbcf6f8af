//! [`Network`]: the one contract of navfi's networks ([`crate::Mlp`], [`crate::c3f2::C3f2`]),
//! so that agents, campaigns and the injector ask a network for its fault sites instead of
//! listing them.

use navfi_core::{Buffer, Format};

/// A network whose every tensor of state is a fault site.
///
/// Promises: [`sites`](Self::sites) lists every site once, the parameters first (in
/// [`parameters`](Self::parameters) order), then the inference buffers a pass writes, in the
/// order a pass writes them; the `_mut` forms list the same buffers in the same order; names
/// are unique within a network.
pub trait Network {
    /// Every fault site, to read.
    fn sites(&self) -> Vec<&Buffer>;
    /// Every fault site, to write or inject into.
    fn sites_mut(&mut self) -> Vec<&mut Buffer>;
    /// The parameter buffers (weights and biases), to read.
    fn parameters(&self) -> Vec<&Buffer>;
    /// The parameter buffers, to write or inject into.
    fn parameters_mut(&mut self) -> Vec<&mut Buffer>;
    /// One inference pass of `input` through the sites; `hook` gets each inference buffer
    /// right after it is written and before it is read (dynamic faults). Returns the
    /// output buffer's values.
    fn forward(&mut self, input: &[f32], hook: &mut dyn FnMut(&mut Buffer)) -> &[f32];

    /// Every site's name and format, in [`sites`](Self::sites) order.
    fn site_formats(&self) -> Vec<(String, Format)> {
        self.sites()
            .iter()
            .map(|buffer| (buffer.name().to_string(), buffer.format()))
            .collect()
    }
}

/// Implements [`Network`] by the type's inherent methods of the same names.
macro_rules! network_by_inherent_methods {
    ($type:ty) => {
        impl Network for $type {
            fn sites(&self) -> Vec<&Buffer> {
                <$type>::sites(self)
            }
            fn sites_mut(&mut self) -> Vec<&mut Buffer> {
                <$type>::sites_mut(self)
            }
            fn parameters(&self) -> Vec<&Buffer> {
                <$type>::parameters(self)
            }
            fn parameters_mut(&mut self) -> Vec<&mut Buffer> {
                <$type>::parameters_mut(self)
            }
            fn forward(&mut self, input: &[f32], hook: &mut dyn FnMut(&mut Buffer)) -> &[f32] {
                <$type>::forward(self, input, hook)
            }
        }
    };
}

network_by_inherent_methods!(crate::Mlp);
network_by_inherent_methods!(crate::c3f2::C3f2);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Formats, Mlp, Shape, c3f2::C3f2};
    use navfi_core::TrialSeed;

    /// The contract's promises, for any network.
    fn keeps_the_contract(network: &mut dyn Network) {
        let names: Vec<String> = network.site_formats().into_iter().map(|(n, _)| n).collect();
        let parameters: Vec<String> = network
            .parameters()
            .iter()
            .map(|b| b.name().to_string())
            .collect();
        assert_eq!(names[..parameters.len()], parameters[..]);
        let mutable: Vec<String> = network
            .sites_mut()
            .iter()
            .map(|b| b.name().to_string())
            .collect();
        assert_eq!(mutable, names);
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "{names:?}");
        // A pass hands every inference buffer to the hook, in site order.
        let inputs = network.sites()[parameters.len()].len();
        let mut seen = Vec::new();
        network.forward(&vec![0.5; inputs], &mut |b| seen.push(b.name().to_string()));
        assert_eq!(seen, names[parameters.len()..]);
    }

    #[test]
    fn mlp_and_c3f2_keep_the_network_contract() {
        let formats = Formats {
            weights: Format::fixed(1, 4, 11),
            activations: Format::fixed(1, 7, 8),
        };
        let rng = &mut TrialSeed::from_value(3).stream("init");
        let shape = Shape {
            inputs: 6,
            hidden: vec![5, 4],
            outputs: 3,
        };
        keeps_the_contract(&mut Mlp::new(&shape, formats, rng).unwrap());
        keeps_the_contract(&mut C3f2::new(formats, rng).unwrap());
    }
}
