//! Training runs: a dataset read through dpl-tasks, handed to dpl-model as its own
//! sequence type, trained (or resumed) into a run directory ([`crate::run`]) with a row of
//! `loss.csv` and the checkpoints after every epoch.

use crate::Error;
use crate::run::config::{ConfigSources, DataConfig, RunConfig, resolve_config};
use crate::run::files::{append_line, create_dir, write_file};
use crate::run::{
    CONFIG_FILE, LAST_FILE, LOSS_CSV, LOSS_PLOT, MODEL_FILE, check_task, epoch_file, selection,
};
use crate::viz::plot::{LinePlot, Series};
use dpl_model::burn::prelude::Device;
use dpl_model::train::EpochLog;
use dpl_model::{Checkpoint, SequenceArrays, Sequences, TaskMetadata, Trainer, Variant};
use dpl_tasks::Modality;
use dpl_tasks::dataset::{Manifest, read_manifest, read_split, read_split_manifest};
use dpl_tasks::placement::Split;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Reads one split of a dataset as model sequences, with `modality` as the other modality
/// m.
pub fn load_split(dir: &Path, split: Split, modality: Modality) -> Result<Sequences, Error> {
    let data = read_split(dir, split)?;
    let m = &data.manifest;
    let other = data.modality(modality);
    Ok(Sequences::new(SequenceArrays {
        image_size: m.image_size as usize,
        joint_dim: 8,
        other_dim: modality.width(),
        steps: m.steps,
        images: data.images,
        commands: data.commands,
        joints: data.joints,
        torques: other,
        lengths: m.lengths.clone(),
    })?)
}

/// What a run on the dataset of `task` takes as m unless told otherwise.
pub fn default_modality(task: &str) -> Result<Modality, Error> {
    Ok(dpl_tasks::static_task(task)?.modality())
}

/// A dataset as training reads it: its manifest, its training and (when it has one)
/// validation sequences, and the task a checkpoint trained on it records.
#[derive(Debug)]
pub struct TrainingData {
    /// The manifest.
    pub manifest: Manifest,
    /// Training sequences.
    pub train: Sequences,
    /// Validation sequences.
    pub validation: Option<Sequences>,
    /// What a checkpoint records of the task.
    pub task: TaskMetadata,
}

/// Reads a dataset directory for training, m from `modality` (`None`: the task's
/// [`default_modality`]).
pub fn load_training_data(dir: &Path, modality: Option<Modality>) -> Result<TrainingData, Error> {
    let manifest = read_manifest(dir)?;
    let modality = match modality {
        Some(m) => m,
        None => default_modality(&manifest.task)?,
    };
    let train = load_split(dir, Split::Train, modality)?;
    let validation = if manifest.splits.iter().any(|s| s == "validation") {
        Some(load_split(dir, Split::Validation, modality)?)
    } else {
        None
    };
    let task = TaskMetadata {
        name: manifest.task.clone(),
        control_hz: manifest.model_hz,
        dataset: dir.display().to_string(),
        modality: modality.name().to_string(),
        camera: manifest.camera.clone(),
    };
    Ok(TrainingData {
        manifest,
        train,
        validation,
        task,
    })
}

/// What `dpl train` needs.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Dataset directory (one task).
    pub data: PathBuf,
    /// Run directory.
    pub out: PathBuf,
    /// Configuration sources.
    pub sources: ConfigSources,
    /// Continue `RUN/last.ckpt`.
    pub resume: bool,
    /// Also keep the model of every `save_every`-th epoch as `RUN/epoch_NNNN.ckpt`
    /// ([`epoch_file`]; 0: only `model.ckpt` and `last.ckpt`), e.g. to choose a checkpoint
    /// by closed-loop trials, which the validation loss does not predict.
    pub save_every: usize,
}

/// Progress of a run, reported after every epoch.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// The epoch's log.
    pub log: EpochLog,
    /// Total epochs.
    pub epochs: usize,
    /// Seconds this epoch took.
    pub seconds: f64,
}

