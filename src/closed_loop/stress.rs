//! Randomised-placement stress runs: many episodes of a task, each drawn from its own seed
//! (placement in the — optionally widened — square, prop yaw, friction and mass), driven by
//! the scripted demonstrator or a trained model, in parallel. Every episode ends with a
//! success or a class of the failure taxonomy ([`FailureKind`]); a fault (error, panic,
//! blow-up, NaN, IK failure) ends only its own episode. The report lists the seeds of
//! every failure so that each one can be replayed exactly ([`replay`]).

use crate::Error;
use crate::plot::{draw_text, text_width};
use crate::rollout::{RolloutOptions, Trial, guarded, rollout};
use dpl_model::{Checkpoint, Policy};
use dpl_sim::render::{Renderer, RendererConfig};
use dpl_tasks::variation::episode_seed;
use dpl_tasks::{DemoOptions, EpisodeSpec, FailureKind, StressRanges, Task, TaskError, run_demo};
use image::{Rgb, RgbImage};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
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
    /// Set (e.g. by Ctrl-C) to stop: running episodes finish, the rest are skipped.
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
    let result = |success, failure, error, progress, duration| EpisodeResult {
        index,
        spec: *spec,
        success,
        failure,
        error,
        progress,
        duration,
    };
    match policy {
        None => {
            const GIF_SIZE: u32 = 128;
            let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                let options = DemoOptions {
                    image_size: GIF_SIZE,
                    renderer: if frames { renderer } else { None },
                    variation: spec.variation,
                    ..DemoOptions::default()
                };
                run_demo(task, &spec.placement, spec.seed, options).map_err(Box::new)
            }));
            match run {
                Ok(Ok((o, rec, _))) => {
                    let images = if frames {
                        (0..rec.len())
                            .filter_map(|i| rec.image(i))
                            .filter_map(|px| RgbImage::from_raw(GIF_SIZE, GIF_SIZE, px.to_vec()))
                            .collect()
                    } else {
                        Vec::new()
                    };
                    (
                        result(o.success, o.failure, None, o.progress, o.duration),
                        images,
                    )
                }
                Ok(Err(e)) => {
                    let kind = match *e {
                        TaskError::Unreachable { .. } => FailureKind::IkFailure,
                        _ => FailureKind::Error,
                    };
                    (
                        result(false, Some(kind), Some(e.to_string()), f64::NAN, f64::NAN),
                        Vec::new(),
                    )
                }
                Err(panic) => (
                    result(
                        false,
                        Some(FailureKind::Panic),
                        Some(crate::rollout::panic_message(panic.as_ref())),
                        f64::NAN,
                        f64::NAN,
                    ),
                    Vec::new(),
                ),
            }
        }
        Some(policy) => {
            let Some(renderer) = renderer else {
                return (
                    result(
                        false,
                        Some(FailureKind::Error),
                        Some("a model policy needs a renderer".into()),
                        f64::NAN,
                        f64::NAN,
                    ),
                    Vec::new(),
                );
            };
            let options = RolloutOptions {
                frames,
                variation: spec.variation,
                ..RolloutOptions::default()
            };
            let mut trial: Trial = guarded(index, spec.seed, &spec.placement, || {
                rollout(
                    task,
                    &spec.placement,
                    index,
                    spec.seed,
                    policy,
                    Some(renderer),
                    options,
                )
            });
            let images = std::mem::take(&mut trial.frames);
            (
                result(
                    trial.success,
                    trial.failure,
                    trial.error,
                    trial.progress,
                    trial.duration,
                ),
                images,
            )
        }
    }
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
    if let StressPolicy::Model(ckpt) = policy
        && ckpt.meta.task.name != task.name()
    {
        return Err(Error::Run(format!(
            "the checkpoint was trained on task `{}`, not `{}`",
            ckpt.meta.task.name,
            task.name()
        )));
    }
    Ok(())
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
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.threads.unwrap_or(0))
        .build()
        .map_err(|e| Error::Run(format!("thread pool: {e}")))?;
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
        let specs: Vec<EpisodeSpec> = (0..options.episodes)
            .map(|i| {
                options
                    .ranges
                    .episode(task.as_ref(), episode_seed(options.seed, task_index, i))
                    .map_err(Error::from)
            })
            .collect::<Result<_, _>>()?;
        let task_started = std::time::Instant::now();
        let task_ref: &dyn Task = task.as_ref();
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
                            Ok((renderer, policy)) => Ok(run_episode(
                                task_ref,
                                i,
                                spec,
                                policy,
                                renderer.as_mut(),
                                false,
                            )
                            .0),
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
        reports.push(TaskStress::new(
            task.name(),
            options.episodes,
            results,
            task_started.elapsed().as_secs_f64(),
        ));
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

