//! Training runs: datasets read through dpl-tasks handed to dpl-model as its own sequence
//! type, the run configuration (embedded defaults ← `--config FILE.toml` ← flags ←
//! `--set key=value`, unknown keys refused), and the run directory:
//!
//! ```text
//! RUN/config.toml   the resolved configuration (model + train)
//! RUN/loss.csv      one row per epoch: training and validation loss terms
//! RUN/loss.png      the loss curves
//! RUN/model.ckpt    the weights with the lowest validation loss (model only)
//! RUN/last.ckpt     the latest epoch with optimizer state (what --resume continues)
//! RUN/epoch_NNNN.ckpt  every N-th epoch's weights, with --save-every N
//! RUN/selected.ckpt the snapshot chosen by closed-loop trials (`dpl select`, crate::select)
//! ```
//!
//! A run's model ([`load_run`]) is `selected.ckpt` when a selection chose one, else
//! `model.ckpt`; training more epochs forgets the selection.

use crate::Error;
use crate::plot::{LinePlot, Series};
use dpl_model::train::EpochLog;
use dpl_model::{
    Checkpoint, DplConfig, SequenceArrays, Sequences, TaskMetadata, TrainConfig, Trainer, Variant,
};
use dpl_tasks::dataset::{read_manifest, read_split};
use dpl_tasks::placement::Split;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The model checkpoint of a run (lowest validation loss).
pub const MODEL_FILE: &str = "model.ckpt";
/// The resumable checkpoint of a run.
pub const LAST_FILE: &str = "last.ckpt";

/// A run's configuration as written to `RUN/config.toml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunConfig {
    /// The model.
    pub model: DplConfig,
    /// Training.
    pub train: TrainConfig,
}

/// Reads one split of a dataset as model sequences.
pub fn load_split(dir: &Path, split: Split) -> Result<Sequences, Error> {
    let data = read_split(dir, split)?;
    let m = &data.manifest;
    Ok(Sequences::new(SequenceArrays {
        image_size: m.image_size as usize,
        joint_dim: 8,
        steps: m.steps,
        images: data.images,
        commands: data.commands,
        joints: data.joints,
        torques: data.torques,
        lengths: m.lengths.clone(),
    })?)
}

/// Merges `overlay` into `base`, refusing keys that `base` does not have and values of
/// another type.
fn merge(base: &mut toml::Value, overlay: &toml::Value, path: &str) -> Result<(), String> {
    match (base, overlay) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                let key = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                let known = b.keys().cloned().collect::<Vec<_>>().join(", ");
                let Some(slot) = b.get_mut(k) else {
                    return Err(format!("unknown setting `{key}` (known here: {known})"));
                };
                merge(slot, v, &key)?;
            }
            Ok(())
        }
        (toml::Value::Table(_), _) => Err(format!("`{path}` is a section, not a value")),
        (slot, v) => {
            let fits = matches!(
                (&*slot, v),
                (
                    toml::Value::Float(_),
                    toml::Value::Float(_) | toml::Value::Integer(_)
                ) | (toml::Value::Integer(_), toml::Value::Integer(_))
                    | (toml::Value::String(_), toml::Value::String(_))
                    | (toml::Value::Boolean(_), toml::Value::Boolean(_))
                    | (toml::Value::Array(_), toml::Value::Array(_))
            );
            if !fits {
                return Err(format!(
                    "`{path}` expects a {}, got {}",
                    slot.type_str(),
                    v.type_str()
                ));
            }
            *slot = match (&*slot, v) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(*i as f64),
                _ => v.clone(),
            };
            Ok(())
        }
    }
}

