//! A running episode: its scene, its control state and what it records, advanced one
//! control period at a time by [`super::rollout`] alone or by [`super::batch`] in lockstep
//! with others.

use super::trial::{GripperInput, RolloutOptions, Trial};
use crate::Error;
use crate::closed_loop::controller::{Control, Controller, Step};
use crate::closed_loop::interpolation::{Segment, start_command};
use crate::closed_loop::metrics::{attention_rate, jerk_sum, rms_jerk};
use crate::scene::CameraKind;
use crate::viz::frames::{attention_view, side_by_side};
use dpl_model::RawObservation;
use dpl_robots::panda;
use dpl_sim::World;
use dpl_sim::render::{Camera, Frame, Renderer};
use dpl_tasks::{EpisodeMonitor, FailureKind, Modality, Placement, Task, TaskScene};
use image::RgbImage;

/// Side of the task view in recorded frames when the controller itself does not look.
const FRAME_VIEW: u32 = 64;
/// Side of the bird's-eye view and of the task view in recorded frames.
const VIEW_SIDE: u32 = 192;

/// Normalised gripper command below which the gripper closes.
pub const GRIPPER_CLOSE: f32 = 0.3;
/// Normalised gripper command above which the gripper opens.
pub const GRIPPER_OPEN: f32 = 0.7;

/// The views one control instant renders: the task camera's frame (for the controller
/// and the record) and the bird's-eye frame (for the record only).
#[derive(Debug, Default)]
pub(super) struct Views {
    pub(super) task: Option<Frame>,
    pub(super) birdseye: Option<Frame>,
}

/// How an episode ended: success, or a failure class.
pub(super) type Ending = Option<FailureKind>;

/// What the controller observes at a control instant besides the image: the measured
/// joints, the last command and the other modality m.
#[derive(Debug)]
pub(super) struct Observed {
    measured: [f32; 8],
    commanded: [f32; 8],
    other: Vec<f32>,
}

