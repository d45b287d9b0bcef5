//! Randomised-placement stress runs: many episodes of a task, each drawn from its own seed
//! (placement in the — optionally widened — square, prop yaw, friction and mass), driven by
//! the scripted demonstrator or a trained model, in parallel. Every episode ends with a
//! success or a class of the failure taxonomy ([`FailureKind`]); a fault (error, panic,
//! blow-up, NaN, IK failure) ends only its own episode. The report lists the seeds of
//! every failure so that each one can be replayed exactly ([`replay`]).

use super::rollout::{
    BatchTrial, RolloutOptions, Trial, guarded, model_workers, rollout, rollout_batch,
};
use crate::Error;
use crate::parallel::{catch_panic, thread_pool};
use crate::run::check_task;
use crate::viz::heatmap::{Heatmap, heatmap};
use dpl_model::{Checkpoint, Policy};
use dpl_sim::render::{Renderer, RendererConfig};
use dpl_tasks::stress::episode_seed;
use dpl_tasks::{DemoOptions, EpisodeSpec, FailureKind, StressRanges, Task, TaskError, run_demo};
use image::RgbImage;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};

/// Who drives the robot.
#[derive(Debug, Clone, Copy)]
pub enum StressPolicy<'a> {
    /// The scripted demonstrator (via-points → min-jerk → IK), no images.
    Scripted,
    /// A trained model in closed loop at 10 Hz.
    Model(&'a Checkpoint),
}

impl StressPolicy<'_> {
    /// `scripted` or `model (i)` etc.
    pub fn label(&self) -> String {
        match self {
            Self::Scripted => "scripted".into(),
            Self::Model(c) => format!("model ({})", c.meta.model.variant.name()),
        }
    }
}

/// One stress episode's result.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeResult {
    /// Index in the run.
    pub index: usize,
    /// What it was drawn from (seed, placement, variation).
    #[serde(flatten)]
    pub spec: EpisodeSpec,
    /// Whether the task succeeded.
    pub success: bool,
    /// Why not.
    pub failure: Option<FailureKind>,
    /// The message of an error, panic or IK failure.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The task's progress measure at the end.
    pub progress: f64,
    /// Simulated seconds.
    pub duration: f64,
}

/// The results of one task in a stress run.
#[derive(Debug, Clone, Serialize)]
pub struct TaskStress {
    /// Task name.
    pub task: String,
    /// Episodes asked for.
    pub requested: usize,
    /// Episodes run (fewer when interrupted).
    pub episodes: usize,
    /// Successful episodes.
    pub successes: usize,
    /// successes / episodes.
    pub success_rate: f64,
    /// Episodes that panicked.
    pub panics: usize,
    /// Episodes whose model output was NaN.
    pub nan: usize,
    /// Seeds of the failed episodes, by failure class.
    pub failures: BTreeMap<String, Vec<u64>>,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
    /// Every episode.
    #[serde(skip)]
    pub results: Vec<EpisodeResult>,
}

impl TaskStress {
    fn new(task: &str, requested: usize, mut results: Vec<EpisodeResult>, wall: f64) -> Self {
        results.sort_by_key(|r| r.index);
        let mut failures: BTreeMap<String, Vec<u64>> = BTreeMap::new();
        for r in &results {
            if let Some(f) = r.failure {
                failures
                    .entry(f.name().to_string())
                    .or_default()
                    .push(r.spec.seed);
            }
        }
        let count = |k: FailureKind| results.iter().filter(|r| r.failure == Some(k)).count();
        let successes = results.iter().filter(|r| r.success).count();
        Self {
            task: task.to_string(),
            requested,
            episodes: results.len(),
            successes,
            success_rate: if results.is_empty() {
                f64::NAN
            } else {
                successes as f64 / results.len() as f64
            },
            panics: count(FailureKind::Panic),
            nan: count(FailureKind::NanOutput),
            failures,
            wall_seconds: wall,
            results,
        }
    }
}

impl TaskStress {
    /// The success-versus-offset heat map of the task's episodes over the placement square
    /// scaled by `range_scale` (the training square outlined when it is wider).
    pub fn heatmap(&self, range_scale: f64) -> Result<RgbImage, Error> {
        let half = dpl_tasks::task(&self.task)?.placements()?.side() / 2.0;
        let episodes: Vec<([f64; 2], bool)> = self
            .results
            .iter()
            .map(|r| ([r.spec.placement.dx, r.spec.placement.dy], r.success))
            .collect();
        let title = format!(
            "{}: {}/{} succeeded ({:.1} %)",
            self.task,
            self.successes,
            self.episodes,
            100.0 * self.success_rate
        );
        heatmap(&Heatmap {
            title,
            half_side: half * range_scale.max(1e-9),
            training_half_side: half,
            episodes: &episodes,
        })
    }
}

