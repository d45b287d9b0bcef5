//! Picking: grasp a 5 cm cube from the table by friction and lift it.

use crate::script::{Script, Segment, down_pose, top_grasp};
use crate::task::{ENGAGE_DISTANCE, Props, Task, TaskScene, embedded_model, yawed};
use crate::{FailureKind, Placement, TaskError};
use nalgebra::Vector3;
use rand::Rng;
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

    fn side(&self) -> f64 {
        0.08
    }

    fn attention_points(&self) -> usize {
        4
    }

    fn time_limit(&self) -> f64 {
        10.0
    }

    fn prop_state_names(&self) -> &'static [&'static str] {
        &["x", "y", "z", "qw", "qx", "qy", "qz"]
    }

    fn build(&self, placement: &Placement, seed: u64) -> Result<TaskScene, TaskError> {
        let (mut world, panda) = TaskScene::base(seed)?;
        let frame = yawed(
            CENTER[0] + placement.dx,
            CENTER[1] + placement.dy,
            EDGE / 2.0,
            placement.yaw,
        );
        let model = embedded_model("cube.urdf", CUBE_URDF)?;
        let robot = TaskScene::insert_prop(&mut world, &model, frame, false)?;
        let object = robot.links.first().and_then(|l| l.body);
        Ok(TaskScene {
            world,
            panda,
            props: Props {
                robot,
                object,
                joint: None,
                frame,
            },
            placement: *placement,
        })
    }

    fn script(&self, scene: &TaskScene, rng: &mut ChaCha8Rng) -> Result<Script, TaskError> {
        let cube = scene.props.frame.translation.vector;
        let mut jitter = |mm: f64| rng.random_range(-mm..=mm) * 1e-3;
        // Square to the nearest pair of faces (the cube is symmetric by quarter turns), then
        // ±0.05 rad of human-like error.
        let faces = {
            let q = std::f64::consts::FRAC_PI_2;
            let a = scene.props.frame.rotation.euler_angles().2;
            a - (a / q).round() * q
        };
        let yaw = faces + jitter(50.0);
        let grasp = Vector3::new(
            cube.x + jitter(3.0),
            cube.y + jitter(3.0),
            cube.z + jitter(2.0),
        );
        let above = grasp + Vector3::new(0.0, 0.0, 0.12);
        let lifted = grasp + Vector3::new(jitter(5.0), jitter(5.0), 0.16);
        let mut dur = |base: f64| base * rng.random_range(0.8..=1.2);
        let mut segments = top_grasp(above, grasp, yaw, &mut dur);
        segments.extend([
            Segment::Path {
                name: "lift".into(),
                poses: vec![down_pose(lifted, yaw)],
                duration: dur(1.4),
            },
            Segment::Pause { duration: dur(0.5) },
        ]);
        Ok(Script {
            q0: dpl_robots::panda::READY,
            width0: dpl_robots::panda::MAX_WIDTH,
            segments,
        })
    }

    fn prop_state(&self, scene: &TaskScene) -> Vec<f64> {
        scene
            .props
            .object
            .and_then(|b| scene.body_pose(b))
            .map_or_else(
                || vec![f64::NAN; 7],
                |p| {
                    let t = p.translation.vector;
                    let q = p.rotation;
                    vec![t.x, t.y, t.z, q.w, q.i, q.j, q.k]
                },
            )
    }

    fn progress(&self, scene: &TaskScene) -> f64 {
        let z = self.prop_state(scene)[2];
        z - EDGE / 2.0
    }

    /// Lifted at least [`LIFT_SUCCESS`] and held between the fingers (within 3 cm of the TCP).
    fn success(&self, scene: &TaskScene) -> bool {
        let s = self.prop_state(scene);
        let cube = Vector3::new(s[0], s[1], s[2]);
        let tcp = scene.panda.tcp_pose().translation.vector;
        self.progress(scene) >= LIFT_SUCCESS && (cube - tcp).norm() < ENGAGE_DISTANCE
    }

    /// Lifted at least 1 cm and within [`ENGAGE_DISTANCE`] of the TCP.
    fn engaged(&self, scene: &TaskScene) -> bool {
        let s = self.prop_state(scene);
        let cube = Vector3::new(s[0], s[1], s[2]);
        let tcp = scene.panda.tcp_pose().translation.vector;
        self.progress(scene) >= 0.01 && (cube - tcp).norm() < ENGAGE_DISTANCE
    }

    fn miss(&self) -> FailureKind {
        FailureKind::MissedGrasp
    }
}
