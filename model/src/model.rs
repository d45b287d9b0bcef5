//! The whole DPL model (paper Fig. 2): attention and feature encoders, the recurrent part,
//! the image decoder, and the t → t+1 prediction loss over padded sequences (eq. 6–10).

use crate::attention::{
    ConvStack, ConvStackConfig, ImageDecoder, ImageDecoderConfig, SpatialSoftmax,
    SpatialSoftmaxConfig,
};
use crate::loss::{LossWeights, length_mask, sequence_mse};
use crate::recurrent::{RecurrentConfig, RecurrentPart, RecurrentState, Variant};
use burn::prelude::*;

/// Configuration of [`DplModel`] (defaults: Table I).
#[derive(Config, Debug)]
pub struct DplConfig {
    /// The recurrent part.
    pub variant: Variant,
    /// Number of attention points K.
    pub points: usize,
    /// Values per joint modality.
    #[config(default = 8)]
    pub joint_dim: usize,
    /// Image side (pixels).
    #[config(default = 64)]
    pub image_size: usize,
    /// Spatial softmax temperature.
    #[config(default = 1e-4)]
    pub temperature: f64,
    /// Heatmap spread.
    #[config(default = 0.1)]
    pub heatmap_size: f64,
}

impl DplConfig {
    /// The recurrent part's configuration.
    pub fn recurrent(&self) -> RecurrentConfig {
        RecurrentConfig::new(self.variant, self.points).with_joint_dim(self.joint_dim)
    }

    /// Builds the model on `device`.
    pub fn init(&self, device: &Device) -> DplModel {
        DplModel {
            attention: ConvStackConfig::new(self.points).init(device),
            features: ConvStackConfig::new(self.points).init(device),
            softmax: SpatialSoftmaxConfig::new()
                .with_temperature(self.temperature)
                .init(),
            recurrent: self.recurrent().init(device),
            decoder: ImageDecoderConfig::new(self.points)
                .with_feature_size(self.image_size - 6)
                .with_heatmap_size(self.heatmap_size)
                .init(device),
            points: self.points,
        }
    }
}

/// The DPL model.
#[derive(Module, Debug)]
pub struct DplModel {
    attention: ConvStack,
    features: ConvStack,
    softmax: SpatialSoftmax,
    recurrent: RecurrentPart,
    decoder: ImageDecoder,
    points: usize,
}

/// What the model sees at one step (normalised): image `[b, 3, h, w]`, commands, joints,
/// torques `[b, d]` each.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Camera image in [0, 1].
    pub image: Tensor<4>,
    /// Commanded joints.
    pub commands: Tensor<2>,
    /// Measured joints.
    pub joints: Tensor<2>,
    /// Torques.
    pub torques: Tensor<2>,
}

/// The model's output at one step: predictions for the next step and the attention points.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// Predicted next image `[b, 3, h, w]`.
    pub image: Tensor<4>,
    /// Points the encoder extracted from the current image `[b, k, 2]`.
    pub points_encoded: Tensor<3>,
    /// Points the recurrent part predicts for the next step `[b, k, 2]`.
    pub points_predicted: Tensor<3>,
    /// Predicted next commands `[b, d]`.
    pub commands: Tensor<2>,
    /// Predicted next joints `[b, d]`.
    pub joints: Tensor<2>,
    /// Predicted next torques `[b, d]`.
    pub torques: Tensor<2>,
}

/// The loss terms of a batch of sequences.
#[derive(Debug, Clone)]
pub struct LossTerms {
    /// Image term.
    pub image: Tensor<1>,
    /// Attention term.
    pub attention: Tensor<1>,
    /// Commands term.
    pub commands: Tensor<1>,
    /// Joints term.
    pub joints: Tensor<1>,
    /// Torques term.
    pub torques: Tensor<1>,
    /// Weighted sum.
    pub total: Tensor<1>,
}

