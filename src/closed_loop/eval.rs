//! Closed-loop evaluation: trials at seeded random placements in parallel over CPU cores
//! (each trial with its own world, renderer and policy, so results do not depend on the
//! number of threads), the paper's metrics, the scripted demonstrator's jerk at the same
//! placements as the reference, and the PCA of the hidden states of one episode.

use super::controller::CommandReplay;
use super::interpolation::Interpolation;
use super::metrics::{jerk_sum, mean_std, pca, rms_jerk};
pub use super::rollout::TrialPlan;
use super::rollout::{
    BatchTrial, GripperInput, RolloutOptions, Trial, guarded, model_workers, rollout, rollout_batch,
};
use crate::Error;
use crate::json::{f64_or_nan, vec_f64_or_nan};
use crate::parallel::thread_pool;
use crate::run::{check_task, files::write_file};
use crate::viz::plot::{PcaPanel, pca_figure};
use dpl_model::{Checkpoint, Policy};
use dpl_sim::render::{Renderer, RendererConfig};
use dpl_tasks::{DemoOptions, Placement, Task, run_demo};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Options of an evaluation.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Number of trials.
    pub trials: usize,
    /// Seed of the placements and scenes.
    pub seed: u64,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Write one GIF per trial here.
    pub gif_dir: Option<PathBuf>,
    /// With `gif_dir`: record and write the first this many trials' GIFs only (`None`:
    /// every trial's). The trials are the same either way.
    pub gif_trials: Option<usize>,
    /// Write the PCA figure of trial 0's hidden states here.
    pub pca_dir: Option<PathBuf>,
    /// Write one per-step CSV per trial (measured joints and commands at the model rate) here.
    pub trace_dir: Option<PathBuf>,
    /// Input mixing α.
    pub alpha: f64,
    /// How the joint targets are interpolated between model steps.
    pub interpolation: Interpolation,
    /// What the model observes as the gripper entry of its last command.
    pub gripper_input: GripperInput,
    /// Blend the first this many commands in from the measured pose (models and the 10 Hz
    /// replay alike; [`crate::closed_loop::interpolation::blend_in`]); 0: off.
    pub blend_in: usize,
    /// Hold the first this many commands at the start pose before the blend-in (models
    /// and the 10 Hz replay alike; [`crate::closed_loop::interpolation::start_command`]);
    /// 0: off.
    pub hold: usize,
    /// Placements spread: 1 = the training square.
    pub range_scale: f64,
    /// How the trials are stepped: in lockstep batches (the default: all of them in one)
    /// or each alone on a worker. The trials are the same either way, bit for bit.
    pub batching: Batching,
    /// The scripted demonstrator's references computed beforehand ([`references`]), for
    /// evaluating several models at the same placements; computed here when absent or
    /// made for other placements, control rate, interpolation or blend-in.
    pub references: Option<std::sync::Arc<References>>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            trials: 36,
            seed: 0,
            threads: None,
            gif_dir: None,
            gif_trials: None,
            pca_dir: None,
            trace_dir: None,
            alpha: 1.0,
            interpolation: Interpolation::default(),
            gripper_input: GripperInput::default(),
            blend_in: 0,
            hold: 0,
            range_scale: 1.0,
            references: None,
            batching: Batching::default(),
        }
    }
}

/// How an evaluation steps its trials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Batching {
    /// Every trial in one lockstep batch ([`rollout_batch`]).
    #[default]
    All,
    /// Lockstep batches of this many trials, one after another.
    Of(usize),
    /// Each trial alone ([`rollout`]) on a worker thread with its own renderer: the loop
    /// before batching, kept for comparison.
    Sequential,
}

impl Batching {
    /// Trials per lockstep batch for `trials` trials (`None`: sequential); at most
    /// [`RECORDING_BATCH`] while more trials than that record frames, whose GIFs are
    /// written per batch.
    fn width(self, trials: usize, recording: bool) -> Option<usize> {
        let width = match self {
            Self::All => trials,
            Self::Of(n) => n.min(trials),
            Self::Sequential => return None,
        };
        let cap = if recording {
            RECORDING_BATCH
        } else {
            usize::MAX
        };
        Some(width.clamp(1, cap))
    }
}

/// The most trials one lockstep batch holds while their frames are recorded for GIFs (a
/// trial's frames are kept until its batch ends).
pub const RECORDING_BATCH: usize = 4;