/// A whole stress run.
#[derive(Debug, Clone, Serialize)]
pub struct StressReport {
    /// Who drove (`scripted`, `model (iii)`).
    pub policy: String,
    /// The run's seed.
    pub seed: u64,
    /// What the episodes were drawn from.
    pub ranges: StressRanges,
    /// Whether the run was stopped before every episode ran (Ctrl-C).
    pub interrupted: bool,
    /// Per task.
    pub tasks: Vec<TaskStress>,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
}

impl StressReport {
    /// The report as JSON: the totals over tasks at the top level (`episodes`,
    /// `successes`, `success_rate`, `panics`, `nan`, `failures: {class: [seeds]}`), then
    /// the run's parameters and each task's own totals under `tasks`.
    pub fn to_json(&self) -> serde_json::Value {
        let episodes: usize = self.tasks.iter().map(|t| t.episodes).sum();
        let successes: usize = self.tasks.iter().map(|t| t.successes).sum();
        let mut failures: BTreeMap<String, Vec<u64>> = BTreeMap::new();
        for t in &self.tasks {
            for (k, seeds) in &t.failures {
                failures.entry(k.clone()).or_default().extend(seeds);
            }
        }
        let tasks: serde_json::Map<String, serde_json::Value> = self
            .tasks
            .iter()
            .map(|t| {
                (
                    t.task.clone(),
                    serde_json::to_value(t).unwrap_or(serde_json::Value::Null),
                )
            })
            .collect();
        serde_json::json!({
            "episodes": episodes,
            "successes": successes,
            "success_rate": if episodes == 0 { f64::NAN } else { successes as f64 / episodes as f64 },
            "panics": self.tasks.iter().map(|t| t.panics).sum::<usize>(),
            "nan": self.tasks.iter().map(|t| t.nan).sum::<usize>(),
            "failures": failures,
            "interrupted": self.interrupted,
            "policy": self.policy,
            "seed": self.seed,
            "ranges": self.ranges,
            "wall_seconds": self.wall_seconds,
            "tasks": tasks,
        })
    }
}

/// Options of [`stress`].
pub struct StressOptions<'a> {
    /// Episodes per task.
    pub episodes: usize,
    /// The run's seed (each episode's seed is derived from it, the task and the index).
    pub seed: u64,
    /// What episodes are drawn from.
    pub ranges: StressRanges,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Set (e.g. by Ctrl-C) to stop: running episodes finish (a model's whole running
    /// batch), the rest are skipped.
    pub stop: Option<&'a AtomicBool>,
    /// Called after every episode.
    pub progress: &'a (dyn Fn(&EpisodeResult) + Sync),
}

impl std::fmt::Debug for StressOptions<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StressOptions")
            .field("episodes", &self.episodes)
            .field("seed", &self.seed)
            .field("ranges", &self.ranges)
            .field("threads", &self.threads)
            .finish_non_exhaustive()
    }
}

/// Runs one episode of `task` from `spec`: it never fails, a fault becomes the episode's
/// failure class. With `frames`, the task view (and for a model the bird's-eye view) of
/// every model step is returned for a GIF.
pub fn run_episode(
    task: &dyn Task,
    index: usize,
    spec: &EpisodeSpec,
    policy: &mut Option<Policy>,
    renderer: Option<&mut Renderer>,
    frames: bool,
) -> (EpisodeResult, Vec<RgbImage>) {
    match policy {
        None => scripted_episode(task, index, spec, renderer.filter(|_| frames)),
        Some(policy) => model_episode(task, index, spec, policy, renderer, frames),
    }
}

/// Side of the scripted episodes' GIF frames.
const GIF_SIZE: u32 = 128;

impl EpisodeResult {
    /// An episode that ended on a fault, its measures NaN.
    fn faulted(index: usize, spec: &EpisodeSpec, kind: FailureKind, message: String) -> Self {
        Self {
            index,
            spec: *spec,
            success: false,
            failure: Some(kind),
            error: Some(message),
            progress: f64::NAN,
            duration: f64::NAN,
        }
    }
}

