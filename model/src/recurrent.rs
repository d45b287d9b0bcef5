//! The recurrent part of the model, in the paper's three variants (Fig. 2(b)), built from
//! one LSTM cell type and one per-modality head type:
//!
//! - (i) [`Variant::Single`]: one LSTM over all modalities (eq. 1); heads from its state.
//! - (ii) [`Variant::Separate`]: one LSTM per modality, integrated feed-forward by a latter
//!   LSTM whose state feeds every head.
//! - (iii) [`Variant::SensoryUnion`]: sensory LSTMs per modality with their own heads, and a
//!   union LSTM over the previous sensory states whose state is fed back into every sensory
//!   LSTM (eq. 2–5).
//!
//! Modalities, in order: attention points (2K), commanded joints, measured joints, torques.

use crate::attention::LEAKY_SLOPE;
use crate::fastconv::{Kernels, fast_path_applies};
use crate::fastlstm::fused_lstm_gates;
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{leaky_relu, sigmoid, tanh};
use serde::{Deserialize, Serialize};

/// Which recurrent part (written `i`, `ii`, `iii` in configurations and on the command line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Variant {
    /// (i) one LSTM.
    #[serde(rename = "i")]
    #[cfg_attr(feature = "clap", value(name = "i", alias = "single"))]
    Single,
    /// (ii) separate RNNs integrated by a latter RNN.
    #[serde(rename = "ii")]
    #[cfg_attr(feature = "clap", value(name = "ii", alias = "separate"))]
    Separate,
    /// (iii) sensory RNNs and a union RNN with feedback.
    #[serde(rename = "iii")]
    #[cfg_attr(feature = "clap", value(name = "iii", alias = "sensory-union"))]
    SensoryUnion,
}

impl Variant {
    /// All variants, in the paper's order.
    pub const ALL: [Variant; 3] = [Self::Single, Self::Separate, Self::SensoryUnion];

    /// The paper's name: `i`, `ii` or `iii`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Single => "i",
            Self::Separate => "ii",
            Self::SensoryUnion => "iii",
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({})", self.name())
    }
}

/// An LSTM cell: gates from one input projection and one recurrent projection.
///
/// `forward`: input `[b, d_in]`, state (h, c) `[b, d_h]` each → new (h, c).
#[derive(Module, Debug)]
pub struct LstmCell {
    input: Linear,
    recurrent: Linear,
    hidden: usize,
    #[module(skip)]
    kernels: Kernels,
}

/// Configuration of [`LstmCell`].
#[derive(Config, Debug)]
pub struct LstmCellConfig {
    /// Input size.
    pub d_input: usize,
    /// Hidden size.
    pub d_hidden: usize,
}

impl LstmCellConfig {
    /// Builds the cell.
    pub fn init(&self, device: &Device) -> LstmCell {
        LstmCell {
            input: LinearConfig::new(self.d_input, 4 * self.d_hidden).init(device),
            recurrent: LinearConfig::new(self.d_hidden, 4 * self.d_hidden)
                .with_bias(false)
                .init(device),
            hidden: self.d_hidden,
            kernels: Kernels::default(),
        }
    }
}

/// Hidden and cell state of one LSTM cell, `[b, d_h]` each.
#[derive(Debug, Clone)]
pub struct CellState {
    /// Hidden state h.
    pub h: Tensor<2>,
    /// Cell state c.
    pub c: Tensor<2>,
}

impl LstmCell {
    /// Zero state for `batch` sequences.
    pub fn zero_state(&self, batch: usize, device: &Device) -> CellState {
        CellState {
            h: Tensor::zeros([batch, self.hidden], device),
            c: Tensor::zeros([batch, self.hidden], device),
        }
    }

    /// Chooses the implementation: [`Kernels::Fast`] fuses the gates into one operation
    /// on burn-flex ([`crate::fastlstm`]); the same results to float precision.
    pub fn set_kernels(&mut self, kernels: Kernels) {
        self.kernels = kernels;
    }

    /// The input projection's weight (for tests of its gradient).
    #[cfg(test)]
    pub(crate) fn input_weight(&self) -> Tensor<2> {
        self.input.weight.val()
    }

    /// One step.
    pub fn forward(&self, x: Tensor<2>, state: &CellState) -> CellState {
        let gates = self.input.forward(x) + self.recurrent.forward(state.h.clone()); // [b, 4h]
        if self.kernels == Kernels::Fast && fast_path_applies(&gates) {
            let (h, c) = fused_lstm_gates(gates, state.c.clone());
            return CellState { h, c };
        }
        let n = self.hidden;
        let i = sigmoid(gates.clone().narrow(1, 0, n));
        let f = sigmoid(gates.clone().narrow(1, n, n));
        let g = tanh(gates.clone().narrow(1, 2 * n, n));
        let o = sigmoid(gates.narrow(1, 3 * n, n));
        let c = f * state.c.clone() + i * g;
        let h = o * tanh(c.clone());
        CellState { h, c }
    }
}