/// Parses `key.path=value` into a nested table (value as TOML, else as a string).
fn parse_set(item: &str) -> Result<toml::Value, String> {
    let (key, value) = item
        .split_once('=')
        .ok_or_else(|| format!("--set `{item}`: expected key=value"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(format!("--set `{item}`: empty key"));
    }
    let value = value.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    let mut v = parsed;
    for part in key.rsplit('.') {
        let mut t = toml::Table::new();
        t.insert(part.to_string(), v);
        v = toml::Value::Table(t);
    }
    Ok(v)
}

/// How a run's configuration is put together.
#[derive(Debug, Clone, Default)]
pub struct ConfigSources {
    /// `--config FILE.toml`.
    pub file: Option<PathBuf>,
    /// `--model`.
    pub variant: Option<Variant>,
    /// `--epochs`.
    pub epochs: Option<usize>,
    /// `--set key=value`, in order.
    pub set: Vec<String>,
}

/// Resolves the configuration: defaults (Table I, K and image size from the dataset) ←
/// file ← `--model`/`--epochs` ← `--set`.
pub fn resolve_config(defaults: RunConfig, sources: &ConfigSources) -> Result<RunConfig, Error> {
    let config_error = |path: &Path, message: String| Error::Config {
        path: path.to_path_buf(),
        message,
    };
    let mut value = toml::Value::try_from(&defaults)
        .map_err(|e| config_error(Path::new("<defaults>"), e.to_string()))?;
    if let Some(file) = &sources.file {
        let text = std::fs::read_to_string(file).map_err(|source| Error::Io {
            path: file.clone(),
            source,
        })?;
        let overlay: toml::Value = toml::from_str::<toml::Table>(&text)
            .map(toml::Value::Table)
            .map_err(|e| config_error(file, e.to_string()))?;
        merge(&mut value, &overlay, "").map_err(|m| config_error(file, m))?;
    }
    let flags = Path::new("<command line>");
    let mut overlays = Vec::new();
    if let Some(v) = sources.variant {
        overlays.push(format!("model.variant=\"{}\"", v.name()));
    }
    if let Some(e) = sources.epochs {
        overlays.push(format!("train.epochs={e}"));
    }
    overlays.extend(sources.set.iter().cloned());
    for item in &overlays {
        let overlay = parse_set(item).map_err(|m| config_error(flags, m))?;
        merge(&mut value, &overlay, "").map_err(|m| config_error(flags, m))?;
    }
    // A bad value is reported against the source that set it: the command line when a
    // flag names the key, else the file.
    let source_of = |key: &str| -> &Path {
        let flagged = overlays
            .iter()
            .any(|o| o.split('=').next().is_some_and(|k| k.trim() == key));
        match &sources.file {
            Some(file) if !flagged => file,
            _ => flags,
        }
    };
    let config: RunConfig = value.try_into().map_err(|e: toml::de::Error| {
        config_error(sources.file.as_deref().unwrap_or(flags), e.to_string())
    })?;
    dpl_model::model::validate(&config.model)
        .map_err(|e| config_error(source_of(&format!("model.{}", e.key)), e.to_string()))?;
    config.train.validate().map_err(|e| {
        let key = match &e {
            dpl_model::train::TrainError::Setting { key, .. } => format!("train.{key}"),
            _ => String::new(),
        };
        config_error(source_of(&key), e.to_string())
    })?;
    Ok(config)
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

/// The file name of epoch `epoch`'s snapshot (see [`TrainOptions::save_every`]).
pub fn epoch_file(epoch: usize) -> String {
    format!("epoch_{epoch:04}.ckpt")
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
    let mut series = vec![Series {
        name: "train".into(),
        points: history
            .iter()
            .map(|h| (h.epoch as f64, h.train.total))
            .collect(),
    }];
    if history.iter().any(|h| h.validation.is_some()) {
        series.push(Series {
            name: "validation".into(),
            points: history
                .iter()
                .filter_map(|h| h.validation.map(|v| (h.epoch as f64, v.total)))
                .collect(),
        });
    }
    let plot = LinePlot {
        title: title.to_string(),
        x_label: "epoch".into(),
        log_y: true,
        series,
    };
    Ok(dpl_sim::render::save_png(&plot.render(640, 400), path)?)
}

fn best_of(history: &[EpochLog]) -> (f64, usize) {
    history
        .iter()
        .map(|h| (h.validation.map_or(h.train.total, |v| v.total), h.epoch))
        .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a })
}

