//! Inserting a validated [`UrdfModel`] into a [`World`] as a fixed-base Rapier multibody.

use crate::tree::{JointKind, JointLimits};
use crate::{UrdfError, UrdfModel};
use dpl_sim::World;
use dpl_sim::rapier3d::prelude::*;
use nalgebra::Isometry3;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot, UrdfVisual, urdf_rs};

/// Which contacts between links of the same robot are simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SelfCollision {
    /// Links sharing a joint never collide; other pairs do (default).
    #[default]
    AdjacentOff,
    /// No contact between any two links of the robot.
    AllOff,
}

/// How a robot is put into the world.
#[derive(Debug, Clone, PartialEq)]
pub struct InsertOptions {
    /// Pose of the root link in the world.
    pub base_pose: Isometry3<f64>,
    /// Self-collision policy.
    pub self_collision: SelfCollision,
    /// Coulomb friction of every robot collider.
    pub friction: f64,
    /// Apply `<dynamics damping friction>` of the URDF to the joints (rapier3d-urdf ignores it).
    pub apply_urdf_dynamics: bool,
    /// Fix the root link to the world (robots, furniture); `false` for free objects.
    pub fixed_base: bool,
}

impl Default for InsertOptions {
    fn default() -> Self {
        Self {
            base_pose: Isometry3::identity(),
            self_collision: SelfCollision::AdjacentOff,
            friction: 1.0,
            apply_urdf_dynamics: true,
            fixed_base: true,
        }
    }
}

/// A link of an inserted robot.
#[derive(Debug, Clone)]
pub struct LinkHandle {
    /// Link name.
    pub name: String,
    /// Index in the [`crate::KinematicTree`].
    pub tree_index: usize,
    /// The rigid body that carries it (a link merged away by the loader — an empty frame —
    /// has none).
    pub body: Option<RigidBodyHandle>,
    /// Its colliders, each with the triangle mesh to draw when the collider is a proxy.
    pub colliders: Vec<(ColliderHandle, Option<UrdfVisual>)>,
}

/// A movable joint of an inserted robot.
#[derive(Debug, Clone)]
pub struct JointHandle {
    /// Joint name.
    pub name: String,
    /// Index in the [`crate::KinematicTree`].
    pub tree_index: usize,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// Limits from the URDF.
    pub limits: JointLimits,
    /// The multibody joint.
    pub handle: MultibodyJointHandle,
}

impl JointHandle {
    /// The Rapier axis the joint moves along.
    pub fn axis(&self) -> JointAxis {
        if self.kind == JointKind::Prismatic {
            JointAxis::LinX
        } else {
            JointAxis::AngX
        }
    }

    fn coord_index(&self) -> usize {
        if self.kind == JointKind::Prismatic {
            0
        } else {
            3
        }
    }

    /// The joint's dry friction (N or N·m; the URDF `<dynamics friction>` once applied).
    pub fn friction(&self, physics: &PhysicsWorld) -> f64 {
        physics
            .multibody_joints
            .get(self.handle)
            .and_then(|(mb, id)| Some(mb.frictions()[mb.link(id)?.assembly_id()] as f64))
            .unwrap_or(f64::NAN)
    }

    /// Sets the joint's dry friction (N or N·m, >= 0).
    pub fn set_friction(&self, physics: &mut PhysicsWorld, friction: f64) {
        if let Some((mb, id)) = physics.multibody_joints.get_mut(self.handle)
            && let Some(dof) = mb.link(id).map(|l| l.assembly_id())
        {
            mb.frictions_mut()[dof] = friction as Real;
        }
    }

    /// Position and velocity of the joint.
    pub fn state(&self, physics: &PhysicsWorld) -> (f64, f64) {
        match physics.multibody_joints.get(self.handle) {
            Some((mb, id)) => {
                let link = mb.link(id).unwrap_or_else(|| mb.root());
                let q = link.joint().coords()[self.coord_index()] as f64;
                let v = mb.generalized_velocity()[link.assembly_id()] as f64;
                (q, v)
            }
            None => (f64::NAN, f64::NAN),
        }
    }
}

/// A robot in a world: its links, movable joints and the multibody they form.
#[derive(Debug, Clone)]
pub struct RobotHandle {
    /// Robot name.
    pub name: String,
    /// All links, in URDF order.
    pub links: Vec<LinkHandle>,
    /// Movable joints, in URDF order.
    pub joints: Vec<JointHandle>,
}

impl RobotHandle {
    /// A movable joint by name.
    pub fn joint(&self, name: &str) -> Option<&JointHandle> {
        self.joints.iter().find(|j| j.name == name)
    }

