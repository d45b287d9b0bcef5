//! The door's scripted demonstrator: grasp the handle from above, swing it along its arc
//! about the hinge (the hand turning with the door), release and retreat.

use super::{Door, SWING};
use crate::grasp::{down_pose, release_and_retreat, top_grasp};
use crate::script::{Script, Segment};
use crate::task::{TaskScene, facing_yaw};
use nalgebra::{Isometry3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// The demonstration for a built scene, with human-like variability from `rng`: a few mm
/// on the grasp, ±30 mrad of hand yaw, ±40 mrad on the swing, durations ±20 %.
pub(super) fn script(scene: &TaskScene, rng: &mut ChaCha8Rng) -> Script {
    let frame = scene.props.frame;
    let mut jitter = |mm: f64| rng.random_range(-mm..=mm) * 1e-3;
    let yaw = facing_yaw(&frame) + jitter(30.0);
    let offset = Vector3::new(jitter(2.0), jitter(3.0), jitter(2.0));
    let grasp = Door::handle_at(&frame, 0.0).coords + offset;
    let above = grasp + Vector3::new(0.0, 0.0, 0.1);
    let swing = SWING + jitter(40.0);
    // The handle's arc about the hinge; the hand turns with the door.
    let arc: Vec<Isometry3<f64>> = (1..=12)
        .map(|k| {
            let a = swing * f64::from(k) / 12.0;
            down_pose(Door::handle_at(&frame, a).coords + offset, yaw + a)
        })
        .collect();
    let end = arc.last().map_or(grasp, |p| p.translation.vector);
    let retreat = end + Vector3::new(0.0, 0.0, 0.1);
    let mut dur = |base: f64| base * rng.random_range(0.8..=1.2);
    let mut segments = top_grasp(above, grasp, yaw, &mut dur);
    segments.push(Segment::Path {
        name: "swing".into(),
        poses: arc,
        duration: dur(3.0),
    });
    segments.extend(release_and_retreat(retreat, yaw + swing, &mut dur));
    Script {
        q0: dpl_robots::panda::READY,
        width0: dpl_robots::panda::MAX_WIDTH,
        segments,
    }
}
