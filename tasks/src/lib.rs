//! # dpl-tasks
//!
//! The paper's three tasks (picking, drawer opening, door opening) behind one [`Task`]
//! trait: props loaded from URDF, placements (Fig. 3(d)), scripted demonstrations through
//! the contact physics ([`script`], [`grasp`], [`run_demo`]) and their recordings, the
//! failure taxonomy ([`failure`]) and the randomised episodes of stress runs ([`stress`]).
//!
//! Each task's folder holds its scene (`scene.rs`), its scripted demonstrator
//! (`script.rs`) and its success and engagement predicates (`success.rs`); its `mod.rs`
//! joins them into the [`Task`] implementation.

pub mod dataset;
pub mod demonstrator;
pub mod demos;
mod episode;
mod error;
pub mod failure;
pub mod grasp;
pub mod lerobot;
pub mod modality;
pub mod npy;
pub mod placement;
pub mod script;
pub mod stress;
mod task;

pub mod door;
pub mod drawer;
pub mod insertion;
pub mod picking;

pub use demonstrator::{Demonstrator, Replay};
pub use episode::{DemoOptions, Outcome, Recording, demonstrator, run_demo};
pub use error::TaskError;
pub use failure::{EpisodeMonitor, FailureKind};
pub use modality::Modality;
pub use placement::{Placement, PlacementError, PlacementSet, Split};
pub use script::{Script, Segment, Trajectory, min_jerk};
pub use stress::{EpisodeSpec, PropVariation, StressRanges};
pub use task::{
    ENGAGE_DISTANCE, Props, SCENES_VERSION, TABLE_MATERIAL, TASKS, Task, TaskScene,
    camera_description, embedded_model, holds, static_task, task, tasks, yawed,
};
