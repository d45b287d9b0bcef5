//! The jobs of `dpl reproduce`: one training run per task × model × seed, then its
//! checkpoint selection and evaluation, on workers that each have their own thread pool
//! and take a training before an evaluation. The jobs of every task share the workers, so
//! no core waits for a task's last evaluation before the next task trains.
//! Every stage is skipped when an earlier invocation finished it.

use super::profile::ProfileSettings;
use super::protocol::Family;
use crate::Error;
use crate::closed_loop::eval::{
    EvalOptions, EvalReport, References, evaluate, references, trials_csv,
};
use crate::closed_loop::select::select;
use crate::parallel::{catch_panic, thread_pool};
use crate::pipeline::predict::predict;
use crate::pipeline::training::{self, TrainOptions};
use crate::run::config::ConfigSources;
use crate::run::files::{create_dir, write_file, write_json};
use crate::run::selection::{SelectOptions, Selection};
use crate::run::{LAST_FILE, LOSS_PLOT, MODEL_FILE, SELECTED_FILE, load_run};
use dpl_model::{Checkpoint, Variant};
use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};

/// How many stages an invocation found finished by an earlier one.
#[derive(Debug, Default)]
pub(super) struct Reused {
    pub datasets: AtomicUsize,
    pub trainings: AtomicUsize,
    pub selections: AtomicUsize,
    pub evaluations: AtomicUsize,
}

