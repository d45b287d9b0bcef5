//! `dpl bench epoch`: whole training epochs on a real dataset, as `dpl train` runs them —
//! mini-batch assembly, the steps, validation and the checkpoint writes — and where each
//! epoch's time goes (the model step alone is `dpl bench train`).

use crate::Error;
use crate::pipeline::training::{TrainingData, load_training_data};
use crate::run::{LAST_FILE, MODEL_FILE};
use dpl_model::burn::prelude::Device;
use dpl_model::{Checkpoint, DplConfig, TrainConfig, Trainer, Variant};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What `dpl bench epoch` runs.
#[derive(Debug, Clone)]
pub struct EpochBenchOptions {
    /// Dataset directory (written by `dpl demos`).
    pub data: PathBuf,
    /// Recurrent part.
    pub variant: Variant,
    /// Epochs to time.
    pub epochs: usize,
    /// Sequences per mini-batch (Table I: 5).
    pub batch: usize,
}

/// One timed epoch.
#[derive(Debug, Clone, Serialize)]
pub struct EpochResult {
    /// Epoch number.
    pub epoch: usize,
    /// The whole epoch, checkpoint writes included (s).
    pub seconds: f64,
    /// Mini-batch assembly (s).
    pub batches: f64,
    /// Forward, backward and optimizer steps (s).
    pub steps: f64,
    /// The validation pass (s).
    pub validation: f64,
    /// Writing `model.ckpt` and the resumable `last.ckpt` (s).
    pub checkpoints: f64,
    /// Frames the steps computed, padding included.
    pub computed_frames: usize,
    /// Frames of the sequences' true lengths.
    pub true_frames: usize,
    /// True training frames per second of the whole epoch.
    pub frames_per_second: f64,
}

/// `dpl bench epoch`.
#[derive(Debug, Clone, Serialize)]
pub struct EpochBench {
    /// The dataset.
    pub data: String,
    /// Task of the dataset.
    pub task: String,
    /// Recurrent part.
    pub variant: String,
    /// Image side.
    pub image_size: usize,
    /// Sequences per batch.
    pub batch: usize,
    /// Training sequences.
    pub sequences: usize,
    /// Every timed epoch.
    pub results: Vec<EpochResult>,
}

/// Trains `options.epochs` epochs of the Table-I model on the dataset (its K and image
/// size), timing each part, the checkpoints written to a temporary directory.
pub fn epoch(options: &EpochBenchOptions) -> Result<EpochBench, Error> {
    if options.epochs == 0 || options.batch == 0 {
        return Err(Error::Run("--epochs and --batch must be > 0".into()));
    }
    let data = load_training_data(&options.data, None)?;
    let model = DplConfig::new(options.variant, data.manifest.attention_points)
        .with_image_size(data.train.image_size())
        .with_other_dim(data.train.other_dim());
    let mut config = TrainConfig::new();
    config.batch_size = options.batch;
    config.epochs = options.epochs;
    let device = Device::default().autodiff();
    let mut trainer = Trainer::new(model, config, data.train.bounds()?, &device)?;
    let scratch = std::env::temp_dir().join(format!("dpl-bench-epoch-{}", std::process::id()));
    crate::run::files::create_dir(&scratch)?;
    let results = time_epochs(&mut trainer, &data, options.epochs, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(EpochBench {
        data: options.data.display().to_string(),
        task: data.manifest.task,
        variant: options.variant.name().into(),
        image_size: data.train.image_size(),
        batch: options.batch,
        sequences: data.train.len(),
        results: results?,
    })
}

/// `epochs` timed epochs of `trainer`, each followed by the checkpoint writes of
/// `dpl train` into `scratch`.
fn time_epochs(
    trainer: &mut Trainer,
    data: &TrainingData,
    epochs: usize,
    scratch: &Path,
) -> Result<Vec<EpochResult>, Error> {
    let (train, validation, task) = (&data.train, data.validation.as_ref(), &data.task);
    let mut results = Vec::new();
    for _ in 0..epochs {
        let started = Instant::now();
        let (log, times) = trainer.run_epoch_timed(train, validation)?;
        let written = Instant::now();
        Checkpoint::from_trainer(trainer, task, false)?.save(&scratch.join(MODEL_FILE))?;
        Checkpoint::from_trainer(trainer, task, true)?.save(&scratch.join(LAST_FILE))?;
        let seconds = started.elapsed().as_secs_f64();
        results.push(EpochResult {
            epoch: log.epoch,
            seconds,
            batches: times.batches,
            steps: times.steps,
            validation: times.validation,
            checkpoints: written.elapsed().as_secs_f64(),
            computed_frames: times.computed_frames,
            true_frames: times.true_frames,
            frames_per_second: times.true_frames as f64 / seconds,
        });
    }
    Ok(results)
}
