//! The door's scene: the door in its frame facing the robot, its front at the placement.

use super::{CENTER, DOOR_URDF};
use crate::task::{TaskScene, articulated_scene};
use crate::{Placement, TaskError};

/// The door at `placement`, on its `door_hinge` joint.
pub(super) fn build(placement: &Placement, seed: u64) -> Result<TaskScene, TaskError> {
    articulated_scene(
        placement,
        seed,
        CENTER,
        ("door.urdf", DOOR_URDF),
        "door_hinge",
    )
}