/// Mean ± standard deviation over trials.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Stat {
    /// Mean.
    #[serde(deserialize_with = "f64_or_nan")]
    pub mean: f64,
    /// Standard deviation (population).
    #[serde(deserialize_with = "f64_or_nan")]
    pub std: f64,
}

impl Stat {
    fn of(v: &[f64]) -> Self {
        let (mean, std) = mean_std(v);
        Self { mean, std }
    }

    /// No values (a report from before the statistic existed).
    fn nan() -> Self {
        Self {
            mean: f64::NAN,
            std: f64::NAN,
        }
    }
}

/// The PCA of one cell's hidden states over an episode.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PcaSummary {
    /// The cell.
    pub cell: String,
    /// Jerk of the 3-component trajectory at 10 Hz (1/s⁶).
    #[serde(deserialize_with = "f64_or_nan")]
    pub jerk: f64,
    /// Variance explained by each component.
    #[serde(deserialize_with = "vec_f64_or_nan")]
    pub explained: Vec<f64>,
}

/// The scripted demonstrations replayed through the closed-loop controller.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReplayReference {
    /// Successes / replayed demonstrations.
    #[serde(deserialize_with = "f64_or_nan")]
    pub success_rate: f64,
    /// TCP jerk sum (m²/s⁶).
    pub jerk: Stat,
    /// RMS jerk (m/s³) over the jerk windows.
    #[serde(default = "Stat::nan")]
    pub rms_jerk: Stat,
    /// Failure reasons and their counts.
    pub failures: BTreeMap<String, usize>,
}

/// An evaluation's results, as `dpl eval --json` writes them (and `dpl reproduce` reads
/// them back to resume).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalReport {
    /// Task.
    pub task: String,
    /// Model variant (`i`, `ii`, `iii`).
    pub model: String,
    /// Its other modality m (`torques`, `wrench`, `torques+wrench`; reports written
    /// before it read as `torques`).
    #[serde(default = "torques_modality")]
    pub modality: String,
    /// Epochs the model was trained.
    pub epochs: usize,
    /// Seed.
    pub seed: u64,
    /// How the joint targets were interpolated between model steps.
    pub interpolation: Interpolation,
    /// What the model observed as the gripper entry of its last command.
    pub gripper_input: GripperInput,
    /// How many first commands were blended in from the measured pose (0: none).
    #[serde(default)]
    pub blend_in: usize,
    /// How many first commands were held at the start pose (0: none).
    #[serde(default)]
    pub hold: usize,
    /// Every trial.
    pub trials: Vec<Trial>,
    /// Trials evaluated.
    pub trial_count: usize,
    /// Trials that succeeded.
    pub successes: usize,
    /// Successes / trials.
    #[serde(deserialize_with = "f64_or_nan")]
    pub success_rate: f64,
    /// TCP jerk sum (m²/s⁶) over trials.
    pub jerk: Stat,
    /// RMS jerk of the TCP (m/s³) over each placement's jerk window (the scripted
    /// demonstration's duration there), over trials.
    #[serde(default = "Stat::nan")]
    pub rms_jerk: Stat,
    /// Attention time-varying rate (1/s) over trials.
    pub attention_rate: Stat,
    /// Joint-space distance to the scripted demonstration (rad) over trials.
    pub tracking_error: Stat,
    /// The scripted demonstrator's jerk at the same placements (m²/s⁶).
    pub demo_jerk: Stat,
    /// The scripted demonstrator's RMS jerk over its own duration (the jerk window, m/s³).
    #[serde(default = "Stat::nan")]
    pub demo_rms_jerk: Stat,
    /// The scripted demonstrations at the same placements replayed through the closed loop
    /// at the model rate (their commands sampled at 10 Hz, the same interpolation and
    /// gripper hysteresis): what a perfect imitation would score.
    pub replay: ReplayReference,
    /// Failure reasons and their counts.
    pub failures: BTreeMap<String, usize>,
    /// Hidden-state PCA of trial 0, per cell.
    pub pca: Vec<PcaSummary>,
    /// Wall-clock seconds.
    #[serde(deserialize_with = "f64_or_nan")]
    pub wall_seconds: f64,
    /// Simulated seconds per wall second (all trials).
    #[serde(deserialize_with = "f64_or_nan")]
    pub realtime_factor: f64,
}

