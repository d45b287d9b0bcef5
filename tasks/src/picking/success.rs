//! How high the cube is, and whether it is between the fingers.

use super::EDGE;
use crate::task::{ENGAGE_DISTANCE, TaskScene};
use nalgebra::Vector3;

/// The cube's lift above the table (m): its centre's height less half its edge.
pub(super) fn lift(scene: &TaskScene) -> f64 {
    scene.object_pose()[2] - EDGE / 2.0
}

/// The cube's centre within [`ENGAGE_DISTANCE`] of the TCP.
pub(super) fn between_fingers(scene: &TaskScene) -> bool {
    let s = scene.object_pose();
    let cube = Vector3::new(s[0], s[1], s[2]);
    let tcp = scene.panda.tcp_pose().translation.vector;
    (cube - tcp).norm() < ENGAGE_DISTANCE
}
