//! `dpl reproduce` end to end at the smoke profile: the report and its files, the
//! checkpoint chosen by closed-loop trials being the one evaluated, resuming a
//! finished output directory without redoing any stage, refusing one begun with another
//! profile, trainings run side by side giving the same checkpoints as one after another,
//! the tasks of one invocation sharing the workers without changing each other's runs,
//! and a directory or a job in use refused.

#![allow(clippy::unwrap_used)]

use dpl_model::Variant;
use dpl_testbed::pipeline::reproduce::protocol::Family;
use dpl_testbed::pipeline::reproduce::{Launcher, Profile, ReproduceOptions, reproduce};
use std::path::Path;
use std::sync::{Arc, Mutex};

mod common;

const MODELS: [Variant; 2] = [Variant::Single, Variant::SensoryUnion];

/// Runs the smoke pipeline into `out`, every job on a worker thread; returns its progress
/// lines.
fn run(out: &Path, train_jobs: usize) -> Vec<String> {
    run_tasks(out, train_jobs, &[], &MODELS)
}

/// Runs the smoke pipeline on `tasks` (none: the profile's) and `models` into `out`, every
/// job on a worker thread; returns its progress lines.
fn run_tasks(out: &Path, train_jobs: usize, tasks: &[&str], models: &[Variant]) -> Vec<String> {
    run_with(out, train_jobs, tasks, models, None).unwrap()
}

/// Runs the smoke pipeline, the trainings as processes of `exe` where it is given.
fn run_with(
    out: &Path,
    train_jobs: usize,
    tasks: &[&str],
    models: &[Variant],
    exe: Option<&Path>,
) -> Result<Vec<String>, dpl_testbed::Error> {
    let lines = Arc::new(Mutex::new(Vec::new()));
    let sink = Arc::clone(&lines);
    reproduce(&ReproduceOptions {
        profile: Profile::Smoke,
        tasks: tasks.iter().map(ToString::to_string).collect(),
        models: models.to_vec(),
        seeds: 1,
        demos: vec![],
        image_sizes: vec![],
        changes: vec![],
        placements: Family::Test,
        out: out.to_path_buf(),
        launcher: Launcher::Local {
            workers: train_jobs,
            exe: exe.map(Path::to_path_buf),
        },
        log: Box::new(move |line: &str| sink.lock().unwrap().push(line.to_string())),
    })?;
    Ok(lines.lock().unwrap().clone())
}

fn checkpoint(out: &Path, model: &str) -> Vec<u8> {
    std::fs::read(out.join(format!("runs/drawer/{model}/seed0/model.ckpt"))).unwrap()
}

fn selection(out: &Path, model: &str) -> Vec<u8> {
    std::fs::read(out.join(format!("runs/drawer/{model}/seed0/selection.json"))).unwrap()
}

#[test]
fn reproduce_writes_the_report_resumes_and_trains_side_by_side_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let first = run(&a, 2);
    assert!(first.iter().any(|l| l.contains("demos: generating 6")));
    let report = check_report(&a);
    check_runs(&a);
    let (before, selections) = resume_reuses_every_stage(&a, &report);
    refuse_other_settings(&a);
    // One training at a time, as a process of the dpl binary (its progress forwarded),
    // gives the same bytes as two side by side on threads (in the same directory: a
    // checkpoint records its dataset's path).
    std::fs::rename(&a, &b).unwrap();
    let exe = Path::new(env!("CARGO_BIN_EXE_dpl"));
    let lines = run_with(&a, 1, &[], &MODELS, Some(exe)).unwrap();
    assert!(
        lines
            .iter()
            .any(|l| l.contains("[drawer (iii) seed 0] epoch 2/2")),
        "{lines:?}"
    );
    for ((model, bytes), chosen) in ["i", "iii"].iter().zip(&before).zip(&selections) {
        assert!(&checkpoint(&a, model) == bytes, "model ({model}) differs");
        assert!(
            &selection(&a, model) == chosen,
            "selection ({model}) differs"
        );
    }
}