/// The task `task_name`, refusing a checkpoint trained on another one or no trials.
fn task_for(ckpt: &Checkpoint, task_name: &str, trials: usize) -> Result<Box<dyn Task>, Error> {
    let task = dpl_tasks::task(task_name)?;
    check_task(ckpt, task.name())?;
    if trials == 0 {
        return Err(Error::Run("--trials must be at least 1".into()));
    }
    Ok(task)
}

/// The control period of a checkpoint's task (s).
fn control_dt(ckpt: &Checkpoint) -> f64 {
    1.0 / ckpt.meta.task.control_hz.max(1e-9)
}

/// Runs `options.trials` closed-loop trials of `ckpt` on `task_name` at the seed's
/// placements, in parallel, and returns them in trial order — the trials of [`evaluate`]
/// without the demonstrator references, the PCA or the aggregates (what a checkpoint
/// selection needs).
pub fn run_trials(
    ckpt: &Checkpoint,
    task_name: &str,
    options: &EvalOptions,
) -> Result<Vec<Trial>, Error> {
    let task = task_for(ckpt, task_name, options.trials)?;
    let setup = TrialSetup::new(task.as_ref(), options)?;
    trials_on(ckpt, task.as_ref(), options, &setup, &[])
}

/// The trials of [`run_trials`] at the placements and scene seeds of `setup`, on its pool,
/// stepped as `options.batching` says; trial i drives on through `windows[i]` seconds
/// after a success (none: it stops there).
fn trials_on(
    ckpt: &Checkpoint,
    task: &dyn Task,
    options: &EvalOptions,
    setup: &TrialSetup,
    windows: &[f64],
) -> Result<Vec<Trial>, Error> {
    let recorded = match (&options.gif_dir, options.gif_trials) {
        (None, _) => 0,
        (Some(_), Some(n)) => n.min(options.trials),
        (Some(_), None) => options.trials,
    };
    let specs: Vec<BatchTrial<'_>> = (0..options.trials)
        .map(|i| BatchTrial {
            index: i,
            seed: setup.seeds[i],
            placement: &setup.placements[i],
            options: RolloutOptions {
                frames: i < recorded,
                hidden: i == 0 && options.pca_dir.is_some(),
                alpha: options.alpha,
                interpolation: options.interpolation,
                gripper_input: options.gripper_input,
                jerk_window: windows.get(i).copied().unwrap_or(0.0),
                blend_in: options.blend_in,
                hold: options.hold,
                ..RolloutOptions::default()
            },
        })
        .collect();
    // Recorded frames are kept until their batch ends: many recorded trials cap the batch.
    let recording = recorded > RECORDING_BATCH;
    let mut trials = match options.batching.width(options.trials, recording) {
        Some(width) => batched_trials(ckpt, task, options, setup, &specs, width)?,
        None => sequential_trials(ckpt, task, options, setup, &specs)?,
    };
    trials.sort_by_key(|t| t.index);
    Ok(trials)
}

