//! Closed-loop rollouts: a trained policy drives the simulated Panda.
//!
//! Physics runs at its fixed step, the sensors at 50 Hz and the model at 10 Hz: at every
//! control instant the task camera is rendered and the model observes (image, measured
//! joints, torques, the last command — the same signals the demonstrations recorded), and
//! its predicted command becomes the joint target, reached by the end of the control period
//! along an interpolated path, as a real arm's controller interpolates 10 Hz commands
//! ([`Interpolation`]: cubic Hermite by default, so the target's velocity is continuous
//! across model steps, or linear, a first-order hold whose velocity jumps at every step;
//! without either the servo's rate limiter turns every 10 Hz step into bang-bang
//! acceleration and the jerk is dominated by that artefact). The gripper follows the predicted gripper command through a hysteresis: it closes when the
//! normalised command falls below 0.3 and opens when it rises above 0.7 (eipl's
//! thresholds). What the model observes as the gripper entry of its last command is, by
//! default, its own previous gripper prediction ([`GripperInput::Predicted`]): the
//! demonstrations record a commanded gripper that ramps from open to closed over several
//! model steps, and a model fed back the thresholded width — still fully open until its
//! prediction crosses 0.3 — sees the ramp never start and keeps predicting its first
//! step. [`GripperInput::Sent`] feeds the thresholded width instead. An episode ends at success, at the task's time limit, at a physics blow-up
//! or when the model produces a non-finite value. An episode that reaches the time limit is
//! classified by the task's [`EpisodeMonitor`] (missed grasp, handle miss, slip/drop,
//! joint-limit hit, timeout).
//!
//! What drives the arm is a [`Controller`]: the trained [`Policy`], or a [`CommandReplay`]
//! of a scripted demonstration's commands sampled at the model rate. The replay runs the
//! same 10 Hz loop, interpolation and gripper hysteresis as the model, so it measures what
//! the control path itself costs — the success and jerk a perfect imitation of the
//! demonstrations would reach (robomimic's "playback with actions").

use crate::Error;
use crate::metrics::{attention_rate, jerk_sum};
use crate::predict::{draw_points, upscale};
use crate::scene::CameraKind;
use dpl_model::{Policy, RawObservation};
use dpl_robots::panda;
use dpl_sim::render::Renderer;
use dpl_tasks::{EpisodeMonitor, FailureKind, Placement, PropVariation, Task};
use image::RgbImage;
use serde::Serialize;

/// Side of the task view in recorded frames when the controller itself does not look.
const FRAME_VIEW: u32 = 64;

/// Normalised gripper command below which the gripper closes.
pub const GRIPPER_CLOSE: f32 = 0.3;
/// Normalised gripper command above which the gripper opens.
pub const GRIPPER_OPEN: f32 = 0.7;

/// One control step's answer of a [`Controller`].
#[derive(Debug, Clone, PartialEq)]
pub struct Control {
    /// The next joint targets (7 arm joints, rad) and gripper width (m), raw units.
    pub commands: [f32; 8],
    /// The gripper command normalised to the training range ([0.1, 0.9]: closed … open),
    /// compared with [`GRIPPER_CLOSE`] / [`GRIPPER_OPEN`].
    pub gripper: f32,
    /// Attention points encoded from the image (empty for a controller without attention).
    pub points_encoded: Vec<[f32; 2]>,
    /// Attention points predicted for the next step.
    pub points_predicted: Vec<[f32; 2]>,
    /// Hidden state per recurrent cell (empty without).
    pub hidden: Vec<Vec<f32>>,
}

/// What a [`Controller`] answers: a command, or the fault of a non-finite output.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// The next command.
    Command(Control),
    /// The controller produced a non-finite value (the episode fails as `nan-output`).
    NonFinite,
}

