//! Drawer opening: hook the drawer's bar handle from above and pull the drawer out.

use crate::script::{Script, Segment, down_pose, release_and_retreat, top_grasp};
use crate::task::{Task, TaskScene, articulated_scene, facing_yaw};
use crate::{Placement, TaskError};
use nalgebra::{Point3, Vector3};
use rand::Rng;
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
        articulated_scene(
            placement,
            seed,
            CENTER,
            ("cabinet.urdf", CABINET_URDF),
            "drawer_slide",
        )
    }

    fn script(&self, scene: &TaskScene, rng: &mut ChaCha8Rng) -> Result<Script, TaskError> {
        let frame = scene.props.frame;
        let mut jitter = |mm: f64| rng.random_range(-mm..=mm) * 1e-3;
        let handle = frame * Point3::from(Vector3::from(HANDLE));
        let out = frame.rotation * Vector3::x();
        let yaw = facing_yaw(&frame) + jitter(30.0);
        let grasp = handle.coords + Vector3::new(jitter(2.0), jitter(3.0), jitter(2.0));
        let above = grasp + Vector3::new(0.0, 0.0, 0.1);
        let pulled = grasp + out * (PULL + jitter(5.0));
        let retreat = pulled + Vector3::new(0.0, 0.0, 0.1);
        let mut dur = |base: f64| base * rng.random_range(0.8..=1.2);
        let mut segments = top_grasp(above, grasp, yaw, &mut dur);
        segments.push(Segment::Path {
            name: "pull".into(),
            poses: vec![down_pose(pulled, yaw)],
            duration: dur(2.5),
        });
        segments.extend(release_and_retreat(retreat, yaw, &mut dur));
        Ok(Script {
            q0: dpl_robots::panda::READY,
            width0: dpl_robots::panda::MAX_WIDTH,
            segments,
        })
    }

    fn prop_state(&self, scene: &TaskScene) -> Vec<f64> {
        vec![scene.joint_position()]
    }

    fn progress(&self, scene: &TaskScene) -> f64 {
        scene.joint_position()
    }

    /// Pulled out at least [`OPEN_SUCCESS`].
    fn success(&self, scene: &TaskScene) -> bool {
        self.progress(scene) >= OPEN_SUCCESS
    }

    /// The gripper closed on the handle where the drawer's travel has taken it.
    fn engaged(&self, scene: &TaskScene) -> bool {
        let travel = scene.joint_position();
        let handle = Vector3::new(HANDLE[0] + travel, HANDLE[1], HANDLE[2]);
        crate::task::holds(scene, &(scene.props.frame * Point3::from(handle)))
    }
}
