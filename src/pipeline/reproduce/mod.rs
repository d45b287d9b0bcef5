//! `dpl reproduce`: the paper's experiment end to end for tasks × models × seeds —
//! demonstrations → training → closed-loop evaluation — resumable (a finished stage is
//! skipped, an interrupted training resumes from its last checkpoint), ending in
//! `report.md` (Tables II–IV laid out as in the paper, ours beside the paper's),
//! `results.json`, per-trial CSVs and figures.
//!
//! ```text
//! OUT/data/<task>/                       datasets
//! OUT/runs/<task>/<model>/seed<k>/       training runs (see crate::training), with the
//!                                        checkpoint selection (crate::select)
//! OUT/eval/<task>_<model>_seed<k>.json   evaluation reports (+ .csv per trial)
//! OUT/figures/                           loss curves, predicted images, attention GIFs, PCA
//! OUT/report.md, OUT/results.json
//! OUT/reproduce.json                     the profile and settings the directory was begun with
//! ```
//!
//! With a profile that selects checkpoints (quick, paper), each run keeps a snapshot every
//! few epochs and the one evaluated is chosen by closed-loop trials at placements of their
//! own (seed 500 + training seed; the evaluation's are at 1000 + training seed).
//!
//! A directory is resumed only with the settings it was begun with: another profile (or a
//! profile whose settings changed since) is refused with [`Error::OutputMismatch`] before
//! anything is written, since a finished stage would be reused under the new name.

use crate::Error;
use crate::eval::{EvalOptions, EvalReport, References, evaluate, trials_csv};
use crate::metrics::{mean_std, wilson_interval};
use crate::select::{SELECTED_FILE, SelectOptions, Selection, select};
use crate::training::{self, ConfigSources, MODEL_FILE, TrainOptions, load_run};
use dpl_model::{Checkpoint, LrSchedule, Variant};
use dpl_sim::render::{Renderer, RendererConfig};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// How big a reproduction is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Profile {
    /// For a 2-core CPU machine: 32×32 images, 50 epochs, the checkpoint of epochs 35, 40,
    /// 45 or 50 chosen by 8 closed-loop trials, 36 trials (about 15 minutes for one task
    /// and three models). Two settings differ from Table I / eipl because they matter in
    /// so short a training (measured for (iii), drawer, 36 trials, training seeds 0 and 1):
    /// a soft-argmax temperature of 1e-2 instead of 1e-4 (at 60 epochs: 16 and 10
    /// successes against 11 and 0), and the learning rate decayed on a cosine instead of
    /// held (at 55 epochs: 15 and 33; held, seed 0: 5). The selection is there because the
    /// closed loop of so short a training swings from epoch to epoch, and its validation
    /// loss does not tell (measured at 55 epochs, (iii), seeds 0 and 2: the snapshots of
    /// epochs 35–55 succeeded in 8–19 and 0–15 of 36 trials; 12 selection trials picked
    /// the best at both seeds).
    Quick,
    /// Table I (64×64), 36 trials per task × model, long training (1000 epochs, the
    /// checkpoint of epochs 500, 600, …, 1000 chosen by 12 trials): a long CPU run or a GPU.
    Paper,
    /// For tests of the pipeline itself: 6 demonstrations at 16×16, 2 epochs (the
    /// checkpoint chosen by 1 trial), 2 trials — seconds, and numbers that mean nothing.
    Smoke,
}

/// The sizes of a profile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProfileSettings {
    /// Demonstrations per task.
    pub demos: usize,
    /// Image side.
    pub image_size: u32,
    /// Training epochs.
    pub epochs: usize,
    /// Sequences per mini-batch.
    pub batch_size: usize,
    /// Learning rate.
    pub learning_rate: f64,
    /// Learning-rate schedule over the epochs.
    pub lr_schedule: LrSchedule,
    /// Soft-argmax temperature of the attention encoder.
    pub temperature: f64,
    /// Closed-loop trials per task × model × seed.
    pub trials: usize,
    /// Keep a snapshot every this many epochs and evaluate the one chosen by closed-loop
    /// trials (crate::select); 0: evaluate `model.ckpt` (lowest validation loss).
    pub select_every: usize,
    /// Snapshots of earlier epochs are not candidates.
    pub select_from: usize,
    /// Selection trials per candidate.
    pub select_trials: usize,
}

impl Profile {
    /// The profile's settings.
    pub fn settings(self) -> ProfileSettings {
        match self {
            Self::Quick => ProfileSettings {
                demos: 24,
                image_size: 32,
                epochs: 50,
                batch_size: 2,
                learning_rate: 3e-3,
                lr_schedule: LrSchedule::Cosine,
                temperature: 1e-2,
                trials: 36,
                select_every: 5,
                select_from: 35,
                select_trials: 8,
            },
            Self::Paper => ProfileSettings {
                demos: 24,
                image_size: 64,
                epochs: 1000,
                batch_size: 5,
                learning_rate: 1e-3,
                lr_schedule: LrSchedule::Constant,
                temperature: 1e-4,
                trials: 36,
                select_every: 100,
                select_from: 500,
                select_trials: 12,
            },
            Self::Smoke => ProfileSettings {
                demos: 6,
                image_size: 16,
                epochs: 2,
                batch_size: 2,
                learning_rate: 3e-3,
                lr_schedule: LrSchedule::Cosine,
                temperature: 1e-2,
                trials: 2,
                select_every: 1,
                select_from: 1,
                select_trials: 1,
            },
        }
    }

