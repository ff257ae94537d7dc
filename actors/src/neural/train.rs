//! Training of the network 𝒩 by the paper's method (§III-A1).
//!
//! - On-line back-propagation with a momentum term, minimizing the cross-entropy
//!   (with a sigmoid output, the output delta is simply y − t).
//! - Adaptive learning rate: each *cycle* decreases η linearly from η_max to
//!   η_min over a fixed number of epochs; while the error is above the target
//!   and the last cycle still improved it significantly, η is restored to
//!   η_max and another cycle runs. The best weights seen are kept.
//! - Incremental architecture: start with one hidden unit; when training no
//!   longer lowers the error, try one more unit in each existing hidden layer
//!   and in a new hidden layer, keep whichever trains best, and stop as soon as
//!   the best candidate no longer lowers the error significantly.
//!
//! "Significantly" is judged on a held-out validation set, so growth stops
//! when a unit only fits the training data better. Everything is driven by
//! one seeded RNG: the same seed and data give the same network, bit for bit.

use cogmap_config::sections::neural::TrainingParams;
use nalgebra::{DMatrix, DVector};
use rand::Rng;

use super::network::{cross_entropy, Layer, Network, INPUTS};

/// Normalized patterns: inputs in [0, 1] and 0/1 targets.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Dataset {
    /// ⟨s1, s2, s3, θ, d⟩, normalized.
    pub inputs: Vec<[f64; INPUTS]>,
    /// 1 = the cell intersects an obstacle.
    pub targets: Vec<f64>,
}

impl Dataset {
    /// Number of patterns.
    pub fn len(&self) -> usize {
        self.inputs.len()
    }

    /// Whether there is no pattern.
    pub fn is_empty(&self) -> bool {
        self.inputs.is_empty()
    }

    /// Adds one pattern.
    pub fn push(&mut self, input: [f64; INPUTS], occupied: bool) {
        self.inputs.push(input);
        self.targets.push(if occupied { 1.0 } else { 0.0 });
    }

    /// Splits off the last `fraction` of the patterns (a validation set);
    /// with two patterns or more, each side keeps at least one.
    pub fn split(mut self, fraction: f64) -> (Dataset, Dataset) {
        let len = self.len();
        let keep = ((1.0 - fraction) * len as f64).round() as usize;
        let keep = if len >= 2 {
            keep.clamp(1, len - 1)
        } else {
            len
        };
        let held = Dataset {
            inputs: self.inputs.split_off(keep),
            targets: self.targets.split_off(keep),
        };
        (self, held)
    }
}

/// What training reports as it goes (the command logs it and moves a progress bar).
#[derive(Debug, Clone, PartialEq)]
pub enum TrainEvent {
    /// One epoch finished.
    Epoch {
        /// Hidden layer sizes being trained.
        hidden: Vec<usize>,
        /// Cycle number (from 0) within this architecture.
        cycle: usize,
        /// Epoch number (from 0) within the cycle.
        epoch: usize,
        /// Learning rate of this epoch.
        eta: f64,
        /// Mean cross-entropy over the training set during the epoch.
        train_error: f64,
    },
    /// One η cycle finished.
    Cycle {
        /// Hidden layer sizes being trained.
        hidden: Vec<usize>,
        /// Cycle number (from 0) within this architecture.
        cycle: usize,
        /// Mean cross-entropy on the validation set after the cycle.
        validation_error: f64,
    },
    /// A grown architecture was tried; `accepted` says whether it was kept.
    Candidate {
        /// Hidden layer sizes before growing.
        from: Vec<usize>,
        /// Hidden layer sizes of the candidate.
        to: Vec<usize>,
        /// Mean cross-entropy of the trained candidate on the validation set.
        validation_error: f64,
        /// Whether the candidate was kept (it lowered the error significantly).
        accepted: bool,
    },
}

/// The result of [`train_incremental`].
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The network kept.
    pub network: Network,
    /// Its mean cross-entropy on the validation set.
    pub validation_error: f64,
    /// Its mean cross-entropy on the training set.
    pub train_error: f64,
    /// Every architecture kept, in order, with its validation error.
    pub growth: Vec<(Vec<usize>, f64)>,
}

/// Buffers of one forward/backward pass, allocated once per training run.
struct Scratch {
    /// Activations: `activations[0]` is the input, then one per layer.
    activations: Vec<DVector<f64>>,
    /// Deltas (dE/d pre-activation), one per layer.
    deltas: Vec<DVector<f64>>,
    /// Momentum terms (the last weight and bias changes), one per layer.
    weight_velocity: Vec<DMatrix<f64>>,
    bias_velocity: Vec<DVector<f64>>,
}

impl Scratch {
    fn new(network: &Network) -> Scratch {
        let mut activations = vec![DVector::zeros(INPUTS)];
        activations.extend(network.layers.iter().map(|l| DVector::zeros(l.units())));
        Scratch {
            activations,
            deltas: network
                .layers
                .iter()
                .map(|l| DVector::zeros(l.units()))
                .collect(),
            weight_velocity: network
                .layers
                .iter()
                .map(|l| DMatrix::zeros(l.units(), l.inputs()))
                .collect(),
            bias_velocity: network
                .layers
                .iter()
                .map(|l| DVector::zeros(l.units()))
                .collect(),
        }
    }
}

