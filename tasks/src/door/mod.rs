//! Door opening: grasp the door's bar handle from above and swing the door open about its
//! hinge.

use crate::script::{Script, Segment, down_pose, release_and_retreat, top_grasp};
use crate::task::{Task, TaskScene, articulated_scene, facing_yaw};
use crate::{Placement, TaskError};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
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

    fn side(&self) -> f64 {
        0.05
    }

    fn attention_points(&self) -> usize {
        4
    }

    fn time_limit(&self) -> f64 {
        12.0
    }

    /// From the robot's right, so the drawer's travel and the door's swing are seen side-on.
    fn camera(&self, size: u32) -> dpl_sim::render::Camera {
        crate::task::side_camera(size)
    }

    fn prop_state_names(&self) -> &'static [&'static str] {
        &["angle"]
    }

    fn build(&self, placement: &Placement, seed: u64) -> Result<TaskScene, TaskError> {
        articulated_scene(
            placement,
            seed,
            CENTER,
            ("door.urdf", DOOR_URDF),
            "door_hinge",
        )
    }

    fn script(&self, scene: &TaskScene, rng: &mut ChaCha8Rng) -> Result<Script, TaskError> {
        let frame = scene.props.frame;
        let mut jitter = |mm: f64| rng.random_range(-mm..=mm) * 1e-3;
        let yaw = facing_yaw(&frame) + jitter(30.0);
        let offset = Vector3::new(jitter(2.0), jitter(3.0), jitter(2.0));
        let grasp = Door::handle_at(&frame, 0.0).coords + offset;
        let above = grasp + Vector3::new(0.0, 0.0, 0.1);
        let swing = SWING + jitter(40.0);
        // The handle's arc about the hinge; the hand turns with the door.
        let arc: Vec<Isometry3<f64>> = (1..=12)
            .map(|k| {
                let a = swing * f64::from(k) / 12.0;
                down_pose(Door::handle_at(&frame, a).coords + offset, yaw + a)
            })
            .collect();
        let end = arc.last().map_or(grasp, |p| p.translation.vector);
        let retreat = end + Vector3::new(0.0, 0.0, 0.1);
        let mut dur = |base: f64| base * rng.random_range(0.8..=1.2);
        let mut segments = top_grasp(above, grasp, yaw, &mut dur);
        segments.push(Segment::Path {
            name: "swing".into(),
            poses: arc,
            duration: dur(3.0),
        });
        segments.extend(release_and_retreat(retreat, yaw + swing, &mut dur));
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

    /// Swung open at least [`OPEN_SUCCESS`].
    fn success(&self, scene: &TaskScene) -> bool {
        self.progress(scene) >= OPEN_SUCCESS
    }

    /// The gripper closed on the handle where the door's swing has taken it.
    fn engaged(&self, scene: &TaskScene) -> bool {
        let handle = Door::handle_at(&scene.props.frame, scene.joint_position());
        crate::task::holds(scene, &handle)
    }
}
