//! Episodes stepped from outside, one control period per call: the interface of a
//! gymnasium environment (the Python package's `dpl/<Task>-v0`).
//!
//! An [`Env`] is the closed loop of [`super::rollout`] with the controller turned inside
//! out: instead of asking a [`Controller`] for the next command, it returns the
//! observation (the task camera's image, measured joints, the last command, torques —
//! what the demonstrations record and what `dpl eval` feeds the model) and takes the next
//! action (seven joint targets and the gripper width, raw units) through the same 10 Hz
//! interface: interpolated joint targets, the gripper hysteresis, the episode's end at
//! success, at the time limit or at a blow-up. A [`VecEnv`] holds N of them: their actions
//! applied and physics stepped in parallel on a rayon pool, their cameras rendered as the
//! tiles of one pass per renderer. Episode k's observations and outcome do not depend on N,
//! on its neighbours or on the thread count (tested): each world steps on one thread and a
//! tile is byte for byte the frame rendered alone.

use super::episode::{Episode, Views};
use super::trial::{GripperInput, RolloutOptions, Trial, TrialPlan};
use crate::Error;
use crate::closed_loop::controller::{Control, Controller, Step};
use crate::closed_loop::interpolation::Interpolation;
use crate::parallel::catch_panic;
use crate::scene::CameraKind;
use crate::viz::frames::side_by_side;
use dpl_model::RawObservation;
use dpl_robots::panda;
use dpl_sim::World;
use dpl_sim::render::{Camera, Frame, Renderer, RendererConfig};
use dpl_tasks::{FailureKind, Placement, Task};
use image::RgbImage;
use rayon::prelude::*;

/// Side of each of the two views [`Env::render`] puts side by side (task camera,
/// bird's-eye camera).
pub const RENDER_SIDE: u32 = 192;

/// Largest task-camera image side an environment renders.
pub const MAX_IMAGE_SIZE: u32 = 512;

/// How an environment observes and acts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvOptions {
    /// Side of the task camera's image (pixels; 0: no image).
    pub image_size: u32,
    /// How the joint targets are interpolated between actions.
    pub interpolation: Interpolation,
    /// What the observation's last command holds as its gripper entry.
    pub gripper_input: GripperInput,
    /// Gripper widths (m) sent when closed and when open; the action's gripper width is
    /// normalised over them for the hysteresis (`dpl eval` uses the model's training
    /// range: [`crate::closed_loop::controller::Controller::gripper_widths`]).
    pub gripper_widths: (f64, f64),
    /// Blend the first this many actions in from the measured pose, as `dpl eval
    /// --blend-in` does (`dpl reproduce`'s profiles: 5); 0: every action as given.
    pub blend_in: usize,
    /// Hold the first this many actions at the start pose before the blend-in, as `dpl
    /// eval --hold` does; 0: none.
    pub hold: usize,
}

impl Default for EnvOptions {
    fn default() -> Self {
        Self {
            image_size: 64,
            interpolation: Interpolation::default(),
            gripper_input: GripperInput::default(),
            gripper_widths: (0.0, panda::MAX_WIDTH),
            blend_in: 0,
            hold: 0,
        }
    }
}

impl EnvOptions {
    fn check(&self) -> Result<(), Error> {
        if self.image_size > MAX_IMAGE_SIZE {
            return Err(Error::Run(format!(
                "image size {} px is over the largest, {MAX_IMAGE_SIZE}",
                self.image_size
            )));
        }
        let (closed, open) = self.gripper_widths;
        if !(closed.is_finite() && open.is_finite() && closed >= 0.0 && open > closed) {
            return Err(Error::Run(format!(
                "gripper widths ({closed}, {open}) m: need 0 <= closed < open"
            )));
        }
        Ok(())
    }
}