/// The trials in lockstep batches of `width`: `width` policies and a renderer per thread
/// for all of them.
fn batched_trials(
    ckpt: &Checkpoint,
    task: &dyn Task,
    options: &EvalOptions,
    setup: &TrialSetup,
    specs: &[BatchTrial<'_>],
    width: usize,
) -> Result<Vec<Trial>, Error> {
    let (mut policies, mut renderers) =
        model_workers(ckpt, width, setup.pool.current_num_threads())?;
    setup.pool.install(|| {
        let mut trials = Vec::with_capacity(specs.len());
        for batch in specs.chunks(width) {
            let controllers = &mut policies[..batch.len()];
            for mut trial in rollout_batch(task, batch, controllers, &mut renderers)? {
                write_trial_files(&mut trial, options, control_dt(ckpt))?;
                trials.push(trial);
            }
        }
        Ok(trials)
    })
}

/// Each trial alone on a worker of the pool, every worker with its renderer and policy.
fn sequential_trials(
    ckpt: &Checkpoint,
    task: &dyn Task,
    options: &EvalOptions,
    setup: &TrialSetup,
    specs: &[BatchTrial<'_>],
) -> Result<Vec<Trial>, Error> {
    let device = dpl_model::burn::prelude::Device::default();
    setup.pool.install(|| {
        specs
            .par_iter()
            .map_init(
                || -> Result<(Renderer, Policy), Error> {
                    Ok((
                        Renderer::new(RendererConfig::default())?,
                        Policy::from_checkpoint(ckpt, &device)?,
                    ))
                },
                |state, t| {
                    let (renderer, policy) =
                        state.as_mut().map_err(|e| Error::Run(e.to_string()))?;
                    let mut trial = guarded(t.index, t.seed, t.placement, || {
                        rollout(
                            task,
                            t.placement,
                            t.index,
                            t.seed,
                            policy,
                            Some(renderer),
                            t.options,
                        )
                    });
                    write_trial_files(&mut trial, options, control_dt(ckpt))?;
                    Ok(trial)
                },
            )
            .collect()
    })
}

/// A trial's GIF (its frames are dropped once written) and per-step trace, where asked for.
fn write_trial_files(
    trial: &mut Trial,
    options: &EvalOptions,
    control_dt: f64,
) -> Result<(), Error> {
    let i = trial.index;
    if let Some(dir) = &options.gif_dir
        && !trial.frames.is_empty()
    {
        let path = dir.join(format!("trial_{i:02}.gif"));
        dpl_sim::render::save_gif(&trial.frames, 100, &path)?;
        trial.frames.clear();
    }
    if let Some(dir) = &options.trace_dir {
        let path = dir.join(format!("trial_{i:02}.csv"));
        write_file(&path, trace_csv(trial, control_dt).as_bytes())?;
    }
    Ok(())
}

/// Evaluates a checkpoint on `task` (which must be the task it was trained on).
///
/// The scripted demonstrator runs first at the same placements: its jerk is the reference,
/// its commands replayed at the model rate through the same closed loop are the second
/// reference, and its duration at each placement is that placement's jerk window — every
/// controller's RMS jerk there is taken over the first that many seconds.
pub fn evaluate(
    ckpt: &Checkpoint,
    task_name: &str,
    options: &EvalOptions,
) -> Result<EvalReport, Error> {
    let task = task_for(ckpt, task_name, options.trials)?;
    let task: &dyn Task = task.as_ref();
    let setup = TrialSetup::new(task, options)?;
    let key = ReferenceKey::new(task.name(), options, control_dt(ckpt));
    let computed;
    let demos: &[Option<DemoReference>] = match &options.references {
        Some(r) if r.key == key && r.demos.len() >= options.trials => &r.demos[..options.trials],
        _ => {
            computed = reference_set(task, &setup, control_dt(ckpt), options);
            &computed
        }
    };
    let windows: Vec<f64> = demos
        .iter()
        .map(|d| jerk_window(task, d.as_ref().map(|d| d.duration)))
        .collect();
    let started = std::time::Instant::now();
    let mut trials = trials_on(ckpt, task, options, &setup, &windows)?;
    let wall = started.elapsed().as_secs_f64();
    for (t, demo) in trials.iter_mut().zip(demos) {
        if let Some(d) = demo
            && !t.joints.is_empty()
        {
            t.tracking_error = tracking_error(&t.joints, &d.joints, control_dt(ckpt), d.dt);
        }
    }
    let pca = match (&options.pca_dir, trials.first_mut()) {
        (Some(dir), Some(first)) => hidden_state_pca(ckpt, task, first, dir)?,
        _ => Vec::new(),
    };
    Ok(summarise(ckpt, task, options, trials, demos, pca, wall))
}

/// What an evaluation report without [`EvalReport::modality`] evaluated.
fn torques_modality() -> String {
    dpl_tasks::Modality::Torques.name().into()
}

/// The report of an evaluation's trials beside the demonstrator's references.
fn summarise(
    ckpt: &Checkpoint,
    task: &dyn Task,
    options: &EvalOptions,
    trials: Vec<Trial>,
    demos: &[Option<DemoReference>],
    pca: Vec<PcaSummary>,
    wall: f64,
) -> EvalReport {
    let demo_jerk: Vec<f64> = demos.iter().flatten().map(|d| d.jerk).collect();
    let demo_rms_jerk: Vec<f64> = demos
        .iter()
        .flatten()
        .map(|d| d.rms_jerk)
        .filter(|v| v.is_finite())
        .collect();
    let replays: Vec<&Trial> = demos.iter().flatten().map(|d| &d.replay).collect();
    let replay = ReplayReference {
        success_rate: replays.iter().filter(|t| t.success).count() as f64
            / replays.len().max(1) as f64,
        jerk: Stat::of(&finite(replays.iter().copied(), |t| t.jerk)),
        rms_jerk: Stat::of(&finite(replays.iter().copied(), |t| t.rms_jerk)),
        failures: failure_counts(replays.iter().copied()),
    };
    let successes = trials.iter().filter(|t| t.success).count();
    // Faulted episodes have no metrics (NaN): the statistics are over the others, the
    // success rate over all.
    let simulated: f64 = finite(&trials, |t| t.duration).iter().sum();
    EvalReport {
        task: task.name().to_string(),
        model: ckpt.meta.model.variant.name().to_string(),
        modality: ckpt.meta.task.modality.clone(),
        epochs: ckpt.meta.epoch,
        seed: options.seed,
        interpolation: options.interpolation,
        gripper_input: options.gripper_input,
        blend_in: options.blend_in,
        hold: options.hold,
        trial_count: trials.len(),
        successes,
        success_rate: successes as f64 / trials.len() as f64,
        jerk: Stat::of(&finite(&trials, |t| t.jerk)),
        rms_jerk: Stat::of(&finite(&trials, |t| t.rms_jerk)),
        attention_rate: Stat::of(&finite(&trials, |t| t.attention_rate)),
        tracking_error: Stat::of(&finite(&trials, |t| t.tracking_error)),
        demo_jerk: Stat::of(&demo_jerk),
        demo_rms_jerk: Stat::of(&demo_rms_jerk),
        replay,
        failures: failure_counts(&trials),
        pca,
        wall_seconds: wall,
        realtime_factor: if wall > 0.0 { simulated / wall } else { 0.0 },
        trials,
    }
}

/// The PCA of trial `first`'s hidden states, per recurrent cell (its hidden states are
/// taken), with the figure of every cell's trajectory in the PC1–PC2 plane written to
/// `dir/pca_<task>_<model>.png` (the paper's Fig. 4).
fn hidden_state_pca(
    ckpt: &Checkpoint,
    task: &dyn Task,
    first: &mut Trial,
    dir: &Path,
) -> Result<Vec<PcaSummary>, Error> {
    let device = dpl_model::burn::prelude::Device::default();
    let names = Policy::from_checkpoint(ckpt, &device)?.cell_names();
    let hidden = std::mem::take(&mut first.hidden);
    let dt = control_dt(ckpt);
    let mut summaries = Vec::new();
    let mut panels = Vec::new();
    for (c, name) in names.iter().enumerate() {
        let states: Vec<Vec<f32>> = hidden.iter().map(|h| h[c].clone()).collect();
        let (projected, explained) = pca(&states, 3);
        summaries.push(PcaSummary {
            cell: name.clone(),
            jerk: jerk_sum(&projected, dt),
            explained: explained.clone(),
        });
        panels.push(PcaPanel {
            name: name.clone(),
            points: projected,
            explained,
        });
    }
    let variant = ckpt.meta.model.variant;
    let title = format!("{} model {variant}: hidden states of trial 0", task.name());
    let figure = pca_figure(&title, &panels, dt)?;
    let path = dir.join(format!("pca_{}_{}.png", task.name(), variant.name()));
    dpl_sim::render::save_png(&figure, &path)?;
    Ok(summaries)
}

/// The finite values of `metric` over `trials` (faulted episodes have NaN metrics).
fn finite<'a>(trials: impl IntoIterator<Item = &'a Trial>, metric: fn(&Trial) -> f64) -> Vec<f64> {
    trials
        .into_iter()
        .map(metric)
        .filter(|v| v.is_finite())
        .collect()
}

/// How many of `trials` failed for each reason.
pub(crate) fn failure_counts<'a>(
    trials: impl IntoIterator<Item = &'a Trial>,
) -> BTreeMap<String, usize> {
    let mut counts = BTreeMap::new();
    for f in trials.into_iter().filter_map(|t| t.failure) {
        *counts.entry(f.name().to_string()).or_insert(0) += 1;
    }
    counts
}