/// What a finished run reports.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// The run directory.
    pub dir: PathBuf,
    /// Epochs done (in total, across resumes).
    pub epochs: usize,
    /// The best validation (or training) loss and its epoch.
    pub best: (f64, usize),
    /// Frames per second of training in this invocation.
    pub frames_per_second: f64,
    /// Seconds of the epochs this invocation resumed after (their rows of `loss.csv`
    /// before the resume; a row without a time counts 0): 0 for a fresh run. With the
    /// invocation's own time, the whole training's but for what a stop lost after the
    /// last checkpoint.
    pub earlier_seconds: f64,
}

fn csv_header() -> &'static str {
    "epoch,steps,seconds,train_total,train_image,train_attention,train_commands,train_joints,train_torques,\
     val_total,val_image,val_attention,val_commands,val_joints,val_torques"
}

fn csv_row(p: &EpochLog, seconds: f64) -> String {
    let t = p.train;
    let v = p.validation;
    let val = |f: fn(&dpl_model::train::LossLog) -> f64| {
        v.as_ref().map_or(String::new(), |v| format!("{}", f(v)))
    };
    format!(
        "{},{},{:.3},{},{},{},{},{},{},{},{},{},{},{},{}",
        p.epoch,
        p.steps,
        seconds,
        t.total,
        t.image,
        t.attention,
        t.commands,
        t.joints,
        t.torques,
        val(|l| l.total),
        val(|l| l.image),
        val(|l| l.attention),
        val(|l| l.commands),
        val(|l| l.joints),
        val(|l| l.torques),
    )
}

/// Draws the loss curves of `history` to `path`.
pub fn plot_losses(history: &[EpochLog], title: &str, path: &Path) -> Result<(), Error> {
    let train = history.iter().map(|h| (h.epoch as f64, h.train.total));
    let mut series = vec![Series::new("train", train.collect())];
    if history.iter().any(|h| h.validation.is_some()) {
        let validation = history
            .iter()
            .filter_map(|h| h.validation.map(|v| (h.epoch as f64, v.total)));
        series.push(Series::new("validation", validation.collect()));
    }
    let plot = LinePlot {
        title: title.to_string(),
        x_label: "epoch".into(),
        y_label: "loss (sum over time of the modalities' MSE)".into(),
        log_y: true,
        series,
    };
    Ok(dpl_sim::render::save_png(&plot.render(640, 400)?, path)?)
}

/// The loss that ranks an epoch for `model.ckpt`: its validation loss, or its training
/// loss in a run without a validation split; none for an epoch of a run with one that
/// skipped its validation ([`dpl_model::train::TrainConfig::validate_every`]), so such an
/// epoch never becomes `model.ckpt`.
fn ranking_loss(log: &EpochLog, validated: bool) -> Option<f64> {
    match log.validation {
        Some(v) => Some(v.total),
        None => (!validated).then_some(log.train.total),
    }
}

/// The lowest ranking loss of `history` and its epoch (`(∞, 0)` when no epoch has one).
fn best_of(history: &[EpochLog], validated: bool) -> (f64, usize) {
    history
        .iter()
        .filter_map(|h| ranking_loss(h, validated).map(|l| (l, h.epoch)))
        .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a })
}

/// Where a run starts from.
enum Start {
    /// `RUN/last.ckpt`.
    Resumed(Box<Trainer>),
    /// A fresh model of this configuration.
    Fresh(RunConfig),
}

