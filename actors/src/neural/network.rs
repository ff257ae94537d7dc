//! The feed-forward network 𝒩 of paper §III-A: sigmoid hidden layers and one
//! sigmoid output read as Prob(occ | s).
//!
//! This module holds the weights and the forward pass. Training (back-propagation
//! with momentum, adaptive learning rate, incremental growth) is in
//! [`super::train`]; the fast whole-grid evaluation is in [`super::grid`]; the
//! file format is in [`super::file`].

use nalgebra::{DMatrix, DVector};
use rand::Rng;

/// Number of network inputs: ⟨s1, s2, s3, θ, d⟩, each normalized to [0, 1].
pub const INPUTS: usize = 5;

/// The logistic function, the activation of every unit.
#[inline]
pub fn sigmoid(a: f64) -> f64 {
    1.0 / (1.0 + (-a).exp())
}

/// One fully connected layer of sigmoid units.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    /// `units × inputs`: row `u` holds the incoming weights of unit `u`.
    pub weights: DMatrix<f64>,
    /// One bias per unit.
    pub bias: DVector<f64>,
}

impl Layer {
    /// A layer with small random weights in `[-scale, scale]`.
    pub fn random(units: usize, inputs: usize, scale: f64, rng: &mut impl Rng) -> Layer {
        Layer {
            weights: DMatrix::from_fn(units, inputs, |_, _| rng.random_range(-scale..=scale)),
            bias: DVector::from_fn(units, |_, _| rng.random_range(-scale..=scale)),
        }
    }

    /// Number of units (outputs) of the layer.
    pub fn units(&self) -> usize {
        self.weights.nrows()
    }

    /// Number of inputs of the layer.
    pub fn inputs(&self) -> usize {
        self.weights.ncols()
    }

    /// Writes the activations for `input` into `out` (no allocation).
    pub fn forward_into(&self, input: &DVector<f64>, out: &mut DVector<f64>) {
        out.copy_from(&self.bias);
        out.gemv(1.0, &self.weights, input, 1.0);
        out.apply(|a| *a = sigmoid(*a));
    }
}

/// A feed-forward network: hidden layers then one output unit.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    /// Hidden layers first, the single-unit output layer last.
    pub layers: Vec<Layer>,
}

impl Network {
    /// A network with the given hidden layer sizes and random weights.
    pub fn random(hidden: &[usize], scale: f64, rng: &mut impl Rng) -> Network {
        let mut layers = Vec::with_capacity(hidden.len() + 1);
        let mut inputs = INPUTS;
        for &units in hidden {
            layers.push(Layer::random(units, inputs, scale, rng));
            inputs = units;
        }
        layers.push(Layer::random(1, inputs, scale, rng));
        Network { layers }
    }

    /// The hidden layer sizes (the architecture).
    pub fn hidden(&self) -> Vec<usize> {
        self.layers[..self.layers.len().saturating_sub(1)]
            .iter()
            .map(Layer::units)
            .collect()
    }

    /// Total number of hidden units.
    pub fn hidden_units(&self) -> usize {
        self.hidden().iter().sum()
    }

    /// Number of hidden layers.
    pub fn hidden_layers(&self) -> usize {
        self.layers.len().saturating_sub(1)
    }

    /// Prob(occ | input) for one normalized input (allocates; for tests and
    /// evaluation — the grid uses [`super::grid::GridInterpreter`]).
    pub fn predict(&self, input: &[f64; INPUTS]) -> f64 {
        let mut activation = DVector::from_column_slice(input);
        for layer in &self.layers {
            let mut out = DVector::zeros(layer.units());
            layer.forward_into(&activation, &mut out);
            activation = out;
        }
        activation[0]
    }

    /// A copy with one more unit in hidden layer `layer`.
    ///
    /// The new unit gets random incoming and outgoing weights like a fresh
    /// network's: big enough that its gradient does not vanish, so it can leave
    /// the plateau the smaller network was stuck on.
    pub fn with_unit_added(&self, layer: usize, scale: f64, rng: &mut impl Rng) -> Network {
        let mut next = self.clone();
        let grown = &mut next.layers[layer];
        let inputs = grown.inputs();
        let units = grown.units();
        grown.weights = grown.weights.clone().insert_row(units, 0.0);
        for c in 0..inputs {
            grown.weights[(units, c)] = rng.random_range(-scale..=scale);
        }
        grown.bias = grown
            .bias
            .clone()
            .insert_row(units, rng.random_range(-scale..=scale));
        let following = &mut next.layers[layer + 1];
        let outgoing = rng.random_range(-scale..=scale);
        following.weights = following.weights.clone().insert_column(units, outgoing);
        next
    }

    /// A copy with a new one-unit hidden layer inserted just below the output.
    ///
    /// The new unit takes over the old output's incoming weights (so it starts
    /// computing the old Prob(occ | s)) and the new output maps it through an
    /// increasing sigmoid; training then adapts both.
    pub fn with_layer_added(&self, rng: &mut impl Rng) -> Network {
        // The old output layer stays in place and becomes the new hidden layer.
        let mut next = self.clone();
        // sigmoid(6·h − 3) is close to h over (0, 1) and increasing.
        let jitter = rng.random_range(-0.01..=0.01);
        next.layers.push(Layer {
            weights: DMatrix::from_element(1, 1, 6.0 + jitter),
            bias: DVector::from_element(1, -3.0),
        });
        next
    }

    /// Mean cross-entropy (natural log, per pattern) over normalized inputs and 0/1 targets.
    pub fn mean_cross_entropy(&self, inputs: &[[f64; INPUTS]], targets: &[f64]) -> f64 {
        if inputs.is_empty() {
            return 0.0;
        }
        let total: f64 = inputs
            .iter()
            .zip(targets)
            .map(|(x, &t)| cross_entropy(self.predict(x), t))
            .sum();
        total / inputs.len() as f64
    }
}

/// The cross-entropy of one prediction `y` for target `t`, with `y` kept away
/// from 0 and 1 so that a confident mistake costs a large but finite amount.
pub fn cross_entropy(y: f64, t: f64) -> f64 {
    let y = y.clamp(1e-7, 1.0 - 1e-7);
    -(t * y.ln() + (1.0 - t) * (1.0 - y).ln())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    #[test]
    fn adding_a_unit_keeps_shapes_consistent_and_nearly_the_same_output() {
        let mut rng = Pcg64::seed_from_u64(3);
        let net = Network::random(&[2, 3], 0.5, &mut rng);
        let x = [0.1, 0.7, 0.3, 0.5, 0.9];
        let before = net.predict(&x);
        let grown = net.with_unit_added(0, 0.5, &mut rng);
        assert_eq!(grown.hidden(), vec![3, 3]);
        assert_eq!(grown.layers[1].inputs(), 3);
        // One more sigmoid with weights ≤ 0.5 moves the output logit by ≤ 0.5.
        assert!((grown.predict(&x) - before).abs() < 0.13);
        let deeper = net.with_layer_added(&mut rng);
        assert_eq!(deeper.hidden(), vec![2, 3, 1]);
        // sigmoid(6h − 3) stays within 0.08 of h on (0, 1).
        assert!((deeper.predict(&x) - before).abs() < 0.08);
    }

    #[test]
    fn cross_entropy_is_finite_at_the_extremes() {
        assert!(cross_entropy(0.0, 1.0).is_finite());
        assert!((cross_entropy(0.5, 1.0) - std::f64::consts::LN_2).abs() < 1e-12);
        assert!(cross_entropy(1.0, 1.0) < 1e-6);
    }
}