/// The report's tables and sections, the figures it shows inline (every linked file
/// exists), and results.json's settings and intervals; returns the report.
fn check_report(a: &Path) -> String {
    let report = std::fs::read_to_string(a.join("report.md")).unwrap();
    for needle in [
        "Table II",
        "Table III",
        "Table IV",
        "| (i) |",
        "| (iii): ours |",
        "scripted commands replayed at 10 Hz",
        "## Checkpoint selection",
        "RMS jerk over the scripted demonstration's duration",
        "## Does (iii) differ from the others?",
        "Protocol 2",
        "Measured on: ",
        "The model's other modality m (its fourth input beside the image, the commands and the joints): drawer torques",
    ] {
        assert!(
            report.contains(needle),
            "report.md lacks `{needle}`:\n{report}"
        );
    }
    assert!(!report.contains("| (ii) |"), "(ii) was not asked for");
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["profile"], "smoke");
    assert_eq!(results["settings"]["protocol"], 2);
    assert_eq!(results["settings"]["scenes"], dpl_tasks::SCENES_VERSION);
    assert!(
        results["machine"]["cpu"].is_string() && results["machine"]["threads"].as_u64() > Some(0)
    );
    // The renderer is recorded beside the CPU (its frames differ between Mesa's two), in
    // the report, in every job's record (tallied in `machines`) and in the dataset.
    let renderer = results["machine"]["renderer"].as_str().unwrap();
    assert!(
        renderer.contains("(vulkan, ") || renderer.contains("(gl, "),
        "{renderer}"
    );
    assert!(
        report.contains(&format!("frames rendered on {renderer}")),
        "{report}"
    );
    let machines = results["machines"].as_array().unwrap();
    let jobs: u64 = machines.iter().map(|m| m["jobs"].as_u64().unwrap()).sum();
    assert!(
        jobs > 0 && machines[0]["machine"]["renderer"] == renderer,
        "{machines:?}"
    );
    let manifest = std::fs::read_to_string(a.join("data/drawer/manifest.json")).unwrap();
    assert!(
        manifest.contains(&format!("\"renderer\": \"{renderer}\"")),
        "{manifest}"
    );
    // Table II gives each success rate with the 95 % Wilson interval of its trials,
    // read from the counts the evaluation recorded.
    for cell in results["cells"].as_array().unwrap() {
        let (k, n) = (
            cell["successes"][0].as_u64().unwrap() as usize,
            cell["trials"][0].as_u64().unwrap() as usize,
        );
        assert_eq!(n, 2);
        assert_eq!(
            cell["modality"], "torques",
            "the drawer's models take the torques"
        );
        // The Wilson score intervals (z = 1.96) of 0, 1 and 2 successes of 2 trials.
        let interval = ["[0–66]", "[9–91]", "[34–100]"][k];
        assert!(report.contains(interval), "no {interval} in:\n{report}");
    }
    assert_eq!(
        results["settings"]["temperature"].as_f64(),
        Some(Profile::Smoke.settings().temperature)
    );
    let links: Vec<&str> = report
        .split("](")
        .skip(1)
        .filter_map(|rest| rest.split(')').next())
        .collect();
    assert_eq!(links.len(), 8, "four figures per model: {links:?}");
    for link in links {
        assert!(
            a.join(link).is_file(),
            "report.md shows {link}, which is missing"
        );
    }
    // The GIF is the evaluation's first trial, recorded as it ran: no other trial's.
    for model in ["i", "iii"] {
        let dir = a.join(format!("figures/drawer_{model}_seed0_trials"));
        let gifs: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(gifs, ["trial_00.gif"], "{}", dir.display());
    }
    report
}

