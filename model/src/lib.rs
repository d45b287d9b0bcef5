//! # dpl-model
//!
//! Deep predictive learning models of the testbed. The model learns from arrays only: it
//! depends on none of the simulation crates. This crate starts with [`normalize`]: the
//! per-dimension scaling of every modality into [0.1, 0.9] from dataset bounds, which a
//! checkpoint stores so a rollout scales observations exactly as training did.

pub mod normalize;

pub use normalize::{Bounds, NormalizeError};