/// The scripted demonstrator's episode; with a renderer, its task view for a GIF.
fn scripted_episode(
    task: &dyn Task,
    index: usize,
    spec: &EpisodeSpec,
    renderer: Option<&mut Renderer>,
) -> (EpisodeResult, Vec<RgbImage>) {
    let frames = renderer.is_some();
    let run = catch_panic(|| {
        let options = DemoOptions {
            image_size: GIF_SIZE,
            renderer,
            variation: spec.variation,
            ..DemoOptions::default()
        };
        run_demo(task, &spec.placement, spec.seed, options).map_err(Box::new)
    });
    let (o, rec) = match run {
        Ok(Ok((o, rec, _))) => (o, rec),
        Ok(Err(e)) => {
            let kind = match *e {
                TaskError::Unreachable { .. } => FailureKind::IkFailure,
                _ => FailureKind::Error,
            };
            return (
                EpisodeResult::faulted(index, spec, kind, e.to_string()),
                Vec::new(),
            );
        }
        Err(message) => {
            let result = EpisodeResult::faulted(index, spec, FailureKind::Panic, message);
            return (result, Vec::new());
        }
    };
    let images = if frames {
        (0..rec.len())
            .filter_map(|i| rec.image(i))
            .filter_map(|px| RgbImage::from_raw(GIF_SIZE, GIF_SIZE, px.to_vec()))
            .collect()
    } else {
        Vec::new()
    };
    let result = EpisodeResult {
        index,
        spec: *spec,
        success: o.success,
        failure: o.failure,
        error: None,
        progress: o.progress,
        duration: o.duration,
    };
    (result, images)
}

/// A trained model's closed-loop episode, with its frames when `frames` is on.
fn model_episode(
    task: &dyn Task,
    index: usize,
    spec: &EpisodeSpec,
    policy: &mut Policy,
    renderer: Option<&mut Renderer>,
    frames: bool,
) -> (EpisodeResult, Vec<RgbImage>) {
    let Some(renderer) = renderer else {
        let message = "a model policy needs a renderer".to_string();
        return (
            EpisodeResult::faulted(index, spec, FailureKind::Error, message),
            Vec::new(),
        );
    };
    let options = RolloutOptions {
        frames,
        variation: spec.variation,
        ..RolloutOptions::default()
    };
    let placement = &spec.placement;
    let mut trial: Trial = guarded(index, spec.seed, placement, || {
        rollout(
            task,
            placement,
            index,
            spec.seed,
            policy,
            Some(renderer),
            options,
        )
    });
    let images = std::mem::take(&mut trial.frames);
    (EpisodeResult::of_trial(spec, trial), images)
}

impl EpisodeResult {
    /// The result of a model's closed-loop trial of `spec`.
    fn of_trial(spec: &EpisodeSpec, trial: Trial) -> Self {
        Self {
            index: trial.index,
            spec: *spec,
            success: trial.success,
            failure: trial.failure,
            error: trial.error,
            progress: trial.progress,
            duration: trial.duration,
        }
    }
}

/// Episodes per thread in one lockstep batch of a model's stress run.
const BATCH_PER_THREAD: usize = 4;

/// A model's episodes of `specs` on `pool`, in lockstep batches of
/// [`BATCH_PER_THREAD`] per thread ([`rollout_batch`]: each episode is what it would be
/// alone); no batch starts once the stop flag is set.
fn model_results(
    task: &dyn Task,
    ckpt: &Checkpoint,
    specs: &[EpisodeSpec],
    options: &StressOptions<'_>,
    pool: &rayon::ThreadPool,
) -> Result<Vec<EpisodeResult>, Error> {
    let stopped = || options.stop.is_some_and(|s| s.load(Ordering::Relaxed));
    let threads = pool.current_num_threads().max(1);
    let width = (BATCH_PER_THREAD * threads).min(specs.len()).max(1);
    let (mut policies, mut renderers) = model_workers(ckpt, width, threads)?;
    let mut results = Vec::with_capacity(specs.len());
    pool.install(|| {
        for (b, batch) in specs.chunks(width).enumerate() {
            if stopped() {
                break;
            }
            let trials: Vec<BatchTrial<'_>> = batch
                .iter()
                .enumerate()
                .map(|(j, spec)| BatchTrial {
                    index: b * width + j,
                    seed: spec.seed,
                    placement: &spec.placement,
                    options: RolloutOptions {
                        variation: spec.variation,
                        ..RolloutOptions::default()
                    },
                })
                .collect();
            let controllers = &mut policies[..batch.len()];
            for trial in rollout_batch(task, &trials, controllers, &mut renderers)? {
                let r = EpisodeResult::of_trial(&specs[trial.index], trial);
                (options.progress)(&r);
                results.push(r);
            }
        }
        Ok(results)
    })
}

/// Per-thread state of a stress run: a renderer and a policy where the policy needs them.
type Worker = Result<(Option<Renderer>, Option<Policy>), Error>;

