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
    /// Values per joint modality (commands, joints).
    #[config(default = 8)]
    pub joint_dim: usize,
    /// Values of the other modality m, the slot named `torques` throughout: 8 for the joint
    /// torques and grip force (the paper's three tasks), 6 for a wrist wrench, 14 for both.
    /// What fills it is the caller's choice, recorded as [`crate::TaskMetadata::modality`].
    #[config(default = 8)]
    pub other_dim: usize,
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

/// An invalid model setting.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[error("invalid model setting `{key}` = {value}: {problem}")]
pub struct ModelConfigError {
    /// The setting.
    pub key: &'static str,
    /// Its value.
    pub value: String,
    /// Why it is invalid.
    pub problem: &'static str,
}

/// Checks a model configuration before it is built.
pub fn validate(c: &DplConfig) -> Result<(), ModelConfigError> {
    let err = |key, value: String, problem| {
        Err(ModelConfigError {
            key,
            value,
            problem,
        })
    };
    if c.points == 0 {
        return err("points", c.points.to_string(), "K must be at least 1");
    }
    if c.points > 64 {
        return err("points", c.points.to_string(), "K must be at most 64");
    }
    if c.image_size < 8 {
        return err(
            "image_size",
            c.image_size.to_string(),
            "images must be at least 8 pixels",
        );
    }
    if c.joint_dim == 0 {
        return err("joint_dim", c.joint_dim.to_string(), "must be at least 1");
    }
    if c.other_dim == 0 {
        return err("other_dim", c.other_dim.to_string(), "must be at least 1");
    }
    if !(c.temperature > 0.0 && c.temperature.is_finite()) {
        return err("temperature", c.temperature.to_string(), "must be positive");
    }
    if !(c.heatmap_size > 0.0 && c.heatmap_size.is_finite()) {
        return err(
            "heatmap_size",
            c.heatmap_size.to_string(),
            "must be positive",
        );
    }
    Ok(())
}

impl DplConfig {
    /// The recurrent part's configuration.
    pub fn recurrent(&self) -> RecurrentConfig {
        RecurrentConfig::new(self.variant, self.points)
            .with_joint_dim(self.joint_dim)
            .with_other_dim(self.other_dim)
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

/// What the model sees at one step (normalised): image `[b, 3, h, w]`, commands and joints
/// `[b, d]`, the other modality m (`torques`) `[b, m]`.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Camera image in [0, 1].
    pub image: Tensor<4>,
    /// Commanded joints.
    pub commands: Tensor<2>,
    /// Measured joints.
    pub joints: Tensor<2>,
    /// The other modality m `[b, m]` (joint torques, wrench or both).
    pub torques: Tensor<2>,
}

/// Whether a step runs the image decoder: a closed loop acts on the commands alone and
/// skips it; the predicted image changes nothing else the step computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decode {
    /// Predict the next image.
    Image,
    /// Skip the decoder ([`Prediction::image`] is `None`).
    Skip,
}

/// The model's output at one step: predictions for the next step and the attention points.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// Predicted next image `[b, 3, h, w]` (`None` when the step skipped the decoder).
    pub image: Option<Tensor<4>>,
    /// Points the encoder extracted from the current image `[b, k, 2]`.
    pub points_encoded: Tensor<3>,
    /// Points the recurrent part predicts for the next step `[b, k, 2]`.
    pub points_predicted: Tensor<3>,
    /// Predicted next commands `[b, d]`.
    pub commands: Tensor<2>,
    /// Predicted next joints `[b, d]`.
    pub joints: Tensor<2>,
    /// Predicted next other modality m `[b, m]`.
    pub torques: Tensor<2>,
}

impl Observation {
    /// Several observations stacked into one batch, in the order given.
    pub fn cat(observations: &[Self]) -> Self {
        let all = |f: fn(&Self) -> Tensor<2>| Tensor::cat(observations.iter().map(f).collect(), 0);
        Self {
            image: Tensor::cat(observations.iter().map(|o| o.image.clone()).collect(), 0),
            commands: all(|o| o.commands.clone()),
            joints: all(|o| o.joints.clone()),
            torques: all(|o| o.torques.clone()),
        }
    }
}

