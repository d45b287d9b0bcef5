//! The self-contained evaluation: the quick pipeline at reduced size, end to end — scripted
//! demonstrations, a short training run, closed-loop trials — with the paper's metrics, and
//! a trained model that does the task better than an untrained one at the same placements
//! (it pulls the drawer farther, and tracks the demonstrated motion closer). Also: shared
//! references, thread-count independence of rollouts, and clear errors.

#![allow(clippy::unwrap_used)]

use dpl_model::burn::prelude::Device;
use dpl_model::{Checkpoint, DplConfig, TaskMetadata, TrainConfig, Trainer, Variant};
use dpl_sim::render::{Renderer, RendererConfig};
use dpl_testbed::closed_loop::eval::{Batching, EvalOptions, EvalReport, evaluate};
use dpl_testbed::pipeline::reproduce::Profile;
use dpl_testbed::pipeline::training::{TrainOptions, load_split, train};
use dpl_testbed::run::config::ConfigSources;
use dpl_testbed::run::load_run;
use std::path::Path;
mod common;
use common::fails;

const TASK: &str = "drawer";
/// Closed-loop trials per model.
const TRIALS: usize = 4;
/// How much farther (m) the trained model must pull the drawer, on average, than the
/// untrained one.
const MIN_EXTRA_TRAVEL: f64 = 0.01;

