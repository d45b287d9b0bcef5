//! Self-contained checkpoints: weights, the full model and training configuration, the
//! normalisation, task metadata, the epoch and loss history, and (for resuming) the
//! optimizer state, in one file written atomically.
//!
//! File layout: the magic `DPLCKPT\0`, a little-endian `u32` format version, then three
//! sections, each a little-endian `u64` length followed by its bytes: the metadata (JSON),
//! the weights (burnpack) and the optimizer state (burnpack, empty when not stored).

use crate::data::Normalization;
use crate::model::{DplConfig, DplModel};
use crate::recurrent::Variant;
use crate::train::{EpochLog, TrainConfig, Trainer, optimizer, renumber};
use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

const MAGIC: &[u8; 8] = b"DPLCKPT\0";
/// The checkpoint format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// Errors of checkpoints.
#[derive(Debug, Error)]
pub enum CheckpointError {
    /// Reading or writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Not a checkpoint, truncated or corrupt.
    #[error("{path} is not a valid checkpoint: {problem}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// Written by a different format version.
    #[error("{path} has checkpoint format {found}; this build reads format {FORMAT_VERSION}")]
    Version {
        /// The file.
        path: PathBuf,
        /// Its version.
        found: u32,
    },
    /// The checkpoint is for a different model than asked for.
    #[error("checkpoint is for {what} {found}, but {expected} was asked for")]
    Mismatch {
        /// What differs.
        what: &'static str,
        /// What was asked for.
        expected: String,
        /// What the checkpoint holds.
        found: String,
    },
    /// The weights do not fit the model the metadata describes.
    #[error("checkpoint weights do not fit its model: {0}")]
    Weights(String),
    /// Resuming needs the optimizer state.
    #[error("checkpoint holds no optimizer state (a model-only checkpoint cannot be resumed)")]
    NoOptimizer,
}

/// What the model was trained for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskMetadata {
    /// Task name.
    pub name: String,
    /// Model (control) rate in Hz.
    pub control_hz: f64,
    /// Where the dataset came from.
    pub dataset: String,
    /// What fills the model's other modality m ([`DplConfig::other_dim`] values), in the
    /// words of whoever trained it (the testbed writes `torques`, `wrench` or
    /// `torques+wrench`); a closed loop feeds the same signal. Checkpoints written before
    /// this field held the joint torques and read as `torques`.
    #[serde(default = "torques_modality")]
    pub modality: String,
    /// The camera the training images came from, in the dataset's words (the testbed
    /// records the task camera's pose and field of view); a closed loop renders from the
    /// same one. Absent in checkpoints written before it was recorded and where the dataset
    /// does not say.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<String>,
}

/// What checkpoints without [`TaskMetadata::modality`] held in the other modality.
fn torques_modality() -> String {
    "torques".into()
}

/// The metadata section of a checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Format version.
    pub format: u32,
    /// The model's configuration.
    pub model: DplConfig,
    /// The training configuration.
    pub train: TrainConfig,
    /// The per-modality normalisation.
    pub normalization: Normalization,
    /// The task.
    pub task: TaskMetadata,
    /// Epochs done.
    pub epoch: usize,
    /// Optimisation steps done.
    pub steps: usize,
    /// Loss history.
    pub history: Vec<EpochLog>,
    /// Number of model parameters.
    pub parameters: usize,
}

/// Inserts into `target` every key of `defaults` it lacks, recursively into objects both
/// have.
fn fill_missing(target: &mut serde_json::Value, defaults: &serde_json::Value) {
    if let (Some(t), Some(d)) = (target.as_object_mut(), defaults.as_object()) {
        for (key, value) in d {
            match t.get_mut(key) {
                Some(existing) => fill_missing(existing, value),
                None => {
                    t.insert(key.clone(), value.clone());
                }
            }
        }
    }
}

/// A checkpoint in memory.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// Metadata.
    pub meta: CheckpointMeta,
    weights: Vec<u8>,
    optimizer: Vec<u8>,
}

fn weights_error(e: impl std::fmt::Display) -> CheckpointError {
    CheckpointError::Weights(e.to_string())
}

impl Checkpoint {
    /// Captures a trainer; with `optimizer` the file can resume training.
    pub fn from_trainer(
        trainer: &Trainer,
        task: &TaskMetadata,
        optimizer: bool,
    ) -> Result<Self, CheckpointError> {
        let weights = trainer
            .model
            .clone()
            .into_record()
            .into_bytes()
            .map_err(weights_error)?
            .to_vec();
        let optimizer = if optimizer {
            canonical_pack(trainer.optim.into_bytes().map_err(weights_error)?)?
        } else {
            Vec::new()
        };
        Ok(Self {
            meta: CheckpointMeta {
                format: FORMAT_VERSION,
                model: trainer.model_config.clone(),
                train: trainer.config.clone(),
                normalization: trainer.normalization.clone(),
                task: task.clone(),
                epoch: trainer.epoch(),
                steps: trainer.steps,
                history: trainer.history.clone(),
                parameters: trainer.model.num_params(),
            },
            weights,
            optimizer,
        })
    }

    /// Whether the optimizer state is stored.
    pub fn has_optimizer(&self) -> bool {
        !self.optimizer.is_empty()
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let meta = serde_json::to_vec_pretty(&self.meta).unwrap_or_default();
        let mut out = Vec::with_capacity(
            MAGIC.len() + 28 + meta.len() + self.weights.len() + self.optimizer.len(),
        );
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        for section in [&meta, &self.weights, &self.optimizer] {
            out.extend_from_slice(&(section.len() as u64).to_le_bytes());
            out.extend_from_slice(section);
        }
        out
    }