/// Drives the arm in a closed-loop episode: observes once per control step and answers
/// with the next command.
pub trait Controller {
    /// Starts a new episode.
    fn reset(&mut self);
    /// Side of the task-camera image it observes (0: it does not look).
    fn image_size(&self) -> usize;
    /// Gripper widths (m) sent when closed and when open.
    fn gripper_widths(&self) -> (f64, f64);
    /// Sets the input mixing α (1 = fully observed).
    fn set_mixing(&mut self, alpha: f64) -> Result<(), Error>;
    /// One control step.
    fn step(&mut self, observation: &RawObservation<'_>) -> Result<Step, Error>;
}

impl Controller for Policy {
    fn reset(&mut self) {
        Policy::reset(self);
    }

    fn image_size(&self) -> usize {
        Policy::image_size(self)
    }

    fn gripper_widths(&self) -> (f64, f64) {
        let grip = &self.normalization().commands;
        (grip.min[7], grip.max[7])
    }

    fn set_mixing(&mut self, alpha: f64) -> Result<(), Error> {
        Ok(Policy::set_mixing(self, alpha)?)
    }

    fn step(&mut self, observation: &RawObservation<'_>) -> Result<Step, Error> {
        let out = match Policy::step(self, observation) {
            Ok(o) => o,
            Err(dpl_model::policy::PolicyError::NonFiniteOutput(_)) => return Ok(Step::NonFinite),
            Err(e) => return Err(e.into()),
        };
        let commands = std::array::from_fn(|i| out.commands.get(i).copied().unwrap_or(f32::NAN));
        Ok(Step::Command(Control {
            commands,
            gripper: out.commands_normalized.get(7).copied().unwrap_or(f32::NAN),
            points_encoded: out.points_encoded,
            points_predicted: out.points_predicted,
            hidden: out.hidden,
        }))
    }
}

/// Replays a recorded command sequence at the model rate: at control step k it answers
/// with sample k + 1 (the command the model is trained to predict there), holding the last
/// one after the recording ends. The gripper command is normalised with the recording's
/// own width range.
#[derive(Debug, Clone)]
pub struct CommandReplay {
    commands: Vec<[f32; 8]>,
    widths: (f64, f64),
    next: usize,
}

impl CommandReplay {
    /// A replay of `commands`, sampled at the model rate (e.g. a demonstration's
    /// `Recording::downsample(5).commands`).
    pub fn new(commands: Vec<[f32; 8]>) -> Result<Self, Error> {
        if commands.is_empty() {
            return Err(Error::Run(
                "a command replay needs at least one command".into(),
            ));
        }
        let (lo, hi) = commands
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), c| {
                (l.min(c[7]), h.max(c[7]))
            });
        Ok(Self {
            commands,
            widths: (lo as f64, hi as f64),
            next: 0,
        })
    }
}

impl Controller for CommandReplay {
    fn reset(&mut self) {
        self.next = 0;
    }

    fn image_size(&self) -> usize {
        0
    }

    fn gripper_widths(&self) -> (f64, f64) {
        self.widths
    }

    fn set_mixing(&mut self, _alpha: f64) -> Result<(), Error> {
        Ok(())
    }

    fn step(&mut self, _observation: &RawObservation<'_>) -> Result<Step, Error> {
        self.next = (self.next + 1).min(self.commands.len() - 1);
        let commands = self.commands[self.next];
        let (lo, hi) = self.widths;
        let span = (hi - lo).max(1e-9);
        let (low, high) = (dpl_model::Bounds::LOW, dpl_model::Bounds::HIGH);
        let gripper = (low + (high - low) * ((commands[7] as f64 - lo) / span)) as f32;
        Ok(Step::Command(Control {
            commands,
            gripper,
            points_encoded: Vec::new(),
            points_predicted: Vec::new(),
            hidden: Vec::new(),
        }))
    }
}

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
}

/// What a controller observes as the gripper entry of its last command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GripperInput {
    /// Its own gripper prediction of the previous model step (continuous, raw units), as
    /// the demonstrations' commanded gripper is: it ramps while the gripper closes.
    #[default]
    Predicted,
    /// The width sent to the gripper after the hysteresis (open or closed).
    Sent,
}