/// A batch of sequences (normalised): images `[b, t, 3, h, w]`, the rest `[b, t, d]`, and
/// the true length of each sequence.
#[derive(Debug, Clone)]
pub struct SequenceBatch {
    /// Images.
    pub images: Tensor<5>,
    /// Commanded joints.
    pub commands: Tensor<3>,
    /// Measured joints.
    pub joints: Tensor<3>,
    /// Torques.
    pub torques: Tensor<3>,
    /// True lengths.
    pub lengths: Vec<usize>,
}

fn at<const D: usize, const E: usize>(x: &Tensor<D>, t: usize) -> Tensor<E> {
    // [b, t, …] → [b, …] at step t
    let mut dims = x.dims().to_vec();
    let squeezed: Vec<usize> = std::iter::once(dims[0]).chain(dims.drain(2..)).collect();
    let shape: [usize; E] = std::array::from_fn(|i| squeezed[i]);
    x.clone().narrow(1, t, 1).reshape(shape)
}

impl DplModel {
    /// The recurrent part.
    pub fn recurrent(&self) -> &RecurrentPart {
        &self.recurrent
    }

    /// Zero recurrent state for `batch` sequences.
    pub fn zero_state(&self, batch: usize, device: &Device) -> RecurrentState {
        self.recurrent.zero_state(batch, device)
    }

    /// One step: observation at t → predictions for t+1 and the new state.
    pub fn step(&self, obs: &Observation, state: &RecurrentState) -> (Prediction, RecurrentState) {
        let [b, _, _, _] = obs.image.dims();
        let k = self.points;
        let points_encoded = self
            .softmax
            .forward(self.attention.forward(obs.image.clone())); // [b, k, 2]
        let features = self.features.forward(obs.image.clone()); // [b, k, h-6, w-6]
        let inputs = vec![
            points_encoded.clone().reshape([b, 2 * k]),
            obs.commands.clone(),
            obs.joints.clone(),
            obs.torques.clone(),
        ];
        let (mut out, state) = self.recurrent.step(&inputs, state);
        let torques = out.pop().unwrap_or_else(|| obs.torques.clone());
        let joints = out.pop().unwrap_or_else(|| obs.joints.clone());
        let commands = out.pop().unwrap_or_else(|| obs.commands.clone());
        let points_predicted = out
            .pop()
            .map_or_else(|| points_encoded.clone(), |p| p.reshape([b, k, 2]));
        let image = self.decoder.forward(points_predicted.clone(), features);
        (
            Prediction {
                image,
                points_encoded,
                points_predicted,
                commands,
                joints,
                torques,
            },
            state,
        )
    }