/// Trains (or resumes) a run; `progress` is called after every epoch.
pub fn train(
    options: &TrainOptions,
    device: &Device,
    mut progress: impl FnMut(Progress),
) -> Result<RunSummary, Error> {
    let manifest = read_manifest(&options.data)?;
    let (start, modality) = if options.resume {
        let (trainer, modality) = resumed_trainer(options, &manifest, device)?;
        (Start::Resumed(Box::new(trainer)), modality)
    } else {
        let config = new_config(options, &manifest)?;
        let modality = config.modality().map_err(|e| Error::Run(e.to_string()))?;
        (Start::Fresh(config), modality)
    };
    let TrainingData {
        manifest,
        train: train_set,
        validation,
        task,
    } = load_training_data(&options.data, Some(modality))?;
    let dir = &options.out;
    let mut trainer = match start {
        Start::Resumed(trainer) => *trainer,
        Start::Fresh(c) => Trainer::new(c.model, c.train, train_set.bounds()?, device)?,
    };
    create_dir(dir)?;
    let earlier_seconds = start_run_files(dir, &trainer, modality)?;
    let validated = validation.is_some();
    let mut best = best_of(trainer.history(), validated);
    let epochs = trainer.config().epochs;
    let started = Instant::now();
    let mut trained_epochs = 0usize;
    while !trainer.finished() {
        if trained_epochs == 0 {
            // The checkpoints a selection compared are about to change.
            selection::forget(dir)?;
        }
        let t0 = Instant::now();
        let log = trainer.run_epoch(&train_set, validation.as_ref())?;
        let seconds = t0.elapsed().as_secs_f64();
        trained_epochs += 1;
        append_line(&dir.join(LOSS_CSV), &csv_row(&log, seconds))?;
        let score = ranking_loss(&log, validated);
        save_epoch(
            dir,
            &trainer,
            &task,
            (&log, score),
            options.save_every,
            &mut best,
        )?;
        progress(Progress {
            log,
            epochs,
            seconds,
        });
    }
    let title = format!(
        "{} model {} loss",
        manifest.task,
        trainer.model_config().variant
    );
    plot_losses(trainer.history(), &title, &dir.join(LOSS_PLOT))?;
    let elapsed = started.elapsed().as_secs_f64();
    Ok(RunSummary {
        dir: dir.clone(),
        epochs: trainer.epoch(),
        best,
        frames_per_second: if elapsed > 0.0 {
            (train_set.frames() * trained_epochs) as f64 / elapsed
        } else {
            0.0
        },
        earlier_seconds,
    })
}

/// The trainer of `RUN/last.ckpt` and its other modality, refused for another task's
/// data; only the epoch count may change on resume, the rest is the run's.
fn resumed_trainer(
    options: &TrainOptions,
    manifest: &Manifest,
    device: &Device,
) -> Result<(Trainer, Modality), Error> {
    let dir = &options.out;
    let last = dir.join(LAST_FILE);
    if !last.exists() {
        return Err(Error::Run(format!(
            "--resume: {} has no {LAST_FILE} to continue",
            dir.display()
        )));
    }
    let ckpt = Checkpoint::load(&last)?;
    check_task(&ckpt, &manifest.task).map_err(|e| Error::Run(format!("--resume: {e}")))?;
    let modality = crate::run::checkpoint_modality(&ckpt.meta.task.modality)?;
    let mut trainer = ckpt.into_trainer(device)?;
    if let Some(e) = options.sources.epochs {
        trainer.config_mut().epochs = e;
    }
    Ok((trainer, modality))
}

/// A fresh run's resolved configuration (defaults: model (iii), K from the dataset's task,
/// the image size of its frames, m the task's [`default_modality`]); refused where a run
/// exists.
fn new_config(options: &TrainOptions, manifest: &Manifest) -> Result<RunConfig, Error> {
    let dir = &options.out;
    if dir.join(LAST_FILE).exists() || dir.join(MODEL_FILE).exists() {
        return Err(Error::Run(format!(
            "{} already holds a run; pass --resume to continue it or choose another --out",
            dir.display()
        )));
    }
    let defaults = RunConfig::new(
        options.sources.variant.unwrap_or(Variant::SensoryUnion),
        manifest.attention_points,
        read_split_manifest(&options.data, Split::Train)?.image_size as usize,
        default_modality(&manifest.task)?,
    );
    resolve_config(defaults, &options.sources)
}