    /// The default tasks.
    pub fn default_tasks(self) -> Vec<String> {
        match self {
            Self::Quick | Self::Smoke => vec!["drawer".into()],
            Self::Paper => vec!["picking".into(), "drawer".into(), "door".into()],
        }
    }
}

/// Options of [`reproduce`].
pub struct ReproduceOptions {
    /// Profile.
    pub profile: Profile,
    /// Tasks (empty: the profile's).
    pub tasks: Vec<String>,
    /// Models.
    pub models: Vec<Variant>,
    /// Training seeds.
    pub seeds: usize,
    /// Output directory.
    pub out: PathBuf,
    /// Workers (at least 1), each with its own thread pool, each taking a training before
    /// an evaluation. One 32-px training does not keep two cores busy (its recurrent part
    /// is sequential), so trainings side by side finish sooner than one after another, and
    /// with fewer workers than runs the first models are evaluated while the last trains.
    pub train_jobs: usize,
    /// Progress lines (called from the workers' threads).
    pub log: Box<dyn Fn(&str) + Send + Sync>,
}

impl std::fmt::Debug for ReproduceOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReproduceOptions")
            .field("profile", &self.profile)
            .field("tasks", &self.tasks)
            .field("models", &self.models)
            .field("seeds", &self.seeds)
            .field("out", &self.out)
            .field("train_jobs", &self.train_jobs)
            .finish_non_exhaustive()
    }
}

/// The paper's Tables II, III, IV: (model, [picking, drawer, door]) — success %, jerk
/// mean ± std, attention rate mean ± std.
const PAPER_SUCCESS: [[f64; 3]; 3] = [[83.3, 13.8, 86.7], [55.5, 61.1, 86.1], [88.8, 83.3, 100.0]];
const PAPER_JERK: [[(f64, f64); 3]; 3] = [
    [(70.3, 6.4), (242.0, 23.2), (79.7, 2.1)],
    [(66.9, 5.3), (194.3, 4.3), (78.9, 3.2)],
    [(65.1, 5.3), (161.9, 4.8), (71.7, 3.2)],
];
const PAPER_ATTENTION: [[(f64, f64); 3]; 3] = [
    [(0.60, 0.01), (1.79, 0.13), (0.95, 0.05)],
    [(0.60, 0.01), (1.15, 0.81), (0.80, 0.05)],
    [(0.40, 0.05), (0.71, 0.05), (0.80, 0.05)],
];

fn paper_index(task: &str) -> Option<usize> {
    ["picking", "drawer", "door"]
        .iter()
        .position(|t| *t == task)
}

fn model_index(v: Variant) -> usize {
    match v {
        Variant::Single => 0,
        Variant::Separate => 1,
        Variant::SensoryUnion => 2,
    }
}

/// One cell of the result tables: a task × model over seeds.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    /// Task.
    pub task: String,
    /// Model.
    pub model: String,
    /// Success rate per seed (%).
    pub success: Vec<f64>,
    /// Successful trials per seed.
    pub successes: Vec<usize>,
    /// Trials per seed.
    pub trials: Vec<usize>,
    /// Mean jerk per seed.
    pub jerk: Vec<f64>,
    /// Mean attention rate per seed.
    pub attention: Vec<f64>,
    /// Demonstrator jerk (reference).
    pub demo_jerk: f64,
    /// Success rate (%) of the demonstrations' commands replayed at the model rate.
    pub replay_success: f64,
    /// Jerk of the demonstrations' commands replayed at the model rate.
    pub replay_jerk: f64,
    /// Epochs trained.
    pub epochs: usize,
    /// The epoch of the checkpoint evaluated, per seed (that of `model.ckpt` without a
    /// selection).
    pub evaluated_epoch: Vec<usize>,
    /// Each seed's checkpoint selection (empty without one).
    pub selections: Vec<Selection>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The file recording what an output directory was begun with.
pub const STAMP_FILE: &str = "reproduce.json";

fn profile_name(profile: Profile) -> String {
    format!("{profile:?}").to_lowercase()
}

