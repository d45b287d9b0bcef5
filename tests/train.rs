//! `dpl train`, `dpl select` and `dpl predict` on a small real dataset: run directory
//! contents, choosing a snapshot by closed-loop trials, resume, predictions, and clear
//! errors on bad input.

#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;
use common::{fails, ok};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Small images and few demonstrations keep this test to seconds.
fn dataset(dir: &Path) {
    ok(&[
        "demos",
        "--task",
        "picking",
        "--out",
        s(dir),
        "--num",
        "6",
        "--image-size",
        "16",
    ]);
}

fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
    base.iter().chain(extra).copied().collect()
}

#[test]
fn train_resume_predict_and_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    let fast = ["--set", "train.batch_size=3"];
    let mut args = vec![
        "train",
        "--data",
        s(&data),
        "--model",
        "i",
        "--out",
        s(&run),
        "--epochs",
        "2",
    ];
    args.extend(fast);
    let mut snapshots = args.clone();
    snapshots.extend(["--save-every", "1"]);
    let out = ok(&snapshots);
    assert!(out.contains("trained 2 epochs"), "{out}");
    // --save-every 1: one model checkpoint per epoch, each of its own epoch.
    for epoch in [1, 2] {
        let ckpt = dpl_model::Checkpoint::load(&run.join(format!("epoch_{epoch:04}.ckpt")))
            .unwrap_or_else(|e| panic!("epoch {epoch}: {e}"));
        assert_eq!(ckpt.meta.epoch, epoch);
    }
    for f in [
        "config.toml",
        "loss.csv",
        "loss.png",
        "model.ckpt",
        "last.ckpt",
    ] {
        assert!(run.join(f).exists(), "{f} missing");
    }
    check_config(&run);
    select_then_eval(&run);
    // Training again into the same directory needs --resume.
    fails(&args, &["already holds a run", "--resume"]);
    resume_one_epoch(&data, &run);
    validated_every_second_epoch(tmp.path(), &data);
    let pred = tmp.path().join("pred");
    predictions(&run, &data, &pred);
    bad_input(tmp.path(), &data, &pred);
}

fn check_config(run: &Path) {
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        config.contains("variant = \"i\"") && config.contains("batch_size = 3"),
        "{config}"
    );
    // K comes from the task (picking: 4) and the image size from the dataset.
    assert!(
        config.contains("points = 4") && config.contains("image_size = 16"),
        "{config}"
    );
}

/// `dpl select` tries each snapshot in closed loop and keeps the best as the run's model:
/// `dpl eval --run RUN` then loads it.
fn select_then_eval(run: &Path) {
    let one_trial = |command, task| [command, "--run", s(run), "--task", task, "--trials", "1"];
    let out = ok(&one_trial("select", "picking"));
    assert!(
        out.contains("epoch_0001.ckpt") && out.contains("epoch_0002.ckpt"),
        "{out}"
    );
    assert!(out.contains("chose epoch_000"), "{out}");
    let selection: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("selection.json")).unwrap())
            .unwrap();
    let chosen = &selection["candidates"][selection["chosen"].as_u64().unwrap() as usize];
    assert_eq!(
        std::fs::read(run.join("selected.ckpt")).unwrap(),
        std::fs::read(run.join(chosen["file"].as_str().unwrap())).unwrap()
    );
    let eval = ok(&one_trial("eval", "picking"));
    assert!(
        eval.lines()
            .next()
            .unwrap()
            .contains(&format!("selected.ckpt (epoch {})", chosen["epoch"])),
        "{eval}"
    );
    fails(
        &one_trial("select", "drawer"),
        &["trained on task `picking`, not `drawer`"],
    );
}