/// Colour of a success fraction: red (0) → yellow (0.5) → green (1).
fn success_colour(f: f64) -> [u8; 3] {
    let f = f.clamp(0.0, 1.0);
    if f < 0.5 {
        [215, (215.0 * f * 2.0) as u8, 40]
    } else {
        [(215.0 * (1.0 - f) * 2.0) as u8, 190, 40]
    }
}

/// Cells per side of the success heat map.
pub const HEATMAP_CELLS: usize = 10;

/// The success-vs-offset heat map of one task: the (scaled) placement square in
/// [`HEATMAP_CELLS`]² cells, each coloured by its success fraction (red 0 → green 1, grey:
/// no episode), the training square outlined, titled with the task and its totals.
pub fn heatmap(stress: &TaskStress, side: f64, range_scale: f64) -> RgbImage {
    const CELL: u32 = 24;
    const MARGIN: u32 = 28;
    let n = HEATMAP_CELLS;
    let grid = CELL * n as u32;
    let mut img = RgbImage::from_pixel(grid + 2 * MARGIN, grid + 2 * MARGIN, Rgb([255; 3]));
    let h = side / 2.0 * range_scale.max(1e-9);
    let mut cells = vec![(0usize, 0usize); n * n];
    for r in &stress.results {
        let cell = |v: f64| (((v + h) / (2.0 * h) * n as f64).floor().max(0.0) as usize).min(n - 1);
        let (cx, cy) = (cell(r.spec.placement.dx), cell(r.spec.placement.dy));
        let c = &mut cells[cy * n + cx];
        c.0 += 1;
        c.1 += usize::from(r.success);
    }
    for cy in 0..n {
        for cx in 0..n {
            let (count, ok) = cells[cy * n + cx];
            let colour = if count == 0 {
                [200; 3]
            } else {
                success_colour(ok as f64 / count as f64)
            };
            // +dy up.
            let (x0, y0) = (
                MARGIN + cx as u32 * CELL,
                MARGIN + (n - 1 - cy) as u32 * CELL,
            );
            for y in y0..y0 + CELL - 1 {
                for x in x0..x0 + CELL - 1 {
                    img.put_pixel(x, y, Rgb(colour));
                }
            }
        }
    }
    // The training square.
    if range_scale > 1.0 {
        let half = grid as f64 / 2.0 / range_scale;
        let c = MARGIN as f64 + grid as f64 / 2.0;
        let (a, b) = (c - half, c + half);
        for (p, q) in [
            ((a, a), (b, a)),
            ((b, a), (b, b)),
            ((b, b), (a, b)),
            ((a, b), (a, a)),
        ] {
            crate::plot::draw_line(&mut img, p, q, [0; 3], 2);
        }
    }
    let title = format!(
        "{} {}/{} ({:.1}%)",
        stress.task,
        stress.successes,
        stress.episodes,
        100.0 * stress.success_rate
    );
    let width = img.width() as i64;
    let w = text_width(&title, 2);
    draw_text(&mut img, (width - w) / 2, 8, &title, 2, [0; 3]);
    let axis = format!("dx dy +-{:.0} mm", h * 1e3);
    let w = text_width(&axis, 2);
    draw_text(
        &mut img,
        (width - w) / 2,
        (MARGIN + grid + 8) as i64,
        &axis,
        2,
        [0; 3],
    );
    img
}

/// Writes `bytes` to `path` unless it exists and `force` is off (outputs are never
/// silently replaced).
pub fn write_new(path: &Path, bytes: &[u8], force: bool) -> Result<(), Error> {
    crate::refuse_existing(path, force)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| Error::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    std::fs::write(path, bytes).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_run_from_red_to_green() {
        assert_eq!(success_colour(0.0), [215, 0, 40]);
        assert_eq!(success_colour(1.0)[0], 0);
        assert!(success_colour(0.5)[1] >= 190);
    }
}
