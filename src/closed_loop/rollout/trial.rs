//! What a rollout is asked to do ([`RolloutOptions`]) and what it returns ([`Trial`]).

use crate::closed_loop::interpolation::Interpolation;
use dpl_tasks::{FailureKind, Placement, PropVariation};
use image::RgbImage;
use serde::{Deserialize, Serialize};

/// Options of a rollout.
#[derive(Debug, Clone, Copy)]
pub struct RolloutOptions {
    /// Record the side-by-side frames (task view with attention points | bird's-eye view).
    pub frames: bool,
    /// Keep every hidden state (for PCA).
    pub hidden: bool,
    /// Input mixing α (1 = fully observed).
    pub alpha: f64,
    /// Physical variation of the props.
    pub variation: PropVariation,
    /// How the joint targets are interpolated between model steps.
    pub interpolation: Interpolation,
    /// What the controller observes as the gripper entry of the last command.
    pub gripper_input: GripperInput,
    /// The jerk window (s): after a success the controller keeps driving until this
    /// simulated time, so that [`Trial::rms_jerk`] covers the same window for every
    /// controller at a placement; 0 ends the episode at success. Everything else a trial
    /// reports (success, duration, progress, the paper's jerk sum, the recorded steps) is
    /// as of the success.
    pub jerk_window: f64,
    /// Blend the first this many commands in from the measured pose
    /// ([`crate::closed_loop::interpolation::blend_in`]); 0: every command as the
    /// controller gives it.
    pub blend_in: usize,
    /// Hold the first this many commands at the start pose, the controller stepping on
    /// (before the blend-in; [`crate::closed_loop::interpolation::start_command`]); 0: none.
    pub hold: usize,
}

impl Default for RolloutOptions {
    fn default() -> Self {
        Self {
            frames: false,
            hidden: false,
            alpha: 1.0,
            variation: PropVariation::default(),
            interpolation: Interpolation::default(),
            gripper_input: GripperInput::default(),
            jerk_window: 0.0,
            blend_in: 0,
            hold: 0,
        }
    }
}

/// What a controller observes as the gripper entry of its last command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum GripperInput {
    /// Its own gripper prediction of the previous model step (continuous, raw units), as
    /// the demonstrations' commanded gripper is: it ramps while the gripper closes.
    #[default]
    Predicted,
    /// The width sent to the gripper after the hysteresis (open or closed).
    Sent,
}

impl std::fmt::Display for GripperInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Predicted => "predicted",
            Self::Sent => "sent",
        })
    }
}

/// One closed-loop trial.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Trial {
    /// Trial index.
    pub index: usize,
    /// Seed of the scene.
    pub seed: u64,
    /// Prop offset in the placement square (m).
    pub offset: [f64; 2],
    /// Whether the task succeeded.
    pub success: bool,
    /// The task's progress at the end, in the task's unit ([`Task::progress`]: lift height
    /// in m, drawer travel in m, door angle in rad); NaN for a faulted episode.
    #[serde(deserialize_with = "crate::json::f64_or_nan")]
    pub progress: f64,
    /// Simulated seconds.
    #[serde(deserialize_with = "crate::json::f64_or_nan")]
    pub duration: f64,
    /// Why it failed.
    pub failure: Option<FailureKind>,
    /// The error or panic message of a [`FailureKind::Error`] / [`FailureKind::Panic`] episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Jerk sum of the TCP at 50 Hz (m²/s⁶), up to the episode's end (the paper's).
    #[serde(deserialize_with = "crate::json::f64_or_nan")]
    pub jerk: f64,
    /// RMS jerk of the TCP at 50 Hz (m/s³) over the jerk window
    /// ([`RolloutOptions::jerk_window`]; without one, over the episode).
    #[serde(default = "nan", deserialize_with = "crate::json::f64_or_nan")]
    pub rms_jerk: f64,
    /// Attention time-varying rate (1/s).
    #[serde(deserialize_with = "crate::json::f64_or_nan")]
    pub attention_rate: f64,
    /// Model steps taken.
    pub model_steps: usize,
    /// Mean joint-space distance (rad) at the model steps to the scripted demonstration at
    /// the same placement and time (filled in by the evaluation; NaN when not computed).
    #[serde(deserialize_with = "crate::json::f64_or_nan")]
    pub tracking_error: f64,
    /// Measured arm joints at each model step.
    #[serde(skip)]
    pub joints: Vec<[f32; 7]>,
    /// The controller's command (7 joint targets, gripper width) at each model step.
    #[serde(skip)]
    pub commands: Vec<[f32; 8]>,
    /// Hidden states per model step, per cell (only with [`RolloutOptions::hidden`]).
    #[serde(skip)]
    pub hidden: Vec<Vec<Vec<f32>>>,
    /// Recorded frames (only with [`RolloutOptions::frames`]).
    #[serde(skip)]
    pub frames: Vec<RgbImage>,
}

impl Trial {
    /// An episode that ended on an error or a panic: failed, its metrics NaN.
    pub fn faulted(
        index: usize,
        seed: u64,
        placement: &Placement,
        failure: FailureKind,
        message: String,
    ) -> Self {
        Self {
            index,
            seed,
            offset: [placement.dx, placement.dy],
            success: false,
            progress: f64::NAN,
            duration: f64::NAN,
            failure: Some(failure),
            error: Some(message),
            jerk: f64::NAN,
            rms_jerk: f64::NAN,
            attention_rate: f64::NAN,
            model_steps: 0,
            tracking_error: f64::NAN,
            joints: Vec::new(),
            commands: Vec::new(),
            hidden: Vec::new(),
            frames: Vec::new(),
        }
    }
}

pub(super) fn nan() -> f64 {
    f64::NAN
}

/// One trial as [`crate::closed_loop::eval::evaluate`] runs it, for a controller stepped
/// from elsewhere ([`super::env::Env::begin_trial`], the gymnasium environments'
/// `reset(options={"trial": …})`): the same scene, placement and jerk window, with the
/// evaluation's options and the same commands, give the same episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrialPlan {
    /// The trial's index in its evaluation.
    pub index: usize,
    /// The scene's seed.
    pub seed: u64,
    /// Where the props are.
    pub placement: Placement,
    /// The trial's jerk window (s): the scripted demonstration's duration at this
    /// placement (the task's time limit where the demonstrator fails). The RMS jerk is
    /// taken over it, and a trial that succeeds earlier drives on to its end.
    pub jerk_window: f64,
}
