//! # dpl-testbed
//!
//! Pipeline glue of the testbed: it joins the simulation ([`dpl_sim`]), the robots
//! ([`dpl_robots`]), the tasks ([`dpl_tasks`]) and the models ([`dpl_model`]). The `dpl`
//! binary is a thin command line over this library.

pub mod datasets;
pub mod eval;
pub mod metrics;
pub mod plot;
pub mod predict;
pub mod reproduce;
pub mod rollout;
pub mod scene;
pub mod select;
pub mod stress;
pub mod training;

use std::path::PathBuf;

/// Errors of the pipeline.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A dataset problem.
    #[error(transparent)]
    Dataset(#[from] dpl_tasks::dataset::DatasetError),
    /// Arrays that do not fit the model.
    #[error(transparent)]
    Data(#[from] dpl_model::data::DataError),
    /// Training failed.
    #[error(transparent)]
    Train(#[from] dpl_model::train::TrainError),
    /// A checkpoint problem.
    #[error(transparent)]
    Checkpoint(#[from] dpl_model::CheckpointError),
    /// The policy refused an observation or produced garbage.
    #[error(transparent)]
    Policy(#[from] dpl_model::policy::PolicyError),
    /// A task problem.
    #[error(transparent)]
    Task(Box<dpl_tasks::TaskError>),
    /// A bad configuration.
    #[error("{path}: {message}")]
    Config {
        /// Where the configuration came from.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] dpl_sim::render::RenderError),
    /// A `dpl reproduce` output directory begun with other settings: resuming it would
    /// mix the two (a report under one profile's name over the other's stages).
    #[error(
        "{dir} holds a reproduction begun as the {made_with} profile with other settings than this {asked} run's ({differences}); pass another --out{}",
        if made_with == asked { " (the profile changed since: a finished stage would not be redone)".to_string() } else { format!(", or resume it with --profile {made_with}") }
    )]
    OutputMismatch {
        /// The output directory.
        dir: PathBuf,
        /// The profile it was begun with.
        made_with: String,
        /// The profile asked for now.
        asked: String,
        /// The differing settings, `name then → now`.
        differences: String,
    },
    /// A run-level problem (wrong directory, wrong task…).
    #[error("{0}")]
    Run(String),
}

/// Refuses to replace an existing output `path` unless `force` is on: outputs are never
/// silently overwritten.
pub fn refuse_existing(path: &std::path::Path, force: bool) -> Result<(), Error> {
    if path.exists() && !force {
        return Err(Error::Run(format!(
            "{} exists already; remove it or pass --force to replace it",
            path.display()
        )));
    }
    Ok(())
}

impl From<dpl_tasks::TaskError> for Error {
    fn from(e: dpl_tasks::TaskError) -> Self {
        Self::Task(Box::new(e))
    }
}
