//! Checkpoint selection by closed-loop trials: the per-epoch snapshots of a run
//! (`dpl train --save-every N`, see [`crate::training::epoch_file`]) and its lowest-loss
//! `model.ckpt` each drive the robot at a set of *selection* placements — drawn from their
//! own seed, so never the evaluation's — and the best one is kept as `RUN/selected.ckpt`,
//! which [`crate::training::load_run`] then loads for the run.
//!
//! The validation loss of a short training does not predict its closed loop (measured on
//! the drawer, model (iii), quick profile: a training seed with a lower validation loss
//! than another succeeded in 1 of 36 trials against 31), which is why robomimic-style
//! pipelines pick checkpoints by rollouts.
//!
//! The score of a candidate is its number of successes; ties go to the higher mean task
//! progress ([`dpl_tasks::Task::progress`] in the task's unit, which tells a drawer pulled
//! 10 cm from one not touched), then to the later epoch.
//!
//! ```text
//! RUN/selection.json   every candidate's successes and progress, and the one chosen
//! RUN/selected.ckpt    a copy of the chosen checkpoint
//! ```

use crate::Error;
use crate::eval::{EvalOptions, failure_counts, run_trials};
use crate::training::{MODEL_FILE, epoch_file, write_file};
use dpl_model::Checkpoint;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The record of a selection in a run directory.
pub const SELECTION_FILE: &str = "selection.json";
/// The chosen checkpoint in a run directory.
pub const SELECTED_FILE: &str = "selected.ckpt";

/// Options of [`select`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectOptions {
    /// Trials per candidate.
    pub trials: usize,
    /// Seed of the selection placements (keep it apart from the evaluation's).
    pub seed: u64,
    /// Snapshots of earlier epochs are not candidates (`model.ckpt` always is).
    pub from_epoch: usize,
    /// Worker threads (default: all cores).
    #[serde(skip)]
    pub threads: Option<usize>,
}

impl Default for SelectOptions {
    fn default() -> Self {
        Self {
            trials: 8,
            seed: 500,
            from_epoch: 0,
            threads: None,
        }
    }
}

/// One candidate checkpoint and how it drove.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// File name in the run directory.
    pub file: String,
    /// Epochs trained.
    pub epoch: usize,
    /// Successful trials.
    pub successes: usize,
    /// Mean task progress at the end of the trials (the task's unit; a faulted episode,
    /// which has none, counts 0).
    pub progress: f64,
    /// Failure reasons and their counts.
    pub failures: BTreeMap<String, usize>,
}

/// The outcome of [`select`], as written to `RUN/selection.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// Task.
    pub task: String,
    /// What the selection ran with.
    pub options: SelectOptions,
    /// Every candidate, in epoch order.
    pub candidates: Vec<Candidate>,
    /// Index of the chosen one in `candidates`.
    pub chosen: usize,
}

impl Selection {
    /// The chosen candidate.
    pub fn best(&self) -> &Candidate {
        &self.candidates[self.chosen]
    }

    /// Reads `RUN/selection.json`, if the run has one.
    pub fn read(run: &Path) -> Result<Option<Self>, Error> {
        let path = run.join(SELECTION_FILE);
        let Ok(text) = std::fs::read_to_string(&path) else {
            return Ok(None);
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| Error::Config {
                path,
                message: format!("not a checkpoint selection: {e}"),
            })
    }
}

/// The index of the best candidate: most successes, then the higher mean progress, then
/// the later epoch (candidates are in epoch order).
pub fn best_candidate(candidates: &[Candidate]) -> Option<usize> {
    (0..candidates.len()).max_by(|&a, &b| {
        let (x, y) = (&candidates[a], &candidates[b]);
        x.successes
            .cmp(&y.successes)
            .then(x.progress.total_cmp(&y.progress))
            .then(x.epoch.cmp(&y.epoch))
    })
}