/// The scripted demonstration at one evaluation placement.
#[derive(Debug, Clone)]
struct DemoReference {
    /// TCP jerk sum of the demonstration at the sensor rate (m²/s⁶).
    jerk: f64,
    /// Its RMS jerk (m/s³).
    rms_jerk: f64,
    /// Its duration (s): the placement's jerk window.
    duration: f64,
    /// Measured joints at the sensor rate.
    joints: Vec<[f32; 8]>,
    /// Sensor period (s).
    dt: f64,
    /// The demonstration's commands replayed through the closed loop at the model rate.
    replay: Trial,
}

/// What a set of demonstrator references was computed for.
#[derive(Debug, Clone, PartialEq)]
struct ReferenceKey {
    task: String,
    seed: u64,
    range_scale: u64,
    control_dt: u64,
    interpolation: Interpolation,
    blend_in: usize,
    hold: usize,
}

impl ReferenceKey {
    fn new(task: &str, options: &EvalOptions, control_dt: f64) -> Self {
        Self {
            task: task.to_string(),
            seed: options.seed,
            range_scale: options.range_scale.to_bits(),
            control_dt: control_dt.to_bits(),
            interpolation: options.interpolation,
            blend_in: options.blend_in,
            hold: options.hold,
        }
    }
}

/// The scripted demonstrator at a seed's first evaluation placements — its jerk and its
/// commands replayed at the model rate — which every model evaluated there shares.
#[derive(Debug, Clone)]
pub struct References {
    key: ReferenceKey,
    demos: Vec<Option<DemoReference>>,
}

