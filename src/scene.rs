//! The default scene of the CLI until tasks provide theirs: the Panda on a table, with a
//! task camera (what the model sees) and a bird's-eye camera (for videos).

use anyhow::Context;
use dpl_robots::panda::{self, Panda, PandaConfig};
use dpl_sim::render::Camera;
use dpl_sim::scene::TableBuilder;
use dpl_sim::{Material, Pattern, World, WorldBuilder};

/// Which camera to render.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraKind {
    /// The task camera the model sees (64×64 by default): in front of the robot, looking
    /// at the workspace.
    Task,
    /// A wider view from the front left, for videos.
    Birdseye,
}

impl CameraKind {
    /// The camera at `size` × `size` pixels.
    pub fn camera(self, size: u32) -> Camera {
        match self {
            Self::Task => Camera::new(
                [1.3, 0.0, 0.85],
                [0.32, 0.0, 0.25],
                [0.0, 0.0, 1.0],
                52.0,
                size,
                size,
            ),
            Self::Birdseye => Camera::new(
                [1.3, 1.0, 1.2],
                [0.3, 0.0, 0.2],
                [0.0, 0.0, 1.0],
                50.0,
                size,
                size,
            ),
        }
    }

    /// Default image size.
    pub fn default_size(self) -> u32 {
        match self {
            Self::Task => 64,
            Self::Birdseye => 256,
        }
    }
}

/// The table's material: light wood with a faint checker so depth and motion read.
pub const TABLE: Material = Material::solid(0.52, 0.38, 0.24).with_pattern(Pattern::Checker {
    cell: 0.1,
    contrast: 0.18,
});

/// A world with the table and the Panda at `q`, gripper open.
pub fn panda_on_table(q: &[f64; 7]) -> anyhow::Result<(World, Panda)> {
    let mut world = WorldBuilder::new().build()?;
    let table = TableBuilder::new().build(&mut world);
    world.visuals_mut().set_material(table.collider, TABLE);
    let model = panda::model().context("loading the embedded Panda")?;
    let robot = Panda::spawn(
        &mut world,
        &model,
        &PandaConfig::default(),
        q,
        panda::MAX_WIDTH,
    )?;
    Ok((world, robot))
}
