//! Closed-loop rollouts: a [`Controller`] drives the simulated Panda.
//!
//! Physics runs at its fixed step, the sensors at 50 Hz and the model at 10 Hz: at every
//! control instant the task camera is rendered and the controller observes (image,
//! measured joints, torques, the last command — the same signals the demonstrations
//! recorded), and its command becomes the joint target, reached by the end of the control
//! period along an interpolated path ([`Interpolation`]: cubic Hermite by default, so the
//! target's velocity is continuous across model steps, or linear, a first-order hold whose
//! velocity jumps at every step).
//!
//! The gripper follows the predicted gripper command through a hysteresis: it closes when
//! the normalised command falls below [`GRIPPER_CLOSE`] and opens when it rises above
//! [`GRIPPER_OPEN`] (eipl's thresholds). What the model observes as the gripper entry of
//! its last command is, by default, its own previous gripper prediction
//! ([`GripperInput::Predicted`]): the demonstrations record a commanded gripper that ramps
//! from open to closed over several model steps, and a model fed back the thresholded
//! width — still fully open until its prediction crosses 0.3 — sees the ramp never start
//! and keeps predicting its first step. [`GripperInput::Sent`] feeds the thresholded width
//! instead.
//!
//! An episode ends at success, at the task's time limit, at a physics blow-up or when the
//! controller produces a non-finite value. An episode that reaches the time limit is
//! classified by the task's [`EpisodeMonitor`] (missed grasp, handle miss, slip/drop,
//! joint-limit hit, timeout).

use super::controller::{Control, Controller, Step};
use super::interpolation::{Interpolation, Segment};
use super::metrics::{attention_rate, jerk_sum, rms_jerk};
use crate::Error;
use crate::parallel::catch_panic;
use crate::scene::CameraKind;
use crate::viz::frames::{attention_view, side_by_side};
use dpl_model::RawObservation;
use dpl_robots::panda;
use dpl_sim::render::{Camera, Frame, Renderer};
use dpl_tasks::{EpisodeMonitor, FailureKind, Placement, PropVariation, Task, TaskScene};
use image::RgbImage;
use serde::{Deserialize, Serialize};

/// Side of the task view in recorded frames when the controller itself does not look.
const FRAME_VIEW: u32 = 64;
/// Side of the bird's-eye view and of the task view in recorded frames.
const VIEW_SIDE: u32 = 192;

/// Normalised gripper command below which the gripper closes.
pub const GRIPPER_CLOSE: f32 = 0.3;
/// Normalised gripper command above which the gripper opens.
pub const GRIPPER_OPEN: f32 = 0.7;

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

fn nan() -> f64 {
    f64::NAN
}

/// Runs one episode so that a fault ends only that episode: an error becomes a
/// [`FailureKind::Error`] trial and a panic a [`FailureKind::Panic`] trial, each with its
/// message.
pub fn guarded(
    index: usize,
    seed: u64,
    placement: &Placement,
    episode: impl FnOnce() -> Result<Trial, Error>,
) -> Trial {
    let fault = |kind, message| Trial::faulted(index, seed, placement, kind, message);
    match catch_panic(episode) {
        Ok(Ok(trial)) => trial,
        Ok(Err(e)) => fault(FailureKind::Error, e.to_string()),
        Err(message) => fault(FailureKind::Panic, message),
    }
}

/// Runs one closed-loop trial of `controller` on `task` at `placement`. The renderer is
/// needed when the controller looks at the image or frames are recorded.
pub fn rollout(
    task: &dyn Task,
    placement: &Placement,
    index: usize,
    seed: u64,
    controller: &mut dyn Controller,
    renderer: Option<&mut Renderer>,
    options: RolloutOptions,
) -> Result<Trial, Error> {
    let mut episode = Episode::start(task, placement, seed, controller, options)?;
    if episode.renders(options) && renderer.is_none() {
        return Err(Error::Run(
            "this rollout renders images but was given no renderer".into(),
        ));
    }
    let end = episode.run(controller, renderer)?;
    Ok(episode.finish(index, seed, placement, end))
}

/// How an episode ended: success, or a failure class.
type Ending = Option<FailureKind>;