/// Refuses an output directory begun with other settings, and records the settings in a
/// new one. A directory from before the stamp existed is judged by its `results.json`.
fn claim_output(out: &Path, profile: Profile, settings: &ProfileSettings) -> Result<(), Error> {
    let stamp = out.join(STAMP_FILE);
    let now = serde_json::to_value(settings).map_err(|e| Error::Run(e.to_string()))?;
    let recorded = [stamp.clone(), out.join("results.json")]
        .into_iter()
        .find_map(|path| std::fs::read_to_string(&path).ok().map(|text| (path, text)))
        .map(|(path, text)| {
            serde_json::from_str::<serde_json::Value>(&text).map_err(|e| Error::Config {
                path,
                message: format!("not a reproduction record: {e}"),
            })
        })
        .transpose()?;
    if let Some(then) = recorded {
        let differences: Vec<String> = now
            .as_object()
            .into_iter()
            .flatten()
            .filter_map(|(key, value)| match then["settings"].get(key.as_str()) {
                Some(old) if old == value => None,
                Some(old) => Some(format!("{key} {old} → {value}")),
                None => Some(format!("{key} not recorded → {value}")),
            })
            .collect();
        if !differences.is_empty() {
            return Err(Error::OutputMismatch {
                dir: out.to_path_buf(),
                made_with: then["profile"].as_str().unwrap_or("unknown").to_string(),
                asked: profile_name(profile),
                differences: differences.join(", "),
            });
        }
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    if !stamp.exists() {
        let json = serde_json::json!({ "profile": profile_name(profile), "settings": now });
        let text = serde_json::to_string_pretty(&json).map_err(|e| Error::Run(e.to_string()))?;
        std::fs::write(&stamp, text).map_err(io(&stamp))?;
    }
    Ok(())
}

/// How many stages an invocation found finished by an earlier one.
#[derive(Debug, Default)]
struct Reused {
    datasets: AtomicUsize,
    trainings: AtomicUsize,
    selections: AtomicUsize,
    evaluations: AtomicUsize,
}

impl Reused {
    fn count(counter: &AtomicUsize) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// "" when nothing was reused, else what was, of how many.
    fn describe(&self, tasks: usize, runs: usize, selecting: bool) -> String {
        let [d, t, s, e] = [
            &self.datasets,
            &self.trainings,
            &self.selections,
            &self.evaluations,
        ]
        .map(|c| c.load(Ordering::Relaxed));
        if d + t + s + e == 0 {
            return String::new();
        }
        let selections = if selecting {
            format!(", {s} of {runs} checkpoint selection(s)")
        } else {
            String::new()
        };
        format!(
            " in this invocation, which reused from earlier ones {d} of {tasks} dataset(s), {t} of {runs} training(s){selections} and {e} of {runs} evaluation(s)"
        )
    }
}

fn finished(run: &Path, epochs: usize) -> bool {
    Checkpoint::load(&run.join(training::LAST_FILE)).is_ok_and(|c| c.meta.epoch >= epochs)
        && run.join(MODEL_FILE).exists()
}

/// One training run of the pipeline and its evaluation.
struct TrainJob {
    variant: Variant,
    seed: usize,
    run: PathBuf,
    tag: String,
}

/// Where a task's jobs read and write.
struct TaskContext<'a> {
    task: &'a str,
    data: PathBuf,
    figures: PathBuf,
    eval_dir: PathBuf,
    settings: ProfileSettings,
    log: &'a (dyn Fn(&str) + Send + Sync),
    /// Stages found finished.
    reused: &'a Reused,
    /// The demonstrator references per seed, computed by the first evaluation there.
    references: std::sync::Mutex<std::collections::BTreeMap<usize, std::sync::Arc<References>>>,
}

/// What the workers share: trainings not yet started, evaluations ready to run, and the
/// reports (in job order).
struct Queue {
    train: std::collections::VecDeque<usize>,
    eval: std::collections::VecDeque<usize>,
    training: usize,
    reports: Vec<Option<Result<Evaluated, Error>>>,
}