/// Each run's evaluation is of the checkpoint its selection chose, and results.json says so.
fn check_runs(a: &Path) {
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("results.json")).unwrap()).unwrap();
    for model in ["i", "iii"] {
        let eval: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(a.join(format!("eval/drawer_{model}_seed0.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(eval["trials"].as_array().unwrap().len(), 2);
        // The evaluated checkpoint is the selection's choice among the epochs kept (1 and
        // 2), and results.json says which.
        let run = a.join(format!("runs/drawer/{model}/seed0"));
        let chosen: serde_json::Value = serde_json::from_slice(&selection(a, model)).unwrap();
        let candidates = chosen["candidates"].as_array().unwrap();
        let epochs: Vec<u64> = candidates
            .iter()
            .map(|c| c["epoch"].as_u64().unwrap())
            .collect();
        assert_eq!(epochs, [1, 2]);
        let best = &candidates[chosen["chosen"].as_u64().unwrap() as usize];
        assert_eq!(eval["epochs"], best["epoch"]);
        assert_eq!(
            std::fs::read(run.join("selected.ckpt")).unwrap(),
            std::fs::read(run.join(best["file"].as_str().unwrap())).unwrap()
        );
        let cell = results["cells"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["model"] == *model)
            .unwrap();
        assert_eq!(cell["evaluated_epoch"][0], best["epoch"]);
        assert_eq!(cell["selections"][0], chosen);
        assert_eq!(eval["gripper_input"], "predicted");
        // The protocol's seed families: selection at 500 + k, the test at 20000 + k.
        assert_eq!(chosen["options"]["seed"], 500);
        assert_eq!(eval["seed"], 20000);
        assert!(
            eval["rms_jerk"]["mean"]
                .as_f64()
                .is_some_and(f64::is_finite),
            "{eval}"
        );
        let csv = std::fs::read_to_string(a.join(format!("eval/drawer_{model}_seed0.csv")));
        assert_eq!(csv.unwrap().lines().count(), 3, "a header and two trials");
        assert!(
            a.join(format!("figures/drawer_{model}_seed0_loss.png"))
                .exists()
        );
    }
}

/// A second run, with the trainings as processes of the dpl binary, finds every stage
/// done (a finished training is found so without starting a process, and counted as
/// reused) and changes no checkpoint; returns the checkpoints and selections.
fn resume_reuses_every_stage(a: &Path, report: &str) -> (Vec<Vec<u8>>, Vec<Vec<u8>>) {
    let before: Vec<Vec<u8>> = ["i", "iii"].iter().map(|m| checkpoint(a, m)).collect();
    let selections: Vec<Vec<u8>> = ["i", "iii"].iter().map(|m| selection(a, m)).collect();
    let exe = Path::new(env!("CARGO_BIN_EXE_dpl"));
    let again = run_with(a, 2, &[], &MODELS, Some(exe)).unwrap();
    assert!(again.iter().any(|l| l.contains("demos: done")), "{again:?}");
    for tag in ["(i)", "(iii)"] {
        for stage in ["train: done", "select: done", "eval: done"] {
            assert!(
                again.iter().any(|l| l.contains(tag) && l.contains(stage)),
                "{tag} {stage}: {again:?}"
            );
        }
    }
    // No epoch trained, no selection trial run.
    assert!(
        !again
            .iter()
            .any(|l| l.contains(": loss") || l.contains("select: epoch")),
        "{again:?}"
    );
    let after: Vec<Vec<u8>> = ["i", "iii"].iter().map(|m| checkpoint(a, m)).collect();
    assert_eq!(before, after);
    // The report's wall time is this invocation's and says what it reused.
    assert!(!report.contains("reused"), "{report}");
    let resumed = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(
        resumed.contains(
            "reused from earlier ones 1 of 1 dataset(s), 2 of 2 training(s), 2 of 2 checkpoint selection(s) and 2 of 2 evaluation(s)"
        ),
        "{resumed}"
    );

    (before, selections)
}

/// The smoke profile's pipeline into `out`: every model, one seed, no sweep or change, the
/// test placements, one worker on this process's threads, no progress lines.
fn smoke_options(out: &Path) -> ReproduceOptions {
    ReproduceOptions {
        profile: Profile::Smoke,
        tasks: vec![],
        models: MODELS.to_vec(),
        seeds: 1,
        demos: vec![],
        image_sizes: vec![],
        changes: vec![],
        placements: Family::Test,
        out: out.to_path_buf(),
        launcher: Launcher::Local {
            workers: 1,
            exe: None,
        },
        log: Box::new(|_: &str| {}),
    }
}

/// Another profile's settings are refused before anything is touched: the finished smoke
/// stages would otherwise be reported as the quick profile's.
fn refuse_other_settings(a: &Path) {
    let before_refusal = common::files(a);
    let refused = reproduce(&ReproduceOptions {
        profile: Profile::Quick,
        ..smoke_options(a)
    })
    .unwrap_err();
    let message = refused.to_string();
    assert!(
        matches!(refused, dpl_testbed::Error::OutputMismatch { .. }),
        "{message}"
    );
    for needle in ["smoke", "image_size 16 → 32", "--profile smoke"] {
        assert!(message.contains(needle), "`{needle}` not in: {message}");
    }
    // The same profile as a study at development placements, with a setting changed.
    let refused = reproduce(&ReproduceOptions {
        changes: vec!["epochs=3".into()],
        placements: Family::Development,
        ..smoke_options(a)
    })
    .unwrap_err()
    .to_string();
    for needle in ["epochs 2 → 3", "placements \"test\" → \"development\""] {
        assert!(refused.contains(needle), "`{needle}` not in: {refused}");
    }
    assert!(
        before_refusal == common::files(a),
        "the refusal changed files"
    );
}

/// What `reproduce` is asked for is checked before anything is written: unknown or repeated
/// tasks, repeated models, too many seeds, and a directory begun under another protocol.
#[test]
fn bad_choices_and_other_protocols_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let attempt = |out: &Path, tasks: &[&str], models: &[Variant], seeds: usize| {
        reproduce(&ReproduceOptions {
            tasks: tasks.iter().map(ToString::to_string).collect(),
            models: models.to_vec(),
            seeds,
            ..smoke_options(out)
        })
        .unwrap_err()
        .to_string()
    };
    let fresh = tmp.path().join("fresh");
    for (tasks, models, seeds, needle) in [
        (&["drawer", "juggling"][..], &MODELS[..], 1, "juggling"),
        (&["door", "door"][..], &MODELS[..], 1, "`door` twice"),
        (
            &["door"][..],
            &[Variant::Single, Variant::Single][..],
            1,
            "(i) twice",
        ),
        (&["door"][..], &MODELS[..], 0, "1 to 500 seeds"),
        (&["door"][..], &MODELS[..], 501, "1 to 500 seeds"),
    ] {
        let message = attempt(&fresh, tasks, models, seeds);
        assert!(message.contains(needle), "`{needle}` not in {message}");
        assert!(
            !fresh.exists(),
            "{needle}: the output directory was created"
        );
    }
    // Sweep values out of range or repeated; settings changed to what no run could have;
    // trials at the selection placements.
    let change = |c: &str| (vec![], vec![], vec![c.to_string()], Family::Test);
    for ((demos, sizes, changes, placements), needle) in [
        ((vec![5], vec![], vec![], Family::Test), "--demos 5"),
        ((vec![6, 6], vec![], vec![], Family::Test), "--demos 6"),
        ((vec![], vec![4], vec![], Family::Test), "--image-size 4"),
        (
            (vec![], vec![16, 16], vec![], Family::Test),
            "--image-size 16",
        ),
        (change("epoch=3"), "`epoch` is not a setting"),
        (change("epochs=1"), "two candidates"),
        (
            (vec![], vec![], vec![], Family::Selection),
            "--placements selection",
        ),
    ] {
        let message = reproduce(&ReproduceOptions {
            demos,
            image_sizes: sizes,
            changes,
            placements,
            ..smoke_options(&fresh)
        })
        .unwrap_err()
        .to_string();
        assert!(message.contains(needle), "`{needle}` not in {message}");
        assert!(
            !fresh.exists(),
            "{needle}: the output directory was created"
        );
    }
    // A directory begun under protocol 1 (whose test placements were development ones).
    let old = tmp.path().join("old");
    std::fs::create_dir_all(&old).unwrap();
    let mut settings = serde_json::to_value(Profile::Smoke.settings()).unwrap();
    settings["protocol"] = 1.into();
    let stamp = serde_json::json!({ "profile": "smoke", "settings": settings });
    std::fs::write(old.join("reproduce.json"), stamp.to_string()).unwrap();
    let before = common::files(&old);
    let message = attempt(&old, &["door"], &MODELS, 1);
    assert!(message.contains("protocol 1 → 2"), "{message}");
    assert!(before == common::files(&old), "the refusal changed files");
}

/// A training process that cannot start fails its job and the jobs waiting for it, with
/// an error naming the job and the executable; the demonstrations before it are kept.
#[test]
fn a_training_process_that_cannot_start_fails_its_jobs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let exe = tmp.path().join("no-such-dpl");
    let error = run_with(&out, 1, &[], &[Variant::Single], Some(&exe))
        .unwrap_err()
        .to_string();
    for needle in [
        "1 job(s) failed",
        "train/0",
        "no-such-dpl",
        "cannot start",
        "--job train/0",
    ] {
        assert!(error.contains(needle), "`{needle}` not in: {error}");
    }
    assert!(out.join("data/drawer/manifest.json").is_file());
    assert!(!out.join("report.md").exists());
}