/// The bounds of an action: the Panda's seven arm joint limits (rad, from its URDF) and
/// the gripper's width range (m). Joint targets outside are clamped into the limits.
pub fn action_bounds() -> Result<([f32; 8], [f32; 8]), Error> {
    let model = panda::model()?;
    let tree = model.tree();
    let chain = tree.chain_to(panda::TCP_FRAME)?;
    let (mut low, mut high) = ([0.0f32; 8], [panda::MAX_WIDTH as f32; 8]);
    for (k, &j) in chain.movable.iter().take(7).enumerate() {
        let l = tree.joints[j].limits;
        (low[k], high[k]) = (l.lower as f32, l.upper as f32);
    }
    Ok((low, high))
}

/// What the controller sees at a control instant, in the datasets' units.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// The task camera's image, `[S, S, 3]` RGB (empty when the image size is 0).
    pub image: Vec<u8>,
    /// Measured joints (rad) and gripper width (m).
    pub joints: [f32; 8],
    /// The last command: joint targets and gripper width.
    pub commands: [f32; 8],
    /// Joint torques (N·m) and grip force (N).
    pub torques: [f32; 8],
    /// The wrist force/torque sensor's wrench: fx fy fz (N), tx ty tz (N·m) in the hand
    /// frame.
    pub wrench: [f32; 6],
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq)]
enum End {
    /// At the task's success (terminated).
    Success,
    /// At the time limit, with the failure class (truncated).
    TimeLimit(FailureKind),
    /// At a fault of the physics (terminated).
    Fault(FailureKind),
}

/// An episode's state after a reset or a step.
#[derive(Debug, Clone)]
pub struct Status {
    /// Simulated time (s).
    pub time: f64,
    /// The task's progress in its unit (lift height m, drawer travel m, door angle rad).
    pub progress: f64,
    /// The dense reward: the progress as a fraction of the task's goal, clamped to 0 … 1
    /// (1 once the prop is where success needs it).
    pub reward: f64,
    /// Whether the task has succeeded.
    pub success: bool,
    /// The episode ended at success or at a physics fault.
    pub terminated: bool,
    /// The episode reached the task's time limit.
    pub truncated: bool,
    /// The failure class of an episode that ended without success.
    pub failure: Option<FailureKind>,
    /// Where the props are.
    pub placement: Placement,
    /// The scene's seed.
    pub seed: u64,
    /// The ended episode as a trial (success, jerk, duration, steps), once it ended.
    pub trial: Option<Box<Trial>>,
}

/// The controller inside an [`Env`]: answers a control step with the action it was given.
#[derive(Debug)]
struct Actions {
    image_size: u32,
    widths: (f64, f64),
    next: Option<[f32; 8]>,
}

impl Controller for Actions {
    fn reset(&mut self) {
        self.next = None;
    }
    fn image_size(&self) -> usize {
        self.image_size as usize
    }
    fn gripper_widths(&self) -> (f64, f64) {
        self.widths
    }
    fn set_mixing(&mut self, _alpha: f64) -> Result<(), Error> {
        Ok(())
    }
    fn step(&mut self, _observation: &RawObservation<'_>) -> Result<Step, Error> {
        let action = self
            .next
            .take()
            .ok_or_else(|| Error::Run("a control step without an action".into()))?;
        Ok(Step::Command(Control::of_commands(action, self.widths)))
    }
}

/// A running (or ended) episode of an [`Env`].
struct Running {
    episode: Episode<'static>,
    views: Views,
    end: Option<End>,
    placement: Placement,
    seed: u64,
    /// The trial's index in its evaluation (0 outside one).
    index: usize,
    trial: Option<Box<Trial>>,
}

/// One environment: a task's episode stepped one control period per [`Env::act`]. It
/// renders nothing itself: a [`VecEnv`] renders the views of all its environments.
pub struct Env {
    task: &'static dyn Task,
    options: EnvOptions,
    actions: Actions,
    running: Option<Running>,
}

impl std::fmt::Debug for Env {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Env")
            .field("task", &self.task.name())
            .field("options", &self.options)
            .field("running", &self.running.is_some())
            .finish()
    }
}

