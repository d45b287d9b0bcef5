//! What the renderer draws: colliders with a material (colour and procedural pattern), and
//! visual-only shapes attached to bodies (URDF `<visual>` elements).

use rapier3d::prelude::{ColliderHandle, Pose, RigidBodyHandle, SharedShape};
use std::collections::{HashMap, HashSet};

/// A procedural pattern in the object's own frame, so it moves with the object and helps a
/// model tell parts apart.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Pattern {
    /// Plain colour.
    #[default]
    Solid,
    /// A 3-D checkerboard of cells `cell` metres wide; odd cells are darkened by `contrast`
    /// (0 … 1).
    Checker {
        /// Cell size (m).
        cell: f32,
        /// Darkening of odd cells.
        contrast: f32,
    },
    /// Stripes across the object's local x with period `period` metres.
    Stripes {
        /// Stripe period (m).
        period: f32,
        /// Darkening of every other stripe.
        contrast: f32,
    },
}

/// Surface appearance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Linear RGB albedo, each 0 … 1.
    pub color: [f32; 3],
    /// Procedural pattern.
    pub pattern: Pattern,
}

impl Material {
    /// A plain material.
    pub const fn solid(r: f32, g: f32, b: f32) -> Self {
        Self {
            color: [r, g, b],
            pattern: Pattern::Solid,
        }
    }

    /// The same colour with a pattern.
    pub const fn with_pattern(mut self, pattern: Pattern) -> Self {
        self.pattern = pattern;
        self
    }
}

impl Default for Material {
    fn default() -> Self {
        Self::solid(0.6, 0.6, 0.6)
    }
}

/// A shape drawn rigidly attached to a body without taking part in the physics (a URDF
/// `<visual>`), posed relative to the body.
#[derive(Debug, Clone)]
pub struct Attachment {
    /// The body it moves with.
    pub body: RigidBodyHandle,
    /// The shape drawn.
    pub shape: SharedShape,
    /// Pose of the shape in the body frame.
    pub local_pose: Pose,
    /// Its material.
    pub material: Material,
}

/// The visual registry of a world: what the renderer draws. Every collider is drawn with
/// its material ([`Visuals::default_material`] when none was set) unless hidden, and every
/// [`Attachment`] is drawn with its body.
#[derive(Debug, Clone, Default)]
pub struct Visuals {
    materials: HashMap<ColliderHandle, Material>,
    hidden: HashSet<ColliderHandle>,
    attachments: Vec<Attachment>,
    /// Material of colliders without one of their own.
    pub default_material: Material,
}

impl Visuals {
    /// Sets the material of a collider.
    pub fn set_material(&mut self, collider: ColliderHandle, material: Material) {
        self.materials.insert(collider, material);
    }

    /// The material a collider is drawn with.
    pub fn material(&self, collider: ColliderHandle) -> Material {
        self.materials
            .get(&collider)
            .copied()
            .unwrap_or(self.default_material)
    }

    /// Hides or shows a collider (a collision shape that has a visual attachment instead).
    pub fn set_hidden(&mut self, collider: ColliderHandle, hidden: bool) {
        if hidden {
            self.hidden.insert(collider);
        } else {
            self.hidden.remove(&collider);
        }
    }

    /// Whether a collider is hidden.
    pub fn is_hidden(&self, collider: ColliderHandle) -> bool {
        self.hidden.contains(&collider)
    }

    /// Adds a visual attachment.
    pub fn attach(&mut self, attachment: Attachment) {
        self.attachments.push(attachment);
    }

    /// Sets the material of every attachment of `body` (e.g. a pattern on a URDF prop).
    pub fn set_body_material(&mut self, body: RigidBodyHandle, material: Material) {
        for a in self.attachments.iter_mut().filter(|a| a.body == body) {
            a.material = material;
        }
    }

    /// The visual attachments, in insertion order.
    pub fn attachments(&self) -> &[Attachment] {
        &self.attachments
    }
}