/// Two tasks in one invocation share the workers: the report has a column for each, and a
/// task's runs, selections and trials are the bytes it gets alone.
#[test]
fn tasks_sharing_the_workers_do_not_change_each_others_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let (out, moved) = (tmp.path().join("out"), tmp.path().join("moved"));
    let models = [Variant::Single];
    run_tasks(&out, 2, &["picking", "door"], &models);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let header = report
        .lines()
        .find(|l| l.starts_with("| Model |"))
        .unwrap_or_default();
    for column in ["picking (ours)", "door (ours)"] {
        assert!(
            header.contains(column),
            "no `{column}` in: {header}\n{report}"
        );
    }
    let files = [
        "runs/door/i/seed0/model.ckpt",
        "runs/door/i/seed0/selection.json",
        "eval/door_i_seed0.csv",
    ];
    let read = |root: &Path| -> Vec<Vec<u8>> {
        files
            .iter()
            .map(|f| std::fs::read(root.join(f)).unwrap())
            .collect()
    };
    let shared = read(&out);
    // Alone, in the same directory (a checkpoint records its dataset's path).
    std::fs::rename(&out, &moved).unwrap();
    run_tasks(&out, 2, &["door"], &models);
    for (file, (a, b)) in files.iter().zip(shared.iter().zip(read(&out))) {
        assert!(*a == b, "{file} differs when door runs alone");
    }
}