    /// Runs the model over a batch of sequences from a zero state, feeding the observation
    /// at each step, and returns the t → t+1 loss terms (padded steps masked).
    pub fn sequence_loss(&self, batch: &SequenceBatch, weights: &LossWeights) -> LossTerms {
        let [b, t, _, _, _] = batch.images.dims();
        let device = batch.images.device();
        let mut state = self.zero_state(b, &device);
        let mut preds = Vec::with_capacity(t);
        for s in 0..t {
            let obs = Observation {
                image: at::<5, 4>(&batch.images, s),
                commands: at::<3, 2>(&batch.commands, s),
                joints: at::<3, 2>(&batch.joints, s),
                torques: at::<3, 2>(&batch.torques, s),
            };
            let (p, next) = self.step(&obs, &state);
            preds.push(p);
            state = next;
        }
        // Predictions at 0..t-1 against targets at 1..t; valid while s + 1 < length.
        let n = t.saturating_sub(1).max(1);
        let shifted: Vec<usize> = batch.lengths.iter().map(|&l| l.saturating_sub(1)).collect();
        let mask = length_mask(&shifted, n, &device);
        let stack2 = |f: &dyn Fn(&Prediction) -> Tensor<2>| -> Tensor<3> {
            Tensor::stack(preds.iter().take(n).map(f).collect::<Vec<_>>(), 1)
        };
        let target = |x: &Tensor<3>| x.clone().narrow(1, 1, n);
        let commands = sequence_mse(
            stack2(&|p| p.commands.clone()),
            target(&batch.commands),
            mask.clone(),
        );
        let joints = sequence_mse(
            stack2(&|p| p.joints.clone()),
            target(&batch.joints),
            mask.clone(),
        );
        let torques = sequence_mse(
            stack2(&|p| p.torques.clone()),
            target(&batch.torques),
            mask.clone(),
        );
        let k = self.points;
        let predicted_points: Tensor<3> = Tensor::stack(
            preds
                .iter()
                .take(n)
                .map(|p| p.points_predicted.clone().reshape([b, 2 * k]))
                .collect::<Vec<_>>(),
            1,
        );
        let encoded_next: Tensor<3> = Tensor::stack(
            preds
                .iter()
                .skip(1)
                .take(n)
                .map(|p| p.points_encoded.clone().reshape([b, 2 * k]))
                .collect::<Vec<_>>(),
            1,
        );
        let attention = if t > 1 {
            sequence_mse(predicted_points, encoded_next, mask.clone())
        } else {
            Tensor::zeros([1], &device)
        };
        let [_, _, c, h, w] = batch.images.dims();
        let images_pred: Tensor<3> = Tensor::stack(
            preds
                .iter()
                .take(n)
                .map(|p| p.image.clone().reshape([b, c * h * w]))
                .collect::<Vec<_>>(),
            1,
        );
        let images_target = batch
            .images
            .clone()
            .narrow(1, 1, n)
            .reshape([b, n, c * h * w]);
        let image = sequence_mse(images_pred, images_target, mask);
        let total = image.clone().mul_scalar(weights.image)
            + attention.clone().mul_scalar(weights.attention)
            + commands.clone().mul_scalar(weights.commands)
            + joints.clone().mul_scalar(weights.joints)
            + torques.clone().mul_scalar(weights.torques);
        LossTerms {
            image,
            attention,
            commands,
            joints,
            torques,
            total,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loss::LossWeightsConfig;
    use burn::optim::{AdamConfig, GradientsParams};

    use crate::synthetic::moving_blob_batch as batch;

    #[test]
    fn step_and_sequence_loss_shapes() {
        let d = Device::default();
        for variant in [Variant::Single, Variant::Separate, Variant::SensoryUnion] {
            let model = DplConfig::new(variant, 4).init(&d);
            let data = batch(&d, 2, 4, 64);
            let obs = Observation {
                image: at::<5, 4>(&data.images, 0),
                commands: at::<3, 2>(&data.commands, 0),
                joints: at::<3, 2>(&data.joints, 0),
                torques: at::<3, 2>(&data.torques, 0),
            };
            let (p, _) = model.step(&obs, &model.zero_state(2, &d));
            assert_eq!(p.image.dims(), [2, 3, 64, 64]);
            assert_eq!(p.points_encoded.dims(), [2, 4, 2]);
            assert_eq!(p.points_predicted.dims(), [2, 4, 2]);
            assert_eq!(p.joints.dims(), [2, 8]);
            let terms = model.sequence_loss(&data, &LossWeightsConfig::new().init());
            let total = terms.total.into_scalar::<f32>();
            assert!(total.is_finite() && total > 0.0, "{variant:?}: {total}");
        }
    }

    /// A few Adam steps on one tiny batch lower the loss (the full overfit test of the
    /// issue — ≥ 10× — comes with the training loop).
    #[test]
    fn adam_steps_lower_the_loss() {
        let d = Device::default().autodiff();
        let mut model = DplConfig::new(Variant::SensoryUnion, 4).init(&d);
        let data = batch(&d, 2, 5, 64);
        let weights = LossWeightsConfig::new().init();
        let mut optim = AdamConfig::new().init();
        let first = model
            .sequence_loss(&data, &weights)
            .total
            .into_scalar::<f32>();
        let mut last = first;
        for _ in 0..15 {
            let loss = model.sequence_loss(&data, &weights).total;
            last = loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(1e-3, model, grads);
        }
        assert!(last < first * 0.8, "loss {first} → {last}");
    }
}
