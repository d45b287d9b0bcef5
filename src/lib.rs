//! # dpl-testbed
//!
//! Pipeline glue of the testbed: it joins the simulation ([`dpl_sim`]), the robots
//! ([`dpl_robots`]), the tasks ([`dpl_tasks`]) and the models ([`dpl_model`]). The `dpl`
//! binary is a thin command line over this library.

pub mod scene;