impl std::str::FromStr for GripperInput {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "predicted" => Ok(Self::Predicted),
            "sent" => Ok(Self::Sent),
            _ => Err(format!("unknown gripper input `{s}` (predicted, sent)")),
        }
    }
}

impl std::fmt::Display for GripperInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Predicted => "predicted",
            Self::Sent => "sent",
        })
    }
}

/// How the model-rate joint targets are interpolated over each control period. Either way
/// the new target is reached at the end of the period, so neither adds delay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Linear (first-order hold): the velocity jumps at every model step.
    Linear,
    /// Cubic Hermite: starts with the velocity the previous period ended with and ends
    /// with this period's mean velocity, so the target's velocity is continuous.
    #[default]
    Cubic,
}

impl std::str::FromStr for Interpolation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "linear" => Ok(Self::Linear),
            "cubic" => Ok(Self::Cubic),
            _ => Err(format!("unknown interpolation `{s}` (linear, cubic)")),
        }
    }
}

/// One control period of the joint target: a cubic Hermite segment.
#[derive(Debug, Clone, Copy)]
struct Segment {
    from: [f64; 7],
    to: [f64; 7],
    v0: [f64; 7],
    v1: [f64; 7],
}

impl Segment {
    /// Holding still at `q`.
    fn hold(q: [f64; 7]) -> Self {
        Self {
            from: q,
            to: q,
            v0: [0.0; 7],
            v1: [0.0; 7],
        }
    }

    /// The segment from this one's end to `target` over `period`.
    fn next(&self, target: [f64; 7], period: f64, interpolation: Interpolation) -> Self {
        let mean: [f64; 7] = std::array::from_fn(|i| (target[i] - self.to[i]) / period);
        Self {
            from: self.to,
            to: target,
            v0: match interpolation {
                Interpolation::Linear => mean,
                Interpolation::Cubic => self.v1,
            },
            v1: mean,
        }
    }

    /// The target `t` seconds into the segment (held at its end after `period`), within
    /// `limits`.
    fn at(&self, t: f64, period: f64, limits: &[(f64, f64)]) -> [f64; 7] {
        let s = (t / period).clamp(0.0, 1.0);
        let (s2, s3) = (s * s, s * s * s);
        let (h00, h10, h01, h11) = (
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        );
        std::array::from_fn(|i| {
            let q = h00 * self.from[i]
                + h10 * period * self.v0[i]
                + h01 * self.to[i]
                + h11 * period * self.v1[i];
            q.clamp(limits[i].0, limits[i].1)
        })
    }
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

/// Runs one episode so that a fault ends only that episode: an error becomes a
/// [`FailureKind::Error`] trial and a panic a [`FailureKind::Panic`] trial, each with its message.
pub fn guarded(
    index: usize,
    seed: u64,
    placement: &Placement,
    episode: impl FnOnce() -> Result<Trial, crate::Error>,
) -> Trial {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(episode)) {
        Ok(Ok(trial)) => trial,
        Ok(Err(e)) => Trial::faulted(index, seed, placement, FailureKind::Error, e.to_string()),
        Err(panic) => Trial::faulted(
            index,
            seed,
            placement,
            FailureKind::Panic,
            panic_message(panic.as_ref()),
        ),
    }
}

/// The message of a caught panic.
pub fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_string()))
        .unwrap_or_else(|| "panic without a message".into())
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
        }
    }
}

