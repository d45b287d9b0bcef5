//! Checkpoint selection by closed-loop trials: the per-epoch snapshots of a run
//! (`dpl train --save-every N`, see [`crate::run::epoch_file`]) and its lowest-loss
//! `model.ckpt` each drive the robot at a set of *selection* placements — drawn from their
//! own seed, so never the evaluation's — and the best one is kept as `RUN/selected.ckpt`,
//! which [`crate::run::load_run`] then loads for the run. The record it writes is
//! [`crate::run::selection::Selection`].
//!
//! The validation loss of a short training does not predict its closed loop (measured on
//! the drawer, model (iii), quick profile: a training seed with a lower validation loss
//! than another succeeded in 1 of 36 trials against 31), which is why robomimic-style
//! pipelines pick checkpoints by rollouts.
//!
//! The score of a candidate is its number of successes; ties go to the higher mean task
//! progress ([`dpl_tasks::Task::progress`] in the task's unit, which tells a drawer pulled
//! 10 cm from one not touched), then to the later epoch.

use super::eval::{EvalOptions, failure_counts, run_trials};
use crate::run::files::write_json;
use crate::run::selection::{Candidate, SelectOptions, Selection};
use crate::run::{MODEL_FILE, SELECTED_FILE, SELECTION_FILE, check_task, snapshot_epoch};
use crate::{Error, WithPath};
use dpl_model::Checkpoint;
use std::path::Path;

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
    if !run.is_dir() {
        return Err(Error::Run(format!(
            "{} is not a run directory (select compares the checkpoints a run kept)",
            run.display()
        )));
    }
    let mut found = Vec::new();
    for entry in std::fs::read_dir(run).with_path(run)? {
        let name = entry
            .with_path(run)?
            .file_name()
            .to_string_lossy()
            .into_owned();
        if snapshot_epoch(&name).is_some_and(|epoch| epoch >= from_epoch) {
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
    Ok(found)
}

/// Runs `options.trials` closed-loop trials of every candidate checkpoint of `run` (see the
/// module docs) on `task_name`, copies the best to `RUN/selected.ckpt` and records the
/// selection in `RUN/selection.json`. `progress` is called after each candidate. Every
/// candidate is loaded and checked (its task, their number) before any trial runs, and
/// nothing is written before every candidate has run.
pub fn select(
    run: &Path,
    task_name: &str,
    options: &SelectOptions,
    mut progress: impl FnMut(&Candidate),
) -> Result<Selection, Error> {
    let found = candidates(run, options.from_epoch)?;
    let task = dpl_tasks::task(task_name)?;
    for (_, ckpt) in &found {
        check_task(ckpt, task.name())?;
    }
    let from_epoch = options.from_epoch;
    if found.len() < 2 {
        return Err(Error::Run(format!(
            "{} holds {} checkpoint(s) to choose from (epoch snapshots from epoch {from_epoch} on, and {MODEL_FILE}); train it with `dpl train --save-every N` to keep one every N epochs",
            run.display(),
            found.len()
        )));
    }
    let eval = EvalOptions {
        trials: options.trials,
        seed: options.seed,
        threads: options.threads,
        blend_in: options.blend_in,
        hold: options.hold,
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
    std::fs::copy(&from, &to).with_path(&to)?;
    write_json(&run.join(SELECTION_FILE), &selection)?;
    Ok(selection)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn candidate(epoch: usize, successes: usize, progress: f64) -> Candidate {
        Candidate {
            file: crate::run::epoch_file(epoch),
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
