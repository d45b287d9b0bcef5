//! Training, checkpoints and the rollout policy on synthetic sequences.
#![allow(clippy::unwrap_used)]

use dpl_model::burn::module::{Module, ModuleVisitor, Param};
use dpl_model::burn::prelude::*;
use dpl_model::checkpoint::CheckpointError;
use dpl_model::data::NoiseConfig;
use dpl_model::synthetic::{moving_blob_sequences, moving_blob_sequences_with};
use dpl_model::{
    Checkpoint, Decode, DplConfig, DplModel, Policy, RawObservation, TaskMetadata, TrainConfig,
    Trainer, Variant,
};

/// Small images keep the tests fast; the model is otherwise the Table-I one.
const SIZE: usize = 16;

fn device() -> Device {
    Device::default().autodiff()
}

fn task() -> TaskMetadata {
    TaskMetadata {
        name: "synthetic".into(),
        control_hz: 10.0,
        dataset: "moving blob".into(),
        modality: "torques".into(),
        camera: None,
    }
}

fn trainer(variant: Variant, seed: u64, epochs: usize) -> (Trainer, dpl_model::Sequences) {
    let data = moving_blob_sequences(4, 8, SIZE);
    let config = TrainConfig::new()
        .with_epochs(epochs)
        .with_batch_size(2)
        .with_seed(seed);
    let t = Trainer::new(
        DplConfig::new(variant, 2).with_image_size(SIZE),
        config,
        data.bounds().unwrap(),
        &device(),
    )
    .unwrap();
    (t, data)
}

struct Bits(Vec<u32>);
impl ModuleVisitor for Bits {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let v: Vec<f32> = param.val().into_data().try_to_vec::<f32>().unwrap();
        self.0.extend(v.iter().map(|x| x.to_bits()));
    }
}

fn bits(model: &DplModel) -> Vec<u32> {
    let mut b = Bits(Vec::new());
    model.visit(&mut b);
    b.0
}

/// Each variant fits a tiny synthetic dataset: the training loss falls at least tenfold
/// within 150 Adam steps (noise off, so the loss is that of the data).
#[test]
fn every_variant_overfits_a_tiny_dataset() {
    let data = moving_blob_sequences(2, 8, SIZE);
    for variant in Variant::ALL {
        let config = TrainConfig::new()
            .with_epochs(150)
            .with_batch_size(2)
            .with_learning_rate(3e-3)
            .with_noise(
                NoiseConfig::new()
                    .with_joint_noise(0.0)
                    .with_image_noise(0.0)
                    .with_brightness(0.0),
            );
        let mut t = Trainer::new(
            DplConfig::new(variant, 2).with_image_size(SIZE),
            config,
            data.bounds().unwrap(),
            &device(),
        )
        .unwrap();
        let first = t.evaluate(&data).unwrap().total;
        let mut best = first;
        while !t.finished() {
            let log = t.run_epoch(&data, None).unwrap();
            best = best.min(log.train.total);
            if best * 10.0 <= first {
                break;
            }
        }
        let last = t.evaluate(&data).unwrap().total;
        assert!(
            last * 10.0 <= first,
            "{variant}: loss {first:.4} → {last:.4} after {} steps",
            t.steps()
        );
    }
}

#[test]
fn same_seed_gives_bit_identical_weights() {
    let (mut a, data) = trainer(Variant::SensoryUnion, 7, 2);
    let (mut b, _) = trainer(Variant::SensoryUnion, 7, 2);
    let (c, _) = trainer(Variant::SensoryUnion, 8, 2);
    assert_eq!(bits(a.model()), bits(b.model()), "initial weights");
    assert_ne!(
        bits(a.model()),
        bits(c.model()),
        "another seed, other weights"
    );
    for _ in 0..2 {
        let la = a.run_epoch(&data, Some(&data)).unwrap();
        let lb = b.run_epoch(&data, Some(&data)).unwrap();
        assert_eq!(la, lb);
    }
    assert_eq!(bits(a.model()), bits(b.model()), "after training");
}

