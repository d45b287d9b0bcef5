//! When the drawer is open, and when the hand holds its handle.

use super::{HANDLE, OPEN_SUCCESS};
use crate::task::{TaskScene, holds};
use nalgebra::{Point3, Vector3};

/// Pulled out at least [`OPEN_SUCCESS`].
pub(super) fn opened(scene: &TaskScene) -> bool {
    scene.joint_position() >= OPEN_SUCCESS
}

/// The gripper closed on the handle where the drawer's travel has taken it.
pub(super) fn holds_handle(scene: &TaskScene) -> bool {
    let travel = scene.joint_position();
    let handle = Vector3::new(HANDLE[0] + travel, HANDLE[1], HANDLE[2]);
    holds(scene, &(scene.props.frame * Point3::from(handle)))
}