/// Resume to 3 epochs: one more row, nothing repeated, the earlier rows' epoch times
/// kept, and the selection forgotten.
fn resume_one_epoch(data: &Path, run: &Path) {
    let before = std::fs::read_to_string(run.join("loss.csv")).unwrap();
    ok(&[
        "train",
        "--data",
        s(data),
        "--out",
        s(run),
        "--epochs",
        "3",
        "--resume",
    ]);
    let csv = std::fs::read_to_string(run.join("loss.csv")).unwrap();
    // Column `i` of a loss.csv's rows.
    let column = |text: &str, i: usize| -> Vec<String> {
        text.lines()
            .skip(1)
            .map(|l| l.split(',').nth(i).unwrap().to_string())
            .collect()
    };
    assert_eq!(column(&csv, 0), ["1", "2", "3"], "{csv}");
    // Regression: a resume rewrote the earlier epochs' seconds as NaN.
    let (old, new) = (column(&before, 2), column(&csv, 2));
    assert_eq!(old.len(), 2, "{before}");
    assert_eq!(new[..2], old[..], "{csv}");
    assert!(
        new.iter()
            .all(|v| v.parse::<f64>().is_ok_and(f64::is_finite)),
        "{csv}"
    );
    assert!(
        !run.join("epoch_0003.ckpt").exists(),
        "snapshots only when asked"
    );
    // Training on forgot the selection of the older checkpoints.
    assert!(!run.join("selected.ckpt").exists() && !run.join("selection.json").exists());
    // Nothing to choose from: only model.ckpt is of epoch 3 or later.
    fails(
        &[
            "select",
            "--run",
            s(run),
            "--task",
            "picking",
            "--from-epoch",
            "3",
        ],
        &["1 checkpoint(s) to choose from", "--save-every"],
    );
}

/// `train.validate_every = 2` over 3 epochs: validation losses for epochs 2 and 3 (the
/// last) only, and `model.ckpt` the validated epoch of the lower one, never epoch 1.
fn validated_every_second_epoch(tmp: &Path, data: &Path) {
    let run = tmp.join("every2");
    let mut args = vec!["train", "--data", s(data), "--model", "i", "--out", s(&run)];
    args.extend(["--epochs", "3", "--set", "train.batch_size=3"]);
    ok(&with(&args, &["--set", "train.validate_every=2"]));
    let csv = std::fs::read_to_string(run.join("loss.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let column = header.iter().position(|h| *h == "val_total").unwrap();
    let validation: Vec<(usize, Option<f64>)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            (cells[0].parse().unwrap(), cells[column].parse().ok())
        })
        .collect();
    let validated: Vec<usize> = validation
        .iter()
        .filter_map(|(e, v)| v.map(|_| *e))
        .collect();
    assert_eq!(validated, [2, 3], "{csv}");
    let lowest = validation
        .iter()
        .filter_map(|(e, v)| v.map(|v| (v, *e)))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap()
        .1;
    let model = dpl_model::Checkpoint::load(&run.join("model.ckpt")).unwrap();
    assert_eq!(model.meta.epoch, lowest, "{csv}");
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("validate_every = 2"), "{config}");
    let zero = tmp.join("every0");
    let mut args = vec![
        "train",
        "--data",
        s(data),
        "--out",
        s(&zero),
        "--epochs",
        "1",
    ];
    args.extend(["--set", "train.validate_every=0"]);
    fails(&args, &["validate_every", "at least 1"]);
    assert!(!zero.join("last.ckpt").exists());
}

fn predictions(run: &Path, data: &Path, pred: &Path) {
    let predict = [
        "predict",
        "--run",
        s(run),
        "--data",
        s(data),
        "--out",
        s(pred),
        "--num",
        "1",
    ];
    let out = ok(&with(&predict, &["--split", "train"]));
    assert!(out.contains("MSE"), "{out}");
    for f in ["seq_00_strip.png", "seq_00.gif", "seq_00_joints.png"] {
        assert!(pred.join(f).exists(), "{f} missing");
    }
    // The predictions are not written over without --force.
    let again = predict;
    let strip = std::fs::read(pred.join("seq_00_strip.png")).unwrap();
    fails(&again, &["already holds files", "--force"]);
    assert_eq!(std::fs::read(pred.join("seq_00_strip.png")).unwrap(), strip);
    ok(&with(&again, &["--force"]));
}

