//! # dpl-model
//!
//! Deep predictive learning models of the testbed, on burn. The model learns from arrays
//! only: it depends on none of the simulation crates.
//!
//! - [`attention`]: attention encoder, spatial soft argmax, heatmaps, image decoder;
//! - [`recurrent`]: the recurrent parts (i), (ii), (iii) from shared cells and heads;
//! - [`model`]: the whole model, one step, whole sequences and the t → t+1 loss;
//! - [`loss`]: masked per-modality sequence MSE and its weights;
//! - [`data`] and [`normalize`]: the model's sequence type, [0.1, 0.9] normalisation,
//!   mini-batches with input noise;
//! - [`kernels`] and [`fastconv`]: host kernels for the 3×3 image layers and the burn
//!   operation with its own backward that runs them (the fast training path);
//! - [`train`]: seeded, resumable training with Adam and validation;
//! - [`checkpoint`]: self-contained checkpoint files;
//! - [`policy`]: the closed-loop rollout policy;
//! - [`host`]: the process's allocator settings that CPU training depends on.

pub use burn;

pub mod attention;
pub mod checkpoint;
pub mod data;
pub mod fastattention;
pub mod fastconv;
pub mod fastlstm;
pub mod host;
pub mod kernels;
pub mod loss;
pub mod model;
pub mod normalize;
pub mod policy;
pub mod profile;
pub mod recurrent;
pub mod synthetic;
#[cfg(test)]
mod test_tensors;
pub mod train;

pub use checkpoint::{Checkpoint, CheckpointError, TaskMetadata};
pub use data::{Normalization, SequenceArrays, Sequences};
pub use fastconv::Kernels;
pub use model::{Decode, DplConfig, DplModel};
pub use policy::{Policy, PolicyOutput, RawObservation};
pub use recurrent::Variant;
pub use train::{LrSchedule, TrainConfig, Trainer};

pub use normalize::{Bounds, NormalizeError};