/// Trains every unfinished run of `jobs` and evaluates every run, on `parallel` workers
/// that take a training before an evaluation. Each run is deterministic
/// whatever runs beside it. Returns the reports in job order; the first error after every
/// started job has ended.
fn run_jobs(
    jobs: &[TrainJob],
    ctx: &TaskContext<'_>,
    parallel: usize,
) -> Result<Vec<Evaluated>, Error> {
    let mut queue = Queue {
        train: Default::default(),
        eval: Default::default(),
        training: 0,
        reports: (0..jobs.len()).map(|_| None).collect(),
    };
    for (i, job) in jobs.iter().enumerate() {
        if finished(&job.run, ctx.settings.epochs) {
            (ctx.log)(&format!("{} train: done", job.tag));
            Reused::count(&ctx.reused.trainings);
            queue.eval.push_back(i);
        } else {
            queue.train.push_back(i);
        }
    }
    let queue = std::sync::Mutex::new(queue);
    let ready = std::sync::Condvar::new();
    let lock = || {
        queue
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    };
    // Each worker's own thread pool: in the shared global pool two trainings wait on each
    // other's parallel sections (10 s per epoch each on two cores, against 8 s with a pool
    // apiece).
    let pools = (0..parallel.clamp(1, jobs.len().max(1)))
        .map(|_| rayon::ThreadPoolBuilder::new().build())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| Error::Run(format!("thread pool: {e}")))?;
    let worker = |pool: &rayon::ThreadPool| loop {
        let mut q = lock();
        let (i, train) = loop {
            if let Some(i) = q.train.pop_front() {
                q.training += 1;
                break (i, true);
            }
            if let Some(i) = q.eval.pop_front() {
                break (i, false);
            }
            if q.training == 0 {
                return;
            }
            q = ready
                .wait(q)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
        };
        drop(q);
        let job = &jobs[i];
        if train {
            let result = unpanicked(job, || pool.install(|| train_one(job, ctx)));
            let mut q = lock();
            q.training -= 1;
            match result {
                Ok(()) => q.eval.push_back(i),
                Err(e) => {
                    (ctx.log)(&format!("{} train: failed: {e}", job.tag));
                    q.reports[i] = Some(Err(e));
                }
            }
            ready.notify_all();
        } else {
            let result = unpanicked(job, || pool.install(|| eval_one(job, ctx)));
            if let Err(e) = &result {
                (ctx.log)(&format!("{} eval: failed: {e}", job.tag));
            }
            lock().reports[i] = Some(result);
        }
    };
    std::thread::scope(|scope| {
        for pool in &pools {
            scope.spawn(move || worker(pool));
        }
    });
    let reports = queue
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .reports;
    let mut out = Vec::with_capacity(jobs.len());
    for (job, r) in jobs.iter().zip(reports) {
        match r {
            Some(Ok(r)) => out.push(r),
            Some(Err(e)) => return Err(e),
            None => return Err(Error::Run(format!("{} did not finish", job.tag))),
        }
    }
    Ok(out)
}

/// `f`'s result, or an error naming the job if it panicked: a worker always reports back,
/// so the others never wait for a training that will not end.
fn unpanicked<T>(job: &TrainJob, f: impl FnOnce() -> Result<T, Error>) -> Result<T, Error> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|_| Err(Error::Run(format!("{} panicked", job.tag))))
}

/// A finished run's evaluation and the selection of the checkpoint evaluated.
struct Evaluated {
    report: EvalReport,
    selection: Option<Selection>,
}

/// The seed of a training seed's selection placements (the evaluation's are at 1000 +
/// seed).
fn selection_seed(seed: usize) -> u64 {
    500 + seed as u64
}

/// The checkpoint selection of a finished run with the profile's settings: read back from
/// the run directory, or made.
fn select_one(job: &TrainJob, ctx: &TaskContext<'_>) -> Result<Selection, Error> {
    let s = &ctx.settings;
    let options = SelectOptions {
        trials: s.select_trials,
        seed: selection_seed(job.seed),
        from_epoch: s.select_from,
        threads: None,
    };
    if let Some(done) = Selection::read(&job.run)?
        && done.options == options
        && job.run.join(SELECTED_FILE).exists()
    {
        (ctx.log)(&format!(
            "{} select: done (epoch {})",
            job.tag,
            done.best().epoch
        ));
        Reused::count(&ctx.reused.selections);
        return Ok(done);
    }
    (ctx.log)(&format!(
        "{} select: {} trials per checkpoint from epoch {}",
        job.tag, s.select_trials, s.select_from
    ));
    let selection = select(&job.run, ctx.task, &options, |c| {
        (ctx.log)(&format!(
            "{} select: epoch {}: {} of {} successes, progress {:.3}",
            job.tag, c.epoch, c.successes, s.select_trials, c.progress
        ));
    })?;
    (ctx.log)(&format!(
        "{} select: chose epoch {}",
        job.tag,
        selection.best().epoch
    ));
    Ok(selection)
}