    /// A link by name.
    pub fn link(&self, name: &str) -> Option<&LinkHandle> {
        self.links.iter().find(|l| l.name == name)
    }

    /// Positions of all movable joints.
    pub fn positions(&self, physics: &PhysicsWorld) -> Vec<f64> {
        self.joints.iter().map(|j| j.state(physics).0).collect()
    }

    /// Multiplies the mass and rotational inertia of every link body by `factor` (> 0),
    /// keeping each centre of mass: the URDF inertials scaled, e.g. for domain
    /// randomisation. Call it before the first step.
    pub fn scale_mass(&self, physics: &mut PhysicsWorld, factor: f64) {
        let PhysicsWorld {
            bodies, colliders, ..
        } = physics;
        for body in self.links.iter().filter_map(|l| l.body) {
            if let Some(b) = bodies.get_mut(body) {
                // The mass properties are only computed at the first step: compute them now.
                b.recompute_mass_properties_from_colliders(colliders);
                let mut props = b.mass_properties().local_mprops;
                props.inv_mass /= factor as Real;
                props.inv_principal_inertia /= factor as Real;
                b.set_additional_mass_properties(props, true);
                b.recompute_mass_properties_from_colliders(colliders);
            }
        }
    }

    /// Multiplies the Coulomb friction coefficient of every collider of the robot by
    /// `factor` (>= 0).
    pub fn scale_contact_friction(&self, physics: &mut PhysicsWorld, factor: f64) {
        for (handle, _) in self.links.iter().flat_map(|l| &l.colliders) {
            if let Some(c) = physics.colliders.get_mut(*handle) {
                c.set_friction(c.friction() * factor as Real);
            }
        }
    }

    /// Sets joint positions (joint index into [`Self::joints`], value) and zeroes the
    /// robot's velocities; link bodies are moved to match (Rapier starts multibodies at
    /// q = 0 and `apply_displacements` alone does not move the bodies).
    pub fn set_positions(&self, physics: &mut PhysicsWorld, values: &[(usize, f64)]) {
        let Some(first) = self.joints.first() else {
            return;
        };
        let PhysicsWorld {
            bodies,
            multibody_joints,
            ..
        } = physics;
        let targets: Vec<(usize, usize, f64)> = values
            .iter()
            .filter_map(|&(j, value)| {
                let joint = self.joints.get(j)?;
                let (_, link_id) = multibody_joints.get(joint.handle)?;
                Some((link_id, joint.coord_index(), value))
            })
            .collect();
        let Some((mb, _)) = multibody_joints.get_mut(first.handle) else {
            return;
        };
        for (link_id, coord, value) in targets {
            if let Some(link) = mb.link_mut(link_id) {
                let current = link.joint.coords()[coord];
                link.joint.apply_displacement(&[value as Real - current]);
            }
        }
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, true);
        for l in &self.links {
            if let Some(body) = l.body.and_then(|b| bodies.get_mut(b)) {
                body.set_linvel(Vector::ZERO, true);
                body.set_angvel(Vector::ZERO, true);
            }
        }
    }
}

