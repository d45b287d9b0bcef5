//! Regression: adding a training setting (`train.lr_schedule`) made every checkpoint
//! written before it unreadable ("metadata: missing field `lr_schedule`"). A checkpoint
//! whose metadata lacks a training setting now loads with that setting at its default.
#![allow(clippy::unwrap_used)]

use dpl_model::burn::prelude::*;
use dpl_model::synthetic::moving_blob_sequences;
use dpl_model::{Checkpoint, DplConfig, LrSchedule, TaskMetadata, TrainConfig, Trainer, Variant};
use std::path::Path;

/// The checkpoint's bytes with its metadata section rewritten by `edit`.
fn with_metadata(bytes: &[u8], edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
    let header = 12;
    let len = u64::from_le_bytes(bytes[header..header + 8].try_into().unwrap()) as usize;
    let start = header + 8;
    let mut meta: serde_json::Value = serde_json::from_slice(&bytes[start..start + len]).unwrap();
    edit(&mut meta);
    let meta = serde_json::to_vec(&meta).unwrap();
    let mut out = bytes[..header].to_vec();
    out.extend_from_slice(&(meta.len() as u64).to_le_bytes());
    out.extend_from_slice(&meta);
    out.extend_from_slice(&bytes[start + len..]);
    out
}

#[test]
fn a_checkpoint_without_a_newer_training_setting_loads_with_its_default() {
    let data = moving_blob_sequences(2, 4, 16);
    let device = Device::default().autodiff();
    let mut trainer = Trainer::new(
        DplConfig::new(Variant::Single, 2).with_image_size(16),
        TrainConfig::new()
            .with_epochs(1)
            .with_batch_size(2)
            .with_learning_rate(2e-3),
        data.bounds().unwrap(),
        &device,
    )
    .unwrap();
    trainer.run_epoch(&data, None).unwrap();
    let task = TaskMetadata {
        name: "synthetic".into(),
        control_hz: 10.0,
        dataset: "moving blob".into(),
        modality: "torques".into(),
        camera: None,
    };
    let bytes = Checkpoint::from_trainer(&trainer, &task, true)
        .unwrap()
        .to_bytes();
    let old = with_metadata(&bytes, |meta| {
        let train = meta["train"].as_object_mut().unwrap();
        assert!(train.remove("lr_schedule").is_some());
        assert!(train.remove("validate_every").is_some());
    });
    let ckpt = Checkpoint::from_bytes(&old, Path::new("old.ckpt")).unwrap();
    assert_eq!(ckpt.meta.train.lr_schedule, LrSchedule::Constant);
    // Runs from before the validation cadence validated every epoch.
    assert_eq!(ckpt.meta.train.validate_every, 1);
    assert_eq!(
        ckpt.meta.train.learning_rate, 2e-3,
        "the stored settings are kept"
    );
    assert_eq!(ckpt.meta.epoch, 1);
    ckpt.into_trainer(&device).unwrap();

    // Checkpoints from before the other modality had its own width (and a name) held the
    // 8 joint torques: they load as such, and their model runs.
    let before_modality = with_metadata(&bytes, |meta| {
        assert!(
            meta["model"]
                .as_object_mut()
                .unwrap()
                .remove("other_dim")
                .is_some()
        );
        assert!(
            meta["task"]
                .as_object_mut()
                .unwrap()
                .remove("modality")
                .is_some()
        );
    });
    let ckpt = Checkpoint::from_bytes(&before_modality, Path::new("old.ckpt")).unwrap();
    assert_eq!(ckpt.meta.model.other_dim, 8);
    assert_eq!(ckpt.meta.task.modality, "torques");
    ckpt.model(&Device::default()).unwrap();

    // What is still required stays required: a checkpoint without its model section is
    // corrupt, not silently defaulted.
    let broken = with_metadata(&bytes, |meta| {
        meta.as_object_mut().unwrap().remove("model");
    });
    let err = Checkpoint::from_bytes(&broken, Path::new("broken.ckpt")).unwrap_err();
    assert!(err.to_string().contains("model"), "{err}");
}
