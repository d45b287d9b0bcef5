//! Training: seeded initialisation, mini-batch epochs with full backpropagation through
//! time, Adam, validation loss, and the state a checkpoint needs to resume exactly.
//!
//! Determinism: weights are initialised from the run seed by our own generator (not the
//! backend's global one), each epoch's shuffle and input noise come from a generator seeded
//! by (seed, epoch), and parameter ids are numbered in module order. The same seed gives
//! bit-identical weights on the same backend; a resumed run equals an uninterrupted one.

use crate::data::{DataError, NoiseConfig, Normalization, Sequences, rng};
use crate::fastconv::Kernels;
use crate::loss::LossWeightsConfig;
use crate::model::{DplConfig, DplModel, LossTerms};
use burn::module::{ModuleMapper, Param, ParamId};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

/// Training hyper-parameters (defaults: eipl's tutorials where the paper is silent).
#[derive(Config, Debug, PartialEq)]
pub struct TrainConfig {
    /// Passes over the training split.
    #[config(default = 300)]
    pub epochs: usize,
    /// Sequences per mini-batch.
    #[config(default = 5)]
    pub batch_size: usize,
    /// Adam learning rate (the schedule's peak).
    #[config(default = 1e-3)]
    pub learning_rate: f64,
    /// How the learning rate changes over the run's `epochs`.
    #[config(default = "LrSchedule::Constant")]
    pub lr_schedule: LrSchedule,
    /// Adam ε.
    #[config(default = 1e-7)]
    pub adam_epsilon: f64,
    /// Gradient-norm clipping (0 = off).
    #[config(default = 0.0)]
    pub grad_clip: f64,
    /// Run seed: initial weights, shuffling, noise.
    #[config(default = 0)]
    pub seed: u64,
    /// Weights of the loss terms.
    #[config(default = "LossWeightsConfig::new()")]
    pub loss: LossWeightsConfig,
    /// Input noise.
    #[config(default = "NoiseConfig::new()")]
    pub noise: NoiseConfig,
    /// Implementation of the image layers: `fast` (host kernels with their own backward
    /// on burn-flex; burn's layers elsewhere) or `reference` (burn's layers everywhere).
    #[config(default = "Kernels::Fast")]
    pub kernels: Kernels,
    /// Compute the validation loss every this many epochs and after the last one (1:
    /// every epoch). The epochs in between have none: a run that keeps the checkpoint
    /// of lowest validation loss chooses among the validated epochs only.
    #[config(default = 1)]
    pub validate_every: usize,
}

/// How the learning rate changes from epoch to epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    /// `learning_rate` throughout (eipl's tutorials).
    #[default]
    Constant,
    /// Cosine decay from `learning_rate` at the first epoch towards 0 after the last:
    /// epoch `e` of `E` (1-based) uses `learning_rate · ½ (1 + cos(π (e − 1) / E))`.
    Cosine,
}

impl LrSchedule {
    /// Name in configs (`train.lr_schedule`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Constant => "constant",
            Self::Cosine => "cosine",
        }
    }

    /// The learning rate of epoch `epoch` (1-based) of `epochs`, from the peak `lr`.
    ///
    /// ```
    /// use dpl_model::train::LrSchedule;
    /// assert_eq!(LrSchedule::Constant.rate(1e-3, 7, 10), 1e-3);
    /// assert_eq!(LrSchedule::Cosine.rate(1e-3, 1, 10), 1e-3);
    /// assert!((LrSchedule::Cosine.rate(1e-3, 6, 10) - 0.5e-3).abs() < 1e-12);
    /// ```
    pub fn rate(self, lr: f64, epoch: usize, epochs: usize) -> f64 {
        match self {
            Self::Constant => lr,
            Self::Cosine => {
                // Past the configured epochs (a resumed run extended): the last rate.
                let e = epoch.clamp(1, epochs.max(1));
                let progress = (e - 1) as f64 / epochs.max(1) as f64;
                lr * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
            }
        }
    }
}

/// One epoch's mean loss terms (per batch of sequences).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct LossLog {
    /// Image term.
    pub image: f64,
    /// Attention term.
    pub attention: f64,
    /// Commands term.
    pub commands: f64,
    /// Joints term.
    pub joints: f64,
    /// Torques term.
    pub torques: f64,
    /// Weighted total.
    pub total: f64,
}

