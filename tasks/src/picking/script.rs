//! The picking demonstrator: square the hand to the cube's faces, grasp it from above,
//! lift it and hold.

use crate::grasp::{down_pose, top_grasp};
use crate::script::{Script, Segment};
use crate::task::TaskScene;
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// The demonstration for a built scene, with human-like variability from `rng`: a few mm
/// on the grasp and the lift, ±50 mrad of hand yaw, durations ±20 %.
pub(super) fn script(scene: &TaskScene, rng: &mut ChaCha8Rng) -> Script {
    let cube = scene.props.frame.translation.vector;
    let mut jitter = |mm: f64| rng.random_range(-mm..=mm) * 1e-3;
    // Square to the nearest pair of faces (the cube is symmetric by quarter turns), then
    // ±0.05 rad of human-like error.
    let faces = {
        let q = std::f64::consts::FRAC_PI_2;
        let a = scene.props.frame.rotation.euler_angles().2;
        a - (a / q).round() * q
    };
    let yaw = faces + jitter(50.0);
    let grasp = Vector3::new(
        cube.x + jitter(3.0),
        cube.y + jitter(3.0),
        cube.z + jitter(2.0),
    );
    let above = grasp + Vector3::new(0.0, 0.0, 0.12);
    let lifted = grasp + Vector3::new(jitter(5.0), jitter(5.0), 0.16);
    let mut dur = |base: f64| base * rng.random_range(0.8..=1.2);
    let mut segments = top_grasp(above, grasp, yaw, &mut dur);
    segments.extend([
        Segment::Path {
            name: "lift".into(),
            poses: vec![down_pose(lifted, yaw)],
            duration: dur(1.4),
        },
        Segment::Pause { duration: dur(0.5) },
    ]);
    Script {
        q0: dpl_robots::panda::READY,
        width0: dpl_robots::panda::MAX_WIDTH,
        segments,
    }
}
