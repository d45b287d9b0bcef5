//! # dpl-sim
//!
//! The physics side of the DPL testbed: a [`World`] wrapping Rapier's [`PhysicsWorld`]
//! with a fixed-step [`Clock`] from which the 50 Hz sensor and 10 Hz control instants
//! are derived, physics settings measured to hold a friction grasp, and small scene
//! helpers (table, boxes).
//!
//! ```
//! use dpl_sim::{World, WorldBuilder};
//!
//! let mut world = WorldBuilder::new().seed(7).build().unwrap();
//! let table = dpl_sim::scene::TableBuilder::new().build(&mut world);
//! assert!(world.physics().bodies.get(table.body).is_some());
//! let tick = world.step();
//! assert_eq!(tick.step, 1);
//! ```
//!
//! [`PhysicsWorld`]: rapier3d::prelude::PhysicsWorld

mod clock;
mod error;
pub mod render;
pub mod scene;
pub mod visual;
mod world;

pub use clock::{Clock, ClockConfig, Tick};
pub use error::SimError;
pub use rapier3d;
pub use visual::{Attachment, Material, Pattern, Visuals};
pub use world::{Controller, PhysicsSettings, World, WorldBuilder};
