//! The kinematic tree of a URDF robot: forward kinematics of every link, serial chains,
//! geometric Jacobians and static gravity torques, in `f64` on nalgebra.

use crate::KinematicsError;
use nalgebra::{Isometry3, Matrix3, Matrix6xX, Translation3, Unit, UnitQuaternion, Vector3};
use rapier3d_urdf::urdf_rs;

/// The type of a joint as far as the kinematics is concerned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, with limits.
    Revolute,
    /// Rotation about the axis, without limits.
    Continuous,
    /// Translation along the axis, with limits.
    Prismatic,
    /// No motion.
    Fixed,
    /// A multi-DoF joint (floating, planar, spherical): loaded into the physics, but not
    /// part of the serial-chain kinematics.
    Other(String),
}

impl JointKind {
    /// Whether the joint has exactly one degree of freedom.
    pub fn is_movable(&self) -> bool {
        matches!(self, Self::Revolute | Self::Continuous | Self::Prismatic)
    }

    /// The URDF name of the type.
    pub fn name(&self) -> &str {
        match self {
            Self::Revolute => "revolute",
            Self::Continuous => "continuous",
            Self::Prismatic => "prismatic",
            Self::Fixed => "fixed",
            Self::Other(name) => name,
        }
    }
}

/// Limits of a joint as read from `<limit>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad or m); `-inf` for continuous joints.
    pub lower: f64,
    /// Upper position limit; `+inf` for continuous joints.
    pub upper: f64,
    /// Largest effort (N·m or N); 0 when the URDF gives none.
    pub effort: f64,
    /// Largest speed (rad/s or m/s); 0 when the URDF gives none.
    pub velocity: f64,
}

impl JointLimits {
    /// Clamps a position into the limits.
    pub fn clamp(&self, q: f64) -> f64 {
        q.clamp(self.lower, self.upper)
    }
}

/// Mass properties of a link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkInertial {
    /// Mass in kg.
    pub mass: f64,
    /// Centre of mass in the link frame (m).
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, in the link frame rotated by the inertial origin.
    pub inertia: Matrix3<f64>,
}

/// One joint of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeJoint {
    /// Joint name.
    pub name: String,
    /// Its type.
    pub kind: JointKind,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// Pose of the joint frame in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position, effort and velocity limits.
    pub limits: JointLimits,
    /// Viscous damping from `<dynamics>` (N·m·s/rad or N·s/m), 0 when absent.
    pub damping: f64,
    /// Dry friction from `<dynamics>`, 0 when absent.
    pub friction: f64,
}

impl TreeJoint {
    /// Pose of the child link frame in the parent link frame at joint position `q`.
    pub fn transform(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Revolute | JointKind::Continuous => {
                self.origin * UnitQuaternion::from_axis_angle(&self.axis, q)
            }
            JointKind::Prismatic => self.origin * Translation3::from(self.axis.into_inner() * q),
            JointKind::Fixed | JointKind::Other(_) => self.origin,
        }
    }
}

/// One link of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeLink {
    /// Link name.
    pub name: String,
    /// The joint whose child this link is (`None` for the root).
    pub parent_joint: Option<usize>,
    /// Mass properties (`None` when the URDF gives no mass).
    pub inertial: Option<LinkInertial>,
    /// Number of `<visual>` elements.
    pub visuals: usize,
    /// Number of `<collision>` elements.
    pub collisions: usize,
}

/// A serial chain from the root to a frame: the joints crossed, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The tip link.
    pub tip: usize,
    /// The tip's name.
    pub tip_name: String,
    /// All joints from the root to the tip (fixed ones included), root first.
    pub joints: Vec<usize>,
    /// The movable joints among them, root first: the chain's degrees of freedom.
    pub movable: Vec<usize>,
}

impl Chain {
    /// Number of degrees of freedom.
    pub fn dof(&self) -> usize {
        self.movable.len()
    }
}