impl LossLog {
    fn from_terms(t: &LossTerms) -> Self {
        let v = |x: &Tensor<1>| x.clone().into_scalar::<f32>() as f64;
        Self {
            image: v(&t.image),
            attention: v(&t.attention),
            commands: v(&t.commands),
            joints: v(&t.joints),
            torques: v(&t.torques),
            total: v(&t.total),
        }
    }

    fn add(&mut self, o: &Self, w: f64) {
        self.image += o.image * w;
        self.attention += o.attention * w;
        self.commands += o.commands * w;
        self.joints += o.joints * w;
        self.torques += o.torques * w;
        self.total += o.total * w;
    }

    /// Whether every term is finite.
    pub fn is_finite(&self) -> bool {
        [
            self.image,
            self.attention,
            self.commands,
            self.joints,
            self.torques,
            self.total,
        ]
        .iter()
        .all(|x| x.is_finite())
    }
}

/// Where an epoch's wall time went (s), and how many of the frames it computed were real
/// (a batch is padded to its longest sequence; the loss masks the padding).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EpochTimes {
    /// Assembling the mini-batches (u8 → normalised tensors, noise).
    pub batches: f64,
    /// The training steps: forward, backward, optimizer.
    pub steps: f64,
    /// The validation pass.
    pub validation: f64,
    /// Frames the steps computed (batch × its longest sequence, summed).
    pub computed_frames: usize,
    /// Frames of the sequences' true lengths.
    pub true_frames: usize,
}

/// What one epoch did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    /// Epoch number (1-based).
    pub epoch: usize,
    /// Optimisation steps so far.
    pub steps: usize,
    /// Mean training loss.
    pub train: LossLog,
    /// Validation loss (clean inputs), if a validation split was given.
    pub validation: Option<LossLog>,
}

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Bad data.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A bad model setting.
    #[error(transparent)]
    Model(#[from] crate::model::ModelConfigError),
    /// The data does not fit the model.
    #[error("{what}: the model expects {expected}, the data has {found}")]
    Mismatch {
        /// What differs.
        what: &'static str,
        /// The model's value.
        expected: usize,
        /// The data's value.
        found: usize,
    },
    /// A bad hyper-parameter.
    #[error("invalid training setting `{key}`: {problem}")]
    Setting {
        /// The setting.
        key: &'static str,
        /// Why.
        problem: String,
    },
    /// The loss became NaN or infinite.
    #[error("the training loss became non-finite at epoch {epoch} (step {step})")]
    Diverged {
        /// Epoch.
        epoch: usize,
        /// Step.
        step: usize,
    },
}

/// Renumbers parameter ids in module order and draws initial weights from our generator:
/// Xavier-uniform for every weight (rank ≥ 2), zero for biases (eipl's scheme, except
/// the LSTM recurrent weights, which eipl makes orthogonal).
struct SeededInit {
    next: u64,
    rng: rand_chacha::ChaCha8Rng,
    init: bool,
}

impl ModuleMapper for SeededInit {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        self.next += 1;
        let (_, tensor, mapper) = param.consume();
        let tensor = if self.init {
            let dims = tensor.dims();
            let device = tensor.device();
            let grad = tensor.is_require_grad();
            let n: usize = dims.iter().product();
            let values: Vec<f32> = if D >= 2 {
                // Linear [in, out]; conv [out, in, kh, kw]; deconv [in, out, kh, kw].
                let receptive: usize = dims[2..].iter().product();
                let fans = (dims[0] + dims[1]) * receptive;
                let bound = (6.0 / fans as f64).sqrt() as f32;
                (0..n)
                    .map(|_| self.rng.random_range(-bound..=bound))
                    .collect()
            } else {
                vec![0.0; n]
            };
            Tensor::<1>::from_floats(values.as_slice(), &device)
                .reshape(dims)
                .set_require_grad(grad)
        } else {
            tensor
        };
        Param::from_mapped_value(ParamId::from(self.next), tensor, mapper)
    }
}

/// Builds the model with weights drawn from `seed` and parameter ids in module order.
pub fn init_model(config: &DplConfig, seed: u64, device: &Device) -> DplModel {
    config.init(device).map(&mut SeededInit {
        next: 0,
        rng: rng(seed, u64::MAX),
        init: true,
    })
}

/// Gives a loaded model the same parameter ids as [`init_model`] (keeping its weights).
pub(crate) fn renumber(model: DplModel) -> DplModel {
    model.map(&mut SeededInit {
        next: 0,
        rng: rng(0, 0),
        init: false,
    })
}

