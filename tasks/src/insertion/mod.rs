//! Peg-in-hole insertion: the Panda holds a 2 cm dowel and inserts it into the chamfered
//! hole of a jig (1 mm clearance), guided by its wrist force/torque sensor — the
//! simulated counterpart of the paper's chair-assembly demonstration (dowels into holes,
//! learned with a 6-axis force at the end effector).
//!
//! The peg starts between the closed fingers (as the paper's parts start from a jig): the
//! episode is the approach, the contact and the insertion. The jig and the peg are in
//! [`scene`]; the demonstrator — a plan played open loop, or the same plan finished by
//! a force-guided search — in [`script`]; depth and holding in [`success`].

mod scene;
mod script;
mod success;

use crate::demonstrator::Demonstrator;
use crate::script::Script;
use crate::task::{Task, TaskScene};
use crate::{EpisodeMonitor, FailureKind, Placement, TaskError};
use rand_chacha::ChaCha8Rng;

pub use scene::jig_urdf;

/// The peg URDF shipped in `assets/props/`.
pub const PEG_URDF: &str = include_str!("../../../assets/props/peg.urdf");

/// Centre of the placement square: the hole's axis on the table (m, base frame).
pub const CENTER: [f64; 2] = [0.5, 0.0];
/// The peg's radius (m).
pub const PEG_RADIUS: f64 = 0.01;
/// The peg's length (m).
pub const PEG_LENGTH: f64 = 0.1;
/// Height of the peg's top above the tool centre point when held (m): seated against
/// the palm (the hand's underside, 46.4 mm above the TCP) with 0.1 mm to spare.
pub const GRIP_ABOVE_TCP: f64 = 0.0463;
/// The hole's radius: inscribed radius of its 16-sided section, so 1 mm of radial
/// clearance around the peg (m).
pub const HOLE_RADIUS: f64 = 0.011;
/// The chamfer's size at 45° (m).
pub const CHAMFER: f64 = 0.002;
/// The hole's depth below the jig's top (m).
pub const HOLE_DEPTH: f64 = 0.045;
/// The jig's height above the table (m).
pub const JIG_HEIGHT: f64 = 0.06;
/// Depth that counts as inserted (m).
pub const INSERT_SUCCESS: f64 = 0.02;
/// Wrist force past which an insertion stops as jammed (N): about where a Panda's
/// default collision reflex stops the arm, and more than a chamfered wooden jig part
/// needs.
pub const FORCE_LIMIT: f64 = 30.0;
/// Depth past which a failed peg counts as jammed rather than as having missed (m): its
/// end got into the chamfer or the hole.
pub const JAM_DEPTH: f64 = 0.001;

/// The peg-in-hole insertion task.
#[derive(Debug, Clone, Copy, Default)]
pub struct Insertion;

impl Task for Insertion {
    fn name(&self) -> &'static str {
        "insertion"
    }

    fn instruction(&self) -> &'static str {
        "Insert the peg into the hole."
    }

    fn side(&self) -> f64 {
        0.08
    }

    fn attention_points(&self) -> usize {
        4
    }

    /// A guided demonstration takes 6–15 s; a search that has not found the hole by
    /// 20 s will not.
    fn time_limit(&self) -> f64 {
        20.0
    }

    /// Close and low from the front right, so the peg's end and the hole are both seen.
    fn camera(&self, size: u32) -> dpl_sim::render::Camera {
        dpl_sim::render::Camera::square_z_up([0.95, -0.42, 0.42], [0.5, 0.0, 0.1], 42.0, size)
    }

    fn prop_state_names(&self) -> &'static [&'static str] {
        &["x", "y", "z", "qw", "qx", "qy", "qz"]
    }

    fn build(&self, placement: &Placement, seed: u64) -> Result<TaskScene, TaskError> {
        scene::build(placement, seed)
    }

    /// The plan played open loop: approach above the hole where the teacher believes it
    /// is, push straight down to the insertion depth.
    fn script(&self, scene: &TaskScene, rng: &mut ChaCha8Rng) -> Result<Script, TaskError> {
        Ok(script::plan(scene, rng).blind())
    }

    /// The same plan, finished by feel: descend until contact, then keep a constant push
    /// while the hand yields to the chamfer's side force and spirals until the peg drops
    /// in, then push it home.
    fn reactive(
        &self,
        scene: &TaskScene,
        rng: &mut ChaCha8Rng,
    ) -> Result<Option<Box<dyn Demonstrator>>, TaskError> {
        Ok(Some(Box::new(script::Guided::new(scene, rng)?)))
    }

    fn prop_state(&self, scene: &TaskScene) -> Vec<f64> {
        scene.object_pose()
    }

    /// The peg's depth in the hole (m).
    fn progress_goal(&self) -> f64 {
        INSERT_SUCCESS
    }

    fn progress(&self, scene: &TaskScene) -> f64 {
        success::progress(scene)
    }

    /// The peg's lower end at least [`INSERT_SUCCESS`] deep in the hole.
    fn success(&self, scene: &TaskScene) -> bool {
        let (depth, offset) = success::depth_and_offset(scene);
        depth >= INSERT_SUCCESS && offset < HOLE_RADIUS
    }

    /// The peg between the fingers.
    fn engaged(&self, scene: &TaskScene) -> bool {
        success::held(scene)
    }

    fn miss(&self) -> FailureKind {
        FailureKind::MissedHole
    }

    /// [`FORCE_LIMIT`].
    fn force_limit(&self) -> Option<f64> {
        Some(FORCE_LIMIT)
    }

    /// The wrist wrench.
    fn modality(&self) -> crate::Modality {
        crate::Modality::Wrench
    }

    /// Jammed (pressed past [`FORCE_LIMIT`], or its end got into the chamfer or the hole
    /// and stuck), dropped (not held at the end), or missed the hole.
    fn classify(&self, monitor: &EpisodeMonitor) -> Option<FailureKind> {
        Some(if monitor.over_force(self) {
            FailureKind::Jammed
        } else if !monitor.engaged {
            FailureKind::DroppedPeg
        } else if monitor.peak_progress > JAM_DEPTH {
            FailureKind::Jammed
        } else {
            FailureKind::MissedHole
        })
    }
}