/// The candidate files of a run: its snapshots from `from_epoch` on and `model.ckpt`
/// (unless a snapshot holds the same epoch), in epoch order, each loaded.
fn candidates(run: &Path, from_epoch: usize) -> Result<Vec<(String, Checkpoint)>, Error> {
    let io = |source| Error::Io {
        path: run.to_path_buf(),
        source,
    };
    if !run.is_dir() {
        return Err(Error::Run(format!(
            "{} is not a run directory (select compares the checkpoints a run kept)",
            run.display()
        )));
    }
    let mut found = Vec::new();
    for entry in std::fs::read_dir(run).map_err(io)? {
        let name = entry
            .map_err(io)?
            .file_name()
            .to_string_lossy()
            .into_owned();
        let epoch = name
            .strip_prefix("epoch_")
            .and_then(|n| n.strip_suffix(".ckpt"))
            .and_then(|n| n.parse::<usize>().ok());
        if let Some(epoch) = epoch
            && epoch >= from_epoch
            && name == epoch_file(epoch)
        {
            let ckpt = Checkpoint::load(&run.join(&name))?;
            found.push((name, ckpt));
        }
    }
    let model = run.join(MODEL_FILE);
    if model.exists() {
        let ckpt = Checkpoint::load(&model)?;
        if !found.iter().any(|(_, c)| c.meta.epoch == ckpt.meta.epoch) {
            found.push((MODEL_FILE.to_string(), ckpt));
        }
    }
    found.sort_by_key(|(_, c)| c.meta.epoch);
    if found.len() < 2 {
        return Err(Error::Run(format!(
            "{} holds {} checkpoint(s) to choose from (epoch snapshots from epoch {from_epoch} on, and {MODEL_FILE}); train it with `dpl train --save-every N` to keep one every N epochs",
            run.display(),
            found.len()
        )));
    }
    Ok(found)
}

/// Runs `options.trials` closed-loop trials of every candidate checkpoint of `run` (see the
/// module docs) on `task_name`, copies the best to `RUN/selected.ckpt` and records the
/// selection in `RUN/selection.json`. `progress` is called after each candidate.
pub fn select(
    run: &Path,
    task_name: &str,
    options: &SelectOptions,
    mut progress: impl FnMut(&Candidate),
) -> Result<Selection, Error> {
    let found = candidates(run, options.from_epoch)?;
    let eval = EvalOptions {
        trials: options.trials,
        seed: options.seed,
        threads: options.threads,
        ..EvalOptions::default()
    };
    let mut scored = Vec::with_capacity(found.len());
    for (file, ckpt) in &found {
        let trials = run_trials(ckpt, task_name, &eval)?;
        let candidate = Candidate {
            file: file.clone(),
            epoch: ckpt.meta.epoch,
            successes: trials.iter().filter(|t| t.success).count(),
            progress: trials
                .iter()
                .map(|t| {
                    if t.progress.is_finite() {
                        t.progress
                    } else {
                        0.0
                    }
                })
                .sum::<f64>()
                / trials.len().max(1) as f64,
            failures: failure_counts(&trials),
        };
        progress(&candidate);
        scored.push(candidate);
    }
    let chosen = best_candidate(&scored).unwrap_or(scored.len() - 1);
    let selection = Selection {
        task: found[chosen].1.meta.task.name.clone(),
        options: options.clone(),
        candidates: scored,
        chosen,
    };
    let (from, to) = (run.join(&selection.best().file), run.join(SELECTED_FILE));
    std::fs::copy(&from, &to).map_err(|source| Error::Io { path: to, source })?;
    let json = serde_json::to_string_pretty(&selection).map_err(|e| Error::Run(e.to_string()))?;
    write_file(&run.join(SELECTION_FILE), json.as_bytes())?;
    Ok(selection)
}

/// Removes a run's selection (its checkpoints are about to change).
pub fn forget(run: &Path) -> Result<(), Error> {
    for name in [SELECTED_FILE, SELECTION_FILE] {
        let path = run.join(name);
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(Error::Io { path, source: e });
            }
            _ => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidate(epoch: usize, successes: usize, progress: f64) -> Candidate {
        Candidate {
            file: epoch_file(epoch),
            epoch,
            successes,
            progress,
            failures: BTreeMap::new(),
        }
    }

    #[test]
    fn successes_then_progress_then_the_later_epoch() {
        // The selection trials measured for (iii), seed 0: epoch 45 had the most successes.
        let c = [
            candidate(35, 0, 0.036),
            candidate(40, 2, 0.068),
            candidate(45, 4, 0.098),
            candidate(50, 2, 0.038),
        ];
        assert_eq!(best_candidate(&c), Some(2));
        // Equal successes: the farther pulled drawer.
        let c = [candidate(35, 1, 0.06), candidate(40, 1, 0.02)];
        assert_eq!(best_candidate(&c), Some(0));
        // Nothing to tell them apart: the later epoch.
        let c = [candidate(35, 0, 0.0), candidate(40, 0, 0.0)];
        assert_eq!(best_candidate(&c), Some(1));
        assert_eq!(best_candidate(&[]), None);
    }
}
