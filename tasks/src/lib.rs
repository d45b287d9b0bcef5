//! # dpl-tasks
//!
//! Tasks of the DPL testbed (picking, drawer opening, door opening), their object
//! placements and datasets. This crate starts with [`placement`]: the paper's teaching,
//! validation and evaluation positions (Fig. 3(d)).

pub mod placement;

pub use placement::{Placement, PlacementError, PlacementSet, Split};