/// The plan's jobs run one at a time by hand (`--launcher plan`, then `--job ID` in the
/// plan's order, as a cluster's array elements would; the training stopped after its
/// first epoch and run again, as a preempted element is) give the local launcher's trials
/// and selections (its run of a sweep over the demonstrations included), and the resumed
/// training's record counts both sittings; a job run before the one it waits for names
/// that one; a job id outside the plan, a plan of another profile and a directory without
/// a plan are refused.
#[test]
fn jobs_run_one_by_one_give_the_local_launchers_results() {
    use dpl_testbed::pipeline::reproduce::run_job;
    let tmp = tempfile::tempdir().unwrap();
    let (hand, local) = (tmp.path().join("hand"), tmp.path().join("local"));
    let models = [Variant::Single];
    let planned = reproduce(&ReproduceOptions {
        profile: Profile::Smoke,
        tasks: vec![],
        models: models.to_vec(),
        seeds: 1,
        demos: vec![],
        image_sizes: vec![],
        changes: vec![],
        placements: Family::Test,
        out: hand.clone(),
        launcher: Launcher::Plan,
        log: Box::new(|_: &str| {}),
    })
    .unwrap();
    assert!(planned.contains("plan of 5 jobs"), "{planned}");
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(hand.join("plan.json")).unwrap()).unwrap();
    let ids: Vec<&str> = plan["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_str().unwrap())
        .collect();
    assert_eq!(
        ids,
        ["demos/0", "train/0", "select/0", "eval/0", "report/0"]
    );
    let quiet = |_: &str| {};
    refuse_jobs_out_of_place(&hand, tmp.path());
    for id in ids {
        if id == "train/0" {
            stop_after_first_epoch(&hand, id);
        }
        run_job(&hand, id, None, &quiet).unwrap();
    }
    assert!(hand.join("report.md").is_file());
    check_resumed_record(&hand);
    // The local launcher, sweeping the demonstrations over the profile's 6 and 12: the
    // profile's point is the unswept run, byte for byte.
    reproduce(&ReproduceOptions {
        profile: Profile::Smoke,
        tasks: vec![],
        models: models.to_vec(),
        seeds: 1,
        demos: vec![6, 12],
        image_sizes: vec![],
        changes: vec![],
        placements: Family::Test,
        out: local.clone(),
        launcher: Launcher::Local {
            workers: 2,
            exe: None,
        },
        log: Box::new(|_: &str| {}),
    })
    .unwrap();
    for file in [
        "eval/drawer_i_seed0.csv",
        "runs/drawer/i/seed0/selection.json",
    ] {
        assert!(
            std::fs::read(hand.join(file)).unwrap() == std::fs::read(local.join(file)).unwrap(),
            "{file} differs between jobs run by hand and the local launcher"
        );
    }
    check_sweep(&local);
    // A finished job does nothing when run again, and writes no new record.
    let record = hand.join("jobs/train/drawer-i-seed0.json");
    let before = std::fs::read(&record).unwrap();
    let lines = Arc::new(Mutex::new(Vec::new()));
    let sink = Arc::clone(&lines);
    run_job(&hand, "train/0", None, &move |l: &str| {
        sink.lock().unwrap().push(l.to_string())
    })
    .unwrap();
    assert!(
        lines
            .lock()
            .unwrap()
            .iter()
            .any(|l| l.contains("train: done"))
    );
    assert_eq!(std::fs::read(&record).unwrap(), before);
}