/// What an episode records as it runs.
#[derive(Debug, Default)]
struct Record {
    /// TCP positions at the sensor rate.
    tcp: Vec<[f64; 3]>,
    /// Encoded attention points per model step.
    points: Vec<Vec<[f32; 2]>>,
    hidden: Vec<Vec<Vec<f32>>>,
    joints: Vec<[f32; 7]>,
    commands: Vec<[f32; 8]>,
    frames: Vec<RgbImage>,
}

/// A running episode: the scene, the control state and the record.
struct Episode<'t> {
    task: &'t dyn Task,
    options: RolloutOptions,
    scene: TaskScene,
    monitor: EpisodeMonitor,
    /// Side of the image the controller looks at (0: it does not).
    size: u32,
    camera: Camera,
    birdseye: Camera,
    /// Arm joint limits, a little inside the URDF's.
    limits: Vec<(f64, f64)>,
    sensor_dt: f64,
    control_dt: f64,
    /// Gripper widths sent when closed and when open.
    widths: (f64, f64),
    gripper_open: bool,
    segment: Segment,
    since_command: f64,
    last_gripper: Option<f32>,
    record: Record,
    /// Where the record stood when the task succeeded (the episode may drive on through
    /// the jerk window).
    succeeded: Option<AtSuccess>,
}

/// The episode's state at a moment (its success, or its end): the time, the task progress
/// and how long each record was.
#[derive(Debug, Clone, Copy)]
struct AtSuccess {
    time: f64,
    progress: f64,
    tcp: usize,
    points: usize,
    steps: usize,
    frames: usize,
}

impl<'t> Episode<'t> {
    fn start(
        task: &'t dyn Task,
        placement: &Placement,
        seed: u64,
        controller: &mut dyn Controller,
        options: RolloutOptions,
    ) -> Result<Self, Error> {
        let mut scene = task.build(placement, seed)?;
        options.variation.apply(&mut scene)?;
        let mut monitor = EpisodeMonitor::default();
        monitor.observe(task, &scene);
        controller.reset();
        controller.set_mixing(options.alpha)?;
        let size = controller.image_size() as u32;
        let limits = arm_limits(&scene)?;
        let sensor_dt = scene.world.dt() * scene.world.clock().steps_per_sensor() as f64;
        let control_dt = sensor_dt * scene.world.clock().sensors_per_control() as f64;
        let c = scene.panda.commanded();
        let segment = Segment::hold(std::array::from_fn::<f64, 7, _>(|i| c[i]));
        let mut episode = Self {
            task,
            options,
            monitor,
            size,
            camera: task.camera(if size > 0 { size } else { FRAME_VIEW }),
            birdseye: CameraKind::Birdseye.camera_for(Some(task), VIEW_SIDE),
            limits,
            sensor_dt,
            control_dt,
            widths: controller.gripper_widths(),
            gripper_open: true,
            segment,
            since_command: 0.0,
            last_gripper: None,
            record: Record::default(),
            succeeded: None,
            scene,
        };
        episode.push_tcp();
        Ok(episode)
    }

    /// Whether a control step renders the task camera.
    fn renders(&self, options: RolloutOptions) -> bool {
        self.size > 0 || options.frames
    }

    /// The episode's state now.
    fn now(&self) -> AtSuccess {
        AtSuccess {
            time: self.scene.world.time(),
            progress: self.task.progress(&self.scene),
            tcp: self.record.tcp.len(),
            points: self.record.points.len(),
            steps: self.record.joints.len(),
            frames: self.record.frames.len(),
        }
    }

    fn push_tcp(&mut self) {
        let p = self.scene.panda.tcp_pose().translation.vector;
        self.record.tcp.push([p.x, p.y, p.z]);
    }

    /// Steps the episode to its end.
    fn run(
        &mut self,
        controller: &mut dyn Controller,
        mut renderer: Option<&mut Renderer>,
    ) -> Result<Ending, Error> {
        let mut control_due = true;
        loop {
            if control_due && let Some(end) = self.control(controller, renderer.as_deref_mut())? {
                return Ok(end);
            }
            match self.physics()? {
                Ok(due) => control_due = due,
                Err(end) => return Ok(end),
            }
        }
    }

