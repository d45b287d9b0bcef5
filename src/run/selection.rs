//! The record of a checkpoint selection in a run directory (`RUN/selection.json`, beside
//! the chosen `RUN/selected.ckpt`): what it ran with, every candidate's score and the one
//! chosen. The selection itself is [`crate::closed_loop::select`].

use super::{SELECTED_FILE, SELECTION_FILE};
use crate::{Error, WithPath};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Options of [`select`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectOptions {
    /// Trials per candidate.
    pub trials: usize,
    /// Seed of the selection placements (keep it apart from the evaluation's).
    pub seed: u64,
    /// Snapshots of earlier epochs are not candidates (`model.ckpt` always is).
    pub from_epoch: usize,
    /// Blend each trial's first this many commands in from the measured pose (as
    /// `dpl eval --blend-in`; 0: off). Absent in selections made before it existed.
    #[serde(default)]
    pub blend_in: usize,
    /// Hold each trial's first this many commands at the start pose before the blend-in
    /// (as `dpl eval --hold`; 0: off). Absent in selections made before it existed.
    #[serde(default)]
    pub hold: usize,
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
            blend_in: 0,
            hold: 0,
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
        crate::run::files::read_json_if_exists(&run.join(SELECTION_FILE), "a checkpoint selection")
    }
}

/// Removes a run's selection (its checkpoints are about to change).
pub fn forget(run: &Path) -> Result<(), Error> {
    for name in [SELECTED_FILE, SELECTION_FILE] {
        let path = run.join(name);
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            other => other.with_path(&path)?,
        }
    }
    Ok(())
}
