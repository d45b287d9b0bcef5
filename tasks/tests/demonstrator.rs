//! The scripted demonstrators through the contact physics: success on random placements,
//! success predicates on constructed failures, determinism, torque sensing of contact.

#![allow(clippy::unwrap_used, clippy::needless_range_loop)] // Tests unwrap: a failure is the assertion.

use dpl_tasks::{DemoOptions, Segment, Task, TaskScene, demos, run_demo, task};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn success_count(name: &str) -> usize {
    let t = task(name).unwrap();
    let placements = t.placements().unwrap().evaluation(36, 1, 1.0);
    placements
        .iter()
        .enumerate()
        .filter(|(i, p)| {
            let (o, _, _) = run_demo(
                t.as_ref(),
                p,
                demos::demo_seed(1, *i, 0),
                DemoOptions::default(),
            )
            .unwrap();
            o.success
        })
        .count()
}

#[test]
fn picking_demonstrator_succeeds_on_random_placements() {
    let n = success_count("picking");
    assert_eq!(n, 36, "picking: {n}/36");
}

#[test]
fn drawer_demonstrator_succeeds_on_random_placements() {
    let n = success_count("drawer");
    assert_eq!(n, 36, "drawer: {n}/36");
}

#[test]
fn door_demonstrator_succeeds_on_random_placements() {
    let n = success_count("door");
    assert_eq!(n, 36, "door: {n}/36");
}

/// Plays a script with some segments changed and returns the scene at the end.
fn play_modified(t: &dyn Task, change: impl Fn(&mut Vec<Segment>)) -> TaskScene {
    let p = t.placements().unwrap().teaching()[4];
    let mut scene = t.build(&p, 3).unwrap();
    let mut script = t.script(&scene, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    change(&mut script.segments);
    let tree = scene.panda.tree().clone();
    let chain = tree.chain_to(dpl_robots::panda::TCP_FRAME).unwrap();
    let traj = script.sample(t.name(), &tree, &chain, 0.02).unwrap();
    while scene.world.time() < traj.duration() + 0.3 {
        let (q, w) = traj.at(scene.world.time());
        scene.panda.command_joints(&q).unwrap();
        scene.panda.command_gripper(w).unwrap();
        scene.world.step_with(&mut scene.panda);
    }
    scene
}

#[test]
fn a_failed_grasp_is_a_failure() {
    let t = task("picking").unwrap();
    // The gripper never closes: the hand lifts without the cube.
    let scene = play_modified(t.as_ref(), |segs| {
        for s in segs.iter_mut() {
            if let Segment::Gripper { width, .. } = s {
                *width = dpl_robots::panda::MAX_WIDTH;
            }
        }
    });
    assert!(!t.success(&scene), "progress {}", t.progress(&scene));
    assert!(t.progress(&scene) < 0.01, "the cube stays on the table");
}

#[test]
fn a_half_open_drawer_and_a_barely_open_door_are_failures() {
    for (name, partial, full) in [("drawer", 0.1, 0.2), ("door", 0.1, 0.8)] {
        let t = task(name).unwrap();
        let p = t.placements().unwrap().teaching()[4];
        let mut scene = t.build(&p, 0).unwrap();
        let joint = scene.props.joint.clone().unwrap();
        let index = scene
            .props
            .robot
            .joints
            .iter()
            .position(|j| j.name == joint.name)
            .unwrap();
        scene
            .props
            .robot
            .set_positions(scene.world.physics_mut(), &[(index, partial)]);
        assert!((t.progress(&scene) - partial).abs() < 1e-4);
        assert!(
            !t.success(&scene),
            "{name} at {partial} must not count as open"
        );
        scene
            .props
            .robot
            .set_positions(scene.world.physics_mut(), &[(index, full)]);
        assert!(t.success(&scene), "{name} at {full} is open");
    }
}

#[test]
fn same_seed_same_trajectory_other_seed_other_trajectory() {
    let t = task("drawer").unwrap();
    let p = t.placements().unwrap().teaching()[0];
    let run = |seed| {
        run_demo(t.as_ref(), &p, seed, DemoOptions::default())
            .unwrap()
            .1
    };
    let a = run(5);
    let b = run(5);
    let bits = |r: &dpl_tasks::Recording| -> Vec<u32> {
        r.joints
            .iter()
            .chain(&r.torques)
            .flat_map(|v| v.map(f32::to_bits))
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    let c = run(6);
    assert_ne!(bits(&a), bits(&c));
}

/// Pulling the drawer loads the joints measurably more than the same motion in free air.
#[test]
fn torques_react_to_contact() {
    let t = task("drawer").unwrap();
    let p = t.placements().unwrap().teaching()[4];
    let (outcome, with_drawer, scene) =
        run_demo(t.as_ref(), &p, 2, DemoOptions::default()).unwrap();
    assert!(outcome.success);
    let script = t.script(&scene, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
    // The same commanded trajectory without the cabinet.
    let (mut world, mut panda) = TaskScene::base(2).unwrap();
    let tree = panda.tree().clone();
    let chain = tree.chain_to(dpl_robots::panda::TCP_FRAME).unwrap();
    let traj = script.sample("drawer", &tree, &chain, 0.02).unwrap();
    let mut free = Vec::new();
    while world.time() < traj.duration() {
        let (q, w) = traj.at(world.time());
        panda.command_joints(&q).unwrap();
        panda.command_gripper(w).unwrap();
        if world.step_with(&mut panda).sensor {
            free.push(panda.sensors().unwrap().torques);
        }
    }
    // Largest difference of the arm torques over the episode, joint by joint.
    let n = free.len().min(with_drawer.len());
    let mut max_diff = 0.0f64;
    for k in 0..n {
        for j in 0..7 {
            max_diff = max_diff.max((f64::from(with_drawer.torques[k + 1][j]) - free[k][j]).abs());
        }
    }
    assert!(
        max_diff > 5.0,
        "pulling the drawer changes a joint torque by only {max_diff:.2} N·m"
    );
}
