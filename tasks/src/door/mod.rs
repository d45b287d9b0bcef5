//! Door opening: grasp the door's bar handle from above and swing the door open about its
//! hinge.
//!
//! The door's scene is in [`scene`], the scripted demonstrator in [`script`], success and
//! engagement in [`success`].

mod scene;
mod script;
mod success;

use crate::script::Script;
use crate::task::{Task, TaskScene};
use crate::{Placement, TaskError};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;

/// The door URDF shipped in `assets/props/`.
pub const DOOR_URDF: &str = include_str!("../../../assets/props/door.urdf");

/// Centre of the placement square: the closed door's front face (m, base frame).
pub const CENTER: [f64; 2] = [0.62, -0.12];
/// The hinge in the door frame.
pub const HINGE: [f64; 3] = [0.0, 0.15, 0.01];
/// The handle bar in the door panel's frame (at the hinge).
pub const HANDLE: [f64; 3] = [0.07, -0.24, 0.21];
/// Angle the demonstrator swings the door to (rad).
pub const SWING: f64 = 0.8;
/// Angle that counts as open (rad).
pub const OPEN_SUCCESS: f64 = 0.5;

/// The door-opening task (paper Fig. 3(c)).
#[derive(Debug, Clone, Copy, Default)]
pub struct Door;

impl Door {
    /// World pose of the handle bar for a door angle (rad), given the door frame.
    pub fn handle_at(frame: &Isometry3<f64>, angle: f64) -> Point3<f64> {
        let hinge = Isometry3::from_parts(
            Translation3::from(Vector3::from(HINGE)),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle),
        );
        frame * hinge * Point3::from(Vector3::from(HANDLE))
    }
}

impl Task for Door {
    fn name(&self) -> &'static str {
        "door"
    }

    fn instruction(&self) -> &'static str {
        "Open the door."
    }

    fn side(&self) -> f64 {
        0.05
    }

    fn attention_points(&self) -> usize {
        4
    }

    fn time_limit(&self) -> f64 {
        12.0
    }

    /// From the robot's right, so the door's swing is seen side-on.
    fn camera(&self, size: u32) -> dpl_sim::render::Camera {
        crate::task::side_camera(size)
    }

    fn prop_state_names(&self) -> &'static [&'static str] {
        &["angle"]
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

    /// The door's angle (rad).
    fn progress_goal(&self) -> f64 {
        OPEN_SUCCESS
    }

    fn progress(&self, scene: &TaskScene) -> f64 {
        scene.joint_position()
    }

    /// Swung open at least [`OPEN_SUCCESS`].
    fn success(&self, scene: &TaskScene) -> bool {
        success::opened(scene)
    }

    /// The gripper closed on the handle where the door's swing has taken it.
    fn engaged(&self, scene: &TaskScene) -> bool {
        success::holds_handle(scene)
    }
}