/// One closed-loop trial.
#[derive(Debug, Clone, Serialize)]
pub struct Trial {
    /// Trial index.
    pub index: usize,
    /// Seed of the scene.
    pub seed: u64,
    /// Prop offset in the placement square (m).
    pub offset: [f64; 2],
    /// Whether the task succeeded.
    pub success: bool,
    /// The task's progress measure at the end (0 … 1).
    pub progress: f64,
    /// Simulated seconds.
    pub duration: f64,
    /// Why it failed.
    pub failure: Option<FailureKind>,
    /// The error or panic message of a [`FailureKind::Error`] / [`FailureKind::Panic`] episode.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Jerk sum of the TCP at 50 Hz (m²/s⁶).
    pub jerk: f64,
    /// Attention time-varying rate (1/s).
    pub attention_rate: f64,
    /// Model steps taken.
    pub model_steps: usize,
    /// Mean joint-space distance (rad) at the model steps to the scripted demonstration at
    /// the same placement and time (filled in by the evaluation; NaN when not computed).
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

/// Runs one closed-loop trial of `controller` on `task` at `placement`. The renderer is
/// needed when the controller looks at the image or frames are recorded.
pub fn rollout(
    task: &dyn Task,
    placement: &Placement,
    index: usize,
    seed: u64,
    controller: &mut dyn Controller,
    mut renderer: Option<&mut Renderer>,
    options: RolloutOptions,
) -> Result<Trial, Error> {
    let mut scene = task.build(placement, seed)?;
    options.variation.apply(&mut scene)?;
    let mut monitor = EpisodeMonitor::default();
    monitor.observe(task, &scene);
    controller.reset();
    controller.set_mixing(options.alpha)?;
    let size = controller.image_size() as u32;
    if (size > 0 || options.frames) && renderer.is_none() {
        return Err(Error::Run(
            "this rollout renders images but was given no renderer".into(),
        ));
    }
    let camera = task.camera(if size > 0 { size } else { FRAME_VIEW });
    let birdseye = CameraKind::Birdseye.camera_for(Some(task), 192);
    let chain = scene
        .panda
        .tree()
        .chain_to(panda::TCP_FRAME)
        .map_err(|e| Error::Run(format!("panda: {e}")))?;
    let limits: Vec<(f64, f64)> = chain
        .movable
        .iter()
        .map(|&j| {
            let l = scene.panda.tree().joints[j].limits;
            (l.lower + 1e-4, l.upper - 1e-4)
        })
        .collect();
    let sensor_dt = scene.world.dt() * scene.world.clock().steps_per_sensor() as f64;
    let control_dt = sensor_dt * scene.world.clock().sensors_per_control() as f64;
    let (closed_width, open_width) = controller.gripper_widths();
    let mut gripper_open = true;
    let mut tcp: Vec<[f64; 3]> = Vec::new();
    let mut points: Vec<Vec<[f32; 2]>> = Vec::new();
    let mut hidden = Vec::new();
    let mut joints = Vec::new();
    let mut commands = Vec::new();
    let mut frames = Vec::new();
    let mut failure = None;
    let mut success = false;
    let push_tcp = |scene: &dpl_tasks::TaskScene, tcp: &mut Vec<[f64; 3]>| {
        let p = scene.panda.tcp_pose().translation.vector;
        tcp.push([p.x, p.y, p.z]);
    };
    push_tcp(&scene, &mut tcp);
    let mut control_due = true;
    let mut segment = Segment::hold({
        let c = scene.panda.commanded();
        std::array::from_fn::<f64, 7, _>(|i| c[i])
    });
    let mut since_command = 0.0f64;
    let mut last_gripper: Option<f32> = None;
    loop {
        if control_due {
            if task.success(&scene) {
                success = true;
                break;
            }
            if scene.world.time() >= task.time_limit() - 1e-9 {
                failure = Some(monitor.classify(task));
                break;
            }
            let (m, c, t) = match scene.panda.sensors() {
                Some(s) => (s.measured, s.commanded, s.torques),
                None => (
                    scene.panda.measured(),
                    scene.panda.commanded(),
                    scene.panda.step_torques(),
                ),
            };
            let f = |v: [f64; 8]| v.map(|x| x as f32);
            let (m, mut c, t) = (f(m), f(c), f(t));
            if let (GripperInput::Predicted, Some(g)) = (options.gripper_input, last_gripper) {
                c[7] = g;
            }
            let frame = match renderer.as_deref_mut() {
                Some(r) if size > 0 || options.frames => Some(r.render(&scene.world, &camera)?),
                _ => None,
            };
            let observation = RawObservation {
                image: frame.as_ref().map_or(&[][..], |f| f.as_raw()),
                commands: &c,
                joints: &m,
                torques: &t,
            };
            let out = match controller.step(&observation)? {
                Step::Command(out) if out.commands.iter().all(|v| v.is_finite()) => out,
                _ => {
                    failure = Some(FailureKind::NanOutput);
                    break;
                }
            };
            if !out.points_encoded.is_empty() {
                points.push(out.points_encoded.clone());
            }
            joints.push(std::array::from_fn(|i| m[i]));
            commands.push(out.commands);
            last_gripper = Some(out.commands[7]);
            if options.hidden {
                hidden.push(out.hidden.clone());
            }
            if let (Some(r), Some(frame)) = (renderer.as_deref_mut(), &frame)
                && options.frames
            {
                let side = frame.width();
                let scale = 192 / side.max(1);
                let mut view = upscale(frame.as_raw(), side as usize, scale.max(1));
                draw_points(&mut view, &out.points_encoded, false);
                draw_points(&mut view, &out.points_predicted, true);
                let bird = r.render(&scene.world, &birdseye)?.to_image();
                let mut pair = RgbImage::new(
                    view.width() + bird.width(),
                    bird.height().max(view.height()),
                );
                image::imageops::replace(&mut pair, &view, 0, 0);
                image::imageops::replace(&mut pair, &bird, view.width() as i64, 0);
                frames.push(pair);
            }
            let target: [f64; 7] =
                std::array::from_fn(|i| (out.commands[i] as f64).clamp(limits[i].0, limits[i].1));
            segment = segment.next(target, control_dt, options.interpolation);
            since_command = 0.0;
            let g = out.gripper;
            if gripper_open && g < GRIPPER_CLOSE {
                gripper_open = false;
            } else if !gripper_open && g > GRIPPER_OPEN {
                gripper_open = true;
            }
            let width = if gripper_open {
                open_width
            } else {
                closed_width
            };
            scene
                .panda
                .command_gripper(width)
                .map_err(|e| Error::Run(format!("gripper command: {e}")))?;
        }
        since_command += scene.world.dt();
        let q = segment.at(since_command, control_dt, &limits);
        scene
            .panda
            .command_joints(&q)
            .map_err(|e| Error::Run(format!("joint command: {e}")))?;
        let tick = scene.world.step_with(&mut scene.panda);
        if tick.sensor {
            push_tcp(&scene, &mut tcp);
            monitor.observe(task, &scene);
            if scene.world.find_blow_up(50.0).is_some()
                || tcp.last().is_some_and(|p| p.iter().any(|v| !v.is_finite()))
            {
                failure = Some(FailureKind::BlowUp);
                break;
            }
        }
        control_due = tick.control;
    }
    Ok(Trial {
        index,
        seed,
        offset: [placement.dx, placement.dy],
        error: None,
        success,
        progress: task.progress(&scene),
        duration: scene.world.time(),
        failure,
        jerk: jerk_sum(&tcp, sensor_dt),
        attention_rate: if points.is_empty() {
            f64::NAN
        } else {
            attention_rate(&points, control_dt)
        },
        model_steps: joints.len(),
        tracking_error: f64::NAN,
        joints,
        commands,
        hidden,
        frames,
    })
}

#[cfg(test)]
mod fault_tests {
    use super::*;
    use dpl_tasks::placement::Split;

