//! Figures and frames: plots with real typography ([`plot`]), camera frames with attention
//! points ([`frames`]), the stress runs' success heat maps ([`heatmap`]). Nothing here
//! knows the pipeline: every function draws the data it is given.

pub mod frames;
pub mod heatmap;
pub mod plot;