/// One on-line back-propagation step on one pattern; returns its cross-entropy
/// before the update.
fn backprop_step(
    network: &mut Network,
    scratch: &mut Scratch,
    input: &[f64; INPUTS],
    target: f64,
    eta: f64,
    momentum: f64,
) -> f64 {
    scratch.activations[0].copy_from_slice(input);
    for (k, layer) in network.layers.iter().enumerate() {
        let (below, above) = scratch.activations.split_at_mut(k + 1);
        layer.forward_into(&below[k], &mut above[0]);
    }
    let last = network.layers.len() - 1;
    let y = scratch.activations[last + 1][0];
    // Cross-entropy with a sigmoid output: dE/da = y − t.
    scratch.deltas[last][0] = y - target;
    for k in (0..last).rev() {
        let (lower, upper) = scratch.deltas.split_at_mut(k + 1);
        let delta = &mut lower[k];
        delta.gemv_tr(1.0, &network.layers[k + 1].weights, &upper[0], 0.0);
        let h = &scratch.activations[k + 1];
        delta.zip_apply(h, |d, h| *d *= h * (1.0 - h));
    }
    for (k, layer) in network.layers.iter_mut().enumerate() {
        let delta = &scratch.deltas[k];
        let input = &scratch.activations[k];
        // Δw ← μ·Δw − η·δ·xᵀ; w ← w + Δw.
        scratch.weight_velocity[k].ger(-eta, delta, input, momentum);
        layer.weights += &scratch.weight_velocity[k];
        scratch.bias_velocity[k].axpy(-eta, delta, momentum);
        layer.bias += &scratch.bias_velocity[k];
    }
    cross_entropy(y, target)
}

/// Mean cross-entropy of `network` over `data`.
pub fn mean_error(network: &Network, data: &Dataset) -> f64 {
    network.mean_cross_entropy(&data.inputs, &data.targets)
}

/// Trains one architecture with η cycles until a cycle no longer improves the
/// validation error significantly (or the target or the cycle cap is reached).
/// Returns the best network seen and its validation error.
pub fn train_cycles(
    mut network: Network,
    train: &Dataset,
    validation: &Dataset,
    params: &TrainingParams,
    rng: &mut impl Rng,
    on_event: &mut dyn FnMut(TrainEvent),
) -> (Network, f64) {
    let hidden = network.hidden();
    let mut best = network.clone();
    let mut best_error = mean_error(&network, validation);
    let mut order: Vec<usize> = (0..train.len()).collect();
    let mut scratch = Scratch::new(&network);
    let epochs = params.epochs_per_cycle.max(1);
    for cycle in 0..params.max_cycles {
        for epoch in 0..epochs {
            let fraction = if epochs > 1 {
                epoch as f64 / (epochs - 1) as f64
            } else {
                0.0
            };
            let eta = params.eta_max - (params.eta_max - params.eta_min) * fraction;
            shuffle(&mut order, rng);
            let mut total = 0.0;
            for &i in &order {
                total += backprop_step(
                    &mut network,
                    &mut scratch,
                    &train.inputs[i],
                    train.targets[i],
                    eta,
                    params.momentum,
                );
            }
            on_event(TrainEvent::Epoch {
                hidden: hidden.clone(),
                cycle,
                epoch,
                eta,
                train_error: total / train.len().max(1) as f64,
            });
        }
        let error = mean_error(&network, validation);
        on_event(TrainEvent::Cycle {
            hidden: hidden.clone(),
            cycle,
            validation_error: error,
        });
        let significant = error < best_error * (1.0 - params.min_improvement);
        if error < best_error {
            best_error = error;
            best = network.clone();
        }
        if !significant || best_error <= params.target_error {
            break;
        }
    }
    (best, best_error)
}

/// The paper's incremental construction: one hidden unit first, then one unit
/// more at a time (in an existing layer or a new one, whichever trains best)
/// while that lowers the validation error significantly.
pub fn train_incremental(
    train: &Dataset,
    validation: &Dataset,
    params: &TrainingParams,
    rng: &mut impl Rng,
    on_event: &mut dyn FnMut(TrainEvent),
) -> TrainOutcome {
    let start = Network::random(&[1], params.init_scale, rng);
    let (mut current, mut current_error) =
        train_cycles(start, train, validation, params, rng, on_event);
    let mut growth = vec![(current.hidden(), current_error)];
    while current.hidden_units() < params.max_hidden_units && current_error > params.target_error {
        let mut candidates = Vec::new();
        for layer in 0..current.hidden_layers() {
            candidates.push(current.with_unit_added(layer, params.init_scale, rng));
        }
        if current.hidden_layers() < params.max_hidden_layers {
            candidates.push(current.with_layer_added(rng));
        }
        let mut best: Option<(Network, f64)> = None;
        for candidate in candidates {
            let (trained, error) =
                train_cycles(candidate, train, validation, params, rng, on_event);
            if best.as_ref().is_none_or(|(_, e)| error < *e) {
                best = Some((trained, error));
            }
        }
        let Some((network, error)) = best else { break };
        let accepted = error < current_error * (1.0 - params.min_improvement);
        on_event(TrainEvent::Candidate {
            from: current.hidden(),
            to: network.hidden(),
            validation_error: error,
            accepted,
        });
        if !accepted {
            break;
        }
        current = network;
        current_error = error;
        growth.push((current.hidden(), current_error));
    }
    TrainOutcome {
        train_error: mean_error(&current, train),
        network: current,
        validation_error: current_error,
        growth,
    }
}