    fn placement() -> Placement {
        Placement {
            dx: 0.01,
            dy: -0.02,
            yaw: 0.0,
            split: Split::Evaluation,
        }
    }

    #[test]
    fn an_error_or_a_panic_fails_only_that_episode() {
        let p = placement();
        let ok = guarded(0, 1, &p, || {
            Ok(Trial::faulted(0, 1, &p, FailureKind::Timeout, "x".into()))
        });
        assert_eq!(ok.failure, Some(FailureKind::Timeout));
        let err = guarded(3, 7, &p, || Err(crate::Error::Run("servo refused".into())));
        assert_eq!(err.failure, Some(FailureKind::Error));
        assert_eq!((err.index, err.seed, err.offset), (3, 7, [0.01, -0.02]));
        assert!(
            err.error
                .as_deref()
                .is_some_and(|m| m.contains("servo refused"))
        );
        assert!(!err.success && err.jerk.is_nan());
        let panicked = guarded(4, 8, &p, || -> Result<Trial, crate::Error> {
            panic!("index out of bounds in episode {}", 4)
        });
        assert_eq!(panicked.failure, Some(FailureKind::Panic));
        assert!(
            panicked
                .error
                .as_deref()
                .is_some_and(|m| m.contains("episode 4"))
        );
    }
}

#[cfg(test)]
mod interpolation_tests {
    use super::*;

