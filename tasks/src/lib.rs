//! # dpl-tasks
//!
//! The paper's three tasks (picking, drawer opening, door opening) behind one [`Task`]
//! trait: props loaded from URDF, placements (Fig. 3(d)), scripted demonstrations through
//! the contact physics ([`script`], [`run_demo`]) and their recordings.

pub mod dataset;
pub mod demos;
mod episode;
mod error;
pub mod npy;
pub mod placement;
pub mod script;
mod task;
pub mod variation;

pub mod door;
pub mod drawer;
pub mod picking;

pub use episode::{DemoOptions, Outcome, Recording, run_demo};
pub use error::TaskError;
pub use placement::{Placement, PlacementError, PlacementSet, Split};
pub use script::{Script, Segment, Trajectory, min_jerk};
pub use task::{
    ENGAGE_DISTANCE, Props, TABLE_MATERIAL, Task, TaskScene, embedded_model, holds, task, tasks,
    yawed,
};
pub use variation::{EpisodeMonitor, EpisodeSpec, FailureKind, PropVariation, StressRanges};