/// Fisher–Yates shuffle driven by the training RNG (deterministic per seed).
fn shuffle(order: &mut [usize], rng: &mut impl Rng) {
    for i in (1..order.len()).rev() {
        let j = rng.random_range(0..=i);
        order.swap(i, j);
    }
}

/// The number of weights and biases of a network (its size as a model).
pub fn parameter_count(network: &Network) -> usize {
    network
        .layers
        .iter()
        .map(|l: &Layer| l.units() * (l.inputs() + 1))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    /// A small problem like the real one that a single unit cannot solve:
    /// the cell is occupied when its distance d lies in a band around the
    /// range read by the first sensor (free before, unknown-ish beyond).
    fn ring_problem(n: usize, seed: u64) -> Dataset {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut data = Dataset::default();
        for _ in 0..n {
            let theta: f64 = rng.random();
            let d: f64 = rng.random();
            let s1: f64 = rng.random();
            let occupied = (d - s1).abs() < 0.15;
            data.push([s1, 0.5, 0.5, theta, d], occupied);
        }
        data
    }

    fn small_params() -> TrainingParams {
        TrainingParams {
            epochs_per_cycle: 10,
            max_cycles: 4,
            eta_max: 0.1,
            eta_min: 0.005,
            momentum: 0.8,
            min_improvement: 0.01,
            max_hidden_units: 6,
            ..TrainingParams::default()
        }
    }

    #[test]
    fn training_reduces_cross_entropy() {
        let train = ring_problem(1500, 1);
        let validation = ring_problem(300, 2);
        let mut rng = Pcg64::seed_from_u64(7);
        let start = Network::random(&[4], 1.0, &mut rng);
        let before = mean_error(&start, &validation);
        let (trained, after) = train_cycles(
            start,
            &train,
            &validation,
            &small_params(),
            &mut rng,
            &mut |_| {},
        );
        assert!(after < before * 0.9, "before {before}, after {after}");
        assert!((mean_error(&trained, &validation) - after).abs() < 1e-12);
    }

    #[test]
    fn growth_adds_units_only_while_they_help() {
        let train = ring_problem(1500, 3);
        let validation = ring_problem(300, 4);
        let params = small_params();
        let mut rng = Pcg64::seed_from_u64(11);
        let mut events = Vec::new();
        let outcome = train_incremental(&train, &validation, &params, &mut rng, &mut |e| {
            events.push(e)
        });
        // The ring needs more than one unit: growth happened.
        assert!(outcome.network.hidden_units() > 1, "{:?}", outcome.growth);
        // Every kept step lowered the validation error significantly.
        for pair in outcome.growth.windows(2) {
            assert!(pair[1].1 < pair[0].1 * (1.0 - params.min_improvement));
            assert_eq!(
                pair[1].0.iter().sum::<usize>(),
                pair[0].0.iter().sum::<usize>() + 1
            );
        }
        // Growth stopped either at the cap or because the last candidate did not help.
        let rejected = events
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    TrainEvent::Candidate {
                        accepted: false,
                        ..
                    }
                )
            })
            .count();
        assert!(rejected == 1 || outcome.network.hidden_units() == params.max_hidden_units);
        assert_eq!(outcome.growth[0].0, vec![1]);
    }

    #[test]
    fn same_seed_same_weights() {
        let train = ring_problem(300, 5);
        let validation = ring_problem(100, 6);
        let params = TrainingParams {
            max_hidden_units: 3,
            ..small_params()
        };
        let run = |seed| {
            let mut rng = Pcg64::seed_from_u64(seed);
            train_incremental(&train, &validation, &params, &mut rng, &mut |_| {}).network
        };
        assert_eq!(run(9), run(9));
        assert_ne!(run(9), run(10));
    }

    #[test]
    fn split_keeps_every_pattern() {
        let data = ring_problem(100, 8);
        let (a, b) = data.clone().split(0.2);
        assert_eq!((a.len(), b.len()), (80, 20));
        assert_eq!(a.inputs[0], data.inputs[0]);
        assert_eq!(b.inputs[19], data.inputs[99]);
        let (a, b) = ring_problem(10, 8).split(0.01);
        assert_eq!((a.len(), b.len()), (9, 1));
        assert!(parameter_count(&Network::random(&[2], 0.1, &mut Pcg64::seed_from_u64(1))) == 15);
    }
}