    /// One control instant: the episode's end, or the controller's next command applied.
    fn control(
        &mut self,
        controller: &mut dyn Controller,
        renderer: Option<&mut Renderer>,
    ) -> Result<Option<Ending>, Error> {
        let time = self.scene.world.time();
        if self.succeeded.is_none() && self.task.success(&self.scene) {
            self.succeeded = Some(self.now());
        }
        if self.succeeded.is_some() && time >= self.options.jerk_window - 1e-9 {
            return Ok(Some(None));
        }
        if time >= self.task.time_limit() - 1e-9 {
            return Ok(Some(Some(self.monitor.classify(self.task))));
        }
        let (measured, commanded, torques) = self.observed_signals();
        let mut renderer = renderer.filter(|_| self.renders(self.options));
        let frame = match renderer.as_deref_mut() {
            Some(r) => Some(r.render(&self.scene.world, &self.camera)?),
            None => None,
        };
        let observation = RawObservation {
            image: frame.as_ref().map_or(&[][..], |f| f.as_raw()),
            commands: &commanded,
            joints: &measured,
            torques: &torques,
        };
        let out = match controller.step(&observation)? {
            Step::Command(out) if out.commands.iter().all(|v| v.is_finite()) => out,
            _ => return Ok(Some(Some(FailureKind::NanOutput))),
        };
        self.record_step(&measured, &out);
        if let (Some(r), Some(frame)) = (renderer, &frame)
            && self.options.frames
        {
            let pair = self.view(r, frame, &out)?;
            self.record.frames.push(pair);
        }
        self.apply(&out)?;
        Ok(None)
    }

    /// The measured joints, the last command (its gripper entry per
    /// [`RolloutOptions::gripper_input`]) and the torques, as the controller sees them.
    fn observed_signals(&self) -> ([f32; 8], [f32; 8], [f32; 8]) {
        let panda = &self.scene.panda;
        let (m, c, t) = match panda.sensors() {
            Some(s) => (s.measured, s.commanded, s.torques),
            None => (panda.measured(), panda.commanded(), panda.step_torques()),
        };
        let f = |v: [f64; 8]| v.map(|x| x as f32);
        let (m, mut c, t) = (f(m), f(c), f(t));
        if let (GripperInput::Predicted, Some(g)) = (self.options.gripper_input, self.last_gripper)
        {
            c[7] = g;
        }
        (m, c, t)
    }

    fn record_step(&mut self, measured: &[f32; 8], out: &Control) {
        if !out.points_encoded.is_empty() {
            self.record.points.push(out.points_encoded.clone());
        }
        self.record
            .joints
            .push(std::array::from_fn(|i| measured[i]));
        self.record.commands.push(out.commands);
        self.last_gripper = Some(out.commands[7]);
        if self.options.hidden {
            self.record.hidden.push(out.hidden.clone());
        }
    }

    /// The recorded frame of a model step: the task view with the attention points beside
    /// the bird's-eye view.
    fn view(
        &self,
        renderer: &mut Renderer,
        frame: &Frame,
        out: &Control,
    ) -> Result<RgbImage, Error> {
        let side = frame.width();
        let scale = (VIEW_SIDE / side.max(1)).max(1);
        let view = attention_view(
            frame.as_raw(),
            side as usize,
            scale,
            &out.points_encoded,
            &out.points_predicted,
        );
        let bird = renderer
            .render(&self.scene.world, &self.birdseye)?
            .to_image();
        Ok(side_by_side(&view, &bird))
    }

    /// Makes `out` the arm's next target and sends the gripper width its hysteresis gives.
    fn apply(&mut self, out: &Control) -> Result<(), Error> {
        let limits = &self.limits;
        let target: [f64; 7] =
            std::array::from_fn(|i| (out.commands[i] as f64).clamp(limits[i].0, limits[i].1));
        self.segment = self
            .segment
            .next(target, self.control_dt, self.options.interpolation);
        self.since_command = 0.0;
        let g = out.gripper;
        if self.gripper_open && g < GRIPPER_CLOSE {
            self.gripper_open = false;
        } else if !self.gripper_open && g > GRIPPER_OPEN {
            self.gripper_open = true;
        }
        let (closed_width, open_width) = self.widths;
        let width = if self.gripper_open {
            open_width
        } else {
            closed_width
        };
        self.scene
            .panda
            .command_gripper(width)
            .map_err(|e| Error::Run(format!("gripper command: {e}")))
    }

