//! The run directory: what a training run writes, which checkpoint stands for the run, the
//! record of a checkpoint selection, and the rules every output follows.
//!
//! ```text
//! RUN/config.toml      the resolved configuration (model + train), see [`config`]
//! RUN/loss.csv         one row per epoch: training and validation loss terms
//! RUN/loss.png         the loss curves
//! RUN/model.ckpt       the weights with the lowest validation loss (model only)
//! RUN/last.ckpt        the latest epoch with optimizer state (what --resume continues)
//! RUN/epoch_NNNN.ckpt  every N-th epoch's weights, with `dpl train --save-every N`
//! RUN/selected.ckpt    the checkpoint chosen by closed-loop trials (`dpl select`)
//! RUN/selection.json   every candidate's score in that selection, see [`selection`]
//! ```
//!
//! A run's model ([`load_run`]) is `selected.ckpt` when a selection chose one, else
//! `model.ckpt`; training more epochs forgets the selection ([`selection::forget`]).

pub mod config;
pub mod files;
pub mod selection;

use crate::Error;
use dpl_model::Checkpoint;
use std::path::{Path, PathBuf};

/// The resolved configuration of a run.
pub const CONFIG_FILE: &str = "config.toml";
/// The per-epoch losses of a run.
pub const LOSS_CSV: &str = "loss.csv";
/// The loss curves of a run.
pub const LOSS_PLOT: &str = "loss.png";
/// The model checkpoint of a run (lowest validation loss).
pub const MODEL_FILE: &str = "model.ckpt";
/// The resumable checkpoint of a run.
pub const LAST_FILE: &str = "last.ckpt";
/// The checkpoint a selection chose.
pub const SELECTED_FILE: &str = "selected.ckpt";
/// The record of a selection.
pub const SELECTION_FILE: &str = "selection.json";

/// The file name of epoch `epoch`'s snapshot (`dpl train --save-every N`).
///
/// ```
/// assert_eq!(dpl_testbed::run::epoch_file(40), "epoch_0040.ckpt");
/// ```
pub fn epoch_file(epoch: usize) -> String {
    format!("epoch_{epoch:04}.ckpt")
}

/// The epoch of a snapshot's file name, if it is one ([`epoch_file`]'s inverse).
pub fn snapshot_epoch(name: &str) -> Option<usize> {
    let epoch = name
        .strip_prefix("epoch_")
        .and_then(|n| n.strip_suffix(".ckpt"))
        .and_then(|n| n.parse::<usize>().ok())?;
    (epoch_file(epoch) == name).then_some(epoch)
}

/// The checkpoint file [`load_run`] reads for `run`: a run directory's `selected.ckpt` when
/// a selection chose one, else its `model.ckpt`; a file as given.
pub fn run_checkpoint(run: &Path) -> PathBuf {
    if run.is_dir() {
        let selected = run.join(SELECTED_FILE);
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

/// The other modality m a checkpoint names ([`dpl_model::TaskMetadata::modality`]).
pub fn checkpoint_modality(name: &str) -> Result<dpl_tasks::Modality, Error> {
    name.parse()
        .map_err(|e| Error::Run(format!("the checkpoint's {e}")))
}

/// Refuses to use `ckpt` on a task other than the one it was trained on, or from a camera
/// other than the one its training images came from ([`check_camera`]).
pub fn check_task(ckpt: &Checkpoint, task: &str) -> Result<(), Error> {
    if ckpt.meta.task.name != task {
        return Err(Error::Run(format!(
            "the checkpoint was trained on task `{}`, not `{task}`",
            ckpt.meta.task.name
        )));
    }
    check_camera(ckpt.meta.task.camera.as_deref(), task)
}

/// Refuses a model whose training images came from a camera (`recorded`, in
/// [`dpl_tasks::camera_description`]'s words) other than the one this build renders
/// `task` from. A checkpoint that records none (written before cameras were recorded, or
/// trained on another tool's dataset) is taken as it is.
pub fn check_camera(recorded: Option<&str>, task: &str) -> Result<(), Error> {
    let (Some(recorded), Ok(t)) = (recorded, dpl_tasks::task(task)) else {
        return Ok(());
    };
    let now = dpl_tasks::camera_description(t.as_ref());
    if recorded == now {
        return Ok(());
    }
    Err(Error::Run(format!(
        "the checkpoint's training images came from the camera `{recorded}`, but this build \
         renders `{task}` from `{now}`: train again on demonstrations from this build"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: picking's camera changed (dc11c20); a model trained on the old images
    /// is refused rather than driven from the new camera.
    #[test]
    fn a_model_is_refused_from_another_camera_than_its_training_images() {
        let picking = dpl_tasks::task("picking").unwrap();
        let now = dpl_tasks::camera_description(picking.as_ref());
        check_camera(Some(&now), "picking").unwrap();
        check_camera(None, "picking").unwrap();
        let old = "eye (1.3, 0, 0.85), target (0.42, 0, 0.15), up (0, 0, 1), fov 48°";
        let refused = check_camera(Some(old), "picking").unwrap_err().to_string();
        assert!(refused.contains(old) && refused.contains(&now), "{refused}");
        // The drawer's camera did not change: the same words are accepted.
        let drawer = dpl_tasks::task("drawer").unwrap();
        check_camera(
            Some(&dpl_tasks::camera_description(drawer.as_ref())),
            "drawer",
        )
        .unwrap();
    }

    #[test]
    fn snapshot_names_round_trip_and_others_are_not_snapshots() {
        assert_eq!(snapshot_epoch(&epoch_file(7)), Some(7));
        assert_eq!(snapshot_epoch(&epoch_file(12345)), Some(12345));
        for other in [
            "epoch_7.ckpt",
            "epoch_0007.ckpt.tmp",
            MODEL_FILE,
            "epoch_x.ckpt",
        ] {
            assert_eq!(snapshot_epoch(other), None, "{other}");
        }
    }
}
