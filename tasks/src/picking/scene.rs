//! The picking scene: the cube on the table at the placement, free to move.

use super::{CENTER, CUBE_URDF, EDGE};
use crate::task::{Props, TaskScene, embedded_model, yawed};
use crate::{Placement, TaskError};

/// The cube resting on the table at `placement`, turned by its yaw.
pub(super) fn build(placement: &Placement, seed: u64) -> Result<TaskScene, TaskError> {
    let (mut world, panda) = TaskScene::base(seed)?;
    let frame = yawed(
        CENTER[0] + placement.dx,
        CENTER[1] + placement.dy,
        EDGE / 2.0,
        placement.yaw,
    );
    let model = embedded_model("cube.urdf", CUBE_URDF)?;
    let robot = TaskScene::insert_prop(&mut world, &model, frame, false)?;
    let object = robot.links.first().and_then(|l| l.body);
    Ok(TaskScene {
        world,
        panda,
        props: Props {
            robot,
            object,
            joint: None,
            frame,
            extra: Vec::new(),
        },
        placement: *placement,
    })
}
