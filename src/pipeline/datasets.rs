//! Generating a task's dataset of scripted demonstrations (what `dpl demos` and
//! `dpl reproduce` write).

use crate::Error;
use dpl_sim::render::Renderer;
use dpl_tasks::Task;
use dpl_tasks::dataset::{Demo, Manifest, write_dataset};
use dpl_tasks::demos;
use std::path::Path;

/// Generates `num` demonstrations of `task` from `seed` with `image_size` images and writes
/// them to `dir` (refused when `dir` exists, unless `force`). Returns the demonstrations.
#[allow(clippy::too_many_arguments)]
pub fn generate_dataset(
    task: &dyn Task,
    num: usize,
    seed: u64,
    image_size: u32,
    renderer: &mut Renderer,
    dir: &Path,
    force: bool,
    progress: impl FnMut(usize),
) -> Result<Vec<Demo>, Error> {
    if num == 0 {
        return Err(Error::Run(
            "the number of demonstrations must be > 0".into(),
        ));
    }
    crate::refuse_existing(dir, force)?;
    let demos = demos::generate(task, num, seed, renderer, image_size, progress)?;
    let manifest = Manifest {
        task: task.name().to_string(),
        seed,
        sensor_hz: 50.0,
        model_hz: 10.0,
        attention_points: task.attention_points(),
        generator: dpl_tasks::dataset::GENERATOR.to_string(),
        splits: ["train", "validation"]
            .into_iter()
            .filter(|s| {
                demos
                    .iter()
                    .any(|d| dpl_tasks::dataset::split_name(d.placement.split) == *s)
            })
            .map(String::from)
            .collect(),
    };
    let names: Vec<String> = task
        .prop_state_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    write_dataset(dir, &manifest, &demos, &names, force)?;
    Ok(demos)
}