impl Prediction {
    /// The prediction of each row of the batch, as a batch of one each.
    pub fn rows(&self) -> Vec<Self> {
        let [b, _] = self.commands.dims();
        let row2 = |t: &Tensor<2>, r| t.clone().narrow(0, r, 1);
        let row3 = |t: &Tensor<3>, r| t.clone().narrow(0, r, 1);
        (0..b)
            .map(|r| Self {
                image: self.image.as_ref().map(|i| i.clone().narrow(0, r, 1)),
                points_encoded: row3(&self.points_encoded, r),
                points_predicted: row3(&self.points_predicted, r),
                commands: row2(&self.commands, r),
                joints: row2(&self.joints, r),
                torques: row2(&self.torques, r),
            })
            .collect()
    }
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

/// A batch of sequences (normalised): images `[b, t, 3, h, w]`, commands and joints
/// `[b, t, d]`, the other modality m `[b, t, m]`, and the true length of each sequence.
#[derive(Debug, Clone)]
pub struct SequenceBatch {
    /// Images.
    pub images: Tensor<5>,
    /// Commanded joints.
    pub commands: Tensor<3>,
    /// Measured joints.
    pub joints: Tensor<3>,
    /// The other modality m (joint torques, wrench or both).
    pub torques: Tensor<3>,
    /// True lengths.
    pub lengths: Vec<usize>,
}

/// Step `t` of a `[b, t, …]` tensor: `[b, …]`.
pub fn at<const D: usize, const E: usize>(x: &Tensor<D>, t: usize) -> Tensor<E> {
    // [b, t, …] → [b, …] at step t
    let mut dims = x.dims().to_vec();
    let squeezed: Vec<usize> = std::iter::once(dims[0]).chain(dims.drain(2..)).collect();
    let shape: [usize; E] = std::array::from_fn(|i| squeezed[i]);
    x.clone().narrow(1, t, 1).reshape(shape)
}

impl DplModel {
    /// Chooses the implementation of the image layers (encoders, soft argmax, decoder)
    /// and of the recurrent part's LSTM gates.
    pub fn set_kernels(&mut self, kernels: crate::fastconv::Kernels) {
        self.recurrent.set_kernels(kernels);
        self.attention.set_kernels(kernels);
        self.softmax.set_kernels(kernels);
        self.features.set_kernels(kernels);
        self.decoder.set_kernels(kernels);
    }

    /// The recurrent part.
    pub fn recurrent(&self) -> &RecurrentPart {
        &self.recurrent
    }

    /// Zero recurrent state for `batch` sequences.
    pub fn zero_state(&self, batch: usize, device: &Device) -> RecurrentState {
        self.recurrent.zero_state(batch, device)
    }

    /// One step: observation at t (`[b, …]`) → predictions for t+1 (`[b, …]`, the image
    /// predicted) and the new state (`[b, d_h]` per cell).
    pub fn step(&self, obs: &Observation, state: &RecurrentState) -> (Prediction, RecurrentState) {
        self.step_with(obs, state, Decode::Image)
    }

