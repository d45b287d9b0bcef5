//! The pipeline's error type, and the one way a failed file operation becomes an error that
//! names its file ([`WithPath`]).

use std::path::{Path, PathBuf};

/// Errors of the pipeline.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A dataset problem.
    #[error(transparent)]
    Dataset(#[from] dpl_tasks::dataset::DatasetError),
    /// A LeRobot dataset problem.
    #[error(transparent)]
    LeRobot(#[from] dpl_tasks::lerobot::LeRobotError),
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
    /// The physics world refused a setting.
    #[error(transparent)]
    Sim(#[from] dpl_sim::SimError),
    /// A URDF problem.
    #[error(transparent)]
    Urdf(Box<dpl_robots::UrdfError>),
    /// The Panda refused a command or a configuration.
    #[error(transparent)]
    Panda(#[from] dpl_robots::panda::PandaError),
    /// A kinematics problem (unknown frame, joints outside their limits…).
    #[error(transparent)]
    Kinematics(#[from] dpl_robots::KinematicsError),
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

impl From<dpl_tasks::TaskError> for Error {
    fn from(e: dpl_tasks::TaskError) -> Self {
        Self::Task(Box::new(e))
    }
}

impl From<dpl_robots::UrdfError> for Error {
    fn from(e: dpl_robots::UrdfError) -> Self {
        Self::Urdf(Box::new(e))
    }
}

impl From<serde_json::Error> for Error {
    fn from(e: serde_json::Error) -> Self {
        Self::Run(format!("JSON: {e}"))
    }
}

/// Attaches the file a failed I/O operation was about: `std::fs::write(&p, b).with_path(&p)?`.
///
/// ```
/// use dpl_testbed::WithPath;
/// let err = std::fs::read("/no/such/file").with_path("/no/such/file").unwrap_err();
/// assert!(err.to_string().starts_with("/no/such/file: "));
/// ```
pub trait WithPath<T> {
    /// The result, its error naming `path`.
    fn with_path(self, path: impl AsRef<Path>) -> Result<T, Error>;
}

impl<T> WithPath<T> for std::io::Result<T> {
    fn with_path(self, path: impl AsRef<Path>) -> Result<T, Error> {
        self.map_err(|source| Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        })
    }
}
