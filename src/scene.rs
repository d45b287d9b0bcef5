//! Scenes and cameras of the command line: a task scene at the centre of its placement
//! square, or the Panda alone on its table; the task camera and a bird's-eye view.

use crate::Error;
use dpl_robots::panda::Panda;
use dpl_sim::World;
use dpl_sim::render::Camera;
use dpl_tasks::{Placement, Split, Task, TaskScene};

/// Which camera to render.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraKind {
    /// The task camera the model sees (64×64 by default): in front of the robot, looking
    /// at the workspace.
    Task,
    /// A wider view from the front left, for videos.
    Birdseye,
}

/// The task camera of the scenes without a task.
fn default_task_camera(size: u32) -> Camera {
    Camera::square_z_up([1.3, 0.0, 0.85], [0.32, 0.0, 0.25], 52.0, size)
}

impl CameraKind {
    /// The camera at `size` × `size` pixels, for `task` (or the plain table scene).
    pub fn camera_for(self, task: Option<&dyn Task>, size: u32) -> Camera {
        match (self, task) {
            (Self::Task, Some(t)) => t.camera(size),
            (Self::Task, None) => default_task_camera(size),
            (Self::Birdseye, _) => {
                Camera::square_z_up([1.3, 1.0, 1.2], [0.3, 0.0, 0.2], 50.0, size)
            }
        }
    }

    /// The camera of the plain table scene.
    pub fn camera(self, size: u32) -> Camera {
        self.camera_for(None, size)
    }

    /// Default image size.
    pub fn default_size(self) -> u32 {
        match self {
            Self::Task => 64,
            Self::Birdseye => 256,
        }
    }
}

/// A world with the table and the Panda at `q`, gripper open.
pub fn panda_on_table(q: &[f64; 7]) -> Result<(World, Panda), Error> {
    let (mut world, mut panda) = TaskScene::base(0)?;
    panda.teleport(world.physics_mut(), q, dpl_robots::panda::MAX_WIDTH)?;
    Ok((world, panda))
}

/// A task's scene with its props at the centre of the placement square and the Panda at
/// `q`.
pub fn task_scene(task: &dyn Task, q: &[f64; 7]) -> Result<TaskScene, Error> {
    let centre = Placement {
        dx: 0.0,
        dy: 0.0,
        yaw: 0.0,
        split: Split::Train,
    };
    let mut scene = task.build(&centre, 0)?;
    scene
        .panda
        .teleport(scene.world.physics_mut(), q, dpl_robots::panda::MAX_WIDTH)?;
    Ok(scene)
}