/// The evaluation of a finished run (after its checkpoint selection, when the profile
/// makes one): read back from `eval/`, or evaluated (and the first seed's figures drawn).
fn eval_one(job: &TrainJob, ctx: &TaskContext<'_>) -> Result<Evaluated, Error> {
    let (tag, run, seed, log) = (&job.tag, &job.run, job.seed, ctx.log);
    let selection = if ctx.settings.select_every > 0 {
        Some(select_one(job, ctx)?)
    } else {
        None
    };
    let stem = format!("{}_{}_seed{seed}", ctx.task, job.variant.name());
    let json = ctx.eval_dir.join(format!("{stem}.json"));
    // A saved report is of this run's checkpoint when it is of the chosen epoch.
    if let Some(r) = std::fs::read_to_string(&json)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| cached_report(&v))
        .filter(|r| {
            selection
                .as_ref()
                .is_none_or(|s| s.best().epoch == r.epochs)
        })
    {
        log(&format!("{tag} eval: done"));
        Reused::count(&ctx.reused.evaluations);
        return Ok(Evaluated {
            report: r,
            selection,
        });
    }
    log(&format!("{tag} eval: {} trials", ctx.settings.trials));
    let ckpt = load_run(run)?;
    let first = seed == 0;
    let gif = ctx.figures.join(format!("{stem}_trials"));
    if first {
        std::fs::create_dir_all(&gif).map_err(io(&gif))?;
    }
    let placements = EvalOptions {
        trials: ctx.settings.trials,
        seed: 1000 + seed as u64,
        ..EvalOptions::default()
    };
    // Every model of the task meets the same demonstrator references.
    let shared = {
        let mut map = ctx
            .references
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match map.get(&seed) {
            Some(r) => std::sync::Arc::clone(r),
            None => {
                let r = std::sync::Arc::new(crate::eval::references(
                    ctx.task,
                    &placements,
                    ckpt.meta.task.control_hz,
                )?);
                map.insert(seed, std::sync::Arc::clone(&r));
                r
            }
        }
    };
    let r = evaluate(
        &ckpt,
        ctx.task,
        &EvalOptions {
            pca_dir: first.then(|| ctx.figures.clone()),
            references: Some(std::sync::Arc::clone(&shared)),
            ..placements.clone()
        },
    )?;
    std::fs::write(
        &json,
        serde_json::to_string_pretty(&r).map_err(|e| Error::Run(e.to_string()))?,
    )
    .map_err(io(&json))?;
    let csv = ctx.eval_dir.join(format!("{stem}.csv"));
    std::fs::write(&csv, trials_csv(&r)).map_err(io(&csv))?;
    if first {
        // Figures: loss curve, open-loop predictions, one attention GIF.
        let _ = std::fs::copy(
            run.join("loss.png"),
            ctx.figures.join(format!("{stem}_loss.png")),
        );
        crate::predict::predict(
            &ckpt,
            &ctx.data,
            dpl_tasks::Split::Validation,
            1,
            &ctx.figures.join(format!("{stem}_predictions")),
        )?;
        evaluate(
            &ckpt,
            ctx.task,
            &EvalOptions {
                trials: 1,
                gif_dir: Some(gif),
                references: Some(shared),
                ..placements
            },
        )?;
    }
    log(&format!(
        "{tag} eval: success {:.1}%, jerk {:.1}, attention {:.3}",
        100.0 * r.success_rate,
        r.jerk.mean,
        r.attention_rate.mean
    ));
    Ok(Evaluated {
        report: r,
        selection,
    })
}

/// Trains (or resumes) one run to the profile's epochs.
fn train_one(job: &TrainJob, ctx: &TaskContext<'_>) -> Result<(), Error> {
    let (tag, run, seed) = (&job.tag, &job.run, job.seed);
    let (data, settings, log) = (&ctx.data, &ctx.settings, ctx.log);
    let resume = run.join(training::LAST_FILE).exists();
    log(&format!(
        "{tag} train: {} epochs{}",
        settings.epochs,
        if resume { " (resuming)" } else { "" }
    ));
    let summary = training::train(
        &TrainOptions {
            data: data.clone(),
            out: run.clone(),
            sources: ConfigSources {
                file: None,
                variant: if resume { None } else { Some(job.variant) },
                epochs: Some(settings.epochs),
                set: if resume {
                    vec![]
                } else {
                    vec![
                        format!("train.seed={seed}"),
                        format!("train.batch_size={}", settings.batch_size),
                        format!("train.learning_rate={}", settings.learning_rate),
                        format!("model.temperature={}", settings.temperature),
                        format!("train.lr_schedule={}", settings.lr_schedule.name()),
                    ]
                },
            },
            resume,
            save_every: settings.select_every,
        },
        &dpl_model::burn::prelude::Device::default().autodiff(),
        |p| {
            log(&format!(
                "{tag} epoch {}/{}: loss {:.4}{} ({:.1} s)",
                p.log.epoch,
                p.epochs,
                p.log.train.total,
                p.log
                    .validation
                    .map_or(String::new(), |v| format!(", validation {:.4}", v.total)),
                p.seconds
            ));
        },
    )?;
    log(&format!(
        "{tag} train: {:.1} frames/s",
        summary.frames_per_second
    ));
    Ok(())
}

