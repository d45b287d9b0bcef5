//! Picking: grasp a 5 cm cube from the table by friction and lift it.
//!
//! The cube's scene is in [`scene`], the scripted demonstrator in [`script`], success and
//! engagement in [`success`].

mod scene;
mod script;
mod success;

use crate::script::Script;
use crate::task::{Task, TaskScene};
use crate::{FailureKind, Placement, TaskError};
use dpl_sim::render::Camera;
use rand_chacha::ChaCha8Rng;

/// The pick object URDF shipped in `assets/props/`.
pub const CUBE_URDF: &str = include_str!("../../../assets/props/cube.urdf");

/// Centre of the placement square on the table (m, base frame).
pub const CENTER: [f64; 2] = [0.45, 0.0];
/// Edge of the cube (m).
pub const EDGE: f64 = 0.05;
/// Height above the table the cube must be lifted to for success (m).
pub const LIFT_SUCCESS: f64 = 0.08;

/// The picking task (paper Fig. 3(a)).
#[derive(Debug, Clone, Copy, Default)]
pub struct Picking;

impl Task for Picking {
    fn name(&self) -> &'static str {
        "picking"
    }

    fn instruction(&self) -> &'static str {
        "Pick up the cube and lift it."
    }

    fn side(&self) -> f64 {
        0.08
    }

    fn attention_points(&self) -> usize {
        4
    }

    fn time_limit(&self) -> f64 {
        10.0
    }

    /// From the front and above, 0.7 m from the cube: the 8-cm square spans ~10 × 8 px
    /// of 64 (the shared front camera, 1.2 m away, showed it as 5.0 × 3.4 px and the cube as
    /// 3 px, and models trained on it closed the hand at one point wherever the cube was).
    /// The hand is in view from 12 cm above the grasp through the lift; the ready pose is
    /// above the image. Chosen by geometry and adopted by a development-placement study
    /// (docs/evaluation.md, "A picking camera that frames the workspace").
    fn camera(&self, size: u32) -> Camera {
        Camera::square_z_up([0.85, 0.0, 0.62], [0.45, 0.0, 0.08], 40.0, size)
    }

    fn prop_state_names(&self) -> &'static [&'static str] {
        &["x", "y", "z", "qw", "qx", "qy", "qz"]
    }

    fn build(&self, placement: &Placement, seed: u64) -> Result<TaskScene, TaskError> {
        scene::build(placement, seed)
    }

    fn script(&self, scene: &TaskScene, rng: &mut ChaCha8Rng) -> Result<Script, TaskError> {
        Ok(script::script(scene, rng))
    }

    fn prop_state(&self, scene: &TaskScene) -> Vec<f64> {
        scene.object_pose()
    }

    /// The cube's lift above the table (m).
    fn progress_goal(&self) -> f64 {
        LIFT_SUCCESS
    }

    fn progress(&self, scene: &TaskScene) -> f64 {
        success::lift(scene)
    }

    /// Lifted at least [`LIFT_SUCCESS`] and held between the fingers.
    fn success(&self, scene: &TaskScene) -> bool {
        success::lift(scene) >= LIFT_SUCCESS && success::between_fingers(scene)
    }

    /// Lifted at least 1 cm and between the fingers.
    fn engaged(&self, scene: &TaskScene) -> bool {
        success::lift(scene) >= 0.01 && success::between_fingers(scene)
    }

    fn miss(&self) -> FailureKind {
        FailureKind::MissedGrasp
    }
}