/// The kinematic tree of a robot.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicTree {
    /// Robot name.
    pub name: String,
    /// Links; their order is the URDF's.
    pub links: Vec<TreeLink>,
    /// Joints; their order is the URDF's.
    pub joints: Vec<TreeJoint>,
    /// Index of the root link.
    pub root: usize,
    /// Joint indices sorted so that a parent joint comes before its children.
    order: Vec<usize>,
}

/// A structural problem found while building a tree; [`crate::UrdfModel`] turns it into a
/// [`crate::UrdfError`] naming the file.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum TreeProblem {
    NoLinks,
    Duplicate(&'static str, String),
    UnknownLink {
        joint: String,
        role: &'static str,
        link: String,
    },
    NotATree(String),
    JointLimits {
        joint: String,
        lower: f64,
        upper: f64,
    },
    InvalidValue {
        element: &'static str,
        name: String,
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
}

pub(crate) fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pch, yaw] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pch, yaw),
    )
}

fn check_value(
    element: &'static str,
    name: &str,
    field: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), TreeProblem> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(TreeProblem::InvalidValue {
            element,
            name: name.to_string(),
            field,
            value,
            expected,
        })
    }
}

/// Every collision and visual shape of `link` has finite, non-negative dimensions and a
/// finite origin.
fn geometry(link: &urdf_rs::Link) -> Result<(), TreeProblem> {
    let n = &link.name;
    let shapes = link
        .collision
        .iter()
        .map(|c| (&c.geometry, &c.origin))
        .chain(link.visual.iter().map(|v| (&v.geometry, &v.origin)));
    for (g, origin) in shapes {
        for v in origin.xyz.0.iter().chain(&origin.rpy.0) {
            check_value("link", n, "shape origin", *v, true, "a finite number")?;
        }
        let size = "a finite size >= 0 m";
        match g {
            urdf_rs::Geometry::Box { size: s } => {
                for v in s.0 {
                    check_value("link", n, "box size", v, v >= 0.0, size)?;
                }
            }
            urdf_rs::Geometry::Cylinder { radius, length }
            | urdf_rs::Geometry::Capsule { radius, length } => {
                check_value("link", n, "radius", *radius, *radius >= 0.0, size)?;
                check_value("link", n, "length", *length, *length >= 0.0, size)?;
            }
            urdf_rs::Geometry::Sphere { radius } => {
                check_value("link", n, "radius", *radius, *radius >= 0.0, size)?;
            }
            urdf_rs::Geometry::Mesh { scale, .. } => {
                for v in scale.iter().flat_map(|s| s.0) {
                    check_value("link", n, "mesh scale", v, true, "a finite number")?;
                }
            }
        }
    }
    Ok(())
}

fn inertial(link: &urdf_rs::Link) -> Result<Option<LinkInertial>, TreeProblem> {
    let i = &link.inertial;
    let m = i.mass.value;
    let n = &link.name;
    check_value("link", n, "mass", m, m >= 0.0, "a mass >= 0 kg")?;
    let t = &i.inertia;
    for (field, v) in [("ixx", t.ixx), ("iyy", t.iyy), ("izz", t.izz)] {
        check_value("link", n, field, v, v >= 0.0, "a diagonal inertia >= 0")?;
    }
    for (field, v) in [("ixy", t.ixy), ("ixz", t.ixz), ("iyz", t.iyz)] {
        check_value("link", n, field, v, true, "a finite number")?;
    }
    if m == 0.0 {
        return Ok(None);
    }
    let origin = pose(&i.origin);
    let local = Matrix3::new(
        t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
    );
    let rot = origin.rotation.to_rotation_matrix();
    Ok(Some(LinkInertial {
        mass: m,
        com: origin.translation.vector,
        inertia: rot.matrix() * local * rot.matrix().transpose(),
    }))
}