impl Env {
    /// An environment of the task named `task` (no episode yet: [`Env::begin`] one).
    pub fn new(task: &str, options: EnvOptions) -> Result<Self, Error> {
        options.check()?;
        let task = dpl_tasks::static_task(task).map_err(|e| Error::Task(Box::new(e)))?;
        Ok(Self {
            task,
            options,
            actions: Actions {
                image_size: options.image_size,
                widths: options.gripper_widths,
                next: None,
            },
            running: None,
        })
    }

    /// The task.
    pub fn task(&self) -> &'static dyn Task {
        self.task
    }

    /// The options.
    pub fn options(&self) -> &EnvOptions {
        &self.options
    }

    /// The placement an episode seeded with `seed` gets when none is given: drawn
    /// uniformly in the task's placement square from the seed.
    pub fn default_placement(&self, seed: u64) -> Result<Placement, Error> {
        let set = self.task.placements()?;
        set.evaluation(1, seed, 1.0)
            .pop()
            .ok_or_else(|| Error::Run("no placement drawn".into()))
    }

    /// Starts an episode: the scene built from `seed` with the props at `placement`
    /// (default: [`Env::default_placement`]). Its first view still has to be rendered.
    pub fn begin(&mut self, seed: u64, placement: Option<Placement>) -> Result<(), Error> {
        let placement = match placement {
            Some(p) => p,
            None => self.default_placement(seed)?,
        };
        self.start(TrialPlan {
            index: 0,
            seed,
            placement,
            jerk_window: 0.0,
        })
    }

    /// Starts the episode of an evaluation's trial ([`crate::closed_loop::eval::trial_plan`]):
    /// its scene, placement and jerk window, so that with the evaluation's options (its
    /// interpolation, blend-in and hold) and the same actions it is the trial `dpl eval`
    /// runs, bit for bit. A success before the window's end drives on to it (the episode
    /// ends there, terminated, with the success standing), as the evaluation's trials do.
    pub fn begin_trial(&mut self, plan: &TrialPlan) -> Result<(), Error> {
        let limit = self.task.time_limit();
        if !(plan.jerk_window >= 0.0 && plan.jerk_window <= limit) {
            return Err(Error::Run(format!(
                "a trial's jerk window is a duration within the task's time limit ({limit} s), \
                 not {} s",
                plan.jerk_window
            )));
        }
        self.start(*plan)
    }

    fn start(&mut self, plan: TrialPlan) -> Result<(), Error> {
        let TrialPlan {
            index,
            seed,
            placement,
            jerk_window,
        } = plan;
        let options = RolloutOptions {
            interpolation: self.options.interpolation,
            gripper_input: self.options.gripper_input,
            jerk_window,
            blend_in: self.options.blend_in,
            hold: self.options.hold,
            ..RolloutOptions::default()
        };
        self.running = None;
        let episode = Episode::start(self.task, &placement, seed, &mut self.actions, options)?;
        self.running = Some(Running {
            episode,
            views: Views::default(),
            end: None,
            placement,
            seed,
            index,
            trial: None,
        });
        Ok(())
    }

    fn running(&self) -> Result<&Running, Error> {
        self.running.as_ref().ok_or_else(no_episode)
    }

    /// Refuses an action the environment cannot take now: no episode, an ended one, or
    /// an action that is not 8 finite values.
    pub fn check_action(&self, action: &[f32]) -> Result<(), Error> {
        let running = self.running()?;
        if running.end.is_some() {
            return Err(Error::Run(
                "the episode has ended (terminated or truncated): call reset() before step()"
                    .into(),
            ));
        }
        if action.len() != 8 {
            return Err(Error::Run(format!(
                "an action is 8 values (7 joint targets in rad, the gripper width in m), not {}",
                action.len()
            )));
        }
        if let Some(i) = action.iter().position(|v| !v.is_finite()) {
            return Err(Error::Run(format!(
                "action entry {i} is {}: actions must be finite",
                action[i]
            )));
        }
        Ok(())
    }

    /// Applies `action` at this control instant and steps the physics to the next one
    /// (joint targets clamped into the joint limits, the gripper through its hysteresis).
    pub fn act(&mut self, action: &[f32]) -> Result<(), Error> {
        self.check_action(action)?;
        let running = self.running.as_mut().ok_or_else(no_episode)?;
        self.actions.next = Some(std::array::from_fn(|i| action[i]));
        let views = std::mem::take(&mut running.views);
        let ending = running.episode.control_period(&mut self.actions, views)?;
        running.end = match ending {
            Some(kind) => Some(End::Fault(kind.unwrap_or(FailureKind::Error))),
            None => match running.episode.due_end() {
                Some(None) => Some(End::Success),
                Some(Some(kind)) => Some(End::TimeLimit(kind)),
                None => None,
            },
        };
        Ok(())
    }

    /// The task camera this control instant renders, when the environment observes
    /// images.
    pub fn view_request(&self) -> Option<(&World, &Camera)> {
        let running = self.running.as_ref()?;
        (self.options.image_size > 0)
            .then(|| (&running.episode.scene().world, running.episode.camera()))
    }

    /// Gives the environment its task camera's frame of this control instant.
    pub fn set_view(&mut self, frame: Frame) {
        if let Some(r) = self.running.as_mut() {
            r.views.task = Some(frame);
        }
    }

    /// The observation at this control instant.
    pub fn observation(&self) -> Result<Observation, Error> {
        let running = self.running()?;
        let (joints, commands, torques) = running.episode.observed_signals();
        let wrench = running.episode.observed_wrench();
        let image = match (&running.views.task, self.options.image_size) {
            (_, 0) => Vec::new(),
            (Some(frame), _) => frame.as_raw().to_vec(),
            (None, _) => {
                return Err(Error::Run(
                    "the task camera was not rendered at this control instant".into(),
                ));
            }
        };
        Ok(Observation {
            image,
            joints,
            commands,
            torques,
            wrench,
        })
    }

    /// The episode's state; once it ended, also its trial.
    pub fn status(&mut self) -> Result<Status, Error> {
        let task = self.task;
        let running = self.running.as_mut().ok_or_else(no_episode)?;
        if let (Some(end), None) = (running.end, &running.trial) {
            let failure = match end {
                End::Success => None,
                End::TimeLimit(k) | End::Fault(k) => Some(k),
            };
            let trial =
                running
                    .episode
                    .finish(running.index, running.seed, &running.placement, failure);
            running.trial = Some(Box::new(trial));
        }
        let scene = running.episode.scene();
        let end = running.end;
        let progress = task.progress(scene);
        Ok(Status {
            time: scene.world.time(),
            progress,
            reward: (progress / task.progress_goal()).clamp(0.0, 1.0),
            success: end == Some(End::Success),
            terminated: matches!(end, Some(End::Success | End::Fault(_))),
            truncated: matches!(end, Some(End::TimeLimit(_))),
            failure: match end {
                Some(End::TimeLimit(k) | End::Fault(k)) => Some(k),
                _ => None,
            },
            placement: running.placement,
            seed: running.seed,
            trial: running.trial.clone(),
        })
    }

    /// The scene now as two views side by side, each [`RENDER_SIDE`] px: the task camera
    /// and the bird's-eye camera (gymnasium's `rgb_array`).
    pub fn render(&self, renderer: &mut Renderer) -> Result<RgbImage, Error> {
        let running = self.running()?;
        let world = &running.episode.scene().world;
        let task_view = renderer.render(world, &self.task.camera(RENDER_SIDE))?;
        let birdseye = CameraKind::Birdseye.camera_for(Some(self.task), RENDER_SIDE);
        let bird = renderer.render(world, &birdseye)?;
        Ok(side_by_side(&task_view.to_image(), &bird.to_image()))
    }
}