/// The cosine schedule's first epoch runs at the peak rate, as the constant schedule does;
/// from the second on the rates and so the weights differ; a resumed cosine run equals an
/// uninterrupted one.
#[test]
fn the_learning_rate_schedule_is_applied_per_epoch_and_resumes() {
    let run = |schedule: dpl_model::LrSchedule, epochs: usize, stop: usize| {
        let data = moving_blob_sequences(4, 8, SIZE);
        let config = TrainConfig::new()
            .with_epochs(epochs)
            .with_batch_size(2)
            .with_seed(4)
            .with_lr_schedule(schedule);
        let mut t = Trainer::new(
            DplConfig::new(Variant::Single, 2).with_image_size(SIZE),
            config,
            data.bounds().unwrap(),
            &device(),
        )
        .unwrap();
        let mut after = Vec::new();
        for _ in 0..stop {
            t.run_epoch(&data, None).unwrap();
            after.push(bits(t.model()));
        }
        (t, data, after)
    };
    let (_, _, constant) = run(dpl_model::LrSchedule::Constant, 3, 3);
    let (straight, data, cosine) = run(dpl_model::LrSchedule::Cosine, 3, 3);
    assert_eq!(constant[0], cosine[0], "epoch 1: both at the peak rate");
    assert_ne!(
        constant[1], cosine[1],
        "epoch 2: cosine below the peak rate"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("last.ckpt");
    let (first, _, _) = run(dpl_model::LrSchedule::Cosine, 3, 2);
    Checkpoint::from_trainer(&first, &task(), true)
        .unwrap()
        .save(&path)
        .unwrap();
    let mut resumed = Checkpoint::load(&path)
        .unwrap()
        .into_trainer(&device())
        .unwrap();
    assert_eq!(
        resumed.config().lr_schedule,
        dpl_model::LrSchedule::Cosine,
        "the schedule is part of the checkpoint"
    );
    resumed.run_epoch(&data, None).unwrap();
    assert_eq!(bits(resumed.model()), bits(straight.model()));
}

#[test]
fn resumed_training_equals_uninterrupted_training() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("last.ckpt");
    let (mut straight, data) = trainer(Variant::Separate, 3, 3);
    for _ in 0..3 {
        straight.run_epoch(&data, Some(&data)).unwrap();
    }
    let (mut first, _) = trainer(Variant::Separate, 3, 3);
    for _ in 0..2 {
        first.run_epoch(&data, Some(&data)).unwrap();
    }
    Checkpoint::from_trainer(&first, &task(), true)
        .unwrap()
        .save(&path)
        .unwrap();
    drop(first);
    let ckpt = Checkpoint::load(&path).unwrap();
    assert_eq!(ckpt.meta.epoch, 2);
    assert_eq!(ckpt.meta.task, task());
    let mut resumed = ckpt.into_trainer(&device()).unwrap();
    assert_eq!(resumed.epoch(), 2);
    resumed.run_epoch(&data, Some(&data)).unwrap();
    assert!(resumed.finished());
    assert_eq!(resumed.history(), straight.history());
    assert_eq!(bits(resumed.model()), bits(straight.model()));
}

#[test]
fn checkpoints_round_trip_and_refuse_the_wrong_model() {
    let dir = tempfile::tempdir().unwrap();
    let (mut t, data) = trainer(Variant::Single, 1, 1);
    t.run_epoch(&data, None).unwrap();
    let path = dir.path().join("model.ckpt");
    let ckpt = Checkpoint::from_trainer(&t, &task(), false).unwrap();
    ckpt.save(&path).unwrap();
    let loaded = Checkpoint::load(&path).unwrap();
    assert!(
        loaded.to_bytes() == ckpt.to_bytes(),
        "save → load → save changes the bytes"
    );
    assert_eq!(
        bits(&loaded.model(&Device::default()).unwrap()),
        bits(t.model())
    );
    assert!(loaded.expect(Variant::Single, 2).is_ok());
    let wrong = loaded.expect(Variant::SensoryUnion, 2).unwrap_err();
    assert!(wrong.to_string().contains("(i)"), "{wrong}");
    let wrong = loaded.expect(Variant::Single, 4).unwrap_err();
    assert!(wrong.to_string().contains("K"), "{wrong}");
    assert!(matches!(
        loaded.clone().into_trainer(&device()),
        Err(CheckpointError::NoOptimizer)
    ));
    // Weights under another K do not load.
    let mut other = loaded.clone();
    other.meta.model.points = 3;
    let err = other.model(&Device::default()).unwrap_err();
    assert!(matches!(err, CheckpointError::Weights(_)), "{err}");
}

#[test]
fn corrupt_checkpoints_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (t, _) = trainer(Variant::Single, 1, 1);
    let bytes = Checkpoint::from_trainer(&t, &task(), true)
        .unwrap()
        .to_bytes();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "garbage",
            b"hello world, not a checkpoint".to_vec(),
            "header",
        ),
        ("empty", Vec::new(), "header"),
        ("truncated", bytes[..bytes.len() / 2].to_vec(), "truncated"),
        ("trailing", [bytes.clone(), vec![0; 3]].concat(), "trailing"),
        (
            "version",
            {
                let mut b = bytes.clone();
                b[8] = 9;
                b
            },
            "format 9",
        ),
        (
            "metadata",
            {
                let mut b = bytes.clone();
                b[24] = b'#';
                b
            },
            "metadata",
        ),
    ];
    for (name, content, needle) in cases {
        let path = dir.path().join(format!("{name}.ckpt"));
        std::fs::write(&path, content).unwrap();
        let err = Checkpoint::load(&path).unwrap_err().to_string();
        assert!(err.contains(needle), "{name}: {err}");
        assert!(err.contains(&path.display().to_string()), "{name}: {err}");
    }
    let err = Checkpoint::load(&dir.path().join("missing.ckpt")).unwrap_err();
    assert!(matches!(err, CheckpointError::Io { .. }));
}