fn bad_input(tmp: &Path, data: &Path, pred: &Path) {
    let other = tmp.join("other");
    let base = [
        "train",
        "--data",
        s(data),
        "--model",
        "ii",
        "--out",
        s(&other),
    ];
    fails(
        &with(&base, &["--set", "train.learnig_rate=1"]),
        &["unknown setting `train.learnig_rate`"],
    );
    fails(
        &with(&base, &["--set", "model.points=0"]),
        &["K must be at least 1"],
    );
    let bad_toml = tmp.join("bad.toml");
    std::fs::write(&bad_toml, "[train]\nepochz = 3\n").unwrap();
    fails(
        &with(&base, &["--config", s(&bad_toml)]),
        &["bad.toml", "unknown setting `train.epochz`"],
    );
    fails(
        &[
            "train",
            "--data",
            s(data),
            "--model",
            "iv",
            "--out",
            s(&other),
        ],
        &["invalid value 'iv'", "possible values: i, ii, iii"],
    );
    assert!(!other.join("model.ckpt").exists());
    // A dataset with a missing array.
    let broken = tmp.join("broken");
    dataset(&broken);
    std::fs::remove_file(broken.join("train/joints.npy")).unwrap();
    fails(
        &[
            "train",
            "--data",
            s(&broken),
            "--model",
            "i",
            "--out",
            s(&other),
        ],
        &["joints.npy"],
    );
    // A corrupt checkpoint and a run without one.
    let corrupt = tmp.join("corrupt");
    std::fs::create_dir_all(&corrupt).unwrap();
    std::fs::write(corrupt.join("model.ckpt"), b"not a checkpoint").unwrap();
    fails(
        &[
            "predict",
            "--run",
            s(&corrupt),
            "--data",
            s(data),
            "--out",
            s(pred),
        ],
        &["not a valid checkpoint"],
    );
    fails(
        &[
            "predict",
            "--run",
            s(tmp),
            "--data",
            s(data),
            "--out",
            s(pred),
        ],
        &["holds no checkpoint"],
    );
}

/// The force-guided insertion's model takes the wrist wrench as its other modality m by
/// default (recorded in config.toml and the checkpoint, the closed loop feeding it), or the
/// torques and the wrench side by side with `--modality`; a smoke training of each runs in
/// closed loop, its failures insertion's own classes.
#[test]
fn insertion_trains_and_runs_on_the_wrench() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let demos = ["demos", "--task", "insertion", "--out", s(&data)];
    ok(&with(&demos, &["--num", "4", "--image-size", "16"]));
    for (modality, width) in [(None, 6), (Some("torques+wrench"), 14)] {
        let run = tmp.path().join(format!("run{width}"));
        let mut args = vec!["train", "--data", s(&data), "--out", s(&run)];
        args.extend(["--epochs", "2", "--set", "train.batch_size=2"]);
        if let Some(m) = modality {
            args.extend(["--modality", m]);
        }
        ok(&args);
        let name = modality.unwrap_or("wrench");
        let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
        assert!(
            config.contains(&format!("modality = \"{name}\""))
                && config.contains(&format!("other_dim = {width}")),
            "{config}"
        );
        let ckpt = dpl_model::Checkpoint::load(&run.join("model.ckpt")).unwrap();
        assert_eq!(ckpt.meta.task.modality, name);
        // The dataset's camera travels into the checkpoint (and `eval` below accepts it).
        let task = dpl_tasks::task(&ckpt.meta.task.name).unwrap();
        assert_eq!(
            ckpt.meta.task.camera,
            Some(dpl_tasks::camera_description(task.as_ref()))
        );
        assert_eq!(ckpt.meta.model.other_dim, width);
        assert_eq!(ckpt.meta.normalization.torques.len(), width);
        let json = tmp.path().join(format!("eval{width}.json"));
        let eval = [
            "eval",
            "--run",
            s(&run),
            "--task",
            "insertion",
            "--trials",
            "2",
        ];
        ok(&with(&eval, &["--json", s(&json)]));
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let trials = report["trials"].as_array().unwrap();
        assert_eq!(trials.len(), 2);
        for t in trials {
            let failure = t["failure"].as_str().unwrap_or("none");
            // Ran to an end of its own (the other tasks' classes never name an insertion).
            assert!(
                !["error", "panic", "missed-grasp", "slip-drop", "handle-miss"].contains(&failure),
                "{t}"
            );
        }
    }
    let run = tmp.path().join("bad");
    let train = ["train", "--data", s(&data), "--out", s(&run)];
    fails(
        &with(&train, &["--modality", "force"]),
        &[
            "unknown modality `force`",
            "torques, wrench, torques+wrench",
        ],
    );
    fails(
        &with(&train, &["--set", "model.other_dim=8"]),
        &["model.other_dim = 8 does not fit data.modality = \"wrench\""],
    );
}