/// The `seconds` column of the `loss.csv` at `path` by epoch (empty where there is none).
fn epoch_seconds(path: &Path) -> BTreeMap<usize, f64> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return BTreeMap::new();
    };
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let mut fields = line.split(',');
            let epoch = fields.next()?.parse().ok()?;
            let seconds = fields.nth(1)?.parse().ok()?;
            Some((epoch, seconds))
        })
        .collect()
}

/// Writes `config.toml` and `loss.csv` with the rows of the epochs already trained (a
/// resumed run's file has no duplicate rows, and keeps the earlier sittings' epoch times);
/// returns the sum of those times (0 for a fresh run).
fn start_run_files(dir: &Path, trainer: &Trainer, modality: Modality) -> Result<f64, Error> {
    let resolved = RunConfig {
        model: trainer.model_config().clone(),
        train: trainer.config().clone(),
        data: DataConfig::of(modality),
    };
    let toml_text = toml::to_string_pretty(&resolved).map_err(|e| Error::Config {
        path: dir.join(CONFIG_FILE),
        message: e.to_string(),
    })?;
    write_file(&dir.join(CONFIG_FILE), toml_text.as_bytes())?;
    let seconds = epoch_seconds(&dir.join(LOSS_CSV));
    let mut csv = String::from(csv_header());
    csv.push('\n');
    let mut earlier = 0.0;
    for h in trainer.history() {
        let s = seconds.get(&h.epoch).copied().unwrap_or(f64::NAN);
        if s.is_finite() {
            earlier += s;
        }
        csv.push_str(&csv_row(h, s));
        csv.push('\n');
    }
    write_file(&dir.join(LOSS_CSV), csv.as_bytes())?;
    Ok(earlier)
}

/// After an epoch whose ranking loss is `score` ([`ranking_loss`]): `model.ckpt` when it
/// improved (or none exists yet), the epoch's snapshot every `save_every` epochs, and
/// always `last.ckpt`.
fn save_epoch(
    dir: &Path,
    trainer: &Trainer,
    task: &TaskMetadata,
    (log, score): (&EpochLog, Option<f64>),
    save_every: usize,
    best: &mut (f64, usize),
) -> Result<(), Error> {
    let improved = score.filter(|&s| s < best.0 || !dir.join(MODEL_FILE).exists());
    let snapshot = save_every > 0 && log.epoch.is_multiple_of(save_every);
    if improved.is_some() || snapshot {
        let model = Checkpoint::from_trainer(trainer, task, false)?;
        if let Some(score) = improved {
            *best = (score.min(best.0), log.epoch);
            model.save(&dir.join(MODEL_FILE))?;
        }
        if snapshot {
            model.save(&dir.join(epoch_file(log.epoch)))?;
        }
    }
    Checkpoint::from_trainer(trainer, task, true)?.save(&dir.join(LAST_FILE))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use dpl_model::train::LossLog;

    fn epoch(epoch: usize, train: f64, validation: Option<f64>) -> EpochLog {
        let log = |total| LossLog {
            total,
            ..LossLog::default()
        };
        EpochLog {
            epoch,
            steps: epoch,
            train: log(train),
            validation: validation.map(log),
        }
    }

    /// An epoch that skipped its validation in a run with a validation split is no
    /// candidate for `model.ckpt`, however low its training loss: training and validation
    /// losses are not compared.
    #[test]
    fn only_validated_epochs_rank_where_the_run_validates() {
        let history = [
            epoch(1, 0.1, None),
            epoch(2, 0.5, Some(2.0)),
            epoch(3, 0.05, None),
            epoch(4, 0.4, Some(1.5)),
        ];
        assert_eq!(best_of(&history, true), (1.5, 4));
        assert_eq!(ranking_loss(&history[0], true), None);
        // Without a validation split every epoch ranks by its training loss.
        let unsplit: Vec<EpochLog> = [(1, 0.3), (2, 0.05), (3, 0.2)]
            .map(|(e, t)| epoch(e, t, None))
            .to_vec();
        assert_eq!(best_of(&unsplit, false), (0.05, 2));
        assert_eq!(best_of(&history[..1], true), (f64::INFINITY, 0));
    }
}