/// A training run in progress: model, optimizer, and where it is.
pub struct Trainer {
    pub(crate) model: DplModel,
    pub(crate) optim: ModuleOptimizer,
    pub(crate) model_config: DplConfig,
    pub(crate) config: TrainConfig,
    pub(crate) normalization: Normalization,
    pub(crate) history: Vec<EpochLog>,
    pub(crate) steps: usize,
    pub(crate) device: Device,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("model_config", &self.model_config)
            .field("config", &self.config)
            .field("epoch", &self.epoch())
            .field("steps", &self.steps)
            .finish_non_exhaustive()
    }
}

pub(crate) fn optimizer(config: &TrainConfig) -> ModuleOptimizer {
    let adam = AdamConfig::new().with_epsilon(config.adam_epsilon as f32);
    let adam = if config.grad_clip > 0.0 {
        adam.with_grad_clipping(Some(burn::grad_clipping::GradientClippingConfig::Norm(
            config.grad_clip as f32,
        )))
    } else {
        adam
    };
    adam.init()
}

impl TrainConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), TrainError> {
        let bad = |key, problem: &str| {
            Err(TrainError::Setting {
                key,
                problem: problem.to_string(),
            })
        };
        if self.batch_size == 0 {
            return bad("batch_size", "must be at least 1");
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad("learning_rate", "must be positive");
        }
        if !(self.adam_epsilon.is_finite() && self.adam_epsilon > 0.0) {
            return bad("adam_epsilon", "must be positive");
        }
        if self.grad_clip < 0.0 {
            return bad("grad_clip", "must be ≥ 0");
        }
        if self.validate_every == 0 {
            return bad("validate_every", "must be at least 1 (1: every epoch)");
        }
        let n = &self.noise;
        if [n.joint_noise, n.image_noise, n.brightness]
            .iter()
            .any(|x| !(x.is_finite() && *x >= 0.0))
        {
            return bad("noise", "noise levels must be finite and ≥ 0");
        }
        let w = &self.loss;
        if [w.image, w.attention, w.commands, w.joints, w.torques]
            .iter()
            .any(|x| !(x.is_finite() && *x >= 0.0))
        {
            return bad("loss", "loss weights must be finite and ≥ 0");
        }
        Ok(())
    }

    /// Whether epoch `epoch` (1-based) computes its validation loss: every
    /// [`TrainConfig::validate_every`]-th epoch and the last.
    ///
    /// ```
    /// use dpl_model::train::TrainConfig;
    /// let c = TrainConfig::new().with_epochs(12).with_validate_every(5);
    /// let validated: Vec<usize> = (1..=12).filter(|&e| c.validates(e)).collect();
    /// assert_eq!(validated, [5, 10, 12]);
    /// ```
    pub fn validates(&self, epoch: usize) -> bool {
        epoch.is_multiple_of(self.validate_every.max(1)) || epoch >= self.epochs
    }
}

impl Trainer {
    /// A fresh run on `device` (an autodiff device).
    pub fn new(
        model_config: DplConfig,
        config: TrainConfig,
        normalization: Normalization,
        device: &Device,
    ) -> Result<Self, TrainError> {
        config.validate()?;
        crate::model::validate(&model_config)?;
        normalization.check(model_config.joint_dim, model_config.other_dim)?;
        Ok(Self {
            model: init_model(&model_config, config.seed, device),
            optim: optimizer(&config),
            model_config,
            config,
            normalization,
            history: Vec::new(),
            steps: 0,
            device: device.clone(),
        })
    }

    /// The model.
    pub fn model(&self) -> &DplModel {
        &self.model
    }

    /// The model's configuration.
    pub fn model_config(&self) -> &DplConfig {
        &self.model_config
    }

    /// The training configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// Mutable access to the configuration (e.g. more epochs on resume).
    pub fn config_mut(&mut self) -> &mut TrainConfig {
        &mut self.config
    }

    /// The normalisation.
    pub fn normalization(&self) -> &Normalization {
        &self.normalization
    }

    /// Epochs done so far.
    pub fn epoch(&self) -> usize {
        self.history.len()
    }

    /// Optimisation steps done so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Every epoch's log.
    pub fn history(&self) -> &[EpochLog] {
        &self.history
    }

    /// Whether all configured epochs are done.
    pub fn finished(&self) -> bool {
        self.epoch() >= self.config.epochs
    }

