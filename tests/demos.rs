//! `dpl demos` and `dpl demos check` as a user runs them.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

mod common;
use common::dpl;

#[test]
fn demos_writes_a_dataset_and_never_overwrites_one() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    let out_s = out.to_str().unwrap();
    let args = [
        "demos",
        "--task",
        "picking",
        "--out",
        out_s,
        "--num",
        "9",
        "--image-size",
        "32",
        "--gif",
    ];
    let o = dpl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "manifest.json",
        "train/images.npy",
        "train/joints.npy",
        "validation/torques.npy",
        "gifs/demo_00.gif",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let train = dpl_tasks::dataset::read_split(&out, dpl_tasks::Split::Train).unwrap();
    assert_eq!(train.manifest.sequences, 5);
    assert_eq!(train.manifest.image_size, 32);
    // The camera the images came from is recorded, for the checkpoints trained on them.
    let manifest = dpl_tasks::dataset::read_manifest(&out).unwrap();
    let task = dpl_tasks::task(&manifest.task).unwrap();
    assert_eq!(
        manifest.camera,
        Some(dpl_tasks::camera_description(task.as_ref()))
    );
    let before = std::fs::read(out.join("train/joints.npy")).unwrap();
    let again = dpl(&args);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        !again.status.success() && stderr.contains("exists already") && stderr.contains("--force"),
        "{stderr}"
    );
    assert_eq!(std::fs::read(out.join("train/joints.npy")).unwrap(), before);
}

#[test]
fn demos_check_reports_json() {
    let o = dpl(&[
        "demos", "check", "--task", "door", "--trials", "3", "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["task"], "door");
    assert_eq!(v["trials"], 3);
    assert_eq!(v["per_trial"].as_array().unwrap().len(), 3);
    // The demonstrator opens the door at every placement (36 of 36 at seed 1, the
    // default: `tasks/tests/demonstrator.rs`), so at these three too.
    assert_eq!(v["successes"], 3, "{v}");
    assert_eq!(v["success_rate"], 1.0);
    for t in v["per_trial"].as_array().unwrap() {
        assert_eq!(t["success"], true, "{t}");
        assert!(t["progress"].as_f64().unwrap() >= 0.5, "door angle {t}");
    }
}

#[test]
fn demos_reject_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    for (args, needle) in [
        (
            vec![
                "demos",
                "--task",
                "juggling",
                "--out",
                out.to_str().unwrap(),
            ],
            "unknown task `juggling`",
        ),
        (
            vec![
                "demos",
                "--task",
                "picking",
                "--out",
                out.to_str().unwrap(),
                "--num",
                "0",
            ],
            "--num must be > 0",
        ),
        (
            vec!["demos", "check", "--task", "nope"],
            "unknown task `nope`",
        ),
        (
            vec!["demos", "check", "--trials", "0"],
            "--trials must be > 0",
        ),
        (
            vec!["render", "--task", "nope", "--out", out.to_str().unwrap()],
            "picking, drawer, door",
        ),
    ] {
        let o = dpl(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && !stderr.contains("panicked"),
            "{args:?}: {stderr}"
        );
        assert!(
            stderr.contains(needle),
            "{args:?}: `{stderr}` should mention `{needle}`"
        );
    }
    assert!(!out.exists());
}
