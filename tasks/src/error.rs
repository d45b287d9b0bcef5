use thiserror::Error;

/// Errors of building tasks and running demonstrations.
#[derive(Debug, Error)]
pub enum TaskError {
    /// No task of that name.
    #[error("unknown task `{name}`; the tasks are: {known}")]
    UnknownTask {
        /// The name asked for.
        name: String,
        /// Known names, joined by ", ".
        known: String,
    },
    /// A prop or robot URDF failed to load.
    #[error(transparent)]
    Urdf(#[from] dpl_robots::UrdfError),
    /// The robot could not be spawned or commanded.
    #[error(transparent)]
    Panda(#[from] dpl_robots::panda::PandaError),
    /// The world could not be built.
    #[error(transparent)]
    Sim(#[from] dpl_sim::SimError),
    /// A via-point of a scripted demonstration is out of reach.
    #[error("scripted demonstration of `{task}`: via-point `{via}` is unreachable: {source}")]
    Unreachable {
        /// The task.
        task: &'static str,
        /// The via-point's name.
        via: String,
        /// The IK failure.
        source: dpl_robots::KinematicsError,
    },
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] dpl_sim::render::RenderError),
    /// A demonstration failed on every attempt.
    #[error(
        "scripted demonstration {index} of `{task}` failed {attempts} times \
         (last: {reason}, progress {progress:.3})"
    )]
    DemoFailed {
        /// The task.
        task: &'static str,
        /// Index of the demonstration.
        index: usize,
        /// Attempts made.
        attempts: u64,
        /// Why the last one failed.
        reason: String,
        /// The last one's progress.
        progress: f64,
    },
    /// A dataset error.
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    /// A stress range or prop variation that cannot be drawn or applied.
    #[error("bad variation: {0}")]
    BadVariation(String),
    /// A placement error.
    #[error(transparent)]
    Placement(#[from] crate::PlacementError),
}
