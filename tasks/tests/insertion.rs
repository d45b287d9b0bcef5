//! The insertion task: the force-guided demonstrator on random placements, the same
//! demonstrations played without feeling, and the failure classes.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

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