fn worker(policy: StressPolicy<'_>) -> Worker {
    match policy {
        StressPolicy::Scripted => Ok((None, None)),
        StressPolicy::Model(ckpt) => {
            let device = dpl_model::burn::prelude::Device::default();
            Ok((
                Some(Renderer::new(RendererConfig::default())?),
                Some(Policy::from_checkpoint(ckpt, &device)?),
            ))
        }
    }
}

/// Checks that a model policy runs on the task it was trained on.
pub fn check_policy(policy: StressPolicy<'_>, task: &dyn Task) -> Result<(), Error> {
    match policy {
        StressPolicy::Model(ckpt) => check_task(ckpt, task.name()),
        StressPolicy::Scripted => Ok(()),
    }
}

/// Runs `options.episodes` randomised episodes of each of `tasks`.
pub fn stress(
    tasks: &[Box<dyn Task>],
    policy: StressPolicy<'_>,
    options: &StressOptions<'_>,
) -> Result<StressReport, Error> {
    options.ranges.validate()?;
    if options.episodes == 0 {
        return Err(Error::Run("--episodes must be at least 1".into()));
    }
    for t in tasks {
        check_policy(policy, t.as_ref())?;
    }
    let all = dpl_tasks::tasks();
    let pool = thread_pool(options.threads)?;
    let started = std::time::Instant::now();
    let stopped = || options.stop.is_some_and(|s| s.load(Ordering::Relaxed));
    let mut reports = Vec::new();
    for task in tasks {
        if stopped() {
            break;
        }
        let task_index = all
            .iter()
            .position(|t| t.name() == task.name())
            .unwrap_or(all.len());
        reports.push(stress_task(
            task.as_ref(),
            task_index,
            policy,
            options,
            &pool,
        )?);
    }
    let interrupted = stopped()
        || reports.len() < tasks.len()
        || reports.iter().any(|r| r.episodes < r.requested);
    Ok(StressReport {
        policy: policy.label(),
        seed: options.seed,
        ranges: options.ranges,
        interrupted,
        tasks: reports,
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}

/// The episodes of one task (the `task_index`-th of the registry) on `pool`; those not yet
/// started when the stop flag is set are skipped.
fn stress_task(
    task: &dyn Task,
    task_index: usize,
    policy: StressPolicy<'_>,
    options: &StressOptions<'_>,
    pool: &rayon::ThreadPool,
) -> Result<TaskStress, Error> {
    let stopped = || options.stop.is_some_and(|s| s.load(Ordering::Relaxed));
    let specs: Vec<EpisodeSpec> = (0..options.episodes)
        .map(|i| {
            options
                .ranges
                .episode(task, episode_seed(options.seed, task_index, i))
                .map_err(Error::from)
        })
        .collect::<Result<_, _>>()?;
    let started = std::time::Instant::now();
    if let StressPolicy::Model(ckpt) = policy {
        let results = model_results(task, ckpt, &specs, options, pool)?;
        return Ok(TaskStress::new(
            task.name(),
            options.episodes,
            results,
            started.elapsed().as_secs_f64(),
        ));
    }
    let results: Vec<Option<Result<EpisodeResult, Error>>> = pool.install(|| {
        specs
            .par_iter()
            .enumerate()
            .map_init(
                || worker(policy),
                |state, (i, spec)| {
                    if stopped() {
                        return None;
                    }
                    let r = match state {
                        Ok((renderer, policy)) => {
                            Ok(run_episode(task, i, spec, policy, renderer.as_mut(), false).0)
                        }
                        Err(e) => Err(Error::Run(e.to_string())),
                    };
                    if let Ok(r) = &r {
                        (options.progress)(r);
                    }
                    Some(r)
                },
            )
            .collect()
    });
    let results = results
        .into_iter()
        .flatten()
        .collect::<Result<Vec<_>, _>>()?;
    Ok(TaskStress::new(
        task.name(),
        options.episodes,
        results,
        started.elapsed().as_secs_f64(),
    ))
}

/// Replays the episode of seed `seed` (as listed in a stress report) exactly, with its
/// frames for a GIF.
pub fn replay(
    task: &dyn Task,
    policy: StressPolicy<'_>,
    ranges: &StressRanges,
    seed: u64,
) -> Result<(EpisodeResult, Vec<RgbImage>), Error> {
    check_policy(policy, task)?;
    let spec = ranges.episode(task, seed)?;
    let (mut renderer, mut policy) = worker(policy)?;
    if renderer.is_none() {
        renderer = Some(Renderer::new(RendererConfig::default())?);
    }
    Ok(run_episode(
        task,
        0,
        &spec,
        &mut policy,
        renderer.as_mut(),
        true,
    ))
}
