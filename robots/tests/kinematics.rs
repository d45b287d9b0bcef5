//! Forward kinematics, Jacobian and IK of the Panda model.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use dpl_robots::{IkSolver, KinematicTree, panda};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn tree() -> KinematicTree {
    panda::model()
        .expect("embedded Panda URDF loads")
        .tree()
        .clone()
}

fn rot_err(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    (a * b.inverse()).angle()
}

/// The reference table of `panda-facts.md` (TCP position; orientation where given).
#[test]
fn fk_matches_reference_configurations() {
    let tree = tree();
    let chain = tree.chain_to(panda::TCP_FRAME).unwrap();
    let cases: [([f64; 7], [f64; 3]); 4] = [
        (panda::READY, [0.3069, 0.0, 0.4869]),
        (
            [0.0, 0.0, 0.0, -0.0698, 0.0, 0.0, 0.0],
            [0.1001, 0.0, 0.8218],
        ),
        (
            [0.5, -0.3, 0.2, -2.0, 0.1, 1.8, -0.4],
            [0.3572, 0.3314, 0.4879],
        ),
        (
            [-1.0, 0.6, -0.5, -1.2, 1.0, 2.5, 1.5],
            [0.2151, -0.8161, 0.4917],
        ),
    ];
    for (q, xyz) in cases {
        let pose = tree.chain_fk(&chain, &q);
        let err = (pose.translation.vector - Vector3::from(xyz)).norm();
        assert!(
            err <= 1e-3,
            "q = {q:?}: TCP {:?} vs {xyz:?} ({err} m)",
            pose.translation.vector
        );
    }
    // At the ready pose the tool points straight down: rotation diag(1, -1, -1).
    let ready = tree.chain_fk(&chain, &panda::READY);
    let down = UnitQuaternion::from_matrix(&Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)));
    assert!(
        rot_err(&ready.rotation, &down) <= 0.01,
        "{:?}",
        ready.rotation.to_rotation_matrix()
    );
    // The hand frame sits 0.1034 m above the TCP.
    let hand = tree.chain_fk(&tree.chain_to(panda::HAND_FRAME).unwrap(), &panda::READY);
    assert!((hand.translation.vector - Vector3::new(0.3069, 0.0, 0.5903)).norm() <= 1e-3);
}

/// A second FK written out by hand from the kinematics table (Rx/Rz products), compared
/// with the tree's FK at 100 random configurations.
#[test]
fn fk_matches_hand_multiplied_transforms() {
    let tree = tree();
    let chain = tree.chain_to(panda::TCP_FRAME).unwrap();
    let half_pi = std::f64::consts::FRAC_PI_2;
    // (xyz, roll) of joints 1..7; every joint rotates about its own z.
    let table: [([f64; 3], f64); 7] = [
        ([0.0, 0.0, 0.333], 0.0),
        ([0.0, 0.0, 0.0], -half_pi),
        ([0.0, -0.316, 0.0], half_pi),
        ([0.0825, 0.0, 0.0], half_pi),
        ([-0.0825, 0.384, 0.0], -half_pi),
        ([0.0, 0.0, 0.0], half_pi),
        ([0.088, 0.0, 0.0], half_pi),
    ];
    let limits = [
        (-2.8973, 2.8973),
        (-1.7628, 1.7628),
        (-2.8973, 2.8973),
        (-3.0718, -0.0698),
        (-2.8973, 2.8973),
        (-0.0175, 3.7525),
        (-2.8973, 2.8973),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..100 {
        let q: Vec<f64> = limits
            .iter()
            .map(|&(lo, hi)| rng.random_range(lo..hi))
            .collect();
        let mut t = Isometry3::identity();
        for (i, (xyz, roll)) in table.iter().enumerate() {
            t = t
                * Translation3::new(xyz[0], xyz[1], xyz[2])
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), *roll)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i]);
        }
        t = t
            * Translation3::new(0.0, 0.0, 0.107)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_4)
            * Translation3::new(0.0, 0.0, 0.1034);
        let fk = tree.chain_fk(&chain, &q);
        let dp = (fk.translation.vector - t.translation.vector).norm();
        let dr = rot_err(&fk.rotation, &t.rotation);
        assert!(dp < 1e-9 && dr < 1e-9, "q = {q:?}: {dp} m, {dr} rad");
    }
}

