//! The self-contained evaluation: the quick pipeline at reduced size, end to end — scripted
//! demonstrations, a short training run, closed-loop trials — with the paper's metrics, and
//! a trained model that tracks the demonstrated motion better than an untrained one.
//! Also: determinism and thread-count independence of rollouts, and clear errors.

#![allow(clippy::unwrap_used)]

use dpl_model::burn::prelude::Device;
use dpl_model::{Checkpoint, DplConfig, TaskMetadata, TrainConfig, Trainer, Variant};
use dpl_sim::render::{Renderer, RendererConfig};
use dpl_testbed::eval::{EvalOptions, EvalReport, evaluate};
use dpl_testbed::training::{ConfigSources, TrainOptions, load_run, load_split, train};
use std::path::Path;
mod common;
use common::fails;

const TASK: &str = "drawer";

fn dataset(dir: &Path) {
    let task = dpl_tasks::task(TASK).unwrap();
    let mut renderer = Renderer::new(RendererConfig::default()).unwrap();
    dpl_testbed::datasets::generate_dataset(
        task.as_ref(),
        6,
        0,
        16,
        &mut renderer,
        dir,
        false,
        |_| {},
    )
    .unwrap();
}

fn untrained(data: &Path, out: &Path) -> Checkpoint {
    let seqs = load_split(data, dpl_tasks::Split::Train).unwrap();
    let t = Trainer::new(
        DplConfig::new(Variant::SensoryUnion, 8).with_image_size(16),
        TrainConfig::new(),
        seqs.bounds().unwrap(),
        &Device::default().autodiff(),
    )
    .unwrap();
    let ckpt = Checkpoint::from_trainer(
        &t,
        &TaskMetadata {
            name: TASK.into(),
            control_hz: 10.0,
            dataset: data.display().to_string(),
        },
        false,
    )
    .unwrap();
    ckpt.save(&out.join("untrained.ckpt")).unwrap();
    ckpt
}

fn check_shape(r: &EvalReport, trials: usize) {
    assert_eq!(r.trials.len(), trials);
    assert!((0.0..=1.0).contains(&r.success_rate));
    for v in [
        r.jerk.mean,
        r.attention_rate.mean,
        r.demo_jerk.mean,
        r.replay.jerk.mean,
        r.tracking_error.mean,
    ] {
        assert!(v.is_finite() && v >= 0.0, "{r:?}");
    }
    for t in &r.trials {
        assert!(t.model_steps > 10, "{t:?}");
        assert!(t.jerk.is_finite() && t.attention_rate.is_finite() && t.progress.is_finite());
        assert!(t.success || t.failure.is_some());
    }
}

/// The control path itself can do every task: the scripted demonstrations' commands,
/// sampled at the model rate and replayed through the closed loop (interpolation, gripper
/// hysteresis, episode end), succeed — so a model that imitated them perfectly would too.
#[test]
fn scripted_commands_replayed_at_the_model_rate_do_every_task() {
    use dpl_testbed::rollout::{CommandReplay, RolloutOptions, rollout};
    for task in dpl_tasks::tasks() {
        let name = task.name();
        let placements = task.placements().unwrap().evaluation(3, 5, 1.0);
        for (i, p) in placements.iter().enumerate() {
            let seed = 40 + i as u64;
            let (outcome, rec, _) =
                dpl_tasks::run_demo(task.as_ref(), p, seed, Default::default()).unwrap();
            assert!(outcome.success, "{name}: the demonstrator itself failed");
            let mut replay = CommandReplay::new(rec.downsample(5).commands).unwrap();
            let trial = rollout(
                task.as_ref(),
                p,
                i,
                seed,
                &mut replay,
                None,
                RolloutOptions::default(),
            )
            .unwrap();
            assert!(
                trial.success,
                "{name} placement {i}: the replayed commands failed: {:?} (progress {:.3})",
                trial.failure, trial.progress
            );
            assert!(trial.jerk.is_finite() && trial.attention_rate.is_nan());
        }
    }
}