impl Reused {
    pub(super) fn count(counter: &AtomicUsize) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// "" when nothing was reused, else what was, of how many.
    pub(super) fn describe(&self, tasks: usize, runs: usize, selecting: bool) -> String {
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

/// One training run of the pipeline and its evaluation.
pub(super) struct TrainJob {
    /// Index of its task's [`TaskContext`].
    pub task: usize,
    pub variant: Variant,
    pub seed: usize,
    pub run: PathBuf,
    pub tag: String,
}

/// Where a task's jobs read and write.
pub(super) struct TaskContext<'a> {
    pub task: &'a str,
    pub data: PathBuf,
    pub figures: PathBuf,
    pub eval_dir: PathBuf,
    pub settings: ProfileSettings,
    pub log: &'a (dyn Fn(&str) + Send + Sync),
    /// Stages found finished.
    pub reused: &'a Reused,
    /// The demonstrator references per seed, computed by the first evaluation there.
    pub references: Mutex<BTreeMap<usize, Arc<References>>>,
}

/// A finished run's evaluation and the selection of the checkpoint evaluated.
pub(super) struct Evaluated {
    pub report: EvalReport,
    pub selection: Option<Selection>,
}

/// What the workers share: trainings not yet started, evaluations ready to run, the
/// trainings running, and the reports (in job order).
struct Queue {
    train: VecDeque<usize>,
    eval: VecDeque<usize>,
    training: usize,
    reports: Vec<Option<Result<Evaluated, Error>>>,
}

/// The queue behind its lock, and the signal that a training ended.
struct Shared {
    queue: Mutex<Queue>,
    ready: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Queue> {
        self.queue.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The next job (and whether it is a training), waiting while trainings that will
    /// queue evaluations still run; `None` when nothing is left.
    fn next(&self) -> Option<(usize, bool)> {
        let mut q = self.lock();
        loop {
            if let Some(i) = q.train.pop_front() {
                q.training += 1;
                return Some((i, true));
            }
            if let Some(i) = q.eval.pop_front() {
                return Some((i, false));
            }
            if q.training == 0 {
                return None;
            }
            q = self.ready.wait(q).unwrap_or_else(PoisonError::into_inner);
        }
    }
}

fn finished(run: &std::path::Path, epochs: usize) -> bool {
    Checkpoint::load(&run.join(LAST_FILE)).is_ok_and(|c| c.meta.epoch >= epochs)
        && run.join(MODEL_FILE).exists()
}

/// Trains every unfinished run of `jobs` and evaluates every run, on `parallel` workers
/// that take a training before an evaluation (a job's task is `tasks[job.task]`). Each run
/// is deterministic whatever runs beside it. Returns the reports in job order; the first
/// error after every started job has ended.
pub(super) fn run_jobs(
    jobs: &[TrainJob],
    tasks: &[TaskContext<'_>],
    parallel: usize,
) -> Result<Vec<Evaluated>, Error> {
    let mut queue = Queue {
        train: VecDeque::new(),
        eval: VecDeque::new(),
        training: 0,
        reports: (0..jobs.len()).map(|_| None).collect(),
    };
    for (i, job) in jobs.iter().enumerate() {
        let ctx = &tasks[job.task];
        if finished(&job.run, ctx.settings.epochs) {
            (ctx.log)(&format!("{} train: done", job.tag));
            Reused::count(&ctx.reused.trainings);
            queue.eval.push_back(i);
        } else {
            queue.train.push_back(i);
        }
    }
    let shared = Shared {
        queue: Mutex::new(queue),
        ready: Condvar::new(),
    };
    // Each worker's own thread pool: in the shared global pool two trainings wait on each
    // other's parallel sections (10 s per epoch each on two cores, against 8 s with a pool
    // apiece).
    let pools = (0..parallel.clamp(1, jobs.len().max(1)))
        .map(|_| thread_pool(None))
        .collect::<Result<Vec<_>, _>>()?;
    std::thread::scope(|scope| {
        for pool in &pools {
            let shared = &shared;
            scope.spawn(move || work(jobs, tasks, shared, pool));
        }
    });
    let reports = shared
        .queue
        .into_inner()
        .unwrap_or_else(PoisonError::into_inner)
        .reports;
    jobs.iter()
        .zip(reports)
        .map(|(job, r)| r.unwrap_or_else(|| Err(Error::Run(format!("{} did not finish", job.tag)))))
        .collect()
}

/// A worker: takes jobs until none is left. A job that fails or panics reports its error
/// and the worker goes on, so the others never wait for a training that will not end.
fn work(jobs: &[TrainJob], tasks: &[TaskContext<'_>], shared: &Shared, pool: &rayon::ThreadPool) {
    while let Some((i, train)) = shared.next() {
        let job = &jobs[i];
        let ctx = &tasks[job.task];
        if train {
            let result = on_pool(job, pool, || train_one(job, ctx));
            let mut q = shared.lock();
            q.training -= 1;
            match result {
                Ok(()) => q.eval.push_back(i),
                Err(e) => {
                    (ctx.log)(&format!("{} train: failed: {e}", job.tag));
                    q.reports[i] = Some(Err(e));
                }
            }
            shared.ready.notify_all();
        } else {
            let result = on_pool(job, pool, || eval_one(job, ctx));
            if let Err(e) = &result {
                (ctx.log)(&format!("{} eval: failed: {e}", job.tag));
            }
            shared.lock().reports[i] = Some(result);
        }
    }
}

/// `f` on `pool`; a panic becomes an error naming the job.
fn on_pool<T: Send>(
    job: &TrainJob,
    pool: &rayon::ThreadPool,
    f: impl FnOnce() -> Result<T, Error> + Send,
) -> Result<T, Error> {
    catch_panic(|| pool.install(f))
        .unwrap_or_else(|_| Err(Error::Run(format!("{} panicked", job.tag))))
}

/// The checkpoint selection of a finished run with the profile's settings: read back from
/// the run directory, or made.
fn select_one(job: &TrainJob, ctx: &TaskContext<'_>) -> Result<Selection, Error> {
    let s = &ctx.settings;
    let options = SelectOptions {
        trials: s.select_trials,
        seed: Family::Selection.seed(job.seed),
        from_epoch: s.select_from,
        threads: None,
    };
    if let Some(done) = Selection::read(&job.run)?
        && done.options == options
        && job.run.join(SELECTED_FILE).exists()
    {
        let epoch = done.best().epoch;
        (ctx.log)(&format!("{} select: done (epoch {epoch})", job.tag));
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
    let epoch = selection.best().epoch;
    (ctx.log)(&format!("{} select: chose epoch {epoch}", job.tag));
    Ok(selection)
}

/// The evaluation report saved by an earlier invocation, if it is of `selection`'s epoch.
fn cached_report(path: &std::path::Path, selection: Option<&Selection>) -> Option<EvalReport> {
    let text = std::fs::read_to_string(path).ok()?;
    let report: EvalReport = serde_json::from_str(&text).ok()?;
    selection
        .is_none_or(|s| s.best().epoch == report.epochs)
        .then_some(report)
}

/// The demonstrator references at `placements`, shared by every model of the task.
fn shared_references(
    ctx: &TaskContext<'_>,
    seed: usize,
    placements: &EvalOptions,
    control_hz: f64,
) -> Result<Arc<References>, Error> {
    let mut map = ctx
        .references
        .lock()
        .unwrap_or_else(PoisonError::into_inner);
    if let Some(r) = map.get(&seed) {
        return Ok(Arc::clone(r));
    }
    let r = Arc::new(references(ctx.task, placements, control_hz)?);
    map.insert(seed, Arc::clone(&r));
    Ok(r)
}

/// The evaluation of a finished run (after its checkpoint selection, when the profile
/// makes one): read back from `eval/`, or evaluated (and the first seed's figures drawn).
fn eval_one(job: &TrainJob, ctx: &TaskContext<'_>) -> Result<Evaluated, Error> {
    let (tag, seed, log) = (&job.tag, job.seed, ctx.log);
    let selection = if ctx.settings.select_every > 0 {
        Some(select_one(job, ctx)?)
    } else {
        None
    };
    let stem = format!("{}_{}_seed{seed}", ctx.task, job.variant.name());
    let json = ctx.eval_dir.join(format!("{stem}.json"));
    if let Some(report) = cached_report(&json, selection.as_ref()) {
        log(&format!("{tag} eval: done"));
        Reused::count(&ctx.reused.evaluations);
        return Ok(Evaluated { report, selection });
    }
    log(&format!("{tag} eval: {} trials", ctx.settings.trials));
    let ckpt = load_run(&job.run)?;
    let placements = EvalOptions {
        trials: ctx.settings.trials,
        seed: Family::Test.seed(seed),
        ..EvalOptions::default()
    };
    let shared = shared_references(ctx, seed, &placements, ckpt.meta.task.control_hz)?;
    let first = seed == 0;
    let report = evaluate(
        &ckpt,
        ctx.task,
        &EvalOptions {
            pca_dir: first.then(|| ctx.figures.clone()),
            references: Some(Arc::clone(&shared)),
            ..placements.clone()
        },
    )?;
    write_json(&json, &report)?;
    let csv = ctx.eval_dir.join(format!("{stem}.csv"));
    write_file(&csv, trials_csv(&report).as_bytes())?;
    if first {
        first_seed_figures(
            job,
            ctx,
            &ckpt,
            &stem,
            EvalOptions {
                references: Some(shared),
                ..placements
            },
        )?;
    }
    log(&format!(
        "{tag} eval: success {:.1}%, jerk {:.1}, attention {:.3}",
        100.0 * report.success_rate,
        report.jerk.mean,
        report.attention_rate.mean
    ));
    Ok(Evaluated { report, selection })
}

/// The figures of a task × model's first seed: its loss curve, open-loop predictions on
/// one validation sequence, and one closed-loop GIF at the first evaluation placement.
fn first_seed_figures(
    job: &TrainJob,
    ctx: &TaskContext<'_>,
    ckpt: &Checkpoint,
    stem: &str,
    placements: EvalOptions,
) -> Result<(), Error> {
    let gif = ctx.figures.join(format!("{stem}_trials"));
    create_dir(&gif)?;
    let _ = std::fs::copy(
        job.run.join(LOSS_PLOT),
        ctx.figures.join(format!("{stem}_loss.png")),
    );
    let predictions = ctx.figures.join(format!("{stem}_predictions"));
    predict(
        ckpt,
        &ctx.data,
        dpl_tasks::Split::Validation,
        1,
        &predictions,
    )?;
    evaluate(
        ckpt,
        ctx.task,
        &EvalOptions {
            trials: 1,
            gif_dir: Some(gif),
            ..placements
        },
    )?;
    Ok(())
}

/// The `--set` overrides of a new run of the profile.
fn profile_overrides(settings: &ProfileSettings, seed: usize) -> Vec<String> {
    vec![
        format!("train.seed={seed}"),
        format!("train.batch_size={}", settings.batch_size),
        format!("train.learning_rate={}", settings.learning_rate),
        format!("model.temperature={}", settings.temperature),
        format!("train.lr_schedule={}", settings.lr_schedule.name()),
    ]
}

/// Trains (or resumes) one run to the profile's epochs.
fn train_one(job: &TrainJob, ctx: &TaskContext<'_>) -> Result<(), Error> {
    let (tag, settings, log) = (&job.tag, &ctx.settings, ctx.log);
    let resume = job.run.join(LAST_FILE).exists();
    let resuming = if resume { " (resuming)" } else { "" };
    log(&format!(
        "{tag} train: {} epochs{resuming}",
        settings.epochs
    ));
    let options = TrainOptions {
        data: ctx.data.clone(),
        out: job.run.clone(),
        sources: ConfigSources {
            file: None,
            variant: (!resume).then_some(job.variant),
            epochs: Some(settings.epochs),
            set: if resume {
                vec![]
            } else {
                profile_overrides(settings, job.seed)
            },
        },
        resume,
        save_every: settings.select_every,
    };
    let device = dpl_model::burn::prelude::Device::default().autodiff();
    let summary = training::train(&options, &device, |p| {
        let validation = p
            .log
            .validation
            .map_or(String::new(), |v| format!(", validation {:.4}", v.total));
        log(&format!(
            "{tag} epoch {}/{}: loss {:.4}{validation} ({:.1} s)",
            p.log.epoch, p.epochs, p.log.train.total, p.seconds
        ));
    })?;
    log(&format!(
        "{tag} train: {:.1} frames/s",
        summary.frames_per_second
    ));
    Ok(())
}