impl Observed {
    /// The controller's observation, the image from `views`.
    pub(super) fn raw<'a>(&'a self, views: &'a Views) -> RawObservation<'a> {
        RawObservation {
            image: views.task.as_ref().map_or(&[][..], |f| f.as_raw()),
            commands: &self.commanded,
            joints: &self.measured,
            torques: &self.other,
        }
    }
}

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
pub(super) struct Episode<'t> {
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
    /// What the controller observes as its other modality m.
    modality: Modality,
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
    pub(super) fn start(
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
            modality: controller.modality()?,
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

    /// The scene as it stands.
    pub(super) fn scene(&self) -> &TaskScene {
        &self.scene
    }

    /// The task camera the controller looks through (or the recorded frames' view).
    pub(super) fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Whether a control step renders the task camera.
    pub(super) fn renders(&self) -> bool {
        self.size > 0 || self.options.frames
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

    /// Steps the episode to its end, rendering its views with `renderer`.
    pub(super) fn run(
        &mut self,
        controller: &mut dyn Controller,
        mut renderer: Option<&mut Renderer>,
    ) -> Result<Ending, Error> {
        loop {
            if let Some(end) = self.due_end() {
                return Ok(end);
            }
            let views = match renderer.as_deref_mut() {
                Some(r) if self.renders() => self.render_views(r)?,
                _ => Views::default(),
            };
            if let Some(end) = self.control_period(controller, views)? {
                return Ok(end);
            }
        }
    }

    /// The episode's end, if it is due at this control instant: the jerk window after a
    /// success has passed, the wrist force went past the task's limit before a success,
    /// or the time limit is reached.
    pub(super) fn due_end(&mut self) -> Option<Ending> {
        let time = self.scene.world.time();
        if self.succeeded.is_none() && self.task.success(&self.scene) {
            self.succeeded = Some(self.now());
        }
        if self.succeeded.is_some() && time >= self.options.jerk_window - 1e-9 {
            return Some(None);
        }
        let over_force = self.succeeded.is_none() && self.monitor.over_force(self.task);
        if over_force || time >= self.task.time_limit() - 1e-9 {
            return Some(Some(self.monitor.classify(self.task)));
        }
        None
    }

    /// The cameras this control instant renders (when [`Episode::renders`]): the task
    /// camera, and the bird's-eye view when frames are recorded.
    pub(super) fn cameras(&self) -> (&World, &Camera, Option<&Camera>) {
        let birdseye = self.options.frames.then_some(&self.birdseye);
        (&self.scene.world, &self.camera, birdseye)
    }

    /// This control instant's views, rendered one by one.
    fn render_views(&self, renderer: &mut Renderer) -> Result<Views, Error> {
        let (world, camera, birdseye) = self.cameras();
        Ok(Views {
            task: Some(renderer.render(world, camera)?),
            birdseye: birdseye.map(|c| renderer.render(world, c)).transpose()?,
        })
    }

    /// One control period after the end checks: the controller observes (the rendered
    /// `views`) and its command is applied, then the physics steps to the next control
    /// instant. The episode's end, if it came in the period.
    pub(super) fn control_period(
        &mut self,
        controller: &mut dyn Controller,
        views: Views,
    ) -> Result<Option<Ending>, Error> {
        let observed = self.observe();
        let step = controller.step(&observed.raw(&views))?;
        self.act(&observed, step, views)
    }

    /// What the controller observes at this control instant (besides the image).
    pub(super) fn observe(&self) -> Observed {
        let (measured, commanded, torques) = self.observed_signals();
        let other = self
            .modality
            .rows(&torques, &self.observed_wrench(), 1)
            .unwrap_or_default();
        Observed {
            measured,
            commanded,
            other,
        }
    }

    /// The rest of the control period once the controller has answered `step` to
    /// `observed`: its command applied (or the episode's end at a non-finite one), then the
    /// physics stepped to the next control instant. The episode's end, if it came.
    pub(super) fn act(
        &mut self,
        observed: &Observed,
        step: Step,
        views: Views,
    ) -> Result<Option<Ending>, Error> {
        if let Some(end) = self.control(observed, step, views)? {
            return Ok(Some(end));
        }
        loop {
            match self.physics()? {
                Ok(true) => return Ok(None),
                Ok(false) => {}
                Err(end) => return Ok(Some(end)),
            }
        }
    }

    /// One control instant: the controller's next command applied, or the episode's end at
    /// a non-finite one.
    fn control(
        &mut self,
        observed: &Observed,
        step: Step,
        views: Views,
    ) -> Result<Option<Ending>, Error> {
        let mut out = match step {
            Step::Command(out) if out.commands.iter().all(|v| v.is_finite()) => out,
            _ => return Ok(Some(Some(FailureKind::NanOutput))),
        };
        let k = self.record.joints.len();
        let (hold, blend) = (self.options.hold, self.options.blend_in);
        // The start pose: the arm joints measured at the first step (this one, at k = 0).
        let start = (self.record.joints.first().copied())
            .unwrap_or_else(|| std::array::from_fn(|i| observed.measured[i]));
        out.commands = start_command(out.commands, &observed.measured, &start, k, hold, blend);
        self.record_step(&observed.measured, &out);
        if let (Some(frame), Some(bird)) = (&views.task, views.birdseye)
            && self.options.frames
        {
            let pair = self.view(frame, &bird, &out);
            self.record.frames.push(pair);
        }
        self.apply(&out)?;
        Ok(None)
    }

    /// The measured joints, the last command (its gripper entry per
    /// [`RolloutOptions::gripper_input`]) and the torques, as the controller sees them.
    pub(super) fn observed_signals(&self) -> ([f32; 8], [f32; 8], [f32; 8]) {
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

    /// The wrist wrench of the latest sensor sample (the last step's before the first).
    pub(super) fn observed_wrench(&self) -> [f32; 6] {
        let panda = &self.scene.panda;
        panda
            .sensors()
            .map_or_else(|| panda.step_wrench(), |s| s.wrench)
            .map(|x| x as f32)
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
    fn view(&self, frame: &Frame, birdseye: &Frame, out: &Control) -> RgbImage {
        let side = frame.width();
        let scale = (VIEW_SIDE / side.max(1)).max(1);
        let view = attention_view(
            frame.as_raw(),
            side as usize,
            scale,
            &out.points_encoded,
            &out.points_predicted,
        );
        side_by_side(&view, &birdseye.to_image())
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

    /// The trial of the episode as it stands (its record moves into the trial).
    pub(super) fn finish(
        &mut self,
        index: usize,
        seed: u64,
        placement: &Placement,
        end: Ending,
    ) -> Trial {
        // A success stands whatever happened in the jerk window after it.
        let at = self.succeeded.unwrap_or_else(|| self.now());
        let mut r = std::mem::take(&mut self.record);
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