    const T: f64 = 0.1;
    const FREE: [(f64, f64); 7] = [(-10.0, 10.0); 7];

    /// Central-difference velocity of the segment at `t`.
    fn velocity(s: &Segment, t: f64) -> [f64; 7] {
        let h = 1e-6;
        let (a, b) = (s.at(t + h, T, &FREE), s.at(t - h, T, &FREE));
        std::array::from_fn(|i| (a[i] - b[i]) / (2.0 * h))
    }

    #[test]
    fn both_interpolations_reach_each_target_at_the_end_of_the_period() {
        for interpolation in [Interpolation::Linear, Interpolation::Cubic] {
            let mut s = Segment::hold([0.0; 7]);
            for target in [[0.1; 7], [0.3; 7], [0.25; 7], [0.25; 7]] {
                s = s.next(target, T, interpolation);
                let end = s.at(T, T, &FREE);
                assert!(end.iter().zip(&target).all(|(a, b)| (a - b).abs() < 1e-12));
                // Held after the period when the next command is late.
                assert_eq!(s.at(2.0 * T, T, &FREE), end);
            }
        }
    }

    #[test]
    fn the_linear_hold_is_a_straight_line_and_the_cubic_keeps_velocity_continuous() {
        let targets = [[0.1; 7], [0.4; 7], [0.45; 7]];
        let (mut lin, mut cub) = (Segment::hold([0.0; 7]), Segment::hold([0.0; 7]));
        let mut previous_end_velocity = [0.0; 7];
        for (k, target) in targets.iter().enumerate() {
            lin = lin.next(*target, T, Interpolation::Linear);
            cub = cub.next(*target, T, Interpolation::Cubic);
            let mid = lin.at(0.5 * T, T, &FREE);
            assert!((mid[0] - 0.5 * (lin.from[0] + target[0])).abs() < 1e-12);
            // The cubic starts with the velocity the previous period ended with.
            let v0 = velocity(&cub, 1e-5);
            assert!(
                (v0[0] - previous_end_velocity[0]).abs() < 1e-2,
                "period {k}: starts at {} rad/s, the last ended at {}",
                v0[0],
                previous_end_velocity[0]
            );
            previous_end_velocity = velocity(&cub, T - 1e-5);
            let mean = (target[0] - cub.from[0]) / T;
            assert!((previous_end_velocity[0] - mean).abs() < 1e-2);
        }
    }

    #[test]
    fn the_target_stays_within_the_joint_limits() {
        let limits = [(-0.2, 0.2); 7];
        let s = Segment::hold([0.0; 7]).next([0.2; 7], T, Interpolation::Cubic);
        let s = s.next([-0.2; 7], T, Interpolation::Cubic);
        for k in 0..=20 {
            let q = s.at(k as f64 * T / 20.0, T, &limits);
            assert!(q.iter().all(|v| (-0.2..=0.2).contains(v)), "{q:?}");
        }
    }