/// A per-modality head: Linear → LeakyReLU. `forward`: `[b, d_h]` → `[b, d_m]`.
#[derive(Module, Debug)]
pub struct Head {
    linear: Linear,
}

impl Head {
    fn new(d_in: usize, d_out: usize, device: &Device) -> Self {
        Self {
            linear: LinearConfig::new(d_in, d_out).init(device),
        }
    }

    /// Predicts the modality.
    pub fn forward(&self, h: Tensor<2>) -> Tensor<2> {
        leaky_relu(self.linear.forward(h), LEAKY_SLOPE)
    }
}

/// Configuration of [`RecurrentPart`] (defaults: Table I).
#[derive(Config, Debug)]
pub struct RecurrentConfig {
    /// Which variant.
    pub variant: Variant,
    /// Number of attention points K (the points modality has 2K values).
    pub points: usize,
    /// Values per joint modality (7 joints + gripper).
    #[config(default = 8)]
    pub joint_dim: usize,
    /// Values of the other modality m (8 torques, 6 wrench values or 14 for both).
    #[config(default = 8)]
    pub other_dim: usize,
    /// Units of (i)'s single LSTM (120, so that its weights match (iii)'s).
    #[config(default = 120)]
    pub single_units: usize,
    /// Units of each sensory / separate LSTM.
    #[config(default = 50)]
    pub sensory_units: usize,
    /// Units of (iii)'s union LSTM.
    #[config(default = 20)]
    pub union_units: usize,
    /// Units of (ii)'s latter LSTM (35, so that its weights match (iii)'s).
    #[config(default = 35)]
    pub latter_units: usize,
}

/// The recurrent part: cells and heads of one variant.
#[derive(Module, Debug)]
pub struct RecurrentPart {
    #[module(skip)]
    variant: Variant,
    dims: Vec<usize>,
    /// (i): one cell; (ii): one per modality + the latter; (iii): one per modality + union.
    cells: Vec<LstmCell>,
    /// One per modality.
    heads: Vec<Head>,
}

/// The state of every cell of a [`RecurrentPart`], in the order of its cells.
#[derive(Debug, Clone)]
pub struct RecurrentState {
    /// One state per cell.
    pub cells: Vec<CellState>,
}

impl RecurrentState {
    /// The states of several batches stacked into one batch, in the order given (every
    /// state of the same part).
    pub fn cat(states: &[&Self]) -> Self {
        let cells = states.first().map_or(0, |s| s.cells.len());
        let stack = |f: fn(&CellState) -> &Tensor<2>, i: usize| {
            Tensor::cat(states.iter().map(|s| f(&s.cells[i]).clone()).collect(), 0)
        };
        Self {
            cells: (0..cells)
                .map(|i| CellState {
                    h: stack(|c| &c.h, i),
                    c: stack(|c| &c.c, i),
                })
                .collect(),
        }
    }

    /// The state of each row of the batch, as a batch of one each.
    pub fn rows(&self) -> Vec<Self> {
        let b = self.cells.first().map_or(0, |c| c.h.dims()[0]);
        (0..b)
            .map(|r| Self {
                cells: self
                    .cells
                    .iter()
                    .map(|c| CellState {
                        h: c.h.clone().narrow(0, r, 1),
                        c: c.c.clone().narrow(0, r, 1),
                    })
                    .collect(),
            })
            .collect()
    }
}

impl RecurrentConfig {
    /// Sizes of the modalities: points 2K, commands, joints, the other modality m.
    pub fn modality_dims(&self) -> Vec<usize> {
        vec![
            2 * self.points,
            self.joint_dim,
            self.joint_dim,
            self.other_dim,
        ]
    }

