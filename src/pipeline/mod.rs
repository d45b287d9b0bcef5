//! The pipeline's stages: scripted demonstrations written as datasets ([`datasets`]),
//! training runs ([`training`]), open-loop predictions ([`predict`]) and the whole
//! experiment end to end ([`reproduce`]).

pub mod datasets;
pub mod predict;
pub mod reproduce;
pub mod training;
