//! # dpl-model
//!
//! Deep predictive learning models of the testbed, on burn. The model learns from arrays
//! only: it depends on none of the simulation crates. So far: [`normalize`] (the
//! per-dimension scaling of every modality into [0.1, 0.9] from dataset bounds) and
//! [`attention`] (the attention encoder, spatial soft argmax, heatmaps and image decoder)
//! [`recurrent`] (the recurrent parts (i), (ii), (iii)), [`loss`] (masked per-modality
//! sequence MSE and its weights) and [`model`] (the whole model, one step and the t → t+1
//! loss over padded sequences).

pub use burn;

pub mod attention;
pub mod loss;
pub mod model;
pub mod normalize;
pub mod recurrent;
pub mod synthetic;

pub use normalize::{Bounds, NormalizeError};