/// Runs the pipeline; returns the report's path and a one-line summary.
pub fn reproduce(options: &ReproduceOptions) -> Result<String, Error> {
    let settings = options.profile.settings();
    let tasks = if options.tasks.is_empty() {
        options.profile.default_tasks()
    } else {
        options.tasks.clone()
    };
    for t in &tasks {
        dpl_tasks::task(t)?;
    }
    if options.models.is_empty() || options.seeds == 0 {
        return Err(Error::Run(
            "reproduce needs at least one model and one seed".into(),
        ));
    }
    let out = &options.out;
    claim_output(out, options.profile, &settings)?;
    let reused = Reused::default();
    let figures = out.join("figures");
    std::fs::create_dir_all(&figures).map_err(io(&figures))?;
    let eval_dir = out.join("eval");
    std::fs::create_dir_all(&eval_dir).map_err(io(&eval_dir))?;
    let log = &options.log;
    let started = std::time::Instant::now();
    let mut cells = Vec::new();
    for task_name in &tasks {
        let task = dpl_tasks::task(task_name)?;
        let data = out.join("data").join(task.name());
        if data.join("manifest.json").exists() {
            log(&format!("[{task_name}] demos: done ({})", data.display()));
            Reused::count(&reused.datasets);
        } else {
            log(&format!(
                "[{task_name}] demos: generating {}",
                settings.demos
            ));
            let mut renderer = Renderer::new(RendererConfig::default())?;
            crate::datasets::generate_dataset(
                task.as_ref(),
                settings.demos,
                0,
                settings.image_size,
                &mut renderer,
                &data,
                false,
                |_| {},
            )?;
        }
        let jobs: Vec<TrainJob> = options
            .models
            .iter()
            .flat_map(|&variant| (0..options.seeds).map(move |seed| (variant, seed)))
            .map(|(variant, seed)| TrainJob {
                run: out
                    .join("runs")
                    .join(task.name())
                    .join(variant.name())
                    .join(format!("seed{seed}")),
                tag: format!("[{task_name} ({}) seed {seed}]", variant.name()),
                variant,
                seed,
            })
            .collect();
        let ctx = TaskContext {
            task: task.name(),
            data,
            figures: figures.clone(),
            eval_dir: eval_dir.clone(),
            settings,
            log: log.as_ref(),
            reused: &reused,
            references: Default::default(),
        };
        let mut reports = run_jobs(&jobs, &ctx, options.train_jobs)?.into_iter();
        for &variant in &options.models {
            let mut cell = Cell {
                task: task.name().into(),
                model: variant.name().into(),
                success: vec![],
                successes: vec![],
                trials: vec![],
                jerk: vec![],
                attention: vec![],
                demo_jerk: f64::NAN,
                replay_success: f64::NAN,
                replay_jerk: f64::NAN,
                epochs: settings.epochs,
                evaluated_epoch: vec![],
                selections: vec![],
            };
            // Jobs are in model order, then seed order.
            for Evaluated { report, selection } in reports.by_ref().take(options.seeds) {
                cell.success.push(100.0 * report.success_rate);
                cell.successes.push(report.successes);
                cell.trials.push(report.trial_count);
                cell.jerk.push(report.jerk.mean);
                cell.attention.push(report.attention_rate.mean);
                cell.demo_jerk = report.demo_jerk.mean;
                cell.replay_success = 100.0 * report.replay.success_rate;
                cell.replay_jerk = report.replay.jerk.mean;
                cell.evaluated_epoch.push(report.epochs);
                cell.selections.extend(selection);
            }
            cells.push(cell);
        }
    }
    let wall = format!(
        "Wall time {:.0} s{}.",
        started.elapsed().as_secs_f64(),
        reused.describe(
            tasks.len(),
            cells.len() * options.seeds,
            settings.select_every > 0
        )
    );
    let report = render_report(options, &settings, &tasks, &cells, &wall);
    let path = out.join("report.md");
    std::fs::write(&path, &report).map_err(io(&path))?;
    let results = out.join("results.json");
    let json = serde_json::json!({
        "profile": profile_name(options.profile),
        "settings": settings,
        "cells": cells,
    });
    std::fs::write(
        &results,
        serde_json::to_string_pretty(&json).map_err(|e| Error::Run(e.to_string()))?,
    )
    .map_err(io(&results))?;
    Ok(format!(
        "report in {} ({:.0} s)",
        path.display(),
        started.elapsed().as_secs_f64()
    ))
}

/// Reads back the fields of a saved report that the tables need.
fn cached_report(v: &serde_json::Value) -> Option<EvalReport> {
    let stat = |node: &serde_json::Value| -> Option<crate::eval::Stat> {
        Some(crate::eval::Stat {
            mean: node["mean"].as_f64().unwrap_or(f64::NAN),
            std: node["std"].as_f64().unwrap_or(f64::NAN),
        })
    };
    Some(EvalReport {
        task: v["task"].as_str()?.to_string(),
        model: v["model"].as_str()?.to_string(),
        epochs: v["epochs"].as_u64()? as usize,
        seed: v["seed"].as_u64()?,
        interpolation: serde_json::from_value(v["interpolation"].clone()).unwrap_or_default(),
        // A report from before the gripper input was recorded observed the sent width: it
        // is stale, and the evaluation runs again.
        gripper_input: serde_json::from_value(v["gripper_input"].clone()).ok()?,
        trials: vec![],
        // Reports written before the counts were recorded: counted from the trial list.
        trial_count: v["trial_count"]
            .as_u64()
            .map(|n| n as usize)
            .or_else(|| v["trials"].as_array().map(Vec::len))?,
        successes: v["successes"].as_u64().map(|n| n as usize).or_else(|| {
            v["trials"].as_array().map(|t| {
                t.iter()
                    .filter(|t| t["success"].as_bool() == Some(true))
                    .count()
            })
        })?,
        success_rate: v["success_rate"].as_f64()?,
        jerk: stat(&v["jerk"])?,
        attention_rate: stat(&v["attention_rate"])?,
        tracking_error: stat(&v["tracking_error"])?,
        demo_jerk: stat(&v["demo_jerk"])?,
        replay: crate::eval::ReplayReference {
            success_rate: v["replay"]["success_rate"].as_f64().unwrap_or(f64::NAN),
            jerk: stat(&v["replay"]["jerk"])?,
            failures: Default::default(),
        },
        failures: Default::default(),
        pca: vec![],
        wall_seconds: v["wall_seconds"].as_f64().unwrap_or(0.0),
        realtime_factor: v["realtime_factor"].as_f64().unwrap_or(0.0),
    })
}