    /// Builds the recurrent part.
    pub fn init(&self, device: &Device) -> RecurrentPart {
        let dims = self.modality_dims();
        let total: usize = dims.iter().sum();
        let cell = |i, h| LstmCellConfig::new(i, h).init(device);
        let (cells, heads) = match self.variant {
            Variant::Single => (
                vec![cell(total, self.single_units)],
                dims.iter()
                    .map(|&d| Head::new(self.single_units, d, device))
                    .collect(),
            ),
            Variant::Separate => {
                let mut cells: Vec<LstmCell> =
                    dims.iter().map(|&d| cell(d, self.sensory_units)).collect();
                cells.push(cell(dims.len() * self.sensory_units, self.latter_units));
                let heads = dims
                    .iter()
                    .map(|&d| Head::new(self.latter_units, d, device))
                    .collect();
                (cells, heads)
            }
            Variant::SensoryUnion => {
                let mut cells: Vec<LstmCell> = dims
                    .iter()
                    .map(|&d| cell(d + self.union_units, self.sensory_units))
                    .collect();
                cells.push(cell(dims.len() * self.sensory_units, self.union_units));
                let heads = dims
                    .iter()
                    .map(|&d| Head::new(self.sensory_units, d, device))
                    .collect();
                (cells, heads)
            }
        };
        RecurrentPart {
            variant: self.variant,
            dims,
            cells,
            heads,
        }
    }
}

/// Names of the modalities, in order.
pub const MODALITIES: [&str; 4] = ["points", "commands", "joints", "torques"];

impl RecurrentPart {
    /// Names of the cells, in the order of [`RecurrentState::cells`]: (i) `lstm`;
    /// (ii) one per modality then `latter`; (iii) one per modality then `union`.
    pub fn cell_names(&self) -> Vec<String> {
        match self.variant {
            Variant::Single => vec!["lstm".into()],
            Variant::Separate | Variant::SensoryUnion => {
                let last = if self.variant == Variant::Separate {
                    "latter"
                } else {
                    "union"
                };
                MODALITIES
                    .iter()
                    .map(|m| m.to_string())
                    .chain(std::iter::once(last.to_string()))
                    .collect()
            }
        }
    }

    /// Chooses the implementation of the cells' gates ([`LstmCell::set_kernels`]).
    pub fn set_kernels(&mut self, kernels: Kernels) {
        for cell in &mut self.cells {
            cell.set_kernels(kernels);
        }
    }

    /// The variant.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// Zero state for `batch` sequences.
    pub fn zero_state(&self, batch: usize, device: &Device) -> RecurrentState {
        RecurrentState {
            cells: self
                .cells
                .iter()
                .map(|c| c.zero_state(batch, device))
                .collect(),
        }
    }

