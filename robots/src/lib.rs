//! # dpl-robots
//!
//! Robots for the DPL testbed: URDF reading and validation ([`UrdfModel`]) with
//! `package://` resolution ([`PackagePath`]), insertion into a [`dpl_sim::World`] as a
//! fixed-base Rapier multibody ([`UrdfModel::insert`]), a joint position servo with
//! torque sensing ([`JointServo`]), the Franka Panda ([`panda`]) and kinematics
//! ([`KinematicTree`]: FK, geometric Jacobian, gravity torques; [`IkSolver`]).
//!
//! ```
//! use dpl_robots::panda;
//! let model = panda::model().unwrap();
//! let chain = model.tree().chain_to(panda::TCP_FRAME).unwrap();
//! let tcp = model.tree().chain_fk(&chain, &panda::READY);
//! assert!((tcp.translation.vector.x - 0.3069).abs() < 1e-3);
//! ```

mod error;
pub mod hold;
mod ik;
mod loader;
mod package;
pub mod panda;
mod servo;
mod tree;
mod urdf;
mod visuals;
pub mod wrist;

pub use error::{KinematicsError, UrdfError};
pub use ik::{IkSolution, IkSolver};
pub use loader::{
    InsertOptions, JointHandle, LinkHandle, RobotHandle, SelfCollision, from_pose, to_pose,
};
pub use package::PackagePath;
pub use rapier3d_urdf::urdf_rs;
pub use servo::{JointServo, ServoGains, TorqueSample};
pub use tree::{Chain, JointKind, JointLimits, KinematicTree, LinkInertial, TreeJoint, TreeLink};
pub use urdf::{MESH_FORMATS, MeshRef, UrdfModel};
