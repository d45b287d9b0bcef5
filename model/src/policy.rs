//! The rollout policy: a trained model that is fed one observation per control step, in raw
//! units, and answers with the next command, the predicted image, the attention points and
//! every hidden state, carrying its recurrent state between calls.

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::data::{Normalization, denormalize_rows, hwc_to_chw, normalize_rows};
use crate::model::{Decode, DplModel, Observation, Prediction};
use crate::recurrent::{RecurrentState, Variant};
use burn::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use thiserror::Error;

/// The identity of the next model loaded by [`Policy::from_checkpoint`].
static NEXT_MODEL: AtomicU64 = AtomicU64::new(0);

/// Errors of [`Policy::step`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PolicyError {
    /// An observation array of the wrong size.
    #[error("observation `{what}` has {got} values, expected {expected}")]
    Size {
        /// Which array.
        what: &'static str,
        /// Its length.
        got: usize,
        /// Expected length.
        expected: usize,
    },
    /// A non-finite input.
    #[error("observation `{0}` holds a non-finite value")]
    NotFinite(&'static str),
    /// The model produced a non-finite value.
    #[error("the model produced a non-finite {0}")]
    NonFiniteOutput(&'static str),
    /// Input mixing outside [0, 1].
    #[error("input mixing α = {0} must lie in [0, 1]")]
    Alpha(f64),
    /// A batched step given a different number of observations than policies.
    #[error("a batched step of {policies} policies was given {observations} observations")]
    Batch {
        /// Policies.
        policies: usize,
        /// Observations.
        observations: usize,
    },
}

/// One observation in raw units.
#[derive(Debug, Clone, Copy)]
pub struct RawObservation<'a> {
    /// `[s, s, 3]` RGB bytes.
    pub image: &'a [u8],
    /// The last command sent (joint targets + gripper).
    pub commands: &'a [f32],
    /// Measured joints (+ gripper opening).
    pub joints: &'a [f32],
    /// The other modality m as the checkpoint's [`crate::TaskMetadata::modality`] names it
    /// (e.g. the measured joint torques and grip force), `other_dim` values.
    pub torques: &'a [f32],
}

/// What the policy answers, in raw units (points in [0, 1]² image coordinates).
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyOutput {
    /// The next command (joint targets + gripper).
    pub commands: Vec<f32>,
    /// Predicted next measured joints.
    pub joints: Vec<f32>,
    /// Predicted next other modality m.
    pub torques: Vec<f32>,
    /// The next command in normalised units ([0.1, 0.9] over the training data).
    pub commands_normalized: Vec<f32>,
    /// Predicted next image, `[s, s, 3]` bytes (empty when the step skipped the decoder,
    /// [`Decode::Skip`]).
    pub image: Vec<u8>,
    /// Points encoded from the observed image, `[k]` of (x, y).
    pub points_encoded: Vec<[f32; 2]>,
    /// Points predicted for the next step.
    pub points_predicted: Vec<[f32; 2]>,
    /// Hidden state h of every cell after this step, named by [`Policy::cell_names`].
    pub hidden: Vec<Vec<f32>>,
}

/// A model in closed loop. A clone shares the model's weights and identity (it steps in
/// one batch with the original, [`Policy::step_batch`]) and carries its state on.
#[derive(Debug, Clone)]
pub struct Policy {
    model: DplModel,
    /// Policies with the same identity hold the same weights ([`Policy::replicate`]).
    model_id: u64,
    normalization: Normalization,
    variant: Variant,
    points: usize,
    image_size: usize,
    joint_dim: usize,
    other_dim: usize,
    modality: String,
    alpha: f64,
    state: RecurrentState,
    previous: Option<[Vec<f32>; 3]>,
    device: Device,
}

fn tensor_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

impl Policy {
    /// Loads the policy from a checkpoint onto `device` (a device without autodiff).
    pub fn from_checkpoint(
        checkpoint: &Checkpoint,
        device: &Device,
    ) -> Result<Self, CheckpointError> {
        let device = device.clone().inner();
        let model = checkpoint.model(&device)?;
        let m = &checkpoint.meta.model;
        let state = model.zero_state(1, &device);
        Ok(Self {
            model,
            model_id: NEXT_MODEL.fetch_add(1, Ordering::Relaxed),
            normalization: checkpoint.meta.normalization.clone(),
            variant: m.variant,
            points: m.points,
            image_size: m.image_size,
            joint_dim: m.joint_dim,
            other_dim: m.other_dim,
            modality: checkpoint.meta.task.modality.clone(),
            alpha: 1.0,
            state,
            previous: None,
            device,
        })
    }