    /// [`Self::step`], the image decoder run or skipped as `decode` says. Each row of a
    /// batch depends on that row's observation and state alone.
    pub fn step_with(
        &self,
        obs: &Observation,
        state: &RecurrentState,
        decode: Decode,
    ) -> (Prediction, RecurrentState) {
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
        let image = (decode == Decode::Image)
            .then(|| self.decoder.forward(points_predicted.clone(), features));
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
    /// at each step. The encoders and the decoder run once over all B·T frames; only the
    /// recurrent part steps through time. Equal to calling [`Self::step`] at every step.
    pub fn forward_sequence(&self, batch: &SequenceBatch) -> SequenceOutput {
        let [b, t, c, h, w] = batch.images.dims();
        let device = batch.images.device();
        let k = self.points;
        let frames = batch.images.clone().reshape([b * t, c, h, w]); // [b·t, 3, h, w]
        let encoded = self
            .softmax
            .forward(self.attention.forward(frames.clone())) // [b·t, k, 2]
            .reshape([b, t, 2 * k]);
        let features = self.features.forward(frames); // [b·t, k, h-6, w-6]
        let mut state = self.zero_state(b, &device);
        let mut outs: [Vec<Tensor<2>>; 4] = Default::default();
        for s in 0..t {
            let inputs = vec![
                at::<3, 2>(&encoded, s),
                at::<3, 2>(&batch.commands, s),
                at::<3, 2>(&batch.joints, s),
                at::<3, 2>(&batch.torques, s),
            ];
            let (out, next) = self.recurrent.step(&inputs, &state);
            for (list, o) in outs.iter_mut().zip(out) {
                list.push(o);
            }
            state = next;
        }
        let [points, commands, joints, torques] = outs.map(|list| Tensor::stack(list, 1)); // [b, t, d]
        let predicted = points.clone().reshape([b * t, k, 2]);
        let images = self
            .decoder
            .forward(predicted, features) // [b·t, 3, h, w]
            .reshape([b, t, c, h, w]);
        SequenceOutput {
            images,
            points_encoded: encoded.reshape([b, t, k, 2]),
            points_predicted: points.reshape([b, t, k, 2]),
            commands,
            joints,
            torques,
        }
    }

    /// The t → t+1 loss terms of `inputs` (what the model sees, possibly with noise) against
    /// `targets` (the clean sequences), padded steps masked by `targets.lengths`.
    pub fn sequence_loss(
        &self,
        inputs: &SequenceBatch,
        targets: &SequenceBatch,
        weights: &LossWeights,
    ) -> LossTerms {
        let out = self.forward_sequence(inputs);
        let [b, t, c, h, w] = targets.images.dims();
        let device = targets.images.device();
        let k = self.points;
        // Predictions at 0..n against targets at 1..=n; valid while s + 1 < length.
        let n = t.saturating_sub(1).max(1);
        let shifted: Vec<usize> = targets
            .lengths
            .iter()
            .map(|&l| l.saturating_sub(1))
            .collect();
        let mask = length_mask(&shifted, n, &device); // [b, n]
        let pred = |x: Tensor<3>| x.narrow(1, 0, n);
        let next = |x: &Tensor<3>| x.clone().narrow(1, 1.min(t - 1), n);
        let commands = sequence_mse(pred(out.commands), next(&targets.commands), mask.clone());
        let joints = sequence_mse(pred(out.joints), next(&targets.joints), mask.clone());
        let torques = sequence_mse(pred(out.torques), next(&targets.torques), mask.clone());
        let attention = if t > 1 {
            let predicted = out.points_predicted.reshape([b, t, 2 * k]).narrow(1, 0, n);
            let encoded = out.points_encoded.reshape([b, t, 2 * k]).narrow(1, 1, n);
            sequence_mse(predicted, encoded, mask.clone())
        } else {
            Tensor::zeros([1], &device)
        };
        let images_pred = out.images.reshape([b, t, c * h * w]).narrow(1, 0, n);
        let images_target = next(&targets.images.clone().reshape([b, t, c * h * w]));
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

/// The model's outputs over whole sequences (see [`DplModel::forward_sequence`]); step s
/// holds the predictions for step s + 1.
#[derive(Debug, Clone)]
pub struct SequenceOutput {
    /// Predicted images `[b, t, 3, h, w]`.
    pub images: Tensor<5>,
    /// Points encoded from each observed image `[b, t, k, 2]`.
    pub points_encoded: Tensor<4>,
    /// Points predicted for the next step `[b, t, k, 2]`.
    pub points_predicted: Tensor<4>,
    /// Predicted commands `[b, t, d]`.
    pub commands: Tensor<3>,
    /// Predicted joints `[b, t, d]`.
    pub joints: Tensor<3>,
    /// Predicted other modality m `[b, t, m]`.
    pub torques: Tensor<3>,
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
            assert_eq!(p.image.map(|i| i.dims()), Some([2, 3, 64, 64]));
            assert_eq!(p.points_encoded.dims(), [2, 4, 2]);
            assert_eq!(p.points_predicted.dims(), [2, 4, 2]);
            assert_eq!(p.joints.dims(), [2, 8]);
            let terms = model.sequence_loss(&data, &data, &LossWeightsConfig::new().init());
            let total = terms.total.into_scalar::<f32>();
            assert!(total.is_finite() && total > 0.0, "{variant:?}: {total}");
        }
    }

    /// The batched sequence path equals stepping frame by frame.
    #[test]
    fn forward_sequence_equals_stepping() {
        let d = Device::default();
        for variant in [Variant::Single, Variant::Separate, Variant::SensoryUnion] {
            let model = DplConfig::new(variant, 4).init(&d);
            let data = batch(&d, 2, 3, 64);
            let out = model.forward_sequence(&data);
            let mut state = model.zero_state(2, &d);
            for s in 0..3 {
                let obs = Observation {
                    image: at::<5, 4>(&data.images, s),
                    commands: at::<3, 2>(&data.commands, s),
                    joints: at::<3, 2>(&data.joints, s),
                    torques: at::<3, 2>(&data.torques, s),
                };
                let (p, next) = model.step(&obs, &state);
                state = next;
                let close = |a: Tensor<2>, b: Tensor<2>, what: &str| {
                    let diff = (a - b).abs().max().into_scalar::<f32>();
                    assert!(diff < 1e-5, "{variant:?} step {s} {what}: {diff}");
                };
                close(at::<3, 2>(&out.joints, s), p.joints, "joints");
                close(at::<3, 2>(&out.torques, s), p.torques, "torques");
                close(
                    at::<4, 3>(&out.points_predicted, s).reshape([2, 8]),
                    p.points_predicted.reshape([2, 8]),
                    "points",
                );
                close(
                    at::<5, 4>(&out.images, s).reshape([2, 3 * 64 * 64]),
                    p.image.unwrap().reshape([2, 3 * 64 * 64]),
                    "image",
                );
            }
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
            .sequence_loss(&data, &data, &weights)
            .total
            .into_scalar::<f32>();
        let mut last = first;
        for _ in 0..15 {
            let loss = model.sequence_loss(&data, &data, &weights).total;
            last = loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(1e-3, model, grads);
        }
        assert!(last < first * 0.8, "loss {first} → {last}");
    }
}
