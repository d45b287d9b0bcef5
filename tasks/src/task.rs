//! The [`Task`] trait, the scene every task builds on, and the task registry.

use crate::demonstrator::Demonstrator;
use crate::{EpisodeMonitor, FailureKind, Placement, PlacementSet, Script, TaskError};
use dpl_robots::panda::{self, Panda, PandaConfig};
use dpl_robots::{InsertOptions, JointHandle, PackagePath, RobotHandle, UrdfModel, from_pose};
use dpl_sim::rapier3d::prelude::RigidBodyHandle;
use dpl_sim::render::Camera;
use dpl_sim::{Material, Pattern, World, WorldBuilder};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// The table URDF shipped in `assets/props/`.
pub const TABLE_URDF: &str = include_str!("../../assets/props/table.urdf");

/// The table's material: light wood with a faint checker so depth and motion read.
pub const TABLE_MATERIAL: Material =
    Material::solid(0.52, 0.38, 0.24).with_pattern(Pattern::Checker {
        cell: 0.1,
        contrast: 0.18,
    });

/// Loads an embedded prop URDF (`name` labels it in errors).
pub fn embedded_model(name: &str, xml: &str) -> Result<UrdfModel, TaskError> {
    Ok(UrdfModel::from_str_at(
        xml,
        Path::new(&format!("assets/props/{name} (embedded)")),
        Path::new("."),
        &PackagePath::default(),
    )?)
}

/// A task's props in the world.
#[derive(Debug, Clone)]
pub struct Props {
    /// The prop as inserted (object, cabinet, door).
    pub robot: RobotHandle,
    /// The free object (picking).
    pub object: Option<RigidBodyHandle>,
    /// The articulated joint (drawer slide, door hinge).
    pub joint: Option<JointHandle>,
    /// Pose of the prop's frame in the world.
    pub frame: Isometry3<f64>,
    /// Further props (the insertion's peg beside its jig).
    pub extra: Vec<RobotHandle>,
}

impl Props {
    /// Every prop: the main one, then the extra ones.
    pub fn all(&self) -> impl Iterator<Item = &RobotHandle> {
        std::iter::once(&self.robot).chain(&self.extra)
    }
}

/// A built task scene: the world, the Panda on its table, and the props.
#[derive(Debug)]
pub struct TaskScene {
    /// The world.
    pub world: World,
    /// The robot.
    pub panda: Panda,
    /// The props.
    pub props: Props,
    /// Where the props were placed.
    pub placement: Placement,
}

impl TaskScene {
    /// The table, the Panda at the ready pose with the gripper open, and nothing else.
    pub fn base(seed: u64) -> Result<(World, Panda), TaskError> {
        Self::base_with(seed, panda::MAX_WIDTH, &PandaConfig::default())
    }

    /// [`TaskScene::base`] with the gripper opened to `width` (m) at the start and the
    /// Panda's servo settings `config`.
    pub fn base_with(
        seed: u64,
        width: f64,
        config: &PandaConfig,
    ) -> Result<(World, Panda), TaskError> {
        let mut world = WorldBuilder::new().seed(seed).build()?;
        let table = embedded_model("table.urdf", TABLE_URDF)?
            .insert(&mut world, &InsertOptions::default())?;
        if let Some(body) = table.links.first().and_then(|l| l.body) {
            world.visuals_mut().set_body_material(body, TABLE_MATERIAL);
        }
        let model = panda::model()?;
        let panda = Panda::spawn(&mut world, &model, config, &panda::READY, width)?;
        Ok((world, panda))
    }

    /// Inserts a prop at `frame` (world pose).
    pub fn insert_prop(
        world: &mut World,
        model: &UrdfModel,
        frame: Isometry3<f64>,
        fixed: bool,
    ) -> Result<RobotHandle, TaskError> {
        Self::insert_prop_with_friction(
            world,
            model,
            frame,
            fixed,
            InsertOptions::default().friction,
        )
    }

    /// [`TaskScene::insert_prop`] with the contact friction `friction` on its colliders.
    pub fn insert_prop_with_friction(
        world: &mut World,
        model: &UrdfModel,
        frame: Isometry3<f64>,
        fixed: bool,
        friction: f64,
    ) -> Result<RobotHandle, TaskError> {
        let options = InsertOptions {
            base_pose: frame,
            fixed_base: fixed,
            friction,
            ..InsertOptions::default()
        };
        Ok(model.insert(world, &options)?)
    }

    /// Position of a body in the world.
    pub fn body_pose(&self, body: RigidBodyHandle) -> Option<Isometry3<f64>> {
        self.world
            .physics()
            .bodies
            .get(body)
            .map(|b| from_pose(b.position()))
    }

