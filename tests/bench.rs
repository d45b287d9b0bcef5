//! Every `dpl bench` subcommand once, at a tiny size (`epoch` on a 16-px dataset): it
//! runs, its `--json` parses and holds the keys the README documents, with finite positive
//! speeds. No speed is judged here (speed figures belong to the benchmarks themselves, not
//! to tests).

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

mod common;
use common::ok;
use serde_json::Value;
use std::process::Command;

fn bench(args: &[&str]) -> Value {
    let mut argv = vec!["bench"];
    argv.extend_from_slice(args);
    argv.push("--json");
    let out = ok(&argv);
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{args:?}: {e}: {out}"))
}

fn positive(v: &Value, key: &str) -> f64 {
    let x = v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no number `{key}` in {v}"));
    assert!(x.is_finite() && x > 0.0, "`{key}` = {x} in {v}");
    x
}

#[test]
fn bench_physics() {
    let v = bench(&["physics", "--steps", "20"]);
    positive(&v, "steps_per_second");
    assert_eq!(v["dt"], 0.002);
    assert_eq!(v["steps"], 20);
    assert!(v["breakdown"].is_null(), "no breakdown unless asked: {v}");
    assert_eq!(v["solver_iterations"], 4);
    // Another iteration count is taken; one out of range is refused.
    let one = bench(&["physics", "--steps", "20", "--solver-iterations", "1"]);
    assert_eq!(one["solver_iterations"], 1);
    let out = Command::new(env!("CARGO_BIN_EXE_dpl"))
        .args([
            "bench",
            "physics",
            "--steps",
            "5",
            "--solver-iterations",
            "0",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("solver_iterations"),
        "{stderr}"
    );
}

#[test]
fn bench_physics_breakdown() {
    let v = bench(&["physics", "--steps", "20", "--breakdown"]);
    let b = &v["breakdown"];
    let parts = b["parts"].as_array().unwrap();
    let time = |name: &str| -> f64 {
        let p = parts
            .iter()
            .find(|p| p["part"].as_str().unwrap().trim() == name);
        p.unwrap_or_else(|| panic!("no part `{name}` in {b}"))["microseconds"]
            .as_f64()
            .unwrap()
    };
    // Rapier's timers run (the `profiler` feature is on), and each row holds its sub-rows.
    for name in ["whole step", "Rapier step", "collision detection", "solver"] {
        assert!(time(name) > 0.0, "{name}: {b}");
    }
    let within = |whole: f64, parts: f64| parts <= whole * 1.02 + 1.0;
    assert!(within(
        time("whole step"),
        time("servo (before the Rapier step)")
            + time("Rapier step")
            + time("sensing (after the Rapier step)")
    ));
    assert!(within(
        time("collision detection"),
        time("broad phase") + time("narrow phase")
    ));
    assert!(within(
        time("Rapier step"),
        time("collision detection") + time("island construction") + time("solver")
    ));
    // The cube rests on the table: at least that pair is in contact at every step; the
    // robot's links overlap their neighbours' bounding boxes.
    let pairs = &b["pairs"];
    assert!(pairs["other_other"].as_f64() >= Some(1.0), "{pairs}");
    assert!(pairs["touching"].as_f64() >= Some(1.0), "{pairs}");
    assert!(pairs["robot_robot"].as_f64() > Some(0.0), "{pairs}");
    assert_eq!(v["levers"]["drop_self_pairs"], false);
    // The levers: no robot self-pair left, the cube still on the table.
    let v = bench(&[
        "physics",
        "--steps",
        "20",
        "--breakdown",
        "--drop-self-pairs",
        "--sleeping-props",
    ]);
    assert_eq!(v["levers"]["drop_self_pairs"], true);
    assert_eq!(v["levers"]["sleeping_props"], true);
    let pairs = &v["breakdown"]["pairs"];
    assert_eq!(pairs["robot_robot"].as_f64(), Some(0.0), "{pairs}");
    assert!(pairs["touching"].as_f64() >= Some(1.0), "{pairs}");
}

#[test]
fn bench_render() {
    let v = bench(&["render", "--size", "16", "--frames", "3"]);
    positive(&v, "fps");
    positive(&v, "tiles_per_second");
    assert_eq!(v["size"], 16);
    assert_eq!(v["frames"], 3);
    assert_eq!(v["tiles"], 1);
    for key in ["backend", "adapter"] {
        assert!(v[key].as_str().is_some_and(|s| !s.is_empty()), "{key}: {v}");
    }
    let tiled = bench(&["render", "--size", "16", "--frames", "2", "--tiles", "3"]);
    positive(&tiled, "tiles_per_second");
    assert_eq!(tiled["tiles"], 3);
    let out = Command::new(env!("CARGO_BIN_EXE_dpl"))
        .args(["bench", "render", "--tiles", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--tiles"));
}

#[test]
fn bench_demos() {
    let v = bench(&["demos", "--num", "1"]);
    let results = v["results"].as_array().unwrap();
    let tasks: Vec<&str> = results
        .iter()
        .map(|r| r["task"].as_str().unwrap())
        .collect();
    assert_eq!(tasks, ["picking", "drawer", "door", "insertion"]);
    for r in results {
        positive(r, "demos_per_minute");
        assert_eq!(r["demos"], 1);
    }
    assert!(v["backend"].is_string());
}

#[test]
fn bench_train_with_its_breakdown() {
    let v = bench(&[
        "train",
        "--batch",
        "1",
        "--steps",
        "2",
        "--iterations",
        "1",
        "--image-size",
        "16",
        "--kernels",
        "fast",
        "--breakdown",
    ]);
    let results = v["results"].as_array().unwrap();
    let variants: Vec<&str> = results
        .iter()
        .map(|r| r["variant"].as_str().unwrap())
        .collect();
    assert_eq!(variants, ["i", "ii", "iii"]);
    for r in results {
        positive(r, "frames_per_second");
        assert_eq!(r["kernels"], "fast");
        assert!(r["backend"].as_str().unwrap().starts_with("default"));
        assert_eq!(r["step_seconds"].as_array().unwrap().len(), 1);
    }
    let breakdown = v["breakdown"].as_array().unwrap();
    assert_eq!(breakdown.len(), 3);
    let parts: Vec<&str> = breakdown[2]["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["part"].as_str().unwrap())
        .collect();
    assert!(
        parts.iter().any(|p| p.starts_with("encoder conv1")),
        "{parts:?}"
    );
    assert_eq!(parts.last(), Some(&"whole training step"));
}

#[test]
fn bench_rollout() {
    let v = bench(&["rollout", "--task", "picking", "--trials", "2"]);
    let results = v["results"].as_array().unwrap();
    assert_eq!(results[0]["threads"], 1);
    assert_eq!(results[0]["loop"], "sequential");
    assert_eq!(results.last().unwrap()["loop"], "batched");
    for r in results {
        positive(r, "realtime_factor");
        positive(r, "wall_seconds");
        assert_eq!(r["task"], "picking");
        assert_eq!(r["trials"], 2);
    }
    assert!(results[0]["phases"].is_null());
    // The lockstep loop's phases: rendering and the control periods fit in its wall time,
    // the controllers' steps in the control periods.
    let batched = results.last().unwrap();
    let phases = &batched["phases"];
    let (render, control) = (positive(phases, "render"), positive(phases, "control"));
    let controllers = positive(phases, "controllers");
    assert!(
        render + control <= positive(batched, "wall_seconds"),
        "{batched}"
    );
    assert!(controllers <= control, "{batched}");
}

#[test]
fn bench_epoch_on_a_real_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let d = data.to_str().unwrap();
    ok(&[
        "demos",
        "--task",
        "picking",
        "--num",
        "6",
        "--image-size",
        "16",
        "--out",
        d,
    ]);
    let v = bench(&[
        "epoch", "--data", d, "--model", "i", "--epochs", "1", "--batch", "3",
    ]);
    assert_eq!(
        (v["task"].as_str(), v["variant"].as_str()),
        (Some("picking"), Some("i"))
    );
    assert_eq!(
        (v["image_size"].as_u64(), v["sequences"].as_u64()),
        (Some(16), Some(5))
    );
    let e = &v["results"][0];
    let seconds = positive(e, "seconds");
    positive(e, "frames_per_second");
    let parts: f64 = ["batches", "steps", "validation", "checkpoints"]
        .iter()
        .map(|k| positive(e, k))
        .sum();
    assert!(
        parts <= seconds * 1.001,
        "{parts} s of parts in a {seconds} s epoch"
    );
    let (real, computed) = (
        e["true_frames"].as_u64().unwrap(),
        e["computed_frames"].as_u64().unwrap(),
    );
    assert!(real > 0 && real <= computed, "{real} of {computed}");
}
