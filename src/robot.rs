//! What `dpl robot` reports about a robot: its links and joints ([`info`]), the pose of a
//! frame at given joint positions ([`forward_kinematics`]), and the torques measured while
//! holding a pose ([`gravity`]).

use crate::Error;
use dpl_robots::hold::{HoldOptions, HoldResult, hold_pose};
use dpl_robots::{JointKind, KinematicTree, UrdfModel};
use serde::Serialize;

/// One link.
#[derive(Debug, Clone, Serialize)]
pub struct LinkInfo {
    /// Name.
    pub name: String,
    /// Mass (kg).
    pub mass: f64,
    /// Colliders inserted into the physics world.
    pub colliders: usize,
    /// `<visual>` elements.
    pub visuals: usize,
}

/// One joint.
#[derive(Debug, Clone, Serialize)]
pub struct JointInfo {
    /// Name.
    pub name: String,
    /// `revolute`, `prismatic`, `fixed`, …
    #[serde(rename = "type")]
    pub kind: String,
    /// Parent link.
    pub parent: String,
    /// Child link.
    pub child: String,
    /// Lower limit (rad or m), for a limited joint.
    pub lower: Option<f64>,
    /// Upper limit (rad or m), for a limited joint.
    pub upper: Option<f64>,
    /// Effort limit (N·m or N).
    pub effort: f64,
    /// Velocity limit (rad/s or m/s).
    pub velocity: f64,
}

/// `dpl robot info`.
#[derive(Debug, Clone, Serialize)]
pub struct RobotInfo {
    /// Robot name.
    pub name: String,
    /// Where the URDF came from.
    pub source: String,
    /// Sum of the link masses (kg).
    pub total_mass: f64,
    /// Movable joints.
    pub dof: usize,
    /// The default tool frame.
    pub tool_frame: String,
    /// Links in URDF order.
    pub links: Vec<LinkInfo>,
    /// Joints in URDF order.
    pub joints: Vec<JointInfo>,
}

/// The links and joints of `model`, after inserting it into a world (which loads every
/// mesh and fails on one that does not parse).
pub fn info(model: &UrdfModel) -> Result<RobotInfo, Error> {
    let tree = model.tree();
    let mut world = dpl_sim::WorldBuilder::new().build()?;
    let handle = model.insert(&mut world, &dpl_robots::InsertOptions::default())?;
    let links = tree
        .links
        .iter()
        .zip(&handle.links)
        .map(|(l, h)| LinkInfo {
            name: l.name.clone(),
            mass: l.inertial.map_or(0.0, |i| i.mass),
            colliders: h.colliders.len(),
            visuals: l.visuals,
        })
        .collect();
    let joints = tree
        .joints
        .iter()
        .map(|j| {
            let limited = matches!(j.kind, JointKind::Revolute | JointKind::Prismatic);
            JointInfo {
                name: j.name.clone(),
                kind: j.kind.name().to_string(),
                parent: tree.links[j.parent].name.clone(),
                child: tree.links[j.child].name.clone(),
                lower: limited.then_some(j.limits.lower),
                upper: limited.then_some(j.limits.upper),
                effort: j.limits.effort,
                velocity: j.limits.velocity,
            }
        })
        .collect();
    Ok(RobotInfo {
        name: tree.name.clone(),
        source: model.source().display().to_string(),
        total_mass: tree.total_mass(),
        dof: tree.movable_joints().len(),
        tool_frame: tree.default_tip().to_string(),
        links,
        joints,
    })
}

/// `dpl robot fk`: a frame's pose in the base frame.
#[derive(Debug, Clone, Serialize)]
pub struct FramePose {
    /// The frame.
    pub frame: String,
    /// Position (m).
    pub xyz: [f64; 3],
    /// Orientation as a unit quaternion (w, x, y, z).
    pub quat_wxyz: [f64; 4],
    /// Rotation matrix, rows.
    pub rotation: [[f64; 3]; 3],
}

/// The frame `frame` names: the tool frame when none is given, and `tcp` as its alias
/// unless the robot has a link of that name.
pub fn resolve_frame(tree: &KinematicTree, frame: Option<&str>) -> String {
    match frame {
        None => tree.default_tip().to_string(),
        Some("tcp") if tree.link_index("tcp").is_none() => tree.default_tip().to_string(),
        Some(f) => f.to_string(),
    }
}

/// The pose of `frame` ([`resolve_frame`]) at the joint positions `q` of its chain.
pub fn forward_kinematics(
    model: &UrdfModel,
    frame: Option<&str>,
    q: &[f64],
) -> Result<FramePose, Error> {
    let tree = model.tree();
    let frame = resolve_frame(tree, frame);
    let chain = tree.chain_to(&frame)?;
    tree.check_chain_q(&chain, q)?;
    let pose = tree.chain_fk(&chain, q);
    let t = pose.translation.vector;
    let r = pose.rotation;
    let m = r.to_rotation_matrix().into_inner();
    Ok(FramePose {
        frame,
        xyz: [t.x, t.y, t.z],
        quat_wxyz: [r.w, r.i, r.j, r.k],
        rotation: std::array::from_fn(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]),
    })
}

/// `dpl robot gravity`: simulates holding `q` (the chain to the tool frame) until still and
/// returns the measured torques.
pub fn gravity(model: &UrdfModel, q: &[f64]) -> Result<HoldResult, Error> {
    let tree = model.tree();
    let chain = tree.chain_to(tree.default_tip())?;
    hold_pose(model, &chain, q, &HoldOptions::default()).map_err(|e| Error::Run(e.to_string()))
}