    /// The free object's pose (the cube, the peg): x y z (m) and the quaternion qw qx qy
    /// qz; NaN without one.
    pub fn object_pose(&self) -> Vec<f64> {
        self.props
            .object
            .and_then(|b| self.body_pose(b))
            .map_or_else(
                || vec![f64::NAN; 7],
                |p| {
                    let t = p.translation.vector;
                    let q = p.rotation;
                    vec![t.x, t.y, t.z, q.w, q.i, q.j, q.k]
                },
            )
    }

    /// Position of the articulated joint (m or rad).
    pub fn joint_position(&self) -> f64 {
        self.props
            .joint
            .as_ref()
            .map_or(f64::NAN, |j| j.state(self.world.physics()).0)
    }
}

/// Builds the scene of an articulated prop (cabinet, door) that faces the robot, its
/// front at `center` + the placement offset, and finds its joint `joint`.
pub fn articulated_scene(
    placement: &Placement,
    seed: u64,
    center: [f64; 2],
    (file, xml): (&str, &str),
    joint: &str,
) -> Result<TaskScene, TaskError> {
    let (mut world, panda) = TaskScene::base(seed)?;
    // The prop's +x (out of its front) points to the robot base.
    let frame = yawed(
        center[0] + placement.dx,
        center[1] + placement.dy,
        0.0,
        std::f64::consts::PI + placement.yaw,
    );
    let model = embedded_model(file, xml)?;
    let robot = TaskScene::insert_prop(&mut world, &model, frame, true)?;
    let joint = robot.joint(joint).cloned();
    Ok(TaskScene {
        world,
        panda,
        props: Props {
            robot,
            object: None,
            joint,
            frame,
            extra: Vec::new(),
        },
        placement: *placement,
    })
}

/// The hand yaw at which the fingers close along the normal of the prop's front (the pull
/// direction of a bar handle).
pub fn facing_yaw(frame: &Isometry3<f64>) -> f64 {
    let out = frame.rotation * Vector3::x();
    std::f64::consts::FRAC_PI_2 + out.y.atan2(out.x) + std::f64::consts::PI
}

/// A camera from the robot's right side looking at the workspace (drawer, door).
pub fn side_camera(size: u32) -> Camera {
    Camera::square_z_up([0.6, -1.05, 0.75], [0.48, 0.0, 0.14], 45.0, size)
}

/// A pose from position and yaw about world z.
pub fn yawed(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

/// A manipulation task: its scene, scripted demonstrator, success predicate, camera and
/// time limit. Implement it to add a task; register it in [`tasks`].
pub trait Task: std::fmt::Debug + Send + Sync {
    /// Short name (`picking`, `drawer`, `door`).
    fn name(&self) -> &'static str;
    /// The task in words, as a language-conditioned policy gets it (LeRobot's `task`).
    fn instruction(&self) -> &'static str;
    /// Side L of the placement square (m).
    fn side(&self) -> f64;
    /// Number of attention points K the model uses for this task.
    fn attention_points(&self) -> usize;
    /// Episode time limit (s).
    fn time_limit(&self) -> f64;
    /// Names of the prop-state values ([`Task::prop_state`]).
    fn prop_state_names(&self) -> &'static [&'static str];
    /// The task camera at `size` × `size` pixels. The default, from the front 1.2 m from
    /// the square's centre, suits large props; every task here has its own, which frames
    /// its props (`tasks/tests/camera.rs`).
    fn camera(&self, size: u32) -> Camera {
        Camera::square_z_up([1.3, 0.0, 0.85], [0.42, 0.0, 0.15], 48.0, size)
    }
    /// The placements of the task.
    fn placements(&self) -> Result<PlacementSet, TaskError> {
        Ok(PlacementSet::new(self.side())?)
    }
    /// Builds the scene with the props at `placement`.
    fn build(&self, placement: &Placement, seed: u64) -> Result<TaskScene, TaskError>;
    /// The scripted demonstration for a built scene, with human-like variability from `rng`.
    /// A task with a [`Task::reactive`] demonstrator gives its plan here: what the teacher
    /// does open loop, without feeling the contact.
    fn script(&self, scene: &TaskScene, rng: &mut ChaCha8Rng) -> Result<Script, TaskError>;
    /// A demonstrator that senses while it acts (insertion's force-guided search), drawing
    /// its variability from `rng` as [`Task::script`] would; `None` (the default): the
    /// script is played.
    fn reactive(
        &self,
        scene: &TaskScene,
        rng: &mut ChaCha8Rng,
    ) -> Result<Option<Box<dyn Demonstrator>>, TaskError> {
        let _ = (scene, rng);
        Ok(None)
    }
    /// The prop state recorded with every sample (object pose, drawer travel, door angle).
    fn prop_state(&self, scene: &TaskScene) -> Vec<f64>;
    /// Task progress in the task's unit (lift height m, drawer travel m, door angle rad).
    fn progress(&self, scene: &TaskScene) -> f64;
    /// The progress at which the task is achieved (with its other conditions, such as the
    /// cube held between the fingers): the scale of [`Task::progress`].
    fn progress_goal(&self) -> f64;
    /// Whether the task is achieved in the scene's current state.
    fn success(&self, scene: &TaskScene) -> bool;
    /// Whether the hand holds the prop now (the object lifted between the fingers, the
    /// handle in the closed gripper): the basis of the failure taxonomy
    /// ([`crate::EpisodeMonitor`]).
    fn engaged(&self, scene: &TaskScene) -> bool;
    /// The failure of an episode whose hand never engaged the prop.
    fn miss(&self) -> FailureKind {
        FailureKind::HandleMiss
    }
    /// The wrist force (N) past which an episode stops, failed (insertion: the force at
    /// which a Panda's collision reflex would stop it, and a jig part would be damaged);
    /// `None` (the default): no limit.
    fn force_limit(&self) -> Option<f64> {
        None
    }
    /// What a model trained on this task takes as its other modality m by default: the
    /// joint torques (the paper's three tasks); insertion: the wrist wrench, the force the
    /// paper's chair assembly learned from.
    fn modality(&self) -> crate::Modality {
        crate::Modality::Torques
    }
    /// The task's own failure classes for a failed episode that hit no joint limit (the
    /// insertion's jammed / missed hole / dropped peg); `None` (the default): the generic
    /// classes of [`EpisodeMonitor::classify`].
    fn classify(&self, monitor: &EpisodeMonitor) -> Option<FailureKind> {
        let _ = monitor;
        None
    }
}