/// Runs the training job `id` of `dir` until its first epoch is saved and stops it there,
/// as a killed launcher or a preempted array element would (the unwinding starts in its
/// progress line, after `last.ckpt` of epoch 1 is written).
fn stop_after_first_epoch(dir: &Path, id: &str) {
    use dpl_testbed::pipeline::reproduce::run_job;
    let stop = |line: &str| {
        if line.contains("epoch 1/") {
            std::panic::resume_unwind(Box::new("stopped after epoch 1"));
        }
    };
    // The job's own guard turns the unwinding into its error.
    let stopped = run_job(dir, id, None, &stop);
    assert!(
        stopped
            .as_ref()
            .is_err_and(|e| e.to_string().contains("panicked")),
        "{stopped:?}"
    );
    assert!(!dir.join("jobs/train/drawer-i-seed0.json").exists());
}

/// Regression: a training resumed after a stop recorded only the sitting after the
/// resume, so the report's work and critical path left out the epochs before it. Its
/// record now carries them (the first epoch's time in `loss.csv`), and the report's
/// *Jobs* table counts them.
fn check_resumed_record(hand: &Path) {
    let record: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(hand.join("jobs/train/drawer-i-seed0.json")).unwrap(),
    )
    .unwrap();
    let csv = std::fs::read_to_string(hand.join("runs/drawer/i/seed0/loss.csv")).unwrap();
    let first: f64 = csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(2)
        .unwrap()
        .parse()
        .unwrap();
    assert!(first > 0.0, "{csv}");
    assert_eq!(record["earlier_seconds"].as_f64(), Some(first), "{record}");
    let work = first + record["seconds"].as_f64().unwrap();
    let report = std::fs::read_to_string(hand.join("report.md")).unwrap();
    assert!(
        report.contains(&format!("| train | 1 | 1 | {work:.0} |")),
        "{report}"
    );
}