/// The joint kind of a URDF joint type.
fn joint_kind(t: &urdf_rs::JointType) -> JointKind {
    match t {
        urdf_rs::JointType::Revolute => JointKind::Revolute,
        urdf_rs::JointType::Continuous => JointKind::Continuous,
        urdf_rs::JointType::Prismatic => JointKind::Prismatic,
        urdf_rs::JointType::Fixed => JointKind::Fixed,
        urdf_rs::JointType::Floating => JointKind::Other("floating".into()),
        urdf_rs::JointType::Planar => JointKind::Other("planar".into()),
        urdf_rs::JointType::Spherical => JointKind::Other("spherical".into()),
    }
}

/// A joint's validated limits: finite, effort and velocity ≥ 0, and lower ≤ upper for a
/// limited joint (an unlimited one spans ±∞).
fn joint_limits(j: &urdf_rs::Joint, kind: &JointKind) -> Result<JointLimits, TreeProblem> {
    let lim = &j.limit;
    for (field, v) in [("limit lower", lim.lower), ("limit upper", lim.upper)] {
        check_value("joint", &j.name, field, v, true, "a finite number")?;
    }
    let (effort, velocity) = (lim.effort, lim.velocity);
    check_value(
        "joint",
        &j.name,
        "limit effort",
        effort,
        effort >= 0.0,
        "an effort >= 0",
    )?;
    check_value(
        "joint",
        &j.name,
        "limit velocity",
        velocity,
        velocity >= 0.0,
        "a velocity >= 0",
    )?;
    if !matches!(kind, JointKind::Revolute | JointKind::Prismatic) {
        return Ok(JointLimits {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            effort,
            velocity,
        });
    }
    if lim.lower > lim.upper {
        return Err(TreeProblem::JointLimits {
            joint: j.name.clone(),
            lower: lim.lower,
            upper: lim.upper,
        });
    }
    Ok(JointLimits {
        lower: lim.lower,
        upper: lim.upper,
        effort,
        velocity,
    })
}

/// A joint's axis (a non-zero finite vector for a movable joint) and its dynamics
/// (damping and dry friction ≥ 0).
fn joint_axis_and_dynamics(
    j: &urdf_rs::Joint,
    kind: &JointKind,
) -> Result<(Unit<Vector3<f64>>, f64, f64), TreeProblem> {
    let a = Vector3::from(j.axis.xyz.0);
    if kind.is_movable() && !(a.iter().all(|v| v.is_finite()) && a.norm() > 1e-9) {
        return Err(TreeProblem::InvalidValue {
            element: "joint",
            name: j.name.clone(),
            field: "axis norm",
            value: a.norm(),
            expected: "a non-zero finite axis",
        });
    }
    let axis = Unit::try_new(a, 1e-12).unwrap_or(Vector3::x_axis());
    let (damping, friction) = j
        .dynamics
        .as_ref()
        .map_or((0.0, 0.0), |d| (d.damping, d.friction));
    let n = &j.name;
    check_value(
        "joint",
        n,
        "dynamics damping",
        damping,
        damping >= 0.0,
        "a damping >= 0",
    )?;
    check_value(
        "joint",
        n,
        "dynamics friction",
        friction,
        friction >= 0.0,
        "a friction >= 0",
    )?;
    Ok((axis, damping, friction))
}

/// The links of a URDF, validated, with an index by name (duplicates refused).
fn tree_links(
    robot: &urdf_rs::Robot,
) -> Result<(Vec<TreeLink>, std::collections::HashMap<&str, usize>), TreeProblem> {
    let mut index = std::collections::HashMap::new();
    let mut links = Vec::with_capacity(robot.links.len());
    for (i, l) in robot.links.iter().enumerate() {
        if index.insert(l.name.as_str(), i).is_some() {
            return Err(TreeProblem::Duplicate("link", l.name.clone()));
        }
        geometry(l)?;
        links.push(TreeLink {
            name: l.name.clone(),
            parent_joint: None,
            inertial: inertial(l)?,
            visuals: l.visual.len(),
            collisions: l.collision.len(),
        });
    }
    Ok((links, index))
}

