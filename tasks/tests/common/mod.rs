//! Helpers shared by the dataset tests.

// Each test crate that includes this module uses part of it.
#![allow(dead_code)]

use dpl_sim::render::{Renderer, RendererConfig};
use dpl_tasks::dataset::{self, Manifest, split_name, write_dataset};
use dpl_tasks::{demos, task};
use std::path::Path;

/// Writes `num` demonstrations of `task_name` from `seed` at `size` px as an npy dataset.
pub fn write_demos(dir: &Path, task_name: &str, seed: u64, num: usize, size: u32) {
    let t = task(task_name).expect("a task");
    let mut renderer = Renderer::new(RendererConfig::default()).expect("a renderer");
    let demos = demos::generate(t.as_ref(), num, seed, &mut renderer, size, |_| {})
        .expect("demonstrations");
    let mut splits: Vec<String> = demos
        .iter()
        .map(|d| split_name(d.placement.split).to_string())
        .collect();
    splits.sort();
    splits.dedup();
    let manifest = Manifest {
        task: task_name.into(),
        seed,
        sensor_hz: 50.0,
        model_hz: 10.0,
        attention_points: t.attention_points(),
        generator: dataset::GENERATOR.into(),
        splits,
        camera: Some(dpl_tasks::camera_description(t.as_ref())),
        renderer: Some(renderer.adapter().to_string()),
    };
    let names: Vec<String> = t.prop_state_names().iter().map(|s| s.to_string()).collect();
    write_dataset(dir, &manifest, &demos, &names, false).expect("the dataset written");
}

/// Copies the directory tree `from` to `to` (a fresh copy to damage).
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("create the copy");
    for e in std::fs::read_dir(from).expect("list the directory") {
        let e = e.expect("read the directory");
        let target = to.join(e.file_name());
        if e.file_type().expect("file type").is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).expect("copy a file");
        }
    }
}