impl UrdfModel {
    /// Inserts the robot into `world` as a multibody (fixed base unless
    /// [`InsertOptions::fixed_base`] is off) and returns its handles.
    ///
    /// Mesh colliders become convex hulls (robust for any third-party mesh; the triangle
    /// mesh is kept as the visual). A mesh that exists but cannot be parsed is an error,
    /// not a silently missing collider.
    pub fn insert(
        &self,
        world: &mut World,
        options: &InsertOptions,
    ) -> Result<RobotHandle, UrdfError> {
        let loader_options = UrdfLoaderOptions {
            create_colliders_from_collision_shapes: true,
            create_colliders_from_visual_shapes: false,
            apply_imported_mass_props: true,
            enable_joint_collisions: false,
            make_roots_fixed: options.fixed_base,
            trimesh_flags: TriMeshFlags::MERGE_DUPLICATE_VERTICES
                | TriMeshFlags::DELETE_DEGENERATE_TRIANGLES,
            mesh_converter: Some(MeshConverter::ConvexHull),
            shift: to_pose(&options.base_pose),
            collider_blueprint: ColliderBuilder::default()
                .density(0.0)
                .friction(options.friction as Real),
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..UrdfLoaderOptions::default()
        };
        let dir = std::path::Path::new("/");
        let urdf_robot = UrdfRobot::from_robot(self.robot(), loader_options, dir);
        self.check_colliders(&urdf_robot)?;
        let link_sources: Vec<usize> = urdf_robot.links.iter().map(|l| l.urdf_link_index).collect();
        let joint_sources: Vec<usize> = urdf_robot
            .joints
            .iter()
            .map(|j| j.source_urdf_joint_index())
            .collect();
        let mut flags = UrdfMultibodyOptions::empty();
        if options.self_collision == SelfCollision::AllOff {
            flags |= UrdfMultibodyOptions::DISABLE_SELF_CONTACTS;
        }
        let physics = world.physics_mut();
        let handles = urdf_robot.insert_using_multibody_joints(
            &mut physics.bodies,
            &mut physics.colliders,
            &mut physics.multibody_joints,
            flags,
        );
        let tree = self.tree();
        let mut links: Vec<LinkHandle> = tree
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| LinkHandle {
                name: l.name.clone(),
                tree_index: i,
                body: None,
                colliders: Vec::new(),
            })
            .collect();
        for (h, &src) in handles.links.into_iter().zip(&link_sources) {
            if let Some(link) = links.get_mut(src) {
                link.body = Some(h.body);
                link.colliders = h
                    .colliders
                    .into_iter()
                    .map(|c| (c.handle, c.visual))
                    .collect();
            }
        }
        let mut joints = Vec::new();
        for (h, &src) in handles.joints.iter().zip(&joint_sources) {
            let tj = &tree.joints[src];
            if !tj.kind.is_movable() {
                continue;
            }
            let Some(handle) = h.joint else { continue };
            joints.push(JointHandle {
                name: tj.name.clone(),
                tree_index: src,
                kind: tj.kind.clone(),
                limits: tj.limits,
                handle,
            });
        }
        joints.sort_by_key(|j| j.tree_index);
        if options.apply_urdf_dynamics {
            for j in &joints {
                let tj = &tree.joints[j.tree_index];
                if let Some((mb, id)) = physics.multibody_joints.get_mut(j.handle) {
                    let dof = mb.link(id).map(|l| l.assembly_id());
                    if let Some(dof) = dof {
                        if tj.damping > 0.0 {
                            mb.damping_mut()[dof] = tj.damping as Real;
                        }
                        if tj.friction > 0.0 {
                            mb.frictions_mut()[dof] = tj.friction as Real;
                        }
                    }
                }
            }
        }
        let robot = RobotHandle {
            name: tree.name.clone(),
            links,
            joints,
        };
        crate::visuals::attach_visuals(self, &robot, world)?;
        Ok(robot)
    }

    /// Every collision geometry must have produced at least one collider.
    fn check_colliders(&self, urdf_robot: &UrdfRobot) -> Result<(), UrdfError> {
        for l in &urdf_robot.links {
            let link: &urdf_rs::Link = &self.robot().links[l.urdf_link_index];
            let expected = link
                .collision
                .iter()
                .filter(|c| !matches!(&c.geometry, urdf_rs::Geometry::Box { size } if size.0 == [0.0; 3]))
                .count();
            if l.colliders.len() >= expected {
                continue;
            }
            // Find the mesh that failed, and why.
            for c in &link.collision {
                let urdf_rs::Geometry::Mesh { filename, .. } = &c.geometry else {
                    continue;
                };
                let message = match rapier3d_meshloader::load_from_path(
                    filename,
                    &MeshConverter::ConvexHull,
                    Vector::splat(1.0),
                ) {
                    Err(e) => e.to_string(),
                    Ok(shapes) if shapes.is_empty() => "the file holds no mesh".to_string(),
                    Ok(shapes) => match shapes.into_iter().find_map(|s| s.err()) {
                        Some(e) => e.to_string(),
                        None => continue,
                    },
                };
                return Err(UrdfError::BadMesh {
                    path: self.source().to_path_buf(),
                    link: link.name.clone(),
                    resolved: filename.into(),
                    message,
                });
            }
            return Err(UrdfError::BadMesh {
                path: self.source().to_path_buf(),
                link: link.name.clone(),
                resolved: "(primitive)".into(),
                message: format!(
                    "{} collision geometries gave only {} colliders",
                    expected,
                    l.colliders.len()
                ),
            });
        }
        Ok(())
    }
}

/// Converts an `f64` nalgebra isometry to Rapier's `f32` glam pose.
pub fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.into_inner().coords; // (i, j, k, w)
    Pose::from_parts(
        Vector::new(t.x as Real, t.y as Real, t.z as Real),
        Rotation::from_xyzw(q.x as Real, q.y as Real, q.z as Real, q.w as Real).normalize(),
    )
}

/// Converts a Rapier pose to an `f64` nalgebra isometry.
pub fn from_pose(pose: &Pose) -> Isometry3<f64> {
    let t = pose.translation;
    let r = pose.rotation;
    Isometry3::from_parts(
        nalgebra::Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
            r.w as f64, r.x as f64, r.y as f64, r.z as f64,
        )),
    )
}
