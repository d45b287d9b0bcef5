//! Drawer opening: hook the drawer's bar handle from above and pull the drawer out.
//!
//! The cabinet's scene is in [`scene`], the scripted demonstrator in [`script`], success
//! and engagement in [`success`].

mod scene;
mod script;
mod success;

use crate::script::Script;
use crate::task::{Task, TaskScene};
use crate::{Placement, TaskError};
use rand_chacha::ChaCha8Rng;

/// The cabinet URDF shipped in `assets/props/`.
pub const CABINET_URDF: &str = include_str!("../../../assets/props/cabinet.urdf");

/// Centre of the placement square: the cabinet's front face (m, base frame).
pub const CENTER: [f64; 2] = [0.62, 0.0];
/// The handle bar in the drawer's frame at zero travel (cabinet frame).
pub const HANDLE: [f64; 3] = [0.07, 0.0, 0.025 + 0.1];
/// Travel the demonstrator pulls (m).
pub const PULL: f64 = 0.2;
/// Travel that counts as open (m).
pub const OPEN_SUCCESS: f64 = 0.15;

/// The drawer-opening task (paper Fig. 3(b)).
#[derive(Debug, Clone, Copy, Default)]
pub struct Drawer;

impl Task for Drawer {
    fn name(&self) -> &'static str {
        "drawer"
    }

    fn instruction(&self) -> &'static str {
        "Open the drawer."
    }

    fn side(&self) -> f64 {
        0.08
    }

    fn attention_points(&self) -> usize {
        8
    }

    fn time_limit(&self) -> f64 {
        12.0
    }

    /// From the robot's right, so the drawer's travel is seen side-on.
    fn camera(&self, size: u32) -> dpl_sim::render::Camera {
        crate::task::side_camera(size)
    }

    fn prop_state_names(&self) -> &'static [&'static str] {
        &["travel"]
    }

    fn build(&self, placement: &Placement, seed: u64) -> Result<TaskScene, TaskError> {
        scene::build(placement, seed)
    }

    fn script(&self, scene: &TaskScene, rng: &mut ChaCha8Rng) -> Result<Script, TaskError> {
        Ok(script::script(scene, rng))
    }

    fn prop_state(&self, scene: &TaskScene) -> Vec<f64> {
        vec![scene.joint_position()]
    }

    /// The drawer's travel (m).
    fn progress_goal(&self) -> f64 {
        OPEN_SUCCESS
    }

    fn progress(&self, scene: &TaskScene) -> f64 {
        scene.joint_position()
    }

    /// Pulled out at least [`OPEN_SUCCESS`].
    fn success(&self, scene: &TaskScene) -> bool {
        success::opened(scene)
    }

    /// The gripper closed on the handle where the drawer's travel has taken it.
    fn engaged(&self, scene: &TaskScene) -> bool {
        success::holds_handle(scene)
    }
}
