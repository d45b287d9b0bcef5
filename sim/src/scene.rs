//! Scene helpers: a table and simple dynamic boxes. Tasks build their props from URDF; these
//! cover the fixed furniture and test objects.

use crate::World;
use rapier3d::prelude::*;

/// A fixed table top whose upper surface is at [`Table::top_z`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table {
    /// The fixed body.
    pub body: RigidBodyHandle,
    /// The table-top collider.
    pub collider: ColliderHandle,
    /// Height of the upper surface in world z (m).
    pub top_z: f64,
}

/// Builder of a [`Table`]: a fixed box, by default 1.2 × 1.0 × 0.05 m, top at z = 0 so the
/// robot base stands on it, centred 0.4 m in front of the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableBuilder {
    /// Full size (x, y, thickness) in m.
    pub size: [f64; 3],
    /// Centre of the top surface (x, y, z) in m.
    pub top_center: [f64; 3],
    /// Coulomb friction coefficient.
    pub friction: f64,
}

impl Default for TableBuilder {
    fn default() -> Self {
        Self {
            size: [1.2, 1.0, 0.05],
            top_center: [0.35, 0.0, 0.0],
            friction: 1.0,
        }
    }
}

impl TableBuilder {
    /// The default table.
    pub fn new() -> Self {
        Self::default()
    }

    /// Inserts the table into the world.
    pub fn build(self, world: &mut World) -> Table {
        let [sx, sy, sz] = self.size.map(|v| v as Real);
        let [cx, cy, cz] = self.top_center.map(|v| v as Real);
        let physics = world.physics_mut();
        let body = physics
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(Vector::new(cx, cy, cz - sz / 2.0)));
        let collider = physics.colliders.insert_with_parent(
            ColliderBuilder::cuboid(sx / 2.0, sy / 2.0, sz / 2.0).friction(self.friction as Real),
            body,
            &mut physics.bodies,
        );
        Table {
            body,
            collider,
            top_z: self.top_center[2],
        }
    }
}

/// Builder of a dynamic box (a pick object, a test cube).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxBuilder {
    /// Full size (x, y, z) in m.
    pub size: [f64; 3],
    /// Mass in kg.
    pub mass: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Centre position in m.
    pub position: [f64; 3],
    /// Rotation about world z in rad.
    pub yaw: f64,
}

impl BoxBuilder {
    /// A cube of edge `edge` metres and mass `mass` kg at the origin, friction 1.
    pub fn cube(edge: f64, mass: f64) -> Self {
        Self {
            size: [edge; 3],
            mass,
            friction: 1.0,
            position: [0.0; 3],
            yaw: 0.0,
        }
    }

    /// Places the box centre.
    pub fn position(mut self, position: [f64; 3]) -> Self {
        self.position = position;
        self
    }

    /// Inserts the box; returns its body and collider.
    pub fn build(self, world: &mut World) -> (RigidBodyHandle, ColliderHandle) {
        let [sx, sy, sz] = self.size.map(|v| v as Real);
        let [px, py, pz] = self.position.map(|v| v as Real);
        let physics = world.physics_mut();
        let body = physics.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(Pose::from_parts(
                    Vector::new(px, py, pz),
                    Rotation::from_rotation_z(self.yaw as Real),
                ))
                .can_sleep(false),
        );
        let collider = physics.colliders.insert_with_parent(
            ColliderBuilder::cuboid(sx / 2.0, sy / 2.0, sz / 2.0)
                .mass(self.mass as Real)
                .friction(self.friction as Real),
            body,
            &mut physics.bodies,
        );
        (body, collider)
    }
}
