//! Generating a task's dataset of scripted demonstrations (what `dpl demos` and
//! `dpl reproduce` write), and checking the demonstrator itself on random placements
//! (`dpl demos check`).

use crate::Error;
use crate::run::files::refuse_existing;
use dpl_sim::render::{Renderer, save_gif};
use dpl_tasks::dataset::{
    Demo, Manifest, SplitArrays, demo_splits, rate_factor, read_dataset, split_name, write_dataset,
};
use dpl_tasks::lerobot;
use dpl_tasks::{DemoOptions, Task, demos, run_demo};
use serde::Serialize;
use std::path::Path;

/// A task's demonstrations with the manifest and prop names a dataset stores them under.
#[derive(Debug, Clone)]
pub struct DemoSet {
    /// The dataset's top-level manifest.
    pub manifest: Manifest,
    /// The demonstrations, recorded at the sensor rate.
    pub demos: Vec<Demo>,
    /// Names of the prop-state values.
    pub prop_names: Vec<String>,
}

impl DemoSet {
    /// Records `num` demonstrations of `task` from `seed` with `image_size` images.
    pub fn record(
        task: &dyn Task,
        num: usize,
        seed: u64,
        image_size: u32,
        renderer: &mut Renderer,
        progress: impl FnMut(usize),
    ) -> Result<Self, Error> {
        if num == 0 {
            return Err(Error::Run(
                "the number of demonstrations must be > 0".into(),
            ));
        }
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
                .filter(|s| demos.iter().any(|d| split_name(d.placement.split) == *s))
                .map(String::from)
                .collect(),
            camera: Some(dpl_tasks::camera_description(task)),
            renderer: Some(renderer.adapter().to_string()),
        };
        let prop_names = task
            .prop_state_names()
            .iter()
            .map(|s| s.to_string())
            .collect();
        Ok(Self {
            manifest,
            demos,
            prop_names,
        })
    }

    /// Writes the set as a dataset at `dir` in `format`, atomically (an existing `dir` is an
    /// error unless `force`).
    pub fn write(&self, dir: &Path, format: Format, force: bool) -> Result<(), Error> {
        match format {
            Format::Npy => {
                write_dataset(dir, &self.manifest, &self.demos, &self.prop_names, force)?
            }
            Format::LeRobot => lerobot::write(dir, &self.manifest, &self.splits()?, force)?,
        }
        Ok(())
    }

    /// The splits as the arrays a dataset directory stores (train, then validation).
    pub fn splits(&self) -> Result<Vec<SplitArrays>, Error> {
        let factor = rate_factor(&self.manifest);
        Ok(demo_splits(&self.demos, factor, &self.prop_names)?)
    }
}

/// The layouts a dataset is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Format {
    /// eipl-style `.npy` arrays per split ([`dpl_tasks::dataset`]).
    #[default]
    Npy,
    /// LeRobotDataset v3.0 ([`dpl_tasks::lerobot`]).
    LeRobot,
}

/// Generates `num` demonstrations of `task` from `seed` with `image_size` images and writes
/// them to `dir` as an npy dataset (refused when `dir` exists, unless `force`). Returns the
/// demonstrations.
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
    if num > 0 {
        refuse_existing(dir, force)?;
    }
    let set = DemoSet::record(task, num, seed, image_size, renderer, progress)?;
    set.write(dir, Format::Npy, force)?;
    Ok(set.demos)
}

/// Converts the npy dataset at `dataset` into a LeRobot dataset at `out` (refused when `out`
/// exists, unless `force`).
pub fn export_lerobot(dataset: &Path, out: &Path, force: bool) -> Result<(), Error> {
    refuse_existing(out, force)?;
    let (manifest, splits) = read_dataset(dataset)?;
    Ok(lerobot::write(out, &manifest, &splits, force)?)
}

/// Writes an animated GIF of every demonstration's task-camera frames (`size`×`size`, at
/// the model rate) to `dir/demo_NN.gif`.
pub fn write_demo_gifs(dir: &Path, demos: &[Demo], size: u32) -> Result<(), Error> {
    crate::run::files::create_dir(dir)?;
    let frame = (size * size * 3) as usize;
    for (i, d) in demos.iter().enumerate() {
        let low = d.recording.downsample(d.recording.image_stride.max(1));
        let frames: Vec<image::RgbImage> = low
            .images
            .chunks_exact(frame)
            .filter_map(|f| image::RgbImage::from_raw(size, size, f.to_vec()))
            .collect();
        save_gif(&frames, 100, dir.join(format!("demo_{i:02}.gif")))?;
    }
    Ok(())
}

/// One trial of the demonstrator check.
#[derive(Debug, Clone, Serialize)]
pub struct CheckTrial {
    /// Trial index.
    pub index: usize,
    /// Prop offset (m).
    pub dx: f64,
    /// Prop offset (m).
    pub dy: f64,
    /// Whether the demonstration succeeded.
    pub success: bool,
    /// The task's progress at the end, in the task's unit.
    pub progress: f64,
    /// Why it failed.
    pub failure: Option<String>,
}

/// The scripted demonstrator's success on a task's random evaluation placements.
#[derive(Debug, Clone, Serialize)]
pub struct CheckReport {
    /// Task.
    pub task: String,
    /// Placements tried.
    pub trials: usize,
    /// Demonstrations that succeeded.
    pub successes: usize,
    /// successes / trials.
    pub success_rate: f64,
    /// Every trial.
    pub per_trial: Vec<CheckTrial>,
}

/// Runs the scripted demonstrator at `trials` evaluation placements of `seed` (the same
/// demonstrator seeds as a dataset of that seed); `progress` is called after each.
pub fn check_demonstrator(
    task: &dyn Task,
    trials: usize,
    seed: u64,
    mut progress: impl FnMut(usize),
) -> Result<CheckReport, Error> {
    if trials == 0 {
        return Err(Error::Run("--trials must be > 0".into()));
    }
    let placements = task.placements()?.evaluation(trials, seed, 1.0);
    let mut per_trial = Vec::with_capacity(trials);
    for (index, p) in placements.iter().enumerate() {
        let demo_seed = demos::demo_seed(seed, index, 0);
        let (o, _, _) = run_demo(task, p, demo_seed, DemoOptions::default())?;
        per_trial.push(CheckTrial {
            index,
            dx: p.dx,
            dy: p.dy,
            success: o.success,
            progress: o.progress,
            failure: o.failure.map(|f| f.to_string()),
        });
        progress(index + 1);
    }
    let successes = per_trial.iter().filter(|t| t.success).count();
    Ok(CheckReport {
        task: task.name().to_string(),
        trials,
        successes,
        success_rate: successes as f64 / trials as f64,
        per_trial,
    })
}
