//! When the door is open, and when the hand holds its handle.

use super::{Door, OPEN_SUCCESS};
use crate::task::{TaskScene, holds};

/// Swung open at least [`OPEN_SUCCESS`].
pub(super) fn opened(scene: &TaskScene) -> bool {
    scene.joint_position() >= OPEN_SUCCESS
}

/// The gripper closed on the handle where the door's swing has taken it.
pub(super) fn holds_handle(scene: &TaskScene) -> bool {
    let handle = Door::handle_at(&scene.props.frame, scene.joint_position());
    holds(scene, &handle)
}
