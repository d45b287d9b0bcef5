//! Drawer opening: hook the drawer's bar handle from above and pull the drawer out.

use crate::script::{Script, Segment, down_pose};
use crate::task::{Props, Task, TaskScene, embedded_model, yawed};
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

    /// From the robot's right, so the drawer's travel and the door's swing are seen side-on.
    fn camera(&self, size: u32) -> dpl_sim::render::Camera {
        crate::task::side_camera(size)
    }

    fn prop_state_names(&self) -> &'static [&'static str] {
        &["travel"]
    }

    fn build(&self, placement: &Placement, seed: u64) -> Result<TaskScene, TaskError> {
        let (mut world, panda) = TaskScene::base(seed)?;
        // The cabinet faces the robot: its +x (out of the front) points to the base.
        let frame = yawed(
            CENTER[0] + placement.dx,
            CENTER[1] + placement.dy,
            0.0,
            std::f64::consts::PI,
        );
        let model = embedded_model("cabinet.urdf", CABINET_URDF)?;
        let robot = TaskScene::insert_prop(&mut world, &model, frame, true)?;
        let joint = robot.joint("drawer_slide").cloned();
        Ok(TaskScene {
            world,
            panda,
            props: Props {
                robot,
                object: None,
                joint,
                frame,
            },
            placement: *placement,
        })
    }

    fn script(&self, scene: &TaskScene, rng: &mut ChaCha8Rng) -> Result<Script, TaskError> {
        let frame = scene.props.frame;
        let mut jitter = |mm: f64| rng.random_range(-mm..=mm) * 1e-3;
        let handle = frame * Point3::from(Vector3::from(HANDLE));
        let out = frame.rotation * Vector3::x();
        let yaw =
            std::f64::consts::FRAC_PI_2 + out.y.atan2(out.x) + std::f64::consts::PI + jitter(30.0);
        let grasp = handle.coords + Vector3::new(jitter(2.0), jitter(3.0), jitter(2.0));
        let above = grasp + Vector3::new(0.0, 0.0, 0.1);
        let pulled = grasp + out * (PULL + jitter(5.0));
        let retreat = pulled + Vector3::new(0.0, 0.0, 0.1);
        let mut dur = |base: f64| base * rng.random_range(0.8..=1.2);
        Ok(Script {
            q0: dpl_robots::panda::READY,
            width0: dpl_robots::panda::MAX_WIDTH,
            segments: vec![
                Segment::Path {
                    name: "approach".into(),
                    poses: vec![down_pose(above, yaw)],
                    duration: dur(1.6),
                },
                Segment::Pause { duration: dur(0.2) },
                Segment::Path {
                    name: "pre-grasp".into(),
                    poses: vec![down_pose(grasp, yaw)],
                    duration: dur(1.0),
                },
                Segment::Gripper {
                    width: 0.0,
                    duration: dur(0.5),
                },
                Segment::Pause { duration: dur(0.2) },
                Segment::Path {
                    name: "pull".into(),
                    poses: vec![down_pose(pulled, yaw)],
                    duration: dur(2.5),
                },
                Segment::Gripper {
                    width: dpl_robots::panda::MAX_WIDTH,
                    duration: dur(0.5),
                },
                Segment::Path {
                    name: "retreat".into(),
                    poses: vec![down_pose(retreat, yaw)],
                    duration: dur(0.8),
                },
            ],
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
}