/// Trains (or resumes) a run; `progress` is called after every epoch.
pub fn train(
    options: &TrainOptions,
    device: &dpl_model::burn::prelude::Device,
    mut progress: impl FnMut(Progress),
) -> Result<RunSummary, Error> {
    let manifest = read_manifest(&options.data)?;
    let train_set = load_split(&options.data, Split::Train)?;
    let validation = if manifest.splits.iter().any(|s| s == "validation") {
        Some(load_split(&options.data, Split::Validation)?)
    } else {
        None
    };
    let dir = &options.out;
    let last = dir.join(LAST_FILE);
    let task = TaskMetadata {
        name: manifest.task.clone(),
        control_hz: manifest.model_hz,
        dataset: options.data.display().to_string(),
    };
    let mut trainer = if options.resume {
        if !last.exists() {
            return Err(Error::Run(format!(
                "--resume: {} has no {LAST_FILE} to continue",
                dir.display()
            )));
        }
        let ckpt = Checkpoint::load(&last)?;
        if ckpt.meta.task.name != manifest.task {
            return Err(Error::Run(format!(
                "--resume: the run was trained on task `{}`, the data is for `{}`",
                ckpt.meta.task.name, manifest.task
            )));
        }
        let mut t = ckpt.into_trainer(device)?;
        // Only the epoch count may change on resume: the rest is the run's.
        if let Some(e) = options.sources.epochs {
            t.config_mut().epochs = e;
        }
        t
    } else {
        if last.exists() || dir.join(MODEL_FILE).exists() {
            return Err(Error::Run(format!(
                "{} already holds a run; pass --resume to continue it or choose another --out",
                dir.display()
            )));
        }
        let defaults = RunConfig {
            model: DplConfig::new(
                options.sources.variant.unwrap_or(Variant::SensoryUnion),
                manifest.attention_points,
            )
            .with_image_size(train_set.image_size()),
            train: TrainConfig::new(),
        };
        let config = resolve_config(defaults, &options.sources)?;
        let norm = train_set.bounds()?;
        Trainer::new(config.model, config.train, norm, device)?
    };
    std::fs::create_dir_all(dir).map_err(|source| Error::Io {
        path: dir.clone(),
        source,
    })?;
    let resolved = RunConfig {
        model: trainer.model_config().clone(),
        train: trainer.config().clone(),
    };
    let toml_text = toml::to_string_pretty(&resolved).map_err(|e| Error::Config {
        path: dir.join("config.toml"),
        message: e.to_string(),
    })?;
    write_file(&dir.join("config.toml"), toml_text.as_bytes())?;
    let csv_path = dir.join("loss.csv");
    // Rewrite the CSV from the history so that a resumed run's file has no duplicate rows.
    let mut csv = String::from(csv_header());
    csv.push('\n');
    for h in trainer.history() {
        csv.push_str(&csv_row(h, f64::NAN));
        csv.push('\n');
    }
    write_file(&csv_path, csv.as_bytes())?;
    let mut best = best_of(trainer.history());
    let epochs = trainer.config().epochs;
    let frames = train_set.frames();
    let started = Instant::now();
    let mut trained_epochs = 0usize;
    while !trainer.finished() {
        if trained_epochs == 0 {
            // The checkpoints a selection compared are about to change.
            crate::select::forget(dir)?;
        }
        let t0 = Instant::now();
        let log = trainer.run_epoch(&train_set, validation.as_ref())?;
        let seconds = t0.elapsed().as_secs_f64();
        trained_epochs += 1;
        append(&csv_path, &csv_row(&log, seconds))?;
        let score = log.validation.map_or(log.train.total, |v| v.total);
        let improved = score < best.0 || !dir.join(MODEL_FILE).exists();
        let snapshot = options.save_every > 0 && log.epoch % options.save_every == 0;
        if improved || snapshot {
            let model = Checkpoint::from_trainer(&trainer, &task, false)?;
            if improved {
                best = (score.min(best.0), log.epoch);
                model.save(&dir.join(MODEL_FILE))?;
            }
            if snapshot {
                model.save(&dir.join(epoch_file(log.epoch)))?;
            }
        }
        Checkpoint::from_trainer(&trainer, &task, true)?.save(&last)?;
        progress(Progress {
            log,
            epochs,
            seconds,
        });
    }
    plot_losses(
        trainer.history(),
        &format!(
            "{} model {} loss",
            manifest.task,
            trainer.model_config().variant
        ),
        &dir.join("loss.png"),
    )?;
    let elapsed = started.elapsed().as_secs_f64();
    Ok(RunSummary {
        dir: dir.clone(),
        epochs: trainer.epoch(),
        best,
        frames_per_second: if elapsed > 0.0 {
            (frames * trained_epochs) as f64 / elapsed
        } else {
            0.0
        },
    })
}

pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    std::fs::write(path, bytes).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn append(path: &Path, line: &str) -> Result<(), Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(io)?;
    writeln!(f, "{line}").map_err(io)
}

/// The checkpoint file [`load_run`] reads for `run`: a run directory's
/// `selected.ckpt` when a selection chose one, else its `model.ckpt`; a file as given.
pub fn run_checkpoint(run: &Path) -> PathBuf {
    if run.is_dir() {
        let selected = run.join(crate::select::SELECTED_FILE);
        if selected.exists() {
            selected
        } else {
            run.join(MODEL_FILE)
        }
    } else {
        run.to_path_buf()
    }
}

/// Loads the model checkpoint of a run directory ([`run_checkpoint`]) or a checkpoint file
/// given directly.
pub fn load_run(run: &Path) -> Result<Checkpoint, Error> {
    let path = run_checkpoint(run);
    if !path.exists() {
        return Err(Error::Run(format!(
            "{} holds no checkpoint ({MODEL_FILE}); train one with `dpl train --out {}`",
            run.display(),
            run.display()
        )));
    }
    Ok(Checkpoint::load(&path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn defaults() -> RunConfig {
        RunConfig {
            model: DplConfig::new(Variant::Single, 4),
            train: TrainConfig::new(),
        }
    }

    #[test]
    fn config_layers_and_unknown_keys() {
        let c = resolve_config(
            defaults(),
            &ConfigSources {
                variant: Some(Variant::Separate),
                epochs: Some(7),
                set: vec![
                    "train.learning_rate=0.01".into(),
                    "train.noise.image_noise=0".into(),
                ],
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(c.model.variant, Variant::Separate);
        assert_eq!(c.train.epochs, 7);
        assert_eq!(c.train.learning_rate, 0.01);
        assert_eq!(c.train.noise.image_noise, 0.0);
        for (set, needle) in [
            (
                "train.learnig_rate=0.1",
                "unknown setting `train.learnig_rate`",
            ),
            ("model.points=0", "K must be at least 1"),
            ("train.epochs=\"many\"", "expects a integer"),
            ("train", "expected key=value"),
            ("model.variant=\"iv\"", "unknown variant"),
        ] {
            let err = resolve_config(
                defaults(),
                &ConfigSources {
                    set: vec![set.into()],
                    ..Default::default()
                },
            )
            .unwrap_err()
            .to_string();
            assert!(err.contains(needle), "{set}: {err}");
        }
    }
}
