//! How deep the peg is in the hole, and whether the hand still holds it.

use super::{CHAMFER, HOLE_RADIUS, JIG_HEIGHT, PEG_LENGTH, PEG_RADIUS};
use crate::task::TaskScene;
use nalgebra::Vector3;

/// The peg's lower end (world) and its axis pointing up, from its pose.
pub(super) fn peg_ends(scene: &TaskScene) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let pose = scene.props.object.and_then(|b| scene.body_pose(b))?;
    let mut axis = pose.rotation * Vector3::z();
    if axis.z < 0.0 {
        axis = -axis;
    }
    Some((pose.translation.vector - axis * (PEG_LENGTH / 2.0), axis))
}

/// The peg's lower end: its depth below the jig's top (m; negative above it) and its
/// horizontal distance from the hole's axis (m).
pub(super) fn depth_and_offset(scene: &TaskScene) -> (f64, f64) {
    let Some((bottom, _)) = peg_ends(scene) else {
        return (f64::NAN, f64::NAN);
    };
    let hole = scene.props.frame.translation.vector;
    let top = hole.z + JIG_HEIGHT;
    (top - bottom.z, (bottom - hole).xy().norm())
}

/// Insertion depth: how far the peg's lower end is below the jig's top while it is over
/// the chamfer or in the hole; elsewhere at most 0 (its height above the top, negated), so
/// a peg dropped beside the jig makes no progress.
pub(super) fn progress(scene: &TaskScene) -> f64 {
    let (depth, offset) = depth_and_offset(scene);
    if offset < HOLE_RADIUS + CHAMFER {
        depth
    } else {
        depth.min(0.0)
    }
}

/// The tool centre point on the peg's axis (within 5 mm of it, between its ends): the
/// peg is between the fingers.
pub(super) fn held(scene: &TaskScene) -> bool {
    let Some((bottom, axis)) = peg_ends(scene) else {
        return false;
    };
    let tcp = scene.panda.tcp_pose().translation.vector;
    let along = (tcp - bottom).dot(&axis);
    let off = ((tcp - bottom) - axis * along).norm();
    (0.0..=PEG_LENGTH).contains(&along) && off < PEG_RADIUS * 0.5
}