    /// Another policy of the same model (its weights shared, not copied), as
    /// [`Self::from_checkpoint`] of the same checkpoint gives it: zero state, α = 1. Replicas
    /// step together in one batch ([`Self::step_batch`]).
    pub fn replicate(&self) -> Self {
        let mut replica = self.clone();
        replica.alpha = 1.0;
        replica.reset();
        replica
    }

    /// Input mixing `x = α·observed + (1 − α)·predicted` on the joint modalities (commands,
    /// joints, torques, normalised), with the previous step's prediction; α = 1 (the default)
    /// feeds the observation as is. The image is always observed.
    pub fn set_mixing(&mut self, alpha: f64) -> Result<(), PolicyError> {
        if !(0.0..=1.0).contains(&alpha) {
            return Err(PolicyError::Alpha(alpha));
        }
        self.alpha = alpha;
        Ok(())
    }

    /// The recurrent variant.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// Number of attention points.
    pub fn points(&self) -> usize {
        self.points
    }

    /// Image side.
    pub fn image_size(&self) -> usize {
        self.image_size
    }

    /// Values of the other modality m the policy takes (see [`RawObservation::torques`]).
    pub fn other_dim(&self) -> usize {
        self.other_dim
    }

    /// What the other modality m holds, as its checkpoint names it
    /// ([`crate::TaskMetadata::modality`]).
    pub fn modality(&self) -> &str {
        &self.modality
    }

    /// Names of the cells whose hidden states [`PolicyOutput::hidden`] holds.
    pub fn cell_names(&self) -> Vec<String> {
        self.model.recurrent().cell_names()
    }

    /// The normalisation.
    pub fn normalization(&self) -> &Normalization {
        &self.normalization
    }

    /// Starts a new episode: zero recurrent state, no previous prediction.
    pub fn reset(&mut self) {
        self.state = self.model.zero_state(1, &self.device);
        self.previous = None;
    }

    /// One control step: the observation normalised (and mixed with the last prediction
    /// when α < 1), the model stepped once, its predictions denormalised.
    pub fn step(&mut self, obs: &RawObservation<'_>) -> Result<PolicyOutput, PolicyError> {
        self.step_with(obs, Decode::Image)
    }

    /// [`Self::step`], the image decoder run or skipped as `decode` says.
    pub fn step_with(
        &mut self,
        obs: &RawObservation<'_>,
        decode: Decode,
    ) -> Result<PolicyOutput, PolicyError> {
        let inputs = self.inputs(obs)?;
        let observation = self.observation(obs.image, &inputs);
        let (pred, state) = self.model.step_with(&observation, &self.state, decode);
        self.state = state;
        self.output(pred)
    }

