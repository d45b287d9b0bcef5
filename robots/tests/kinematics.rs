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

/// Franka's published Denavit–Hartenberg parameters of the Panda, in Craig's (modified)
/// convention: `(a, d, alpha)` per joint, θ = q. Source: Franka Control Interface
/// documentation, "Robot and interface specifications → Denavit–Hartenberg parameters"
/// (frankaemika.github.io/docs/control_parameters.html). The flange sits d = 0.107 m along
/// joint 7's z; the hand is turned −π/4 about the flange's z, and its tool centre point
/// (between the fingertips) is 0.1034 m further along z (Franka Hand datasheet).
const DH: [(f64, f64, f64); 7] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.316, std::f64::consts::FRAC_PI_2),
    (0.0825, 0.0, std::f64::consts::FRAC_PI_2),
    (-0.0825, 0.384, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.0, std::f64::consts::FRAC_PI_2),
    (0.088, 0.0, std::f64::consts::FRAC_PI_2),
];
const FLANGE_D: f64 = 0.107;
const TCP_D: f64 = 0.1034;

/// The TCP pose from the DH table: Π Rx(α) Tx(a) Rz(θ) Tz(d), then flange, hand, TCP.
/// The URDF describes the arm with joint origins instead; the two must agree.
fn dh_tcp(q: &[f64]) -> Isometry3<f64> {
    let mut t = Isometry3::identity();
    for ((a, d, alpha), theta) in DH.iter().zip(q) {
        t = t
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), *alpha)
            * Translation3::new(*a, 0.0, 0.0)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), *theta)
            * Translation3::new(0.0, 0.0, *d);
    }
    t * Translation3::new(0.0, 0.0, FLANGE_D)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_4)
        * Translation3::new(0.0, 0.0, TCP_D)
}

/// TCP positions at four configurations, computed from Franka's kinematics (the DH table
/// above; `dh_tcp` must reproduce them too), and the tool pointing straight down at the
/// ready pose.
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
        let dh = (dh_tcp(&q).translation.vector - Vector3::from(xyz)).norm();
        assert!(dh <= 1e-3, "the DH table gives {dh} m off at {q:?}");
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

/// The URDF's kinematics (joint origins) against Franka's DH parameters (a different
/// description of the same arm) at 100 random configurations within the joint limits.
#[test]
fn fk_matches_the_published_dh_parameters() {
    let tree = tree();
    let chain = tree.chain_to(panda::TCP_FRAME).unwrap();
    // Joint limits (rad), Franka's datasheet.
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
        let t = dh_tcp(&q);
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

/// Gravity torques from the tree at the ready pose equal the reference values: the static
/// torques of Gaz et al.'s identified dynamic model ("Dynamic Identification of the Franka
/// Emika Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based
/// Optimization", IEEE RA-L 4(4), 2019: the link masses and centres of mass it identifies,
/// with the Franka Hand's 0.73 kg), g = 9.81 m/s² along −z.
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