    /// Parses a checkpoint's bytes (`path` names it in errors).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, CheckpointError> {
        let corrupt = |problem: &str| CheckpointError::Corrupt {
            path: path.to_path_buf(),
            problem: problem.to_string(),
        };
        if bytes.len() < 12 || &bytes[..8] != MAGIC {
            return Err(corrupt("missing the DPLCKPT header"));
        }
        let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
        if version != FORMAT_VERSION {
            return Err(CheckpointError::Version {
                path: path.to_path_buf(),
                found: version,
            });
        }
        let mut rest = &bytes[12..];
        let mut sections = Vec::new();
        for name in ["metadata", "weights", "optimizer"] {
            if rest.len() < 8 {
                return Err(corrupt(&format!("truncated before the {name} section")));
            }
            let (len, tail) = rest.split_at(8);
            let len = u64::from_le_bytes(len.try_into().unwrap_or([0; 8])) as usize;
            if tail.len() < len {
                return Err(corrupt(&format!(
                    "the {name} section is truncated ({} of {len} bytes)",
                    tail.len()
                )));
            }
            let (section, tail) = tail.split_at(len);
            sections.push(section.to_vec());
            rest = tail;
        }
        if !rest.is_empty() {
            return Err(corrupt(&format!("{} trailing bytes", rest.len())));
        }
        let optimizer = sections.pop().unwrap_or_default();
        let weights = sections.pop().unwrap_or_default();
        let meta_bytes = sections.pop().unwrap_or_default();
        let mut meta: serde_json::Value =
            serde_json::from_slice(&meta_bytes).map_err(|e| corrupt(&format!("metadata: {e}")))?;
        // Training and model settings added after a checkpoint was written take their
        // defaults (the behaviour the run was trained with: e.g. an 8-wide other modality).
        if let (Some(train), Ok(defaults)) = (
            meta.get_mut("train"),
            serde_json::to_value(TrainConfig::new()),
        ) {
            fill_missing(train, &defaults);
        }
        if let (Some(model), Ok(defaults)) = (
            meta.get_mut("model"),
            serde_json::to_value(DplConfig::new(Variant::Single, 1)),
        ) {
            fill_missing(model, &defaults);
        }
        let meta: CheckpointMeta =
            serde_json::from_value(meta).map_err(|e| corrupt(&format!("metadata: {e}")))?;
        Ok(Self {
            meta,
            weights,
            optimizer,
        })
    }

    /// Writes the checkpoint atomically (a temporary file beside it, then a rename).
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let io = |source| CheckpointError::Io {
            path: path.to_path_buf(),
            source,
        };
        let name = path
            .file_name()
            .map_or_else(|| "checkpoint".into(), |n| n.to_string_lossy().into_owned());
        let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
        std::fs::write(&tmp, self.to_bytes()).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }

    /// Reads a checkpoint file.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Checks that the checkpoint holds the `variant` with `points` attention points.
    pub fn expect(&self, variant: Variant, points: usize) -> Result<(), CheckpointError> {
        let m = &self.meta.model;
        if m.variant != variant {
            return Err(CheckpointError::Mismatch {
                what: "recurrent variant",
                expected: format!("{variant}"),
                found: format!("{}", m.variant),
            });
        }
        if m.points != points {
            return Err(CheckpointError::Mismatch {
                what: "K (attention points)",
                expected: points.to_string(),
                found: m.points.to_string(),
            });
        }
        Ok(())
    }

    /// The model with the stored weights on `device`.
    pub fn model(&self, device: &Device) -> Result<DplModel, CheckpointError> {
        crate::model::validate(&self.meta.model).map_err(weights_error)?;
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(self.weights.clone()))
            .map_err(weights_error)?;
        let model = renumber(self.meta.model.init(device));
        model.try_load_record(record).map_err(weights_error)
    }

    /// A trainer that continues exactly where this checkpoint stopped.
    pub fn into_trainer(self, device: &Device) -> Result<Trainer, CheckpointError> {
        if !self.has_optimizer() {
            return Err(CheckpointError::NoOptimizer);
        }
        let model = self.model(device)?;
        let optim = optimizer(&self.meta.train)
            .from_bytes(Bytes::from_bytes_vec(self.optimizer))
            .map_err(weights_error)?;
        Ok(Trainer {
            model,
            optim,
            model_config: self.meta.model,
            config: self.meta.train,
            normalization: self.meta.normalization,
            history: self.meta.history,
            steps: self.meta.steps,
            device: device.clone(),
        })
    }
}

/// The optimizer state with its tensors sorted by name: burn writes them in the order of a
/// hash map, which differs from process to process, so the same training would otherwise
/// give different `last.ckpt` bytes (found by the pipeline determinism test).
fn canonical_pack(bytes: Bytes) -> Result<Vec<u8>, CheckpointError> {
    let reader = burn_pack::Reader::from_bytes(bytes).map_err(weights_error)?;
    let scalars = reader.scalars().clone();
    let metadata = reader.metadata().clone();
    let mut tensors = reader.into_tensors().map_err(weights_error)?;
    tensors.sort_by(|a, b| a.name.cmp(&b.name));
    let mut writer = burn_pack::Writer::new(tensors);
    for (k, v) in &scalars {
        writer = writer.with_scalar(k, *v);
    }
    for (k, v) in &metadata {
        writer = writer.with_metadata(k, v);
    }
    Ok(writer.into_bytes().map_err(weights_error)?.to_vec())
}
