//! The drawer's scripted demonstrator: grasp the handle from above, pull the drawer out
//! along the cabinet's normal, release and retreat.

use super::{HANDLE, PULL};
use crate::grasp::{down_pose, release_and_retreat, top_grasp};
use crate::script::{Script, Segment};
use crate::task::{TaskScene, facing_yaw};
use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// The demonstration for a built scene, with human-like variability from `rng`: a few mm
/// on the grasp, ±30 mrad of hand yaw, ±5 mm on the pull, segment durations ±20 %.
pub(super) fn script(scene: &TaskScene, rng: &mut ChaCha8Rng) -> Script {
    let frame = scene.props.frame;
    let mut jitter = |mm: f64| rng.random_range(-mm..=mm) * 1e-3;
    let handle = frame * Point3::from(Vector3::from(HANDLE));
    let out = frame.rotation * Vector3::x();
    let yaw = facing_yaw(&frame) + jitter(30.0);
    let grasp = handle.coords + Vector3::new(jitter(2.0), jitter(3.0), jitter(2.0));
    let above = grasp + Vector3::new(0.0, 0.0, 0.1);
    let pulled = grasp + out * (PULL + jitter(5.0));
    let retreat = pulled + Vector3::new(0.0, 0.0, 0.1);
    let mut dur = |base: f64| base * rng.random_range(0.8..=1.2);
    let mut segments = top_grasp(above, grasp, yaw, &mut dur);
    segments.push(Segment::Path {
        name: "pull".into(),
        poses: vec![down_pose(pulled, yaw)],
        duration: dur(2.5),
    });
    segments.extend(release_and_retreat(retreat, yaw, &mut dur));
    Script {
        q0: dpl_robots::panda::READY,
        width0: dpl_robots::panda::MAX_WIDTH,
        segments,
    }
}
