//! The insertion task: the force-guided demonstrator on random placements, the same
//! demonstrations played without feeling, the failure classes, and the wrench written
//! into datasets.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

mod common;

use dpl_tasks::{DemoOptions, FailureKind, Outcome, Placement, demos, run_demo, task};

fn outcomes(force_feedback: bool) -> Vec<Outcome> {
    let t = task("insertion").unwrap();
    let placements = t.placements().unwrap().evaluation(36, 1, 1.0);
    placements
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let options = DemoOptions {
                force_feedback,
                ..DemoOptions::default()
            };
            run_demo(t.as_ref(), p, demos::demo_seed(1, i, 0), options)
                .unwrap()
                .0
        })
        .collect()
}

fn summary(o: &[Outcome]) -> String {
    o.iter()
        .map(|o| {
            format!(
                "{}:{:.4}:{:.1}",
                o.failure.map_or("ok".to_string(), |f| f.to_string()),
                o.progress,
                o.duration
            )
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// With the wrist sensor the demonstrator inserts the peg on at least 35 of 36 random
/// placements; played open loop (the same plans, the same believed hole positions) it
/// succeeds measurably less often: at least 8 fewer (Fisher's exact test on 36 vs 28 of
/// 36 gives p ≈ 0.005).
#[test]
fn the_demonstrator_needs_the_force_sensor() {
    let guided = outcomes(true);
    let blind = outcomes(false);
    let ok = |o: &[Outcome]| o.iter().filter(|o| o.success).count();
    let (g, b) = (ok(&guided), ok(&blind));
    eprintln!("guided {g}/36: {}", summary(&guided));
    eprintln!("blind {b}/36: {}", summary(&blind));
    assert!(g >= 35, "guided: {g}/36");
    assert!(b + 8 <= g, "blind {b}/36 against guided {g}/36");
    for o in &blind {
        if let Some(f) = o.failure {
            assert!(
                matches!(
                    f,
                    FailureKind::Jammed | FailureKind::MissedHole | FailureKind::DroppedPeg
                ),
                "insertion's own failure classes, not {f}"
            );
        }
    }
}

/// A peg that never comes near the hole is a missed hole; one let go of is dropped.
#[test]
fn failures_are_classified() {
    let t = task("insertion").unwrap();
    let p = Placement::centre();
    // The gripper closed on the peg at the start, the arm still: the peg stays above the
    // jig.
    let mut scene = t.build(&p, 5).unwrap();
    scene.panda.command_gripper(0.0).unwrap();
    let mut monitor = dpl_tasks::EpisodeMonitor::default();
    for _ in 0..200 {
        scene.world.step_with(&mut scene.panda);
        monitor.observe(t.as_ref(), &scene);
    }
    assert!(!t.success(&scene));
    assert_eq!(monitor.classify(t.as_ref()), FailureKind::MissedHole);
    // Opening the gripper lets the peg fall.
    scene.panda.command_gripper(0.08).unwrap();
    for _ in 0..500 {
        scene.world.step_with(&mut scene.panda);
        monitor.observe(t.as_ref(), &scene);
    }
    assert!(!t.engaged(&scene));
    assert_eq!(monitor.classify(t.as_ref()), FailureKind::DroppedPeg);
}

/// An insertion dataset carries the wrist wrench: `wrench.npy` [N, T, 6] at both rates
/// and its bounds file, read back through the validating reader; the push it records is
/// the guided insertion's (a few newtons down the tool axis, never the 30 N limit).
#[test]
fn datasets_carry_the_wrench() {
    use dpl_tasks::Split;
    use dpl_tasks::dataset::{LOW_DIM, read_dataset, read_split};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("insertion");
    common::write_demos(&dir, "insertion", 2, 2, 16);
    let train = read_split(&dir, Split::Train).unwrap();
    let m = &train.manifest;
    assert_eq!(train.wrench.len(), m.sequences * m.steps * 6);
    // fz along the tool axis (index 2): the hand pushes the peg down into the jig.
    let fz = train.wrench.chunks_exact(6).map(|w| w[2]);
    let peak = fz.fold(f32::NEG_INFINITY, f32::max);
    assert!(peak > 1.0 && peak < 30.0, "peak push {peak} N");
    let (_, splits) = read_dataset(&dir).unwrap();
    assert!(LOW_DIM.contains(&"wrench"));
    let (shape, _) = splits[0].floats("wrench_50hz").unwrap();
    assert_eq!(shape, [m.sequences, m.steps_50hz, 6]);
    let bounds = dpl_tasks::npy::read(&dir.join("wrench_bounds.npy")).unwrap();
    assert_eq!(bounds.shape, vec![2, 6]);
}