    fn check_data(&self, data: &Sequences) -> Result<(), TrainError> {
        let c = &self.model_config;
        for (what, expected, found) in [
            ("image size", c.image_size, data.image_size()),
            ("joint dimensions", c.joint_dim, data.joint_dim()),
            ("other-modality dimensions", c.other_dim, data.other_dim()),
        ] {
            if expected != found {
                return Err(TrainError::Mismatch {
                    what,
                    expected,
                    found,
                });
            }
        }
        Ok(())
    }

    /// Runs one epoch over `train` (shuffled mini-batches, noisy inputs, one Adam step per
    /// batch), then the clean loss on `validation` where the epoch validates
    /// ([`TrainConfig::validates`]).
    pub fn run_epoch(
        &mut self,
        train: &Sequences,
        validation: Option<&Sequences>,
    ) -> Result<EpochLog, TrainError> {
        self.run_epoch_timed(train, validation).map(|(log, _)| log)
    }

    /// [`Trainer::run_epoch`], and where its time went. The times are not part of the
    /// history (a checkpoint's bytes depend on the seed only).
    pub fn run_epoch_timed(
        &mut self,
        train: &Sequences,
        validation: Option<&Sequences>,
    ) -> Result<(EpochLog, EpochTimes), TrainError> {
        self.check_data(train)?;
        if let Some(v) = validation {
            self.check_data(v)?;
        }
        self.model.set_kernels(self.config.kernels);
        let epoch = self.epoch() + 1;
        let mut r = rng(self.config.seed, epoch as u64);
        let mut order: Vec<usize> = (0..train.len()).collect();
        order.shuffle(&mut r);
        let weights = self.config.loss.init();
        let mut log = LossLog::default();
        let batches: Vec<&[usize]> = order.chunks(self.config.batch_size).collect();
        let nb = batches.len() as f64;
        let lr = self
            .config
            .lr_schedule
            .rate(self.config.learning_rate, epoch, self.config.epochs);
        let mut times = EpochTimes::default();
        for idx in batches {
            let started = std::time::Instant::now();
            let (inputs, targets) = train.batch(
                idx,
                &self.normalization,
                Some((&self.config.noise, &mut r)),
                &self.device,
            )?;
            let assembled = std::time::Instant::now();
            times.batches += (assembled - started).as_secs_f64();
            let longest = idx.iter().map(|&i| train.lengths()[i]).max().unwrap_or(0);
            times.computed_frames += idx.len() * longest;
            times.true_frames += idx.iter().map(|&i| train.lengths()[i]).sum::<usize>();
            let terms = self.model.sequence_loss(&inputs, &targets, &weights);
            let l = LossLog::from_terms(&terms);
            if !l.is_finite() {
                return Err(TrainError::Diverged {
                    epoch,
                    step: self.steps,
                });
            }
            log.add(&l, 1.0 / nb);
            let grads = GradientsParams::from_grads(terms.total.backward(), &self.model);
            self.model = self.optim.step(lr, self.model.clone(), grads);
            self.steps += 1;
            let _ = self.device.sync();
            times.steps += assembled.elapsed().as_secs_f64();
        }
        let started = std::time::Instant::now();
        let validation = match validation {
            Some(v) if self.config.validates(epoch) => Some(self.evaluate(v)?),
            _ => None,
        };
        times.validation = started.elapsed().as_secs_f64();
        let entry = EpochLog {
            epoch,
            steps: self.steps,
            train: log,
            validation,
        };
        self.history.push(entry);
        Ok((entry, times))
    }

    /// Mean clean loss over `data` (no gradients kept).
    pub fn evaluate(&self, data: &Sequences) -> Result<LossLog, TrainError> {
        self.check_data(data)?;
        let weights = self.config.loss.init();
        let mut model = self.model.valid();
        model.set_kernels(self.config.kernels);
        let inner = self.device.clone().inner();
        let mut log = LossLog::default();
        let idx: Vec<usize> = (0..data.len()).collect();
        let chunks: Vec<&[usize]> = idx.chunks(self.config.batch_size).collect();
        let n = chunks.len() as f64;
        for c in chunks {
            let (inputs, targets) = data.batch(c, &self.normalization, None, &inner)?;
            log.add(
                &LossLog::from_terms(&model.sequence_loss(&inputs, &targets, &weights)),
                1.0 / n,
            );
        }
        Ok(log)
    }
}