/// The joints of a URDF, validated, each link given its parent joint (a link with two
/// parents, or a joint from a link to itself, refused).
fn tree_joints(
    robot: &urdf_rs::Robot,
    links: &mut [TreeLink],
    index: &std::collections::HashMap<&str, usize>,
) -> Result<Vec<TreeJoint>, TreeProblem> {
    let mut names = std::collections::HashSet::new();
    let mut joints = Vec::with_capacity(robot.joints.len());
    for (ji, j) in robot.joints.iter().enumerate() {
        if !names.insert(j.name.as_str()) {
            return Err(TreeProblem::Duplicate("joint", j.name.clone()));
        }
        let find = |role, link: &str| {
            index
                .get(link)
                .copied()
                .ok_or_else(|| TreeProblem::UnknownLink {
                    joint: j.name.clone(),
                    role,
                    link: link.to_string(),
                })
        };
        let parent = find("parent", &j.parent.link)?;
        let child = find("child", &j.child.link)?;
        if parent == child {
            return Err(TreeProblem::NotATree(format!(
                "joint `{}` connects link `{}` to itself",
                j.name, j.parent.link
            )));
        }
        if let Some(other) = links[child].parent_joint {
            return Err(TreeProblem::NotATree(format!(
                "link `{}` is the child of both `{}` and `{}`",
                j.child.link, robot.joints[other].name, j.name
            )));
        }
        links[child].parent_joint = Some(ji);
        let kind = joint_kind(&j.joint_type);
        let limits = joint_limits(j, &kind)?;
        let (axis, damping, friction) = joint_axis_and_dynamics(j, &kind)?;
        joints.push(TreeJoint {
            name: j.name.clone(),
            kind,
            parent,
            child,
            origin: pose(&j.origin),
            axis,
            limits,
            damping,
            friction,
        });
    }
    Ok(joints)
}

/// The one root link, and the joints in breadth-first order from it; a link not reached
/// sits on a loop.
fn root_and_order(
    links: &[TreeLink],
    joints: &[TreeJoint],
) -> Result<(usize, Vec<usize>), TreeProblem> {
    let roots: Vec<usize> = (0..links.len())
        .filter(|&i| links[i].parent_joint.is_none())
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(TreeProblem::NotATree(
                "every link has a parent (a loop)".into(),
            ));
        }
        many => {
            let names: Vec<_> = many.iter().map(|&i| links[i].name.as_str()).collect();
            return Err(TreeProblem::NotATree(format!(
                "{} root links ({}); a robot has exactly one",
                many.len(),
                names.join(", ")
            )));
        }
    };
    let mut order = Vec::with_capacity(joints.len());
    let mut frontier = vec![root];
    let mut reached = vec![false; links.len()];
    reached[root] = true;
    while let Some(link) = frontier.pop() {
        for (ji, j) in joints.iter().enumerate() {
            if j.parent == link && !reached[j.child] {
                reached[j.child] = true;
                order.push(ji);
                frontier.push(j.child);
            }
        }
    }
    if let Some(lost) = reached.iter().position(|r| !r) {
        return Err(TreeProblem::NotATree(format!(
            "link `{}` is not connected to the root `{}`",
            links[lost].name, links[root].name
        )));
    }
    Ok((root, order))
}

