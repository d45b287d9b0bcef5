//! # dpl-testbed
//!
//! The pipeline of the testbed: it joins the simulation ([`dpl_sim`]), the robots
//! ([`dpl_robots`]), the tasks ([`dpl_tasks`]) and the models ([`dpl_model`]). The `dpl`
//! binary is a thin command line over this library: everything a command does can be
//! called from here.
//!
//! - [`run`]: the run directory — file names, configuration layering, the checkpoint that
//!   stands for a run, selection records, and the never-overwrite writers;
//! - [`pipeline`]: datasets, training, open-loop predictions, `dpl reproduce`;
//! - [`closed_loop`]: rollouts, evaluation, checkpoint selection, stress runs, metrics;
//! - [`viz`]: figures, frames with attention points, heat maps;
//! - [`bench`]: the speed benchmarks behind `dpl bench`;
//! - [`robot`]: what `dpl robot` reports about a URDF;
//! - [`scene`]: the scenes and cameras of `dpl render`;
//! - [`parallel`]: the thread pool and the panic guard everything parallel shares;
//! - [`machine`]: the CPU, SIMD features and device a result was measured on.
//!
//! Dependencies run one way: `viz` and `run` use nothing else of the crate, `closed_loop`
//! uses them, `pipeline` uses all three.

pub mod bench;
pub mod closed_loop;
mod error;
pub mod json;
pub mod machine;
pub mod parallel;
pub mod pipeline;
pub mod robot;
pub mod run;
pub mod scene;
pub mod viz;

pub use error::{Error, WithPath};