#[test]
fn quick_pipeline_end_to_end_beats_an_untrained_model() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    let summary = train(
        &TrainOptions {
            data: data.clone(),
            out: run.clone(),
            sources: ConfigSources {
                variant: Some(Variant::SensoryUnion),
                epochs: Some(60),
                set: vec![
                    "train.batch_size=2".into(),
                    "train.learning_rate=0.003".into(),
                ],
                ..Default::default()
            },
            resume: false,
            save_every: 0,
        },
        &Device::default().autodiff(),
        |_| {},
    )
    .unwrap();
    assert_eq!(summary.epochs, 60);
    let trained = load_run(&run).unwrap();
    let options = EvalOptions {
        trials: 2,
        seed: 5,
        pca_dir: Some(tmp.path().to_path_buf()),
        ..EvalOptions::default()
    };
    let ours = evaluate(&trained, TASK, &options).unwrap();
    check_shape(&ours, 2);
    assert_eq!(ours.pca.len(), 5, "(iii): four sensory cells and the union");
    assert!(tmp.path().join("pca_iii_union.png").exists());
    // References computed beforehand (shared by the models of `dpl reproduce`) give the
    // same report; references for other placements are not used.
    let shared = std::sync::Arc::new(
        dpl_testbed::eval::references(TASK, &options, trained.meta.task.control_hz).unwrap(),
    );
    let with_shared = evaluate(
        &trained,
        TASK,
        &EvalOptions {
            references: Some(std::sync::Arc::clone(&shared)),
            pca_dir: None,
            ..options.clone()
        },
    )
    .unwrap();
    let elsewhere = EvalOptions {
        seed: 6,
        pca_dir: None,
        ..options.clone()
    };
    let mismatched = evaluate(
        &trained,
        TASK,
        &EvalOptions {
            references: Some(shared),
            ..elsewhere.clone()
        },
    )
    .unwrap();
    let fresh = evaluate(&trained, TASK, &elsewhere).unwrap();
    for (a, b) in [(&ours, &with_shared), (&fresh, &mismatched)] {
        for (x, y) in [
            (a.demo_jerk.mean, b.demo_jerk.mean),
            (a.replay.jerk.mean, b.replay.jerk.mean),
            (a.replay.success_rate, b.replay.success_rate),
            (a.tracking_error.mean, b.tracking_error.mean),
            (a.jerk.mean, b.jerk.mean),
        ] {
            assert_eq!(x.to_bits(), y.to_bits());
        }
    }
    assert_ne!(
        fresh.demo_jerk.mean.to_bits(),
        ours.demo_jerk.mean.to_bits()
    );
    let baseline = evaluate(&untrained(&data, tmp.path()), TASK, &options).unwrap();
    check_shape(&baseline, 2);
    eprintln!(
        "tracking error trained {:.3} rad vs untrained {:.3} rad; drawer progress {:.3} vs {:.3}",
        ours.tracking_error.mean,
        baseline.tracking_error.mean,
        ours.trials.iter().map(|t| t.progress).sum::<f64>(),
        baseline.trials.iter().map(|t| t.progress).sum::<f64>()
    );
    assert!(
        ours.tracking_error.mean < 0.8 * baseline.tracking_error.mean,
        "trained {:.3} rad, untrained {:.3} rad",
        ours.tracking_error.mean,
        baseline.tracking_error.mean
    );

    // Deterministic, and independent of the number of threads.
    let one = evaluate(
        &trained,
        TASK,
        &EvalOptions {
            threads: Some(1),
            ..options.clone()
        },
    )
    .unwrap();
    let two = evaluate(
        &trained,
        TASK,
        &EvalOptions {
            threads: Some(2),
            ..options
        },
    )
    .unwrap();
    for ((a, b), c) in one.trials.iter().zip(&two.trials).zip(&ours.trials) {
        for (x, y) in [
            (a.jerk, b.jerk),
            (a.attention_rate, b.attention_rate),
            (a.progress, b.progress),
            (a.jerk, c.jerk),
        ] {
            assert_eq!(x.to_bits(), y.to_bits(), "trial {}", a.index);
        }
    }

    // Clear errors on bad input.
    let r = run.to_str().unwrap();
    fails(
        &["eval", "--run", r, "--task", "door", "--trials", "1"],
        &["trained on task `drawer`"],
    );
    fails(
        &["eval", "--run", r, "--task", "dishes", "--trials", "1"],
        &["dishes"],
    );
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    fails(
        &["eval", "--run", empty.to_str().unwrap(), "--task", TASK],
        &["holds no checkpoint"],
    );
}