impl KinematicTree {
    /// Builds and validates the tree of a parsed URDF.
    pub(crate) fn build(robot: &urdf_rs::Robot) -> Result<Self, TreeProblem> {
        if robot.links.is_empty() {
            return Err(TreeProblem::NoLinks);
        }
        let (mut links, index) = tree_links(robot)?;
        let joints = tree_joints(robot, &mut links, &index)?;
        let (root, order) = root_and_order(&links, &joints)?;
        Ok(Self {
            name: robot.name.clone(),
            links,
            joints,
            root,
            order,
        })
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Index of a joint by name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Indices of the movable (one-DoF) joints in URDF order.
    pub fn movable_joints(&self) -> Vec<usize> {
        (0..self.joints.len())
            .filter(|&j| self.joints[j].kind.is_movable())
            .collect()
    }

    fn unknown_frame(&self, frame: &str) -> KinematicsError {
        KinematicsError::UnknownFrame {
            frame: frame.to_string(),
            available: self
                .links
                .iter()
                .map(|l| l.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        }
    }

    /// The serial chain from the root to link `frame`.
    pub fn chain_to(&self, frame: &str) -> Result<Chain, KinematicsError> {
        let tip = self
            .link_index(frame)
            .ok_or_else(|| self.unknown_frame(frame))?;
        let mut joints = Vec::new();
        let mut link = tip;
        while let Some(j) = self.links[link].parent_joint {
            joints.push(j);
            link = self.joints[j].parent;
        }
        joints.reverse();
        if let Some(&bad) = joints
            .iter()
            .find(|&&j| matches!(self.joints[j].kind, JointKind::Other(_)))
        {
            return Err(KinematicsError::UnsupportedJoint {
                joint: self.joints[bad].name.clone(),
                kind: self.joints[bad].kind.name().to_string(),
                frame: frame.to_string(),
            });
        }
        let movable = joints
            .iter()
            .copied()
            .filter(|&j| self.joints[j].kind.is_movable())
            .collect();
        Ok(Chain {
            tip,
            tip_name: frame.to_string(),
            joints,
            movable,
        })
    }

    /// The default tool frame: a link named `*tcp*` (the deepest one), otherwise the leaf
    /// link with the most movable joints above it (ties: the first in URDF order).
    pub fn default_tip(&self) -> &str {
        let depth = |mut link: usize| {
            let mut d = 0;
            while let Some(j) = self.links[link].parent_joint {
                d += usize::from(self.joints[j].kind.is_movable());
                link = self.joints[j].parent;
            }
            d
        };
        let is_leaf = |i: usize| !self.joints.iter().any(|j| j.parent == i);
        let pick = |candidates: Vec<usize>| candidates.into_iter().rev().max_by_key(|&i| depth(i));
        let tcp: Vec<usize> = (0..self.links.len())
            .filter(|&i| self.links[i].name.to_ascii_lowercase().contains("tcp"))
            .collect();
        let tip =
            pick(tcp).or_else(|| pick((0..self.links.len()).filter(|&i| is_leaf(i)).collect()));
        &self.links[tip.unwrap_or(self.root)].name
    }

    /// Checks the number of values, finiteness and limits of `q` for `chain`.
    pub fn check_chain_q(&self, chain: &Chain, q: &[f64]) -> Result<(), KinematicsError> {
        if q.len() != chain.dof() {
            return Err(KinematicsError::DofMismatch {
                expected: chain.dof(),
                got: q.len(),
                frame: chain.tip_name.clone(),
                joints: chain
                    .movable
                    .iter()
                    .map(|&j| self.joints[j].name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        for (&j, &v) in chain.movable.iter().zip(q) {
            let joint = &self.joints[j];
            if !v.is_finite() {
                return Err(KinematicsError::NotFinite {
                    joint: joint.name.clone(),
                    position: v,
                });
            }
            let l = joint.limits;
            let tol = 1e-9;
            if v < l.lower - tol || v > l.upper + tol {
                return Err(KinematicsError::OutOfLimit {
                    joint: joint.name.clone(),
                    position: v,
                    min: l.lower,
                    max: l.upper,
                });
            }
        }
        Ok(())
    }

    /// Pose of the chain's tip in the root frame (no limit check; see [`Self::check_chain_q`]).
    ///
    /// # Panics
    /// If `q.len() != chain.dof()`.
    pub fn chain_fk(&self, chain: &Chain, q: &[f64]) -> Isometry3<f64> {
        assert_eq!(
            q.len(),
            chain.dof(),
            "chain_fk: wrong number of joint values"
        );
        let mut pose = Isometry3::identity();
        let mut qi = q.iter();
        for &j in &chain.joints {
            let joint = &self.joints[j];
            let v = if joint.kind.is_movable() {
                qi.next().copied().unwrap_or(0.0)
            } else {
                0.0
            };
            pose *= joint.transform(v);
        }
        pose
    }

    /// Geometric Jacobian of the chain's tip in the root frame, 6 × dof: rows 0–2 the linear
    /// velocity of the tip origin, rows 3–5 the angular velocity.
    pub fn chain_jacobian(&self, chain: &Chain, q: &[f64]) -> Matrix6xX<f64> {
        assert_eq!(
            q.len(),
            chain.dof(),
            "chain_jacobian: wrong number of joint values"
        );
        let mut axes = Vec::with_capacity(chain.dof());
        let mut pose = Isometry3::identity();
        let mut qi = q.iter();
        for &j in &chain.joints {
            let joint = &self.joints[j];
            if joint.kind.is_movable() {
                let v = qi.next().copied().unwrap_or(0.0);
                let frame = pose * joint.origin;
                axes.push((
                    joint.kind.clone(),
                    frame.translation.vector,
                    frame.rotation * joint.axis.into_inner(),
                ));
                pose *= joint.transform(v);
            } else {
                pose *= joint.origin;
            }
        }
        let tip = pose.translation.vector;
        let mut jac = Matrix6xX::zeros(chain.dof());
        for (c, (kind, p, z)) in axes.into_iter().enumerate() {
            if kind == JointKind::Prismatic {
                jac.fixed_view_mut::<3, 1>(0, c).copy_from(&z);
            } else {
                jac.fixed_view_mut::<3, 1>(0, c)
                    .copy_from(&z.cross(&(tip - p)));
                jac.fixed_view_mut::<3, 1>(3, c).copy_from(&z);
            }
        }
        jac
    }

    /// Poses of every link in the root frame for joint positions `q` indexed by joint
    /// (entries of fixed joints are ignored).
    pub fn link_poses(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut poses = vec![Isometry3::identity(); self.links.len()];
        for &j in &self.order {
            let joint = &self.joints[j];
            let v = if joint.kind.is_movable() {
                q.get(j).copied().unwrap_or(0.0)
            } else {
                0.0
            };
            poses[joint.child] = poses[joint.parent] * joint.transform(v);
        }
        poses
    }

    /// The joint torques (forces for prismatic joints) that hold the robot still against
    /// `gravity` (m/s², root frame) at joint positions `q` indexed by joint: for joint `j`,
    /// `τ_j = −Σ_l m_l g · ∂c_l/∂q_j` over the links `l` below it. Zero for fixed joints.
    pub fn gravity_torques(&self, q: &[f64], gravity: Vector3<f64>) -> Vec<f64> {
        let poses = self.link_poses(q);
        let coms: Vec<Option<(f64, Vector3<f64>)>> = self
            .links
            .iter()
            .zip(&poses)
            .map(|(l, p)| {
                l.inertial
                    .map(|i| (i.mass, (p * nalgebra::Point3::from(i.com)).coords))
            })
            .collect();
        let mut tau = vec![0.0; self.joints.len()];
        for (j, joint) in self.joints.iter().enumerate() {
            if !joint.kind.is_movable() {
                continue;
            }
            let frame = poses[joint.parent] * joint.origin;
            let z = frame.rotation * joint.axis.into_inner();
            let p = frame.translation.vector;
            let mut t = 0.0;
            for (l, com) in coms.iter().enumerate() {
                let Some((m, c)) = com else { continue };
                if !self.is_below(l, joint.child) {
                    continue;
                }
                let dc = if joint.kind == JointKind::Prismatic {
                    z
                } else {
                    z.cross(&(c - p))
                };
                t -= m * gravity.dot(&dc);
            }
            tau[j] = t;
        }
        tau
    }

    /// Whether `link` is `ancestor` or lies below it.
    pub fn is_below(&self, mut link: usize, ancestor: usize) -> bool {
        loop {
            if link == ancestor {
                return true;
            }
            match self.links[link].parent_joint {
                Some(j) => link = self.joints[j].parent,
                None => return false,
            }
        }
    }

    /// Total mass of the robot.
    pub fn total_mass(&self) -> f64 {
        self.links
            .iter()
            .filter_map(|l| l.inertial.map(|i| i.mass))
            .sum()
    }
}