    #[test]
    fn a_command_replay_answers_the_next_sample_and_holds_the_last() {
        let commands: Vec<[f32; 8]> = (0..3)
            .map(|k| {
                let mut c = [k as f32; 8];
                c[7] = if k < 2 { 0.08 } else { 0.0 };
                c
            })
            .collect();
        let mut replay = CommandReplay::new(commands).unwrap();
        assert_eq!(replay.gripper_widths(), (0.0, 0.08f32 as f64));
        let obs = RawObservation {
            image: &[],
            commands: &[],
            joints: &[],
            torques: &[],
        };
        let mut answers = Vec::new();
        for _ in 0..4 {
            match replay.step(&obs).unwrap() {
                Step::Command(c) => answers.push((c.commands[0], c.gripper)),
                Step::NonFinite => panic!("a finite replay answered non-finite"),
            }
        }
        assert_eq!(
            answers.iter().map(|a| a.0).collect::<Vec<_>>(),
            [1.0, 2.0, 2.0, 2.0]
        );
        assert!((answers[0].1 - 0.9).abs() < 1e-6 && (answers[1].1 - 0.1).abs() < 1e-6);
        replay.reset();
        assert!(matches!(replay.step(&obs).unwrap(), Step::Command(c) if c.commands[0] == 1.0));
        assert!(CommandReplay::new(Vec::new()).is_err());
    }

    /// Holds the ready pose and predicts a gripper width inside the hysteresis band,
    /// recording the gripper entry of every command it observes; non-finite after 4 steps.
    struct BandGripper {
        observed: Vec<f32>,
    }

    impl Controller for BandGripper {
        fn reset(&mut self) {
            self.observed.clear();
        }
        fn image_size(&self) -> usize {
            0
        }
        fn gripper_widths(&self) -> (f64, f64) {
            (0.0, 0.08)
        }
        fn set_mixing(&mut self, _alpha: f64) -> Result<(), Error> {
            Ok(())
        }
        fn step(&mut self, observation: &RawObservation<'_>) -> Result<Step, Error> {
            self.observed.push(observation.commands[7]);
            if self.observed.len() > 4 {
                return Ok(Step::NonFinite);
            }
            let mut commands = [0.0f32; 8];
            for (c, q) in commands.iter_mut().zip(panda::READY) {
                *c = q as f32;
            }
            commands[7] = 0.05;
            Ok(Step::Command(Control {
                commands,
                gripper: 0.5,
                points_encoded: Vec::new(),
                points_predicted: Vec::new(),
                hidden: Vec::new(),
            }))
        }
    }

    #[test]
    fn the_model_observes_its_own_gripper_prediction_unless_told_to_observe_the_sent_width() {
        let task = dpl_tasks::task("drawer").unwrap();
        let placement = Placement {
            dx: 0.0,
            dy: 0.0,
            yaw: 0.0,
            split: dpl_tasks::Split::Evaluation,
        };
        for (input, expected) in [
            (GripperInput::Predicted, 0.05f32),
            (GripperInput::Sent, 0.08),
        ] {
            let mut controller = BandGripper {
                observed: Vec::new(),
            };
            let options = RolloutOptions {
                gripper_input: input,
                ..RolloutOptions::default()
            };
            let trial = rollout(&*task, &placement, 0, 7, &mut controller, None, options).unwrap();
            assert_eq!(trial.failure, Some(FailureKind::NanOutput));
            // The first observation is the robot's initial (open) command either way.
            assert!((controller.observed[0] - 0.08).abs() < 1e-6, "{input}");
            for &g in &controller.observed[1..] {
                assert!((g - expected).abs() < 1e-6, "{input}: observed {g}");
            }
        }
    }
}