    /// One control step of several policies, policy k observing `observations[k]`: the
    /// replicas of one model ([`Self::replicate`]) step as one batch of the model, and each
    /// answers what [`Self::step_with`] alone answers, bit for bit (a row of the model's
    /// batch depends on its own inputs only). A refused observation fails only its policy,
    /// whose state stays as it was.
    pub fn step_batch(
        policies: &mut [&mut Self],
        observations: &[RawObservation<'_>],
        decode: Decode,
    ) -> Vec<Result<PolicyOutput, PolicyError>> {
        if policies.len() != observations.len() {
            let e = PolicyError::Batch {
                policies: policies.len(),
                observations: observations.len(),
            };
            return policies.iter().map(|_| Err(e.clone())).collect();
        }
        let mut results: Vec<Option<Result<PolicyOutput, PolicyError>>> =
            policies.iter().map(|_| None).collect();
        let mut groups: Vec<(u64, Vec<(usize, Observation)>)> = Vec::new();
        for (k, (policy, obs)) in policies.iter().zip(observations).enumerate() {
            match policy.inputs(obs) {
                Ok(inputs) => {
                    let row = (k, policy.observation(obs.image, &inputs));
                    match groups.iter_mut().find(|g| g.0 == policy.model_id) {
                        Some(g) => g.1.push(row),
                        None => groups.push((policy.model_id, vec![row])),
                    }
                }
                Err(e) => results[k] = Some(Err(e)),
            }
        }
        for (_, rows) in groups {
            let (ks, obs): (Vec<usize>, Vec<Observation>) = rows.into_iter().unzip();
            let state =
                RecurrentState::cat(&ks.iter().map(|&k| &policies[k].state).collect::<Vec<_>>());
            let lead = &policies[ks[0]];
            let (pred, next) = lead
                .model
                .step_with(&Observation::cat(&obs), &state, decode);
            for ((k, p), s) in ks.into_iter().zip(pred.rows()).zip(next.rows()) {
                policies[k].state = s;
                results[k] = Some(policies[k].output(p));
            }
        }
        results.into_iter().flatten().collect()
    }

    /// The low-dimensional inputs, checked, normalised and mixed.
    fn inputs(&self, obs: &RawObservation<'_>) -> Result<[Vec<f32>; 3], PolicyError> {
        let (s, d, m) = (self.image_size, self.joint_dim, self.other_dim);
        let size = |what, got, expected| {
            if got == expected {
                Ok(())
            } else {
                Err(PolicyError::Size {
                    what,
                    got,
                    expected,
                })
            }
        };
        size("image", obs.image.len(), s * s * 3)?;
        let mut inputs = [
            obs.commands.to_vec(),
            obs.joints.to_vec(),
            obs.torques.to_vec(),
        ];
        for (((name, v), bounds), width) in ["commands", "joints", "torques"]
            .into_iter()
            .zip(&mut inputs)
            .zip([
                &self.normalization.commands,
                &self.normalization.joints,
                &self.normalization.torques,
            ])
            .zip([d, d, m])
        {
            size(name, v.len(), width)?;
            if v.iter().any(|x| !x.is_finite()) {
                return Err(PolicyError::NotFinite(name));
            }
            normalize_rows(v, bounds);
        }
        if let Some(prev) = &self.previous
            && self.alpha < 1.0
        {
            let a = self.alpha as f32;
            for (x, p) in inputs.iter_mut().zip(prev) {
                for (xi, pi) in x.iter_mut().zip(p) {
                    *xi = a * *xi + (1.0 - a) * pi;
                }
            }
        }
        Ok(inputs)
    }

    /// The model's observation: the `[H, W, 3]` image as `[1, 3, H, W]` in [0, 1], the
    /// inputs as `[1, d]` rows.
    fn observation(&self, image_hwc: &[u8], inputs: &[Vec<f32>; 3]) -> Observation {
        let s = self.image_size;
        let mut image = vec![0.0f32; 3 * s * s];
        hwc_to_chw(image_hwc, &mut image);
        let dev = &self.device;
        let row = |v: &[f32]| Tensor::<1>::from_floats(v, dev).reshape([1, v.len()]);
        Observation {
            image: Tensor::<1>::from_floats(image.as_slice(), dev).reshape([1, 3, s, s]),
            commands: row(&inputs[0]),
            joints: row(&inputs[1]),
            torques: row(&inputs[2]),
        }
    }

    /// The step's predictions in raw units, refused when any is non-finite; remembers the
    /// normalised ones for input mixing.
    fn output(&mut self, pred: Prediction) -> Result<PolicyOutput, PolicyError> {
        let s = self.image_size;
        let commands_n = tensor_vec(pred.commands);
        let joints_n = tensor_vec(pred.joints);
        let torques_n = tensor_vec(pred.torques);
        for (name, v) in [
            ("command", &commands_n),
            ("joint prediction", &joints_n),
            ("torque prediction", &torques_n),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(PolicyError::NonFiniteOutput(name));
            }
        }
        let points = |t: Tensor<3>| -> Vec<[f32; 2]> {
            tensor_vec(t)
                .chunks_exact(2)
                .map(|p| [p[0], p[1]])
                .collect()
        };
        let points_encoded = points(pred.points_encoded);
        let points_predicted = points(pred.points_predicted);
        if points_predicted
            .iter()
            .chain(&points_encoded)
            .any(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(PolicyError::NonFiniteOutput("attention point"));
        }
        let image = pred.image.map_or_else(Vec::new, |t| {
            let chw = tensor_vec(t);
            let mut image = vec![0u8; s * s * 3];
            for p in 0..s * s {
                for c in 0..3 {
                    image[p * 3 + c] = (chw[c * s * s + p].clamp(0.0, 1.0) * 255.0).round() as u8;
                }
            }
            image
        });
        let hidden = self
            .state
            .cells
            .iter()
            .map(|c| tensor_vec(c.h.clone()))
            .collect();
        self.previous = Some([commands_n.clone(), joints_n.clone(), torques_n.clone()]);
        let raw = |v: &[f32], b| {
            let mut v = v.to_vec();
            denormalize_rows(&mut v, b);
            v
        };
        Ok(PolicyOutput {
            commands: raw(&commands_n, &self.normalization.commands),
            joints: raw(&joints_n, &self.normalization.joints),
            torques: raw(&torques_n, &self.normalization.torques),
            commands_normalized: commands_n,
            image,
            points_encoded,
            points_predicted,
            hidden,
        })
    }
}