/// Computes the references of [`evaluate`] with `options` (its task, trials, seed, spread,
/// interpolation, blend-in and threads) at `control_hz`, to pass in [`EvalOptions::references`].
pub fn references(
    task_name: &str,
    options: &EvalOptions,
    control_hz: f64,
) -> Result<References, Error> {
    let task = dpl_tasks::task(task_name)?;
    let setup = TrialSetup::new(task.as_ref(), options)?;
    let control_dt = 1.0 / control_hz.max(1e-9);
    Ok(References {
        key: ReferenceKey::new(task.name(), options, control_dt),
        demos: reference_set(task.as_ref(), &setup, control_dt, options),
    })
}

/// The trials [`evaluate`] runs with `options` (its task, trials, seed and spread) on
/// `task_name`, in trial order: their scenes and placements, and their jerk windows from
/// the scripted demonstrator run at each placement (in parallel on `options.threads`).
///
/// ```no_run
/// use dpl_testbed::closed_loop::eval::{EvalOptions, trial_plan};
/// // The protocol's test trials of training seed 0 (docs/evaluation.md).
/// let options = EvalOptions { trials: 36, seed: 20_000, ..EvalOptions::default() };
/// let plan = trial_plan("drawer", &options)?;
/// assert_eq!(plan.len(), 36);
/// assert!(plan.iter().all(|t| t.jerk_window > 0.0));
/// # Ok::<(), dpl_testbed::Error>(())
/// ```
pub fn trial_plan(task_name: &str, options: &EvalOptions) -> Result<Vec<TrialPlan>, Error> {
    let task = dpl_tasks::task(task_name)?;
    let task = task.as_ref();
    let setup = TrialSetup::new(task, options)?;
    let windows: Vec<f64> = setup.pool.install(|| {
        (0..options.trials)
            .into_par_iter()
            .map(|i| {
                let demo = run_demo(
                    task,
                    &setup.placements[i],
                    setup.seeds[i],
                    DemoOptions::default(),
                );
                jerk_window(task, demo.ok().map(|(_, rec, _)| demo_duration(&rec)))
            })
            .collect()
    });
    Ok((0..options.trials)
        .map(|i| TrialPlan {
            index: i,
            seed: setup.seeds[i],
            placement: setup.placements[i],
            jerk_window: windows[i],
        })
        .collect())
}

/// A placement's jerk window: the scripted demonstration's duration there, or the task's
/// time limit where the demonstrator failed.
fn jerk_window(task: &dyn Task, demo_duration: Option<f64>) -> f64 {
    demo_duration.unwrap_or_else(|| task.time_limit())
}

/// A recorded demonstration's duration (s): its first to its last sensor sample.
fn demo_duration(rec: &dpl_tasks::Recording) -> f64 {
    rec.tcp.len().saturating_sub(1) as f64 * rec.dt
}

/// The trials' placements and scene seeds, and the thread pool they run on.
struct TrialSetup {
    placements: Vec<Placement>,
    seeds: Vec<u64>,
    pool: rayon::ThreadPool,
}

impl TrialSetup {
    fn new(task: &dyn Task, options: &EvalOptions) -> Result<Self, Error> {
        let placements =
            task.placements()?
                .evaluation(options.trials, options.seed, options.range_scale);
        let seeds = (0..options.trials)
            .map(|i| {
                options
                    .seed
                    .wrapping_mul(1_000_003)
                    .wrapping_add(i as u64 + 1)
            })
            .collect();
        Ok(Self {
            placements,
            seeds,
            pool: thread_pool(options.threads)?,
        })
    }
}