    /// One physics step along the segment: whether a control instant is due next, or the
    /// episode's end at a blow-up.
    fn physics(&mut self) -> Result<Result<bool, Ending>, Error> {
        self.since_command += self.scene.world.dt();
        let q = self
            .segment
            .at(self.since_command, self.control_dt, &self.limits);
        self.scene
            .panda
            .command_joints(&q)
            .map_err(|e| Error::Run(format!("joint command: {e}")))?;
        let tick = self.scene.world.step_with(&mut self.scene.panda);
        if tick.sensor {
            self.push_tcp();
            self.monitor.observe(self.task, &self.scene);
            let runaway = self.scene.world.find_blow_up(50.0).is_some();
            let tcp = self.record.tcp.last();
            if runaway || tcp.is_some_and(|p| p.iter().any(|v| !v.is_finite())) {
                return Ok(Err(Some(FailureKind::BlowUp)));
            }
        }
        Ok(Ok(tick.control))
    }

    fn finish(self, index: usize, seed: u64, placement: &Placement, end: Ending) -> Trial {
        // A success stands whatever happened in the jerk window after it.
        let at = self.succeeded.unwrap_or_else(|| self.now());
        let mut r = self.record;
        let window = if self.options.jerk_window > 0.0 {
            let samples = (self.options.jerk_window / self.sensor_dt + 1e-6).floor() as usize + 1;
            &r.tcp[..samples.min(r.tcp.len())]
        } else {
            &r.tcp[..at.tcp]
        };
        let rms = rms_jerk(window, self.sensor_dt);
        r.tcp.truncate(at.tcp);
        r.points.truncate(at.points);
        r.joints.truncate(at.steps);
        r.commands.truncate(at.steps);
        r.hidden.truncate(at.steps.min(r.hidden.len()));
        r.frames.truncate(at.frames);
        let success = self.succeeded.is_some();
        Trial {
            index,
            seed,
            offset: [placement.dx, placement.dy],
            error: None,
            success,
            progress: at.progress,
            duration: at.time,
            failure: if success { None } else { end },
            jerk: jerk_sum(&r.tcp, self.sensor_dt),
            rms_jerk: rms,
            attention_rate: if r.points.is_empty() {
                f64::NAN
            } else {
                attention_rate(&r.points, self.control_dt)
            },
            model_steps: r.joints.len(),
            tracking_error: f64::NAN,
            joints: r.joints,
            commands: r.commands,
            hidden: r.hidden,
            frames: r.frames,
        }
    }
}

/// The Panda's arm joint limits, 1e-4 inside the URDF's so targets never sit on a stop.
fn arm_limits(scene: &TaskScene) -> Result<Vec<(f64, f64)>, Error> {
    let tree = scene.panda.tree();
    let chain = tree
        .chain_to(panda::TCP_FRAME)
        .map_err(|e| Error::Run(format!("panda: {e}")))?;
    Ok(chain
        .movable
        .iter()
        .map(|&j| {
            let l = tree.joints[j].limits;
            (l.lower + 1e-4, l.upper - 1e-4)
        })
        .collect())
}

#[cfg(test)]
mod tests {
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

    #[test]
    fn a_faulted_trial_reads_back_from_its_json_with_nan_metrics() {
        let t = Trial::faulted(2, 9, &placement(), FailureKind::Panic, "boom".into());
        let json = serde_json::to_string(&t).unwrap();
        assert!(json.contains("\"jerk\":null"), "{json}");
        let back: Trial = serde_json::from_str(&json).unwrap();
        assert!(back.jerk.is_nan() && back.progress.is_nan());
        assert_eq!((back.index, back.failure), (2, Some(FailureKind::Panic)));
        assert_eq!(back.error.as_deref(), Some("boom"));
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