/// Regression: two local launchers started on one directory ran the same jobs into the
/// same files (the second's fresh start deleted the first's demonstrations under its
/// trainings). A second command on a directory in use, and a job already running
/// elsewhere, are refused, naming the lock, and change nothing; once the holder ends,
/// both run.
#[test]
fn a_directory_or_a_job_in_use_is_refused() {
    use dpl_testbed::pipeline::reproduce::plan::{Plan, lock_path, record_path};
    use dpl_testbed::pipeline::reproduce::{LOCK_FILE, run_job};
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("busy");
    let plan_only = || ReproduceOptions {
        launcher: Launcher::Plan,
        ..smoke_options(&out)
    };
    reproduce(&plan_only()).unwrap();
    // Another holder of the lock, as far as flock(2) is concerned: another open file.
    let holder = std::fs::File::open(out.join(LOCK_FILE)).unwrap();
    holder.lock().unwrap();
    let before = common::files(&out);
    let refused = reproduce(&plan_only()).unwrap_err().to_string();
    for needle in ["running in another process", LOCK_FILE] {
        assert!(refused.contains(needle), "`{needle}` not in: {refused}");
    }
    assert!(before == common::files(&out), "the refusal changed files");
    drop(holder);
    reproduce(&plan_only()).unwrap();
    let plan = Plan::read(&out).unwrap().unwrap();
    let job = plan.job("demos/0").unwrap();
    let path = lock_path(&out, job);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let holder = std::fs::File::create(&path).unwrap();
    holder.lock().unwrap();
    let quiet = |_: &str| {};
    let refused = run_job(&out, "demos/0", None, &quiet)
        .unwrap_err()
        .to_string();
    for needle in ["job demos/0", "running in another process"] {
        assert!(refused.contains(needle), "`{needle}` not in: {refused}");
    }
    assert!(
        !record_path(&out, job).exists(),
        "the refused job wrote its record"
    );
    drop(holder);
    run_job(&out, "demos/0", None, &quiet).unwrap();
    assert!(record_path(&out, job).exists());
}