    /// One time step: the current value of every modality (`[b, d_m]` each, in modality
    /// order) → the prediction of every modality for the next step, and the new state.
    pub fn step(
        &self,
        inputs: &[Tensor<2>],
        state: &RecurrentState,
    ) -> (Vec<Tensor<2>>, RecurrentState) {
        let m = self.dims.len();
        match self.variant {
            Variant::Single => {
                let x = Tensor::cat(inputs.to_vec(), 1); // [b, Σ d_m]
                let s = self.cells[0].forward(x, &state.cells[0]);
                let out = self.heads.iter().map(|h| h.forward(s.h.clone())).collect();
                (out, RecurrentState { cells: vec![s] })
            }
            Variant::Separate => {
                let sensory: Vec<CellState> = (0..m)
                    .map(|k| self.cells[k].forward(inputs[k].clone(), &state.cells[k]))
                    .collect();
                let x = Tensor::cat(sensory.iter().map(|s| s.h.clone()).collect(), 1); // [b, m·units]
                let latter = self.cells[m].forward(x, &state.cells[m]);
                let out = self
                    .heads
                    .iter()
                    .map(|h| h.forward(latter.h.clone()))
                    .collect();
                let mut cells = sensory;
                cells.push(latter);
                (out, RecurrentState { cells })
            }
            Variant::SensoryUnion => {
                // The union sees the previous sensory states; each sensory cell sees its
                // modality and the union state (eq. 2–5).
                let previous = Tensor::cat((0..m).map(|k| state.cells[k].h.clone()).collect(), 1);
                let union = self.cells[m].forward(previous, &state.cells[m]);
                let sensory: Vec<CellState> = (0..m)
                    .map(|k| {
                        let x = Tensor::cat(vec![inputs[k].clone(), union.h.clone()], 1);
                        self.cells[k].forward(x, &state.cells[k])
                    })
                    .collect();
                let out = sensory
                    .iter()
                    .zip(&self.heads)
                    .map(|(s, h)| h.forward(s.h.clone()))
                    .collect();
                let mut cells = sensory;
                cells.push(union);
                (out, RecurrentState { cells })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(dims: &[usize], b: usize, d: &Device) -> Vec<Tensor<2>> {
        dims.iter()
            .map(|&n| Tensor::ones([b, n], d).mul_scalar(0.5))
            .collect()
    }

    #[test]
    fn every_variant_steps_with_the_right_shapes() {
        let d = Device::default();
        for variant in [Variant::Single, Variant::Separate, Variant::SensoryUnion] {
            let config = RecurrentConfig::new(variant, 8);
            let part = config.init(&d);
            let dims = config.modality_dims();
            let state = part.zero_state(3, &d);
            let (out, next) = part.step(&inputs(&dims, 3, &d), &state);
            assert_eq!(out.len(), 4);
            for (o, n) in out.iter().zip(&dims) {
                assert_eq!(o.dims(), [3, *n], "{variant:?}");
            }
            assert_eq!(next.cells.len(), state.cells.len());
        }
    }

    #[test]
    fn parameter_counts_are_within_15_percent() {
        let d = Device::default();
        for k in [4, 8] {
            let counts: Vec<usize> = [Variant::Single, Variant::Separate, Variant::SensoryUnion]
                .into_iter()
                .map(|v| RecurrentConfig::new(v, k).init(&d).num_params())
                .collect();
            let max = *counts.iter().max().unwrap() as f64;
            let min = *counts.iter().min().unwrap() as f64;
            assert!(max / min <= 1.15, "K = {k}: parameter counts {counts:?}");
        }
    }

    /// (iii)'s union state reaches the sensory outputs in the same step; (ii) has no such
    /// feedback path.
    #[test]
    fn union_feedback_exists_only_in_iii() {
        let d = Device::default();
        for (variant, feedback) in [(Variant::SensoryUnion, true), (Variant::Separate, false)] {
            let config = RecurrentConfig::new(variant, 4);
            let part = config.init(&d);
            let x = inputs(&config.modality_dims(), 2, &d);
            let base = part.zero_state(2, &d);
            let mut changed = base.clone();
            let last = changed.cells.len() - 1;
            changed.cells[last].h = Tensor::ones([2, changed.cells[last].h.dims()[1]], &d);
            changed.cells[last].c = Tensor::ones([2, changed.cells[last].c.dims()[1]], &d);
            // The sensory cells' new hidden states (before any head).
            let sensory = |s: &RecurrentState| -> Vec<f32> {
                s.cells[..last]
                    .iter()
                    .flat_map(|c| c.h.clone().into_data().try_to_vec::<f32>().unwrap())
                    .collect()
            };
            let (_, sa) = part.step(&x, &base);
            let (_, sb) = part.step(&x, &changed);
            let differs = sensory(&sa)
                .iter()
                .zip(sensory(&sb))
                .any(|(p, q)| (p - q).abs() > 1e-7);
            assert_eq!(differs, feedback, "{variant:?}: union → sensory path");
        }
    }
}

#[cfg(test)]
pub(crate) mod gradient_tests {
    use super::*;
    use burn::module::{ModuleVisitor, Param};
    use burn::tensor::Gradients;

    /// Counts parameters whose gradient is missing or zero.
    pub(crate) struct ZeroGrads<'a> {
        pub(crate) grads: &'a Gradients,
        pub(crate) total: usize,
        pub(crate) zero: usize,
    }

    impl ModuleVisitor for ZeroGrads<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.total += 1;
            let nonzero = param
                .val()
                .grad(self.grads)
                .is_some_and(|g| g.abs().sum().into_scalar::<f32>() > 0.0);
            if !nonzero {
                self.zero += 1;
            }
        }
    }

    /// Every parameter of every variant receives a non-zero gradient from a loss on all
    /// predictions over a few steps.
    #[test]
    fn every_parameter_gets_a_gradient() {
        let d = Device::default().autodiff();
        for variant in [Variant::Single, Variant::Separate, Variant::SensoryUnion] {
            let config = RecurrentConfig::new(variant, 4);
            let part = config.init(&d);
            let dims = config.modality_dims();
            let mut state = part.zero_state(2, &d);
            let mut loss = Tensor::<1>::zeros([1], &d);
            for t in 0..3 {
                let x: Vec<Tensor<2>> = dims
                    .iter()
                    .map(|&n| Tensor::ones([2, n], &d).mul_scalar(0.1 * (t + 1) as f64))
                    .collect();
                let (out, next) = part.step(&x, &state);
                for o in out {
                    loss = loss + (o - 0.3).powi_scalar(2).sum();
                }
                state = next;
            }
            let grads = loss.backward();
            let mut check = ZeroGrads {
                grads: &grads,
                total: 0,
                zero: 0,
            };
            part.visit(&mut check);
            assert!(check.total > 0);
            assert_eq!(
                check.zero, 0,
                "{variant:?}: {} of {} parameters without gradient",
                check.zero, check.total
            );
        }
    }
}