/// What one environment of a [`VecEnv`] does in a step: reset to a new episode, or act.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command<'a> {
    /// Start an episode from this seed (and placement).
    Reset(u64, Option<Placement>),
    /// Start an evaluation's trial ([`Env::begin_trial`]).
    Trial(TrialPlan),
    /// Apply this action.
    Act(&'a [f32]),
}

/// N environments of one task stepped together.
pub struct VecEnv {
    envs: Vec<Env>,
    renderers: Vec<Renderer>,
    pool: rayon::ThreadPool,
}

impl std::fmt::Debug for VecEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VecEnv")
            .field("envs", &self.envs)
            .field("renderers", &self.renderers.len())
            .finish()
    }
}

impl VecEnv {
    /// `n` environments of `task` on a pool of `threads` (all cores when `None`), with one
    /// renderer per thread (at most one per environment).
    pub fn new(
        task: &str,
        n: usize,
        options: EnvOptions,
        threads: Option<usize>,
    ) -> Result<Self, Error> {
        if n == 0 {
            return Err(Error::Run(
                "a vector environment needs at least one environment".into(),
            ));
        }
        let envs = (0..n)
            .map(|_| Env::new(task, options))
            .collect::<Result<Vec<_>, _>>()?;
        let pool = crate::parallel::thread_pool(threads)?;
        let renderers = (0..pool.current_num_threads().clamp(1, n))
            .map(|_| Renderer::new(RendererConfig::default()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            envs,
            renderers,
            pool,
        })
    }