/// `--launcher k8s` writes manifests only: every one parses as YAML with the fields
/// Kubernetes requires, each stage is an Indexed Job of as many completions as the plan
/// has jobs in it whose pod of index i runs job i, and the training pods ask for the GPUs.
#[test]
fn kubernetes_manifests_parse_and_map_completion_indices_to_jobs() {
    use dpl_testbed::pipeline::reproduce::k8s::K8sOptions;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("k8s");
    let launch = |options: K8sOptions| {
        reproduce(&ReproduceOptions {
            profile: Profile::Smoke,
            tasks: vec!["drawer".into(), "door".into()],
            models: MODELS.to_vec(),
            seeds: 2,
            demos: vec![],
            image_sizes: vec![],
            changes: vec![],
            placements: Family::Test,
            out: out.clone(),
            launcher: Launcher::Kubernetes(options),
            log: Box::new(|_: &str| {}),
        })
    };
    let bad = launch(K8sOptions {
        node_selector: vec!["gpu".into()],
        ..K8sOptions::default()
    });
    assert!(
        bad.unwrap_err()
            .to_string()
            .contains("`gpu` is not key=value")
    );
    let summary = launch(K8sOptions {
        gpus: 1,
        node_selector: vec!["pool=gpu".into()],
        ..K8sOptions::default()
    })
    .unwrap();
    assert!(summary.contains("apply.sh"), "{summary}");
    let read = |name: &str| -> serde_json::Value {
        let text = std::fs::read_to_string(out.join("k8s").join(name)).unwrap();
        serde_yaml::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"))
    };
    let claim = read("00-pvc.yaml");
    assert_eq!(claim["kind"], "PersistentVolumeClaim");
    assert_eq!(claim["spec"]["accessModes"][0], "ReadWriteMany");
    assert_eq!(claim["metadata"]["name"], "dpl-out");
    // 2 tasks × 2 models × 2 seeds = 8 runs.
    let stages = [
        ("02-demos.yaml", "demos", 2),
        ("03-train.yaml", "train", 8),
        ("04-select.yaml", "select", 8),
        ("05-eval.yaml", "eval", 8),
        ("06-report.yaml", "report", 1),
    ];
    for (file, stage, jobs) in stages {
        let job = read(file);
        assert_eq!(
            (job["apiVersion"].as_str(), job["kind"].as_str()),
            (Some("batch/v1"), Some("Job")),
            "{file}"
        );
        assert_eq!(job["metadata"]["name"], format!("dpl-{stage}"));
        let spec = &job["spec"];
        assert_eq!(spec["completionMode"], "Indexed", "{file}");
        assert_eq!(spec["completions"], jobs, "{file}");
        let pod = &spec["template"]["spec"];
        assert_eq!(pod["restartPolicy"], "Never");
        assert_eq!(pod["nodeSelector"]["pool"], "gpu");
        assert_eq!(
            pod["volumes"][0]["persistentVolumeClaim"]["claimName"],
            "dpl-out"
        );
        let container = &pod["containers"][0];
        assert_eq!(container["image"], "dpl-testbed:latest");
        assert_eq!(container["volumeMounts"][0]["mountPath"], "/data");
        let command = container["command"][2].as_str().unwrap();
        assert_eq!(
            command,
            format!("exec dpl reproduce --out /data --job {stage}/\"$JOB_COMPLETION_INDEX\"")
        );
        let gpus = &container["resources"]["limits"]["nvidia.com/gpu"];
        assert_eq!(gpus.as_u64(), (stage == "train").then_some(1), "{file}");
    }
    // The plan's job i of each stage is what the pod of index i runs.
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
    let train3 = plan["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["id"] == "train/3")
        .unwrap();
    assert_eq!(train3["name"], "drawer/iii/seed1");
    let planner = read("01-plan.yaml");
    let command = planner["spec"]["template"]["spec"]["containers"][0]["command"][2]
        .as_str()
        .unwrap();
    assert!(
        command.contains(
            "--profile smoke --tasks drawer,door --models i,iii --seeds 2 --demos 6 --image-size 16 --launcher plan"
        ),
        "{command}"
    );
}

/// A job before the one it waits for names that one; an id outside the plan, another
/// profile and a directory without a plan are refused.
fn refuse_jobs_out_of_place(hand: &Path, tmp: &Path) {
    use dpl_testbed::pipeline::reproduce::run_job;
    let quiet = |_: &str| {};
    let early = run_job(hand, "select/0", None, &quiet)
        .unwrap_err()
        .to_string();
    assert!(early.contains("--job train/0"), "{early}");
    let outside = run_job(hand, "train/1", None, &quiet)
        .unwrap_err()
        .to_string();
    assert!(
        outside.contains("`train/1` is not a job") && outside.contains("train/0"),
        "{outside}"
    );
    let other = run_job(hand, "train/0", Some(Profile::Quick), &quiet)
        .unwrap_err()
        .to_string();
    assert!(other.contains("smoke profile, not quick"), "{other}");
    let none = run_job(&tmp.join("nothing"), "train/0", None, &quiet).unwrap_err();
    assert!(none.to_string().contains("holds no plan.json"), "{none}");
}

/// The sweep's report table, its second point's data and trials, and every point in
/// results.json.
fn check_sweep(local: &Path) {
    let report = std::fs::read_to_string(local.join("report.md")).unwrap();
    let table = "| drawer | 6 demos | 12 demos |";
    assert!(
        report.contains("## Success against the number of demonstrations")
            && report.contains(table),
        "{report}"
    );
    assert!(local.join("data/drawer-d12/manifest.json").is_file());
    assert!(local.join("eval/drawer-d12_i_seed0.csv").is_file());
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(local.join("results.json")).unwrap())
            .unwrap();
    let demos: Vec<u64> = results["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["demos"].as_u64().unwrap())
        .collect();
    assert_eq!(demos, [6, 12]);
}
