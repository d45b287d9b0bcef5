//! Determinism guard over the whole pipeline: scripted demonstrations → a short training
//! run → closed-loop rollouts, twice from the same seed, compared bit for bit (dataset
//! bytes, checkpoint bytes, metrics); and the same pipeline on one and on two threads.

#![allow(clippy::unwrap_used)]

use dpl_model::Variant;
use dpl_model::burn::prelude::Device;
use dpl_sim::render::{Renderer, RendererConfig};
use dpl_testbed::closed_loop::eval::{EvalOptions, evaluate};
use dpl_testbed::pipeline::training::{TrainOptions, train};
use dpl_testbed::run::config::ConfigSources;
use dpl_testbed::run::load_run;
use std::collections::BTreeMap;
use std::path::Path;

mod common;
use common::files;

const TASK: &str = "picking";

/// The pipeline once, in `root`, on a rayon pool of `threads`: the dataset's files, the
/// checkpoints' bytes and the trials' metrics as JSON (wall-clock fields excluded).
fn pipeline(root: &Path, threads: usize) -> (BTreeMap<String, Vec<u8>>, Vec<Vec<u8>>, String) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let data = root.join("data");
        let task = dpl_tasks::task(TASK).unwrap();
        let mut renderer = Renderer::new(RendererConfig::default()).unwrap();
        dpl_testbed::pipeline::datasets::generate_dataset(
            task.as_ref(),
            3,
            11,
            16,
            &mut renderer,
            &data,
            false,
            |_| {},
        )
        .unwrap();
        let run = root.join("run");
        train(
            &TrainOptions {
                data: data.clone(),
                out: run.clone(),
                sources: ConfigSources {
                    variant: Some(Variant::SensoryUnion),
                    epochs: Some(2),
                    set: vec!["train.batch_size=2".into()],
                    ..Default::default()
                },
                resume: false,
                save_every: 0,
            },
            &Device::default().autodiff(),
            |_| {},
        )
        .unwrap();
        let checkpoints = ["model.ckpt", "last.ckpt"]
            .map(|f| std::fs::read(run.join(f)).unwrap())
            .to_vec();
        let report = evaluate(
            &load_run(&run).unwrap(),
            TASK,
            &EvalOptions {
                trials: 2,
                seed: 3,
                threads: Some(threads),
                ..EvalOptions::default()
            },
        )
        .unwrap();
        let metrics = serde_json::to_string(&report.trials).unwrap();
        (files(&data), checkpoints, metrics)
    })
}

#[test]
fn the_pipeline_is_bit_identical_across_runs_and_thread_counts() {
    let tmp = tempfile::tempdir().unwrap();
    // The same directory every time: checkpoints record their dataset's path.
    let work = tmp.path().join("work");
    let run = |threads: usize| {
        let out = pipeline(&work, threads);
        std::fs::remove_dir_all(&work).unwrap();
        out
    };
    let a = run(2);
    let b = run(2);
    let one = run(1);
    assert!(a.0.len() > 5, "dataset files: {:?}", a.0.keys());
    for (name, other) in [("second run", &b), ("one thread", &one)] {
        assert_eq!(
            a.0.keys().collect::<Vec<_>>(),
            other.0.keys().collect::<Vec<_>>(),
            "{name}: dataset files"
        );
        for (file, bytes) in &a.0 {
            assert!(
                bytes == &other.0[file],
                "{name}: dataset file {file} differs"
            );
        }
        assert!(a.1[0] == other.1[0], "{name}: model.ckpt differs");
        assert!(a.1[1] == other.1[1], "{name}: last.ckpt differs");
        assert_eq!(a.2, other.2, "{name}: rollout metrics differ");
    }
}