    /// The number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether it holds no environment (never: [`VecEnv::new`] refuses that).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Environment `i`.
    pub fn env(&self, i: usize) -> Option<&Env> {
        self.envs.get(i)
    }

    /// One step of every environment: environment k follows `commands[k]`, then all views
    /// are rendered; each environment's observation and status, in order. Every command is
    /// checked before anything moves, so a refused one leaves all environments as they were.
    pub fn step(&mut self, commands: &[Command<'_>]) -> Result<Vec<(Observation, Status)>, Error> {
        if commands.len() != self.envs.len() {
            return Err(Error::Run(format!(
                "{} commands for {} environments",
                commands.len(),
                self.envs.len()
            )));
        }
        for (k, (env, c)) in self.envs.iter().zip(commands).enumerate() {
            if let Command::Act(action) = c {
                env.check_action(action)
                    .map_err(|e| Error::Run(format!("environment {k}: {e}")))?;
            }
        }
        let envs = &mut self.envs;
        let moved: Vec<Result<(), Error>> = self.pool.install(|| {
            envs.par_iter_mut()
                .zip(commands.par_iter())
                .map(|(env, c)| {
                    guard(|| match *c {
                        Command::Reset(seed, placement) => env.begin(seed, placement),
                        Command::Trial(plan) => env.begin_trial(&plan),
                        Command::Act(action) => env.act(action),
                    })
                })
                .collect()
        });
        for (k, r) in moved.into_iter().enumerate() {
            r.map_err(|e| Error::Run(format!("environment {k}: {e}")))?;
        }
        self.render_views()?;
        self.envs
            .iter_mut()
            .map(|env| Ok((env.observation()?, env.status()?)))
            .collect()
    }

    /// Renders the task cameras of every environment that observes images: one tiled pass
    /// per renderer, the renderers' groups in parallel.
    fn render_views(&mut self) -> Result<(), Error> {
        let looking: Vec<usize> = (0..self.envs.len())
            .filter(|&k| self.envs[k].view_request().is_some())
            .collect();
        let per = looking.len().div_ceil(self.renderers.len()).max(1);
        let envs = &self.envs;
        let renderers = &mut self.renderers;
        let frames: Vec<Result<Vec<Frame>, Error>> = self.pool.install(|| {
            looking
                .par_chunks(per)
                .zip(renderers.par_iter_mut())
                .map(|(ks, renderer)| {
                    let views: Vec<(&World, &Camera)> =
                        ks.iter().filter_map(|&k| envs[k].view_request()).collect();
                    guard(|| super::batch::tiles(renderer, &views))
                })
                .collect()
        });
        let mut frames = frames
            .into_iter()
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .flatten();
        for &k in &looking {
            let frame = frames
                .next()
                .ok_or_else(|| Error::Run("a view was not rendered".into()))?;
            self.envs[k].set_view(frame);
        }
        Ok(())
    }

    /// Environment `i`'s scene as [`Env::render`] shows it.
    pub fn render(&mut self, i: usize) -> Result<RgbImage, Error> {
        let env = self
            .envs
            .get(i)
            .ok_or_else(|| Error::Run(format!("no environment {i}")))?;
        env.render(&mut self.renderers[0])
    }
}

fn no_episode() -> Error {
    Error::Run("no episode: call reset() first".into())
}

/// Runs `f`, its panic turned into an error.
fn guard<T>(f: impl FnOnce() -> Result<T, Error>) -> Result<T, Error> {
    catch_panic(f).unwrap_or_else(|message| Err(Error::Run(format!("panicked: {message}"))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::controller::CommandReplay;
    use dpl_tasks::DemoOptions;

    fn replay(task: &dyn Task, p: &Placement, seed: u64) -> CommandReplay {
        let options = DemoOptions {
            image_size: 0,
            ..DemoOptions::default()
        };
        let (_, rec, _) = dpl_tasks::run_demo(task, p, seed, options).unwrap();
        CommandReplay::new(rec.downsample(5).commands).unwrap()
    }

    /// Steps the one environment of `vec` with `controller`'s commands, from the step
    /// that gave `out`, until its episode ends; its last status.
    fn drive_to_end(
        vec: &mut VecEnv,
        controller: &mut CommandReplay,
        mut out: Vec<(Observation, Status)>,
    ) -> Status {
        let none = RawObservation {
            image: &[],
            commands: &[],
            joints: &[],
            torques: &[],
        };
        while out[0].1.trial.is_none() {
            let Step::Command(c) = controller.step(&none).unwrap() else {
                panic!("a finite replay")
            };
            out = vec.step(&[Command::Act(&c.commands)]).unwrap();
        }
        out.swap_remove(0).1
    }

    /// An environment driven by the scripted replay's actions gives the trial
    /// `rollout` gives the same replay, bit for bit, and refuses to go on once it ended.
    #[test]
    fn an_env_stepped_by_a_replay_is_the_rollout_of_that_replay() {
        let task = dpl_tasks::static_task("drawer").unwrap();
        let seed = 17;
        let env = Env::new("drawer", EnvOptions::default()).unwrap();
        let placement = env.default_placement(seed).unwrap();
        let mut controller = replay(task, &placement, seed);
        let options = EnvOptions {
            gripper_widths: controller.gripper_widths(),
            ..EnvOptions::default()
        };
        let mut vec = VecEnv::new("drawer", 1, options, Some(1)).unwrap();
        let rollout_options = RolloutOptions {
            jerk_window: 0.0,
            ..RolloutOptions::default()
        };
        let mut alone = replay(task, &placement, seed);
        let expected =
            super::super::rollout(task, &placement, 0, seed, &mut alone, None, rollout_options)
                .unwrap();
        assert!(expected.success);
        let out = vec.step(&[Command::Reset(seed, None)]).unwrap();
        assert_eq!(out[0].0.image.len(), 64 * 64 * 3);
        controller.reset();
        let status = &drive_to_end(&mut vec, &mut controller, out);
        assert!(status.success && status.terminated && !status.truncated);
        let json = |t: &Trial| serde_json::to_string(t).unwrap();
        assert_eq!(json(status.trial.as_deref().unwrap()), json(&expected));
        let again = vec.step(&[Command::Act(&[0.0; 8])]).unwrap_err();
        assert!(again.to_string().contains("call reset()"), "{again}");
        let bad = vec.step(&[Command::Reset(seed, None), Command::Reset(seed, None)]);
        assert!(bad.is_err());
    }

    /// A trial started with [`Command::Trial`] in an environment that blends in is the
    /// trial `rollout` runs with that jerk window and blend-in, bit for bit: its success
    /// drives on to the window's end, and it keeps its index. A window that is not a
    /// duration is refused.
    #[test]
    fn a_planned_trial_is_the_rollout_with_its_window_and_blend_in() {
        let task = dpl_tasks::static_task("drawer").unwrap();
        let env = Env::new("drawer", EnvOptions::default()).unwrap();
        let plan = TrialPlan {
            index: 3,
            seed: 29,
            placement: env.default_placement(29).unwrap(),
            jerk_window: 9.0,
        };
        let mut controller = replay(task, &plan.placement, plan.seed);
        let options = EnvOptions {
            gripper_widths: controller.gripper_widths(),
            image_size: 0,
            blend_in: 5,
            ..EnvOptions::default()
        };
        let rollout_options = RolloutOptions {
            jerk_window: plan.jerk_window,
            blend_in: 5,
            ..RolloutOptions::default()
        };
        let mut alone = replay(task, &plan.placement, plan.seed);
        let expected = super::super::rollout(
            task,
            &plan.placement,
            plan.index,
            plan.seed,
            &mut alone,
            None,
            rollout_options,
        )
        .unwrap();
        assert!(expected.success && expected.duration < plan.jerk_window - 1.0);
        let mut vec = VecEnv::new("drawer", 1, options, Some(1)).unwrap();
        let out = vec.step(&[Command::Trial(plan)]).unwrap();
        let status = &drive_to_end(&mut vec, &mut controller, out);
        assert!(status.success && status.terminated);
        assert!(status.time >= plan.jerk_window - 1e-9, "{}", status.time);
        let json = |t: &Trial| serde_json::to_string(t).unwrap();
        assert_eq!(json(status.trial.as_deref().unwrap()), json(&expected));
        assert_eq!(status.trial.as_ref().unwrap().index, 3);
        for window in [-1.0, f64::NAN, f64::INFINITY, 12.5] {
            let bad = TrialPlan {
                jerk_window: window,
                ..plan
            };
            let e = vec.step(&[Command::Trial(bad)]).unwrap_err();
            assert!(e.to_string().contains("jerk window"), "{e}");
        }
    }

    #[test]
    fn bad_actions_and_options_are_refused_before_anything_moves() {
        let mut vec = VecEnv::new("door", 2, EnvOptions::default(), Some(2)).unwrap();
        let before = vec
            .step(&[Command::Reset(1, None), Command::Reset(2, None)])
            .unwrap();
        let hold = before[0].0.commands;
        for (action, message) in [
            (&[0.0f32; 7][..], "8 values"),
            (&[f32::NAN; 8][..], "finite"),
        ] {
            let e = vec
                .step(&[Command::Act(&hold), Command::Act(action)])
                .unwrap_err();
            assert!(e.to_string().contains(message), "{e}");
        }
        let after = vec
            .step(&[Command::Act(&hold), Command::Act(&before[1].0.commands)])
            .unwrap();
        assert!((after[0].1.time - 0.1).abs() < 1e-9, "{}", after[0].1.time);
        assert!(Env::new("nope", EnvOptions::default()).is_err());
        let big = EnvOptions {
            image_size: MAX_IMAGE_SIZE + 1,
            ..EnvOptions::default()
        };
        assert!(Env::new("door", big).is_err());
        assert!(VecEnv::new("door", 0, EnvOptions::default(), None).is_err());
        let (low, high) = action_bounds().unwrap();
        assert!(low.iter().zip(&high).all(|(l, h)| l < h));
        assert_eq!((low[7], high[7]), (0.0, panda::MAX_WIDTH as f32));
    }
}
