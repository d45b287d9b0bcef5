//! A 6-axis force/torque sensor at the wrist, between the flange and the hand.
//!
//! The wrench is read from the contact impulses the solver applied, in the last physics
//! step, to the hand's and the fingers' colliders by everything that is not the robot
//! (the table, a prop, an object held between the fingers). With the hand's own weight
//! left out this is what a wrist sensor reads once its tool's gravity is compensated, in
//! quasi-statics: the hand's inertial force (its 0.76 kg times its acceleration) is not in
//! it, and an object held still weighs on the sensor through the fingers.
//!
//! Convention: the wrench the hand **exerts** on its surroundings (the negative of the
//! contact wrench on the hand), in the hand frame (`panda_hand`: z along the tool axis
//! towards the fingertips, fingers closing along y), torque about the hand frame's
//! origin on the flange. Pushing the fingertips straight down on the table reads a
//! positive `fz`; a held object of mass m, tool pointing down, reads `fz = −m·g`.

use crate::RobotHandle;
use dpl_sim::rapier3d::geometry::{ColliderHandle, ContactManifold, NEW_CONTACT_BIT};
use dpl_sim::rapier3d::prelude::{PhysicsWorld, RigidBodyHandle};
use dpl_sim::rapier3d::utils::OrthonormalBasis;
use nalgebra::{Isometry3, Vector3};
use std::collections::HashSet;

/// Number of values of a wrench: fx, fy, fz (N), tx, ty, tz (N·m).
pub const WRENCH_DOF: usize = 6;

/// Names of the wrench values, in order.
pub const WRENCH_NAMES: [&str; WRENCH_DOF] = ["fx", "fy", "fz", "tx", "ty", "tz"];

/// The colliders a wrist sensor reads and the bodies whose contacts it ignores.
#[derive(Debug, Clone, Default)]
pub struct WristSensor {
    /// Colliders beyond the sensor: the hand's and the fingers'.
    colliders: Vec<ColliderHandle>,
    /// Every body of the robot: contacts among them are internal.
    robot_bodies: HashSet<RigidBodyHandle>,
}

impl WristSensor {
    /// A sensor reading the colliders of the links `beyond` (the hand and its fingers) of
    /// `robot`; links it does not have are skipped.
    pub fn new(robot: &RobotHandle, beyond: &[&str]) -> Self {
        let colliders = beyond
            .iter()
            .filter_map(|name| robot.link(name))
            .flat_map(|l| l.colliders.iter().map(|(c, _)| *c))
            .collect();
        let robot_bodies = robot.links.iter().filter_map(|l| l.body).collect();
        Self {
            colliders,
            robot_bodies,
        }
    }

    /// Number of colliders the sensor reads.
    pub fn len(&self) -> usize {
        self.colliders.len()
    }

    /// Whether it reads no collider (a robot without the named links).
    pub fn is_empty(&self) -> bool {
        self.colliders.is_empty()
    }

    /// The wrench the hand exerted during the last step of length `dt`, in the frame
    /// `sensor` (world pose): fx fy fz (N), tx ty tz (N·m) about the frame's origin.
    pub fn read(&self, physics: &PhysicsWorld, sensor: &Isometry3<f64>, dt: f64) -> [f64; 6] {
        let mut force = Vector3::zeros();
        let mut torque = Vector3::zeros();
        let origin = sensor.translation.vector;
        for &mine in &self.colliders {
            for pair in physics.narrow_phase.contact_pairs_with(mine) {
                let (other, mine_first) = if pair.collider1 == mine {
                    (pair.collider2, true)
                } else {
                    (pair.collider1, false)
                };
                let internal = physics
                    .colliders
                    .get(other)
                    .and_then(|c| c.parent())
                    .is_some_and(|b| self.robot_bodies.contains(&b));
                if internal {
                    continue;
                }
                for manifold in pair.solver_manifolds() {
                    for (point, on_first) in manifold_forces(manifold, physics) {
                        // The force on this collider; the hand exerts its opposite.
                        let on_mine = if mine_first { on_first } else { -on_first };
                        force -= on_mine;
                        torque -= (point - origin).cross(&on_mine);
                    }
                }
            }
        }
        let scale = if dt > 0.0 { 1.0 / dt } else { 0.0 };
        let r = sensor.rotation.inverse();
        let (f, t) = (r * force * scale, r * torque * scale);
        [f.x, f.y, f.z, t.x, t.y, t.z]
    }
}

/// Each solver contact of `manifold`: its world point and the impulse the step applied to
/// the manifold's first body there (normal and friction).
fn manifold_forces<'a>(
    manifold: &'a ContactManifold,
    physics: &'a PhysicsWorld,
) -> impl Iterator<Item = (Vector3<f64>, Vector3<f64>)> + 'a {
    // The solver's directions: the force on body 1 along −normal, friction in the
    // deterministic basis (t1, dir × t1) it builds from that direction.
    let dir = -manifold.data.normal;
    let t1 = dir.orthonormal_vector();
    let t2 = dir.cross(t1);
    manifold.data.solver_contacts.iter().filter_map(move |sc| {
        let id = (sc.contact_id[0] & !NEW_CONTACT_BIT) as usize;
        let data = &manifold.points.get(id)?.data;
        let (p1, p2) = manifold
            .data
            .solver_contact_world_points(sc, &physics.bodies);
        let p = (p1 + p2) * 0.5;
        let f = dir * data.impulse + t1 * data.tangent_impulse.x + t2 * data.tangent_impulse.y;
        let v = |v: dpl_sim::rapier3d::math::Vector| {
            Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
        };
        Some((v(p), v(f)))
    })
}