/// The geometric Jacobian equals finite differences of the FK.
#[test]
fn jacobian_matches_finite_differences() {
    let tree = tree();
    let chain = tree.chain_to(panda::TCP_FRAME).unwrap();
    let q = [0.3, -0.5, 0.2, -2.1, 0.4, 1.9, -0.3];
    let jac = tree.chain_jacobian(&chain, &q);
    let h = 1e-6;
    for c in 0..7 {
        let mut qp = q;
        qp[c] += h;
        let a = tree.chain_fk(&chain, &q);
        let b = tree.chain_fk(&chain, &qp);
        let lin = (b.translation.vector - a.translation.vector) / h;
        let ang = (b.rotation * a.rotation.inverse()).scaled_axis() / h;
        for r in 0..3 {
            assert!((jac[(r, c)] - lin[r]).abs() < 1e-5, "linear ({r},{c})");
            assert!((jac[(r + 3, c)] - ang[r]).abs() < 1e-5, "angular ({r},{c})");
        }
    }
}

/// 100 random reachable TCP poses are solved to <= 1 mm, <= 0.01 rad, within the limits.
#[test]
fn ik_round_trip_random_poses() {
    let tree = tree();
    let chain = tree.chain_to(panda::TCP_FRAME).unwrap();
    let limits: Vec<_> = chain
        .movable
        .iter()
        .map(|&j| tree.joints[j].limits)
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let solver = IkSolver::default();
    let mut total_restarts = 0;
    for n in 0..100 {
        let q_true: Vec<f64> = limits
            .iter()
            .map(|l| rng.random_range(l.lower..l.upper))
            .collect();
        let target = tree.chain_fk(&chain, &q_true);
        let sol = solver
            .solve(&tree, &chain, &target, &panda::READY)
            .unwrap_or_else(|e| panic!("pose {n} (q = {q_true:?}): {e}"));
        let reached = tree.chain_fk(&chain, &sol.q);
        let dp = (reached.translation.vector - target.translation.vector).norm();
        let dr = rot_err(&reached.rotation, &target.rotation);
        assert!(dp <= 1e-3 && dr <= 0.01, "pose {n}: {dp} m, {dr} rad");
        tree.check_chain_q(&chain, &sol.q)
            .expect("solution within limits");
        total_restarts += sol.restarts;
    }
    eprintln!("IK: 100 poses solved with {total_restarts} restarts in total");
}

/// An unreachable pose is reported as such, with the best error.
#[test]
fn ik_unreachable_pose_is_an_error() {
    let tree = tree();
    let chain = tree.chain_to(panda::TCP_FRAME).unwrap();
    let target = Isometry3::translation(2.0, 0.0, 0.5);
    let solver = IkSolver {
        restarts: 2,
        ..IkSolver::default()
    };
    let err = solver
        .solve(&tree, &chain, &target, &panda::READY)
        .unwrap_err();
    assert!(err.to_string().contains("did not converge"), "{err}");
}

/// Gravity torques from the tree at the ready pose equal the published values.
#[test]
fn gravity_torques_match_published_values() {
    let tree = tree();
    let mut q = vec![0.0; tree.joints.len()];
    for (name, v) in panda::ARM_JOINTS.iter().zip(panda::READY) {
        q[tree.joint_index(name).unwrap()] = v;
    }
    let tau = tree.gravity_torques(&q, Vector3::new(0.0, 0.0, -9.81));
    let arm: Vec<f64> = panda::ARM_JOINTS
        .iter()
        .map(|n| tau[tree.joint_index(n).unwrap()])
        .collect();
    let published = [0.0, -3.99, -0.64, 22.02, 0.63, 2.28, 0.0];
    for (i, (a, p)) in arm.iter().zip(published).enumerate() {
        assert!((a - p).abs() < 0.05, "joint {}: {a:.3} vs {p}", i + 1);
    }
}