fn dataset(dir: &Path) {
    let task = dpl_tasks::task(TASK).unwrap();
    let mut renderer = Renderer::new(RendererConfig::default()).unwrap();
    dpl_testbed::pipeline::datasets::generate_dataset(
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
    let seqs = load_split(data, dpl_tasks::Split::Train, dpl_tasks::Modality::Torques).unwrap();
    let t = Trainer::new(
        DplConfig::new(Variant::SensoryUnion, 8)
            .with_image_size(16)
            .with_temperature(Profile::Quick.settings().temperature),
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
            modality: "torques".into(),
            camera: None,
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
    use dpl_testbed::closed_loop::controller::CommandReplay;
    use dpl_testbed::closed_loop::rollout::{RolloutOptions, rollout};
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

/// The drawer's mean travel (m) at the end of a report's trials.
fn mean_progress(r: &EvalReport) -> f64 {
    r.trials.iter().map(|t| t.progress).sum::<f64>() / r.trials.len() as f64
}

/// Trains model (iii) on `data` for 60 epochs into `run`, with the quick profile's training
/// settings (batch, learning rate and its schedule, attention temperature; seed 0).
///
/// Those settings keep the claim below from hanging on the last bits of the floats: with
/// eipl's temperature (1e-4) and a constant rate, the trained model out-pulled the
/// untrained one by 1 cm at 3 of 8 training seeds (a change of summation order moves a
/// 60-epoch run as a new seed does, and flipped it once); with the quick profile's, at 8
/// of 8, by 3–14 cm, with and without the fused LSTM gates (docs/evaluation.md).
fn train_quick(data: &Path, run: &Path) {
    let summary = train(
        &TrainOptions {
            data: data.to_path_buf(),
            out: run.to_path_buf(),
            sources: ConfigSources {
                variant: Some(Variant::SensoryUnion),
                epochs: Some(60),
                set: Profile::Quick.settings().overrides(0),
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
}

#[test]
fn quick_pipeline_end_to_end_beats_an_untrained_model() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    train_quick(&data, &run);
    let trained = load_run(&run).unwrap();
    let options = EvalOptions {
        trials: TRIALS,
        seed: 5,
        pca_dir: Some(tmp.path().to_path_buf()),
        ..EvalOptions::default()
    };
    let ours = evaluate(&trained, TASK, &options).unwrap();
    check_shape(&ours, TRIALS);
    assert_eq!(ours.pca.len(), 5, "(iii): four sensory cells and the union");
    assert!(tmp.path().join("pca_drawer_iii.png").exists());
    let baseline = evaluate(&untrained(&data, tmp.path()), TASK, &options).unwrap();
    check_shape(&baseline, TRIALS);
    let (p_ours, p_base) = (mean_progress(&ours), mean_progress(&baseline));
    let travels = |r: &EvalReport| {
        r.trials
            .iter()
            .map(|t| format!("{:.4}", t.progress))
            .collect::<Vec<_>>()
    };
    eprintln!(
        "per trial: trained {:?}, untrained {:?}",
        travels(&ours),
        travels(&baseline)
    );
    eprintln!(
        "drawer travel trained {p_ours:.4} m vs untrained {p_base:.4} m ({} vs {} successes); tracking error {:.3} vs {:.3} rad",
        ours.successes, baseline.successes, ours.tracking_error.mean, baseline.tracking_error.mean
    );
    // The closed loop itself: at the same placements the trained model pulls the drawer
    // farther out than the untrained one, and follows the demonstrated motion closer.
    assert!(
        p_ours > p_base + MIN_EXTRA_TRAVEL,
        "trained {p_ours:.4} m, untrained {p_base:.4} m"
    );
    assert!(ours.successes >= baseline.successes);
    assert!(
        ours.tracking_error.mean < 0.8 * baseline.tracking_error.mean,
        "trained {:.3} rad, untrained {:.3} rad",
        ours.tracking_error.mean,
        baseline.tracking_error.mean
    );
    a_trial_plan_lists_the_evaluations_trials(&options, &ours);
    shared_references_give_the_same_report(&trained, &options, &ours);
    the_thread_count_does_not_matter(&trained, &options, &ours);
    the_batching_does_not_matter(&trained, &options, &ours);
    a_model_stress_run_is_its_episodes_alone(&trained);
    bad_input_is_refused(&run, tmp.path());
}

/// The plan of an evaluation (what a controller stepped from elsewhere needs to run its
/// trials: the gymnasium environments' `reset(options={"trial": …})`) lists its trials'
/// indices, scene seeds and placements, with a jerk window inside the time limit.
fn a_trial_plan_lists_the_evaluations_trials(options: &EvalOptions, ours: &EvalReport) {
    let plan = dpl_testbed::closed_loop::eval::trial_plan(TASK, options).unwrap();
    assert_eq!(plan.len(), ours.trials.len());
    for (p, t) in plan.iter().zip(&ours.trials) {
        assert_eq!((p.index, p.seed), (t.index, t.seed));
        assert_eq!([p.placement.dx, p.placement.dy], t.offset);
        assert!((1.0..=12.0).contains(&p.jerk_window), "{p:?}");
    }
}

/// References computed beforehand (shared by the models of `dpl reproduce`) give the same
/// report; references for other placements are not used.
fn shared_references_give_the_same_report(
    trained: &Checkpoint,
    options: &EvalOptions,
    ours: &EvalReport,
) {
    let shared = std::sync::Arc::new(
        dpl_testbed::closed_loop::eval::references(TASK, options, trained.meta.task.control_hz)
            .unwrap(),
    );
    let with_shared = evaluate(
        trained,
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
        trained,
        TASK,
        &EvalOptions {
            references: Some(shared),
            ..elsewhere.clone()
        },
    )
    .unwrap();
    let fresh = evaluate(trained, TASK, &elsewhere).unwrap();
    for (a, b) in [(ours, &with_shared), (&fresh, &mismatched)] {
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
}

/// The same trials on one and on two threads, bit for bit: the same JSON. (The lockstep
/// batch steps its policies as one batched model step per thread, so this also splits the
/// model's batch differently: one batch of all trials, or two halves.)
fn the_thread_count_does_not_matter(
    trained: &Checkpoint,
    options: &EvalOptions,
    ours: &EvalReport,
) {
    let on = |threads| {
        let o = EvalOptions {
            threads: Some(threads),
            pca_dir: None,
            ..options.clone()
        };
        serde_json::to_string(&evaluate(trained, TASK, &o).unwrap().trials).unwrap()
    };
    let expected = serde_json::to_string(&ours.trials).unwrap();
    for threads in [1, 2] {
        assert!(on(threads) == expected, "{threads} threads");
    }
}

/// Every trial alone on a worker, or in lockstep batches of 3 (a batch of 3 and one of
/// 1), gives the trials of one lockstep batch of all: the same JSON, bit for bit.
fn the_batching_does_not_matter(trained: &Checkpoint, options: &EvalOptions, ours: &EvalReport) {
    let expected = serde_json::to_string(&ours.trials).unwrap();
    for batching in [Batching::Sequential, Batching::Of(3)] {
        let o = EvalOptions {
            batching,
            pca_dir: None,
            ..options.clone()
        };
        let report = evaluate(trained, TASK, &o).unwrap();
        let got = serde_json::to_string(&report.trials).unwrap();
        assert!(
            got == expected,
            "{batching:?}: {got}\nvs all in one batch: {expected}"
        );
    }
}

/// A model's stress episodes, stepped in lockstep batches, are each what the episode gives
/// alone: the same result JSON, bit for bit.
fn a_model_stress_run_is_its_episodes_alone(trained: &Checkpoint) {
    use dpl_testbed::closed_loop::stress::{
        EpisodeResult, StressOptions, StressPolicy, run_episode, stress,
    };
    let seen = std::sync::Mutex::new(Vec::new());
    let progress = |r: &EpisodeResult| seen.lock().unwrap().push(r.clone());
    let options = StressOptions {
        episodes: 3,
        seed: 2,
        ranges: dpl_tasks::StressRanges::default(),
        threads: Some(2),
        stop: None,
        progress: &progress,
    };
    let tasks = [dpl_tasks::task(TASK).unwrap()];
    let report = stress(&tasks, StressPolicy::Model(trained), &options).unwrap();
    assert_eq!(report.tasks[0].episodes, 3);
    let mut batched = seen.into_inner().unwrap();
    batched.sort_by_key(|r| r.index);
    assert_eq!(batched.len(), 3);
    let mut renderer = Renderer::new(RendererConfig::default()).unwrap();
    let mut policy = Some(dpl_model::Policy::from_checkpoint(trained, &Device::default()).unwrap());
    for r in &batched {
        let (alone, _) = run_episode(
            &*tasks[0],
            r.index,
            &r.spec,
            &mut policy,
            Some(&mut renderer),
            false,
        );
        let json = |e: &EpisodeResult| serde_json::to_string(e).unwrap();
        assert_eq!(json(&alone), json(r), "episode {}", r.index);
    }
}

fn bad_input_is_refused(run: &Path, tmp: &Path) {
    let r = run.to_str().unwrap();
    fails(
        &["eval", "--run", r, "--task", "door", "--trials", "1"],
        &["trained on task `drawer`"],
    );
    fails(
        &["eval", "--run", r, "--task", "dishes", "--trials", "1"],
        &["dishes"],
    );
    let empty = tmp.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    fails(
        &["eval", "--run", empty.to_str().unwrap(), "--task", TASK],
        &["holds no checkpoint"],
    );
}