fn pm(values: &[f64], digits: usize) -> String {
    let (m, s) = mean_std(values);
    if values.len() > 1 {
        format!("{m:.digits$} ± {s:.digits$}")
    } else {
        format!("{m:.digits$}")
    }
}

fn render_report(
    options: &ReproduceOptions,
    s: &ProfileSettings,
    tasks: &[String],
    cells: &[Cell],
    wall: &str,
) -> String {
    let mut r = String::new();
    let _ = writeln!(r, "# dpl reproduce — {:?} profile\n", options.profile);
    let _ = writeln!(
        r,
        "{} demonstrations per task at {}×{} px; {} epochs (batch {}, lr {}, {:?} schedule, soft-argmax temperature {}); {} closed-loop trials per task × model × seed; {} seed(s). {}\n",
        s.demos,
        s.image_size,
        s.image_size,
        s.epochs,
        s.batch_size,
        s.learning_rate,
        s.lr_schedule,
        s.temperature,
        s.trials,
        options.seeds,
        wall
    );
    let _ = writeln!(
        r,
        "Ours: mean over seeds (± std over seeds when there are several); in Table II, in brackets, the 95 % Wilson interval of the success rate over all of the cell's trials, and with several seeds each seed's successes. Paper: Tables II–IV of the paper (sim, 36 trials). Jerk: Σ‖third difference of the TCP position at 50 Hz / Δt³‖² over an episode [m²/s⁶], mean over trials; attention rate: mean ‖Δpoint‖/Δt of the encoder's points at 10 Hz in [0, 1] image coordinates [1/s].\n"
    );
    if s.select_every > 0 {
        let _ = writeln!(
            r,
            "The checkpoint evaluated is chosen by closed-loop trials: of the snapshots kept every {} epochs from epoch {} on (and the lowest-validation-loss `model.ckpt`), the one with the most successes in {} trials at placements of their own (seed 500 + training seed; the evaluation's are at 1000 + training seed), ties going to the farther task progress, then to the later epoch (see Checkpoint selection below).\n",
            s.select_every, s.select_from, s.select_trials
        );
    }
    let header = |r: &mut String, title: &str| {
        let _ = writeln!(r, "## {title}\n");
        let mut h = String::from("| Model |");
        let mut line = String::from("|---|");
        for t in tasks {
            let _ = write!(h, " {t} (ours) | {t} (paper) |");
            line.push_str("---|---|");
        }
        let _ = writeln!(r, "{h}\n{line}");
    };
    let cell_of = |task: &str, model: Variant| {
        cells
            .iter()
            .find(|c| c.task == task && c.model == model.name())
    };
    let tables: [(&str, usize); 3] = [
        ("Table II — task success rate [%]", 0),
        ("Table III — sum of squared jerk [m²/s⁶]", 1),
        ("Table IV — attention time-varying rate [1/s]", 2),
    ];
    for (title, which) in tables {
        header(&mut r, title);
        for &m in &options.models {
            let label = if m == Variant::SensoryUnion {
                "(iii): ours".to_string()
            } else {
                format!("({})", m.name())
            };
            let mut row = format!("| {label} |");
            for t in tasks {
                let ours = cell_of(t, m).map_or("–".to_string(), |c| match which {
                    0 => {
                        // The binomial uncertainty of the pooled trials: one seed's 36
                        // trials cannot tell 20 % from 35 %.
                        let (lo, hi) =
                            wilson_interval(c.successes.iter().sum(), c.trials.iter().sum());
                        // Over several seeds, each seed's count: the spread is the
                        // training's, and the mean alone hides it.
                        let per_seed = if c.successes.len() > 1 {
                            let counts: Vec<String> =
                                c.successes.iter().map(ToString::to_string).collect();
                            let same = c.trials.windows(2).all(|w| w[0] == w[1]);
                            let of = if same {
                                format!(" of {}", c.trials[0])
                            } else {
                                String::new()
                            };
                            format!(" ({}{of} per seed)", counts.join(" / "))
                        } else {
                            String::new()
                        };
                        format!(
                            "{} [{:.0}–{:.0}]{per_seed}",
                            pm(&c.success, 1),
                            100.0 * lo,
                            100.0 * hi
                        )
                    }
                    1 => pm(&c.jerk, 1),
                    _ => pm(&c.attention, 3),
                });
                let paper = paper_index(t).map_or("–".to_string(), |ti| {
                    let mi = model_index(m);
                    match which {
                        0 => format!("{:.1}", PAPER_SUCCESS[mi][ti]),
                        1 => format!("{} ± {}", PAPER_JERK[mi][ti].0, PAPER_JERK[mi][ti].1),
                        _ => format!(
                            "{:.2} ± {:.2}",
                            PAPER_ATTENTION[mi][ti].0, PAPER_ATTENTION[mi][ti].1
                        ),
                    }
                });
                let _ = write!(row, " {ours} | {paper} |");
            }
            let _ = writeln!(r, "{row}");
        }
        let reference = |r: &mut String, label: &str, value: fn(&Cell) -> f64| {
            let mut row = format!("| {label} |");
            for t in tasks {
                let d = cells.iter().find(|c| &c.task == t).map_or(f64::NAN, value);
                let _ = write!(row, " {d:.1} | – |");
            }
            let _ = writeln!(r, "{row}");
        };
        match which {
            0 => reference(&mut r, "scripted commands replayed at 10 Hz", |c| {
                c.replay_success
            }),
            1 => {
                reference(&mut r, "scripted demonstrations (50 Hz)", |c| c.demo_jerk);
                reference(&mut r, "scripted commands replayed at 10 Hz", |c| {
                    c.replay_jerk
                });
            }
            _ => {}
        }
        let _ = writeln!(r);
    }
    if cells.iter().any(|c| !c.selections.is_empty()) {
        let _ = writeln!(
            r,
            "## Checkpoint selection\n\nPer run, each candidate's epoch: successes of the selection trials (mean task progress at the end, in the task's unit); the evaluated one in bold.\n\n| Task | Model | Seed | Candidates | Evaluated epoch |\n|---|---|---|---|---|"
        );
        for c in cells {
            for (seed, sel) in c.selections.iter().enumerate() {
                let candidates: Vec<String> = sel
                    .candidates
                    .iter()
                    .enumerate()
                    .map(|(i, k)| {
                        let text = format!(
                            "{}: {}/{} ({:.3})",
                            k.epoch, k.successes, sel.options.trials, k.progress
                        );
                        if i == sel.chosen {
                            format!("**{text}**")
                        } else {
                            text
                        }
                    })
                    .collect();
                let _ = writeln!(
                    r,
                    "| {} | ({}) | {seed} | {} | {} |",
                    c.task,
                    c.model,
                    candidates.join(" · "),
                    sel.best().epoch
                );
            }
        }
        let _ = writeln!(r);
    }
    let _ = writeln!(
        r,
        "Figures in `figures/`: loss curves (`*_loss.png`), open-loop predictions (`*_predictions/`), a closed-loop GIF with attention points beside the bird's-eye view (`*_trials/`), PCA of hidden states (`pca_*.png`). Per-trial results in `eval/*.csv`."
    );
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(seeds: usize) -> ReproduceOptions {
        ReproduceOptions {
            profile: Profile::Smoke,
            tasks: vec![],
            models: vec![Variant::SensoryUnion],
            seeds,
            out: PathBuf::from("unused"),
            train_jobs: 1,
            log: Box::new(|_: &str| {}),
        }
    }

    fn cell(successes: &[usize], trials: usize) -> Cell {
        let rate = |k: usize| 100.0 * k as f64 / trials as f64;
        Cell {
            task: "drawer".into(),
            model: "iii".into(),
            success: successes.iter().map(|&k| rate(k)).collect(),
            successes: successes.to_vec(),
            trials: vec![trials; successes.len()],
            jerk: vec![1.0; successes.len()],
            attention: vec![0.1; successes.len()],
            demo_jerk: 1.0,
            replay_success: 100.0,
            replay_jerk: 1.0,
            epochs: 2,
            evaluated_epoch: vec![2; successes.len()],
            selections: vec![],
        }
    }

    #[test]
    fn table_ii_gives_mean_std_pooled_interval_and_each_seeds_count() {
        let s = Profile::Smoke.settings();
        let tasks = vec!["drawer".to_string()];
        let report = render_report(&options(3), &s, &tasks, &[cell(&[15, 31, 1], 36)], "");
        // Mean 43.5 %, std over the seeds 34.0 %, 47 of 108 pooled.
        let (lo, hi) = wilson_interval(47, 108);
        let expected = format!(
            "| (iii): ours | 43.5 ± 34.0 [{:.0}–{:.0}] (15 / 31 / 1 of 36 per seed) | 83.3 |",
            100.0 * lo,
            100.0 * hi
        );
        assert!(report.contains(&expected), "{expected}\nnot in\n{report}");

        let one = render_report(&options(1), &s, &tasks, &[cell(&[15], 36)], "");
        assert!(
            one.contains("| (iii): ours | 41.7 [27–58] | 83.3 |"),
            "{one}"
        );
    }
}
