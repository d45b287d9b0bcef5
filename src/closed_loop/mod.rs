//! The closed loop: a controller drives the simulated Panda at 10 Hz ([`rollout`]; many
//! episodes in lockstep with [`rollout::rollout_batch`]), trials at seeded placements with
//! the paper's metrics ([`eval`], [`metrics`]),
//! checkpoint selection by trials ([`select`]) and randomised stress runs ([`stress`]).
//!
//! ```text
//! controller ─┐
//! interpolation ─ rollout ─ eval ─ select
//!                        └─ stress
//! ```

pub mod controller;
pub mod eval;
pub mod interpolation;
pub mod metrics;
pub mod rollout;
pub mod select;
pub mod stress;
