//! The training loss (paper eq. 6–10): per-modality mean squared error of the t+1
//! prediction, averaged over each modality's dimensions, summed over the valid time steps
//! of each sequence, averaged over the batch; plus the auxiliary attention loss between the
//! points the recurrent part predicts for t+1 and the points the encoder extracts at t+1.

use burn::prelude::*;

/// Weights of the loss terms (default 1 each); build with [`LossWeightsConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossWeights {
    /// Predicted image vs the next image.
    pub image: f64,
    /// Predicted attention points vs the points encoded from the next image.
    pub attention: f64,
    /// Predicted commanded joints.
    pub commands: f64,
    /// Predicted measured joints.
    pub joints: f64,
    /// Predicted torques.
    pub torques: f64,
}

/// Configuration of [`LossWeights`].
#[derive(Config, Debug, PartialEq)]
pub struct LossWeightsConfig {
    /// Predicted image vs the next image.
    #[config(default = 1.0)]
    pub image: f64,
    /// Predicted attention points vs the points encoded from the next image.
    #[config(default = 1.0)]
    pub attention: f64,
    /// Predicted commanded joints.
    #[config(default = 1.0)]
    pub commands: f64,
    /// Predicted measured joints.
    #[config(default = 1.0)]
    pub joints: f64,
    /// Predicted torques.
    #[config(default = 1.0)]
    pub torques: f64,
}

impl LossWeightsConfig {
    /// The weights.
    pub fn init(&self) -> LossWeights {
        LossWeights {
            image: self.image,
            attention: self.attention,
            commands: self.commands,
            joints: self.joints,
            torques: self.torques,
        }
    }
}

/// Masked sequence MSE: `pred`, `target` `[b, t, d]`, `mask` `[b, t]` (1 for valid steps,
/// 0 for padding) → scalar `[1]`: Σ_t mask · mean_d (pred − target)², averaged over b.
pub fn sequence_mse(pred: Tensor<3>, target: Tensor<3>, mask: Tensor<2>) -> Tensor<1> {
    let [b, t, _] = pred.dims();
    let per_step = (pred - target).powi_scalar(2).mean_dim(2).reshape([b, t]); // [b, t]
    (per_step * mask).sum().div_scalar(b as f64) // [1]
}

/// A mask `[b, t]` with ones for the first `lengths[i]` steps of sequence `i`.
pub fn length_mask(lengths: &[usize], steps: usize, device: &Device) -> Tensor<2> {
    let data: Vec<f32> = lengths
        .iter()
        .flat_map(|&l| (0..steps).map(move |t| if t < l { 1.0 } else { 0.0 }))
        .collect();
    Tensor::<1>::from_floats(data.as_slice(), device).reshape([lengths.len(), steps])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masked_mse_ignores_padding_and_sums_over_time() {
        let d = Device::default();
        // Two sequences of 3 steps, 2 dims; errors of 1 everywhere, 2 in the padded step.
        let pred = Tensor::<1>::from_floats(
            [
                1.0f32, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0,
            ]
            .as_slice(),
            &d,
        )
        .reshape([2, 3, 2]);
        let target = Tensor::<3>::zeros([2, 3, 2], &d);
        let mask = length_mask(&[3, 2], 3, &d);
        let loss = sequence_mse(pred, target, mask).into_scalar::<f32>();
        // Sequence 0: 3 steps × 1; sequence 1: 2 valid steps × 1 (the padded 4 ignored) → 5 / 2.
        assert!((loss - 2.5).abs() < 1e-6, "{loss}");
    }
}