/// Distance from the TCP within which the hand counts as holding a handle or object (m).
pub const ENGAGE_DISTANCE: f64 = 0.03;

/// Whether the gripper is commanded closed and the TCP is within [`ENGAGE_DISTANCE`] of
/// `point` (a handle).
pub fn holds(scene: &TaskScene, point: &nalgebra::Point3<f64>) -> bool {
    let closed = scene.panda.commanded()[7] < panda::MAX_WIDTH / 2.0;
    let tcp = scene.panda.tcp_pose().translation.vector;
    closed && (tcp - point.coords).norm() < ENGAGE_DISTANCE
}

/// Every task — the paper's three in its order, then insertion — as statics (for holders that outlive any scope, such
/// as a Python environment).
pub static TASKS: [&'static dyn Task; 4] = [
    &crate::picking::Picking,
    &crate::drawer::Drawer,
    &crate::door::Door,
    &crate::insertion::Insertion,
];

/// The version of the task scenes and cameras: what a reproduction's directory records, so
/// that one begun with other scenes is refused rather than mixed. 1: until picking had its
/// own camera (it used the trait's default front camera, 1.2 m from the cube); 2: since.
pub const SCENES_VERSION: u32 = 2;

/// The task camera in words, independent of the image size: its eye, target and up vector
/// (m, base frame) and vertical field of view. Datasets record it and checkpoints carry it,
/// so a model is never driven from a camera other than the one its images came from.
///
/// ```
/// let picking = dpl_tasks::task("picking").unwrap();
/// let text = dpl_tasks::camera_description(picking.as_ref());
/// assert_eq!(text, "eye (0.85, 0, 0.62), target (0.45, 0, 0.08), up (0, 0, 1), fov 40°");
/// ```
pub fn camera_description(task: &dyn Task) -> String {
    let c = task.camera(64);
    let v = |p: [f64; 3]| format!("({}, {}, {})", p[0], p[1], p[2]);
    format!(
        "eye {}, target {}, up {}, fov {}°",
        v(c.eye),
        v(c.target),
        v(c.up),
        c.fov_y_deg
    )
}

/// Every task: the paper's three in its order, then insertion.
pub fn tasks() -> Vec<Box<dyn Task>> {
    vec![
        Box::new(crate::picking::Picking),
        Box::new(crate::drawer::Drawer),
        Box::new(crate::door::Door),
        Box::new(crate::insertion::Insertion),
    ]
}

/// The task named `name`.
pub fn task(name: &str) -> Result<Box<dyn Task>, TaskError> {
    tasks()
        .into_iter()
        .find(|t| t.name() == name)
        .ok_or_else(|| unknown_task(name))
}

/// The static task named `name` (one of [`TASKS`]).
pub fn static_task(name: &str) -> Result<&'static dyn Task, TaskError> {
    TASKS
        .iter()
        .copied()
        .find(|t| t.name() == name)
        .ok_or_else(|| unknown_task(name))
}

fn unknown_task(name: &str) -> TaskError {
    TaskError::UnknownTask {
        name: name.to_string(),
        known: TASKS
            .iter()
            .map(|t| t.name())
            .collect::<Vec<_>>()
            .join(", "),
    }
}
