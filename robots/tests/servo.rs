//! The Panda in Rapier: holding a pose under gravity, torque sensing, trajectory tracking,
//! determinism.

#![allow(clippy::unwrap_used, clippy::needless_range_loop)] // Tests unwrap: a failure is the assertion.

use dpl_robots::panda::{self, Panda, PandaConfig};
use dpl_sim::{World, WorldBuilder};
use nalgebra::Vector3;

fn spawn(q0: &[f64; 7]) -> (World, Panda) {
    let mut world = WorldBuilder::new().build().unwrap();
    let model = panda::model().unwrap();
    let panda = Panda::spawn(&mut world, &model, &PandaConfig::default(), q0, 0.04).unwrap();
    (world, panda)
}

fn gravity_arm_torques(panda: &Panda, q: &[f64; 7], width: f64) -> [f64; 7] {
    let tree = panda.tree();
    let mut all = vec![0.0; tree.joints.len()];
    for (name, v) in panda::ARM_JOINTS.iter().zip(q) {
        all[tree.joint_index(name).unwrap()] = *v;
    }
    for name in panda::FINGER_JOINTS {
        all[tree.joint_index(name).unwrap()] = width / 2.0;
    }
    let tau = tree.gravity_torques(&all, Vector3::new(0.0, 0.0, -9.81));
    std::array::from_fn(|i| tau[tree.joint_index(panda::ARM_JOINTS[i]).unwrap()])
}

/// Spawned at the ready pose the measured joints are the ready pose (the q = 0 start of
/// Rapier multibodies is displaced properly), and the bodies are where the FK says.
#[test]
fn spawn_applies_the_start_configuration() {
    let (world, panda) = spawn(&panda::READY);
    let m = panda.measured();
    for i in 0..7 {
        assert!(
            (m[i] - panda::READY[i]).abs() < 1e-5,
            "joint {}: {}",
            i + 1,
            m[i]
        );
    }
    assert!((m[7] - 0.04).abs() < 1e-6);
    let hand = panda.robot().link(panda::HAND_FRAME).unwrap().body.unwrap();
    let p = world.physics().bodies[hand].translation();
    assert!(
        (p.x - 0.3069).abs() < 1e-3 && p.y.abs() < 1e-3 && (p.z - 0.5903).abs() < 1e-3,
        "{p:?}"
    );
}

/// Hold the ready pose for 5 s: drift <= 0.01 rad on every joint, and the sensed torques
/// equal the gravity torques within 5 % on joints 2 and 4.
#[test]
fn holds_ready_pose_and_senses_gravity_torques() {
    let (mut world, mut panda) = spawn(&panda::READY);
    let steps = (5.0 / world.dt()).round() as usize;
    let mut max_drift = [0.0f64; 7];
    for _ in 0..steps {
        world.step_with(&mut panda);
        let m = panda.measured();
        for i in 0..7 {
            max_drift[i] = max_drift[i].max((m[i] - panda::READY[i]).abs());
        }
    }
    for (i, d) in max_drift.iter().enumerate() {
        assert!(*d <= 0.01, "joint {} drifted {d} rad", i + 1);
    }
    let sensed = panda.sensors().expect("a sensor sample").torques;
    let m = panda.measured();
    let expected = gravity_arm_torques(&panda, &std::array::from_fn(|i| m[i]), m[7]);
    eprintln!("drift {max_drift:?}\nsensed   {sensed:?}\nexpected {expected:?}");
    for i in [1usize, 3] {
        let rel = (sensed[i] - expected[i]).abs() / expected[i].abs();
        assert!(
            rel <= 0.05,
            "joint {}: sensed {} vs gravity {} ({:.1} %)",
            i + 1,
            sensed[i],
            expected[i],
            rel * 100.0
        );
    }
    for i in 0..7 {
        assert!(
            (sensed[i] - expected[i]).abs() < 0.5,
            "joint {}: {} vs {}",
            i + 1,
            sensed[i],
            expected[i]
        );
    }
}

/// Track a minimum-jerk joint trajectory from the ready pose to another pose in 2 s.
#[test]
fn tracks_minimum_jerk_trajectory() {
    let (mut world, mut panda) = spawn(&panda::READY);
    let goal = [0.4, -0.2, -0.3, -2.0, 0.3, 1.9, 0.2];
    let duration = 2.0;
    let steps = (duration / world.dt()).round() as usize;
    let mut sum_sq = 0.0;
    let mut n = 0usize;
    let mut max_err = 0.0f64;
    for k in 1..=steps + 250 {
        let t = (k as f64 * world.dt() / duration).min(1.0);
        let s = 10.0 * t.powi(3) - 15.0 * t.powi(4) + 6.0 * t.powi(5);
        let q: [f64; 7] =
            std::array::from_fn(|i| panda::READY[i] + s * (goal[i] - panda::READY[i]));
        panda.command_joints(&q).unwrap();
        world.step_with(&mut panda);
        let m = panda.measured();
        for i in 0..7 {
            let e = m[i] - q[i];
            sum_sq += e * e;
            max_err = max_err.max(e.abs());
            n += 1;
        }
    }
    let rms = (sum_sq / n as f64).sqrt();
    eprintln!("min-jerk tracking: RMS {rms:.5} rad, max {max_err:.5} rad");
    assert!(rms < 0.01, "RMS tracking error {rms} rad");
    assert!(max_err < 0.03, "max tracking error {max_err} rad");
    let m = panda.measured();
    for i in 0..7 {
        assert!(
            (m[i] - goal[i]).abs() < 0.01,
            "final joint {}: {} vs {}",
            i + 1,
            m[i],
            goal[i]
        );
    }
}

/// The servo honours the velocity limits: a far target is approached at <= the limit.
#[test]
fn velocity_limit_is_honoured() {
    let (mut world, mut panda) = spawn(&panda::READY);
    let mut goal = panda::READY;
    goal[0] = 2.0;
    panda.command_joints(&goal).unwrap();
    let mut max_v = 0.0f64;
    for _ in 0..500 {
        world.step_with(&mut panda);
        max_v = max_v.max(panda.velocities()[0].abs());
    }
    assert!(max_v <= 2.175 * 1.05, "joint 1 reached {max_v} rad/s");
    assert!(
        max_v > 1.5,
        "joint 1 should move near its limit, got {max_v}"
    );
}

/// The same scene stepped 2,000 times twice gives bit-identical joint states.
#[test]
fn stepping_is_bitwise_deterministic() {
    let run = || {
        let (mut world, mut panda) = spawn(&panda::READY);
        let cube = dpl_sim::scene::BoxBuilder::cube(0.05, 0.1)
            .position([0.45, 0.0, 0.025])
            .build(&mut world);
        dpl_sim::scene::TableBuilder::new().build(&mut world);
        let mut goal = panda::READY;
        goal[1] = -0.4;
        goal[3] = -2.2;
        panda.command_joints(&goal).unwrap();
        for _ in 0..2000 {
            world.step_with(&mut panda);
        }
        let mut bits: Vec<u64> = panda.measured().iter().map(|v| v.to_bits()).collect();
        bits.extend(panda.velocities().iter().map(|v| v.to_bits()));
        let p = world.physics().bodies[cube.0].translation();
        bits.extend([p.x, p.y, p.z].iter().map(|v| u64::from(v.to_bits())));
        bits
    };
    assert_eq!(run(), run());
}