#[test]
fn bad_settings_are_refused() {
    let data = moving_blob_sequences(2, 4, SIZE);
    let norm = data.bounds().unwrap();
    let err = Trainer::new(
        DplConfig::new(Variant::Single, 0).with_image_size(SIZE),
        TrainConfig::new(),
        norm.clone(),
        &device(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("points"), "{err}");
    let err = Trainer::new(
        DplConfig::new(Variant::Single, 2).with_image_size(SIZE),
        TrainConfig::new().with_batch_size(0),
        norm.clone(),
        &device(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("batch_size"), "{err}");
    // Data of another image size than the model's.
    let mut t = Trainer::new(
        DplConfig::new(Variant::Single, 2).with_image_size(24),
        TrainConfig::new(),
        norm,
        &device(),
    )
    .unwrap();
    let err = t.run_epoch(&data, None).unwrap_err();
    assert!(err.to_string().contains("image size"), "{err}");
}

#[test]
fn policy_steps_carry_state_and_reset() {
    let (t, data) = trainer(Variant::SensoryUnion, 5, 1);
    let ckpt = Checkpoint::from_trainer(&t, &task(), false).unwrap();
    let mut policy = Policy::from_checkpoint(&ckpt, &Device::default()).unwrap();
    assert_eq!(
        policy.cell_names(),
        ["points", "commands", "joints", "torques", "union"]
    );
    let image = vec![100u8; SIZE * SIZE * 3];
    let j = vec![0.1f32; 8];
    let obs = RawObservation {
        image: &image,
        commands: &j,
        joints: &j,
        torques: &j,
    };
    let a = policy.step(&obs).unwrap();
    assert_eq!(a.commands.len(), 8);
    assert_eq!(a.image.len(), SIZE * SIZE * 3);
    assert_eq!(a.points_encoded.len(), 2);
    assert_eq!(a.hidden.len(), 5);
    assert_eq!(a.hidden[4].len(), 20);
    let b = policy.step(&obs).unwrap();
    assert_ne!(a.hidden, b.hidden, "the state carries over");
    policy.reset();
    let c = policy.step(&obs).unwrap();
    assert_eq!(a, c, "reset restores the initial state");
    policy.set_mixing(0.5).unwrap();
    let mixed = policy.step(&obs).unwrap();
    assert_ne!(mixed.hidden, b.hidden, "mixing changes the inputs");
    assert!(policy.set_mixing(1.5).is_err());
    let short = vec![0.0f32; 7];
    let err = policy
        .step(&RawObservation {
            joints: &short,
            ..obs
        })
        .unwrap_err();
    assert!(err.to_string().contains("joints"), "{err}");
    drop(data);
}

/// The other modality m has its own width (here 6, a wrist wrench's): the model trains on
/// it, the checkpoint records the width and the modality's name, the policy takes m of
/// that width and refuses the joints' width, and data of the wrong width is refused.
#[test]
fn the_other_modality_has_its_own_width() {
    let data = moving_blob_sequences_with(4, 8, SIZE, 6);
    let norm = data.bounds().unwrap();
    assert_eq!(norm.torques.len(), 6);
    let config = DplConfig::new(Variant::SensoryUnion, 2)
        .with_image_size(SIZE)
        .with_other_dim(6);
    let train = TrainConfig::new().with_epochs(1).with_batch_size(2);
    let mut t = Trainer::new(config.clone(), train.clone(), norm.clone(), &device()).unwrap();
    let log = t.run_epoch(&data, None).unwrap();
    assert!(log.train.torques.is_finite() && log.train.torques > 0.0);
    let eight = moving_blob_sequences(4, 8, SIZE);
    let err = t.run_epoch(&eight, None).unwrap_err();
    assert!(err.to_string().contains("other-modality"), "{err}");
    let err = Trainer::new(config, train, eight.bounds().unwrap(), &device()).unwrap_err();
    assert!(err.to_string().contains("torques"), "{err}");

    let task = TaskMetadata {
        modality: "wrench".into(),
        ..task()
    };
    let bytes = Checkpoint::from_trainer(&t, &task, false)
        .unwrap()
        .to_bytes();
    let ckpt = Checkpoint::from_bytes(&bytes, std::path::Path::new("m.ckpt")).unwrap();
    assert_eq!(ckpt.meta.model.other_dim, 6);
    assert_eq!(ckpt.meta.task.modality, "wrench");
    let mut policy = Policy::from_checkpoint(&ckpt, &Device::default()).unwrap();
    assert_eq!(policy.other_dim(), 6);
    assert_eq!(policy.modality(), "wrench");
    let image = vec![100u8; SIZE * SIZE * 3];
    let (j, m) = (vec![0.1f32; 8], vec![0.2f32; 6]);
    let out = policy
        .step(&RawObservation {
            image: &image,
            commands: &j,
            joints: &j,
            torques: &m,
        })
        .unwrap();
    assert_eq!((out.commands.len(), out.torques.len()), (8, 6));
    let err = policy
        .step(&RawObservation {
            image: &image,
            commands: &j,
            joints: &j,
            torques: &j,
        })
        .unwrap_err();
    assert!(err.to_string().contains("torques"), "{err}");
}

/// Replicas of a model step as one batch, and each row is what that policy answers alone,
/// bit for bit: for every variant, with the rows' observations all different, a row with
/// input mixing, a policy of another model in the same call (its own batch), and a row
/// whose observation is refused (only it fails; its state stays as it was). Skipping the
/// decoder changes nothing but the image.
#[test]
fn a_batched_step_is_each_policy_stepped_alone() {
    for variant in [Variant::Single, Variant::Separate, Variant::SensoryUnion] {
        let ckpt = |seed| {
            let (t, _) = trainer(variant, seed, 1);
            Checkpoint::from_trainer(&t, &task(), false).unwrap()
        };
        let (a, b) = (ckpt(11), ckpt(12));
        let load = |c: &Checkpoint| Policy::from_checkpoint(c, &Device::default()).unwrap();
        let lead = load(&a);
        // Rows 0–3 replicas of model a, row 4 model b; row 2 mixes its inputs.
        let mut batched: Vec<Policy> = (0..4).map(|_| lead.replicate()).collect();
        batched.push(load(&b));
        let mut alone: Vec<Policy> = (0..4).map(|_| load(&a)).collect();
        alone.push(load(&b));
        for p in [&mut batched[2], &mut alone[2]] {
            p.set_mixing(0.5).unwrap();
        }
        let image = |k: usize, t: usize| -> Vec<u8> {
            (0..SIZE * SIZE * 3)
                .map(|i| ((i * (k + 3) + 17 * t) % 251) as u8)
                .collect()
        };
        let row = |k: usize, t: usize| vec![0.05 * k as f32 + 0.01 * t as f32; 8];
        for t in 0..4 {
            let images: Vec<Vec<u8>> = (0..5).map(|k| image(k, t)).collect();
            let rows: Vec<Vec<f32>> = (0..5).map(|k| row(k, t)).collect();
            // At step 1, row 3 observes 7 joints: refused.
            let short = vec![0.0f32; 7];
            let obs: Vec<RawObservation<'_>> = (0..5)
                .map(|k| RawObservation {
                    image: &images[k],
                    commands: &rows[k],
                    joints: if t == 1 && k == 3 { &short } else { &rows[k] },
                    torques: &rows[(k + 1) % 5],
                })
                .collect();
            let decode = if t == 2 { Decode::Image } else { Decode::Skip };
            let mut refs: Vec<&mut Policy> = batched.iter_mut().collect();
            let got = Policy::step_batch(&mut refs, &obs, decode);
            for (k, (got, p)) in got.into_iter().zip(&mut alone).enumerate() {
                let want = p.step_with(&obs[k], decode);
                match (got, want) {
                    (Ok(g), Ok(w)) => {
                        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        assert_eq!(
                            bits(&g.commands),
                            bits(&w.commands),
                            "{variant:?} t{t} row {k}"
                        );
                        assert_eq!(g, w, "{variant:?} t{t} row {k}");
                        assert_eq!(g.image.is_empty(), decode == Decode::Skip);
                    }
                    (Err(g), Err(w)) => {
                        assert_eq!((t, k), (1, 3));
                        assert_eq!(g, w);
                    }
                    (g, w) => panic!("{variant:?} t{t} row {k}: {g:?} vs {w:?}"),
                }
            }
        }
    }
    let (t, _) = trainer(Variant::Single, 1, 1);
    let mut p = Policy::from_checkpoint(
        &Checkpoint::from_trainer(&t, &task(), false).unwrap(),
        &Device::default(),
    )
    .unwrap();
    let err = Policy::step_batch(&mut [&mut p], &[], Decode::Skip);
    assert!(
        err[0]
            .as_ref()
            .unwrap_err()
            .to_string()
            .contains("1 policies was given 0")
    );
}
