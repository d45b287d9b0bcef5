//! The drawer's scene: the cabinet facing the robot, its front at the placement.

use super::{CABINET_URDF, CENTER};
use crate::task::{TaskScene, articulated_scene};
use crate::{Placement, TaskError};

/// The cabinet at `placement`, its drawer on the `drawer_slide` joint.
pub(super) fn build(placement: &Placement, seed: u64) -> Result<TaskScene, TaskError> {
    articulated_scene(
        placement,
        seed,
        CENTER,
        ("cabinet.urdf", CABINET_URDF),
        "drawer_slide",
    )
}
