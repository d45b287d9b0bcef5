//! The grasp primitives the tasks' scripts share: a top-down TCP pose, the approach,
//! descent and closing of every top-down manipulation, and the release and retreat after
//! pulling a handle.

use crate::script::Segment;
use dpl_robots::panda::MAX_WIDTH;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// A TCP pose pointing straight down with the fingers closing along the direction at
/// `yaw` (rad) about the world z axis.
pub fn down_pose(xyz: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    // diag(1, -1, -1) is "tool down" at yaw 0 (the ready pose's orientation, whose fingers
    // close along the base y axis).
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    Isometry3::from_parts(
        Translation3::from(xyz),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * down,
    )
}

/// The common opening of every top-down manipulation: approach a point above the grasp,
/// pause, descend, close the gripper, pause. `dur` maps each nominal duration to the
/// demonstration's (human-like variation).
pub fn top_grasp(
    above: Vector3<f64>,
    grasp: Vector3<f64>,
    yaw: f64,
    dur: &mut dyn FnMut(f64) -> f64,
) -> Vec<Segment> {
    vec![
        Segment::Path {
            name: "approach".into(),
            poses: vec![down_pose(above, yaw)],
            duration: dur(1.6),
        },
        Segment::Pause { duration: dur(0.2) },
        Segment::Path {
            name: "pre-grasp".into(),
            poses: vec![down_pose(grasp, yaw)],
            duration: dur(1.0),
        },
        Segment::Gripper {
            width: 0.0,
            duration: dur(0.6),
        },
        Segment::Pause { duration: dur(0.3) },
    ]
}

/// The common ending of pulling a handle: open the gripper and retreat to `retreat`.
pub fn release_and_retreat(
    retreat: Vector3<f64>,
    yaw: f64,
    dur: &mut dyn FnMut(f64) -> f64,
) -> Vec<Segment> {
    vec![
        Segment::Gripper {
            width: MAX_WIDTH,
            duration: dur(0.5),
        },
        Segment::Path {
            name: "retreat".into(),
            poses: vec![down_pose(retreat, yaw)],
            duration: dur(0.8),
        },
    ]
}