/// [`demo_reference`] at every placement of `setup`, in parallel.
fn reference_set(
    task: &dyn Task,
    setup: &TrialSetup,
    control_dt: f64,
    options: &EvalOptions,
) -> Vec<Option<DemoReference>> {
    setup.pool.install(|| {
        (0..options.trials)
            .into_par_iter()
            .map(|i| {
                demo_reference(
                    task,
                    &setup.placements[i],
                    i,
                    setup.seeds[i],
                    control_dt,
                    options,
                )
            })
            .collect()
    })
}

/// Runs the scripted demonstration at `placement` and replays its commands, sampled at
/// the model rate, through the closed loop with `options`' interpolation and blend-in.
/// `None` when the demonstrator itself fails.
fn demo_reference(
    task: &dyn Task,
    placement: &Placement,
    index: usize,
    seed: u64,
    control_dt: f64,
    options: &EvalOptions,
) -> Option<DemoReference> {
    let (_, rec, _) = run_demo(task, placement, seed, DemoOptions::default()).ok()?;
    let p: Vec<[f64; 3]> = rec
        .tcp
        .iter()
        .map(|t| [t[0] as f64, t[1] as f64, t[2] as f64])
        .collect();
    let factor = ((control_dt / rec.dt).round() as usize).max(1);
    let duration = demo_duration(&rec);
    let replay = guarded(index, seed, placement, || {
        let mut controller = CommandReplay::new(rec.downsample(factor).commands)?;
        rollout(
            task,
            placement,
            index,
            seed,
            &mut controller,
            None,
            RolloutOptions {
                interpolation: options.interpolation,
                jerk_window: duration,
                blend_in: options.blend_in,
                hold: options.hold,
                ..RolloutOptions::default()
            },
        )
    });
    Some(DemoReference {
        jerk: jerk_sum(&p, rec.dt),
        rms_jerk: rms_jerk(&p, rec.dt),
        duration,
        joints: rec.joints,
        dt: rec.dt,
        replay,
    })
}

/// Mean over the model steps of ‖q(k·Δt_model) − q_demo(k·Δt_model)‖ over the arm joints;
/// the demonstration holds its last sample after it ends.
pub fn tracking_error(trial: &[[f32; 7]], demo: &[[f32; 8]], control_dt: f64, demo_dt: f64) -> f64 {
    if trial.is_empty() || demo.is_empty() {
        return f64::NAN;
    }
    let sum: f64 = trial
        .iter()
        .enumerate()
        .map(|(k, q)| {
            let i = ((k as f64 * control_dt / demo_dt).round() as usize).min(demo.len() - 1);
            (0..7)
                .map(|j| ((q[j] - demo[i][j]) as f64).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum();
    sum / trial.len() as f64
}

/// One trial's per-step trace: time, measured arm joints and the command at every model step.
pub fn trace_csv(trial: &Trial, control_dt: f64) -> String {
    let mut s = String::from("step,time");
    for j in 1..=7 {
        s.push_str(&format!(",q{j}"));
    }
    for j in 1..=7 {
        s.push_str(&format!(",command{j}"));
    }
    s.push_str(",width_command\n");
    for (k, (q, c)) in trial.joints.iter().zip(&trial.commands).enumerate() {
        s.push_str(&format!("{k},{:.3}", k as f64 * control_dt));
        for v in q.iter().chain(c) {
            s.push_str(&format!(",{v:.6}"));
        }
        s.push('\n');
    }
    s
}

/// Per-trial CSV rows.
pub fn trials_csv(report: &EvalReport) -> String {
    let mut s = String::from(
        "task,model,trial,seed,dx,dy,success,progress,duration,failure,jerk,attention_rate,tracking_error,rms_jerk\n",
    );
    for t in &report.trials {
        s.push_str(&format!(
            "{},{},{},{},{:.4},{:.4},{},{:.4},{:.2},{},{:.6},{:.6},{:.5},{:.6}\n",
            report.task,
            report.model,
            t.index,
            t.seed,
            t.offset[0],
            t.offset[1],
            t.success,
            t.progress,
            t.duration,
            t.failure.map_or("", |f| f.name()),
            t.jerk,
            t.attention_rate,
            t.tracking_error,
            t.rms_jerk
        ));
    }
    s
}
