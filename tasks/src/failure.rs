//! Why an episode fails: the failure taxonomy every episode — scripted or learned — is
//! classified into ([`FailureKind`]), and the monitor that watches an episode to decide
//! it ([`EpisodeMonitor`]).

use crate::{Task, TaskScene};
use serde::{Deserialize, Serialize};

/// Why an episode failed, most specific first in [`FailureKind::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureKind {
    /// The hand never held the object (picking).
    MissedGrasp,
    /// The object or handle was held, then lost before success.
    SlipDrop,
    /// The hand never engaged the handle (drawer, door).
    HandleMiss,
    /// Still holding the prop when the time ran out (too slow, or not far enough).
    Timeout,
    /// An arm joint reached its limit in a failed episode.
    JointLimit,
    /// Non-finite or runaway physics.
    BlowUp,
    /// The model produced NaN or infinity.
    NanOutput,
    /// The scripted demonstrator's inverse kinematics found no solution.
    IkFailure,
    /// Insertion: the peg entered the chamfer or the hole and stuck there.
    Jammed,
    /// Insertion: the peg never reached the hole.
    MissedHole,
    /// Insertion: the peg left the fingers.
    DroppedPeg,
    /// The episode stopped on another error (its message is kept with the episode).
    Error,
    /// The episode panicked (its message is kept with the episode).
    Panic,
}

impl FailureKind {
    /// Every kind, in report order.
    pub const ALL: [FailureKind; 13] = [
        Self::MissedGrasp,
        Self::SlipDrop,
        Self::HandleMiss,
        Self::Jammed,
        Self::MissedHole,
        Self::DroppedPeg,
        Self::Timeout,
        Self::JointLimit,
        Self::BlowUp,
        Self::NanOutput,
        Self::IkFailure,
        Self::Error,
        Self::Panic,
    ];

    /// The name used in reports and JSON (`missed-grasp`, `slip-drop`, …).
    pub fn name(self) -> &'static str {
        match self {
            Self::MissedGrasp => "missed-grasp",
            Self::SlipDrop => "slip-drop",
            Self::HandleMiss => "handle-miss",
            Self::Timeout => "timeout",
            Self::JointLimit => "joint-limit",
            Self::BlowUp => "blow-up",
            Self::NanOutput => "nan-output",
            Self::IkFailure => "ik-failure",
            Self::Jammed => "jammed",
            Self::MissedHole => "missed-hole",
            Self::DroppedPeg => "dropped-peg",
            Self::Error => "error",
            Self::Panic => "panic",
        }
    }
}

impl std::fmt::Display for FailureKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An arm joint closer than this to a limit counts as a limit hit (rad).
pub const JOINT_LIMIT_MARGIN: f64 = 2e-3;

/// Watches an episode at the sensor rate and classifies it if it fails.
///
/// The task-level classes come from [`Task::engaged`]: never engaged → the task's
/// [`Task::miss`] (missed grasp / handle miss); engaged once but not at the end →
/// [`FailureKind::SlipDrop`]; engaged at the end → [`FailureKind::Timeout`]. A joint at its
/// limit during a failed episode ranks above those ([`FailureKind::JointLimit`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeMonitor {
    /// The hand engaged the prop at some sample.
    pub ever_engaged: bool,
    /// The hand engaged the prop at the last sample.
    pub engaged: bool,
    /// An arm joint came within [`JOINT_LIMIT_MARGIN`] of a limit.
    pub joint_limit_hit: bool,
    /// The largest task progress seen.
    pub peak_progress: f64,
    /// The largest force the wrist sensor read at a sensor sample (N).
    pub peak_force: f64,
    /// The arm joints' limits, read from the robot at the first sample.
    arm_limits: Vec<(f64, f64)>,
}

impl EpisodeMonitor {
    /// Records one sample of the scene.
    pub fn observe(&mut self, task: &dyn Task, scene: &TaskScene) {
        self.engaged = task.engaged(scene);
        self.ever_engaged |= self.engaged;
        let progress = task.progress(scene);
        if progress > self.peak_progress || self.peak_progress.is_nan() {
            self.peak_progress = progress;
        }
        if self.arm_limits.is_empty() {
            let tree = scene.panda.tree();
            self.arm_limits = dpl_robots::panda::ARM_JOINTS
                .iter()
                .map(|name| {
                    tree.joints
                        .iter()
                        .find(|j| j.name == *name)
                        .map_or((f64::NEG_INFINITY, f64::INFINITY), |j| {
                            (j.limits.lower, j.limits.upper)
                        })
                })
                .collect();
        }
        if let Some(s) = scene.panda.sensors() {
            let f = (s.wrench[0].powi(2) + s.wrench[1].powi(2) + s.wrench[2].powi(2)).sqrt();
            self.peak_force = self.peak_force.max(f);
        }
        let q = scene.panda.measured();
        for (&v, &(lower, upper)) in q.iter().zip(&self.arm_limits) {
            if v <= lower + JOINT_LIMIT_MARGIN || v >= upper - JOINT_LIMIT_MARGIN {
                self.joint_limit_hit = true;
            }
        }
    }

    /// Whether the wrist force went past the task's [`Task::force_limit`]: the episode
    /// stops there, failed.
    pub fn over_force(&self, task: &dyn Task) -> bool {
        task.force_limit()
            .is_some_and(|limit| self.peak_force > limit)
    }

    /// The failure class of an episode that ran to its end without success.
    pub fn classify(&self, task: &dyn Task) -> FailureKind {
        if self.joint_limit_hit {
            FailureKind::JointLimit
        } else if let Some(kind) = task.classify(self) {
            kind
        } else if !self.ever_engaged {
            task.miss()
        } else if !self.engaged {
            FailureKind::SlipDrop
        } else {
            FailureKind::Timeout
        }
    }
}
