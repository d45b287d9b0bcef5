//! `dpl stress`: a bounded run of the scripted demonstrator over every task (20
//! randomised episodes each, every one of the paper's three tasks a success, insertion's
//! failures in its own classes; the 3,000-episode run of
//! `docs/evaluation.md` is a measurement), exact replay of an episode from its seed,
//! independence of the thread count, faults that end only their episode, and Ctrl-C.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use dpl_tasks::{FailureKind, StressRanges};
use dpl_testbed::closed_loop::stress::{StressOptions, StressPolicy, replay, stress};

mod common;
use common::ok;

fn run(
    task: &str,
    episodes: usize,
    ranges: StressRanges,
    threads: usize,
) -> dpl_testbed::closed_loop::stress::StressReport {
    let tasks = vec![dpl_tasks::task(task).unwrap()];
    stress(
        &tasks,
        StressPolicy::Scripted,
        &StressOptions {
            episodes,
            seed: 11,
            ranges,
            threads: Some(threads),
            stop: None,
            progress: &|_| {},
        },
    )
    .unwrap()
}

#[test]
fn bounded_scripted_stress_run_from_the_command_line() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("stress.json");
    let maps = tmp.path().join("maps");
    let out = ok(&[
        "stress",
        "--task",
        "all",
        "--episodes",
        "20",
        "--seed",
        "3",
        "--json",
        json.to_str().unwrap(),
        "--heatmap",
        maps.to_str().unwrap(),
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["episodes"], 80, "{v}");
    assert_eq!(v["panics"], 0);
    assert_eq!(v["nan"], 0);
    assert_eq!(v["interrupted"], false);
    // The scripted demonstrator succeeds in every one of the paper's tasks' 60 randomised
    // episodes (the README's 9,000-episode run is a measurement; this is what CI
    // guarantees). The force-guided insertion under the same variation (friction, mass,
    // yaw) jams now and then: 18 of these 20 succeeded on EPYC-AVX2.
    for task in ["picking", "drawer", "door"] {
        assert_eq!(v["tasks"][task]["successes"], 20, "{task}: {out}");
    }
    assert!(
        v["tasks"]["insertion"]["successes"].as_u64().unwrap() >= 16,
        "{out}"
    );
    for class in v["failures"].as_object().unwrap().keys() {
        assert!(
            ["jammed", "missed-hole", "dropped-peg"].contains(&class.as_str()),
            "{class}: {out}"
        );
    }
    for task in ["picking", "drawer", "door", "insertion"] {
        assert_eq!(v["tasks"][task]["episodes"], 20, "{task}");
        let png = image::open(maps.join(format!("stress_{task}.png"))).unwrap();
        assert!(png.width() > 200 && png.height() > 200);
    }
    assert!(out.contains("picking:") && out.contains("door:"), "{out}");
    // The report is not replaced without --force.
    let again = common::dpl(&[
        "stress",
        "--task",
        "door",
        "--episodes",
        "1",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(!again.status.success());
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&json).unwrap())
            .unwrap(),
        v
    );
}

#[test]
fn an_episode_replays_exactly_and_the_thread_count_does_not_matter() {
    let ranges = StressRanges::default();
    let one = run("drawer", 4, ranges, 1);
    let two = run("drawer", 4, ranges, 2);
    let key = |r: &dpl_testbed::closed_loop::stress::StressReport| {
        r.tasks[0]
            .results
            .iter()
            .map(|e| {
                (
                    e.spec.seed,
                    e.success,
                    e.progress.to_bits(),
                    e.duration.to_bits(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(key(&one), key(&two));
    let first = &one.tasks[0].results[2];
    let task = dpl_tasks::task("drawer").unwrap();
    let (again, frames) = replay(
        task.as_ref(),
        StressPolicy::Scripted,
        &ranges,
        first.spec.seed,
    )
    .unwrap();
    assert_eq!(again.spec, first.spec);
    assert_eq!(again.success, first.success);
    assert_eq!(again.progress.to_bits(), first.progress.to_bits());
    assert!(!frames.is_empty());
}

#[test]
fn unreachable_placements_fail_their_episodes_and_the_run_goes_on() {
    // Props up to 1.2 m off the square's centre: most are out of the arm's reach.
    let ranges = StressRanges {
        range_scale: 30.0,
        ..StressRanges::default()
    };
    let report = run("picking", 6, ranges, 2);
    let t = &report.tasks[0];
    assert_eq!(t.episodes, 6);
    assert_eq!(t.panics, 0);
    let ik = t
        .failures
        .get(FailureKind::IkFailure.name())
        .map_or(0, Vec::len);
    assert!(ik >= 1, "{:?}", t.failures);
    let failed = t
        .results
        .iter()
        .find(|r| r.failure == Some(FailureKind::IkFailure));
    assert!(
        failed
            .and_then(|r| r.error.as_deref())
            .is_some_and(|e| e.contains("unreachable")),
        "{failed:?}"
    );
}

#[test]
fn replay_from_the_command_line_writes_a_gif() {
    let tmp = tempfile::tempdir().unwrap();
    let gif = tmp.path().join("ep.gif");
    let out = ok(&[
        "stress",
        "replay",
        "--task",
        "picking",
        "--seed",
        "42",
        "--gif",
        gif.to_str().unwrap(),
    ]);
    assert!(out.contains("seed 42"), "{out}");
    assert!(std::fs::metadata(&gif).unwrap().len() > 1000);
}

#[cfg(unix)]
#[test]
fn ctrl_c_stops_cleanly_and_writes_the_partial_report() {
    use std::io::BufRead;
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("partial.json");
    let mut child = common::command(&[
        "stress",
        "--task",
        "picking",
        "--episodes",
        "100000",
        "--json",
        json.to_str().unwrap(),
    ])
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped())
    .spawn()
    .unwrap();
    // Without a terminal the run prints `stress: N/M episodes, F failed` after its first
    // episode: interrupt it once that line is there, so some episodes have finished.
    let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut seen = Vec::new();
    loop {
        let mut line = String::new();
        assert!(
            stderr.read_line(&mut line).unwrap() > 0,
            "stderr ended before a progress line: {seen:?}"
        );
        if line.starts_with("stress: ") && line.contains("episodes") {
            break;
        }
        seen.push(line);
    }
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{rest}");
    assert!(rest.contains("stopping"), "{rest}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["interrupted"], true);
    let n = v["episodes"].as_u64().unwrap();
    // At least the episode the progress line reported; far fewer than asked for (a few
    // seconds' worth, not the hours 100,000 would take).
    assert!((1..1000).contains(&n), "{n} episodes in the partial report");
    assert_eq!(v["tasks"]["picking"]["requested"], 100000);
    assert_eq!(v["tasks"]["picking"]["episodes"], n);
}
